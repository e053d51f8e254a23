//! `process`: runs each epoch through the stages and writes its products
//! (contract section 3). Reading and writing happen here; the stages work in memory.
//!
//! Stages: DBADC deviation correction (`correction.json`, `trajectory.csv`,
//! `map_corrected.laz`, `correction.png`), WEVG smoothing and colouring
//! (`map_smoothed.laz`), cross sections (`sections.{parquet,csv}`,
//! `section_stations.{parquet,csv}`, `section_<station>.png` at named stations)
//! and the floor DEM (`dem.tif`, `dem.asc`, `hillshade.png`).
//! Every product is written atomically and only after every stage has succeeded,
//! so a failed epoch leaves nothing new.

pub mod compare;
pub mod dod;
pub mod export;
pub mod figures;
pub mod guard;
pub mod m3c2;
pub mod reuse;
pub mod tables;

use crate::catalogue::{Catalogue, Epoch};
use crate::chainage::Chainage;
use crate::cloud::PointCloud;
use crate::colour::{self, ColourParams, ColourStats};
use crate::correct::{self, CorrectError, Correction};
use crate::dem::{self, DemParams};
use crate::io::barometer::{Barometer, read_barometer};
use crate::io::las::{LasWriteOptions, write_las};
use crate::io::raster::{read_dom, same_crs};
use crate::io::raster::{write_ascii_grid, write_geotiff};
use crate::io::table::{write_csv, write_parquet};
use crate::io::trajectory::{Trajectory, read_trajectory, write_trajectory_csv};
use crate::io::{self, IoError, atomic};
use crate::params::Params;
use crate::products::{CORRECTION_JSON, EPOCH_JSON, MAP_CORRECTED, MAP_SMOOTHED, TRAJECTORY_SMOOTHED};
use crate::products::{EpochSummary, epoch_dir};
use crate::raster::Gray;
use crate::raster::Grid;
use crate::sections::{self, Section, SectionParams};
use crate::smooth::{self, WevgParams};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A failure of one epoch's processing, naming the epoch and the file at fault.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("epoch {epoch}: {source}")]
    Io { epoch: String, source: IoError },
    #[error("epoch {epoch}: {}: {source}", file.display())]
    Correct { epoch: String, file: PathBuf, source: CorrectError },
    #[error("epoch {epoch} is not processed ({} is missing): run `ascdams process CATALOGUE --epoch {epoch}` first", file.display())]
    NotProcessed { epoch: String, file: PathBuf },
    #[error("{}: {detail}", catalogue.display())]
    Refused { catalogue: PathBuf, detail: String },
    #[error("{}: {source}", catalogue.display())]
    Change { catalogue: PathBuf, source: crate::change::ChangeError },
    #[error("epoch {epoch}: {}: the orthophoto's CRS is not the site's ({crs}): reproject it with `gdalwarp -t_srs {crs}`", file.display())]
    DomCrs { epoch: String, file: PathBuf, crs: String },
}

/// What processing one epoch produced.
#[derive(Debug, Clone)]
pub struct EpochOutput {
    pub id: String,
    pub dir: PathBuf,
    /// What `correction.json` holds.
    pub correction_report: correct::CorrectionReport,
    pub points: usize,
    pub colour: ColourStats,
    pub dem: Grid,
    pub sections: Vec<Section>,
    pub seconds: f64,
    /// Seconds per stage, in order.
    pub stage_seconds: Vec<(&'static str, f64)>,
    /// The corrected map's coordinates (as computed: [`io::las::stored_xyz`] gives
    /// them as `map_corrected.laz` stores them, for [`compare::Held`]).
    pub corrected_xyz: Vec<[f64; 3]>,
}

/// `compare` as the commands run it: the comparison's products
/// ([`compare::compare_epochs`]), its `report.html` made from them, then the record
/// that lets a later run reuse both.
pub fn compare_and_report(
    cat: &Catalogue,
    from: &str,
    to: &str,
    out: &Path,
    opts: &compare::CompareOptions,
    held: &compare::Held,
    progress: &dyn Fn(&str),
) -> Result<compare::CompareOutput, PipelineError> {
    let r = compare::compare_held(cat, (from, to), out, opts, held, progress)?;
    let io_err = |source| PipelineError::Io { epoch: from.into(), source };
    let html = r.dir.join(crate::products::REPORT_HTML);
    if !r.reused || !html.exists() {
        let pair = [(from.to_string(), to.to_string())];
        crate::report::write_report(cat, out, &html, &pair).map_err(io_err)?;
    }
    if let Some(key) = &r.key {
        reuse::record(&r.dir, key).map_err(io_err)?;
    }
    Ok(r)
}

/// What an epoch's products are made from: its input files, its parameters, the
/// referred points and the site's CRS.
pub fn epoch_key(cat: &Catalogue, e: &Epoch) -> Result<reuse::Key, IoError> {
    let mut inputs: Vec<(&str, &Path)> = vec![("map", &e.map)];
    if let Some(t) = &e.trajectory {
        inputs.push(("trajectory", t));
    }
    if let Some(d) = &e.dom {
        inputs.push(("dom", d));
    }
    if let Some(b) = &e.barometer {
        inputs.push(("barometer", b));
    }
    let mut params = serde_json::json!({
        "date": e.date.to_string(),
        "start": e.start,
        "end": e.end.map(|p| (p.xy, p.z)),
        "crs": cat.site.crs_wkt,
        "params": e.params,
    });
    if e.georeferenced {
        params["georeferenced"] = serde_json::Value::Bool(true);
    }
    if e.start_accuracy_m > 0.0 {
        params["start_accuracy_m"] = e.start_accuracy_m.into();
    }
    if !e.control.is_empty() {
        params["control"] = e.control.iter().map(|c| format!("{c:?}")).collect::<Vec<_>>().into();
    }
    reuse::Key::new(&inputs, params)
}

/// An epoch's inputs, read and checked: what its stages start from.
pub struct EpochInputs {
    /// None for a georeferenced epoch without one.
    pub trajectory: Option<Trajectory>,
    pub barometer: Option<Barometer>,
    /// The orthophoto as the grey image DBADC fits the channel on (none for a
    /// georeferenced epoch without one).
    pub dom: Option<Gray>,
    pub map: PointCloud,
    /// What reading the map dropped or ignored, in words (none for most maps).
    pub notes: Vec<String>,
}

/// Reads an epoch's trajectory, barometer, orthophoto and map, refusing an
/// orthophoto in another CRS than the site's and an empty map.
pub fn read_inputs(cat: &Catalogue, e: &Epoch) -> Result<EpochInputs, PipelineError> {
    let io_err = |source| PipelineError::Io { epoch: e.id.clone(), source };
    // the map (decompressed on the pool) beside the rest (mostly one core's work)
    let (map, rest) = beside(
        || io::read_map_noted(&e.map),
        || -> Result<_, PipelineError> {
            let trajectory = e.trajectory.as_deref().map(read_trajectory).transpose().map_err(io_err)?;
            let barometer = e.barometer.as_deref().map(read_barometer).transpose().map_err(io_err)?;
            let dom = match &e.dom {
                Some(path) => {
                    let dom = read_dom(path).map_err(io_err)?;
                    if !same_crs(dom.info.crs_wkt.as_deref().unwrap_or(""), &cat.site.crs_wkt) {
                        return Err(PipelineError::DomCrs {
                            epoch: e.id.clone(),
                            file: path.clone(),
                            crs: cat.site.crs.clone(),
                        });
                    }
                    Some(dom.gray())
                }
                None => None,
            };
            Ok((trajectory, barometer, dom))
        },
    );
    let (trajectory, barometer, dom) = rest?;
    let (map, notes) = map.map_err(io_err)?;
    if map.is_empty() {
        return Err(io_err(IoError::Content { path: e.map.clone(), detail: "the map has no points".into() }));
    }
    let notes = notes.into_iter().map(|n| format!("{}: {n}", e.map.display())).collect();
    Ok(EpochInputs { trajectory, barometer, dom, map, notes })
}

impl EpochInputs {
    /// Fits the DBADC correction; an error names the input file at fault. None for
    /// a georeferenced epoch without a trajectory: nothing to correct, no path.
    pub fn correct(&self, cat: &Catalogue, e: &Epoch) -> Result<Option<Correction>, PipelineError> {
        let Some(trajectory) = &self.trajectory else {
            assert!(e.georeferenced, "the catalogue gives a DBADC epoch its trajectory");
            return Ok(None);
        };
        let fitted = match (e.georeferenced, &self.dom, e.start) {
            (true, _, _) => correct::identity(trajectory, &e.params),
            (false, Some(dom), Some(start)) => correct::fit_correction(&correct::Inputs {
                dom,
                trajectory,
                barometer: self.barometer.as_ref(),
                start,
                end: e.end,
                start_sigma_m: e.start_accuracy_m,
                control: &e.control,
                map: Some(&self.map),
                params: &e.params,
            }),
            _ => unreachable!("the catalogue gives a DBADC epoch its orthophoto and start"),
        };
        let traj_file = e.trajectory.as_ref().expect("read above");
        fitted.map(Some).map_err(|err| {
            let file = match &err {
                CorrectError::TooFewKeyframes { .. }
                | CorrectError::FlatTrajectory { .. }
                | CorrectError::NoTrajectoryTimes => traj_file,
                CorrectError::BarometerNoOverlap { .. } | CorrectError::BarometerUncovered { .. } => {
                    e.barometer.as_ref().unwrap_or(traj_file)
                }
                CorrectError::NoVerticalReference
                | CorrectError::ControlNoTimes { .. }
                | CorrectError::ControlOffWalk { .. } => &cat.path,
                _ => e.dom.as_ref().unwrap_or(&cat.path),
            };
            PipelineError::Correct { epoch: e.id.clone(), file: file.clone(), source: err }
        })
    }
}

/// Runs `parallel` (on the thread pool) and `serial` (mostly one core's work, on a
/// thread of its own) at once. As a job of the pool, `serial` would be held up: a
/// pool thread that waits inside it (on polars' own pool, which writes the tables)
/// takes the pool's other work meanwhile, and returns only once that is done.
pub fn beside<A: Send, B: Send>(parallel: impl FnOnce() -> A + Send, serial: impl FnOnce() -> B + Send) -> (A, B) {
    std::thread::scope(|s| {
        let b = s.spawn(serial);
        let a = parallel();
        (a, b.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
    })
}

/// The stations an epoch is cut at along its corrected trajectory, and the named
/// stations that lie beyond it.
pub fn section_stations(corr: &Correction, params: &Params) -> (Vec<sections::Station>, Vec<f64>) {
    sections::stations(&Chainage::new(&corr.smooth_corrected), &SectionParams::from(params))
}

/// Processes one epoch and writes its products under `out/epochs/<id>/`, unless
/// they are there already from the same inputs and parameters (and not `force`):
/// then `None`.
pub fn process_epoch(
    cat: &Catalogue,
    e: &Epoch,
    out: &Path,
    force: bool,
    progress: &dyn Fn(&str),
) -> Result<Option<EpochOutput>, PipelineError> {
    let started = Instant::now();
    let io_err = |source| PipelineError::Io { epoch: e.id.clone(), source };
    let dir = epoch_dir(out, &e.id);
    progress(&format!("epoch {}: hashing inputs", e.id));
    let key = epoch_key(cat, e).map_err(io_err)?;
    if !force && reuse::fresh(&dir, &key) {
        return Ok(None);
    }
    progress(&format!("epoch {}: reading inputs", e.id));
    let inputs = read_inputs(cat, e)?;
    for n in &inputs.notes {
        progress(&format!("epoch {}: {n}", e.id));
    }
    let points = inputs.map.len();
    match &inputs.trajectory {
        Some(t) => progress(&format!("epoch {}: DBADC correction ({} keyframes, {points} points)", e.id, t.len())),
        None => progress(&format!("epoch {}: georeferenced, no trajectory: taken as it is ({points} points)", e.id)),
    }
    let corr = inputs.correct(cat, e)?;
    let EpochInputs { dom: gray, trajectory: traj, map, notes, .. } = inputs;
    // an epoch without a trajectory (georeferenced) is taken as it is: no units, no
    // chainage of its own, no sections
    let (corrected_traj, corrected_map) = match (&corr, &traj) {
        (Some(corr), Some(traj)) => {
            let m = corr.correct_map(&map).map_err(|source| PipelineError::Correct {
                epoch: e.id.clone(),
                file: e.map.clone(),
                source,
            })?;
            // the uncorrected map is not needed again: its memory goes to WEVG
            drop(map);
            (corr.correct_trajectory(traj), m)
        }
        _ => (Trajectory { time: None, xyz: Vec::new() }, map),
    };
    dem::check_size(&corrected_map, &DemParams::from(&e.params))
        .map_err(|detail| io_err(IoError::Content { path: cat.path.clone(), detail }))?;
    let mut stage_seconds = vec![("DBADC", started.elapsed().as_secs_f64())];
    let mut lap = Instant::now();
    let mut tick = |name: &'static str| {
        stage_seconds.push((name, lap.elapsed().as_secs_f64()));
        lap = Instant::now();
    };

    progress(&format!("epoch {}: WEVG smoothing", e.id));
    let smoothed = smooth::wevg(&corrected_map, &WevgParams::from(&e.params));
    tick("WEVG");
    progress(&format!("epoch {}: colouring", e.id));
    let (smoothed, colour_stats) = colour::recolour(smoothed, &ColourParams::from(&e.params));
    tick("colouring");
    let path = Chainage::new(corr.as_ref().map_or(&[][..], |c| &c.smooth_corrected));
    let sp = SectionParams::from(&e.params);
    let (stations, beyond) = corr.as_ref().map_or((Vec::new(), Vec::new()), |c| section_stations(c, &e.params));
    if !beyond.is_empty() {
        progress(&format!(
            "epoch {}: named stations {beyond:?} lie beyond the trajectory's {:.1} m and are not cut",
            e.id,
            path.length()
        ));
    }
    progress(&format!("epoch {}: {} cross sections", e.id, stations.len()));
    let sections = sections::cut_epoch(&corrected_map.xyz, path.vertices(), &stations, &sp);
    tick("sections");
    progress(&format!("epoch {}: DEM at {} m", e.id, e.params.dem_cell_m));
    // from the corrected points: the cell's own floor fit averages their noise, and
    // WEVG's elastic voxels, which straddle a low notch's floor and roof, would lift
    // the floor under an overhang
    let dem_grid = dem::grid(&corrected_map, &DemParams::from(&e.params));
    tick("DEM");

    progress(&format!("epoch {}: writing products", e.id));
    reuse::invalidate(&dir).map_err(io_err)?;
    let report = match &corr {
        Some(c) => c.report.clone(),
        None => correct::georeferenced_report(None, 0, &e.params),
    };
    let json = serde_json::to_string_pretty(&report).expect("report serialises");
    let write = |name: &str, text: &str| atomic::write_bytes(&dir.join(name), text);
    // the two maps (LAZ, compressed in parallel chunks) beside the other products,
    // which are mostly one core's work: that core would idle after the maps
    let las_opts = LasWriteOptions { point_format: None, crs_wkt: Some(cat.site.crs_wkt.clone()) };
    let (maps, rest) = beside(
        || {
            rayon::join(
                || write_las(&dir.join(MAP_CORRECTED), &corrected_map, &las_opts),
                || write_las(&dir.join(MAP_SMOOTHED), &smoothed, &las_opts),
            )
        },
        || -> Result<Vec<String>, IoError> {
            // the tables first: polars writes them on its own threads, while what
            // runs on the pool (the hillshade) would wait for the maps
            write_trajectory_csv(&dir.join("trajectory.csv"), &corrected_traj)?;
            write_csv(&dir.join(TRAJECTORY_SMOOTHED), &mut tables::path_table(&path))?;
            for (name, mut df) in [
                ("sections", tables::section_points(&sections)),
                ("section_stations", tables::section_stations(&sections)),
            ] {
                write_parquet(&dir.join(format!("{name}.parquet")), &mut df)?;
                write_csv(&dir.join(format!("{name}.csv")), &mut df)?;
            }
            if let (Some(gray), Some(corr), Some(traj)) = (&gray, &corr, &traj) {
                figures::plot_correction(&dir.join("correction.png"), gray, corr, traj, &corrected_traj, &e.id)?;
            }
            write_geotiff(&dir.join("dem.tif"), &dem_grid, &cat.site.crs_wkt)?;
            write_ascii_grid(&dir.join("dem.asc"), &dem_grid, &cat.site.crs_wkt)?;
            figures::write_hillshade(&dir.join("hillshade.png"), &dem_grid)?;
            let mut plotted = Vec::new();
            for sec in sections.iter().filter(|s| s.station.named) {
                let name = format!("section_{:.1}.png", sec.station.station_m);
                figures::plot_section(&dir.join(&name), sec, &e.id)?;
                plotted.push(name);
            }
            Ok(plotted)
        },
    );
    maps.0.map_err(io_err)?;
    maps.1.map_err(io_err)?;
    let plotted = rest.map_err(io_err)?;
    figures::remove_stale_plots(&dir, "section_", &plotted);
    write(CORRECTION_JSON, &json).map_err(io_err)?;
    let summary = EpochSummary {
        id: e.id.clone(),
        date: e.date.to_string(),
        points: corrected_map.len(),
        path_length_m: corr.is_some().then(|| path.length()),
        colour: colour_stats,
        dem: dem::stats(&dem_grid),
        sections: sections.len(),
        named_sections: sections.iter().filter(|s| s.station.named).map(|s| s.station.station_m).collect(),
        stations_not_cut: beyond,
        input_notes: notes,
    };
    write(EPOCH_JSON, &serde_json::to_string_pretty(&summary).expect("summary serialises")).map_err(io_err)?;
    reuse::record(&dir, &key).map_err(io_err)?;
    Ok(Some(EpochOutput {
        id: e.id.clone(),
        dir,
        points: corrected_map.len(),
        correction_report: report,
        colour: colour_stats,
        dem: dem_grid,
        sections,
        seconds: started.elapsed().as_secs_f64(),
        stage_seconds,
        corrected_xyz: corrected_map.xyz,
    }))
}
