//! Processing parameters: one flat set, given in a catalogue's `[defaults]` and
//! overridden per epoch in `[epoch.params]`. Units are in the names. Every key has
//! a default (documented with where it comes from), so a catalogue may give none.
//!
//! Unknown keys are refused (a typo must not silently fall back to a default).

use serde::{Deserialize, Serialize};

/// How DBADC corrects elevations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum VerticalMode {
    /// One factor `f_e = L_e / ΔL_e` (paper Eq. 3).
    #[default]
    Factor,
    /// The whole barometer series, drift-corrected against the start/end references.
    Continuous,
}

/// Which path DBADC's correction units lie on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum UnitPath {
    /// The densified keyframes as recorded (paper Eq. 9–11): a point joins the nearest.
    /// For maps whose every point carries the pose error of the keyframe nearest it.
    Keyframes,
    /// The densified keyframes smoothed in XY (elevations as recorded): the walker's
    /// sway no longer hands a point far off the path to a unit metres up or down the
    /// walk. For maps whose drift follows the walk smoothly along it, as a map that
    /// scan-to-map matching keeps consistent does.
    #[default]
    Smoothed,
}

/// Processing parameters of one epoch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// DBADC: shortest wavelength (m of path) the trajectory low-pass keeps; sway of a
    /// walker (a few metres) is removed, gully bends (tens of metres) are kept.
    pub lowpass_wavelength_m: f64,
    /// DBADC: spacing of the densified trajectory, i.e. the length of a correction unit
    /// (the paper's "interval length": shorter is more accurate; 0.5 m keeps a unit's
    /// own drift far below the LiDAR's 3 cm noise).
    pub unit_spacing_m: f64,
    /// DBADC: the units on the recorded keyframes (paper) or on the path smoothed in XY.
    pub unit_path: UnitPath,
    /// DBADC: one vertical factor (paper) or a continuous barometric correction.
    pub vertical: VerticalMode,
    /// DBADC: without an end point, fit the walk beside the DOM's channel centreline
    /// at a constant distance (fitted) rather than on it, where that fits better:
    /// where one wall is lit and the other in shade the centreline lies metres off
    /// the bed (docs/accuracy.md). On by default; `false` holds the walk to the
    /// centreline itself, as before.
    pub walk_beside_centreline: bool,
    /// DBADC: without an end point or control points, refine the fit's scale and
    /// rotation to where the map's footprint agrees most with the DOM
    /// (`correct::footprint`). On by default; `false` keeps the centreline fit's.
    pub fit_map_footprint: bool,
    /// DBADC: Bradley–Roth window, metres on the ground: a few channel widths, so a
    /// window over the bed still holds walls and slopes to compare with.
    pub bradley_window_m: f64,
    /// DBADC: Bradley–Roth threshold `t`: a pixel is channel when brighter than the window
    /// mean by this fraction (Bradley & Roth 2007 use 0.15).
    pub bradley_t: f64,
    /// WEVG: neighbours for the density `ρ = 3/(4π r̄³)` (paper Eq. 12).
    pub wevg_density_k: usize,
    /// WEVG: `N`, half the elastic voxel (the voxel is the 2N nearest neighbours, Eq. 13).
    pub wevg_half_voxel: usize,
    /// Colouring: coloured neighbours an uncoloured point takes its colour from.
    pub colour_k: usize,
    /// Colouring: farthest a coloured neighbour may be (m).
    pub colour_max_distance_m: f64,
    /// Colouring: drop points that are still uncoloured (the paper does; off by default
    /// so geometry is never lost).
    pub drop_uncoloured: bool,
    /// Cross sections: chainage between regular stations (m).
    pub section_spacing_m: f64,
    /// Cross sections: `a`, units merged on each side of a station (Eq. 15).
    pub section_units_a: usize,
    /// Cross sections: named stations (chainage, m) to cut and plot besides the regular ones.
    pub stations_m: Vec<f64>,
    /// Cross sections: spacing of the densified profile (Eq. 17, m); 0.1 m resolves the
    /// scanner's 3 cm noise-free surface well beyond what a flow model uses.
    pub section_step_m: f64,
    /// Cross sections: the flow area is measured below this height above the bed (m):
    /// a debris-flow depth of a few metres, below the lowest wall tops.
    pub section_area_depth_m: f64,
    /// DEM: cell size (m). The paper used 0.1 m; 0.5 m keeps the demo fast and is finer than
    /// the point spacing of a 16-line scanner at 10–20 m range.
    pub dem_cell_m: f64,
    /// DEM: largest distance (m) across which empty cells are filled from their neighbours.
    pub dem_fill_m: f64,
    /// Change: material thinner than this above the bed and wall baseline is not a
    /// deposit (m): well above a DEM cell's noise, below a boulder's height.
    pub deposit_min_thickness_m: f64,
    /// Change: smallest deposit body reported (m³): many boulders' worth, above what a
    /// misfit of the wall baseline adds up to along a reach.
    pub deposit_min_volume_m3: f64,
    /// Change: deposits of two epochs whose centroids lie within this (m), each factor e
    /// between their volumes counting 3 m more, are one deposit (as are those whose
    /// footprints touch).
    pub deposit_match_m: f64,
    /// Change: the DoD's volume budget counts cells up to this height above the bed (m):
    /// the channel floor and lower banks, where debris flows act; the upper walls are
    /// scanned sparsely at grazing angles and their change is the 3-D change's.
    pub dod_max_height_m: f64,
    /// Change: a reach of chainage passes the registration check when the median
    /// |distance| between the aligned epochs there is at most this (m): a few times
    /// the scanner's noise, below the smallest change worth reporting.
    pub registration_tolerance_m: f64,
    /// Change, M3C2: spacing of the core points (m).
    pub m3c2_core_spacing_m: f64,
    /// Change, M3C2: radius of the normal estimation (m): a few times the point spacing,
    /// less than a notch's height.
    pub m3c2_normal_radius_m: f64,
    /// Change, M3C2: radius of the projection cylinder (m).
    pub m3c2_cylinder_radius_m: f64,
    /// Change, M3C2: half length of the projection cylinder (m): the largest change measured.
    pub m3c2_max_distance_m: f64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            lowpass_wavelength_m: 20.0,
            unit_spacing_m: 0.5,
            unit_path: UnitPath::Smoothed,
            vertical: VerticalMode::Factor,
            walk_beside_centreline: true,
            fit_map_footprint: true,
            bradley_window_m: 60.0,
            bradley_t: 0.15,
            wevg_density_k: 8,
            wevg_half_voxel: 8,
            colour_k: 5,
            colour_max_distance_m: 2.0,
            drop_uncoloured: false,
            section_spacing_m: 10.0,
            section_units_a: 2,
            stations_m: Vec::new(),
            section_step_m: 0.1,
            section_area_depth_m: 5.0,
            dem_cell_m: 0.5,
            dem_fill_m: 1.0,
            deposit_min_thickness_m: 0.3,
            deposit_min_volume_m3: 50.0,
            deposit_match_m: 15.0,
            dod_max_height_m: 12.0,
            registration_tolerance_m: 0.15,
            m3c2_core_spacing_m: 1.0,
            m3c2_normal_radius_m: 1.0,
            m3c2_cylinder_radius_m: 0.5,
            m3c2_max_distance_m: 3.0,
        }
    }
}

impl Params {
    /// Parameters from a `[defaults]` table overlaid by an epoch's `[epoch.params]`.
    /// Errors are `(key, message)` pairs.
    pub fn from_tables(defaults: &toml::Table, overrides: &toml::Table) -> Result<Params, (String, String)> {
        let mut merged = defaults.clone();
        for (k, v) in overrides {
            merged.insert(k.clone(), v.clone());
        }
        let p: Params = toml::Value::Table(merged)
            .try_into()
            .map_err(|e: toml::de::Error| (String::new(), e.message().to_string()))?;
        p.check()?;
        Ok(p)
    }

    /// Range checks; errors name the key and its range ([`RANGES`]).
    pub fn check(&self) -> Result<(), (String, String)> {
        let value = |key: &str| -> f64 {
            match key {
                "lowpass_wavelength_m" => self.lowpass_wavelength_m,
                "unit_spacing_m" => self.unit_spacing_m,
                "bradley_window_m" => self.bradley_window_m,
                "bradley_t" => self.bradley_t,
                "wevg_density_k" => self.wevg_density_k as f64,
                "wevg_half_voxel" => self.wevg_half_voxel as f64,
                "colour_k" => self.colour_k as f64,
                "colour_max_distance_m" => self.colour_max_distance_m,
                "section_spacing_m" => self.section_spacing_m,
                "section_units_a" => self.section_units_a as f64,
                "section_step_m" => self.section_step_m,
                "section_area_depth_m" => self.section_area_depth_m,
                "dem_cell_m" => self.dem_cell_m,
                "dem_fill_m" => self.dem_fill_m,
                "deposit_min_thickness_m" => self.deposit_min_thickness_m,
                "deposit_min_volume_m3" => self.deposit_min_volume_m3,
                "deposit_match_m" => self.deposit_match_m,
                "dod_max_height_m" => self.dod_max_height_m,
                "registration_tolerance_m" => self.registration_tolerance_m,
                "m3c2_core_spacing_m" => self.m3c2_core_spacing_m,
                "m3c2_normal_radius_m" => self.m3c2_normal_radius_m,
                "m3c2_cylinder_radius_m" => self.m3c2_cylinder_radius_m,
                "m3c2_max_distance_m" => self.m3c2_max_distance_m,
                other => unreachable!("no range for {other}"),
            }
        };
        for r in RANGES {
            let v = value(r.key);
            let above = if r.open_below { v > r.min } else { v >= r.min };
            if !(v.is_finite() && above && v <= r.max) {
                let lo = if r.open_below { "(" } else { "[" };
                return Err((
                    r.key.into(),
                    format!("must be in {lo}{}, {}] ({}), found {}", r.min, r.max, r.why, shown(v)),
                ));
            }
        }
        if self.dem_fill_m > MAX_FILL_CELLS * self.dem_cell_m {
            return Err((
                "dem_fill_m".into(),
                format!(
                    "must reach at most {MAX_FILL_CELLS} cells of dem_cell_m (the fill's work grows with the square of the cells it reaches), found {} m = {:.0} cells of {} m",
                    self.dem_fill_m,
                    self.dem_fill_m / self.dem_cell_m,
                    self.dem_cell_m
                ),
            ));
        }
        if self.stations_m.len() > MAX_STATIONS {
            return Err((
                "stations_m".into(),
                format!("{} named stations: at most {MAX_STATIONS}", self.stations_m.len()),
            ));
        }
        if let Some(s) = self.stations_m.iter().find(|s| !s.is_finite() || **s < 0.0 || **s > MAX_CHAINAGE_M) {
            return Err((
                "stations_m".into(),
                format!("stations are chainages from 0 to {MAX_CHAINAGE_M} m, found {}", shown(*s)),
            ));
        }
        Ok(())
    }
}

/// A number as a message shows it: plain, or in exponent form when very large or
/// small (`1e308`, not three hundred digits).
pub fn shown(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e7).contains(&v.abs()) { format!("{v:e}") } else { format!("{v}") }
}

/// The allowed range of one numeric parameter.
#[derive(Debug, Clone, Copy)]
pub struct Range {
    pub key: &'static str,
    pub min: f64,
    /// `min` itself is excluded.
    pub open_below: bool,
    pub max: f64,
    /// Why the range is what it is (printed with a refusal).
    pub why: &'static str,
}

const fn range(key: &'static str, min: f64, open_below: bool, max: f64, why: &'static str) -> Range {
    Range { key, min, open_below, max, why }
}

/// Every numeric parameter's range. The bounds keep each stage's work and memory
/// finite and known in advance, and lie well outside any setting that makes sense
/// for a gully survey.
pub const RANGES: &[Range] = &[
    range("lowpass_wavelength_m", 1.0, false, 1000.0, "a low-pass longer than the gully keeps no bend to fit"),
    range("unit_spacing_m", 0.05, false, 10.0, "correction units from 5 cm to 10 m of path"),
    range("bradley_window_m", 1.0, false, 2000.0, "a few channel widths"),
    range("bradley_t", 0.0, false, 0.99, "a fraction of the window's mean"),
    range("wevg_density_k", 1.0, false, 256.0, "neighbours per point"),
    range("wevg_half_voxel", 1.0, false, 256.0, "neighbours per point"),
    range("colour_k", 1.0, false, 256.0, "neighbours per point"),
    range("colour_max_distance_m", 0.0, true, 100.0, "metres to a coloured neighbour"),
    range("section_spacing_m", 0.5, false, 1000.0, "metres between stations"),
    range("section_units_a", 0.0, false, 1000.0, "units on each side of a station"),
    range("section_step_m", 0.01, false, 5.0, "the profile's sample spacing"),
    range("section_area_depth_m", 0.0, true, 200.0, "a flow depth"),
    range("dem_cell_m", 0.02, false, 50.0, "a DEM cell from 2 cm to 50 m"),
    range("dem_fill_m", 0.0, false, 50.0, "a gap to bridge, not a valley"),
    range("deposit_min_thickness_m", 0.0, true, 50.0, "a deposit's thickness"),
    range("deposit_min_volume_m3", 0.0, false, 1e9, "a deposit's volume"),
    range("deposit_match_m", 0.0, true, 5000.0, "a distance along the gully"),
    range("dod_max_height_m", 0.0, true, 1000.0, "a height above the bed"),
    range("registration_tolerance_m", 0.0, true, 10.0, "a distance between surfaces"),
    range("m3c2_core_spacing_m", 0.01, false, 100.0, "metres between core points"),
    range("m3c2_normal_radius_m", 0.0, true, 100.0, "a neighbourhood radius"),
    range("m3c2_cylinder_radius_m", 0.0, true, 100.0, "a neighbourhood radius"),
    range("m3c2_max_distance_m", 0.0, true, 1000.0, "the largest change measured"),
];

/// `dem_fill_m` reaches at most this many cells.
pub const MAX_FILL_CELLS: f64 = 40.0;
/// Named stations at most.
pub const MAX_STATIONS: usize = 100_000;
/// The longest chainage a named station may have (m).
pub const MAX_CHAINAGE_M: f64 = 1e6;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn epoch_overrides_defaults_key_by_key() {
        let d: toml::Table = toml::from_str("dem_cell_m = 0.25\nwevg_half_voxel = 4").unwrap();
        let o: toml::Table = toml::from_str("dem_cell_m = 0.1\nvertical = \"continuous\"").unwrap();
        let p = Params::from_tables(&d, &o).unwrap();
        assert_eq!(p.dem_cell_m, 0.1);
        assert_eq!(p.wevg_half_voxel, 4);
        assert_eq!(p.vertical, VerticalMode::Continuous);
        assert_eq!(p.unit_path, UnitPath::Smoothed);
        let u: toml::Table = toml::from_str("unit_path = \"keyframes\"").unwrap();
        assert_eq!(Params::from_tables(&u, &toml::Table::new()).unwrap().unit_path, UnitPath::Keyframes);
        let bad: toml::Table = toml::from_str("unit_path = \"nearest\"").unwrap();
        assert!(Params::from_tables(&bad, &toml::Table::new()).is_err());
        assert_eq!(p.colour_k, Params::default().colour_k);
    }

    #[test]
    fn the_catalogue_guide_documents_every_range() {
        let readme = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/catalogue.md"));
        for r in RANGES {
            let range = format!("{}{}, {}]", if r.open_below { "(" } else { "[" }, shown(r.min), shown(r.max));
            let row = readme.lines().find(|l| l.starts_with(&format!("| `{}` |", r.key)));
            let row = row.unwrap_or_else(|| panic!("docs/catalogue.md has no row for {}", r.key));
            assert!(
                row.contains(&format!("| {range} |")),
                "docs/catalogue.md's row for {} lacks {range}: {row}",
                r.key
            );
        }
        for (v, want) in [(1e308, "1e308"), (1e-6, "1e-6"), (0.02, "0.02"), (1000.0, "1000"), (1e9, "1e9")] {
            assert_eq!(shown(v), want);
        }
    }

    #[test]
    fn unknown_and_out_of_range_keys_are_named() {
        let d: toml::Table = toml::from_str("dem_cel_m = 0.25").unwrap();
        let e = Params::from_tables(&d, &toml::Table::new()).unwrap_err();
        assert!(e.1.contains("dem_cel_m"), "{e:?}");
        let d: toml::Table = toml::from_str("dem_cell_m = -1").unwrap();
        assert_eq!(Params::from_tables(&d, &toml::Table::new()).unwrap_err().0, "dem_cell_m");
    }
}
