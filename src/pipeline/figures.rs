//! The figures of an epoch's products: PNGs for people to look at.

use crate::correct::Correction;
use crate::dem;
use crate::io::trajectory::Trajectory;
use crate::io::{self, IoError, atomic};
use crate::plot::{diverging, draw_dom, err, legend_upper_left, map_chart, metric_chart, write_png};
use crate::raster::Gray;
use crate::raster::Grid;
use crate::sections::Section;
use plotters::prelude::*;
use std::path::Path;

/// Removes the PNGs in `dir` named `<prefix>…` that are not in `keep`: plots of
/// stations an earlier run drew and this one does not would be taken for this run's.
pub fn remove_stale_plots(dir: &Path, prefix: &str, keep: &[String]) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with(prefix) && name.ends_with(".png") && !keep.contains(&name) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// `hillshade.png`: the DEM's hillshade, one pixel a cell, for people to look at.
pub fn write_hillshade(path: &Path, g: &Grid) -> io::Result<()> {
    let shade = dem::hillshade(g);
    let img = image::GrayImage::from_raw(g.width as u32, g.height as u32, shade).expect("one value a cell");
    atomic::write_atomic(path, |tmp| {
        img.save_with_format(tmp, image::ImageFormat::Png).map_err(|err| IoError::content(path, format!("PNG: {err}")))
    })
}

/// `correction.png`: the DOM, its channel centreline, the raw trajectory after the
/// yaw and translation only, and the corrected trajectory.
pub fn plot_correction(
    path: &Path,
    dom: &Gray,
    corr: &Correction,
    raw: &Trajectory,
    corrected: &Trajectory,
    id: &str,
) -> io::Result<()> {
    let rot = corr.warp.yaw();
    let o = corr.origin;
    let raw_xy: Vec<(f64, f64)> = raw
        .xyz
        .iter()
        .map(|q| {
            let d = crate::geom::rotate(rot, [q[0] - o[0], q[1] - o[1]]);
            (corr.start[0] + d[0], corr.start[1] + d[1])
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
        draw_dom(&mut chart, dom, [x0, x1, y0, y1])?;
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

/// `section_<station>.png`: a cross section's raw projected points and its
/// reconstructed profile (as the paper's Figure 7), with the flow level and the
/// section's measurements.
pub fn plot_section(path: &Path, sec: &Section, id: &str) -> io::Result<()> {
    let m = &sec.metrics;
    let mut b = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
    for p in sec.raw.iter().chain(&sec.profile) {
        b = [b[0].min(p[0]), b[1].min(p[1]), b[2].max(p[0]), b[3].max(p[1])];
    }
    if b[0] > b[2] {
        b = [-1.0, -1.0, 1.0, 1.0];
    }
    let pad = 0.04 * (b[2] - b[0]).max(b[3] - b[1]) + 0.5;
    let (x0, x1, y0, y1) = (b[0] - pad, b[2] + pad, b[1] - pad, b[3] + pad);
    // metres the same on both axes, within reason
    let height = (1200.0 * (y1 - y0) / (x1 - x0)).clamp(450.0, 1100.0) as u32 + 90;
    let fmt = |v: Option<f64>, unit: &str| v.map_or("n/a".to_string(), |v| format!("{v:.2} {unit}"));
    write_png(path, (1200, height), |root| {
        let caption = format!("Epoch {id}: cross section at station {:.1} m", sec.station.station_m);
        let mut chart =
            metric_chart(root, &caption, (x0..x1, "offset, left of travel (m)"), (y0..y1, "elevation (m)"))?;
        let grey = RGBColor(120, 120, 120);
        chart
            .draw_series(sec.raw.iter().map(|p| Circle::new((p[0], p[1]), 1, grey.filled())))
            .map_err(err)?
            .label(format!("raw projected points ({})", sec.raw.len()))
            .legend(move |(x, y)| Circle::new((x + 10, y), 3, grey.filled()));
        let line: Vec<(f64, f64)> = sec.profile.iter().map(|p| (p[0], p[1])).collect();
        chart
            .draw_series(LineSeries::new(line, RED.stroke_width(2)))
            .map_err(err)?
            .label("reconstructed profile (2-D WEVG, ordered, densified)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
        if let Some(level) = m.area_level_m {
            let blue = RGBColor(30, 90, 200);
            chart
                .draw_series(LineSeries::new([(x0, level), (x1, level)], blue.stroke_width(1)))
                .map_err(err)?
                .label(format!(
                    "flow level {level:.2} m: area {}, bed width {}",
                    fmt(m.area_m2, "m²"),
                    fmt(m.bed_width_m, "m")
                ))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], blue.stroke_width(1)));
        }
        legend_upper_left(&mut chart)
    })
}

/// A grid drawn one pixel a cell in a diverging scale of ± `limit`, nodata light grey.
pub fn write_diverging_raster(path: &Path, g: &Grid, limit: f64) -> io::Result<()> {
    let mut img = image::RgbImage::new(g.width as u32, g.height as u32);
    for (i, v) in g.data.iter().enumerate() {
        let px = if g.is_nodata(*v) { [235, 235, 235] } else { diverging(*v as f64 / limit) };
        img.put_pixel((i % g.width) as u32, (i / g.width) as u32, image::Rgb(px));
    }
    atomic::write_atomic(path, |tmp| {
        img.save_with_format(tmp, image::ImageFormat::Png).map_err(|err| IoError::content(path, format!("PNG: {err}")))
    })
}
