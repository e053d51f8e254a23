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
use askama::Template;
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

/// Who wrote the report, as its last line says.
const TOOL: &str = concat!(env!("CARGO_PKG_NAME"), " ", env!("CARGO_PKG_VERSION"));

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

/// A figure, full width or narrower than the page (tall maps).
struct Figure {
    src: String,
    caption: String,
    narrow: bool,
}

impl Figure {
    fn new(src: &str, caption: &str) -> Figure {
        Figure { src: esc(src), caption: caption.to_string(), narrow: false }
    }
    /// The figure's markup.
    fn html(&self) -> String {
        let class = if self.narrow { " class=\"narrow\"" } else { "" };
        format!(
            "<figure{class}><img src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>",
            self.src,
            esc(&self.caption),
            self.caption
        )
    }
}

/// The page: `templates/report.html`, filled from the products. Every value a view
/// holds is HTML already (numbers marked with their source, text escaped), so the
/// template escapes nothing.
#[derive(Template)]
#[template(path = "report.html", escape = "none")]
struct Page {
    site: String,
    crs: String,
    hazards: Vec<HazardView>,
    epochs: Vec<EpochRow>,
    corrections: Vec<CorrectionView>,
    comparisons: Vec<ComparisonView>,
}

/// A row of the table of epochs.
struct EpochRow {
    id: String,
    date: String,
    cells: Vec<String>,
}

/// One epoch's correction quality.
struct CorrectionView {
    id: String,
    georeferenced: bool,
    /// A georeferenced epoch with a trajectory (its own chainage and sections).
    has_trajectory: bool,
    f_h: String,
    f_e: String,
    yaw: String,
    fit_residual: String,
    displacement: String,
    distance: String,
    elevation_reference: String,
    /// What the barometer's weather fit found, where it was tried.
    weather: Option<String>,
    /// How well the elevations are known at the walk's end.
    elevation_uncertainty: Option<String>,
    /// What the map's footprint on the orthophoto changed, where it was tried.
    footprint: Option<String>,
    /// The corrected keyframes outside the orthophoto's channel, where there are any.
    outside: Option<String>,
    /// (name, end-point bias, displacement error, distance error, elevation bias, RMSE)
    rows: Vec<(&'static str, [String; 5])>,
    uncertainty: Option<String>,
    end_point_given: bool,
    control_count: usize,
    control_misses: String,
    figure: Figure,
}

/// The hazard summary of one comparison.
struct HazardView {
    from: String,
    to: String,
    registered: bool,
    reaches_ok: usize,
    reaches: usize,
    reach_length: String,
    tolerance: String,
    median: String,
    unreliable: Option<String>,
    poor: Option<(usize, usize, String)>,
    /// The bodies set apart as no deposit found: how many ("3 further bodies are"),
    /// their stations, the largest one's volume.
    uncertain: Option<(String, String, String)>,
    /// The paragraph, sentence by sentence.
    sentences: Vec<String>,
}

/// A reach of the registration check.
struct ReachRow {
    cells: Vec<String>,
    ok: bool,
    ambiguous: bool,
    beyond_search: bool,
}

/// A deposit's row.
struct DepositRow {
    cells: Vec<String>,
    unreliable: bool,
    baseline_poor: bool,
    /// One of `uncertain_bodies`: not a deposit found, counted nowhere.
    set_apart: bool,
}

/// A cross-section figure.
struct SectionFigure {
    src: String,
    station: String,
    caption: String,
}

/// One comparison's section of the page.
struct ComparisonView {
    from: String,
    to: String,
    rel: String,
    trajectories: Figure,
    reaches: usize,
    alignment: Vec<String>,
    /// The reaches whose height or gradient was levelled to their neighbours'.
    levelled: Option<String>,
    /// The reaches that departed from their neighbours' heights and kept their own.
    kept: Option<String>,
    tolerance: String,
    /// How far the coarse search looks (m): a reach moved farther fails.
    search_m: f64,
    reg_median: String,
    reg_p90: String,
    reach_rows: Vec<ReachRow>,
    registered: bool,
    lod: String,
    /// The budget table's cells (DoD ± uncertainty, then the sections' estimate), when
    /// the sections gave one.
    budget: Option<Vec<String>>,
    dod: Figure,
    along: Figure,
    deposits: Vec<DepositRow>,
    profile: Figure,
    sections: Vec<SectionFigure>,
    walls: Vec<String>,
    walls_figure: Figure,
    /// Where the chainage runs along the later epoch's trajectory (the reference
    /// has none), the sentence that says so.
    chainage_note: Option<String>,
}

fn render(cat: &Catalogue, epochs: &[EpochFacts], comps: &[ComparisonFacts]) -> String {
    let page = Page {
        site: esc(&cat.site.name),
        crs: esc(&cat.site.crs),
        hazards: comps.iter().map(hazard).collect(),
        epochs: epochs.iter().map(|e| epoch_row(cat, e)).collect(),
        corrections: epochs.iter().map(correction_view).collect(),
        comparisons: comps.iter().map(comparison).collect(),
    };
    // (a template's last newline is not rendered)
    page.render().expect("the report's template renders from plain strings") + "\n"
}

fn epoch_row(cat: &Catalogue, e: &EpochFacts) -> EpochRow {
    let (ef, cf) = (format!("{}/epoch.json", e.rel), format!("{}/correction.json", e.rel));
    let (n, c) = (Num { file: &ef }, Num { file: &cf });
    let date = cat.epoch(&e.id).map(|x| x.date.to_string()).unwrap_or_else(|| e.summary.date.clone());
    EpochRow {
        id: esc(&e.id),
        date: esc(&date),
        cells: vec![
            n.show("path_length_m", e.summary.path_length_m, 1, "no trajectory"),
            n.v("points", e.summary.points as f64, 0),
            c.v("keyframes", e.correction.keyframes as f64, 0),
            n.v("sections", e.summary.sections as f64, 0),
            n.v("dem.cell_m", e.summary.dem.cell_m, 2),
            n.v("dem.data_cells", e.summary.dem.data_cells as f64, 0),
        ],
    }
}

fn correction_view(e: &EpochFacts) -> CorrectionView {
    let cf = format!("{}/correction.json", e.rel);
    let n = Num { file: &cf };
    let (c, q) = (&e.correction, &e.correction.quality);
    let rows = [("SLAM (raw)", "slam", &q.slam), ("corrected (DBADC)", "corrected", &q.corrected)]
        .map(|(name, key, r)| {
            let k = |f: &str| format!("quality.{key}.{f}");
            (
                name,
                [
                    n.show(&k("end_point_bias_m"), r.end_point_bias_m, 2, "n/a"),
                    n.show(&k("displacement_error_pct"), r.displacement_error_pct, 2, "n/a"),
                    n.show(&k("distance_error_pct"), r.distance_error_pct, 2, "n/a"),
                    n.show(&k("elevation_bias_m"), r.elevation_bias_m, 2, "n/a"),
                    n.show(&k("elevation_rmse_m"), r.elevation_rmse_m, 2, "n/a"),
                ],
            )
        })
        .to_vec();
    let control_misses = c
        .control_points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            format!(
                "{} m at {:.0} % of the walk (accuracy {} m)",
                n.v(&format!("control_points.{i}.miss_m"), p.miss_m, 2),
                100.0 * p.path_fraction,
                p.accuracy_m
            )
        })
        .collect::<Vec<_>>()
        .join(", ");
    let caption = format!(
        "Epoch {}: the correction over the orthophoto (the DOM's channel centreline, the raw trajectory rotated and placed only, the corrected trajectory).",
        e.id
    );
    CorrectionView {
        id: esc(&e.id),
        georeferenced: c.georeferenced,
        has_trajectory: c.trajectory_start.is_some(),
        f_h: n.v("f_h", c.f_h, 4),
        f_e: n.v("f_e", c.f_e, 4),
        yaw: n.v("yaw_deg", c.yaw_deg, 2),
        fit_residual: n.v("fit_residual_m", c.fit_residual_m, 2),
        displacement: n.show("quality.reference_displacement_m", q.reference_displacement_m, 1, "no end point"),
        distance: n.show("quality.reference_distance_m", q.reference_distance_m, 1, "no end point"),
        elevation_reference: esc(q.elevation_reference.as_deref().unwrap_or("(none)")),
        weather: c.weather_fit.map(|w| {
            let drift = format!(
                "{} ± {} m",
                n.show("weather_fit.drift_m", Some(w.drift_m), 1, "undetermined"),
                n.show("weather_fit.drift_sigma_m", Some(w.drift_sigma_m), 1, "∞")
            );
            if w.used {
                format!("The barometer's weather drift over the walk, {drift}, was fitted apart from SLAM's vertical scale and removed.")
            } else if w.drift_sigma_m <= crate::correct::vertical::WEATHER_MAX_SIGMA_M {
                format!(
                    "The barometer's weather drift over the walk, fitted apart from SLAM's vertical scale, is {drift}: not told from none, so none was removed."
                )
            } else {
                format!(
                    "The barometer's climb may hold weather: fitted apart from SLAM's vertical scale, its drift over the walk would be {drift}, too uncertain to remove (the walk climbs nearly in step with time, so a weather that is not quite linear moves the fit by metres); the elevations at the far end may be off by as much."
                )
            }
        }),
        elevation_uncertainty: c.elevation_uncertainty_m.map(|s| n.v("elevation_uncertainty_m", s, 1)),
        footprint: c.footprint.as_ref().map(|f| {
            if f.applied {
                format!(
                    "With no end point or control point, the map's footprint on the orthophoto (the map's heights against the DOM's grey levels, where they share the most information) refined the orthophoto centreline fit's scale by a factor of {} and its rotation by {}°: information {} → {} nats over {} cells of a metre. The orthophoto's channel lies {} m to the walk's left of where the map's heights place it (a lit wall as bright as the bed, a shadow). {}",
                    n.v("footprint.scale", f.scale, 4),
                    n.v("footprint.rotation_deg", f.rotation_deg, 2),
                    n.v("footprint.information_before", f.information_before, 3),
                    n.v("footprint.information_after", f.information_after, 3),
                    f.cells,
                    n.v("footprint.across_m", f.across_m, 1),
                    match f.scale_sigma {
                        Some(s) => format!(
                            "The scale it found is known to ±{} (1σ, from how far it moves with each tenth of the walk left out in turn), and that is the scale's share of the uncertainty below; the rest of it, the rotation's included, is the centreline fit's (a bias of the orthophoto's along the whole walk moves the rotation, and no tenth left out shows it).",
                            n.v("footprint.scale_sigma", s, 4)
                        ),
                        None => "With one tenth of the walk left out, the scale it finds moves beyond its search: it rests on that stretch, and the uncertainty below is the centreline fit's.".to_string(),
                    }
                )
            } else {
                format!(
                    "The map's footprint on the orthophoto was compared with it but not used: the scale it asks for ({}) lies at the edge of its search, so the map and the orthophoto do not agree on one. The centreline fit stands.",
                    n.v("footprint.scale", f.scale, 4)
                )
            }
        }),
        outside: c.outside_channel.filter(|o| o.keyframes > 0).map(|o| {
            format!(
                "{} of the {} corrected keyframes lie outside the orthophoto's channel as it was found (its bright band), the farthest {} m from it. The walker was in the channel: either the correction is off there by at least as much, or the band misses part of the bed (a shadow, water).",
                o.keyframes,
                c.keyframes,
                n.show("outside_channel.farthest_m", Some(o.farthest_m).filter(|d| d.is_finite()), 1, "(off the orthophoto)")
            )
        }),
        rows,
        uncertainty: c.horizontal_uncertainty_max_m.map(|s| n.v("horizontal_uncertainty_max_m", s, 1)),
        end_point_given: c.end_point_miss_m.is_some(),
        control_count: c.control_points.len(),
        control_misses,
        figure: Figure { narrow: true, ..Figure::new(&format!("{}/correction.png", e.rel), &caption) },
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
fn volume(n: &Num, row: &str, epoch: &str, v: Option<(f64, f64)>) -> String {
    match v {
        Some((v, u)) => format!(
            "{} ± {}",
            n.v(&format!("{row}.volume_{epoch}_m3"), v, 1),
            n.v(&format!("{row}.baseline_uncertainty_{epoch}_m3"), u, 1)
        ),
        None => "absent".into(),
    }
}

/// " ± u" (its key in the summary) where `u` is known; nothing where not.
fn plus_minus(n: &Num, key: &str, u: Option<f64>, decimals: usize) -> String {
    match u {
        Some(u) if u.is_finite() => format!(" ± {}", n.v(key, u, decimals)),
        _ => String::new(),
    }
}

/// A warning beside a number from where registration is unreliable.
const UNRELIABLE: &str = " <span class=\"warning\">(registration unreliable here)</span>";

fn hazard(c: &ComparisonFacts) -> HazardView {
    let s = &c.summary;
    let file = format!("{}/summary.json", c.rel);
    let n = Num { file: &file };
    let reg = &s.registration;
    let unreliable = (!reg.unreliable_ranges_m.is_empty()).then(|| {
        reg.unreliable_ranges_m
            .iter()
            .enumerate()
            .map(|(i, r)| {
                format!(
                    "{}–{} m",
                    n.v(&format!("registration.unreliable_ranges_m.{i}.0"), r[0], 0),
                    n.v(&format!("registration.unreliable_ranges_m.{i}.1"), r[1], 0)
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    });
    let poor: Vec<String> = s
        .deposits
        .iter()
        .enumerate()
        .filter(|(_, d)| d.baseline_poor)
        .map(|(i, d)| n.v(&format!("deposits.{i}.station_m"), d.station_m, 0))
        .collect();
    HazardView {
        from: esc(&s.from),
        to: esc(&s.to),
        registered: reg.ok,
        reaches_ok: reg.reaches.iter().filter(|r| r.ok).count(),
        reaches: reg.reaches.len(),
        reach_length: n.v("registration.reach_length_m", reg.reach_length_m, 0),
        tolerance: n.v("registration.tolerance_m", reg.tolerance_m, 2),
        median: n.v("registration.median_m", reg.median_m, 2),
        unreliable,
        poor: (!poor.is_empty()).then(|| (poor.len(), s.deposits.len(), poor.join(", "))),
        uncertain: uncertain_bodies(s, &n),
        sentences: if reg.ok { hazard_sentences(s, &n) } else { Vec::new() },
    }
}

/// The bodies set apart from the deposits (`uncertain_bodies`): how many, their
/// stations and the largest one's volume, as the summary gives them.
fn uncertain_bodies(s: &Summary, n: &Num) -> Option<(String, String, String)> {
    let u = &s.uncertain_bodies;
    let stations: Vec<String> =
        (0..u.len()).map(|i| n.v(&format!("uncertain_bodies.{i}.station_m"), u[i].station_m, 0)).collect();
    let (largest, side, v) = (u.iter().enumerate())
        .flat_map(|(i, d)| [(i, "from", d.volume_from_m3), (i, "to", d.volume_to_m3)])
        .max_by(|a, b| a.2.total_cmp(&b.2))?;
    let count = if u.len() == 1 { "1 further body is".to_string() } else { format!("{} further bodies are", u.len()) };
    Some((count, stations.join(", "), n.v(&format!("uncertain_bodies.{largest}.volume_{side}_m3"), v, 0)))
}

/// The hazard paragraph: what the later survey finds, the budget, where change was
/// largest, what each deposit did, and the walls.
fn hazard_sentences(s: &Summary, n: &Num) -> Vec<String> {
    let reg = &s.registration;
    let flag = |st: f64| if reg.unreliable_at(st) { UNRELIABLE } else { "" };
    let mut out = Vec::new();
    let mut found = format!(
        "Over the compared channel, stations {}–{} m, the {} survey finds {} loose deposit bodies of {} m³ in all, material a debris flow can entrain",
        n.v("station_range_m.0", s.station_range_m[0], 1),
        n.v("station_range_m.1", s.station_range_m[1], 1),
        esc(&s.to),
        n.v("loose_deposits_to", s.loose_deposits_to as f64, 0),
        n.v("loose_volume_to_m3", s.loose_volume_to_m3, 0)
    );
    let present = s.deposits.iter().enumerate().filter(|(_, d)| d.centroid_to.is_some());
    if let Some((i, d)) = present.max_by(|a, b| a.1.volume_to_m3.total_cmp(&b.1.volume_to_m3)) {
        found += &format!(
            "; the largest holds {} ± {} m³ at station {} m{}{}",
            n.v(&format!("deposits.{i}.volume_to_m3"), d.volume_to_m3, 0),
            n.v(&format!("deposits.{i}.baseline_uncertainty_to_m3"), d.baseline_uncertainty_to_m3, 0),
            n.v(&format!("deposits.{i}.station_m"), d.station_m, 0),
            flag(d.station_m),
            if d.baseline_poor { " <span class=\"warning\">(uncertain baseline)</span>" } else { "" }
        );
    }
    out.push(found + ". ");
    let word = if s.net_m3.abs() <= s.net_uncertainty_m3 {
        "a net change within its uncertainty"
    } else if s.net_m3 > 0.0 {
        "a net gain of material (aggradation)"
    } else {
        "a net loss of material (degradation)"
    };
    out.push(format!(
        "Since {}, {} ± {} m³ were eroded and {} ± {} m³ deposited, {word}: {} ± {} m³{}. ",
        esc(&s.from),
        n.v("erosion_m3", s.erosion_m3, 0),
        n.v("erosion_uncertainty_m3", s.erosion_uncertainty_m3, 0),
        n.v("deposition_m3", s.deposition_m3, 0),
        n.v("deposition_uncertainty_m3", s.deposition_uncertainty_m3, 0),
        n.v("net_m3", s.net_m3, 0),
        n.v("net_uncertainty_m3", s.net_uncertainty_m3, 0),
        if reg.unreliable_ranges_m.is_empty() { "" } else { " (unreliable reaches included)" }
    ));
    let reach_flag = |r: &crate::change::dod::ReachBudget| {
        let unsure = reg.unreliable_ranges_m.iter().any(|u| r.station_from_m < u[1] && r.station_to_m > u[0]);
        if unsure { UNRELIABLE } else { "" }
    };
    let reach = |i: usize, r: &crate::change::dod::ReachBudget, what: &str, v: f64| {
        let k = |f: &str| format!("budget_along_chainage.{i}.{f}");
        (
            n.v(&k("station_from_m"), r.station_from_m, 0),
            n.v(&k("station_to_m"), r.station_to_m, 0),
            n.v(&k(what), v, 0),
            reach_flag(r),
        )
    };
    if let Some((i, r)) = largest(s, |r| r.erosion_m3) {
        let (a, b, v, f) = reach(i, r, "erosion_m3", r.erosion_m3);
        let mut most = format!("The most erosion was between stations {a} and {b} m ({v} m³{f})");
        if let Some((j, r)) = largest(s, |r| r.deposition_m3) {
            let (a, b, v, f) = reach(j, r, "deposition_m3", r.deposition_m3);
            most += &format!(", the most deposition between {a} and {b} m ({v} m³{f})");
        }
        out.push(most + ". ");
    }
    for (i, d) in s.deposits.iter().enumerate() {
        let k = |f: &str| format!("deposits.{i}.{f}");
        match (d.centroid_from, d.centroid_to, d.migration_m) {
            (Some(_), Some(_), Some(m)) if m >= 1.0 && d.migration_uncertainty_m.is_some_and(|u| m <= 2.0 * u) => {
                out.push(format!(
                    "The deposit at station {} m, from {} to {} m³, shifted its centroid by {} ± {} m, within twice that uncertainty (its baseline, outline and registration): it may not have moved{}. ",
                    n.v(&k("station_m"), d.station_m, 0),
                    n.v(&k("volume_from_m3"), d.volume_from_m3, 0),
                    n.v(&k("volume_to_m3"), d.volume_to_m3, 0),
                    n.v(&k("migration_m"), m, 1),
                    n.show(&k("migration_uncertainty_m"), d.migration_uncertainty_m, 1, "n/a"),
                    flag(d.station_m)
                ));
            }
            (Some(_), Some(_), Some(m)) if m >= 1.0 => {
                let kind = if (d.volume_to_m3 - d.volume_from_m3).abs() < 0.25 * d.volume_from_m3 {
                    "moved down the channel as a body (a collapse or slide: relocated, not lost)"
                } else if d.volume_to_m3 < d.volume_from_m3 {
                    "moved and lost material"
                } else {
                    "moved and grew"
                };
                out.push(format!(
                    "The deposit at station {} m {kind}: {}{} m, from {} to {} m³{}. ",
                    n.v(&k("station_m"), d.station_m, 0),
                    n.v(&k("migration_m"), m, 1),
                    plus_minus(n, &k("migration_uncertainty_m"), d.migration_uncertainty_m, 1),
                    n.v(&k("volume_from_m3"), d.volume_from_m3, 0),
                    n.v(&k("volume_to_m3"), d.volume_to_m3, 0),
                    flag(d.station_m)
                ));
            }
            (None, Some(_), _) => out.push(format!(
                "A new deposit of {} m³ lies at station {} m{}. ",
                n.v(&k("volume_to_m3"), d.volume_to_m3, 0),
                n.v(&k("station_m"), d.station_m, 0),
                flag(d.station_m)
            )),
            (Some(_), None, _) => out.push(format!(
                "The deposit of {} m³ at station {} m is gone{}. ",
                n.v(&k("volume_from_m3"), d.volume_from_m3, 0),
                n.v(&k("station_m"), d.station_m, 0),
                flag(d.station_m)
            )),
            _ => {}
        }
    }
    let w = &s.wall_change;
    if let (Some(r), Some(st)) = (w.largest_retreat_m, w.largest_retreat_station_m)
        && w.significant_retreat > 0
    {
        out.push(format!(
            "Measured in 3-D, the channel's surfaces (banks, walls, deposit faces) retreated beyond their level of detection at {} of {} points, the most at station {} m (M3C2 distance {} m); retreating banks feed the next flow.",
            n.v("wall_change.significant_retreat", w.significant_retreat as f64, 0),
            n.v("wall_change.measured", w.measured as f64, 0),
            n.v("wall_change.largest_retreat_station_m", st, 0),
            n.v("wall_change.largest_retreat_m", r, 2)
        ));
    }
    out
}

fn comparison(c: &ComparisonFacts) -> ComparisonView {
    let s = &c.summary;
    let file = format!("{}/summary.json", c.rel);
    let n = Num { file: &file };
    let fig = |name: &str, caption: &str| Figure::new(&format!("{}/{name}", c.rel), caption);
    let (a, reg) = (&s.alignment, &s.registration);
    let reach_rows = reg
        .reaches
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let k = |f: &str| format!("registration.reaches.{i}.{f}");
            ReachRow {
                cells: vec![
                    format!(
                        "{}–{}",
                        n.v(&k("station_from_m"), r.station_from_m, 0),
                        n.v(&k("station_to_m"), r.station_to_m, 0)
                    ),
                    n.show(&k("median_m"), Some(r.median_m), 3, "no data"),
                    n.show(&k("p90_m"), Some(r.p90_m), 3, "no data"),
                    n.v(&k("points"), r.points as f64, 0),
                    n.v(&k("weak_sigma_m"), r.weak_sigma_m, 3),
                    n.v(&k("along_sigma_m"), r.along_sigma_m, 3),
                ],
                ok: r.ok,
                ambiguous: r.ambiguous,
                beyond_search: r.beyond_search,
            }
        })
        .collect();
    let levelled: Vec<String> = a
        .reaches
        .iter()
        .enumerate()
        .filter(|(_, r)| r.levelled_m != 0.0 || r.levelled_slope.is_some())
        .map(|(i, r)| {
            let k = |f: &str| format!("alignment.reaches.{i}.{f}");
            let mut what = Vec::new();
            if r.levelled_m != 0.0 {
                what.push(format!("{} m of vertical shift taken out", n.v(&k("levelled_m"), r.levelled_m, 3)));
            }
            if let Some(g) = r.levelled_slope {
                what.push(format!("its gradient along the channel set to {} m/m", n.v(&k("levelled_slope"), g, 4)));
            }
            format!("at {} m, {}", n.v(&k("station_m"), r.station_m, 0), what.join(" and "))
        })
        .collect();
    let levelled = (!levelled.is_empty()).then(|| levelled.join("; "));
    let kept: Vec<String> = a
        .reaches
        .iter()
        .enumerate()
        .filter_map(|(i, r)| {
            let d = r.departure_kept_m?;
            let k = |f: &str| format!("alignment.reaches.{i}.{f}");
            Some(format!("at {} m, {} m", n.v(&k("station_m"), r.station_m, 0), n.v(&k("departure_kept_m"), d, 3)))
        })
        .collect();
    let kept = (!kept.is_empty()).then(|| kept.join("; "));
    let budget = s.volumes_from_sections.as_ref().map(|v| {
        vec![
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
        ]
    });
    let row = |list: &str, i: usize, d: &crate::change::deposits::Deposit| {
        let k = format!("{list}.{i}");
        DepositRow {
            cells: vec![
                n.v(&format!("{k}.station_m"), d.station_m, 1),
                volume(&n, &k, "from", d.centroid_from.map(|_| (d.volume_from_m3, d.baseline_uncertainty_from_m3))),
                volume(&n, &k, "to", d.centroid_to.map(|_| (d.volume_to_m3, d.baseline_uncertainty_to_m3))),
                n.v(&format!("{k}.volume_change_m3"), d.volume_change_m3, 1),
                format!(
                    "{}{}",
                    n.show(&format!("{k}.migration_m"), d.migration_m, 1, "—"),
                    plus_minus(&n, &format!("{k}.migration_uncertainty_m"), d.migration_uncertainty_m, 1)
                ),
            ],
            unreliable: d.unreliable,
            baseline_poor: d.baseline_poor,
            set_apart: list == "uncertain_bodies",
        }
    };
    let deposits = (s.deposits.iter().enumerate().map(|(i, d)| row("deposits", i, d)))
        .chain(s.uncertain_bodies.iter().enumerate().map(|(i, d)| row("uncertain_bodies", i, d)))
        .collect();
    let sections = s
        .report_stations
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let ReportStation { station_m, erosion_area_m2, deposition_area_m2, named } = *r;
            let why = if named { "a named typical section" } else { "one of the largest changes" };
            let k = |f: &str| format!("report_stations.{i}.{f}");
            SectionFigure {
                src: esc(&format!("{}/{}", c.rel, section_figure(station_m))),
                station: format!("{station_m:.1}"),
                caption: format!(
                    "Cross section at station {} m ({why}): erosion {} m², deposition {} m².",
                    n.v(&k("station_m"), station_m, 1),
                    n.v(&k("erosion_area_m2"), erosion_area_m2, 2),
                    n.v(&k("deposition_area_m2"), deposition_area_m2, 2)
                ),
            }
        })
        .collect();
    let w = &s.wall_change;
    // (an older summary has no `chainage_epoch`: its chainage is the reference's)
    let chainage_note = (!s.chainage_epoch.is_empty() && s.chainage_epoch != s.from).then(|| {
        format!(
            "The reference epoch {} has no trajectory (it is georeferenced): the chainage, and with it every station, section and reach below, runs along {}'s corrected, smoothed trajectory.",
            esc(&s.from),
            esc(&s.chainage_epoch)
        )
    });
    let trajectories_caption = match &chainage_note {
        None => {
            "Both epochs' corrected trajectories over the orthophoto, with the reference epoch's chainage every 100 m."
                .to_string()
        }
        Some(_) => format!(
            "The corrected trajectory over the orthophoto, with its chainage every 100 m (epoch {} has none).",
            esc(&s.from)
        ),
    };
    ComparisonView {
        from: esc(&s.from),
        to: esc(&s.to),
        rel: esc(&c.rel),
        trajectories: fig(FIG_TRAJECTORIES, &trajectories_caption),
        chainage_note,
        reaches: a.reaches.len(),
        levelled,
        kept,
        alignment: vec![
            n.v("alignment.yaw_deg", a.yaw_deg, 3),
            n.v("alignment.translation.0", a.translation[0], 2),
            n.v("alignment.translation.1", a.translation[1], 2),
            n.v("alignment.translation.2", a.translation[2], 2),
            n.v("alignment.median_residual_before_m", a.median_residual_before_m, 3),
            n.v("alignment.median_residual_after_m", a.median_residual_after_m, 3),
            n.v("alignment.rms_residual_after_m", a.rms_residual_after_m, 3),
        ],
        tolerance: n.v("registration.tolerance_m", reg.tolerance_m, 2),
        search_m: crate::change::align::SEARCH_M,
        reg_median: n.v("registration.median_m", reg.median_m, 3),
        reg_p90: n.v("registration.p90_m", reg.p90_m, 3),
        reach_rows,
        registered: reg.ok,
        lod: n.v("lod_m", s.lod_m, 3),
        budget,
        dod: fig(
            FIG_DOD,
            "DEM of difference (later minus earlier): red lowering (erosion), blue raising (deposition), grey compared but within the level of detection.",
        ),
        along: fig(
            FIG_ALONG,
            "Erosion (below the axis) and deposition (above) per reach along the chainage, from the DEM of difference.",
        ),
        deposits,
        profile: fig(
            FIG_PROFILE,
            "The thalweg (lowest point of each cross section) of both epochs along the chainage, and its change.",
        ),
        sections,
        walls: vec![
            n.v("wall_change.core_points", w.core_points as f64, 0),
            n.v("wall_change.measured", w.measured as f64, 0),
            n.v("wall_change.significant_retreat", w.significant_retreat as f64, 0),
            n.v("wall_change.significant_growth", w.significant_growth as f64, 0),
        ],
        walls_figure: fig(
            FIG_WALLS,
            "The walls unrolled along the chainage: M3C2 distance (red retreat, blue growth), grey within the level of detection.",
        ),
    }
}
