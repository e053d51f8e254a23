//! `ascdams check`: look at every input a catalogue names, touch nothing, and
//! say what is there or what is wrong with it.

use crate::catalogue::{Catalogue, Epoch};
use crate::cloud::Bounds;
use crate::correct::MIN_KEYFRAMES;
use crate::io::{self, barometer, las, pcd, raster, trajectory};
use std::fmt;
use std::path::Path;

#[derive(Debug, Clone)]
pub struct MapFacts {
    pub points: u64,
    pub bounds: Option<Bounds>,
    pub format: String,
}

#[derive(Debug, Clone)]
pub struct TrajectoryFacts {
    pub keyframes: usize,
    pub length_m: f64,
    pub duration_s: Option<f64>,
    pub time_span: Option<(f64, f64)>,
}

#[derive(Debug, Clone)]
pub struct BarometerFacts {
    pub samples: usize,
    pub span: (f64, f64),
    pub rate_hz: f64,
    pub largest_gap_s: f64,
}

#[derive(Debug, Clone)]
pub struct DomFacts {
    pub width: usize,
    pub height: usize,
    pub bands: usize,
    pub resolution_m: (f64, f64),
    pub crs_name: String,
}

/// What was found for one epoch.
#[derive(Debug, Clone, Default)]
pub struct EpochFacts {
    pub id: String,
    pub map: Option<MapFacts>,
    pub trajectory: Option<TrajectoryFacts>,
    pub barometer: Option<BarometerFacts>,
    pub dom: Option<DomFacts>,
}

/// Everything `check` found: facts per epoch and every problem.
#[derive(Debug, Clone, Default)]
pub struct CheckReport {
    pub site: String,
    pub crs: String,
    pub epochs: Vec<EpochFacts>,
    /// One line per problem, each naming its file.
    pub problems: Vec<String>,
}

impl CheckReport {
    pub fn ok(&self) -> bool {
        self.problems.is_empty()
    }
}

/// How far `check` reads a map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Depth {
    /// Every point (a PCD's bounds are known only from its points).
    Full,
    /// Headers, and the file's size against what they promise.
    Headers,
}

fn map_facts(e: &Epoch, depth: Depth) -> io::Result<MapFacts> {
    match io::extension(&e.map).as_str() {
        "pcd" if depth == Depth::Headers => {
            let h = pcd::read_pcd_header(&e.map)?;
            pcd::check_size(&e.map, &h)?;
            Ok(MapFacts { points: h.points as u64, bounds: None, format: format!("PCD {:?}", h.encoding) })
        }
        "pcd" => {
            let h = pcd::read_pcd_header(&e.map)?;
            let (cloud, notes) = io::read_map_noted(&e.map)?;
            Ok(MapFacts {
                points: cloud.len() as u64,
                bounds: cloud.bounds(),
                format: format!(
                    "PCD {:?}, {} in header{}",
                    h.encoding,
                    h.points,
                    notes.iter().map(|n| format!("; {n}")).collect::<String>()
                ),
            })
        }
        _ => {
            let s = las::summarize_las(&e.map)?;
            Ok(MapFacts {
                points: s.points,
                bounds: s.bounds,
                format: format!(
                    "{} {}.{} point format {}",
                    if s.compressed { "LAZ" } else { "LAS" },
                    s.version.0,
                    s.version.1,
                    s.point_format
                ),
            })
        }
    }
}

fn check_epoch(cat: &Catalogue, e: &Epoch, problems: &mut Vec<String>, depth: Depth) -> EpochFacts {
    let mut facts = EpochFacts { id: e.id.clone(), ..Default::default() };
    let mut problem = |p: String| problems.push(format!("epoch {}: {p}", e.id));

    match map_facts(e, depth) {
        Ok(m) if m.points == 0 => problem(format!("{}: the map has no points", e.map.display())),
        Ok(m) => facts.map = Some(m),
        Err(err) => problem(err.to_string()),
    }
    // a georeferenced epoch may have none (no chainage of its own)
    let traj_path = e.trajectory.as_deref().unwrap_or(Path::new(""));
    let traj = match e.trajectory.as_deref().map(trajectory::read_trajectory) {
        None => None,
        Some(Ok(t)) if t.len() < MIN_KEYFRAMES => {
            problem(format!("{}: {} keyframes; at least {MIN_KEYFRAMES} are needed", traj_path.display(), t.len()));
            None
        }
        Some(Ok(t)) => {
            facts.trajectory = Some(TrajectoryFacts {
                keyframes: t.len(),
                length_m: t.horizontal_length(),
                duration_s: t.duration(),
                time_span: t.time.as_ref().map(|v| (v[0], *v.last().unwrap())),
            });
            for (i, cp) in e.control.iter().enumerate() {
                if let Err(err) = crate::correct::check_control(i, cp, &t) {
                    problem(format!("{}: {err}", cat.path.display()));
                }
            }
            Some(t)
        }
        Some(Err(err)) => {
            problem(err.to_string());
            None
        }
    };
    if let Some(path) = &e.barometer {
        match barometer::read_barometer(path) {
            Ok(b) => {
                let span = b.span().unwrap();
                if let Some(t) = &traj {
                    match &t.time {
                        None => problem(format!(
                            "{}: the trajectory has no times, so the barometer cannot be matched to it (use transformations.pcd, TUM or a CSV with time)",
                            traj_path.display()
                        )),
                        Some(tt) => {
                            let (t0, t1) = (tt[0], *tt.last().unwrap());
                            if span.1 < t0 || span.0 > t1 {
                                problem(format!(
                                    "{}: the barometer runs from {:.1} s to {:.1} s but the trajectory from {t0:.1} s to {t1:.1} s: no overlap (different clocks?)",
                                    path.display(),
                                    span.0,
                                    span.1
                                ));
                            }
                        }
                    }
                }
                facts.barometer = Some(BarometerFacts {
                    samples: b.len(),
                    span,
                    rate_hz: b.rate_hz().unwrap_or(0.0),
                    largest_gap_s: b.largest_gap_s(),
                });
            }
            Err(err) => problem(err.to_string()),
        }
    }
    if let Some(dom) = &e.dom {
        match raster::raster_info(dom) {
            Ok(info) => {
                if let Err(err) = raster::check_dom_info(dom, &info) {
                    problem(err.to_string());
                } else {
                    if !raster::same_crs(info.crs_wkt.as_deref().unwrap_or(""), &cat.site.crs_wkt) {
                        problem(format!(
                            "{}: the orthophoto's CRS ({}) is not the site's ({}): reproject it with `gdalwarp -t_srs {}`",
                            dom.display(),
                            info.crs_name.as_deref().unwrap_or("unnamed"),
                            cat.site.crs,
                            cat.site.crs
                        ));
                    }
                    let outside = |what: &str, xy: [f64; 2]| {
                        let b = info.bounds();
                        format!(
                            "{}: the orthophoto (x {:.1}..{:.1}, y {:.1}..{:.1}) does not cover the {what} ({}, {})",
                            dom.display(),
                            b[0],
                            b[2],
                            b[1],
                            b[3],
                            crate::params::shown(xy[0]),
                            crate::params::shown(xy[1])
                        )
                    };
                    if let Some(start) = e.start
                        && !info.contains(start[0], start[1])
                    {
                        problem(outside("start point", [start[0], start[1]]));
                    }
                    if let Some(end) = e.end
                        && !info.contains(end.xy[0], end.xy[1])
                    {
                        problem(outside("end point", end.xy));
                    }
                }
                facts.dom = Some(DomFacts {
                    width: info.width,
                    height: info.height,
                    bands: info.bands,
                    resolution_m: info.resolution(),
                    crs_name: info.crs_name.clone().unwrap_or_else(|| "none".into()),
                });
            }
            Err(err) => problem(err.to_string()),
        }
    }
    facts
}

/// Reads every input of every epoch (headers where that suffices) and reports.
pub fn check_inputs(cat: &Catalogue) -> CheckReport {
    check_epochs(cat, &[], Depth::Full)
}

/// What a run checks before it starts: the same as [`check_inputs`] for the epochs
/// `ids` (all when empty), reading maps no further than their headers and sizes.
pub fn check_headers(cat: &Catalogue, ids: &[String]) -> CheckReport {
    check_epochs(cat, ids, Depth::Headers)
}

fn check_epochs(cat: &Catalogue, ids: &[String], depth: Depth) -> CheckReport {
    let mut report = CheckReport { site: cat.site.name.clone(), crs: cat.site.crs.clone(), ..Default::default() };
    for e in cat.epochs.iter().filter(|e| ids.is_empty() || ids.contains(&e.id)) {
        let facts = check_epoch(cat, e, &mut report.problems, depth);
        report.epochs.push(facts);
    }
    report
}

impl fmt::Display for CheckReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "site {} ({})", self.site, self.crs)?;
        for e in &self.epochs {
            writeln!(f, "epoch {}", e.id)?;
            if let Some(m) = &e.map {
                write!(f, "  map         {} points, {}", m.points, m.format)?;
                if let Some(b) = m.bounds {
                    write!(
                        f,
                        ", x {:.2}..{:.2} y {:.2}..{:.2} z {:.2}..{:.2}",
                        b.min[0], b.max[0], b.min[1], b.max[1], b.min[2], b.max[2]
                    )?;
                }
                writeln!(f)?;
            }
            if let Some(t) = &e.trajectory {
                write!(f, "  trajectory  {} keyframes, {:.1} m horizontal path", t.keyframes, t.length_m)?;
                match t.duration_s {
                    Some(d) => writeln!(f, ", {d:.1} s")?,
                    None => writeln!(f, ", no times")?,
                }
            }
            if let Some(b) = &e.barometer {
                writeln!(
                    f,
                    "  barometer   {} samples, {:.1}..{:.1} s ({:.1} s), {:.1} Hz, largest gap {:.2} s",
                    b.samples,
                    b.span.0,
                    b.span.1,
                    b.span.1 - b.span.0,
                    b.rate_hz,
                    b.largest_gap_s
                )?;
            }
            if let Some(d) = &e.dom {
                writeln!(
                    f,
                    "  dom         {} × {} px, {} band{}, {:.3} × {:.3} m, {}",
                    d.width,
                    d.height,
                    d.bands,
                    if d.bands == 1 { "" } else { "s" },
                    d.resolution_m.0,
                    d.resolution_m.1,
                    d.crs_name
                )?;
            }
        }
        if self.problems.is_empty() {
            write!(f, "all inputs readable")
        } else {
            write!(f, "{} problem{}:", self.problems.len(), if self.problems.len() == 1 { "" } else { "s" })?;
            for p in &self.problems {
                write!(f, "\n  {p}")?;
            }
            Ok(())
        }
    }
}
