//! The `ascdams` command line: parses arguments and calls the library.

use anyhow::{Context, Result};
use ascdams::pipeline::compare::{CompareOptions, Held};
use ascdams::pipeline::guard;
use ascdams::synth::{self, EndPointMode, MapFormat, SynthOptions, TrajectoryFormat};
use ascdams::{Catalogue, check};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::cell::RefCell;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// SLAM LiDAR surveys of debris-flow gullies: corrected maps, cross sections,
/// DEMs and multi-temporal change reports.
#[derive(Parser)]
#[command(name = "ascdams", version, about)]
struct Cli {
    /// No progress output.
    #[arg(long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a survey catalogue and read its inputs; writes nothing.
    ///
    /// Prints, per epoch, the map's points and bounds, the trajectory's keyframes,
    /// length and duration, the barometer's span and rate and the DOM's size,
    /// resolution and CRS; or every problem found, and exits with status 1.
    Check {
        /// The survey catalogue (TOML).
        catalogue: PathBuf,
    },
    /// Write a synthetic survey pair with its ground truth (truth.json).
    ///
    /// A meandering gully with deposits that collapse, erode, appear and aggrade
    /// between two epochs, surveyed by a simulated backpack SLAM walk with drift,
    /// sway, range noise and partial colour; plus a barometer series, an
    /// orthophoto, a catalogue and the truth every stage is tested against.
    Synth(SynthArgs),
    /// Run each epoch (all by default) through the processing stages.
    ///
    /// DBADC deviation correction, WEVG smoothing, colouring, cross sections and the
    /// floor DEM, writing under OUT/epochs/<id>/ correction.json, epoch.json,
    /// trajectory.csv, trajectory_smoothed.csv, map_corrected.laz, map_smoothed.laz,
    /// sections.csv, section_stations.csv (and Parquet), dem.tif, dem.asc and PNG
    /// pictures (correction, hillshade, the named sections).
    Process {
        /// The survey catalogue (TOML).
        catalogue: PathBuf,
        /// Epochs to process (default: all).
        #[arg(long = "epoch")]
        epochs: Vec<String>,
        /// Output folder (default: reports/<site name as a slug>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Run again even where the products are there from the same inputs and parameters.
        #[arg(long)]
        force: bool,
    },
    /// Compare two processed epochs: alignment, matched sections, DoD, deposits, 3-D change.
    ///
    /// Aligns the later epoch onto the reference on stable ground, cuts both by the
    /// reference's section planes over their common chainage, differences them and
    /// their DEMs with levels of detection, finds and matches deposit bodies, and
    /// measures wall change (M3C2). Writes under OUT/comparisons/<from>__<to>/
    /// summary.json, sections.csv, deposits.csv, profiles.csv (and Parquet),
    /// dod.tif, dod_lod.tif, m3c2.laz and map_to_aligned.laz (and map_change.laz
    /// with --full-clouds).
    Compare {
        /// The survey catalogue (TOML).
        catalogue: PathBuf,
        /// The reference (earlier) epoch.
        #[arg(long)]
        from: String,
        /// The later epoch.
        #[arg(long)]
        to: String,
        /// Output folder holding the processed epochs (default: reports/<site name as a slug>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Run again even where the products are there from the same epochs and parameters.
        #[arg(long)]
        force: bool,
        #[command(flatten)]
        clouds: CloudArgs,
    },
    /// `process` every epoch, `compare` every [[comparison]], and write OUT/report.html.
    ///
    /// Products already there from the same inputs and parameters are reused (each
    /// folder's inputs.json records what made it), so a second run with nothing
    /// changed does no processing; a changed epoch re-runs itself and the
    /// comparisons that use it. With --base-dem, also the flow-model exports of every
    /// epoch (see `export`).
    Run {
        /// The survey catalogue (TOML).
        catalogue: PathBuf,
        /// Output folder (default: reports/<site name as a slug>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Run every stage again.
        #[arg(long)]
        force: bool,
        #[command(flatten)]
        clouds: CloudArgs,
        #[command(flatten)]
        export: ExportArgs,
    },
    /// The built-in synthetic February/November pair, end to end.
    ///
    /// Writes the pair under surveys/demo/ (kept when there already), processes and
    /// compares it, and writes the report, the flow-model exports and every product
    /// under OUT (default reports/demo): open OUT/report.html.
    Demo {
        /// Output folder.
        #[arg(long, default_value = "reports/demo")]
        out: PathBuf,
    },
    /// M3C2 (Lague et al. 2013) between any two georeferenced clouds.
    ///
    /// Clouds and core points: LAS/LAZ, PCD, or text with a header naming X, Y, Z.
    /// At each core point the normal is the reference's PCA normal within the normal
    /// radius (with several, the one where the reference is flattest), facing
    /// --orient; each cloud's points in the cylinder of --cyl-radius and half length
    /// --cyl-halflen along it give a mean position; the distance is their
    /// difference (COMPARED − REFERENCE), the uncertainty the level of detection
    /// 1.96 (√(σ1²/n1 + σ2²/n2) + reg). --out .csv: one row per core point, in order,
    /// x,y,z,distance,uncertainty,significant,std1,std2,n1,n2,nx,ny,nz (distance and
    /// uncertainty empty where a cylinder holds no point of one cloud); .laz: the
    /// same as point attributes.
    M3c2 {
        /// The reference cloud (the earlier epoch; normals come from it).
        reference: PathBuf,
        /// The compared cloud.
        compared: PathBuf,
        /// Core points (a cloud in any of the formats).
        #[arg(long, conflicts_with = "core_spacing", required_unless_present = "core_spacing")]
        cores: Option<PathBuf>,
        /// Or core points every this many metres: one reference point per cube.
        #[arg(long)]
        core_spacing: Option<f64>,
        /// Normal radius (m); several, comma-separated, for multiscale normals.
        #[arg(long, value_delimiter = ',', required = true)]
        normal_radius: Vec<f64>,
        /// Projection cylinder radius (m).
        #[arg(long)]
        cyl_radius: f64,
        /// Projection cylinder half length (m): the largest change measured.
        #[arg(long)]
        cyl_halflen: f64,
        /// Registration error (m) added into the level of detection.
        #[arg(long, default_value_t = 0.0)]
        reg_error: f64,
        /// Which way normals face: up (+z), a point X,Y,Z, or trajectory:FILE (the
        /// nearest keyframe of a trajectory in any accepted form).
        #[arg(long, default_value = "up", allow_hyphen_values = true)]
        orient: String,
        /// Output: .csv, or .laz / .las.
        #[arg(long)]
        out: PathBuf,
        /// Clouds of more points than this (both together) are measured tile by
        /// tile, about this many points in memory at a time (70 bytes a point), in
        /// scratch files beside --out; LAS/LAZ clouds are then streamed, PCD and
        /// text read whole first.
        #[arg(long, default_value_t = ascdams::pipeline::m3c2::DEFAULT_MAX_POINTS)]
        max_points: usize,
    },
    /// DEM of difference of any two DEMs, thresholded and budgeted as GCD does.
    ///
    /// NEW minus OLD on OLD's grid (NEW resampled bilinearly onto it when the grids
    /// are not aligned). The level of detection is a minimum (--lod), the error
    /// propagated from each DEM's σ (--sigma-old, --sigma-new: metres or rasters), or
    /// a probabilistic threshold on it (--confidence). Writes under OUT dod.tif (the
    /// raw difference), lod.tif (each cell's threshold), budget.json (erosion,
    /// deposition, net and their 95 % uncertainties) and dod.png.
    Dod {
        /// The older DEM (any raster GDAL reads, projected CRS).
        old: PathBuf,
        /// The newer DEM, in the same CRS.
        new: PathBuf,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// A minimum level of detection (m): change within it is not counted.
        #[arg(long)]
        lod: Option<f64>,
        /// The older DEM's vertical error: a σ in metres, or a raster of them.
        #[arg(long)]
        sigma_old: Option<String>,
        /// The newer DEM's vertical error: a σ in metres, or a raster of them.
        #[arg(long)]
        sigma_new: Option<String>,
        /// With the σs: keep a cell when its change is real at this confidence
        /// (0.95: |dz| over 1.96 √(σ_old² + σ_new²)).
        #[arg(long)]
        confidence: Option<f64>,
    },
    /// Flow-model grids of a processed epoch (r.avaflow, EDDA).
    ///
    /// Writes under OUT/exports/<id>/ flow_dem.tif and flow_dem.asc (the channel DEM
    /// on a square grid aligned on whole cells, burnt into --base-dem when given,
    /// on the base's extent), entrainment.tif and entrainment.asc (the loose-deposit
    /// thickness of the latest comparison ending at this epoch: r.avaflow's maximum
    /// entrainment depth) and export.json (their statistics, as r.univar gives them).
    Export {
        /// The survey catalogue (TOML).
        catalogue: PathBuf,
        /// The epoch to export.
        #[arg(long)]
        epoch: String,
        /// Output folder holding the processed epochs (default: reports/<site name as a slug>).
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        export: ExportArgs,
    },
}

#[derive(Args)]
struct CloudArgs {
    /// Also write map_change.laz: the reference's whole smoothed map with the
    /// M3C2 distance of its nearest core point (m3c2.laz has the distances at the
    /// core points themselves). Doubles the time `compare` spends writing.
    #[arg(long)]
    full_clouds: bool,
}

#[derive(Args)]
struct ExportArgs {
    /// A coarser DEM of the surroundings (GeoTIFF or any raster GDAL reads, in the
    /// site's CRS) to burn the channel DEM into.
    #[arg(long)]
    base_dem: Option<PathBuf>,
    /// Cell of the exported grids (m; default: the epoch's DEM cell).
    #[arg(long)]
    cell_m: Option<f64>,
    /// Width over which the channel DEM is blended into the base DEM at its edge (m).
    #[arg(long, default_value_t = 5.0)]
    feather_m: f64,
}

#[derive(Args)]
struct SynthArgs {
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Random seed: the same seed and flags give the same bytes.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Map points of the first epoch (the second gets 60 % as many).
    #[arg(long, default_value_t = 1_500_000)]
    points: usize,
    /// Map file format.
    #[arg(long, value_enum, default_value_t = MapFormat::Laz)]
    map_format: MapFormat,
    /// Trajectory file format.
    #[arg(long, value_enum, default_value_t = TrajectoryFormat::Transformations)]
    trajectory_format: TrajectoryFormat,
    /// Write no barometer series (the catalogue then gives the end elevation).
    #[arg(long)]
    no_barometer: bool,
    /// Which referred end point the catalogue gives (default: xy, or xyz without barometer).
    #[arg(long, value_enum)]
    end_point: Option<EndPointMode>,
    /// First epoch: horizontal scale factor that corrects the SLAM frame.
    #[arg(long)]
    f_h: Option<f64>,
    /// First epoch: vertical scale factor that corrects the SLAM frame.
    #[arg(long)]
    f_e: Option<f64>,
    /// First epoch: rotation from the SLAM frame to the CRS (degrees, counter-clockwise).
    #[arg(long, allow_hyphen_values = true)]
    yaw_deg: Option<f64>,
    /// First epoch: heading drift reached at the end of the walk (degrees).
    #[arg(long, allow_hyphen_values = true)]
    heading_drift_deg: Option<f64>,
    /// No drift in either epoch (scale 1, yaw 0): the correction must change nothing.
    #[arg(long)]
    undrifted: bool,
    /// The SLAM drift's form: `walk` (heading drift in time with varying speed and
    /// pauses, a horizontal scale that wanders along the walk: no one similarity
    /// undoes it) or `similarity` (one scale and yaw, heading drift linear in arc
    /// length: exactly what DBADC fits).
    #[arg(long, value_enum, default_value_t = ascdams::synth::DriftModel::Walk)]
    drift_model: ascdams::synth::DriftModel,
    /// Orthophoto pixel size (m).
    #[arg(long, default_value_t = 1.0)]
    dom_pixel_m: f64,
    /// Weather drift of the barometer (Pa per hour).
    #[arg(long, default_value_t = 3.0, allow_hyphen_values = true)]
    weather_drift_pa_per_h: f64,
    /// Both epochs survey the first epoch's gully (a repeat survey: no true change).
    #[arg(long)]
    no_change: bool,
    /// Also write each map point's true position, what it lies on and the deposit on
    /// it (truth/<epoch>_points_true.laz, in the map's order), for scoring the
    /// registration point by point (benches/registration_truth.py).
    #[arg(long)]
    true_points: bool,
    /// Also write plots/dom.png and plots/sections.png.
    #[arg(long)]
    plots: bool,
}

fn synth_options(a: &SynthArgs) -> SynthOptions {
    let mut o =
        SynthOptions { seed: a.seed, ..SynthOptions::default() }.with_points(a.points).with_drift_model(a.drift_model);
    if a.undrifted {
        o = o.undrifted();
    }
    let d = &mut o.epochs[0].drift;
    d.f_h = a.f_h.unwrap_or(d.f_h);
    d.f_e = a.f_e.unwrap_or(d.f_e);
    d.yaw_deg = a.yaw_deg.unwrap_or(d.yaw_deg);
    d.heading_drift_deg = a.heading_drift_deg.unwrap_or(d.heading_drift_deg);
    o.map_format = a.map_format;
    o.trajectory_format = a.trajectory_format;
    o.barometer = !a.no_barometer;
    o.end_point = a.end_point.unwrap_or(if a.no_barometer { EndPointMode::Xyz } else { EndPointMode::Xy });
    o.dom_pixel_m = a.dom_pixel_m;
    o.weather_drift_pa_per_h = a.weather_drift_pa_per_h;
    o.no_change = a.no_change;
    o.true_points = a.true_points;
    o
}

/// Progress on stderr: while stderr is a terminal, a spinner with the running stage
/// and its elapsed time, which turns into a bar while the library counts the
/// stage's work (WEVG, colouring, unit assignment, M3C2); one line per finished
/// stage with its time (unless `--quiet`).
struct StageLog {
    quiet: bool,
    terminal: bool,
    current: RefCell<Option<(String, Instant, Option<Bar>)>>,
}

/// A stage's bar and the thread that moves it with the library's work counter.
struct Bar {
    bar: ProgressBar,
    stop: Arc<AtomicBool>,
    poller: std::thread::JoinHandle<()>,
}

impl Bar {
    fn start(msg: &str) -> Bar {
        let bar = ProgressBar::new_spinner();
        bar.set_style(ProgressStyle::with_template("{spinner} {msg} [{elapsed}]").expect("a valid template"));
        bar.set_message(msg.to_string());
        bar.enable_steady_tick(Duration::from_millis(120));
        let stop = Arc::new(AtomicBool::new(false));
        let (b, s) = (bar.clone(), stop.clone());
        let poller = std::thread::spawn(move || {
            let mut counting = false;
            while !s.load(Ordering::Relaxed) {
                match ascdams::progress::get() {
                    Some((done, total)) => {
                        if !counting {
                            b.set_style(
                                ProgressStyle::with_template("{spinner} {msg} [{elapsed}] {bar:30} {percent:>3}%")
                                    .expect("a valid template"),
                            );
                            counting = true;
                        }
                        b.set_length(total);
                        b.set_position(done);
                    }
                    None if counting => {
                        b.set_style(
                            ProgressStyle::with_template("{spinner} {msg} [{elapsed}]").expect("a valid template"),
                        );
                        counting = false;
                    }
                    None => {}
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        });
        Bar { bar, stop, poller }
    }

    fn finish(self) {
        self.stop.store(true, Ordering::Relaxed);
        let _ = self.poller.join();
        self.bar.finish_and_clear();
    }
}

impl StageLog {
    fn new(quiet: bool) -> StageLog {
        StageLog { quiet, terminal: std::io::stderr().is_terminal(), current: RefCell::new(None) }
    }

    /// Ends the running stage and starts `msg`.
    fn stage(&self, msg: &str) {
        self.finish();
        if self.quiet {
            return;
        }
        let bar = self.terminal.then(|| Bar::start(msg));
        *self.current.borrow_mut() = Some((msg.to_string(), Instant::now(), bar));
    }

    /// Ends the running stage, printing its line.
    fn finish(&self) {
        if let Some((msg, t, bar)) = self.current.borrow_mut().take() {
            if let Some(b) = bar {
                b.finish();
            }
            // a closed stderr (`ascdams run … 2>&1 | head -1`) must not stop the run
            let _ = writeln!(std::io::stderr(), "  {msg}: {:.1} s", t.elapsed().as_secs_f64());
        }
    }
}

/// Writes a line to stdout; a closed stdout (`ascdams run … | head`) is not an error.
fn say(line: &str) {
    let _ = writeln!(std::io::stdout(), "{line}");
}

fn known_epoch(cat: &Catalogue, catalogue: &Path, id: &str) -> Result<()> {
    if cat.epoch(id).is_none() {
        let known: Vec<_> = cat.epochs.iter().map(|e| e.id.as_str()).collect();
        anyhow::bail!("{}: no epoch '{id}' (epochs: {})", catalogue.display(), known.join(", "));
    }
    Ok(())
}

/// At most this many bytes of processed maps are held in memory for `run`'s
/// comparisons (about 85 M points); the rest are read back from their products.
const HOLD_BYTES: usize = 2 << 30;

/// Processes the epochs of `ids` (every epoch where empty). With `hold`, returns the
/// maps of the epochs processed, up to [`HOLD_BYTES`], for the comparisons that follow.
fn process(cat: &Catalogue, ids: &[String], out: &Path, (force, hold): (bool, bool), log: &StageLog) -> Result<Held> {
    let mut held = Held::new();
    let mut bytes = 0;
    for e in cat.epochs.iter().filter(|e| ids.is_empty() || ids.contains(&e.id)) {
        let Some(r) = ascdams::pipeline::process_epoch(cat, e, out, force, &|m| log.stage(m))? else {
            log.finish();
            say(&format!(
                "epoch {}: unchanged inputs and parameters, products reused -> {}",
                e.id,
                ascdams::products::epoch_dir(out, &e.id).display()
            ));
            continue;
        };
        log.finish();
        let c = &r.correction_report;
        say(&format!(
            "epoch {}: f_h {:.4}, f_e {:.4}, yaw {:.2}°, heading drift {:.2}°, DOM fit residual {:.2} m, {} points in {:.1} s -> {}",
            r.id,
            c.f_h,
            c.f_e,
            c.yaw_deg,
            c.heading_drift_deg,
            c.fit_residual_m,
            r.points,
            r.seconds,
            r.dir.display()
        ));
        let stages: Vec<String> = r.stage_seconds.iter().map(|(n, s)| format!("{n} {s:.1} s")).collect();
        say(&format!(
            "  stages: {}; recoloured {} of {} uncoloured points; DEM {} × {} cells of {} m",
            stages.join(", "),
            r.colour.recoloured,
            r.colour.recoloured + r.colour.still_uncoloured,
            r.dem.width,
            r.dem.height,
            r.dem.cell_m
        ));
        bytes += std::mem::size_of_val(&r.corrected_xyz[..]);
        if hold
            && bytes <= HOLD_BYTES
            && let Some(xyz) = ascdams::io::las::stored_xyz(&r.corrected_xyz)
        {
            held.insert(r.id, xyz);
        }
    }
    Ok(held)
}

fn compare(
    cat: &Catalogue,
    (from, to): (&str, &str),
    out: &Path,
    opts: &CompareOptions,
    held: &Held,
    log: &StageLog,
) -> Result<()> {
    let r = ascdams::pipeline::compare_and_report(cat, from, to, out, opts, held, &|m| log.stage(m))?;
    log.finish();
    let s = &r.summary;
    let how = if r.reused {
        "unchanged epochs and parameters, products reused".to_string()
    } else {
        format!("in {:.1} s", r.seconds)
    };
    say(&format!(
        "{from} -> {to}: stations {:.1}–{:.1} m; erosion {:.1} ± {:.1} m³, deposition {:.1} ± {:.1} m³, net {:+.1} ± {:.1} m³ (LoD {:.3} m); {} deposits, {} set apart as uncertain; alignment residual {:.3} m; {how} -> {}",
        s.station_range_m[0],
        s.station_range_m[1],
        s.erosion_m3,
        s.erosion_uncertainty_m3,
        s.deposition_m3,
        s.deposition_uncertainty_m3,
        s.net_m3,
        s.net_uncertainty_m3,
        s.lod_m,
        s.deposits.len(),
        match s.uncertain_bodies.len() {
            1 => "1 body".to_string(),
            n => format!("{n} bodies"),
        },
        s.alignment.median_residual_after_m,
        r.dir.display()
    ));
    Ok(())
}

fn export(cat: &Catalogue, id: &str, out: &Path, a: &ExportArgs, log: &StageLog) -> Result<()> {
    log.stage(&format!("epoch {id}: flow-model exports"));
    let r = ascdams::pipeline::export::export_epoch(cat, id, out, a.base_dem.as_deref(), a.cell_m, a.feather_m)?;
    log.finish();
    let s = &r.summary;
    say(&format!(
        "epoch {id}: flow DEM {} × {} cells of {} m ({} from the channel DEM{}){} -> {}",
        s.dem.width,
        s.dem.height,
        s.cell_m,
        s.channel_cells,
        s.base_dem.as_ref().map_or(String::new(), |b| format!(", the rest from {b}")),
        s.entrainment_from
            .as_ref()
            .map_or(", no entrainment depth (no comparison ends at this epoch)".to_string(), |c| format!(
                ", entrainment depth from {c}"
            )),
        r.dir.display()
    ));
    Ok(())
}

/// `run`: every epoch, every comparison, the site's report (and exports with a base DEM).
fn run_all(
    cat: &Catalogue,
    out: &Path,
    opts: &CompareOptions,
    exports: Option<&ExportArgs>,
    log: &StageLog,
) -> Result<PathBuf> {
    let held = process(cat, &[], out, (opts.force, true), log)?;
    let pairs: Vec<(String, String)> = cat.comparisons.iter().map(|c| (c.from.clone(), c.to.clone())).collect();
    for (a, b) in &pairs {
        compare(cat, (a, b), out, opts, &held, log)?;
    }
    if let Some(x) = exports {
        for e in &cat.epochs {
            export(cat, &e.id, out, x, log)?;
        }
    }
    let html = out.join(ascdams::products::REPORT_HTML);
    ascdams::report::write_report(cat, out, &html, &pairs).with_context(|| format!("writing {}", html.display()))?;
    say(&format!("report: {}", html.display()));
    Ok(html)
}

/// The demo's survey pair: the built-in synthetic pair, written once.
fn demo_survey(dir: &Path, log: &StageLog) -> Result<PathBuf> {
    let opts = SynthOptions::default();
    let stamp = dir.join("demo.json");
    let want = serde_json::json!({ "tool": env!("CARGO_PKG_VERSION"), "seed": opts.seed, "points": opts.epochs[0].survey.points });
    let catalogue = dir.join("catalogue.toml");
    let have: Option<serde_json::Value> =
        std::fs::read_to_string(&stamp).ok().and_then(|t| serde_json::from_str(&t).ok());
    if have.as_ref() == Some(&want) && Catalogue::load(&catalogue).is_ok() {
        say(&format!("demo survey pair already in {}", dir.display()));
        return Ok(catalogue);
    }
    let generated = synth::generate(dir, &opts, &|m| log.stage(m)).context("writing the demo survey pair")?;
    log.finish();
    ascdams::io::atomic::write_bytes(&stamp, want.to_string())?;
    say(&format!("demo survey pair written to {}", dir.display()));
    Ok(generated.catalogue)
}

fn run(cli: Cli) -> Result<ExitCode> {
    let log = StageLog::new(cli.quiet);
    let started = Instant::now();
    match cli.command {
        Command::Check { catalogue } => {
            let cat = Catalogue::load(&catalogue)?;
            let report = check::check_inputs(&cat);
            if report.ok() {
                say(&report.to_string());
                Ok(ExitCode::SUCCESS)
            } else {
                let _ = writeln!(std::io::stderr(), "{report}");
                Ok(ExitCode::from(1))
            }
        }
        Command::Process { catalogue, epochs, out, force } => {
            let cat = Catalogue::load(&catalogue)?;
            for id in &epochs {
                known_epoch(&cat, &catalogue, id)?;
            }
            let out = out.unwrap_or_else(|| cat.default_out_dir());
            let _lock = guard::preflight(&cat, &out, &epochs)?;
            process(&cat, &epochs, &out, (force, false), &log)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Compare { catalogue, from, to, out, force, clouds } => {
            let cat = Catalogue::load(&catalogue)?;
            for id in [&from, &to] {
                known_epoch(&cat, &catalogue, id)?;
            }
            let out = out.unwrap_or_else(|| cat.default_out_dir());
            guard::check_inputs_outside_products(&cat, &out)?;
            let _lock = guard::lock_output(&out)?;
            let opts = CompareOptions { force, full_clouds: clouds.full_clouds };
            compare(&cat, (&from, &to), &out, &opts, &Held::new(), &log)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Run { catalogue, out, force, clouds, export: x } => {
            let cat = Catalogue::load(&catalogue)?;
            let out = out.unwrap_or_else(|| cat.default_out_dir());
            let _lock = guard::preflight(&cat, &out, &[])?;
            let opts = CompareOptions { force, full_clouds: clouds.full_clouds };
            run_all(&cat, &out, &opts, x.base_dem.is_some().then_some(&x), &log)?;
            say(&format!("run finished in {:.1} s", started.elapsed().as_secs_f64()));
            Ok(ExitCode::SUCCESS)
        }
        Command::Demo { out } => {
            let catalogue = demo_survey(Path::new("surveys/demo"), &log)?;
            let cat = Catalogue::load(&catalogue)?;
            let _lock = guard::preflight(&cat, &out, &[])?;
            let x = ExportArgs { base_dem: None, cell_m: None, feather_m: 5.0 };
            let html = run_all(&cat, &out, &CompareOptions::default(), None, &log)?;
            for c in &cat.comparisons {
                export(&cat, &c.to, &out, &x, &log)?;
            }
            say(&format!("demo finished in {:.1} s: open {}", started.elapsed().as_secs_f64(), html.display()));
            Ok(ExitCode::SUCCESS)
        }
        Command::Export { catalogue, epoch, out, export: x } => {
            let cat = Catalogue::load(&catalogue)?;
            known_epoch(&cat, &catalogue, &epoch)?;
            let out = out.unwrap_or_else(|| cat.default_out_dir());
            guard::check_inputs_outside_products(&cat, &out)?;
            let _lock = guard::lock_output(&out)?;
            export(&cat, &epoch, &out, &x, &log)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::M3c2 {
            reference,
            compared,
            cores,
            core_spacing,
            normal_radius,
            cyl_radius,
            cyl_halflen,
            reg_error,
            orient,
            out,
            max_points,
        } => {
            use ascdams::pipeline::m3c2::{Cores, M3c2Job, Orient, run_m3c2};
            let orient = Orient::parse(&orient).map_err(anyhow::Error::msg)?;
            let cores = match (cores, core_spacing) {
                (Some(f), _) => Cores::File(f),
                (None, Some(s)) => Cores::Spacing(s),
                (None, None) => anyhow::bail!("give --cores FILE or --core-spacing M"),
            };
            let inputs = [Some(&reference), Some(&compared), if let Cores::File(f) = &cores { Some(f) } else { None }];
            for i in inputs.into_iter().flatten() {
                if guard::same_file(i, &out) {
                    anyhow::bail!("--out {} is an input: give another file", out.display());
                }
            }
            let job = M3c2Job {
                reference,
                compared,
                cores,
                normal_radii: normal_radius,
                cylinder_radius_m: cyl_radius,
                cylinder_half_length_m: cyl_halflen,
                registration_error_m: reg_error,
                orient,
                out: out.clone(),
                max_points,
            };
            log.stage("M3C2");
            let r = run_m3c2(&job, &|m| log.stage(m))?;
            log.finish();
            say(&format!(
                "M3C2: {} core points, {} with a distance ({} significant), median distance {:.4} m -> {}",
                r.cores,
                r.defined,
                r.significant,
                r.median_distance_m,
                out.display()
            ));
            Ok(ExitCode::SUCCESS)
        }
        Command::Dod { old, new, out, lod, sigma_old, sigma_new, confidence } => {
            use ascdams::pipeline::dod::{DodOptions, SigmaArg, run_dod};
            let _lock = guard::lock_output(&out)?;
            let o = DodOptions {
                lod_m: lod,
                sigma_old: sigma_old.as_deref().map(SigmaArg::parse),
                sigma_new: sigma_new.as_deref().map(SigmaArg::parse),
                confidence,
            };
            log.stage("DEM of difference");
            let r = run_dod(&old, &new, &out, &o)?;
            log.finish();
            let b = &r.budget;
            if b.resampled {
                say(&format!("{} was resampled (bilinear) onto the grid of {}", new.display(), old.display()));
            }
            if b.method == "min_lod" && b.lod_m == 0.0 && lod.is_none() {
                say("no level of detection given: the raw difference (give --lod, or --sigma-old and --sigma-new)");
            }
            say(&format!(
                "{} -> {}: erosion {:.2} ± {:.2} m³, deposition {:.2} ± {:.2} m³, net {:+.2} ± {:.2} m³ ({}, LoD {:.3} m; {} of {} cells below it) -> {}",
                old.display(),
                new.display(),
                b.erosion_m3,
                b.erosion_uncertainty_m3,
                b.deposition_m3,
                b.deposition_uncertainty_m3,
                b.net_m3,
                b.net_uncertainty_m3,
                b.method,
                b.lod_m,
                b.cells_below_lod,
                b.cells_compared,
                out.display()
            ));
            Ok(ExitCode::SUCCESS)
        }
        Command::Synth(args) => {
            let opts = synth_options(&args);
            if args.no_barometer && opts.end_point != EndPointMode::Xyz {
                anyhow::bail!(
                    "--no-barometer needs --end-point xyz: the vertical scale then comes from the end elevation"
                );
            }
            let generated = synth::generate(&args.out, &opts, &|m| log.stage(m)).context("synth failed")?;
            if args.plots {
                log.stage("plotting");
                synth::plots::plot_dom(&args.out.join("plots/dom.png"), &generated, &generated.dom)?;
                synth::plots::plot_sections(&args.out.join("plots/sections.png"), &generated)?;
            }
            log.finish();
            let points: Vec<String> = generated.surveys.iter().map(|s| s.map.len().to_string()).collect();
            say(&format!(
                "wrote {} ({} map points) in {:.1} s; catalogue {}",
                args.out.display(),
                points.join(" + "),
                started.elapsed().as_secs_f64(),
                generated.catalogue.display()
            ));
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// An error and its causes, each cause once: most of this crate's errors already
/// print their cause within their own message.
fn error_chain(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let msg = cause.to_string();
        if !text.contains(&msg) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&msg);
        }
    }
    text
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            let _ = writeln!(std::io::stderr(), "error: {}", error_chain(&e));
            ExitCode::from(1)
        }
    }
}
