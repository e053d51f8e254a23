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
    #[default]
    Keyframes,
    /// The densified keyframes smoothed in XY (elevations as recorded): the walker's
    /// sway no longer hands a point far off the path to a unit metres up or down the
    /// walk. For maps whose drift follows the walk smoothly along it.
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
    /// Change: deposits of two epochs whose centroids lie within this (m) are one deposit
    /// (as are those whose footprints touch).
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
            unit_path: UnitPath::Keyframes,
            vertical: VerticalMode::Factor,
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

    /// Range checks; errors name the key.
    pub fn check(&self) -> Result<(), (String, String)> {
        let positive = [
            ("lowpass_wavelength_m", self.lowpass_wavelength_m),
            ("unit_spacing_m", self.unit_spacing_m),
            ("bradley_window_m", self.bradley_window_m),
            ("section_spacing_m", self.section_spacing_m),
            ("section_step_m", self.section_step_m),
            ("section_area_depth_m", self.section_area_depth_m),
            ("dem_cell_m", self.dem_cell_m),
            ("colour_max_distance_m", self.colour_max_distance_m),
            ("deposit_min_thickness_m", self.deposit_min_thickness_m),
            ("deposit_match_m", self.deposit_match_m),
            ("dod_max_height_m", self.dod_max_height_m),
            ("registration_tolerance_m", self.registration_tolerance_m),
            ("m3c2_core_spacing_m", self.m3c2_core_spacing_m),
            ("m3c2_normal_radius_m", self.m3c2_normal_radius_m),
            ("m3c2_cylinder_radius_m", self.m3c2_cylinder_radius_m),
            ("m3c2_max_distance_m", self.m3c2_max_distance_m),
        ];
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err((k.into(), format!("must be a positive number of metres, found {v}")));
            }
        }
        if !(self.deposit_min_volume_m3.is_finite() && self.deposit_min_volume_m3 >= 0.0) {
            return Err((
                "deposit_min_volume_m3".into(),
                format!("must be 0 or more, found {}", self.deposit_min_volume_m3),
            ));
        }
        if !(self.dem_fill_m.is_finite() && self.dem_fill_m >= 0.0) {
            return Err(("dem_fill_m".into(), format!("must be 0 or more, found {}", self.dem_fill_m)));
        }
        if !(0.0..1.0).contains(&self.bradley_t) {
            return Err(("bradley_t".into(), format!("must be in [0, 1), found {}", self.bradley_t)));
        }
        for (k, v) in [
            ("wevg_density_k", self.wevg_density_k),
            ("wevg_half_voxel", self.wevg_half_voxel),
            ("colour_k", self.colour_k),
        ] {
            if v == 0 {
                return Err((k.into(), "must be at least 1".into()));
            }
        }
        if let Some(s) = self.stations_m.iter().find(|s| !s.is_finite() || **s < 0.0) {
            return Err(("stations_m".into(), format!("stations are chainages of 0 m or more, found {s}")));
        }
        Ok(())
    }
}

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
        assert_eq!(p.unit_path, UnitPath::Keyframes);
        let u: toml::Table = toml::from_str("unit_path = \"smoothed\"").unwrap();
        assert_eq!(Params::from_tables(&u, &toml::Table::new()).unwrap().unit_path, UnitPath::Smoothed);
        let bad: toml::Table = toml::from_str("unit_path = \"nearest\"").unwrap();
        assert!(Params::from_tables(&bad, &toml::Table::new()).is_err());
        assert_eq!(p.colour_k, Params::default().colour_k);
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
