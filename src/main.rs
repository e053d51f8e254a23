//! The `ascdams` command line: parses arguments and calls the library.

use anyhow::{Context, Result};
use ascdams::synth::{self, EndPointMode, MapFormat, SynthOptions, TrajectoryFormat};
use ascdams::{Catalogue, check};
use clap::{Args, Parser, Subcommand};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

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
    },
    /// Compare two processed epochs: alignment, matched sections, DoD, deposits, 3-D change.
    ///
    /// Aligns the later epoch onto the reference on stable ground, cuts both by the
    /// reference's section planes over their common chainage, differences them and
    /// their DEMs with levels of detection, finds and matches deposit bodies, and
    /// measures wall change (M3C2). Writes under OUT/comparisons/<from>__<to>/
    /// summary.json, sections.csv, deposits.csv, profiles.csv (and Parquet),
    /// dod.tif, dod_lod.tif, m3c2.laz and map_change.laz.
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
    },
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
    /// Orthophoto pixel size (m).
    #[arg(long, default_value_t = 1.0)]
    dom_pixel_m: f64,
    /// Weather drift of the barometer (Pa per hour).
    #[arg(long, default_value_t = 3.0, allow_hyphen_values = true)]
    weather_drift_pa_per_h: f64,
    /// Both epochs survey the first epoch's gully (a repeat survey: no true change).
    #[arg(long)]
    no_change: bool,
    /// Also write plots/dom.png and plots/sections.png.
    #[arg(long)]
    plots: bool,
}

fn synth_options(a: &SynthArgs) -> SynthOptions {
    let mut o = SynthOptions { seed: a.seed, ..SynthOptions::default() }.with_points(a.points);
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
    o
}

fn run(cli: Cli) -> Result<ExitCode> {
    let show = !cli.quiet && std::io::stderr().is_terminal();
    let started = Instant::now();
    let progress = move |msg: &str| {
        if show {
            eprintln!("[{:6.1} s] {msg}", started.elapsed().as_secs_f64());
        }
    };
    match cli.command {
        Command::Check { catalogue } => {
            let cat = Catalogue::load(&catalogue)?;
            let report = check::check_inputs(&cat);
            if report.ok() {
                println!("{report}");
                Ok(ExitCode::SUCCESS)
            } else {
                eprintln!("{report}");
                Ok(ExitCode::from(1))
            }
        }
        Command::Process { catalogue, epochs, out } => {
            let cat = Catalogue::load(&catalogue)?;
            for id in &epochs {
                if cat.epoch(id).is_none() {
                    let known: Vec<_> = cat.epochs.iter().map(|e| e.id.as_str()).collect();
                    anyhow::bail!("{}: no epoch '{id}' (epochs: {})", catalogue.display(), known.join(", "));
                }
            }
            let out = out.unwrap_or_else(|| cat.default_out_dir());
            for e in cat.epochs.iter().filter(|e| epochs.is_empty() || epochs.contains(&e.id)) {
                let r = ascdams::pipeline::process_epoch(&cat, e, &out, &progress)?;
                let c = &r.correction.report;
                println!(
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
                );
                let stages: Vec<String> = r.stage_seconds.iter().map(|(n, s)| format!("{n} {s:.1} s")).collect();
                println!(
                    "  stages: {}; recoloured {} of {} uncoloured points; DEM {} × {} cells of {} m",
                    stages.join(", "),
                    r.colour.recoloured,
                    r.colour.recoloured + r.colour.still_uncoloured,
                    r.dem.width,
                    r.dem.height,
                    r.dem.cell_m
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Compare { catalogue, from, to, out } => {
            let cat = Catalogue::load(&catalogue)?;
            for id in [&from, &to] {
                if cat.epoch(id).is_none() {
                    let known: Vec<_> = cat.epochs.iter().map(|e| e.id.as_str()).collect();
                    anyhow::bail!("{}: no epoch '{id}' (epochs: {})", catalogue.display(), known.join(", "));
                }
            }
            let out = out.unwrap_or_else(|| cat.default_out_dir());
            let r = ascdams::pipeline::compare::compare_epochs(&cat, &from, &to, &out, &progress)?;
            let s = &r.summary;
            println!(
                "{from} -> {to}: stations {:.1}–{:.1} m; erosion {:.1} ± {:.1} m³, deposition {:.1} ± {:.1} m³, net {:+.1} ± {:.1} m³ (LoD {:.3} m); {} deposits; alignment residual {:.3} m; in {:.1} s -> {}",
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
                s.alignment.median_residual_after_m,
                r.seconds,
                r.dir.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Synth(args) => {
            let opts = synth_options(&args);
            if args.no_barometer && opts.end_point != EndPointMode::Xyz {
                anyhow::bail!(
                    "--no-barometer needs --end-point xyz: the vertical scale then comes from the end elevation"
                );
            }
            let generated = synth::generate(&args.out, &opts, &progress).context("synth failed")?;
            if args.plots {
                progress("plotting");
                synth::plots::plot_dom(&args.out.join("plots/dom.png"), &generated, &generated.dom)?;
                synth::plots::plot_sections(&args.out.join("plots/sections.png"), &generated)?;
            }
            let points: Vec<String> = generated.surveys.iter().map(|s| s.map.len().to_string()).collect();
            println!(
                "wrote {} ({} map points) in {:.1} s; catalogue {}",
                args.out.display(),
                points.join(" + "),
                started.elapsed().as_secs_f64(),
                generated.catalogue.display()
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
