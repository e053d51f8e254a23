//! Pictures of a synthetic pair, so a person can see the gully looks like one:
//! the DOM with the true centreline and the drifted trajectories, and true cross
//! sections of both epochs.

use super::Generated;
use super::dom::DomImage;
use super::gully::Epoch;
use crate::io::Result;
use crate::plot::{err, legend_upper_left, map_chart, write_png};
use plotters::prelude::*;
use std::path::Path;

/// `dom.png`: the orthophoto, the true centreline, each epoch's true trajectory and
/// its raw SLAM trajectory placed at the true start (translation only).
pub fn plot_dom(path: &Path, generated: &Generated, dom: &DomImage) -> Result<()> {
    let gt = dom.geotransform;
    let (mut x0, mut y1) = (gt[0], gt[3]);
    let (mut x1, mut y0) = (x0 + gt[1] * dom.width as f64, y1 + gt[5] * dom.height as f64);
    let (dom_x0, dom_y1) = (x0, y1);
    // widen the view to the raw trajectories, which drift far off the gully
    for s in &generated.surveys {
        let start = s.truth.xyz[0];
        for p in &s.slam.xyz {
            x0 = x0.min(start[0] + p[0] - 20.0);
            x1 = x1.max(start[0] + p[0] + 20.0);
            y0 = y0.min(start[1] + p[1] - 20.0);
            y1 = y1.max(start[1] + p[1] + 20.0);
        }
    }
    let size = (1400u32, (1400.0 * (y1 - y0) / (x1 - x0)).clamp(500.0, 1400.0) as u32 + 80);
    write_png(path, size, |root| {
        let mut chart = map_chart(root, "Synthetic DOM, true centreline and SLAM trajectories", x0..x1, y0..y1)?;
        // the image, one rectangle per block of pixels
        let step = ((dom.width.max(dom.height)) / 700).max(1);
        let mut cells = Vec::new();
        for r in (0..dom.height).step_by(step) {
            for c in (0..dom.width).step_by(step) {
                let i = r * dom.width + c;
                let col = RGBColor(dom.bands[0][i], dom.bands[1][i], dom.bands[2][i]);
                let xa = dom_x0 + c as f64 * gt[1];
                let ya = dom_y1 + r as f64 * gt[5];
                cells.push(Rectangle::new(
                    [(xa, ya), (xa + step as f64 * gt[1], ya + step as f64 * gt[5])],
                    col.filled(),
                ));
            }
        }
        chart.draw_series(cells).map_err(err)?;
        let centre: Vec<(f64, f64)> = generated.gully.centreline().iter().step_by(8).map(|p| (p[0], p[1])).collect();
        chart
            .draw_series(LineSeries::new(centre, BLUE.stroke_width(2)))
            .map_err(err)?
            .label("true centreline")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
        let colours = [RED, MAGENTA];
        for (i, s) in generated.surveys.iter().enumerate() {
            let id = &generated.truth.options.epochs[i].id;
            let start = s.truth.xyz[0];
            let raw: Vec<(f64, f64)> = s.slam.xyz.iter().map(|p| (start[0] + p[0], start[1] + p[1])).collect();
            let c = colours[i];
            chart
                .draw_series(LineSeries::new(raw, c.stroke_width(2)))
                .map_err(err)?
                .label(format!("{id}: raw SLAM trajectory at the start"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
            let truth: Vec<(f64, f64)> = s.truth.xyz.iter().map(|p| (p[0], p[1])).collect();
            let t = if i == 0 { BLACK } else { RGBColor(255, 140, 0) };
            chart
                .draw_series(LineSeries::new(truth, t.stroke_width(1)))
                .map_err(err)?
                .label(format!("{id}: true trajectory"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], t.stroke_width(1)));
        }
        legend_upper_left(&mut chart)
    })
}

/// `sections.png`: true cross sections at the typical stations, both epochs.
pub fn plot_sections(path: &Path, generated: &Generated) -> Result<()> {
    let g = &generated.gully;
    let stations = &generated.truth.typical_stations_m;
    let cols = 3usize;
    let rows = stations.len().div_ceil(cols).max(1);
    write_png(path, (1500, 420 * rows as u32 + 60), |root| {
        let root = root
            .titled("True cross sections (looking up-gully; from = black, to = red)", ("sans-serif", 24))
            .map_err(err)?;
        let areas = root.split_evenly((rows, cols));
        for (area, &st) in areas.iter().zip(stations) {
            // the first epoch's station maps to the centreline chainage through its path
            let s = station_to_centreline(generated, st);
            let mut lines = Vec::new();
            let (mut zmin, mut zmax, mut nmax) = (f64::MAX, f64::MIN, 0.0f64);
            for epoch in [Epoch::From, Epoch::To] {
                let mut pts = Vec::new();
                for side in [-1.0, 1.0] {
                    let (v, parts) = g.side_profile(s, side, epoch);
                    let mut prof: Vec<(f64, f64)> = Vec::new();
                    for (k, part) in parts.iter().enumerate() {
                        for j in 0..=20 {
                            let f = j as f64 / 20.0;
                            let n = v[k][0] + f * (v[k + 1][0] - v[k][0]);
                            let z = v[k][1] + f * (v[k + 1][1] - v[k][1]);
                            let p = g.surface_point(s, side, n, z, *part, epoch);
                            prof.push((-side * n, p[2]));
                        }
                    }
                    if side < 0.0 {
                        prof.reverse();
                    }
                    pts.extend(prof);
                }
                for &(n, z) in &pts {
                    zmin = zmin.min(z);
                    zmax = zmax.max(z);
                    nmax = nmax.max(n.abs());
                }
                lines.push(pts);
            }
            let mut chart = ChartBuilder::on(area)
                .caption(format!("station {st:.0} m"), ("sans-serif", 18))
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(50)
                .build_cartesian_2d(-nmax..nmax, zmin - 1.0..zmax + 1.0)
                .map_err(err)?;
            chart.configure_mesh().x_desc("offset (m, right +)").y_desc("z (m)").draw().map_err(err)?;
            chart.draw_series(LineSeries::new(lines[0].clone(), BLACK.stroke_width(2))).map_err(err)?;
            chart.draw_series(LineSeries::new(lines[1].clone(), RED.stroke_width(1))).map_err(err)?;
        }
        Ok(())
    })
}

/// The centreline chainage of a station of the first epoch's path.
fn station_to_centreline(generated: &Generated, station: f64) -> f64 {
    let path = &generated.surveys[0].smooth_path;
    let mut acc = 0.0;
    for w in path.windows(2) {
        let d = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        if acc + d >= station {
            let f = (station - acc) / d.max(1e-9);
            let (x, y) = (w[0][0] + f * (w[1][0] - w[0][0]), w[0][1] + f * (w[1][1] - w[0][1]));
            return generated.gully.locate(x, y).0;
        }
        acc += d;
    }
    generated.gully.locate(path.last().unwrap()[0], path.last().unwrap()[1]).0
}
