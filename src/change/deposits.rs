//! Deposit bodies: material above the channel's bed and wall baseline, found in each
//! epoch's DEM, then matched across epochs.
//!
//! Every DEM cell is placed by chainage `s` and signed offset `n` along the
//! reference path. In each metre of chainage the **bed** is a line across,
//! `z = a + c·n`: its level fitted to the lowest cells and refitted after peeling
//! off those more than 0.25 m above it (so deposits, boulders and wall feet do not
//! lift it; smoothed by a running median), its cross fall `c` from the geometry
//! (where the walk crosses the channel obliquely, the bed's own fall), and each **wall** is the line `|n| = toe + b·h` fitted to
//! the wall 7–14 m above the bed (above the talus that leans on it: per half metre of
//! height the outermost cell, so a deposit standing in front is not taken for the
//! wall) over ±3 m of chainage, taken down to the bed. The baseline is the bed between the toes and
//! the wall line beyond. Bodies grow from seed cells thicker than `min_thickness_m`
//! measured normal to the baseline (on a steep wall a vertical thickness is mostly
//! the wall line's own error) into the connected cells above the baseline; those
//! of at least `min_volume_m3` are deposits, with their volume (vertical thickness
//! times cell area), thickness-weighted centroid (z at mid-thickness) and station.
//!
//! A bed that rises as a whole (aggradation) lifts the baseline with it: that is
//! volume change (the DoD's) but not a body. Deposits are matched one to one,
//! nearest centroids first, when their footprints touch or their centroids lie
//! within `match_m`; a deposit that slid or collapsed with little change of volume
//! reads as migration.

use crate::chainage::Locator;
use crate::io::raster::Grid;
use serde::Serialize;

/// Wall band fitted for the baseline (m above the bed): above the talus.
const WALL_BAND_M: (f64, f64) = (7.0, 14.0);
/// A wall line is fitted on the cells of ± this many metres of chainage.
const WALL_WINDOW_M: usize = 3;
/// Cells grown onto a body from its seeds down to this thickness normal to the
/// baseline (m).
const GROW_THICKNESS_M: f64 = 0.1;
/// Cells within this height of the lowest in a metre of chainage are bed candidates.
const BED_BAND_M: f64 = 2.5;
/// Half the chord (m of chainage) over which the channel's drift against the path and
/// the bed's fall are taken for the cross fall.
const TILT_CHORD_M: usize = 5;
/// Bed candidates more than this above the bed line are peeled off and the line refitted.
const BED_PEEL_M: f64 = 0.25;
/// Running-median half-widths along the channel (m): the bed keeps a 5-m ramp.
const BED_SMOOTH_M: usize = 3;
/// Deposits are sought below the fitted wall band: there the baseline is the wall
/// itself.
const MAX_HEIGHT_M: f64 = WALL_BAND_M.0;

/// Deposit-finding parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepositParams {
    pub min_thickness_m: f64,
    pub min_volume_m3: f64,
    pub match_m: f64,
}

/// One deposit body in one epoch.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Body {
    pub station_m: f64,
    pub volume_m3: f64,
    pub centroid: [f64; 3],
    pub area_m2: f64,
    pub max_thickness_m: f64,
    /// Cell indices of the DEM it was found in.
    #[serde(skip)]
    pub cells: Vec<usize>,
}

/// A deposit across the two epochs (contract keys).
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Deposit {
    pub station_m: f64,
    pub volume_from_m3: f64,
    pub volume_to_m3: f64,
    pub volume_change_m3: f64,
    pub centroid_from: Option<[f64; 3]>,
    pub centroid_to: Option<[f64; 3]>,
    pub migration_m: Option<f64>,
    /// Footprints (m²).
    pub area_from_m2: f64,
    pub area_to_m2: f64,
}

/// Running median of `v` (NaN = missing) over ± `h` entries.
fn running_median(v: &[f64], h: usize) -> Vec<f64> {
    (0..v.len())
        .map(|i| {
            let mut w: Vec<f64> =
                v[i.saturating_sub(h)..(i + h + 1).min(v.len())].iter().copied().filter(|x| x.is_finite()).collect();
            if w.is_empty() {
                return f64::NAN;
            }
            w.sort_by(f64::total_cmp);
            w[w.len() / 2]
        })
        .collect()
}

/// Fills NaN entries from the nearest finite one.
fn fill_nearest(v: &mut [f64]) {
    let known: Vec<usize> = (0..v.len()).filter(|&i| v[i].is_finite()).collect();
    if known.is_empty() {
        return;
    }
    for i in 0..v.len() {
        if !v[i].is_finite() {
            let k = known.partition_point(|&k| k < i);
            let pick = match (known.get(k.wrapping_sub(1)), known.get(k)) {
                (Some(&a), Some(&b)) => {
                    if i - a <= b - i {
                        a
                    } else {
                        b
                    }
                }
                (Some(&a), None) => a,
                (None, Some(&b)) => b,
                (None, None) => unreachable!(),
            };
            v[i] = v[pick];
        }
    }
}

/// Least-squares `y = a + b x` of `(x, y)` pairs: `(a, b, rms)`; `None` below 8 pairs.
fn line_fit(pts: &[(f64, f64)]) -> Option<(f64, f64, f64)> {
    if pts.len() < 8 {
        return None;
    }
    let k = pts.len() as f64;
    let (mx, my) = (pts.iter().map(|p| p.0).sum::<f64>() / k, pts.iter().map(|p| p.1).sum::<f64>() / k);
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx <= 1e-9 {
        return None;
    }
    let b = sxy / sxx;
    let a = my - b * mx;
    let rms = (pts.iter().map(|p| (p.1 - a - b * p.0).powi(2)).sum::<f64>() / k).sqrt();
    Some((a, b, rms))
}

/// The channel's baseline along the path: per metre of chainage the bed and, per
/// side, the wall toe offset and its spread `dn/dh`.
#[derive(Debug, Clone)]
pub struct Baseline {
    /// The bed under the path (n = 0), and its cross slope (dz/dn): a section plane
    /// across a bend cuts the bed's own fall obliquely.
    pub bed: Vec<f64>,
    pub tilt: Vec<f64>,
    /// Index 0: left (n > 0), 1: right.
    pub toe: [Vec<f64>; 2],
    pub slope: [Vec<f64>; 2],
}

impl Baseline {
    /// The bed's elevation at chainage `s` under the path.
    pub fn bed_at(&self, s: f64) -> f64 {
        self.bed[(s.max(0.0) as usize).min(self.bed.len() - 1)]
    }

    /// The bed's elevation at chainage `s`, offset `n`.
    pub fn bed_at_n(&self, s: f64, n: f64) -> f64 {
        let i = (s.max(0.0) as usize).min(self.bed.len() - 1);
        self.bed[i] + self.tilt[i] * n
    }

    /// The baseline elevation at chainage `s`, offset `n`, and the cosine of its
    /// slope there (1 on the bed, small on a steep wall).
    pub fn at(&self, s: f64, n: f64) -> (f64, f64) {
        let i = (s.max(0.0) as usize).min(self.bed.len() - 1);
        let side = if n >= 0.0 { 0 } else { 1 };
        let (toe, b) = (self.toe[side][i], self.slope[side][i]);
        if n.abs() <= toe || b.is_nan() || b <= 0.0 {
            (self.bed[i] + self.tilt[i] * n, 1.0)
        } else {
            let foot = self.bed[i] + self.tilt[i] * toe * n.signum();
            (foot + (n.abs() - toe) / b, b / (1.0 + b * b).sqrt())
        }
    }
}

/// Cells of a DEM with their place along the path: (index, s, n, z).
fn placed_cells(dem: &Grid, path: &Locator) -> Vec<(usize, f64, f64, f64)> {
    use rayon::prelude::*;
    (0..dem.data.len())
        .into_par_iter()
        .filter(|&i| !dem.is_nodata(dem.data[i]))
        .map(|i| {
            let (r, c) = (i / dem.width, i % dem.width);
            let (x, y) = dem.centre(c, r);
            let (s, n) = path.locate(x, y);
            (i, s, n, dem.data[i] as f64)
        })
        .collect()
}

/// The bed per metre of chainage under a given cross fall: the level `a` of
/// `z = a + tilt·n` through the lowest cells, refitted after peeling the cells more
/// than BED_PEEL_M above it (deposits, boulders, the walls' feet); smoothed.
fn fit_bed(by_bin: &[Vec<(f64, f64)>], tilt: &[f64]) -> Vec<f64> {
    let mut bed = vec![f64::NAN; by_bin.len()];
    for (i, b) in by_bin.iter().enumerate() {
        if b.len() < 10 {
            continue;
        }
        let level = |c: &(f64, f64)| c.1 - tilt[i] * c.0;
        let zmin = b.iter().map(level).fold(f64::INFINITY, f64::min);
        let mut low: Vec<f64> = b.iter().map(level).filter(|z| *z <= zmin + BED_BAND_M).collect();
        for _ in 0..8 {
            let a = low.iter().sum::<f64>() / low.len() as f64;
            bed[i] = a;
            let before = low.len();
            low.retain(|z| z - a <= BED_PEEL_M);
            if low.len() == before || low.is_empty() {
                break;
            }
        }
    }
    let mut bed = running_median(&bed, BED_SMOOTH_M);
    fill_nearest(&mut bed);
    bed
}

/// The wall lines per metre of chainage and side over a given bed: `(toe, slope)`.
fn fit_walls(by_bin: &[Vec<(f64, f64)>], bed: &[f64], tilt: &[f64]) -> ([Vec<f64>; 2], [Vec<f64>; 2]) {
    let bins = by_bin.len();
    let mut toe = [vec![f64::NAN; bins], vec![f64::NAN; bins]];
    let mut slope = [vec![f64::NAN; bins], vec![f64::NAN; bins]];
    // per bin and side, the wall cells in the band as (height above the bed, |n|)
    let band: Vec<[Vec<(f64, f64)>; 2]> = by_bin
        .iter()
        .enumerate()
        .map(|(i, b)| {
            // the wall is the outermost surface at each height: per half-metre of height
            // the farthest cell (a deposit standing in front of the wall is nearer)
            let slices = ((WALL_BAND_M.1 - WALL_BAND_M.0) / 0.5).ceil() as usize;
            let mut far = [vec![None::<(f64, f64)>; slices], vec![None; slices]];
            if bed[i].is_finite() {
                for &(n, z) in b {
                    let h = z - (bed[i] + tilt[i] * n);
                    if (WALL_BAND_M.0..WALL_BAND_M.1).contains(&h) {
                        let k = (((h - WALL_BAND_M.0) / 0.5) as usize).min(slices - 1);
                        let side = if n >= 0.0 { 0 } else { 1 };
                        if far[side][k].is_none_or(|f: (f64, f64)| n.abs() > f.1) {
                            far[side][k] = Some((h, n.abs()));
                        }
                    }
                }
            }
            far.map(|v| v.into_iter().flatten().collect::<Vec<_>>())
        })
        .collect();
    for i in 0..bins {
        for side in 0..2 {
            let mut pts: Vec<(f64, f64)> = band[i.saturating_sub(WALL_WINDOW_M)..(i + WALL_WINDOW_M + 1).min(bins)]
                .iter()
                .flat_map(|b| b[side].iter().copied())
                .collect();
            // a line |n| = toe + b·h, refitted once without its outliers
            for pass in 0..2 {
                let Some((t, b, rms)) = line_fit(&pts) else { break };
                (toe[side][i], slope[side][i]) = (t, b);
                if pass == 0 {
                    pts.retain(|p| (p.1 - t - b * p.0).abs() <= (3.0 * rms).max(0.05));
                }
            }
        }
    }
    for side in 0..2 {
        fill_nearest(&mut toe[side]);
        fill_nearest(&mut slope[side]);
    }
    (toe, slope)
}

/// Fits the baseline of one epoch's DEM along `length_m` of the path.
///
/// The bed's cross fall is geometric, not fitted to the bed (a deposit covering one
/// side would tilt a fitted line): where the channel runs at an angle φ to the path
/// (its centre between the wall toes drifting by `tan φ` a metre), a section across
/// the path cuts the bed's fall `g` obliquely, `z = bed + g·tan φ·n`.
pub fn baseline(cells: &[(usize, f64, f64, f64)], length_m: f64) -> Baseline {
    let bins = length_m.ceil() as usize + 1;
    let mut by_bin: Vec<Vec<(f64, f64)>> = vec![Vec::new(); bins];
    for &(_, s, n, z) in cells {
        if s >= 0.0 && s <= length_m {
            by_bin[(s as usize).min(bins - 1)].push((n, z));
        }
    }
    let mut tilt = vec![0.0; bins];
    let mut bed = fit_bed(&by_bin, &tilt);
    let (toe, _) = fit_walls(&by_bin, &bed, &tilt);
    let h = TILT_CHORD_M;
    for (i, t) in tilt.iter_mut().enumerate() {
        let (lo, hi) = (i.saturating_sub(h), (i + h).min(bins - 1));
        if hi > lo {
            let centre = |k: usize| (toe[0][k] - toe[1][k]) / 2.0;
            let drift = (centre(hi) - centre(lo)) / (hi - lo) as f64;
            let fall = (bed[hi] - bed[lo]) / (hi - lo) as f64;
            *t = if (drift * fall).is_finite() { drift * fall } else { 0.0 };
        }
    }
    bed = fit_bed(&by_bin, &tilt);
    let (toe, slope) = fit_walls(&by_bin, &bed, &tilt);
    Baseline { bed, tilt, toe, slope }
}

/// Deposit bodies of one epoch's DEM (cells placed along the reference `path`).
/// Also returns the thickness above the baseline, cell for cell (nodata where none),
/// and the baseline.
pub fn bodies(dem: &Grid, path: &Locator, length_m: f64, p: &DepositParams) -> (Vec<Body>, Grid, Baseline) {
    let cells = placed_cells(dem, path);
    let base = baseline(&cells, length_m);
    // vertical thickness above the baseline, and seeds: cells thicker than the threshold
    // normal to the baseline (a vertical thickness on a steep wall is mostly the wall's
    // own position error)
    let mut thick = vec![0f64; dem.data.len()];
    let mut seed = vec![false; dem.data.len()];
    for &(i, s, n, z) in &cells {
        if s < 0.0 || s > length_m {
            continue;
        }
        let (b, cos) = base.at(s, n);
        let t = z - b;
        let bed = base.bed_at_n(s, n);
        if t * cos > GROW_THICKNESS_M && b - bed <= MAX_HEIGHT_M {
            thick[i] = t;
            seed[i] = t * cos > p.min_thickness_m;
        }
    }
    let (w, h) = (dem.width, dem.height);
    let mut label = vec![usize::MAX; thick.len()];
    let mut out = Vec::new();
    let area = dem.cell_m * dem.cell_m;
    for start in 0..thick.len() {
        if !seed[start] || label[start] != usize::MAX {
            continue;
        }
        let id = out.len();
        let mut stack = vec![start];
        label[start] = id;
        let mut members = Vec::new();
        while let Some(k) = stack.pop() {
            members.push(k);
            let (r, c) = ((k / w) as i64, (k % w) as i64);
            for dr in -1..=1 {
                for dc in -1..=1 {
                    let (rr, cc) = (r + dr, c + dc);
                    if rr < 0 || cc < 0 || rr >= h as i64 || cc >= w as i64 {
                        continue;
                    }
                    let q = rr as usize * w + cc as usize;
                    if thick[q] > 0.0 && label[q] == usize::MAX {
                        label[q] = id;
                        stack.push(q);
                    }
                }
            }
        }
        members.sort_unstable();
        let (mut v, mut m) = (0.0, [0.0; 3]);
        let mut tmax: f64 = 0.0;
        for &k in &members {
            let t = thick[k];
            let (r, c) = (k / w, k % w);
            let (x, y) = dem.centre(c, r);
            let z = dem.data[k] as f64 - t / 2.0;
            v += t * area;
            m = [m[0] + x * t * area, m[1] + y * t * area, m[2] + z * t * area];
            tmax = tmax.max(t);
        }
        let centroid = [m[0] / v, m[1] / v, m[2] / v];
        out.push(Body {
            station_m: path.locate(centroid[0], centroid[1]).0,
            volume_m3: v,
            centroid,
            area_m2: members.len() as f64 * area,
            max_thickness_m: tmax,
            cells: members,
        });
    }
    out.retain(|b| b.volume_m3 >= p.min_volume_m3);
    let mut grid = Grid { data: vec![dem.nodata; dem.data.len()], ..dem.clone() };
    for b in &out {
        for &k in &b.cells {
            grid.data[k] = thick[k] as f32;
        }
    }
    (out, grid, base)
}

/// Matches bodies across epochs (both found on DEMs of one aligned grid, `from_grid`
/// and `to_grid` giving each its cells' world positions) into deposits.
pub fn match_bodies(from: &[Body], to: &[Body], from_grid: &Grid, to_grid: &Grid, p: &DepositParams) -> Vec<Deposit> {
    let world = |g: &Grid, k: usize| {
        let (r, c) = (k / g.width, k % g.width);
        (((g.x0 / g.cell_m).round() as i64 + c as i64), ((g.y0 / g.cell_m).round() as i64 - r as i64))
    };
    let footprint = |g: &Grid, b: &Body| -> std::collections::BTreeSet<(i64, i64)> {
        b.cells.iter().map(|&k| world(g, k)).collect()
    };
    let fa: Vec<_> = from.iter().map(|b| footprint(from_grid, b)).collect();
    let fb: Vec<_> = to.iter().map(|b| footprint(to_grid, b)).collect();
    let mut cand: Vec<(f64, usize, usize)> = Vec::new();
    for (i, a) in from.iter().enumerate() {
        for (j, b) in to.iter().enumerate() {
            let d = (a.centroid[0] - b.centroid[0]).hypot(a.centroid[1] - b.centroid[1]);
            let touch =
                fa[i].iter().any(|c| (-1..=1).any(|dx| (-1..=1).any(|dy| fb[j].contains(&(c.0 + dx, c.1 + dy)))));
            if touch || d <= p.match_m {
                cand.push((d, i, j));
            }
        }
    }
    cand.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
    let (mut used_a, mut used_b) = (vec![false; from.len()], vec![false; to.len()]);
    let mut out = Vec::new();
    for (d, i, j) in cand {
        if used_a[i] || used_b[j] {
            continue;
        }
        used_a[i] = true;
        used_b[j] = true;
        let (a, b) = (&from[i], &to[j]);
        out.push(Deposit {
            station_m: a.station_m,
            volume_from_m3: a.volume_m3,
            volume_to_m3: b.volume_m3,
            volume_change_m3: b.volume_m3 - a.volume_m3,
            centroid_from: Some(a.centroid),
            centroid_to: Some(b.centroid),
            migration_m: Some(d),
            area_from_m2: a.area_m2,
            area_to_m2: b.area_m2,
        });
    }
    for (_, a) in from.iter().enumerate().filter(|(i, _)| !used_a[*i]) {
        out.push(Deposit {
            station_m: a.station_m,
            volume_from_m3: a.volume_m3,
            volume_to_m3: 0.0,
            volume_change_m3: -a.volume_m3,
            centroid_from: Some(a.centroid),
            centroid_to: None,
            migration_m: None,
            area_from_m2: a.area_m2,
            area_to_m2: 0.0,
        });
    }
    for (_, b) in to.iter().enumerate().filter(|(j, _)| !used_b[*j]) {
        out.push(Deposit {
            station_m: b.station_m,
            volume_from_m3: 0.0,
            volume_to_m3: b.volume_m3,
            volume_change_m3: b.volume_m3,
            centroid_from: None,
            centroid_to: Some(b.centroid),
            migration_m: None,
            area_from_m2: 0.0,
            area_to_m2: b.area_m2,
        });
    }
    out.sort_by(|a, b| a.station_m.total_cmp(&b.station_m));
    out
}
