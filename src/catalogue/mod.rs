//! The survey catalogue (contract section 1): one site, its epochs, and the
//! pairs to compare, in TOML.
//!
//! Parsing and validation are two steps, as two types: [`schema`] holds the raw
//! serde structs (unknown keys refused), and [`Catalogue`] the validated result,
//! whose paths are absolute and exist, whose ids are unique, whose CRS is
//! projected and whose parameters are resolved. Stages only ever see a
//! [`Catalogue`]. Validation collects every problem it finds, each naming the
//! catalogue file, the key and (where TOML gives one) the line.

mod schema;

use crate::io::raster;
use crate::params::Params;
use chrono::NaiveDate;
use schema::{RawCatalogue, RawEpoch};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// One problem found in a catalogue.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// The offending key, as a path (`epoch[1].map`, `site.crs`).
    pub key: String,
    /// 1-based line in the catalogue, where known.
    pub line: Option<usize>,
    pub message: String,
}

/// A catalogue that cannot be used, with every problem found in it.
#[derive(Debug, Clone, thiserror::Error)]
pub struct CatalogueError {
    pub file: PathBuf,
    pub problems: Vec<Problem>,
}

impl fmt::Display for CatalogueError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.problems.len();
        write!(f, "{}: {n} problem{} in the survey catalogue:", self.file.display(), if n == 1 { "" } else { "s" })?;
        for p in &self.problems {
            write!(f, "\n  {}", self.file.display())?;
            if let Some(l) = p.line {
                write!(f, ":{l}")?;
            }
            if p.key.is_empty() {
                write!(f, ": {}", p.message)?;
            } else {
                write!(f, ": {}: {}", p.key, p.message)?;
            }
        }
        Ok(())
    }
}

/// The referred end point of an epoch: world x, y and optionally elevation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EndPoint {
    pub xy: [f64; 2],
    pub z: Option<f64>,
}

/// Where a control point lies on the walk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ControlTie {
    /// The keyframe at this time (the trajectory's clock, s).
    Time(f64),
    /// The walk's point nearest this SLAM-frame position (x, y).
    Slam([f64; 2]),
}

/// A known world position of the walk beyond its start and end: a GNSS fix, a check
/// dam or bridge read off the orthophoto, a surveyed boulder.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlPoint {
    pub xy: [f64; 2],
    pub z: Option<f64>,
    pub tie: ControlTie,
    /// Standard uncertainty of the position (m), horizontal and vertical.
    pub accuracy_m: f64,
}

/// A control point's accuracy when the catalogue gives none (m).
pub const DEFAULT_CONTROL_ACCURACY_M: f64 = 0.5;

/// One survey epoch, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct Epoch {
    pub id: String,
    pub date: NaiveDate,
    /// SLAM global map (`.las`, `.laz`, `.pcd`), absolute path.
    pub map: PathBuf,
    /// SLAM keyframe trajectory, absolute path (optional for a georeferenced epoch:
    /// one without has no chainage of its own, no sections, and a comparison takes
    /// its chainage from the other epoch's trajectory).
    pub trajectory: Option<PathBuf>,
    /// Barometer CSV, absolute path.
    pub barometer: Option<PathBuf>,
    /// Orthophoto, absolute path (optional for a georeferenced epoch).
    pub dom: Option<PathBuf>,
    /// Referred start point: world x, y, elevation (m) (optional for a georeferenced epoch).
    pub start: Option<[f64; 3]>,
    /// The map and trajectory are in site.crs already (TLS, UAV or airborne LiDAR, a
    /// SLAM map corrected elsewhere): no DBADC.
    pub georeferenced: bool,
    pub end: Option<EndPoint>,
    /// Horizontal standard uncertainty of `start` (m); 0: exact.
    pub start_accuracy_m: f64,
    pub control: Vec<ControlPoint>,
    pub params: Params,
}

/// A pair of epochs to compare.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Comparison {
    pub from: String,
    pub to: String,
}

/// The site.
#[derive(Debug, Clone, PartialEq)]
pub struct Site {
    pub name: String,
    /// The CRS as the user wrote it (e.g. `EPSG:32648`).
    pub crs: String,
    /// The same CRS as WKT, for products.
    pub crs_wkt: String,
}

/// A validated survey catalogue.
#[derive(Debug, Clone, PartialEq)]
pub struct Catalogue {
    /// The catalogue file.
    pub path: PathBuf,
    /// The folder relative paths are resolved from.
    pub dir: PathBuf,
    pub site: Site,
    pub epochs: Vec<Epoch>,
    pub comparisons: Vec<Comparison>,
}

/// `[A-Za-z0-9._-]+`, and not `.` or `..` (an epoch's products would land in the
/// output folder itself, or above it).
fn valid_id(id: &str) -> bool {
    !id.is_empty()
        && id != "."
        && id != ".."
        && id.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
}

/// The name of the folder a comparison writes under `OUT/comparisons/` (contract
/// section 3).
pub fn comparison_folder(from: &str, to: &str) -> String {
    format!("{from}__{to}")
}

/// A slug of free text: lower-case ASCII letters and digits joined by `-`.
pub fn slug(text: &str) -> String {
    let mut s = String::new();
    for c in text.chars() {
        if c.is_ascii_alphanumeric() {
            s.push(c.to_ascii_lowercase());
        } else if !s.ends_with('-') && !s.is_empty() {
            s.push('-');
        }
    }
    let s = s.trim_end_matches('-').to_string();
    if s.is_empty() { "site".into() } else { s }
}

struct Checker<'a> {
    text: &'a str,
    problems: Vec<Problem>,
}

impl Checker<'_> {
    fn line_of(&self, offset: usize) -> usize {
        self.text[..offset.min(self.text.len())].bytes().filter(|&b| b == b'\n').count() + 1
    }

    fn at<T>(&mut self, key: impl Into<String>, spanned: &Spanned<T>, message: impl Into<String>) {
        let line = Some(self.line_of(spanned.span().start));
        self.problems.push(Problem { key: key.into(), line, message: message.into() });
    }

    fn file(&mut self, dir: &Path, key: String, value: &Spanned<String>) -> PathBuf {
        let p = dir.join(value.get_ref());
        if !p.exists() {
            self.at(key, value, format!("file not found: {}", p.display()));
        } else if !p.is_file() {
            self.at(key, value, format!("not a file: {}", p.display()));
        }
        p
    }
}

fn parse_date(v: &toml::Value) -> Option<NaiveDate> {
    match v {
        toml::Value::String(s) => NaiveDate::parse_from_str(s, "%Y-%m-%d").ok(),
        toml::Value::Datetime(d) if d.time.is_none() => {
            let d = d.date?;
            NaiveDate::from_ymd_opt(d.year as i32, d.month as u32, d.day as u32)
        }
        _ => None,
    }
}

impl Catalogue {
    /// Reads and validates a catalogue file.
    pub fn load(path: &Path) -> Result<Catalogue, CatalogueError> {
        let text = std::fs::read_to_string(path).map_err(|e| CatalogueError {
            file: path.to_path_buf(),
            problems: vec![Problem {
                key: String::new(),
                line: None,
                message: format!("cannot read the catalogue: {e}"),
            }],
        })?;
        Catalogue::parse(path, &text)
    }

    /// Validates catalogue `text` as if read from `path`.
    pub fn parse(path: &Path, text: &str) -> Result<Catalogue, CatalogueError> {
        let fail = |problems| CatalogueError { file: path.to_path_buf(), problems };
        let raw: RawCatalogue = toml::from_str(text).map_err(|e: toml::de::Error| {
            let mut c = Checker { text, problems: Vec::new() };
            let line = e.span().map(|s| c.line_of(s.start));
            let msg = e.message().to_string();
            let key = msg.split('`').nth(1).filter(|_| msg.contains("field")).unwrap_or("").to_string();
            c.problems.push(Problem { key, line, message: msg.trim().to_string() });
            fail(c.problems)
        })?;
        let dir = std::path::absolute(path)
            .ok()
            .and_then(|p| p.parent().map(Path::to_path_buf))
            .unwrap_or_else(|| PathBuf::from("."));
        let mut c = Checker { text, problems: Vec::new() };

        let crs_wkt = match raster::crs_facts(raw.site.crs.get_ref()) {
            Err(e) => {
                c.at("site.crs", &raw.site.crs, format!("'{}' is not a CRS GDAL knows: {e}", raw.site.crs.get_ref()));
                String::new()
            }
            Ok(f) if !f.projected => {
                c.at(
                    "site.crs",
                    &raw.site.crs,
                    format!(
                        "'{}' ({}) is not a projected CRS: give one in metres, e.g. the UTM zone (EPSG:32648)",
                        raw.site.crs.get_ref(),
                        f.name
                    ),
                );
                String::new()
            }
            Ok(f) if (f.linear_unit_m - 1.0).abs() > 1e-9 => {
                c.at(
                    "site.crs",
                    &raw.site.crs,
                    format!("'{}' is not in metres (1 unit = {} m)", raw.site.crs.get_ref(), f.linear_unit_m),
                );
                String::new()
            }
            Ok(f) => f.wkt,
        };
        if raw.site.name.get_ref().trim().is_empty() {
            c.at("site.name", &raw.site.name, "the site needs a name");
        }

        let empty = toml::Table::new();
        let defaults = raw.defaults.as_ref().map_or(&empty, |d| d.get_ref());
        let mut defaults_ok = true;
        if let (Some(d), Err((key, msg))) = (&raw.defaults, Params::from_tables(defaults, &empty)) {
            defaults_ok = false;
            c.at(if key.is_empty() { "defaults".to_string() } else { format!("defaults.{key}") }, d, msg);
        }

        if raw.epoch.is_empty() {
            c.problems.push(Problem {
                key: "epoch".into(),
                line: None,
                message: "no [[epoch]]: a catalogue needs at least one".into(),
            });
        }
        let mut ids = BTreeMap::new();
        let mut epochs = Vec::new();
        for (i, e) in raw.epoch.iter().enumerate() {
            if let Some(ep) = check_epoch(&mut c, &dir, i, e, defaults, defaults_ok, &mut ids) {
                epochs.push(ep);
            }
        }

        let mut comparisons = Vec::new();
        let mut seen = BTreeSet::new();
        let mut folders = BTreeMap::new();
        for (i, cmp) in raw.comparison.iter().enumerate() {
            let cmp = cmp.get_ref();
            let mut ok = true;
            for (k, v) in [("from", &cmp.from), ("to", &cmp.to)] {
                if !ids.contains_key(v.get_ref()) {
                    ok = false;
                    let known = ids.keys().cloned().collect::<Vec<_>>().join(", ");
                    c.at(
                        format!("comparison[{i}].{k}"),
                        v,
                        format!("no epoch has id '{}' (epochs: {known})", v.get_ref()),
                    );
                }
            }
            if cmp.from.get_ref() == cmp.to.get_ref() {
                ok = false;
                c.at(format!("comparison[{i}].to"), &cmp.to, "an epoch cannot be compared with itself");
            }
            if !seen.insert((cmp.from.get_ref().clone(), cmp.to.get_ref().clone())) {
                ok = false;
                c.at(format!("comparison[{i}]"), &cmp.from, "this pair is listed twice");
            } else if let Some(j) = folders.insert(comparison_folder(cmp.from.get_ref(), cmp.to.get_ref()), i) {
                ok = false;
                c.at(
                    format!("comparison[{i}]"),
                    &cmp.from,
                    format!(
                        "writes the folder comparisons/{} as comparison[{j}] does (an id holds '__', which joins the two ids): rename an epoch",
                        comparison_folder(cmp.from.get_ref(), cmp.to.get_ref())
                    ),
                );
            }
            let without_path = |id: &String| {
                raw.epoch.iter().map(|e| e.get_ref()).any(|e| e.id.get_ref() == id && e.trajectory.is_none())
            };
            if ok && without_path(cmp.from.get_ref()) && without_path(cmp.to.get_ref()) {
                ok = false;
                c.at(
                    format!("comparison[{i}]"),
                    &cmp.from,
                    "neither epoch has a `trajectory`: a comparison's chainage (its stations, sections and reaches) runs along one of them; give either epoch its trajectory",
                );
            }
            if ok {
                comparisons.push(Comparison { from: cmp.from.get_ref().clone(), to: cmp.to.get_ref().clone() });
            }
        }

        if !c.problems.is_empty() {
            return Err(fail(c.problems));
        }
        Ok(Catalogue {
            path: path.to_path_buf(),
            dir,
            site: Site { name: raw.site.name.into_inner(), crs: raw.site.crs.into_inner(), crs_wkt },
            epochs,
            comparisons,
        })
    }

    /// Another pair of this catalogue's epochs whose comparison folder is the one of
    /// `from` → `to` (ids may hold `__`, which joins the two ids of the folder name).
    pub fn comparison_folder_clash(&self, from: &str, to: &str) -> Option<(String, String)> {
        let name = comparison_folder(from, to);
        let ids: Vec<&str> = self.epochs.iter().map(|e| e.id.as_str()).collect();
        ids.iter()
            .flat_map(|a| ids.iter().map(move |b| (*a, *b)))
            .find(|&(a, b)| a != b && (a, b) != (from, to) && comparison_folder(a, b) == name)
            .map(|(a, b)| (a.to_string(), b.to_string()))
    }

    /// The epoch with this id.
    pub fn epoch(&self, id: &str) -> Option<&Epoch> {
        self.epochs.iter().find(|e| e.id == id)
    }

    /// `reports/<site slug>`: the default output folder.
    pub fn default_out_dir(&self) -> PathBuf {
        PathBuf::from("reports").join(slug(&self.site.name))
    }
}

fn check_epoch(
    c: &mut Checker,
    dir: &Path,
    i: usize,
    e: &Spanned<RawEpoch>,
    defaults: &toml::Table,
    defaults_ok: bool,
    ids: &mut BTreeMap<String, usize>,
) -> Option<Epoch> {
    let before = c.problems.len();
    let e_span = e;
    let e = e.get_ref();
    let key = |k: &str| format!("epoch[{i}].{k}");
    let id = e.id.get_ref();
    if !valid_id(id) {
        c.at(key("id"), &e.id, format!("'{id}' is not a valid id: use letters, digits, '.', '_' and '-'"));
    } else if let Some(first) = ids.get(id) {
        c.at(key("id"), &e.id, format!("duplicate epoch id '{id}' (already used by epoch[{first}])"));
    } else {
        ids.insert(id.clone(), i);
    }
    let date = parse_date(e.date.get_ref());
    if date.is_none() {
        let shown = match e.date.get_ref() {
            toml::Value::String(s) => s.clone(),
            other => other.to_string(),
        };
        c.at(key("date"), &e.date, format!("'{shown}' is not an ISO date (YYYY-MM-DD)"));
    }
    let map = c.file(dir, key("map"), &e.map);
    let ext = crate::io::extension(&map);
    if !matches!(ext.as_str(), "las" | "laz" | "pcd") {
        c.at(key("map"), &e.map, format!("'.{ext}' is not a map format: give a .las, .laz or .pcd file"));
    }
    let georeferenced = e.georeferenced.as_ref().is_some_and(|g| *g.get_ref());
    let trajectory = e.trajectory.as_ref().map(|t| c.file(dir, key("trajectory"), t));
    if trajectory.is_none() && !georeferenced {
        c.at(key("trajectory"), e_span, "no `trajectory`: DBADC corrects the map along it");
    }
    let barometer = e.barometer.as_ref().map(|b| c.file(dir, key("barometer"), b));
    let dom = e.dom.as_ref().map(|d| c.file(dir, key("dom"), d));
    if e.dom.is_none() && !georeferenced {
        c.at(key("dom"), e_span, "no `dom`: DBADC needs the orthophoto (unless the epoch is `georeferenced = true`)");
    }
    let start = e.start.as_ref().and_then(|s| {
        let v = s.get_ref();
        if v.len() != 3 || !v.iter().all(|x| x.is_finite()) {
            c.at(key("start"), s, format!("needs [x, y, elevation] in metres, found {v:?}"));
            None
        } else {
            Some([v[0], v[1], v[2]])
        }
    });
    if e.start.is_none() && !georeferenced {
        c.at(
            key("start"),
            e_span,
            "no `start`: DBADC needs the referred start point (unless the epoch is `georeferenced = true`)",
        );
    }
    let end = e.end.as_ref().and_then(|s| {
        let v = s.get_ref();
        if !(v.len() == 2 || v.len() == 3) || !v.iter().all(|x| x.is_finite()) {
            c.at(key("end"), s, format!("needs [x, y] or [x, y, elevation] in metres, found {v:?}"));
            None
        } else {
            Some(EndPoint { xy: [v[0], v[1]], z: v.get(2).copied() })
        }
    });
    if !georeferenced && e.barometer.is_none() && e.end.as_ref().is_none_or(|s| s.get_ref().len() != 3) {
        c.at(
            key("barometer"),
            e_span,
            "no barometer and no end elevation: the vertical scale needs one of them (add `barometer` or `end = [x, y, z]`)",
        );
    }
    let start_accuracy_m = match &e.start_accuracy_m {
        Some(a) if !(a.get_ref().is_finite() && *a.get_ref() >= 0.0 && *a.get_ref() <= 100.0) => {
            c.at(key("start_accuracy_m"), a, format!("{} is not an accuracy: give metres in 0..=100", a.get_ref()));
            0.0
        }
        Some(a) => *a.get_ref(),
        None => 0.0,
    };
    if georeferenced && !e.control.is_empty() {
        c.at(key("control"), &e.control[0], "a georeferenced epoch is not corrected, so it takes no control points");
    }
    let control: Vec<ControlPoint> = e
        .control
        .iter()
        .enumerate()
        .filter_map(|(j, cp)| {
            let ckey = |k: &str| key(&format!("control[{j}].{k}"));
            let raw = cp.get_ref();
            let v = raw.point.get_ref();
            let mut ok = true;
            if !(v.len() == 2 || v.len() == 3) || !v.iter().all(|x| x.is_finite()) {
                c.at(ckey("point"), &raw.point, format!("needs [x, y] or [x, y, elevation] in metres, found {v:?}"));
                ok = false;
            }
            let tie = match (&raw.time, &raw.slam) {
                (Some(t), None) if t.get_ref().is_finite() => Some(ControlTie::Time(*t.get_ref())),
                (Some(t), None) => {
                    c.at(ckey("time"), t, format!("{} is not a time", t.get_ref()));
                    None
                }
                (None, Some(p)) if p.get_ref().len() == 2 && p.get_ref().iter().all(|x| x.is_finite()) => {
                    Some(ControlTie::Slam([p.get_ref()[0], p.get_ref()[1]]))
                }
                (None, Some(p)) => {
                    c.at(ckey("slam"), p, format!("needs the SLAM-frame [x, y] in metres, found {:?}", p.get_ref()));
                    None
                }
                _ => {
                    c.at(
                        key(&format!("control[{j}]")),
                        cp,
                        "needs exactly one of `time` (the keyframe's time) and `slam` (a SLAM-frame [x, y]) to say where the walk passed it",
                    );
                    None
                }
            };
            let accuracy_m = match &raw.accuracy_m {
                Some(a) if !(a.get_ref().is_finite() && *a.get_ref() > 0.0 && *a.get_ref() <= 100.0) => {
                    c.at(ckey("accuracy_m"), a, format!("{} is not an accuracy: give metres in (0, 100]", a.get_ref()));
                    ok = false;
                    0.0
                }
                Some(a) => *a.get_ref(),
                None => DEFAULT_CONTROL_ACCURACY_M,
            };
            let tie = tie?;
            ok.then(|| ControlPoint { xy: [v[0], v[1]], z: v.get(2).copied(), tie, accuracy_m })
        })
        .collect();
    let overrides = e.params.as_ref().map(|p| p.get_ref().clone()).unwrap_or_default();
    let params = match Params::from_tables(defaults, &overrides) {
        Ok(p) => Some(p),
        Err((k, msg)) => {
            // a key that is bad in [defaults] already has its problem; name the epoch's own
            let own = e
                .params
                .as_ref()
                .filter(|_| defaults_ok || Params::from_tables(&toml::Table::new(), &overrides).is_err());
            if let Some(p) = own {
                c.at(if k.is_empty() { key("params") } else { key(&format!("params.{k}")) }, p, msg);
            }
            None
        }
    };
    if c.problems.len() > before {
        return None;
    }
    Some(Epoch {
        id: id.clone(),
        date: date?,
        map,
        trajectory,
        barometer,
        dom,
        start,
        georeferenced,
        end,
        start_accuracy_m,
        control,
        params: params?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slugs() {
        assert_eq!(slug("Chutou Gully"), "chutou-gully");
        assert_eq!(slug("  Gully #2 (upper) "), "gully-2-upper");
        assert_eq!(slug("???"), "site");
    }

    #[test]
    fn ids() {
        assert!(valid_id("2023-02"));
        assert!(valid_id("a.b_c-D9"));
        assert!(!valid_id("feb 2023"));
        assert!(!valid_id(""));
        assert!(!valid_id(".") && !valid_id(".."), "an id is a folder of its own");
        assert!(valid_id("..a") && valid_id("v1.2"));
    }
}
