//! The products' contract (`../shared/contract.md` section 3, and docs/method.md's
//! list of outputs): where each product lies under `--out`, its file name, and the
//! JSON summaries every stage writes and the report reads back. The stages, the
//! pipeline and the report depend on this module, and not on each other.

use crate::change::{
    self, Change, SectionVolumes, WallChange,
    align::Alignment,
    dod::{Budget, ReachBudget},
};
use crate::colour::ColourStats;
use crate::dem;
use crate::geom::nan_if_null;
use crate::io::{self, IoError};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The site's report, at the top of `--out`, and a comparison's, in its folder.
pub const REPORT_HTML: &str = "report.html";

/// An epoch's products (in [`epoch_dir`]).
pub const EPOCH_JSON: &str = "epoch.json";
pub const CORRECTION_JSON: &str = "correction.json";
pub const MAP_CORRECTED: &str = "map_corrected.laz";
pub const MAP_SMOOTHED: &str = "map_smoothed.laz";
pub const TRAJECTORY_SMOOTHED: &str = "trajectory_smoothed.csv";

/// A comparison's products (in [`comparison_dir`]).
pub const SUMMARY_JSON: &str = "summary.json";
/// The later epoch's corrected map aligned onto the reference.
pub const MAP_TO_ALIGNED: &str = "map_to_aligned.laz";
/// The core points with their 3-D change.
pub const M3C2_CORES: &str = "m3c2.laz";
/// The reference's smoothed map with the M3C2 distance of its nearest core point
/// (written with `--full-clouds`).
pub const CHANGE_MAP: &str = "map_change.laz";

/// The folder of an epoch's products.
pub fn epoch_dir(out: &Path, id: &str) -> PathBuf {
    out.join("epochs").join(id)
}

/// The folder of a comparison's products.
pub fn comparison_dir(out: &Path, from: &str, to: &str) -> PathBuf {
    out.join("comparisons").join(crate::catalogue::comparison_folder(from, to))
}

/// Figure files of a comparison (beside its `report.html`).
pub const FIG_TRAJECTORIES: &str = "fig_trajectories.png";
pub const FIG_PROFILE: &str = "fig_profile.png";
pub const FIG_DOD: &str = "fig_dod.png";
pub const FIG_ALONG: &str = "fig_budget_along.png";
pub const FIG_WALLS: &str = "fig_walls.png";

/// The overlay figure of the section at `station_m`.
pub fn section_figure(station_m: f64) -> String {
    format!("fig_section_{station_m:.1}.png")
}

/// A product this tool wrote, read back.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> io::Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| IoError::Os { path: path.into(), source: e })?;
    serde_json::from_str(&text)
        .map_err(|e| IoError::content(path, format!("cannot be read as this tool's product: {e}")))
}

/// `epoch.json`: what processing found, for scripts and the report (no timings, so
/// the same inputs give the same file).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct EpochSummary {
    pub id: String,
    pub date: String,
    pub points: usize,
    /// Horizontal length of the corrected, smoothed trajectory (m): the chainage
    /// range; null for a georeferenced epoch without a trajectory.
    pub path_length_m: Option<f64>,
    pub colour: ColourStats,
    pub dem: dem::DemStats,
    pub sections: usize,
    pub named_sections: Vec<f64>,
    /// Named stations beyond the trajectory, not cut.
    pub stations_not_cut: Vec<f64>,
    /// What reading the inputs dropped or ignored (NaN points, bytes past the
    /// declared points), one line each naming the file.
    #[serde(default)]
    pub input_notes: Vec<String>,
}

/// `summary.json` (contract keys first). Where `registration.ok` is false, the
/// volumes are `null` and no deposit is listed: they would be misregistration.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct Summary {
    pub from: String,
    pub to: String,
    #[serde(deserialize_with = "nan_if_null")]
    pub erosion_m3: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub deposition_m3: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub net_m3: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub lod_m: f64,
    pub station_range_m: [f64; 2],
    pub deposits: Vec<change::deposits::Deposit>,
    /// Bodies found that stand as a deposit in neither epoch: rock the walls' lines
    /// missed, or within twice their baseline's own error of no material at all
    /// (`change::deposits::set_apart_uncertain`). Same keys as `deposits`; in no
    /// deposit count, loose volume or `entrainment.tif`.
    #[serde(default)]
    pub uncertain_bodies: Vec<change::deposits::Deposit>,
    /// How well the epochs were registered, reach by reach (contract section 3).
    pub registration: change::align::Registration,
    #[serde(deserialize_with = "nan_if_null")]
    pub erosion_uncertainty_m3: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub deposition_uncertainty_m3: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub net_uncertainty_m3: f64,
    /// The DoD's budget in full (the volumes above come from it; null when the
    /// epochs could not be registered).
    pub dod: Option<Budget>,
    /// The DoD's budget reach by reach along the chainage.
    pub budget_along_chainage: Vec<ReachBudget>,
    /// Volumes between the matched sections, as a cross-check.
    pub volumes_from_sections: Option<SectionVolumes>,
    pub alignment: Alignment,
    pub wall_change: WallChange,
    pub sections: usize,
    /// Deposits present in the later epoch and their volume: the loose material the
    /// next flow can entrain (`entrainment.tif` holds their thickness).
    pub loose_deposits_to: usize,
    #[serde(deserialize_with = "nan_if_null")]
    pub loose_volume_to_m3: f64,
    /// The stations the report shows in cross section: the largest changes and the
    /// named ones.
    pub report_stations: Vec<ReportStation>,
    /// The epoch whose corrected, smoothed trajectory the chainage (`station_m`)
    /// runs along: `from`, or `to` where `from` (georeferenced) has none.
    #[serde(default)]
    pub chainage_epoch: String,
}

/// A station the report shows in cross section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct ReportStation {
    pub station_m: f64,
    pub erosion_area_m2: f64,
    pub deposition_area_m2: f64,
    pub named: bool,
}

/// Sections of the largest change shown in the report.
const REPORT_LARGEST: usize = 3;

/// Indices of the matched sections the report shows: the `REPORT_LARGEST` of the
/// largest erosion plus deposition area, then the named stations, in station order.
pub fn report_sections(c: &Change) -> Vec<usize> {
    let mut by_change: Vec<usize> = (0..c.sections.len()).collect();
    let area = |i: usize| c.sections[i].erosion_area_m2 + c.sections[i].deposition_area_m2;
    by_change.sort_by(|&a, &b| area(b).total_cmp(&area(a)).then(a.cmp(&b)));
    let mut pick: Vec<usize> = by_change.into_iter().filter(|&i| area(i) > 0.0).take(REPORT_LARGEST).collect();
    pick.extend((0..c.from_sections.len()).filter(|&i| c.from_sections[i].station.named));
    pick.sort_unstable();
    pick.dedup();
    pick
}

impl Summary {
    pub fn of(c: &Change) -> Summary {
        let b = c.dod.budget;
        let ok = c.registration.ok;
        let v = |x: f64| if ok { x } else { f64::NAN };
        let deposits = if ok { c.deposits.clone() } else { Vec::new() };
        Summary {
            from: c.from.clone(),
            to: c.to.clone(),
            erosion_m3: v(b.erosion_m3),
            deposition_m3: v(b.deposition_m3),
            net_m3: v(b.net_m3),
            lod_m: b.lod_m,
            station_range_m: c.station_range_m,
            registration: c.registration.clone(),
            erosion_uncertainty_m3: v(b.erosion_uncertainty_m3),
            deposition_uncertainty_m3: v(b.deposition_uncertainty_m3),
            net_uncertainty_m3: v(b.net_uncertainty_m3),
            dod: ok.then_some(b),
            budget_along_chainage: if ok { c.dod.along.clone() } else { Vec::new() },
            volumes_from_sections: ok.then_some(c.section_volumes),
            alignment: c.alignment.clone(),
            wall_change: c.wall,
            sections: c.sections.len(),
            loose_deposits_to: deposits.iter().filter(|d| d.centroid_to.is_some()).count(),
            loose_volume_to_m3: v(deposits.iter().filter(|d| d.centroid_to.is_some()).map(|d| d.volume_to_m3).sum()),
            deposits,
            uncertain_bodies: if ok { c.uncertain_bodies.clone() } else { Vec::new() },
            report_stations: report_sections(c)
                .into_iter()
                .map(|i| {
                    let s = &c.sections[i];
                    ReportStation {
                        station_m: s.station_m,
                        erosion_area_m2: s.erosion_area_m2,
                        deposition_area_m2: s.deposition_area_m2,
                        named: c.from_sections[i].station.named,
                    }
                })
                .collect(),
            chainage_epoch: c.chainage_epoch.clone(),
        }
    }
}
