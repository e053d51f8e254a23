//! The report's figures, drawn at `compare` time from what the comparison found
//! (written beside `report.html` in the comparison's folder).

use crate::chainage::{Chainage, Locator};
use crate::change::Change;
use crate::change::dod::ReachBudget;
use crate::change::sections::SectionChange;
use crate::io;
use crate::plot::{MetricChart, diverging, draw_dom, err, legend_upper_left, map_chart, metric_chart, write_png};
use crate::raster::Gray;
use crate::sections::Section;
use plotters::prelude::*;
use std::path::Path;

/// The reference epoch's colour in every figure, and the later epoch's.
const FROM: RGBColor = RGBColor(40, 40, 40);
const TO: RGBColor = RGBColor(230, 120, 0);
/// Compared, but within the level of detection.
const BELOW_LOD: RGBColor = RGBColor(215, 215, 215);

fn line_legend(colour: RGBColor, width: u32) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(width))
}

/// Bounds `[x0, x1, y0, y1]` of points, padded by `frac` of the larger side plus `pad` metres.
fn bounds<'a>(pts: impl Iterator<Item = &'a [f64; 3]>, frac: f64, pad: f64) -> [f64; 4] {
    let mut b = [f64::MAX, f64::MIN, f64::MAX, f64::MIN];
    for p in pts {
        b = [b[0].min(p[0]), b[1].max(p[0]), b[2].min(p[1]), b[3].max(p[1])];
    }
    let d = frac * (b[1] - b[0]).max(b[3] - b[2]) + pad;
    [b[0] - d, b[1] + d, b[2] - d, b[3] + d]
}

/// Image height for a map of `b` at `width` pixels, metres equal on both axes within reason.
fn map_height(b: [f64; 4], width: u32) -> u32 {
    (width as f64 * (b[3] - b[2]) / (b[1] - b[0])).clamp(450.0, 1500.0) as u32 + 60
}

/// Station labels every `every_m` along `chain` within `[s0, s1]`, drawn on a map chart.
fn draw_stations(
    chart: &mut MetricChart<'_, '_>,
    chain: &Chainage,
    every_m: f64,
    [s0, s1]: [f64; 2],
) -> Result<(), String> {
    let mut s = (s0 / every_m).ceil() * every_m;
    while s <= s1.min(chain.length()) {
        let p = chain.at(s);
        chart.draw_series([Circle::new((p[0], p[1]), 4, BLACK.filled())]).map_err(err)?;
        chart
            .draw_series([Text::new(format!("{s:.0} m"), (p[0], p[1]), ("sans-serif", 15).into_font())])
            .map_err(err)?;
        s += every_m;
    }
    Ok(())
}

/// Both epochs' corrected trajectories over the orthophoto (where an epoch has
/// one; an epoch without a trajectory draws none), with the chainage's stations.
pub fn trajectories(
    path: &Path,
    dom: Option<&Gray>,
    (from_id, from): (&str, &[[f64; 3]]),
    (to_id, to): (&str, &[[f64; 3]]),
    chain: &Chainage,
) -> io::Result<()> {
    let b = bounds(from.iter().chain(to), 0.05, 30.0);
    write_png(path, (1200, map_height(b, 1200)), |root| {
        let title = if dom.is_some() { "Corrected trajectories over the orthophoto" } else { "Trajectories" };
        let mut chart = map_chart(root, title, b[0]..b[1], b[2]..b[3])?;
        if let Some(dom) = dom {
            draw_dom(&mut chart, dom, b)?;
        }
        for (id, pts, colour) in [(from_id, from, FROM), (to_id, to, TO)] {
            // an epoch without a trajectory (georeferenced) draws no line
            let label = if pts.is_empty() { format!("epoch {id} (no trajectory)") } else { format!("epoch {id}") };
            chart
                .draw_series(LineSeries::new(pts.iter().map(|p| (p[0], p[1])), colour.stroke_width(3)))
                .map_err(err)?
                .label(label)
                .legend(line_legend(colour, 3));
        }
        draw_stations(&mut chart, chain, 100.0, [0.0, chain.length()])?;
        legend_upper_left(&mut chart)
    })
}

/// The thalweg of both epochs along the chainage, and its change.
pub fn long_profile(path: &Path, c: &Change) -> io::Result<()> {
    let thalweg = |secs: &[Section]| -> Vec<(f64, f64)> {
        secs.iter().filter_map(|s| s.metrics.thalweg.map(|t| (s.station.station_m, t[1]))).collect()
    };
    let (a, b) = (thalweg(&c.from_sections), thalweg(&c.to_sections));
    let change: Vec<(f64, f64)> = c
        .from_sections
        .iter()
        .zip(&c.to_sections)
        .filter_map(|(f, t)| Some((f.station.station_m, t.metrics.thalweg?[1] - f.metrics.thalweg?[1])))
        .collect();
    let [s0, s1] = c.station_range_m;
    let z = a.iter().chain(&b).map(|p| p.1);
    let (z0, z1) = z.clone().fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let dz = change.iter().map(|p| p.1.abs()).fold(0.5f64, f64::max) * 1.1;
    write_png(path, (1200, 800), |root| {
        let (top, bottom) = root.split_vertically(500);
        let mut chart = metric_chart(
            &top,
            "Longitudinal profile: thalweg of both epochs",
            (s0..s1, "station (m)"),
            ((z0 - 2.0)..(z1 + 2.0), "thalweg elevation (m)"),
        )?;
        for (id, pts, colour) in [(&c.from, a, FROM), (&c.to, b, TO)] {
            chart
                .draw_series(LineSeries::new(pts, colour.stroke_width(2)))
                .map_err(err)?
                .label(format!("epoch {id}"))
                .legend(line_legend(colour, 2));
        }
        legend_upper_left(&mut chart)?;
        let mut chart = metric_chart(
            &bottom,
            &format!("Thalweg change, {} minus {}", c.to, c.from),
            (s0..s1, "station (m)"),
            (-dz..dz, "change (m)"),
        )?;
        chart.draw_series(LineSeries::new([(s0, 0.0), (s1, 0.0)], BLACK.stroke_width(1))).map_err(err)?;
        chart
            .draw_series(change.iter().map(|&(s, d)| {
                let [r, g, b] = diverging(d.signum());
                Rectangle::new([(s - 2.0, 0.0), (s + 2.0, d)], RGBColor(r, g, b).filled())
            }))
            .map_err(err)?;
        Ok(())
    })
}

/// Both epochs' profiles at one matched station.
pub fn section_overlay(
    path: &Path,
    ids: (&str, &str),
    from: &Section,
    to: &Section,
    ch: &SectionChange,
) -> io::Result<()> {
    let mut b = [f64::MAX, f64::MIN, f64::MAX, f64::MIN];
    for p in from.profile.iter().chain(&to.profile) {
        b = [b[0].min(p[0]), b[1].max(p[0]), b[2].min(p[1]), b[3].max(p[1])];
    }
    if b[0] > b[1] {
        b = [-1.0, 1.0, -1.0, 1.0];
    }
    let pad = 0.04 * (b[1] - b[0]).max(b[3] - b[2]) + 0.5;
    let (x0, x1, y0, y1) = (b[0] - pad, b[1] + pad, b[2] - pad, b[3] + pad);
    let height = (1100.0 * (y1 - y0) / (x1 - x0)).clamp(420.0, 1000.0) as u32 + 90;
    write_png(path, (1100, height), |root| {
        let caption = format!(
            "Station {:.1} m: erosion {:.2} m², deposition {:.2} m² (LoD {:.2} m)",
            ch.station_m, ch.erosion_area_m2, ch.deposition_area_m2, ch.lod_m
        );
        let mut chart =
            metric_chart(root, &caption, (x0..x1, "offset, left of travel (m)"), (y0..y1, "elevation (m)"))?;
        for (id, sec, colour) in [(ids.0, from, FROM), (ids.1, to, TO)] {
            chart
                .draw_series(LineSeries::new(sec.profile.iter().map(|p| (p[0], p[1])), colour.stroke_width(2)))
                .map_err(err)?
                .label(format!("epoch {id}"))
                .legend(line_legend(colour, 2));
        }
        legend_upper_left(&mut chart)
    })
}

/// A colour bar for ± `limit` in the area `a`, labelled `label`.
fn colour_bar(
    a: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    limit: f64,
    label: &str,
) -> Result<(), String> {
    let (w, h) = a.dim_in_pixel();
    let (top, bottom) = (60i32, h as i32 - 80);
    let x = 20i32;
    let steps = 100;
    for i in 0..steps {
        let f = 1.0 - 2.0 * i as f64 / (steps - 1) as f64;
        let [r, g, b] = diverging(f);
        let y = top + (bottom - top) * i / steps;
        let y1 = top + (bottom - top) * (i + 1) / steps;
        a.draw(&Rectangle::new([(x, y), (x + 25, y1)], RGBColor(r, g, b).filled())).map_err(err)?;
    }
    a.draw(&Rectangle::new([(x, top), (x + 25, bottom)], BLACK.stroke_width(1))).map_err(err)?;
    let font = ("sans-serif", 15).into_font();
    for f in [1.0, 0.5, 0.0, -0.5, -1.0] {
        let y = top + ((bottom - top) as f64 * (1.0 - f) / 2.0) as i32;
        a.draw(&Text::new(format!("{:+.2}", f * limit), (x + 32, y - 7), font.clone())).map_err(err)?;
    }
    a.draw(&Text::new(label.to_string(), (5, 20), ("sans-serif", 16).into_font())).map_err(err)?;
    a.draw(&Rectangle::new([(x, bottom + 25), (x + 25, bottom + 45)], BELOW_LOD.filled())).map_err(err)?;
    a.draw(&Text::new("below LoD", (x + 32, bottom + 28), font)).map_err(err)?;
    let _ = w;
    Ok(())
}

/// A scale limit: the 90th percentile of |v| (larger values saturate), at least
/// `floor`, rounded up to 0.1.
fn limit_of(mut v: Vec<f64>, floor: f64) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return floor;
    }
    v.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    let l = v[((v.len() as f64 * 0.9) as usize).min(v.len() - 1)].abs().max(floor);
    (l * 10.0).ceil() / 10.0
}

/// The DEM of difference over the compared channel, in a diverging scale with a
/// colour bar; cells within their level of detection in grey.
pub fn dod_map(path: &Path, c: &Change, from_path: &[[f64; 3]]) -> io::Result<()> {
    let title = format!("DEM of difference, {} minus {}", c.to, c.from);
    dod_grid_map(path, &c.dod.grid, &c.dod.lod_m, &title, |chart| {
        let chain = Chainage::new(from_path);
        let [s0, s1] = c.station_range_m;
        let compared = chain.vertices().iter().zip(chain.stations()).filter(|(_, s)| **s >= s0 && **s <= s1);
        chart
            .draw_series(LineSeries::new(compared.map(|(p, _)| (p[0], p[1])), BLACK.stroke_width(1)))
            .map_err(err)?
            .label(format!("trajectory {}", c.from))
            .legend(line_legend(BLACK, 1));
        draw_stations(chart, &chain, 100.0, c.station_range_m)?;
        Ok(true)
    })
}

/// A DEM of difference as a map with a colour bar: significant change (beyond the
/// cell's threshold in `lod`) on a diverging scale, compared cells within it grey
/// (and cells with no threshold, NaN in `lod`); `overlay` draws on the map and
/// says whether it labelled anything for a legend.
pub fn dod_grid_map(
    path: &Path,
    g: &crate::raster::Grid,
    lod: &[f32],
    title: &str,
    overlay: impl FnOnce(&mut MetricChart<'_, '_>) -> Result<bool, String>,
) -> io::Result<()> {
    let beyond = |v: f32, l: f32| l.is_finite() && (v as f64).abs() > l as f64;
    let significant: Vec<f64> =
        g.data.iter().zip(lod).filter(|(v, l)| !g.is_nodata(**v) && beyond(**v, **l)).map(|(v, _)| *v as f64).collect();
    let limit = limit_of(significant, 0.3);
    let mut b = [f64::MAX, f64::MIN, f64::MAX, f64::MIN];
    for (i, v) in g.data.iter().enumerate() {
        if !g.is_nodata(*v) {
            let (x, y) = g.centre(i % g.width, i / g.width);
            b = [b[0].min(x), b[1].max(x), b[2].min(y), b[3].max(y)];
        }
    }
    if b[0] > b[1] {
        b = [g.x0, g.x0 + g.width as f64 * g.cell_m, g.y0 - g.height as f64 * g.cell_m, g.y0];
    }
    let d = 0.03 * (b[1] - b[0]).max(b[3] - b[2]) + 10.0;
    let b = [b[0] - d, b[1] + d, b[2] - d, b[3] + d];
    let (width, bar) = (1200u32, 150u32);
    write_png(path, (width + bar, map_height(b, width)), |root| {
        let (map, legend) = root.split_horizontally(width);
        let mut chart = map_chart(&map, title, b[0]..b[1], b[2]..b[3])?;
        // blocks of about 2 px: each takes its cells' mean significant change
        let block = (((b[1] - b[0]) / 550.0 / g.cell_m).ceil() as usize).max(1);
        let mut rects = Vec::new();
        for r0 in (0..g.height).step_by(block) {
            for c0 in (0..g.width).step_by(block) {
                let (mut sum, mut n, mut compared) = (0.0, 0usize, false);
                for r in r0..(r0 + block).min(g.height) {
                    for col in c0..(c0 + block).min(g.width) {
                        let k = r * g.width + col;
                        let v = g.data[k];
                        if g.is_nodata(v) {
                            continue;
                        }
                        compared = true;
                        if beyond(v, lod[k]) {
                            sum += v as f64;
                            n += 1;
                        }
                    }
                }
                if !compared {
                    continue;
                }
                let colour = if n == 0 {
                    BELOW_LOD
                } else {
                    let [r, g, b] = diverging(sum / n as f64 / limit);
                    RGBColor(r, g, b)
                };
                let (x, y) = (g.x0 + c0 as f64 * g.cell_m, g.y0 - r0 as f64 * g.cell_m);
                let s = block as f64 * g.cell_m;
                rects.push(Rectangle::new([(x, y), (x + s, y - s)], colour.filled()));
            }
        }
        chart.draw_series(rects).map_err(err)?;
        if overlay(&mut chart)? {
            legend_upper_left(&mut chart)?;
        }
        colour_bar(&legend, limit, "change (m)")
    })
}

/// Erosion and deposition volume reach by reach along the chainage.
pub fn budget_along(path: &Path, ids: (&str, &str), along: &[ReachBudget]) -> io::Result<()> {
    let (s0, s1) = (along.first().map_or(0.0, |r| r.station_from_m), along.last().map_or(1.0, |r| r.station_to_m));
    let v = along.iter().map(|r| r.erosion_m3.max(r.deposition_m3)).fold(1.0f64, f64::max) * 1.1;
    write_png(path, (1200, 550), |root| {
        let caption = format!("Volume change per {:.0} m reach, {} to {}", crate::change::dod::ALONG_M, ids.0, ids.1);
        let mut chart = metric_chart(root, &caption, (s0..s1, "station (m)"), (-v..v, "volume (m³)"))?;
        let [r, g, b] = diverging(1.0);
        let dep = RGBColor(r, g, b);
        let [r, g, b] = diverging(-1.0);
        let ero = RGBColor(r, g, b);
        chart
            .draw_series(along.iter().map(|a| {
                Rectangle::new([(a.station_from_m + 0.5, 0.0), (a.station_to_m - 0.5, a.deposition_m3)], dep.filled())
            }))
            .map_err(err)?
            .label("deposition")
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], dep.filled()));
        chart
            .draw_series(along.iter().map(|a| {
                Rectangle::new([(a.station_from_m + 0.5, 0.0), (a.station_to_m - 0.5, -a.erosion_m3)], ero.filled())
            }))
            .map_err(err)?
            .label("erosion")
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], ero.filled()));
        chart.draw_series(LineSeries::new([(s0, 0.0), (s1, 0.0)], BLACK.stroke_width(1))).map_err(err)?;
        legend_upper_left(&mut chart)
    })
}

/// The walls unrolled: M3C2 distance of every measured core point by station and
/// height above the walked path, the left wall above, the right below.
pub fn walls(path: &Path, c: &Change, from_path: &[[f64; 3]]) -> io::Result<()> {
    let chain = Chainage::new(from_path);
    let loc = Locator::new(&chain);
    let significant: Vec<f64> = c.cores.iter().filter(|k| k.significant()).map(|k| k.distance_m).collect();
    let limit = limit_of(significant, 0.2);
    // (station, height, distance, significant, left)
    let pts: Vec<(f64, f64, f64, bool, bool)> = c
        .cores
        .iter()
        .zip(&c.core_stations_m)
        .filter(|(k, _)| k.distance_m.is_finite())
        .map(|(k, &s)| {
            let n = loc.locate(k.xyz[0], k.xyz[1]).1;
            (s, k.xyz[2] - chain.at(s)[2], k.distance_m, k.significant(), n > 0.0)
        })
        .collect();
    let (h0, h1) = pts.iter().fold((0.0f64, 1.0f64), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)));
    let [s0, s1] = c.station_range_m;
    write_png(path, (1350, 900), |root| {
        let (plots, legend) = root.split_horizontally(1200);
        let (top, bottom) = plots.split_vertically(450);
        for (area, left) in [(&top, true), (&bottom, false)] {
            let side = if left { "left" } else { "right" };
            let caption = format!("Wall change (M3C2), {side} wall, {} to {}", c.from, c.to);
            let mut chart = metric_chart(
                area,
                &caption,
                (s0..s1, "station (m)"),
                ((h0 - 1.0)..(h1 + 1.0), "height above the path (m)"),
            )?;
            let mine = pts.iter().filter(|p| p.4 == left);
            chart
                .draw_series(mine.clone().filter(|p| !p.3).map(|p| Circle::new((p.0, p.1), 1, BELOW_LOD.filled())))
                .map_err(err)?;
            chart
                .draw_series(mine.filter(|p| p.3).map(|p| {
                    let [r, g, b] = diverging(p.2 / limit);
                    Circle::new((p.0, p.1), 2, RGBColor(r, g, b).filled())
                }))
                .map_err(err)?;
        }
        colour_bar(&legend, limit, "distance (m)")
    })
}
