//! The DEM of difference (to − from) on the two DEMs' common aligned grid, with a
//! per-cell level of detection `t·√(σ1² + σ2²)` as GCD thresholds it (Wheaton et al.
//! 2010), each σ² being the cell's vertical spread about its floor fit plus the
//! horizontal registration error times the slope's tangent, squared (on a steep
//! cell a small horizontal error is a large vertical one; the registration's larger
//! error along the channel, where it is larger, by the slope along the channel:
//! [`Horizontal`]). Cells that held
//! several layers or a vertical face in either epoch (an overhang) are left out: a
//! floor DEM cannot tell change there, the 3-D change can. So are gap-filled cells;
//! a cell of too few points for its own σ takes its epoch's median σ.
//!
//! Volumes: erosion and deposition over the cells beyond their level of detection
//! in a coherent patch of change (at least a quarter of the compared cells of their
//! 5 × 5 window beyond theirs with the same sign, the spatial coherence of Wheaton
//! et al. 2010), and the ring of cells around such a patch whose change of its sign
//! passes one σ of their own (a deposit's thin edge: [`widen`]),
//! each with a 95 % uncertainty: `1.96 √Σ_blocks (a·Σ_block √(σ1² + σ2²))²`, the
//! cells' σ summed linearly within 5-m blocks (neighbouring cells share registration
//! and pose errors) and in quadrature between blocks, plus the residual offset left
//! after alignment (the RMS of 50-m-reach means of the difference on unchanged
//! cells) times the counted area, plus the false volume noise alone passes through
//! the threshold (`a·σe·φ(L/σe)` a compared cell, σe the difference's robust noise,
//! for each of erosion and deposition, and between the two thresholds over the
//! rings). The net's is the two combined in quadrature.

use crate::chainage::Locator;
use crate::dem::Dem;
use crate::geom::median;
use crate::raster::{Grid, neighbours};
use serde::Serialize;

/// Student's t for a 95 % level of detection.
pub const T_95: f64 = 1.96;
/// Size of the blocks within which cell errors are taken as correlated (m): about a
/// scan's footprint on the channel.
const BLOCK_M: f64 = 5.0;
/// Reach length over which the residual offset is averaged (m).
const REACH_M: f64 = 50.0;

/// The volume budget from the DoD.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Budget {
    pub erosion_m3: f64,
    pub erosion_uncertainty_m3: f64,
    pub deposition_m3: f64,
    pub deposition_uncertainty_m3: f64,
    pub net_m3: f64,
    pub net_uncertainty_m3: f64,
    /// Median level of detection over the compared cells (m).
    pub lod_m: f64,
    pub compared_cells: usize,
    pub erosion_cells: usize,
    pub deposition_cells: usize,
    /// Cells left out as under an overhang in either epoch.
    pub layered_cells: usize,
    /// Cells left out as gap-filled in either epoch.
    pub sparse_cells: usize,
    /// Robust noise of the difference over the compared cells (m), and the false volume
    /// it is expected to pass through the threshold into each of erosion and deposition.
    pub noise_m: f64,
    pub expected_false_m3: f64,
    /// The systematic residual offset (m).
    pub residual_offset_m: f64,
}

/// Reaches the budget is also split into along the chainage (m).
pub const ALONG_M: f64 = 10.0;

/// The budget of one reach of `ALONG_M` (cells placed by their chainage).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct ReachBudget {
    pub station_from_m: f64,
    pub station_to_m: f64,
    pub erosion_m3: f64,
    pub deposition_m3: f64,
}

/// The DoD and what it adds up to.
#[derive(Debug, Clone)]
pub struct Dod {
    /// to − from, nodata where not compared.
    pub grid: Grid,
    /// The per-cell level of detection, NaN where not compared.
    pub lod_m: Vec<f32>,
    pub budget: Budget,
    /// The budget reach by reach (every reach of the compared range, in order).
    pub along: Vec<ReachBudget>,
}

/// A cell's gradient (dz/dx, dz/dy), from central differences of its neighbours
/// (one-sided where a neighbour is nodata; 0 when both are).
fn slope_gradient(g: &Grid, i: usize) -> [f64; 2] {
    let (r, c) = ((i / g.width) as i64, (i % g.width) as i64);
    let at = |r: i64, c: i64| -> Option<f64> {
        if r < 0 || c < 0 || r >= g.height as i64 || c >= g.width as i64 {
            return None;
        }
        let v = g.data[r as usize * g.width + c as usize];
        (!g.is_nodata(v)).then_some(v as f64)
    };
    let z = g.data[i] as f64;
    let d = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) => (b - a) / (2.0 * g.cell_m),
        (Some(a), None) => (z - a) / g.cell_m,
        (None, Some(b)) => (b - z) / g.cell_m,
        (None, None) => 0.0,
    };
    let (gx, gy) = (d(at(r, c - 1), at(r, c + 1)), d(at(r + 1, c), at(r - 1, c)));
    [gx, gy]
}

/// The horizontal registration error at a station, as the level of detection takes
/// it: a horizontal error moves a slope's surface vertically by the slope's tangent
/// in the error's direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Horizontal {
    /// In any direction (1σ, m).
    pub any_m: f64,
    /// Along the channel (1σ, m): where larger than `any_m`, a slope along the
    /// channel takes it, and a slope across the channel (a bank, a wall's foot)
    /// does not.
    pub along_m: f64,
    /// The channel's horizontal direction there (unit).
    pub along: [f64; 2],
}

impl Horizontal {
    /// The vertical variance (m²) it gives a surface of gradient `g`.
    pub fn vertical_var(&self, g: [f64; 2]) -> f64 {
        let tan2 = g[0] * g[0] + g[1] * g[1];
        let ga = g[0] * self.along[0] + g[1] * self.along[1];
        self.any_m.powi(2) * tan2 + (self.along_m.powi(2) - self.any_m.powi(2)).max(0.0) * ga * ga
    }
}

/// The sign of the change each of `cells` (index, dz, level of detection, …) counts
/// as: that of a cell beyond its level of detection in a coherent patch of change,
/// where at least a quarter of the other compared cells of its
/// [`COHERENCE_WINDOW`]² window (and [`MIN_COHERENT`]) are beyond theirs with the
/// same sign; else 0. Counted among the compared cells, so a sparse DEM's gaps do
/// not hide a patch.
///
/// The spatial coherence of Wheaton et al. (2010), used as a filter: noise passes
/// a 95 % threshold in isolated cells (one in forty of each sign), while erosion and
/// deposition come in patches. On gullygen `paper` 1 (`unit_path` smoothed), the
/// cells with at most 5 such neighbours held 123 m³ of "erosion" where the true
/// erosion outside the deposits is none, and 121 m³ of "deposition".
fn coherent(cells: &[(usize, f64, f64, f64, f64)], width: usize, height: usize) -> Vec<i8> {
    // 2 where a cell is not compared
    let mut sign = vec![2i8; width * height];
    for &(k, dz, t, _, _) in cells {
        sign[k] = if dz > t {
            1
        } else if dz < -t {
            -1
        } else {
            0
        };
    }
    let h = (COHERENCE_WINDOW / 2) as i64;
    cells
        .iter()
        .map(|&(k, _, _, _, _)| {
            let sg = sign[k];
            if sg == 0 {
                return 0;
            }
            let (r, c) = ((k / width) as i64, (k % width) as i64);
            let (mut same, mut compared) = (0, 0);
            for dr in -h..=h {
                for dc in -h..=h {
                    let (rr, cc) = (r + dr, c + dc);
                    if (dr, dc) == (0, 0) || rr < 0 || cc < 0 || rr as usize >= height || cc as usize >= width {
                        continue;
                    }
                    let v = sign[rr as usize * width + cc as usize];
                    compared += usize::from(v != 2);
                    same += usize::from(v == sg);
                }
            }
            if same >= MIN_COHERENT && 4 * same >= compared { sg } else { 0 }
        })
        .collect()
}

/// Widens each coherent patch of change (`sign`, from [`coherent`]) by the ring of
/// cells around it, 8-connected, whose change has the patch's sign and passes
/// [`GROW_Z`] σ of their own (σ = level of detection / [`T_95`]): hysteresis, as an
/// edge detector keeps a weak edge beside a strong one. A deposit thins to nothing
/// at its edges, and the strict threshold alone drops every edge cell thinner than
/// the level of detection (on `synth` seed 1, 49 of the 1046 m³ of deposition lay
/// in compared cells within their level of detection). One ring only: noise passes
/// the lower threshold in one cell in six of each sign, and where it is correlated
/// from cell to cell (a reach's residual misregistration), a growth without bound
/// followed it away from the patch (gullygen `paper` 1: erosion 2.7 % → 10.9 % over
/// the truth).
///
/// Returns the widened signs, and for each sign (erosion, deposition) the false
/// volume noise is expected to add through the lower threshold over the ring's
/// cells examined (`a·σ·(φ(z_l) − φ(z))` a cell).
fn widen(
    cells: &[(usize, f64, f64, f64, f64)],
    sign: &[i8],
    width: usize,
    height: usize,
    area: f64,
) -> (Vec<i8>, [f64; 2]) {
    let mut at = vec![usize::MAX; width * height];
    for (i, c) in cells.iter().enumerate() {
        at[c.0] = i;
    }
    let mut false_m3 = [0.0; 2];
    let mut out = sign.to_vec();
    for (i, &(k, dz, t, _, _)) in cells.iter().enumerate() {
        if sign[i] != 0 {
            continue;
        }
        // the signs of the strict patches beside it (bit 0 erosion, bit 1 deposition)
        let mut beside = 0u8;
        for q in neighbours(k, width, height) {
            match at[q] {
                usize::MAX => {}
                j if sign[j] < 0 => beside |= 1,
                j if sign[j] > 0 => beside |= 2,
                _ => {}
            }
        }
        let sigma = t / T_95;
        for (side, sg) in [(0usize, -1i8), (1, 1)] {
            if beside & (1 << side) != 0 {
                false_m3[side] += area * sigma * (phi(GROW_Z) - phi(T_95));
                if dz * sg as f64 > sigma * GROW_Z {
                    out[i] = sg;
                }
            }
        }
    }
    (out, false_m3)
}

/// The standard normal density.
fn phi(x: f64) -> f64 {
    (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

/// The lower threshold the ring around a patch passes, in σ of a cell's level of
/// detection (68 % two-sided where the strict one is 95 %).
const GROW_Z: f64 = 1.0;

/// The coherence window's side (cells); a cell's change counts where a quarter of
/// the other compared cells in it, and at least [`MIN_COHERENT`], share its sign.
const COHERENCE_WINDOW: usize = 5;
const MIN_COHERENT: usize = 2;

/// Differences two DEMs of the same cell size on the part of their aligned grids
/// they share; cells outside the chainage range `[s0, s1]` of `path` are not compared.
///
/// `in_channel(s, z)` tells whether a cell at chainage `s` and elevation `z` belongs
/// to the channel whose budget is drawn (upper walls and rims, scanned sparsely and
/// at grazing angles, are left out).
pub fn difference(
    from: &Dem,
    to: &Dem,
    path: &Locator,
    range: [f64; 2],
    registration_h: &dyn Fn(f64) -> Horizontal,
    in_channel: &dyn Fn(f64, f64) -> bool,
) -> Dod {
    let (a, b) = (&from.z, &to.z);
    let cell = a.cell_m;
    assert!((b.cell_m - cell).abs() < 1e-9, "DEMs of one cell size");
    let x0 = a.x0.max(b.x0);
    let y0 = a.y0.min(b.y0);
    let x1 = (a.x0 + a.width as f64 * cell).min(b.x0 + b.width as f64 * cell);
    let y1 = (a.y0 - a.height as f64 * cell).max(b.y0 - b.height as f64 * cell);
    let width = ((x1 - x0) / cell).round().max(0.0) as usize;
    let height = ((y0 - y1) / cell).round().max(0.0) as usize;
    let mut grid = Grid::new(width, height, x0, y0, cell, crate::dem::NODATA);
    let mut lod = vec![f32::NAN; width * height];
    let index = |g: &Grid, x: f64, y: f64| {
        let c = ((x - g.x0) / cell).floor() as usize;
        let r = ((g.y0 - y) / cell).floor() as usize;
        (c < g.width && r < g.height).then_some(r * g.width + c)
    };
    let median_sigma = |d: &Dem| median(d.sigma_m.iter().filter(|v| v.is_finite()).map(|v| *v as f64).collect());
    let (ms_a, ms_b) = (median_sigma(from), median_sigma(to));
    let (mut layered, mut compared, mut sparse) = (0usize, 0usize, 0usize);
    let mut reach_sum: std::collections::BTreeMap<i64, (f64, usize)> = Default::default();
    let mut cells: Vec<(usize, f64, f64, f64, f64)> = Vec::new(); // (index, dz, lod, σ² sum, chainage)
    for r in 0..height {
        for c in 0..width {
            let (x, y) = grid.centre(c, r);
            let (Some(ia), Some(ib)) = (index(a, x, y), index(b, x, y)) else { continue };
            let (za, zb) = (a.data[ia], b.data[ib]);
            if a.is_nodata(za) || b.is_nodata(zb) {
                continue;
            }
            let (s, _) = path.locate(x, y);
            if s < range[0] || s > range[1] || !in_channel(s, za as f64) {
                continue;
            }
            if from.layered[ia] || to.layered[ib] {
                layered += 1;
                continue;
            }
            // gap-filled cells are not measurements: not compared; a cell of too few
            // points for its own σ takes the epoch's median σ
            if from.count[ia] == 0 || to.count[ib] == 0 {
                sparse += 1;
                continue;
            }
            let sig = |v: f32, m: f64| if v.is_finite() { v as f64 } else { m };
            // a horizontal registration error moves a slope's surface vertically by its tangent
            let s2 = sig(from.sigma_m[ia], ms_a).powi(2)
                + sig(to.sigma_m[ib], ms_b).powi(2)
                + 2.0 * registration_h(s).vertical_var(slope_gradient(a, ia));
            let t = T_95 * s2.sqrt();
            let dz = zb as f64 - za as f64;
            let k = r * width + c;
            grid.data[k] = dz as f32;
            lod[k] = t as f32;
            compared += 1;
            cells.push((k, dz, t, s2, s));
        }
    }
    // the difference's own noise, 1.4826 × MAD over the compared cells (most of which
    // did not change): a cell's σ from its own points misses what is common to a
    // whole epoch's map (which unit a point joined, the scan's pose), so no cell's
    // level of detection is below what the repeat noise itself passes
    let med = median(cells.iter().map(|c| c.1).collect());
    let sigma_e = 1.4826 * median(cells.iter().map(|c| (c.1 - med).abs()).collect());
    if sigma_e.is_finite() {
        for c in cells.iter_mut() {
            if c.3 < sigma_e * sigma_e {
                c.3 = sigma_e * sigma_e;
                c.2 = T_95 * sigma_e;
                lod[c.0] = c.2 as f32;
            }
        }
    }
    for &(_, dz, t, _, s) in &cells {
        if dz.abs() <= t {
            let e = reach_sum.entry((s / REACH_M).floor() as i64).or_default();
            e.0 += dz;
            e.1 += 1;
        }
    }
    let means: Vec<f64> = reach_sum.values().filter(|v| v.1 >= 50).map(|v| v.0 / v.1 as f64).collect();
    let offset =
        if means.is_empty() { 0.0 } else { (means.iter().map(|m| m * m).sum::<f64>() / means.len() as f64).sqrt() };
    let area = cell * cell;
    // σ summed linearly within blocks of BLOCK_M (neighbouring cells share registration
    // and scan-pose errors, which do not average out over a deposit) and in quadrature
    // between blocks; reported at 95 %
    let block = ((BLOCK_M / cell).round() as usize).max(1);
    let (mut ero, mut dep, mut ne, mut nd) = (0.0, 0.0, 0usize, 0usize);
    let mut blocks: std::collections::BTreeMap<(usize, usize), [f64; 2]> = Default::default();
    let first = (range[0] / ALONG_M).floor() as i64;
    let reaches = ((range[1] / ALONG_M).ceil() as i64 - first).max(1) as usize;
    let mut along: Vec<ReachBudget> = (0..reaches)
        .map(|i| {
            let s0 = (first + i as i64) as f64 * ALONG_M;
            ReachBudget { station_from_m: s0, station_to_m: s0 + ALONG_M, erosion_m3: 0.0, deposition_m3: 0.0 }
        })
        .collect();
    let (coherent, grown_false) = widen(&cells, &coherent(&cells, width, height), width, height, area);
    for (&(k, dz, _, s2, s), &sg) in cells.iter().zip(&coherent) {
        let reach = &mut along[((s / ALONG_M).floor() as i64 - first).clamp(0, reaches as i64 - 1) as usize];
        let side = match sg {
            1 => {
                reach.deposition_m3 += dz * area;
                dep += dz * area;
                nd += 1;
                1
            }
            -1 => {
                reach.erosion_m3 += -dz * area;
                ero += -dz * area;
                ne += 1;
                0
            }
            _ => continue,
        };
        blocks.entry(((k / width) / block, (k % width) / block)).or_default()[side] += s2.sqrt() * area;
    }
    let quad = |side: usize| blocks.values().map(|b| b[side] * b[side]).sum::<f64>().sqrt();
    let (qe, qd) = (quad(0), quad(1));
    // noise alone passes a threshold L in its tails: with the difference's own noise
    // σe (1.4826 × MAD over the compared cells, most of which did not change), each
    // compared cell adds E[X·1(X > L)] = σe φ(L/σe) of false volume to erosion and
    // to deposition
    let false_volume: f64 =
        if sigma_e > 0.0 { cells.iter().map(|c| area * sigma_e * phi(c.2 / sigma_e)).sum() } else { 0.0 };
    let (ue, ud) = (
        T_95 * qe + offset * area * ne as f64 + false_volume + grown_false[0],
        T_95 * qd + offset * area * nd as f64 + false_volume + grown_false[1],
    );
    let un = (ue * ue + ud * ud).sqrt();
    let budget = Budget {
        erosion_m3: ero,
        erosion_uncertainty_m3: ue,
        deposition_m3: dep,
        deposition_uncertainty_m3: ud,
        net_m3: dep - ero,
        net_uncertainty_m3: un,
        lod_m: median(cells.iter().map(|c| c.2).collect()),
        compared_cells: compared,
        erosion_cells: ne,
        deposition_cells: nd,
        layered_cells: layered,
        sparse_cells: sparse,
        residual_offset_m: offset,
        noise_m: sigma_e,
        expected_false_m3: false_volume,
    };
    Dod { grid, lod_m: lod, budget, along }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_patch_keeps_the_thin_ring_around_it_and_no_more() {
        // a 9 × 9 grid of compared cells, level of detection 0.25 m (σ 0.128 m)
        let (w, h, t) = (9usize, 9usize, 0.25);
        let mut dz = vec![0.0; w * h];
        for r in 3..6 {
            for c in 3..6 {
                dz[r * w + c] = 0.6; // the patch
            }
        }
        dz[2 * w + 4] = 0.15; // ring: thin, beyond 1σ: kept
        dz[4 * w + 2] = 0.10; // ring: within 1σ: left
        dz[6 * w + 6] = -0.2; // ring, the other sign: left
        dz[4 * w + 1] = 0.2; // beyond the ring: left
        dz[8 * w + 8] = 0.2; // alone: left
        let cells: Vec<_> = dz.iter().enumerate().map(|(k, &d)| (k, d, t, (t / T_95).powi(2), 0.0)).collect();
        let strict = coherent(&cells, w, h);
        assert_eq!(strict.iter().filter(|&&v| v == 1).count(), 9);
        let (wide, false_m3) = widen(&cells, &strict, w, h, 0.25);
        let kept: Vec<usize> = (0..w * h).filter(|&k| wide[k] != 0).filter(|&k| strict[k] == 0).collect();
        assert_eq!(kept, vec![2 * w + 4]);
        assert_eq!(wide[2 * w + 4], 1);
        // the ring's 16 cells examined for deposition, none for erosion
        let per_cell = 0.25 * (t / T_95) * (0.2420 - 0.0584);
        assert!((false_m3[1] - 16.0 * per_cell).abs() < 1e-3 * per_cell * 16.0, "{false_m3:?}");
        assert_eq!(false_m3[0], 0.0);
    }

    #[test]
    fn an_error_along_the_channel_reaches_slopes_along_it_only() {
        let h = Horizontal { any_m: 0.03, along_m: 0.12, along: [0.6, 0.8] };
        // a bank sloping at 1 in 1 across the channel, a bed falling 0.1 in 1 along it
        let (across, down) = ([0.8, -0.6], [0.06, 0.08]);
        assert!((h.vertical_var(across) - 0.03f64.powi(2)).abs() < 1e-12);
        assert!((h.vertical_var(down) - 0.12f64.powi(2) * 0.01).abs() < 1e-12);
        // smaller than the error in any direction, it adds nothing
        let tight = Horizontal { along_m: 0.01, ..h };
        assert_eq!(tight.vertical_var([0.3, -0.4]), 0.03f64.powi(2) * 0.25);
    }
}
