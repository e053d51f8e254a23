//! Matched cross sections: the two epochs' reconstructed profiles at the same
//! station and plane, differenced into erosion and deposition areas.
//!
//! Each profile bounds the open channel (the air above it, closed high above the
//! section). In the window both profiles cover, a point of the plane that was air
//! and is now ground is deposition; ground that is now air is erosion (so a bank
//! cut back under an overhang counts, which a vertical difference cannot see).
//! The plane is scanned in columns and rows of `PIXEL_M`; a pixel of difference
//! counts only where the two profiles lie farther apart there than the level of
//! detection, `1.96 √(σ1² + σ2²)`, σ being each profile's robust spread (1.4826 ×
//! the median distance of its raw points to it), so noise is not counted as area.
//! Erosion and deposition are kept apart, never taken from a net area.

use crate::sections::Section;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use serde::Serialize;

/// Size of the pixels the plane is scanned in (m).
pub const PIXEL_M: f64 = 0.05;

/// The change at one station.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SectionChange {
    pub station_m: f64,
    pub x: f64,
    pub y: f64,
    pub erosion_area_m2: f64,
    pub deposition_area_m2: f64,
    pub net_area_m2: f64,
    pub lod_m: f64,
    pub sigma_from_m: f64,
    pub sigma_to_m: f64,
    /// Offsets compared (the window both profiles cover).
    pub window_m: [f64; 2],
}

/// Robust spread of a section's raw points about its profile.
pub fn spread(sec: &Section) -> f64 {
    if sec.profile.len() < 2 || sec.raw.is_empty() {
        return f64::NAN;
    }
    let tree: ImmutableKdTree<f64, 2> = ImmutableKdTree::new_from_slice(&sec.profile).expect("points");
    1.4826
        * crate::geom::median(
            sec.raw
                .iter()
                .map(|p| tree.query(p).nearest_one::<SquaredEuclidean<f64>>().execute().distance.sqrt())
                .collect(),
        )
}

/// The z of the crossings of a closed polygon's edges with the vertical line `x`.
fn crossings(poly: &[[f64; 2]], x: f64, out: &mut Vec<f64>) {
    out.clear();
    for k in 0..poly.len() {
        let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
        // half-open rule so a vertex on the line is counted once
        if (a[0] <= x) != (b[0] <= x) {
            out.push(a[1] + (x - a[0]) / (b[0] - a[0]) * (b[1] - a[1]));
        }
    }
    out.sort_by(f64::total_cmp);
}

/// Whether height `z` is inside (air) given a column's sorted crossings.
fn inside(cross: &[f64], z: f64) -> bool {
    cross.iter().filter(|&&c| c <= z).count() % 2 == 1
}

/// Differences two profiles of the same plane (`from`, `to`: ordered `[offset, z]`).
pub fn difference(from: &Section, to: &Section) -> SectionChange {
    let st = from.station;
    let (sf, sg) = (spread(from), spread(to));
    let lod = 1.96 * (sf.powi(2) + sg.powi(2)).sqrt();
    let mut out = SectionChange {
        station_m: st.station_m,
        x: st.centre[0],
        y: st.centre[1],
        erosion_area_m2: f64::NAN,
        deposition_area_m2: f64::NAN,
        net_area_m2: f64::NAN,
        lod_m: lod,
        sigma_from_m: sf,
        sigma_to_m: sg,
        window_m: [f64::NAN; 2],
    };
    let (pf, pt) = (&from.profile, &to.profile);
    if pf.len() < 2 || pt.len() < 2 || !lod.is_finite() {
        return out;
    }
    let ends = |p: &[[f64; 2]]| (p[0], *p.last().unwrap());
    let ((fl, fr), (tl, tr)) = (ends(pf), ends(pt));
    // every offset either profile reaches, below the lowest end: there both profiles
    // are surfaces (a bank cut back under its roof lies beyond the earlier profile's
    // end offset)
    let xs = |p: &[[f64; 2]]| p.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, q| (a.0.min(q[0]), a.1.max(q[0])));
    let ((af, bf), (at, bt)) = (xs(pf), xs(pt));
    let (x0, x1) = (af.min(at), bf.max(bt));
    // below the lowest profile end: above it, one profile's closure is not a surface
    let z1 = fl[1].min(fr[1]).min(tl[1]).min(tr[1]);
    let z0 = pf.iter().chain(pt.iter()).map(|p| p[1]).fold(f64::INFINITY, f64::min) - PIXEL_M;
    out.window_m = [x0, x1];
    if x1 <= x0 || z1 <= z0 {
        return out;
    }
    let top = z1 + 1000.0;
    let close = |p: &[[f64; 2]]| {
        let mut poly = p.to_vec();
        poly.push([p.last().unwrap()[0], top]);
        poly.push([p[0][0], top]);
        poly
    };
    let (polf, polt) = (close(pf), close(pt));
    let tf: ImmutableKdTree<f64, 2> = ImmutableKdTree::new_from_slice(pf).expect("points");
    let tt: ImmutableKdTree<f64, 2> = ImmutableKdTree::new_from_slice(pt).expect("points");
    let dist = |t: &ImmutableKdTree<f64, 2>, q: [f64; 2]| {
        t.query(&q).nearest_one::<SquaredEuclidean<f64>>().execute().distance.sqrt()
    };
    let (mut ero, mut dep) = (0usize, 0usize);
    let (mut cf, mut ct) = (Vec::new(), Vec::new());
    let cols = ((x1 - x0) / PIXEL_M).floor() as usize;
    let rows = ((z1 - z0) / PIXEL_M).floor() as usize;
    for c in 0..cols {
        let x = x0 + (c as f64 + 0.5) * PIXEL_M;
        crossings(&polf, x, &mut cf);
        crossings(&polt, x, &mut ct);
        for r in 0..rows {
            let z = z0 + (r as f64 + 0.5) * PIXEL_M;
            let (air_f, air_t) = (inside(&cf, z), inside(&ct, z));
            if air_f == air_t {
                continue;
            }
            // the local separation of the profiles, through this pixel
            if dist(&tf, [x, z]) + dist(&tt, [x, z]) <= lod {
                continue;
            }
            if air_f { dep += 1 } else { ero += 1 }
        }
    }
    let a = PIXEL_M * PIXEL_M;
    out.erosion_area_m2 = ero as f64 * a;
    out.deposition_area_m2 = dep as f64 * a;
    out.net_area_m2 = (dep as f64 - ero as f64) * a;
    out
}

/// Volume from areas at regular stations: composite Simpson (the prismoidal
/// formula, exact for areas varying quadratically along the reach, so a pinching
/// deposit is not over-estimated as average end areas would), the trapezoid on a
/// last odd interval. `areas` are at `spacing` apart; NaN areas count as zero.
pub fn volume_between(areas: &[f64], spacing: f64) -> f64 {
    let a: Vec<f64> = areas.iter().map(|v| if v.is_finite() { *v } else { 0.0 }).collect();
    let n = a.len();
    if n < 2 {
        return 0.0;
    }
    let mut v = 0.0;
    let mut i = 0;
    while i + 2 < n {
        v += spacing / 3.0 * (a[i] + 4.0 * a[i + 1] + a[i + 2]);
        i += 2;
    }
    if i + 1 < n {
        v += spacing / 2.0 * (a[i] + a[i + 1]);
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sections::{Metrics, Station, densify, measure};

    fn section(line: &[[f64; 2]], noise: f64) -> Section {
        let profile = densify(line, 0.1);
        let raw: Vec<[f64; 2]> =
            profile.iter().enumerate().map(|(i, p)| [p[0], p[1] + if i % 2 == 0 { noise } else { -noise }]).collect();
        let st = Station { station_m: 10.0, centre: [0.0; 3], normal: [1.0, 0.0], axis: [0.0, 1.0], named: false };
        let metrics: Metrics = measure(&profile, raw.len(), 5.0);
        Section { station: st, raw, profile, metrics }
    }

    #[test]
    fn deposit_and_bank_cut_are_measured_apart() {
        let before = section(&[[-10.0, 10.0], [-5.0, 0.0], [5.0, 0.0], [5.0, 10.0]], 0.01);
        // a 1 m thick, 4 m wide deposit on the bed, and the right bank cut 1 m back from 0 to 2 m
        let after = section(
            &[
                [-10.0, 10.0],
                [-5.0, 0.0],
                [-4.0, 1.0],
                [0.0, 1.0],
                [0.0, 0.0],
                [6.0, 0.0],
                [6.0, 2.0],
                [5.0, 2.0],
                [5.0, 10.0],
            ],
            0.01,
        );
        let c = difference(&before, &after);
        assert!((c.deposition_area_m2 - 4.5).abs() < 0.25, "{c:?}");
        assert!((c.erosion_area_m2 - 2.0).abs() < 0.25, "{c:?}");
        assert!((c.net_area_m2 - (c.deposition_area_m2 - c.erosion_area_m2)).abs() < 1e-9);
        // the same surface, other noise: nothing
        let again = section(&[[-10.0, 10.0], [-5.0, 0.0], [5.0, 0.0], [5.0, 10.0]], 0.02);
        let c = difference(&before, &again);
        assert!(c.erosion_area_m2 < 0.05 && c.deposition_area_m2 < 0.05, "{c:?}");
    }

    #[test]
    fn simpson_is_exact_for_a_pyramid() {
        // a pyramid 20 m long, areas (s/20)² · 30 m² at its base: volume 200 m³
        let areas: Vec<f64> = (0..=4).map(|k| 30.0 * (k as f64 * 5.0 / 20.0).powi(2)).collect();
        assert!((volume_between(&areas, 5.0) - 200.0).abs() < 1e-9);
        // average end areas would say 218.75
    }
}
