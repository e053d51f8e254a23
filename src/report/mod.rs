//! The hazard-assessment report: `report.html`, one page a hazard engineer can read
//! without knowing the tool, built from the products on disk (`epoch.json`,
//! `correction.json`, `summary.json` and the figures beside them), so it is the
//! same whether the stages ran now or were reused.
//!
//! Every number in it is marked with the file and key it comes from
//! (`data-file`, `data-key`), so a script (and the tests) can check it against the
//! JSON; the paragraph on hazard is composed from those numbers, not from fixed text.

pub mod figures;

use crate::catalogue::Catalogue;
use crate::correct::CorrectionReport;
use crate::io::{self, atomic};
use crate::products::{
    CORRECTION_JSON, EPOCH_JSON, EpochSummary, FIG_ALONG, FIG_DOD, FIG_PROFILE, FIG_TRAJECTORIES, FIG_WALLS,
    ReportStation, SUMMARY_JSON, Summary, comparison_dir, epoch_dir, read_json, section_figure,
};
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// One epoch as the report shows it.
struct EpochFacts {
    id: String,
    /// `epochs/<id>/` relative to the report.
    rel: String,
    summary: EpochSummary,
    correction: CorrectionReport,
}

/// One comparison as the report shows it.
struct ComparisonFacts {
    rel: String,
    summary: Summary,
}

/// `to` relative to the folder `from` (both under one root), with `/` separators.
fn relative(from: &Path, to: &Path) -> String {
    let f: Vec<_> = from.components().collect();
    let t: Vec<_> = to.components().collect();
    let common = f.iter().zip(&t).take_while(|(a, b)| a == b).count();
    let mut parts: Vec<String> = vec!["..".into(); f.len() - common];
    parts.extend(t[common..].iter().map(|c| c.as_os_str().to_string_lossy().into_owned()));
    if parts.is_empty() { ".".into() } else { parts.join("/") }
}

/// HTML-escaped text.
fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// A number as the report shows it, marked with its source.
struct Num<'a> {
    file: &'a str,
}

impl Num<'_> {
    /// `value` with `decimals`, marked `data-file`/`data-key`; `absent` where none.
    fn show(&self, key: &str, value: Option<f64>, decimals: usize, absent: &str) -> String {
        match value {
            Some(v) if v.is_finite() => format!(
                "<span class=\"n\" data-file=\"{}\" data-key=\"{key}\" data-decimals=\"{decimals}\">{v:.decimals$}</span>",
                self.file
            ),
            _ => format!("<span class=\"absent\">{absent}</span>"),
        }
    }
    fn v(&self, key: &str, value: f64, decimals: usize) -> String {
        self.show(key, Some(value), decimals, "n/a")
    }
}

/// Writes `html` (a report of `comparisons`, with the epochs they involve, or all
/// processed epochs when there is none) for the products under `out`.
pub fn write_report(cat: &Catalogue, out: &Path, html: &Path, comparisons: &[(String, String)]) -> io::Result<()> {
    let here = html.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."));
    let mut ids: Vec<&str> = Vec::new();
    for (a, b) in comparisons {
        for id in [a, b] {
            if !ids.contains(&id.as_str()) {
                ids.push(id);
            }
        }
    }
    if comparisons.is_empty() {
        ids = cat
            .epochs
            .iter()
            .map(|e| e.id.as_str())
            .filter(|id| epoch_dir(out, id).join(EPOCH_JSON).exists())
            .collect();
    }
    let mut epochs = Vec::new();
    for id in ids {
        let dir = epoch_dir(out, id);
        epochs.push(EpochFacts {
            id: id.to_string(),
            rel: relative(&here, &dir),
            summary: read_json(&dir.join(EPOCH_JSON))?,
            correction: read_json(&dir.join(CORRECTION_JSON))?,
        });
    }
    let mut comps = Vec::new();
    for (a, b) in comparisons {
        let dir = comparison_dir(out, a, b);
        comps.push(ComparisonFacts { rel: relative(&here, &dir), summary: read_json(&dir.join(SUMMARY_JSON))? });
    }
    let page = render(cat, &epochs, &comps);
    atomic::write_bytes(html, page)
}

const STYLE: &str = r#"
body { font-family: "DejaVu Sans", Arial, sans-serif; max-width: 1150px; margin: 2em auto; padding: 0 1em; color: #222; line-height: 1.45; }
h1 { border-bottom: 3px solid #b2182b; padding-bottom: .2em; }
h2 { border-bottom: 1px solid #aaa; margin-top: 2em; }
table { border-collapse: collapse; margin: .8em 0; }
th, td { border: 1px solid #bbb; padding: .25em .6em; text-align: right; }
th { background: #eee; } td:first-child, th:first-child { text-align: left; }
figure { margin: 1.2em 0; } figure img { max-width: 100%; border: 1px solid #ccc; }
.sections { display: grid; grid-template-columns: 1fr 1fr; gap: 0 1.2em; }
figure.narrow img { max-width: 70%; }
figcaption { font-size: .92em; color: #444; }
.hazard { background: #fff4e5; border-left: 5px solid #e67800; padding: .6em 1em; }
.warn { background: #fde0dd; border: 2px solid #b2182b; padding: .5em; }
.absent { color: #888; }
.warning { color: #a40000; }
p.warning { background: #fff0f0; border-left: 4px solid #a40000; padding: 0.5em 0.8em; }
.note { font-size: .9em; color: #555; }
"#;

/// The check a reader's browser runs: a figure that failed to load is named at the top.
const SCRIPT: &str = r#"
window.addEventListener('load', function () {
  var bad = [];
  for (var i = 0; i < document.images.length; i++) {
    var im = document.images[i];
    if (!(im.complete && im.naturalWidth > 0)) bad.push(im.getAttribute('src'));
  }
  document.body.setAttribute('data-images', bad.length ? 'missing' : 'ok');
  document.body.setAttribute('data-image-count', String(document.images.length));
  if (bad.length) {
    var p = document.createElement('p');
    p.className = 'warn';
    p.textContent = 'Figures missing (keep the PNG files beside this report): ' + bad.join(', ');
    document.body.insertBefore(p, document.body.firstChild);
  }
});
"#;

fn figure(src: &str, caption: &str) -> String {
    format!("<figure><img src=\"{}\" alt=\"{}\"><figcaption>{caption}</figcaption></figure>\n", esc(src), esc(caption))
}

/// A figure shown narrower than the page (tall maps).
fn narrow_figure(src: &str, caption: &str) -> String {
    figure(src, caption).replacen("<figure>", "<figure class=\"narrow\">", 1)
}

fn render(cat: &Catalogue, epochs: &[EpochFacts], comps: &[ComparisonFacts]) -> String {
    let mut h = String::new();
    let site = esc(&cat.site.name);
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{site}: debris-flow hazard assessment</title>\n<style>{STYLE}</style>\n<script>{SCRIPT}</script>\n</head>\n<body>\n"
    );
    let _ = writeln!(h, "<h1>{site}: debris-flow channel survey and hazard assessment</h1>");
    let _ = writeln!(
        h,
        "<p>Backpack SLAM LiDAR surveys of the channel, corrected with the orthophoto and barometer (DBADC), smoothed (WEVG), cut into cross sections and gridded into DEMs; epochs compared on stable ground. Coordinates: {} (metres). Chainage (station) is the horizontal distance along the reference epoch's corrected trajectory from its start.</p>",
        esc(&cat.site.crs)
    );
    for c in comps {
        hazard(&mut h, c);
    }
    site_and_epochs(&mut h, cat, epochs);
    correction_quality(&mut h, epochs);
    for c in comps {
        comparison(&mut h, c);
    }
    if comps.is_empty() {
        let _ = writeln!(
            h,
            "<p>No comparison of epochs has been run: the catalogue names no <code>[[comparison]]</code>.</p>"
        );
    }
    let _ = writeln!(
        h,
        "<p class=\"note\">Written by {} {}. Every number above is read from the JSON products beside the figures (<code>epoch.json</code>, <code>correction.json</code>, <code>summary.json</code>); uncertainties are 95 %.</p>\n</body>\n</html>",
        env!("CARGO_PKG_NAME"),
        env!("CARGO_PKG_VERSION")
    );
    h
}

fn site_and_epochs(h: &mut String, cat: &Catalogue, epochs: &[EpochFacts]) {
    let _ = writeln!(h, "<h2>Site and surveys</h2>");
    let _ = writeln!(
        h,
        "<table><tr><th>epoch</th><th>date</th><th>survey length (m)</th><th>map points</th><th>keyframes</th><th>cross sections</th><th>DEM cell (m)</th><th>DEM cells</th></tr>"
    );
    for e in epochs {
        let (ef, cf) = (format!("{}/epoch.json", e.rel), format!("{}/correction.json", e.rel));
        let (n, c) = (Num { file: &ef }, Num { file: &cf });
        let date = cat.epoch(&e.id).map(|x| x.date.to_string()).unwrap_or_else(|| e.summary.date.clone());
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&e.id),
            esc(&date),
            n.v("path_length_m", e.summary.path_length_m, 1),
            n.v("points", e.summary.points as f64, 0),
            c.v("keyframes", e.correction.keyframes as f64, 0),
            n.v("sections", e.summary.sections as f64, 0),
            n.v("dem.cell_m", e.summary.dem.cell_m, 2),
            n.v("dem.data_cells", e.summary.dem.data_cells as f64, 0),
        );
    }
    let _ = writeln!(h, "</table>");
}

fn correction_quality(h: &mut String, epochs: &[EpochFacts]) {
    let _ = writeln!(h, "<h2>Correction quality</h2>");
    let _ = writeln!(
        h,
        "<p>As the method paper's Tables 3 and 4: the corrected trajectory and the raw SLAM trajectory (placed at the referred start point, neither rotated nor scaled) against the references the survey has. The end-point bias is the horizontal distance from the last keyframe to the referred end point; the displacement error divides it by the straight start–end distance; the distance error compares the path's length with the channel's length along the orthophoto's centreline; elevations are compared keyframe by keyframe with the barometer (or at the end point with its elevation).</p>"
    );
    for e in epochs {
        let cf = format!("{}/correction.json", e.rel);
        let n = Num { file: &cf };
        let q = &e.correction.quality;
        if e.correction.georeferenced {
            let _ = writeln!(
                h,
                "<h3>Epoch {}</h3>\n<p>Georeferenced: the map and the trajectory were in the site's CRS already, and no correction was applied to them.</p>",
                esc(&e.id)
            );
            continue;
        }
        let _ = writeln!(
            h,
            "<h3>Epoch {}</h3>\n<p>Scale factors applied: horizontal f<sub>h</sub> = {}, vertical f<sub>e</sub> = {}; rotation from the SLAM frame {}°; orthophoto fit residual {} m. References: straight start–end distance {} m, channel length {} m, elevations from the {}.</p>",
            esc(&e.id),
            n.v("f_h", e.correction.f_h, 4),
            n.v("f_e", e.correction.f_e, 4),
            n.v("yaw_deg", e.correction.yaw_deg, 2),
            n.v("fit_residual_m", e.correction.fit_residual_m, 2),
            n.show("quality.reference_displacement_m", q.reference_displacement_m, 1, "no end point"),
            n.show("quality.reference_distance_m", q.reference_distance_m, 1, "no end point"),
            esc(q.elevation_reference.as_deref().unwrap_or("(none)")),
        );
        let _ = writeln!(
            h,
            "<table><tr><th>trajectory</th><th>end-point bias (m)</th><th>displacement error (%)</th><th>distance error (%)</th><th>elevation bias (m)</th><th>elevation RMSE (m)</th></tr>"
        );
        for (name, key, r) in [("SLAM (raw)", "slam", &q.slam), ("corrected (DBADC)", "corrected", &q.corrected)] {
            let k = |f: &str| format!("quality.{key}.{f}");
            let _ = writeln!(
                h,
                "<tr><td>{name}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                n.show(&k("end_point_bias_m"), r.end_point_bias_m, 2, "n/a"),
                n.show(&k("displacement_error_pct"), r.displacement_error_pct, 2, "n/a"),
                n.show(&k("distance_error_pct"), r.distance_error_pct, 2, "n/a"),
                n.show(&k("elevation_bias_m"), r.elevation_bias_m, 2, "n/a"),
                n.show(&k("elevation_rmse_m"), r.elevation_rmse_m, 2, "n/a"),
            );
        }
        let _ = writeln!(h, "</table>");
        if let Some(sigma) = e.correction.horizontal_uncertainty_max_m {
            let _ = writeln!(
                h,
                "<p>The corrected positions are uncertain horizontally by up to {} m (one standard deviation, the largest along the walk: what the start, the end point and control points with their accuracies, and the orthophoto's channel leave of the fit's freedom; <code>keyframe_horizontal_uncertainty_m</code> gives it keyframe by keyframe). A bias of the channel's centreline (one wall lit, the other in shade) is not in it.</p>",
                n.v("horizontal_uncertainty_max_m", sigma, 1)
            );
        }
        if e.correction.end_point_miss_m.is_some() {
            let _ = writeln!(
                h,
                "<p class=\"note\">The referred end point also constrained the fit (the paper's Eq. 2), so the corrected end-point bias is small by construction; the distance error and the elevations are independent checks.</p>"
            );
        }
        let cps = &e.correction.control_points;
        if !cps.is_empty() {
            let misses: Vec<String> = cps
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    format!(
                        "{} m at {:.0} % of the walk (accuracy {} m)",
                        n.v(&format!("control_points.{i}.miss_m"), c.miss_m, 2),
                        100.0 * c.path_fraction,
                        c.accuracy_m
                    )
                })
                .collect();
            let _ = writeln!(
                h,
                "<p class=\"note\">{} control point(s) pinned the correction; the corrected walk passes them by {}.</p>",
                cps.len(),
                misses.join(", ")
            );
        } else if e.correction.end_point_miss_m.is_none() {
            let _ = writeln!(
                h,
                "<p class=\"note\">Uncertain: neither an end point nor control points constrained this correction, so positions far up the walk rest on the orthophoto's channel alone. Its centreline can lie metres off the bed where one wall is lit and the other in shade, and the corrected end then lies metres from the truth; two control points (a GNSS fix, a check dam read off the orthophoto) a third and two thirds along the walk pin it (docs/catalogue.md, control points).</p>"
            );
        }
        let _ = writeln!(
            h,
            "{}",
            narrow_figure(
                &format!("{}/correction.png", e.rel),
                &format!(
                    "Epoch {}: the correction over the orthophoto (the DOM's channel centreline, the raw trajectory rotated and placed only, the corrected trajectory).",
                    e.id
                )
            )
        );
    }
}

/// The reach of the largest erosion or deposition in the budget along the chainage.
fn largest(
    s: &Summary,
    f: impl Fn(&crate::change::dod::ReachBudget) -> f64,
) -> Option<(usize, &crate::change::dod::ReachBudget)> {
    s.budget_along_chainage.iter().enumerate().filter(|(_, r)| f(r) > 0.0).max_by(|a, b| f(a.1).total_cmp(&f(b.1)))
}

/// A deposit's volume in one epoch with its baseline uncertainty, or "absent".
fn volume(n: &Num, i: usize, epoch: &str, v: Option<(f64, f64)>) -> String {
    match v {
        Some((v, u)) => format!(
            "{} ± {}",
            n.v(&format!("deposits.{i}.volume_{epoch}_m3"), v, 1),
            n.v(&format!("deposits.{i}.baseline_uncertainty_{epoch}_m3"), u, 1)
        ),
        None => "absent".into(),
    }
}

fn hazard(h: &mut String, c: &ComparisonFacts) {
    let s = &c.summary;
    let file = format!("{}/summary.json", c.rel);
    let n = Num { file: &file };
    let _ = writeln!(h, "<div class=\"hazard\">\n<h2>Hazard summary, {} to {}</h2>", esc(&s.from), esc(&s.to));
    let reg = &s.registration;
    if !reg.ok {
        let _ = writeln!(
            h,
            "<p class=\"warning\"><strong>The two epochs could not be registered onto each other.</strong> Only {} of {} reaches of {} m brought them within {} m of each other (median |distance| between them over the compared range {} m). What they differ by here is misregistration, not change: no volume and no deposit is reported. Check that both epochs survey the same gully, and their corrections.</p>\n</div>",
            reg.reaches.iter().filter(|r| r.ok).count(),
            reg.reaches.len(),
            n.v("registration.reach_length_m", reg.reach_length_m, 0),
            n.v("registration.tolerance_m", reg.tolerance_m, 2),
            n.v("registration.median_m", reg.median_m, 2),
        );
        return;
    }
    if !reg.unreliable_ranges_m.is_empty() {
        let ranges: Vec<String> = reg
            .unreliable_ranges_m
            .iter()
            .enumerate()
            .map(|(i, r)| {
                format!(
                    "{}–{} m",
                    n.v(&format!("registration.unreliable_ranges_m.{i}.0"), r[0], 0),
                    n.v(&format!("registration.unreliable_ranges_m.{i}.1"), r[1], 0)
                )
            })
            .collect();
        let _ = writeln!(
            h,
            "<p class=\"warning\"><strong>Registration is unreliable at stations {}:</strong> there the aligned epochs lie more than {} m apart (median) on their surfaces, so volumes and deposits there may be misregistration rather than change. They are marked below and included in the totals.</p>",
            ranges.join(", "),
            n.v("registration.tolerance_m", reg.tolerance_m, 2)
        );
    }
    let poor: Vec<String> = s
        .deposits
        .iter()
        .enumerate()
        .filter(|(_, d)| d.baseline_poor)
        .map(|(i, d)| n.v(&format!("deposits.{i}.station_m"), d.station_m, 0))
        .collect();
    if !poor.is_empty() {
        let _ = writeln!(
            h,
            "<p class=\"warning\"><strong>{} of {} deposits rest on an uncertain baseline</strong> (stations {} m): the baseline's own error over their footprint is more than half their volume, so each may be bare ground the bed and wall baseline misses as much as a deposit. They are marked below, with their uncertainty, and counted in the totals.</p>",
            poor.len(),
            s.deposits.len(),
            poor.join(", ")
        );
    }
    let flag = |st: f64| {
        if reg.unreliable_at(st) { " <span class=\"warning\">(registration unreliable here)</span>" } else { "" }
    };
    let mut p = String::new();
    let present: Vec<(usize, &crate::change::deposits::Deposit)> =
        s.deposits.iter().enumerate().filter(|(_, d)| d.centroid_to.is_some()).collect();
    let _ = write!(
        p,
        "Over the compared channel, stations {}–{} m, the {} survey finds {} loose deposit bodies of {} m³ in all, material a debris flow can entrain",
        n.v("station_range_m.0", s.station_range_m[0], 1),
        n.v("station_range_m.1", s.station_range_m[1], 1),
        esc(&s.to),
        n.v("loose_deposits_to", s.loose_deposits_to as f64, 0),
        n.v("loose_volume_to_m3", s.loose_volume_to_m3, 0)
    );
    if let Some((i, d)) = present.iter().max_by(|a, b| a.1.volume_to_m3.total_cmp(&b.1.volume_to_m3)) {
        let _ = write!(
            p,
            "; the largest holds {} ± {} m³ at station {} m{}{}",
            n.v(&format!("deposits.{i}.volume_to_m3"), d.volume_to_m3, 0),
            n.v(&format!("deposits.{i}.baseline_uncertainty_to_m3"), d.baseline_uncertainty_to_m3, 0),
            n.v(&format!("deposits.{i}.station_m"), d.station_m, 0),
            flag(d.station_m),
            if d.baseline_poor { " <span class=\"warning\">(uncertain baseline)</span>" } else { "" }
        );
    }
    p.push_str(". ");
    let word = if s.net_m3.abs() <= s.net_uncertainty_m3 {
        "a net change within its uncertainty"
    } else if s.net_m3 > 0.0 {
        "a net gain of material (aggradation)"
    } else {
        "a net loss of material (degradation)"
    };
    let _ = write!(
        p,
        "Since {}, {} ± {} m³ were eroded and {} ± {} m³ deposited, {word}: {} ± {} m³{}. ",
        esc(&s.from),
        n.v("erosion_m3", s.erosion_m3, 0),
        n.v("erosion_uncertainty_m3", s.erosion_uncertainty_m3, 0),
        n.v("deposition_m3", s.deposition_m3, 0),
        n.v("deposition_uncertainty_m3", s.deposition_uncertainty_m3, 0),
        n.v("net_m3", s.net_m3, 0),
        n.v("net_uncertainty_m3", s.net_uncertainty_m3, 0),
        if reg.unreliable_ranges_m.is_empty() { "" } else { " (unreliable reaches included)" }
    );
    let reach_flag = |r: &crate::change::dod::ReachBudget| {
        let unsure = reg.unreliable_ranges_m.iter().any(|u| r.station_from_m < u[1] && r.station_to_m > u[0]);
        if unsure { " <span class=\"warning\">(registration unreliable here)</span>" } else { "" }
    };
    if let Some((i, r)) = largest(s, |r| r.erosion_m3) {
        let _ = write!(
            p,
            "The most erosion was between stations {} and {} m ({} m³{})",
            n.v(&format!("budget_along_chainage.{i}.station_from_m"), r.station_from_m, 0),
            n.v(&format!("budget_along_chainage.{i}.station_to_m"), r.station_to_m, 0),
            n.v(&format!("budget_along_chainage.{i}.erosion_m3"), r.erosion_m3, 0),
            reach_flag(r)
        );
        if let Some((j, r)) = largest(s, |r| r.deposition_m3) {
            let _ = write!(
                p,
                ", the most deposition between {} and {} m ({} m³{})",
                n.v(&format!("budget_along_chainage.{j}.station_from_m"), r.station_from_m, 0),
                n.v(&format!("budget_along_chainage.{j}.station_to_m"), r.station_to_m, 0),
                n.v(&format!("budget_along_chainage.{j}.deposition_m3"), r.deposition_m3, 0),
                reach_flag(r)
            );
        }
        p.push_str(". ");
    }
    for (i, d) in s.deposits.iter().enumerate() {
        let k = |f: &str| format!("deposits.{i}.{f}");
        match (d.centroid_from, d.centroid_to, d.migration_m) {
            (Some(_), Some(_), Some(m)) if m >= 1.0 => {
                let kind = if (d.volume_to_m3 - d.volume_from_m3).abs() < 0.25 * d.volume_from_m3 {
                    "moved down the channel as a body (a collapse or slide: relocated, not lost)"
                } else if d.volume_to_m3 < d.volume_from_m3 {
                    "moved and lost material"
                } else {
                    "moved and grew"
                };
                let _ = write!(
                    p,
                    "The deposit at station {} m {kind}: {} m, from {} to {} m³{}. ",
                    n.v(&k("station_m"), d.station_m, 0),
                    n.v(&k("migration_m"), m, 1),
                    n.v(&k("volume_from_m3"), d.volume_from_m3, 0),
                    n.v(&k("volume_to_m3"), d.volume_to_m3, 0),
                    flag(d.station_m)
                );
            }
            (None, Some(_), _) => {
                let _ = write!(
                    p,
                    "A new deposit of {} m³ lies at station {} m{}. ",
                    n.v(&k("volume_to_m3"), d.volume_to_m3, 0),
                    n.v(&k("station_m"), d.station_m, 0),
                    flag(d.station_m)
                );
            }
            (Some(_), None, _) => {
                let _ = write!(
                    p,
                    "The deposit of {} m³ at station {} m is gone{}. ",
                    n.v(&k("volume_from_m3"), d.volume_from_m3, 0),
                    n.v(&k("station_m"), d.station_m, 0),
                    flag(d.station_m)
                );
            }
            _ => {}
        }
    }
    let w = &s.wall_change;
    if let (Some(r), Some(st)) = (w.largest_retreat_m, w.largest_retreat_station_m)
        && w.significant_retreat > 0
    {
        let _ = write!(
            p,
            "Measured in 3-D, the channel's surfaces (banks, walls, deposit faces) retreated beyond their level of detection at {} of {} points, the most at station {} m (M3C2 distance {} m); retreating banks feed the next flow.",
            n.v("wall_change.significant_retreat", w.significant_retreat as f64, 0),
            n.v("wall_change.measured", w.measured as f64, 0),
            n.v("wall_change.largest_retreat_station_m", st, 0),
            n.v("wall_change.largest_retreat_m", r, 2)
        );
    }
    let _ = writeln!(h, "<p>{p}</p>\n</div>");
}

/// The registration check, reach by reach.
fn registration_table(h: &mut String, s: &Summary, n: &Num) {
    let reg = &s.registration;
    let _ = writeln!(h, "<h3>Registration check</h3>");
    let _ = writeln!(
        h,
        "<p>How far apart the aligned epochs lie on their surfaces: the |distance| from every sampled point of the later epoch to the reference's surface, over every point of each reach, not only the fit's inliers (real change raises the 90th percentile; misregistration raises the median). A reach passes when its median is at most {} m. Over the compared range: median {} m, 90th percentile {} m.</p>",
        n.v("registration.tolerance_m", reg.tolerance_m, 2),
        n.v("registration.median_m", reg.median_m, 3),
        n.v("registration.p90_m", reg.p90_m, 3),
    );
    let _ = writeln!(
        h,
        "<table><tr><th>stations (m)</th><th>median (m)</th><th>90th percentile (m)</th><th>points</th><th>fit's loosest direction, 1σ (m)</th><th></th></tr>"
    );
    for (i, r) in reg.reaches.iter().enumerate() {
        let k = |f: &str| format!("registration.reaches.{i}.{f}");
        let _ = writeln!(
            h,
            "<tr><td>{}–{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            n.v(&k("station_from_m"), r.station_from_m, 0),
            n.v(&k("station_to_m"), r.station_to_m, 0),
            n.show(&k("median_m"), Some(r.median_m), 3, "no data"),
            n.show(&k("p90_m"), Some(r.p90_m), 3, "no data"),
            n.v(&k("points"), r.points as f64, 0),
            n.v(&k("weak_sigma_m"), r.weak_sigma_m, 3),
            if r.ok { "passes" } else { "<span class=\"warning\">fails</span>" },
        );
    }
    let _ = writeln!(h, "</table>");
}

fn comparison(h: &mut String, c: &ComparisonFacts) {
    let s = &c.summary;
    let file = format!("{}/summary.json", c.rel);
    let n = Num { file: &file };
    let fig = |name: &str| format!("{}/{name}", c.rel);
    let _ = writeln!(h, "<h2>Change from {} to {}</h2>", esc(&s.from), esc(&s.to));
    let _ = writeln!(
        h,
        "{}",
        figure(
            &fig(FIG_TRAJECTORIES),
            "Both epochs' corrected trajectories over the orthophoto, with the reference epoch's chainage every 100 m."
        )
    );
    let a = &s.alignment;
    let _ = writeln!(
        h,
        "<p>The later epoch was registered onto the reference reach by reach along the chainage ({} reaches, each a rigid motion found by a search of both epochs' height maps and refined by robust point-to-plane ICP, blended into one smooth deformation): overall rotation {}°, translation {} m east, {} m north, {} m up; median residual of the fit's inliers {} m before and {} m after, RMS {} m.</p>",
        a.reaches.len(),
        n.v("alignment.yaw_deg", a.yaw_deg, 3),
        n.v("alignment.translation.0", a.translation[0], 2),
        n.v("alignment.translation.1", a.translation[1], 2),
        n.v("alignment.translation.2", a.translation[2], 2),
        n.v("alignment.median_residual_before_m", a.median_residual_before_m, 3),
        n.v("alignment.median_residual_after_m", a.median_residual_after_m, 3),
        n.v("alignment.rms_residual_after_m", a.rms_residual_after_m, 3),
    );
    registration_table(h, s, &n);
    if !s.registration.ok {
        let _ = writeln!(
            h,
            "<p class=\"warning\"><strong>No volumes are reported:</strong> the epochs could not be registered (above).</p>"
        );
        return;
    }
    let _ = writeln!(h, "<h3>Volume budget</h3>");
    let _ = writeln!(
        h,
        "<p>From the DEM of difference on the two DEMs' common grid, each cell counted only where its change exceeds its own level of detection (median {} m); overhung and gap-filled cells left out. The cross sections give a second estimate.</p>",
        n.v("lod_m", s.lod_m, 3)
    );
    let Some(v) = &s.volumes_from_sections else { return };
    let _ = writeln!(
        h,
        "<table><tr><th></th><th>erosion (m³)</th><th>deposition (m³)</th><th>net (m³)</th></tr>\n<tr><td>DEM of difference (± 95 %)</td><td>{} ± {}</td><td>{} ± {}</td><td>{} ± {}</td></tr>\n<tr><td>between {} cross sections {} m apart</td><td>{}</td><td>{}</td><td>{}</td></tr></table>",
        n.v("erosion_m3", s.erosion_m3, 1),
        n.v("erosion_uncertainty_m3", s.erosion_uncertainty_m3, 1),
        n.v("deposition_m3", s.deposition_m3, 1),
        n.v("deposition_uncertainty_m3", s.deposition_uncertainty_m3, 1),
        n.v("net_m3", s.net_m3, 1),
        n.v("net_uncertainty_m3", s.net_uncertainty_m3, 1),
        n.v("volumes_from_sections.sections", v.sections as f64, 0),
        n.v("volumes_from_sections.spacing_m", v.spacing_m, 0),
        n.v("volumes_from_sections.erosion_m3", v.erosion_m3, 1),
        n.v("volumes_from_sections.deposition_m3", v.deposition_m3, 1),
        n.v("volumes_from_sections.net_m3", v.net_m3, 1),
    );
    let _ = writeln!(
        h,
        "{}",
        figure(
            &fig(FIG_DOD),
            "DEM of difference (later minus earlier): red lowering (erosion), blue raising (deposition), grey compared but within the level of detection."
        )
    );
    let _ = writeln!(
        h,
        "{}",
        figure(
            &fig(FIG_ALONG),
            "Erosion (below the axis) and deposition (above) per reach along the chainage, from the DEM of difference."
        )
    );

    let _ = writeln!(h, "<h3>Deposits</h3>");
    let _ = writeln!(
        h,
        "<p>Bodies of loose material above the channel's bed and walls in each epoch, matched across the epochs; migration is the horizontal movement of the centroid.</p>\n<table><tr><th>station (m)</th><th>volume {} (m³)</th><th>volume {} (m³)</th><th>change (m³)</th><th>migration (m)</th><th>registration</th><th>baseline</th></tr>",
        esc(&s.from),
        esc(&s.to)
    );
    for (i, d) in s.deposits.iter().enumerate() {
        let k = |f: &str| format!("deposits.{i}.{f}");
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            n.v(&k("station_m"), d.station_m, 1),
            volume(&n, i, "from", d.centroid_from.map(|_| (d.volume_from_m3, d.baseline_uncertainty_from_m3))),
            volume(&n, i, "to", d.centroid_to.map(|_| (d.volume_to_m3, d.baseline_uncertainty_to_m3))),
            n.v(&k("volume_change_m3"), d.volume_change_m3, 1),
            n.show(&k("migration_m"), d.migration_m, 1, "—"),
            if d.unreliable { "<span class=\"warning\">unreliable</span>" } else { "checked" },
            if d.baseline_poor {
                "<span class=\"warning\">uncertain: may be bare ground</span>"
            } else {
                "error under half the volume"
            },
        );
    }
    let _ = writeln!(h, "</table>");

    let _ = writeln!(h, "<h3>Channel profile and cross sections</h3>");
    let _ = writeln!(
        h,
        "{}",
        figure(
            &fig(FIG_PROFILE),
            "The thalweg (lowest point of each cross section) of both epochs along the chainage, and its change."
        )
    );
    let _ = writeln!(h, "<div class=\"sections\">");
    for (i, r) in s.report_stations.iter().enumerate() {
        let ReportStation { station_m, erosion_area_m2, deposition_area_m2, named } = *r;
        let why = if named { "a named typical section" } else { "one of the largest changes" };
        let k = |f: &str| format!("report_stations.{i}.{f}");
        let caption = format!(
            "Cross section at station {} m ({why}): erosion {} m², deposition {} m².",
            n.v(&k("station_m"), station_m, 1),
            n.v(&k("erosion_area_m2"), erosion_area_m2, 2),
            n.v(&k("deposition_area_m2"), deposition_area_m2, 2)
        );
        let _ = writeln!(
            h,
            "<figure><img src=\"{}\" alt=\"cross section at station {station_m:.1} m\"><figcaption>{caption}</figcaption></figure>",
            esc(&fig(&section_figure(station_m)))
        );
    }

    let _ = writeln!(h, "</div>");
    let w = &s.wall_change;
    let _ = writeln!(h, "<h3>Wall change</h3>");
    let _ = writeln!(
        h,
        "<p>Where overhangs defeat a DEM, the change is measured in 3-D (M3C2) along the local normals of {} core points ({} measured): {} retreat and {} grow beyond their level of detection. The core points and their distances are <code>m3c2.laz</code>, for CloudCompare (with <code>--full-clouds</code>, <code>map_change.laz</code> also gives every point of the reference's smoothed map the distance of its nearest core point).</p>",
        n.v("wall_change.core_points", w.core_points as f64, 0),
        n.v("wall_change.measured", w.measured as f64, 0),
        n.v("wall_change.significant_retreat", w.significant_retreat as f64, 0),
        n.v("wall_change.significant_growth", w.significant_growth as f64, 0),
    );
    let _ = writeln!(
        h,
        "{}",
        figure(
            &fig(FIG_WALLS),
            "The walls unrolled along the chainage: M3C2 distance (red retreat, blue growth), grey within the level of detection."
        )
    );
    let _ = writeln!(
        h,
        "<p class=\"note\">Products: <a href=\"{0}/summary.json\">summary.json</a>, <a href=\"{0}/sections.csv\">sections.csv</a>, <a href=\"{0}/deposits.csv\">deposits.csv</a>, <a href=\"{0}/dod.tif\">dod.tif</a>, <a href=\"{0}/entrainment.tif\">entrainment.tif</a> (loose-deposit thickness of {1}, for r.avaflow).</p>",
        esc(&c.rel),
        esc(&s.to)
    );
}
