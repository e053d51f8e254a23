//! Multi-temporal change (paper section 4.3, which judged change by eye and fitted
//! deposit prisms by hand; here automatic, with stated uncertainty):
//!
//! 1. [`align`]: the later epoch registered onto the reference on stable ground.
//! 2. Common chainage: along the reference's trajectory (or, where the reference
//!    has none, a georeferenced epoch, the later epoch's); the other epoch's
//!    trajectory (or its map, without one) is mapped onto it and only the overlap
//!    is compared.
//! 3. [`sections`]: both epochs cut by the same planes, erosion and deposition areas
//!    beyond a level of detection, volumes between sections (prismoidal).
//! 4. [`dod`]: the DEM of difference with GCD's per-cell threshold and the budget.
//! 5. [`deposits`]: deposit bodies in each epoch, matched: volume, centroid, migration.
//! 6. [`m3c2`]: 3-D change on core points, for walls where overhangs defeat a DEM.
//!
//! Everything works on points and grids in memory; the pipeline reads and writes.

pub mod align;
pub mod deposits;
pub mod dod;
pub mod gcd;
pub mod m3c2;
pub mod sections;

use crate::chainage::{Chainage, Locator};
use crate::cloud::PointCloud;
use crate::dem::{self, Dem, DemParams};
use crate::params::Params;
use crate::sections::{Section, SectionParams};
use align::{Alignment, Registration};
use deposits::{Body, DepositParams};
use m3c2::{CoreChange, M3c2Params};
use rayon::prelude::*;
use sections::SectionChange;
use serde::Serialize;

/// Length of the reaches of the registration check (m).
pub const CHECK_REACH_M: f64 = 50.0;
/// Half the chord the channel's direction is taken over (m), for the registration's
/// error along it.
const ALONG_CHORD_M: f64 = 5.0;
/// A later keyframe farther than this from the reference path (m) is off the
/// reference's gully: it does not count towards the common chainage.
const COMMON_OFFSET_M: f64 = 50.0;

/// One processed epoch, in memory.
pub struct EpochData<'a> {
    pub id: &'a str,
    /// The corrected map (site CRS).
    pub xyz: &'a [[f64; 3]],
    /// The corrected, smoothed, densified trajectory (empty for a georeferenced
    /// epoch without one).
    pub path: &'a [[f64; 3]],
    pub params: &'a Params,
}

/// Why two epochs cannot be compared.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChangeError {
    #[error(
        "epochs {from} and {to} share no chainage: {other}'s {what} comes within 50 m of {along}'s trajectory along {s0:.1}–{s1:.1} m of its {length:.1} m; are they surveys of the same gully?",
        along = if *along_later { to } else { from },
        other = if *along_later { from } else { to }
    )]
    NoCommonChainage {
        from: String,
        to: String,
        /// The chainage runs along the later epoch's trajectory (the reference has none).
        along_later: bool,
        /// What of the other epoch was placed on it: its trajectory, or its map.
        what: &'static str,
        s0: f64,
        s1: f64,
        length: f64,
    },
    #[error(
        "epochs {from} and {to} have no trajectory: a comparison's chainage (its stations, sections and reaches) runs along one of them"
    )]
    NoTrajectory { from: String, to: String },
}

/// Volumes between matched sections (prismoidal over the regular stations).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct SectionVolumes {
    pub erosion_m3: f64,
    pub deposition_m3: f64,
    pub net_m3: f64,
    pub spacing_m: f64,
    pub sections: usize,
}

/// Summary of the 3-D change.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct WallChange {
    pub core_points: usize,
    pub measured: usize,
    pub significant_retreat: usize,
    pub significant_growth: usize,
    /// Most negative significant distance (m).
    pub largest_retreat_m: Option<f64>,
    pub largest_retreat_station_m: Option<f64>,
}

/// Everything a comparison found.
pub struct Change {
    pub from: String,
    pub to: String,
    /// The epoch whose trajectory the chainage runs along: the reference's, or the
    /// later epoch's where the reference has none.
    pub chainage_epoch: String,
    /// That trajectory (corrected, smoothed, densified).
    pub chainage_path: Vec<[f64; 3]>,
    pub alignment: Alignment,
    /// How well the alignment worked, reach by reach (contract: `registration`).
    pub registration: Registration,
    pub station_range_m: [f64; 2],
    pub from_sections: Vec<Section>,
    pub to_sections: Vec<Section>,
    pub sections: Vec<SectionChange>,
    pub section_volumes: SectionVolumes,
    pub dod: dod::Dod,
    pub from_dem: Dem,
    pub to_dem: Dem,
    pub bodies_from: Vec<Body>,
    /// Thickness above the baseline on each epoch's DEM grid (nodata below the threshold).
    pub thickness_from: crate::raster::Grid,
    pub thickness_to: crate::raster::Grid,
    pub bodies_to: Vec<Body>,
    pub deposits: Vec<deposits::Deposit>,
    /// Bodies that stand as a deposit in neither epoch (`deposits::set_apart_uncertain`):
    /// rock, or within twice their baseline's error of none. Listed, counted nowhere.
    pub uncertain_bodies: Vec<deposits::Deposit>,
    pub cores: Vec<CoreChange>,
    pub core_stations_m: Vec<f64>,
    pub core_spacing_m: f64,
    pub wall: WallChange,
    /// The later epoch's points, aligned.
    pub to_aligned: Vec<[f64; 3]>,
}

impl Change {
    /// The later epoch's loose-deposit thickness on its DEM's grid, for r.avaflow's
    /// maximum entrainment depth: each deposit body's thickness above the channel's
    /// baseline, 0 elsewhere on the DEM, nodata off it.
    pub fn entrainment(&self) -> crate::raster::Grid {
        let dem = &self.to_dem.z;
        let mut g = crate::raster::Grid { data: vec![dem.nodata; dem.data.len()], ..dem.clone() };
        for (k, v) in dem.data.iter().enumerate() {
            if !dem.is_nodata(*v) {
                g.data[k] = 0.0;
            }
        }
        let t = &self.thickness_to;
        for b in &self.bodies_to {
            for &k in &b.cells {
                let v = t.data[k];
                if !t.is_nodata(v) && v > 0.0 {
                    g.data[k] = v;
                }
            }
        }
        g
    }
}

impl From<&Params> for DepositParams {
    fn from(p: &Params) -> Self {
        DepositParams {
            min_thickness_m: p.deposit_min_thickness_m,
            min_volume_m3: p.deposit_min_volume_m3,
            match_m: p.deposit_match_m,
        }
    }
}

/// The chainage covered by both epochs: the stations on `path` (the trajectory of
/// the epoch `along`) of the other epoch's keyframes, or where it has none of its
/// map's points (moved by `moved` where the other is the later epoch; the
/// reference stays), that lie within COMMON_OFFSET_M of it (a map's
/// outermost 0.1 % of stations at each end aside: a stray point is not coverage);
/// an error when they span less than one section spacing.
fn common_chainage(
    (from, to): (&EpochData, &EpochData),
    along: &str,
    loc: &Locator,
    length: f64,
    moved: impl Fn([f64; 3]) -> [f64; 3] + Sync,
) -> Result<[f64; 2], ChangeError> {
    let later = along == from.id && from.id != to.id;
    let other = if later { to } else { from };
    let near = |q: &[f64; 3]| {
        let q = if later { moved(*q) } else { *q };
        let (s, n) = loc.locate(q[0], q[1]);
        (n.abs() <= COMMON_OFFSET_M).then_some(s)
    };
    let (what, mut range) = if other.path.is_empty() {
        // every k-th point: a few hundred thousand place a survey's extent
        let step = (other.xyz.len() / 200_000).max(1);
        let mut s: Vec<f64> = other.xyz.par_iter().step_by(step).filter_map(near).collect();
        s.sort_by(f64::total_cmp);
        let cut = s.len() / 1000;
        let range = if s.is_empty() { [f64::INFINITY, f64::NEG_INFINITY] } else { [s[cut], s[s.len() - 1 - cut]] };
        ("map", range)
    } else {
        let range = other
            .path
            .iter()
            .filter_map(near)
            .fold([f64::INFINITY, f64::NEG_INFINITY], |r, s| [r[0].min(s), r[1].max(s)]);
        ("trajectory", range)
    };
    range = if range[0] <= range[1] { [range[0].max(0.0), range[1].min(length)] } else { [0.0, 0.0] };
    if range[1] - range[0] < from.params.section_spacing_m {
        return Err(ChangeError::NoCommonChainage {
            from: from.id.into(),
            to: to.id.into(),
            along_later: along != from.id,
            what,
            s0: range[0],
            s1: range[1],
            length,
        });
    }
    Ok(range)
}

/// M3C2 between the reference and the aligned later map on core points of the
/// reference over the chainage `range`, their normals turned towards the path.
pub fn wall_cores(
    from: &[[f64; 3]],
    to_aligned: &[[f64; 3]],
    path: &Chainage,
    loc: &Locator,
    range: [f64; 2],
    p: &Params,
    registration_m: f64,
) -> Vec<CoreChange> {
    let mp = M3c2Params {
        core_spacing_m: p.m3c2_core_spacing_m,
        normal_radius_m: p.m3c2_normal_radius_m,
        cylinder_radius_m: p.m3c2_cylinder_radius_m,
        max_distance_m: p.m3c2_max_distance_m,
        registration_m: registration_m.max(0.0),
    };
    let mut cores = m3c2::core_points(from, mp.core_spacing_m);
    cores.retain(|c| {
        let s = loc.locate(c[0], c[1]).0;
        s >= range[0] && s <= range[1]
    });
    let facing = |c: [f64; 3]| path.at(loc.locate(c[0], c[1]).0);
    m3c2::m3c2(from, to_aligned, &cores, &facing, &mp)
}

/// Compares `to` with the reference `from`.
pub fn compare(from: &EpochData, to: &EpochData, progress: &dyn Fn(&str)) -> Result<Change, ChangeError> {
    let p = from.params;
    // the chainage runs along the reference's trajectory, or the later epoch's where
    // the reference (georeferenced) has none
    let (along, chain) = match (from.path.is_empty(), to.path.is_empty()) {
        (false, _) => (from.id, from.path),
        (true, false) => (to.id, to.path),
        (true, true) => return Err(ChangeError::NoTrajectory { from: from.id.into(), to: to.id.into() }),
    };
    progress(&format!("aligning {} onto {} on stable ground", to.id, from.id));
    let path = Chainage::new(chain);
    let loc = Locator::new(&path);
    let station = |p: [f64; 3]| loc.locate(p[0], p[1]).0;
    // the corrected trajectories are in world coordinates already: epochs that share
    // no chainage are refused before any alignment is tried on them
    common_chainage((from, to), along, &loc, path.length(), |q| q)?;
    // an epoch compared with itself (the same id: a catalogue's ids are unique):
    // nothing to align, one DEM, one baseline
    let same = from.id == to.id;
    let (alignment, surface) =
        if same { (Alignment::identity(), None) } else { align::register(from.xyz, to.xyz, &station) };
    let moved = |q: [f64; 3]| alignment.apply_located(q, &station);
    let to_aligned: Vec<[f64; 3]> = to.xyz.par_iter().map(|q| moved(*q)).collect();
    // (a chainage along the later epoch's path does not move with it: the
    // alignment is a correction of metres at most, and both epochs are cut along
    // the same line)
    let range = common_chainage((from, to), along, &loc, path.length(), moved)?;
    progress("checking the registration on every surface point, reach by reach");
    let registration = match &surface {
        Some(sf) => {
            align::check(sf, &to_aligned, &station, range, CHECK_REACH_M, p.registration_tolerance_m, &alignment)
        }
        None => Registration::exact(range, p.registration_tolerance_m, CHECK_REACH_M),
    };
    drop(surface);

    progress("cutting matched cross sections");
    let sp = SectionParams::from(p);
    let (stations, _) = crate::sections::stations(&path, &sp);
    let stations: Vec<_> =
        stations.into_iter().filter(|s| s.station_m >= range[0] && s.station_m <= range[1]).collect();
    let from_sections = crate::sections::cut_epoch(from.xyz, chain, &stations, &sp);
    let to_sections = crate::sections::cut_epoch(&to_aligned, chain, &stations, &sp);
    let changes: Vec<SectionChange> =
        from_sections.par_iter().zip(&to_sections).map(|(f, t)| sections::difference(f, t)).collect();
    let regular: Vec<&SectionChange> = changes
        .iter()
        .filter(|c| ((c.station_m / sp.spacing_m).round() * sp.spacing_m - c.station_m).abs() < 1e-6)
        .collect();
    let ero: Vec<f64> = regular.iter().map(|c| c.erosion_area_m2).collect();
    let dep: Vec<f64> = regular.iter().map(|c| c.deposition_area_m2).collect();
    let (ve, vd) = (sections::volume_between(&ero, sp.spacing_m), sections::volume_between(&dep, sp.spacing_m));
    let section_volumes = SectionVolumes {
        erosion_m3: ve,
        deposition_m3: vd,
        net_m3: vd - ve,
        spacing_m: sp.spacing_m,
        sections: regular.len(),
    };

    progress("DEMs of both epochs, deposit bodies, and the DEMs' difference");
    let dp = DemParams::from(p);
    let from_dem = dem::build(&PointCloud::from_xyz(from.xyz.to_vec()), &dp);
    let to_dem = if same { from_dem.clone() } else { dem::build(&PointCloud::from_xyz(to_aligned.clone()), &dp) };

    let dpar = DepositParams::from(p);
    let in_range = |b: &Body| b.station_m >= range[0] && b.station_m <= range[1];
    let to_grid = (!same).then_some(&to_dem.z);
    let [(mut bodies_from, thickness_from, base), (mut bodies_to, thickness_to, _)] =
        deposits::bodies_of_pair(&from_dem.z, to_grid, &loc, path.length(), &dpar);
    bodies_from.retain(in_range);
    bodies_to.retain(in_range);
    // a body of one epoch that holds two of the other's is split between them
    let (whole_from, whole_to) = (bodies_from.clone(), bodies_to.clone());
    let bodies_to = deposits::split_merged(bodies_to, &whole_from, &to_dem.z, &from_dem.z, &loc);
    let bodies_from = deposits::split_merged(bodies_from, &whole_to, &from_dem.z, &to_dem.z, &loc);
    let matched = deposits::match_bodies(&bodies_from, &bodies_to, &from_dem.z, &to_dem.z, &dpar);
    let (mut deposits, mut uncertain_bodies) = deposits::set_apart_uncertain(matched, &bodies_from, &bodies_to);
    for d in deposits.iter_mut().chain(uncertain_bodies.iter_mut()) {
        d.unreliable = registration.unreliable_at(d.station_m);
    }
    let bodies_from = deposits::reported(bodies_from, &deposits, true);
    let bodies_to = deposits::reported(bodies_to, &deposits, false);

    let max_h = p.dod_max_height_m;
    let in_channel = |s: f64, z: f64| z - base.bed_at(s) <= max_h;
    // the horizontal registration error at a station: the fit's residual, or the
    // reach's loose direction, or what the check measured there, whichever is
    // larger; and along the channel, the reaches' uncertainty there, where larger
    let reg_at = |s: f64| {
        let checked = registration
            .reaches
            .iter()
            .find(|r| s >= r.station_from_m && s <= r.station_to_m)
            .map_or(0.0, |r| if r.median_m.is_finite() { r.median_m } else { 0.0 });
        dod::Horizontal {
            any_m: alignment.rms_residual_after_m.max(alignment.weak_sigma_at(s)).max(checked),
            along_m: alignment.along_sigma_at(s),
            along: path.direction(s, ALONG_CHORD_M),
        }
    };
    // a migration's uncertainty: the baseline's under both bodies
    // (`deposits::migration_uncertainty`), each body's outline known to a DEM cell
    // (half a cell either way, uniformly, in each epoch), and the registration's
    // horizontal error at the deposit
    let outline_m = from_dem.z.cell_m / 6f64.sqrt();
    for d in deposits.iter_mut().chain(uncertain_bodies.iter_mut()) {
        if let Some(u) = d.migration_uncertainty_m.as_mut() {
            let h = reg_at(d.station_m);
            *u = u.hypot(outline_m).hypot(h.any_m.max(h.along_m));
        }
    }
    let dod = dod::difference(&from_dem, &to_dem, &loc, range, &reg_at, &in_channel);

    progress("3-D change (M3C2) on core points");
    let core_changes = wall_cores(from.xyz, &to_aligned, &path, &loc, range, p, alignment.rms_residual_after_m);
    let core_stations_m: Vec<f64> = core_changes.iter().map(|c| loc.locate(c.xyz[0], c.xyz[1]).0).collect();
    let wall = wall_change(&core_changes, &core_stations_m);

    Ok(Change {
        from: from.id.into(),
        to: to.id.into(),
        chainage_epoch: along.into(),
        chainage_path: chain.to_vec(),
        alignment,
        registration,
        station_range_m: range,
        from_sections,
        to_sections,
        sections: changes,
        section_volumes,
        dod,
        from_dem,
        to_dem,
        bodies_from,
        bodies_to,
        thickness_from,
        thickness_to,
        deposits,
        uncertain_bodies,
        cores: core_changes,
        core_stations_m,
        core_spacing_m: p.m3c2_core_spacing_m,
        wall,
        to_aligned,
    })
}

fn wall_change(cores: &[CoreChange], stations: &[f64]) -> WallChange {
    let measured = cores.iter().filter(|c| c.distance_m.is_finite()).count();
    let sig: Vec<(usize, &CoreChange)> = cores.iter().enumerate().filter(|(_, c)| c.significant()).collect();
    let worst = sig.iter().filter(|(_, c)| c.distance_m < 0.0).min_by(|a, b| a.1.distance_m.total_cmp(&b.1.distance_m));
    WallChange {
        core_points: cores.len(),
        measured,
        significant_retreat: sig.iter().filter(|(_, c)| c.distance_m < 0.0).count(),
        significant_growth: sig.iter().filter(|(_, c)| c.distance_m > 0.0).count(),
        largest_retreat_m: worst.map(|w| w.1.distance_m),
        largest_retreat_station_m: worst.map(|w| stations[w.0]),
    }
}
