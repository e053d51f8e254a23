//! `process`: runs each epoch through the stages and writes its products
//! (contract section 3). Reading and writing happen here; the stages work in memory.
//!
//! Stages: DBADC deviation correction (`correction.json`, `trajectory.csv`,
//! `map_corrected.laz`, `correction.png`), WEVG smoothing and colouring
//! (`map_smoothed.laz`) and the floor DEM (`dem.tif`, `dem.asc`, `hillshade.png`).
//! Every product is written atomically and only after every stage has succeeded,
//! so a failed epoch leaves nothing new.

use crate::catalogue::{Catalogue, Epoch};
use crate::colour::{self, ColourParams, ColourStats};
use crate::correct::{self, CorrectError, Correction, channel::Gray};
use crate::dem::{self, DemParams};
use crate::io::las::{LasWriteOptions, write_las};
use crate::io::raster::{Grid, write_ascii_grid, write_geotiff};
use crate::io::raster::{read_dom, same_crs};
use crate::io::trajectory::{read_trajectory, write_trajectory_csv};
use crate::io::{self, IoError, atomic, barometer::read_barometer};
use crate::plot::{err, legend_upper_left, map_chart, write_png};
use crate::smooth::{self, WevgParams};
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A failure of one epoch's processing, naming the epoch and the file at fault.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("epoch {epoch}: {source}")]
    Io { epoch: String, source: IoError },
    #[error("epoch {epoch}: {}: {source}", file.display())]
    Correct { epoch: String, file: PathBuf, source: CorrectError },
    #[error("epoch {epoch}: {}: the orthophoto's CRS is not the site's ({crs}): reproject it with `gdalwarp -t_srs {crs}`", file.display())]
    DomCrs { epoch: String, file: PathBuf, crs: String },
}

/// What processing one epoch produced.
#[derive(Debug, Clone)]
pub struct EpochOutput {
    pub id: String,
    pub dir: PathBuf,
    pub correction: Correction,
    pub points: usize,
    pub colour: ColourStats,
    pub dem: Grid,
    pub seconds: f64,
    /// Seconds per stage, in order.
    pub stage_seconds: Vec<(&'static str, f64)>,
}

/// The folder of an epoch's products.
pub fn epoch_dir(out: &Path, id: &str) -> PathBuf {
    out.join("epochs").join(id)
}

/// Processes one epoch and writes its products under `out/epochs/<id>/`.
pub fn process_epoch(
    cat: &Catalogue,
    e: &Epoch,
    out: &Path,
    progress: &dyn Fn(&str),
) -> Result<EpochOutput, PipelineError> {
    let started = Instant::now();
    let io_err = |source| PipelineError::Io { epoch: e.id.clone(), source };
    let stage_err = |file: &Path| {
        let (epoch, file) = (e.id.clone(), file.to_path_buf());
        move |source| PipelineError::Correct { epoch, file, source }
    };
    progress(&format!("epoch {}: reading inputs", e.id));
    let traj = read_trajectory(&e.trajectory).map_err(io_err)?;
    let baro = e.barometer.as_deref().map(read_barometer).transpose().map_err(io_err)?;
    let dom = read_dom(&e.dom).map_err(io_err)?;
    if !same_crs(dom.info.crs_wkt.as_deref().unwrap_or(""), &cat.site.crs_wkt) {
        return Err(PipelineError::DomCrs { epoch: e.id.clone(), file: e.dom.clone(), crs: cat.site.crs.clone() });
    }
    let gray = Gray::from_bands(dom.info.width, dom.info.height, dom.info.geotransform, &dom.bands);
    let map = io::read_map(&e.map).map_err(io_err)?;
    if map.is_empty() {
        return Err(io_err(IoError::Content { path: e.map.clone(), detail: "the map has no points".into() }));
    }

    progress(&format!("epoch {}: DBADC correction ({} keyframes, {} points)", e.id, traj.len(), map.len()));
    let inputs = correct::Inputs {
        dom: &gray,
        trajectory: &traj,
        barometer: baro.as_ref(),
        start: e.start,
        end: e.end,
        params: &e.params,
    };
    let corr = correct::fit_correction(&inputs).map_err(|err| {
        let file = match &err {
            CorrectError::TooFewKeyframes { .. }
            | CorrectError::FlatTrajectory { .. }
            | CorrectError::NoTrajectoryTimes => &e.trajectory,
            CorrectError::BarometerNoOverlap { .. } => e.barometer.as_ref().unwrap_or(&e.trajectory),
            CorrectError::NoVerticalReference => &cat.path,
            _ => &e.dom,
        };
        stage_err(file)(err)
    })?;
    let corrected_traj = corr.correct_trajectory(&traj);
    let corrected_map = corr.correct_map(&map).map_err(stage_err(&e.map))?;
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
    let (smoothed, colour_stats) = colour::recolour(
        &smoothed,
        &ColourParams {
            k: e.params.colour_k,
            max_distance_m: e.params.colour_max_distance_m,
            drop_uncoloured: e.params.drop_uncoloured,
        },
    );
    tick("colouring");
    progress(&format!("epoch {}: DEM at {} m", e.id, e.params.dem_cell_m));
    // from the corrected points: the cell's own floor fit averages their noise, and
    // WEVG's elastic voxels, which straddle a low notch's floor and roof, would lift
    // the floor under an overhang
    let dem_grid = dem::grid(&corrected_map, &DemParams { cell_m: e.params.dem_cell_m, fill_m: e.params.dem_fill_m });
    tick("DEM");

    progress(&format!("epoch {}: writing products", e.id));
    let dir = epoch_dir(out, &e.id);
    let json = serde_json::to_string_pretty(&corr.report).expect("report serialises");
    let write = |name: &str, text: &str| {
        atomic::write_atomic(&dir.join(name), |tmp| std::fs::write(tmp, text).map_err(|err| IoError::os(tmp, err)))
    };
    write_trajectory_csv(&dir.join("trajectory.csv"), &corrected_traj).map_err(io_err)?;
    write_las(
        &dir.join("map_corrected.laz"),
        &corrected_map,
        &LasWriteOptions { point_format: None, crs_wkt: Some(cat.site.crs_wkt.clone()) },
    )
    .map_err(io_err)?;
    plot_correction(&dir.join("correction.png"), &gray, &corr, &traj, &corrected_traj, &e.id).map_err(io_err)?;
    let las_opts = LasWriteOptions { point_format: None, crs_wkt: Some(cat.site.crs_wkt.clone()) };
    write_las(&dir.join("map_smoothed.laz"), &smoothed, &las_opts).map_err(io_err)?;
    write_geotiff(&dir.join("dem.tif"), &dem_grid, &cat.site.crs_wkt).map_err(io_err)?;
    write_ascii_grid(&dir.join("dem.asc"), &dem_grid, &cat.site.crs_wkt).map_err(io_err)?;
    write_hillshade(&dir.join("hillshade.png"), &dem_grid).map_err(io_err)?;
    write("correction.json", &json).map_err(io_err)?;
    Ok(EpochOutput {
        id: e.id.clone(),
        dir,
        points: corrected_map.len(),
        correction: corr,
        colour: colour_stats,
        dem: dem_grid,
        seconds: started.elapsed().as_secs_f64(),
        stage_seconds,
    })
}

/// `hillshade.png`: the DEM's hillshade, one pixel a cell, for people to look at.
fn write_hillshade(path: &Path, g: &Grid) -> io::Result<()> {
    let shade = dem::hillshade(g);
    let img = image::GrayImage::from_raw(g.width as u32, g.height as u32, shade).expect("one value a cell");
    atomic::write_atomic(path, |tmp| {
        img.save_with_format(tmp, image::ImageFormat::Png).map_err(|err| IoError::content(path, format!("PNG: {err}")))
    })
}

/// `correction.png`: the DOM, its channel centreline, the raw trajectory after the
/// yaw and translation only, and the corrected trajectory.
fn plot_correction(
    path: &Path,
    dom: &Gray,
    corr: &Correction,
    raw: &crate::io::trajectory::Trajectory,
    corrected: &crate::io::trajectory::Trajectory,
    id: &str,
) -> io::Result<()> {
    let rot = corr.sim.yaw;
    let o = corr.origin;
    let raw_xy: Vec<(f64, f64)> = raw
        .xyz
        .iter()
        .map(|q| {
            let (dx, dy) = (q[0] - o[0], q[1] - o[1]);
            (corr.start[0] + rot.cos() * dx - rot.sin() * dy, corr.start[1] + rot.sin() * dx + rot.cos() * dy)
        })
        .collect();
    let cor_xy: Vec<(f64, f64)> = corrected.xyz.iter().map(|p| (p[0], p[1])).collect();
    let mut b = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
    for &(x, y) in raw_xy.iter().chain(&cor_xy) {
        b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
    }
    let pad = 0.05 * (b[2] - b[0]).max(b[3] - b[1]) + 30.0;
    let (x0, x1, y0, y1) = (b[0] - pad, b[2] + pad, b[1] - pad, b[3] + pad);
    let aspect = (y1 - y0) / (x1 - x0);
    write_png(path, (1200, (1200.0 * aspect).clamp(500.0, 1600.0) as u32 + 60), |root| {
        let mut chart = map_chart(root, &format!("Epoch {id}: DBADC correction over the orthophoto"), x0..x1, y0..y1)?;
        let g = dom.geotransform;
        let step = ((x1 - x0) / 600.0 / g[1]).ceil().max(1.0) as usize;
        let mut cells = Vec::new();
        for r in (0..dom.height).step_by(step) {
            for c in (0..dom.width).step_by(step) {
                let [x, y] = dom.world_of(c, r);
                if x < x0 || x > x1 || y < y0 || y > y1 {
                    continue;
                }
                let v = dom.data[r * dom.width + c].clamp(0.0, 255.0) as u8;
                let h = step as f64 * g[1] / 2.0;
                cells.push(Rectangle::new([(x - h, y + h), (x + h, y - h)], RGBColor(v, v, v).filled()));
            }
        }
        chart.draw_series(cells).map_err(err)?;
        let cl: Vec<(f64, f64)> = corr.centreline.iter().map(|p| (p[0], p[1])).collect();
        type Series<'a> = (&'a str, Vec<(f64, f64)>, RGBColor, u32);
        let series: [Series; 3] = [
            ("DOM channel centreline", cl, BLUE, 2),
            ("raw SLAM trajectory, yaw and translation only", raw_xy, RED, 2),
            ("corrected trajectory", cor_xy, RGBColor(255, 170, 0), 2),
        ];
        for (label, pts, colour, width) in series {
            chart
                .draw_series(LineSeries::new(pts, colour.stroke_width(width)))
                .map_err(err)?
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(width)));
        }
        legend_upper_left(&mut chart)
    })
}
