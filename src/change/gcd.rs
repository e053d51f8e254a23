//! A DEM of difference between any two DEMs, thresholded and budgeted as
//! Geomorphic Change Detection (GCD; Wheaton et al. 2010) does: the standalone
//! `ascdams dod`, for DEMs from any survey (the gully comparison's own DoD, with
//! its chainage and registration terms, is `dod`).
//!
//! For each cell where both DEMs have a value, `dz = new − old`. The error surface
//! `δ` and the threshold `t` per cell are, by the chosen model:
//! - **minimum level of detection**: `δ = t = LoD`;
//! - **propagated error**: `δ = σ_DoD = √(σ_old² + σ_new²)` (σ as values or rasters),
//!   `t = δ`;
//! - **probabilistic**: `δ = σ_DoD`, `t = z·δ` with `z = Φ⁻¹((1 + c)/2)` at
//!   confidence `c` (1.96 at 95 %): a cell is kept when the probability that its
//!   change is real reaches `c`.
//!
//! A cell is detected when `|dz| > t`. Volumes sum `|dz|·A` over the detected cells
//! of each sign. GCD's error volume of each is `Σ δ·A` over its detected cells (the
//! errors of neighbouring cells taken as fully correlated); the 95 % uncertainty
//! reported is that error volume where `δ` is a minimum LoD (already a 95 % bound),
//! and `1.96 Σ σ_DoD·A` where `δ` is a σ. The net's uncertainty is the erosion's and
//! the deposition's in quadrature.

use crate::raster::Grid;
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, Normal};

/// One DEM's vertical error: one value for every cell, or a raster of them on the
/// older DEM's grid (NaN or the nodata value where unknown).
#[derive(Debug, Clone, PartialEq)]
pub enum Sigma {
    Value(f64),
    Raster(Vec<f32>),
}

impl Sigma {
    fn at(&self, k: usize) -> f64 {
        match self {
            Sigma::Value(v) => *v,
            Sigma::Raster(r) => r[k] as f64,
        }
    }
}

/// How change is told from noise.
#[derive(Debug, Clone, PartialEq)]
pub enum ErrorModel {
    MinLod(f64),
    Propagated { old: Sigma, new: Sigma },
    Probabilistic { old: Sigma, new: Sigma, confidence: f64 },
}

/// What `budget.json` holds.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Budget {
    /// `min_lod`, `propagated` or `probabilistic`.
    pub method: String,
    /// The confidence of a probabilistic threshold, and its `z`.
    pub confidence: Option<f64>,
    pub z: Option<f64>,
    pub erosion_m3: f64,
    pub deposition_m3: f64,
    pub net_m3: f64,
    /// 95 % uncertainties (module documentation).
    pub erosion_uncertainty_m3: f64,
    pub deposition_uncertainty_m3: f64,
    pub net_uncertainty_m3: f64,
    /// GCD's error volumes themselves (`Σ δ·A`).
    pub erosion_error_volume_m3: f64,
    pub deposition_error_volume_m3: f64,
    /// The threshold: the minimum LoD, or the median of the per-cell thresholds.
    pub lod_m: f64,
    /// The volumes before thresholding.
    pub raw_erosion_m3: f64,
    pub raw_deposition_m3: f64,
    pub cell_m: f64,
    pub cells_compared: usize,
    pub cells_erosion: usize,
    pub cells_deposition: usize,
    pub cells_below_lod: usize,
    /// Compared cells with no error value (a σ raster's nodata): not thresholded, not counted.
    pub cells_without_error: usize,
    pub area_erosion_m2: f64,
    pub area_deposition_m2: f64,
    /// The newer DEM was resampled (bilinear) onto the older one's grid.
    pub resampled: bool,
}

/// The raw difference, the per-cell threshold and the budget.
#[derive(Debug, Clone)]
pub struct Difference {
    /// `new − old` on the older grid, nodata where either has none.
    pub dod: Grid,
    /// The per-cell threshold (m), nodata where no difference.
    pub lod: Grid,
    pub budget: Budget,
}

/// The `z` of a two-sided confidence `c`: `Φ⁻¹((1 + c)/2)`.
pub fn z_of(confidence: f64) -> f64 {
    Normal::standard().inverse_cdf((1.0 + confidence) / 2.0)
}

/// Resamples `src` onto `target`'s grid: bilinear between the four nearest cell
/// centres (a neighbour of zero weight may be nodata: on a shared lattice every
/// cell is copied as it is), nodata where a weighted neighbour has none.
pub fn resample_onto(src: &Grid, target: &Grid) -> Grid {
    let mut out = Grid { data: vec![target.nodata; target.data.len()], ..target.clone() };
    for r in 0..target.height {
        for c in 0..target.width {
            let (x, y) = target.centre(c, r);
            let fx = (x - src.x0) / src.cell_m - 0.5;
            let fy = (src.y0 - y) / src.cell_m - 0.5;
            // snap what lies on a centre, within rounding
            let snap = |f: f64| if (f - f.round()).abs() < 1e-6 { f.round() } else { f };
            let (fx, fy) = (snap(fx), snap(fy));
            let (c0, r0) = (fx.floor(), fy.floor());
            let (tx, ty) = (fx - c0, fy - r0);
            let mut sum = 0.0;
            let mut ok = true;
            for (dc, dr, w) in
                [(0, 0, (1.0 - tx) * (1.0 - ty)), (1, 0, tx * (1.0 - ty)), (0, 1, (1.0 - tx) * ty), (1, 1, tx * ty)]
            {
                if w <= 0.0 {
                    continue;
                }
                let (cc, rr) = (c0 + dc as f64, r0 + dr as f64);
                if cc < 0.0 || rr < 0.0 || cc >= src.width as f64 || rr >= src.height as f64 {
                    ok = false;
                    break;
                }
                let v = src.get(cc as usize, rr as usize);
                if src.is_nodata(v) || !v.is_finite() {
                    ok = false;
                    break;
                }
                sum += w * v as f64;
            }
            if ok {
                out.data[r * target.width + c] = sum as f32;
            }
        }
    }
    out
}

/// Whether two grids share their cells (origin on the same lattice and one size).
pub fn aligned(a: &Grid, b: &Grid) -> bool {
    let on = |d: f64| ((d / a.cell_m) - (d / a.cell_m).round()).abs() < 1e-6;
    (a.cell_m - b.cell_m).abs() < 1e-9 * a.cell_m && on(a.x0 - b.x0) && on(a.y0 - b.y0)
}

/// `new` (already on `old`'s grid) minus `old`, thresholded by `model`.
pub fn difference(old: &Grid, new: &Grid, model: &ErrorModel, resampled: bool) -> Difference {
    assert_eq!((old.width, old.height), (new.width, new.height), "one grid");
    let area = old.cell_m * old.cell_m;
    let mut dod = Grid { data: vec![old.nodata; old.data.len()], ..old.clone() };
    let mut lod = dod.clone();
    let (method, confidence, z) = match model {
        ErrorModel::MinLod(_) => ("min_lod", None, None),
        ErrorModel::Propagated { .. } => ("propagated", None, None),
        ErrorModel::Probabilistic { confidence, .. } => ("probabilistic", Some(*confidence), Some(z_of(*confidence))),
    };
    let mut b = Budget { method: method.into(), confidence, z, cell_m: old.cell_m, resampled, ..Default::default() };
    let mut thresholds = Vec::new();
    for k in 0..old.data.len() {
        let (a, n) = (old.data[k], new.data[k]);
        if old.is_nodata(a) || new.is_nodata(n) || !a.is_finite() || !n.is_finite() {
            continue;
        }
        let dz = n as f64 - a as f64;
        dod.data[k] = dz as f32;
        b.cells_compared += 1;
        if dz < 0.0 {
            b.raw_erosion_m3 -= dz * area;
        } else {
            b.raw_deposition_m3 += dz * area;
        }
        // (error surface, threshold)
        let (delta, t) = match model {
            ErrorModel::MinLod(l) => (*l, *l),
            ErrorModel::Propagated { old: so, new: sn } => {
                let s = so.at(k).hypot(sn.at(k));
                (s, s)
            }
            ErrorModel::Probabilistic { old: so, new: sn, .. } => {
                let s = so.at(k).hypot(sn.at(k));
                (s, z.unwrap() * s)
            }
        };
        if !(delta.is_finite() && delta >= 0.0) {
            b.cells_without_error += 1;
            continue;
        }
        lod.data[k] = t as f32;
        thresholds.push(t);
        if dz.abs() <= t {
            b.cells_below_lod += 1;
        } else if dz < 0.0 {
            b.cells_erosion += 1;
            b.erosion_m3 -= dz * area;
            b.erosion_error_volume_m3 += delta * area;
        } else {
            b.cells_deposition += 1;
            b.deposition_m3 += dz * area;
            b.deposition_error_volume_m3 += delta * area;
        }
    }
    let to95 = if matches!(model, ErrorModel::MinLod(_)) { 1.0 } else { 1.96 };
    b.net_m3 = b.deposition_m3 - b.erosion_m3;
    b.erosion_uncertainty_m3 = to95 * b.erosion_error_volume_m3;
    b.deposition_uncertainty_m3 = to95 * b.deposition_error_volume_m3;
    b.net_uncertainty_m3 = b.erosion_uncertainty_m3.hypot(b.deposition_uncertainty_m3);
    b.area_erosion_m2 = b.cells_erosion as f64 * area;
    b.area_deposition_m2 = b.cells_deposition as f64 * area;
    b.lod_m = match model {
        ErrorModel::MinLod(l) => *l,
        _ => crate::geom::median(thresholds),
    };
    Difference { dod, lod, budget: b }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(w: usize, h: usize, f: impl Fn(usize, usize) -> f32) -> Grid {
        let mut g = Grid::new(w, h, 1000.0, 2000.0, 1.0, -9999.0);
        for r in 0..h {
            for c in 0..w {
                g.data[r * w + c] = f(c, r);
            }
        }
        g
    }

    #[test]
    fn a_known_change_is_budgeted_by_hand() {
        // a 10 × 10 grid of 1-m cells: a 3 × 3 pit 0.5 m deep, a 2 × 4 mound 0.2 m
        // high, noise of ±0.05 elsewhere, one nodata cell in the pit
        let old = grid(10, 10, |_, _| 100.0);
        let mut new = grid(10, 10, |c, r| {
            100.0
                + if (1..4).contains(&c) && (1..4).contains(&r) {
                    -0.5
                } else if (6..8).contains(&c) && (2..6).contains(&r) {
                    0.2
                } else if (c + r) % 2 == 0 {
                    0.05
                } else {
                    -0.05
                }
        });
        new.data[2 * 10 + 2] = -9999.0;
        let d = difference(&old, &new, &ErrorModel::MinLod(0.1), false);
        let b = &d.budget;
        assert_eq!(b.cells_compared, 99);
        assert_eq!((b.cells_erosion, b.cells_deposition, b.cells_below_lod), (8, 8, 83));
        assert!((b.erosion_m3 - 8.0 * 0.5).abs() < 1e-4, "{b:?}");
        assert!((b.deposition_m3 - 8.0 * 0.2).abs() < 1e-4, "{b:?}");
        assert!((b.net_m3 - (1.6 - 4.0)).abs() < 1e-4);
        // GCD's error volume at a minimum LoD: LoD × the detected area
        assert!((b.erosion_uncertainty_m3 - 0.8).abs() < 1e-9 && (b.deposition_uncertainty_m3 - 0.8).abs() < 1e-9);
        assert!((b.net_uncertainty_m3 - 0.8f64.hypot(0.8)).abs() < 1e-9);
        // propagated: σ 0.1 and 0.15 give σ_DoD 0.18, which the mound (0.2) passes;
        // at 95 % (1.96 σ = 0.353) only the pit remains
        let (so, sn) = (Sigma::Value(0.1), Sigma::Value(0.15));
        let s = 0.1f64.hypot(0.15);
        let p = difference(&old, &new, &ErrorModel::Propagated { old: so.clone(), new: sn.clone() }, false).budget;
        assert_eq!((p.cells_erosion, p.cells_deposition), (8, 8));
        assert!((p.erosion_uncertainty_m3 - 1.96 * 8.0 * s).abs() < 1e-6, "{p:?}");
        let q = difference(&old, &new, &ErrorModel::Probabilistic { old: so, new: sn, confidence: 0.95 }, false);
        let q = q.budget;
        assert!((q.z.unwrap() - 1.959964).abs() < 1e-5);
        assert_eq!((q.cells_erosion, q.cells_deposition), (8, 0));
        assert!((q.lod_m - 1.959964 * s).abs() < 1e-5);
    }

    #[test]
    fn a_shifted_grid_is_resampled_bilinearly() {
        // a plane z = x + 2y is exact under bilinear resampling
        let src = grid(20, 20, |c, r| (1000.5 + c as f64 + 2.0 * (2000.0 - 0.5 - r as f64)) as f32);
        let mut target = Grid::new(10, 10, 1003.25, 1996.75, 1.0, -9999.0);
        assert!(!aligned(&src, &target));
        target = resample_onto(&src, &target);
        for r in 0..10 {
            for c in 0..10 {
                let (x, y) = target.centre(c, r);
                assert!((target.get(c, r) as f64 - (x + 2.0 * y)).abs() < 1e-2, "{c} {r}");
            }
        }
        assert!(aligned(&src, &Grid::new(3, 3, 1002.0, 1990.0, 1.0, 0.0)));
        // on a shared lattice, a copy: the last column too, beside nodata
        let mut holes = src.clone();
        holes.data[5] = -9999.0;
        let same = resample_onto(&holes, &Grid::new(20, 20, 1000.0, 2000.0, 1.0, -9999.0));
        assert_eq!(same.data, holes.data);
    }
}
