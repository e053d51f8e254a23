//! Deposit bodies: material above the channel's bed and wall baseline, found in each
//! epoch's DEM, then matched across epochs.
//!
//! Every DEM cell is placed by chainage `s` and signed offset `n` along the
//! reference path. In each metre of chainage the **bed** is a line across,
//! `z = a + c·n`: its level the densest level of the lowest cells (a mean shift from
//! their tenth percentile, so deposits, boulders and wall feet above and stray low
//! cells below do not move it; smoothed by a running median), its cross fall `c`
//! from the geometry (where the walk crosses the channel obliquely, the bed's own
//! fall) refitted on the bed cells near it, and between the wall toes the bed's
//! dish across (a thalweg below its edges, a parabola fitted on the bed's middle
//! over ±10 m: `Cross`). Each **wall** is the line
//! `|n| = toe + b·h` fitted to the wall 7–14 m above the bed over ±3 m of chainage
//! (per half metre of height the outermost cell, Theil–Sen, then the cells in front
//! of it, talus reaching into the band, peeled off; in a metre where a cell of the
//! band's lower half stands in front of the upper half's line, that cell and those
//! below it are a deposit's and left out); below the band each wall follows its
//! foot as measured in each epoch (`foot`: a U foot, a bed edge rising to the wall,
//! an undercut's floor are not the line taken down to the bed). The wall lines are
//! fitted on both epochs' cells together, each epoch keeping its own bed
//! (`baselines`): the later one is the reference's moved by its bed cells' change
//! between the DEMs, cell for cell (`later_bed`). The baseline is the higher of the
//! bed and the wall.
//! Bodies grow from seed cells thicker than `min_thickness_m`
//! measured normal to the baseline (on a steep wall a vertical thickness is mostly
//! the wall line's own error) into the connected cells above the baseline; those
//! of at least `min_volume_m3` are deposits, with their volume (vertical thickness
//! times cell area), thickness-weighted centroid (z at mid-thickness) and station.
//!
//! A bed that rises as a whole (aggradation) lifts the baseline with it: that is
//! volume change (the DoD's) but not a body. Deposits are matched one to one, when
//! their footprints touch (and neither has more than [`TOUCH_FOLD_MAX`] times the
//! other's volume) or their centroids lie within `match_m`: the pair whose
//! centroids lie nearest first, each factor e between their volumes counting as
//! [`VOLUME_FOLD_M`] more (material that moves keeps most of its volume: a
//! collapse's 700 m³ 9 m on is it, not a 30 m³ fragment 8 m on); a deposit that
//! slid or collapsed with little change of volume reads as migration.

use crate::chainage::Locator;
use crate::raster::{Grid, neighbours};
use serde::Serialize;

/// Wall band fitted for the baseline (m above the bed): above the talus.
const WALL_BAND_M: (f64, f64) = (7.0, 14.0);
/// A wall line is fitted on the cells of ± this many metres of chainage.
const WALL_WINDOW_M: usize = 3;
/// Bodies down to this fraction of the least deposit volume are matched across epochs.
const MATCH_FLOOR: f64 = 0.5;
/// In matching, a factor e between two bodies' volumes counts as this much more
/// distance between their centroids (m).
const VOLUME_FOLD_M: f64 = 3.0;
/// Bodies whose footprints touch but whose centroids lie farther apart than
/// `match_m` are matched only when neither has more than this many times the
/// other's volume.
const TOUCH_FOLD_MAX: f64 = 4.0;
/// Wall cells more than this inside the wall line (m) are peeled off and the line refitted.
const WALL_PEEL_M: f64 = 0.5;
/// A wall line flatter than this spread (dn/dh; 1.2 is 40°) or with its toe nearer
/// the path than this (m) is not a wall.
const WALL_MAX_SPREAD: f64 = 1.2;
const WALL_MIN_TOE_M: f64 = 0.5;
/// A wall's least spread `dn/dh` where heights are read off it (a vertical one's).
const MIN_SPREAD: f64 = 1e-3;
/// Most refits of a wall line.
const WALL_PASSES: usize = 6;
/// Fewest cells in the upper half of the wall band for a line of its own.
const WALL_UPPER_CELLS: usize = 8;
/// Cells grown onto a body from its seeds down to this thickness normal to the
/// baseline (m).
const GROW_THICKNESS_M: f64 = 0.1;
/// A cell thinner than the seeds' is grown onto a body only this far (m, through
/// such cells) from its nearest seed cell: a deposit's thin margin lies round its
/// thick part, while a strip of cells just over [`GROW_THICKNESS_M`] that runs on
/// across the bed or along a wall's foot (the DEM's noise, a boulder's apron) would
/// join bodies metres apart in one epoch and not in the other.
const GROW_REACH_M: f64 = 2.0;
/// Cells within this height of the lowest in a metre of chainage are bed candidates.
const BED_BAND_M: f64 = 2.5;
/// Half the chord (m of chainage) over which the channel's drift against the path and
/// the bed's fall are taken for the cross fall.
const TILT_CHORD_M: usize = 5;
/// The bed's cross fall is fitted over ± this many metres of chainage, and may
/// differ from the geometric one by at most MAX_TILT_ERROR (dz/dn).
const TILT_FIT_M: usize = 2;
const MAX_TILT_ERROR: f64 = 0.1;
/// The bed's dish is fitted over ± this many metres of chainage, and is at most this
/// deep (m, from the bed's lowest to its edges).
const CURV_FIT_M: usize = 10;
const MAX_DISH_M: f64 = 1.0;
/// The dish is fitted on the middle of the bed, this fraction of its width.
const DISH_INNER: f64 = 0.75;
/// Bed candidates more than this above the bed line are peeled off and the line refitted.
const BED_PEEL_M: f64 = 0.25;
/// Running-median half-widths along the channel (m): the bed keeps a 5-m ramp.
const BED_SMOOTH_M: usize = 3;
/// Deposits are sought below the fitted wall band: there the baseline is the wall
/// itself.
const MAX_HEIGHT_M: f64 = WALL_BAND_M.0;

mod foot;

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
    /// What the baseline's own error makes of its volume (m³): over each cell, the
    /// tolerance the baseline is fitted to ([`BASELINE_TOLERANCE_M`]) and the spread
    /// of the bare ground about it in its reach (`baseline_sigma`), in quadrature,
    /// taken vertically, summed as one error (a baseline off is off under the whole
    /// body); and, added, the part of it a wall's foot could be where the foot
    /// departs inwards gradually along the chainage, as a foot changing shape does
    /// and a deposit's end does not (`foot::envelope`).
    pub baseline_uncertainty_m3: f64,
    /// More than [`POOR_BASELINE_SHARE`] of its volume lies in cells whose surface
    /// falls more steeply than loose material stands ([`LOOSE_MAX_SLOPE`]): rock the
    /// walls' lines have missed (a cliff, an overhang's lip), not a deposit.
    #[serde(skip)]
    pub on_rock: bool,
    /// Each cell's `[x, y, chainage, thickness, baseline uncertainty]` (m): what
    /// the migration's uncertainty is worked out from ([`migration_uncertainty`]).
    #[serde(skip)]
    pub placed: Vec<[f64; 5]>,
    /// Cell indices of the DEM it was found in.
    #[serde(skip)]
    pub cells: Vec<usize>,
}

/// A deposit across the two epochs (contract keys).
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Deposit {
    /// Chainage (m): its bodies' stations weighted by their volumes.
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
    /// The deposit lies where the registration check failed: its volumes and
    /// migration may be misregistration, not change.
    #[serde(default)]
    pub unreliable: bool,
    /// Each epoch's volume's uncertainty from the baseline (`Body`), 0 where absent.
    #[serde(default)]
    pub baseline_uncertainty_from_m3: f64,
    #[serde(default)]
    pub baseline_uncertainty_to_m3: f64,
    /// In an epoch where it exists, the baseline's uncertainty is more than
    /// [`POOR_BASELINE_SHARE`] of its volume: as likely the baseline's misfit as a
    /// deposit.
    #[serde(default)]
    pub baseline_poor: bool,
    /// The migration's uncertainty (m, about one sigma): what the baseline's error
    /// makes of it ([`migration_uncertainty`]), each body's outline known to a DEM
    /// cell, and the registration's horizontal error at the deposit, in quadrature;
    /// null where the deposit is absent in one epoch, and where the baseline's error
    /// could take a whole body away (no migration can be told there).
    #[serde(default)]
    pub migration_uncertainty_m: Option<f64>,
}

/// Normal to itself, the baseline is fitted to within this (m): the bed's peel
/// (`BED_PEEL_M`) and the foot envelope's trim (`foot`'s tolerance) leave material
/// thinner than this indistinguishable from the bed or the wall.
pub const BASELINE_TOLERANCE_M: f64 = BED_PEEL_M;

/// A deposit whose baseline uncertainty exceeds this share of its volume is flagged.
pub const POOR_BASELINE_SHARE: f64 = 0.5;

/// Reaches (m of chainage) over which the baseline's spread on bare ground is taken.
const SIGMA_REACH_M: f64 = 50.0;

/// Per reach of [`SIGMA_REACH_M`], the spread (1.4826 × MAD, m) about the baseline,
/// normal to it, of the cells that are in no body: how well the baseline follows
/// bare ground there. A reach of fewer than 50 such cells takes the whole channel's.
fn baseline_sigma(residuals: &[(f64, f64)], length_m: f64) -> Vec<f64> {
    let reaches = (length_m / SIGMA_REACH_M).ceil().max(1.0) as usize;
    let spread = |v: &mut Vec<f64>| {
        let m = crate::geom::median(v.clone());
        1.4826 * crate::geom::median(v.iter().map(|r| (r - m).abs()).collect())
    };
    let mut by: Vec<Vec<f64>> = vec![Vec::new(); reaches];
    for &(s, r) in residuals {
        by[((s / SIGMA_REACH_M) as usize).min(reaches - 1)].push(r);
    }
    let mut all: Vec<f64> = residuals.iter().map(|p| p.1).collect();
    let whole = if all.is_empty() { 0.0 } else { spread(&mut all) };
    by.iter_mut().map(|v| if v.len() < 50 { whole } else { spread(v) }).collect()
}

/// Running median of `v` (NaN = missing) over ± `h` entries.
fn running_median(v: &[f64], h: usize) -> Vec<f64> {
    (0..v.len())
        .map(|i| {
            crate::geom::median(
                v[i.saturating_sub(h)..(i + h + 1).min(v.len())].iter().copied().filter(|x| x.is_finite()).collect(),
            )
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

/// Theil–Sen line `y = a + b x` of `(x, y)` pairs: `b` the median slope of the pairs
/// at least 0.25 apart in x, `a` the median of `y − b x`: `(a, b)`. `None` below 8
/// pairs.
fn theil_sen(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    if pts.len() < 8 {
        return None;
    }
    let mut slopes = Vec::with_capacity(pts.len() * (pts.len() - 1) / 2);
    for (k, p) in pts.iter().enumerate() {
        for q in &pts[k + 1..] {
            if (q.0 - p.0).abs() >= 0.25 {
                slopes.push((q.1 - p.1) / (q.0 - p.0));
            }
        }
    }
    if slopes.is_empty() {
        return None;
    }
    let b = crate::geom::median(slopes);
    let a = crate::geom::median(pts.iter().map(|p| p.1 - b * p.0).collect());
    Some((a, b))
}

/// The bed's shape across the channel per metre of chainage, as a height above its
/// level under the path: `tilt·n + curv·((m − c)² − c²)`, `m` the offset `n` held
/// between the bed's `edge`s (the wall toes it was fitted within; index 0 left,
/// n > 0, 1 right) and `c` the offset of the dish's `lowest`. The tilt is the cross
/// fall (a section across a bend cuts the bed's own fall obliquely); the curvature
/// the bed's dish, a thalweg lower than the bed's edges: measured from a line
/// through the dish's densest level, a deposit against a bank reads as thick as the
/// dish is deep there.
#[derive(Debug, Clone)]
pub struct Cross {
    pub tilt: Vec<f64>,
    pub curv: Vec<f64>,
    pub lowest: Vec<f64>,
    pub edge: [Vec<f64>; 2],
}

impl Cross {
    /// A flat bed tilted by `tilt`.
    fn tilted(tilt: Vec<f64>) -> Cross {
        let bins = tilt.len();
        Cross { tilt, curv: vec![0.0; bins], lowest: vec![0.0; bins], edge: [vec![0.0; bins], vec![0.0; bins]] }
    }

    /// The offset half way between metre `i`'s edges, and half the distance between them.
    fn middle(&self, i: usize) -> (f64, f64) {
        let (left, right) = (self.edge[0][i], self.edge[1][i]);
        (0.5 * (left - right), 0.5 * (left + right))
    }

    /// The bed's height at offset `n` in metre `i` above its level there.
    pub fn at(&self, i: usize, n: f64) -> f64 {
        let (left, right) = (self.edge[0][i], self.edge[1][i]);
        let dish = if self.curv[i] != 0.0 && left.is_finite() && right.is_finite() {
            let c = self.lowest[i];
            self.curv[i] * ((n.clamp(-right, left) - c).powi(2) - c * c)
        } else {
            0.0
        };
        self.tilt[i] * n + dish
    }
}

/// The channel's baseline along the path: per metre of chainage the bed and, per
/// side, the wall toe offset and its spread `dn/dh`, and the wall down to the bed
/// with its foot as measured (`foot`).
#[derive(Debug, Clone)]
pub struct Baseline {
    /// The bed under the path (n = 0), and its shape across ([`Cross`]).
    pub bed: Vec<f64>,
    pub cross: Cross,
    /// Index 0: left (n > 0), 1: right.
    pub toe: [Vec<f64>; 2],
    pub slope: [Vec<f64>; 2],
    /// The bed the walls were measured from (the reference epoch's), and the walls.
    pub wall_bed: Vec<f64>,
    pub walls: Walls,
}

/// One side's wall at one metre: heights above the wall bed and offsets `|n|`
/// (`foot::polyline`).
pub type WallLine = [(f64, f64); foot::LEVELS + 1];

/// Each side's wall per metre (index 0: left, 1: right), with its foot as the
/// baseline takes it and as it may be instead.
#[derive(Debug, Clone)]
pub struct Walls {
    /// The foot as the outer envelope of its offsets (`foot::envelope`).
    pub stiff: [Vec<WallLine>; 2],
    /// The foot following its own course where it departs inwards gradually along
    /// the chainage: what a body there may be instead, counted in its baseline's
    /// uncertainty.
    pub followed: [Vec<WallLine>; 2],
}

impl Baseline {
    /// The same walls over another bed: each toe moves to where its wall line meets
    /// the new bed (a bed raised by `d` meets a wall of spread `b` a distance
    /// `b·d / (1 − b·tilt·side)` farther out); the walls themselves stay.
    pub fn on_bed(&self, bed: Vec<f64>) -> Baseline {
        let mut toe = self.toe.clone();
        for (side, sign) in [(0, 1.0), (1, -1.0)] {
            for i in 0..bed.len() {
                let b = self.slope[side][i];
                let rise = bed[i] - self.bed[i];
                let d = b * rise / (1.0 - b * self.cross.tilt[i] * sign);
                if b.is_finite() && b > 0.0 && d.is_finite() {
                    toe[side][i] = (self.toe[side][i] + d).max(0.0);
                }
            }
        }
        Baseline { bed, toe, ..self.clone() }
    }

    /// The bed's elevation at chainage `s` under the path.
    pub fn bed_at(&self, s: f64) -> f64 {
        self.bed[(s.max(0.0) as usize).min(self.bed.len() - 1)]
    }

    /// The bed's elevation at chainage `s`, offset `n`.
    pub fn bed_at_n(&self, s: f64, n: f64) -> f64 {
        let i = (s.max(0.0) as usize).min(self.bed.len() - 1);
        self.bed[i] + self.cross.at(i, n)
    }

    /// The baseline elevation at chainage `s`, offset `n`, and the cosine of its
    /// slope there (1 on the bed, small on a steep wall): the higher of the bed and
    /// the wall.
    pub fn at(&self, s: f64, n: f64) -> (f64, f64) {
        self.on_walls(&self.walls.stiff, s, n)
    }

    /// [`Baseline::at`] with each wall's foot following its own gradual departures.
    pub fn at_followed(&self, s: f64, n: f64) -> (f64, f64) {
        self.on_walls(&self.walls.followed, s, n)
    }

    fn on_walls(&self, walls: &[Vec<WallLine>; 2], s: f64, n: f64) -> (f64, f64) {
        let i = (s.max(0.0) as usize).min(self.bed.len() - 1);
        let side = if n >= 0.0 { 0 } else { 1 };
        let bed = self.bed[i] + self.cross.at(i, n);
        // a vertical wall (spread 0) is a wall: what lies behind its foot is far up it
        let b = self.slope[side][i];
        if b.is_nan() {
            return (bed, 1.0);
        }
        let b = b.max(MIN_SPREAD);
        match foot::height_at(&walls[side][i], b, n.abs()) {
            Some((h, spread)) if self.wall_bed[i] + self.cross.at(i, n) + h > bed => {
                (self.wall_bed[i] + self.cross.at(i, n) + h, spread / (1.0 + spread * spread).sqrt())
            }
            _ => (bed, 1.0),
        }
    }
}

/// Cells of a DEM with their place along the path: (index, s, n, z).
pub fn placed_cells(dem: &Grid, path: &Locator) -> Vec<(usize, f64, f64, f64)> {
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

/// The densest level of sorted values from their tenth percentile: the mean of the
/// values within BED_PEEL_M of it, moved until it stays (a mean shift).
fn densest_level(sorted: &[f64]) -> f64 {
    let mut a = sorted[sorted.len() / 10];
    for _ in 0..20 {
        let near: Vec<f64> = sorted.iter().copied().filter(|v| (v - a).abs() <= BED_PEEL_M).collect();
        let next = near.iter().sum::<f64>() / near.len() as f64;
        let done = (next - a).abs() < 1e-4;
        a = next;
        if done {
            break;
        }
    }
    a
}

/// The bed per metre of chainage under a given cross fall: the level `a` of
/// `z = a + tilt·n`, the densest level of the low cells. It starts from the tenth
/// percentile of the cells within BED_BAND_M of the lowest (a few stray low cells
/// do not reach it) and moves to the mean of the cells within BED_PEEL_M of it until
/// it stays (a mean shift: deposits, boulders and the walls' feet lie above that
/// window, stray cells below it); smoothed.
fn fit_bed(by_bin: &[Vec<(f64, f64)>], cross: &Cross) -> Vec<f64> {
    let mut bed = vec![f64::NAN; by_bin.len()];
    for (i, b) in by_bin.iter().enumerate() {
        if b.len() < 10 {
            continue;
        }
        let mut z: Vec<f64> = b.iter().map(|c| c.1 - cross.at(i, c.0)).collect();
        z.sort_by(f64::total_cmp);
        bed[i] = densest_level(&z[..z.partition_point(|v| *v <= z[0] + BED_BAND_M)]);
    }
    let mut bed = running_median(&bed, BED_SMOOTH_M);
    fill_nearest(&mut bed);
    bed
}

/// The bed's cross fall per metre of chainage, fitted from `start` (the geometric
/// one): the line `z = a + c·n` through the bed cells of ± TILT_FIT_M metres, each
/// measured from its own metre's level in `bed`: from that level, refitted on the
/// cells within BED_PEEL_M of the line until it stays; a deposit, above that window
/// from the first fit, does not tilt it. It stays within MAX_TILT_ERROR of the
/// geometric one, and is that one where bed is seen on one side of the path only;
/// smoothed.
fn fit_tilt(by_bin: &[Vec<(f64, f64)>], bed: &[f64], cross: &Cross) -> Vec<f64> {
    let bins = by_bin.len();
    let start = &cross.tilt;
    let mut tilt: Vec<f64> = (0..bins)
        .map(|i| {
            let lo = i.saturating_sub(TILT_FIT_M);
            let hi = (i + TILT_FIT_M + 1).min(bins);
            // (n, height above the own metre's level under the geometric tilt)
            let pts: Vec<(f64, f64)> = (lo..hi)
                .filter(|&k| bed[k].is_finite())
                .flat_map(|k| by_bin[k].iter().map(move |&(n, z)| (n, z - bed[k] - cross.at(k, n))))
                .filter(|p| p.1 <= BED_BAND_M)
                .collect();
            // from the levels' own line, the line through the cells near it, until it stays
            let (mut a, mut c) = (0.0, 0.0);
            for _ in 0..10 {
                let near: Vec<(f64, f64)> =
                    pts.iter().copied().filter(|p| (p.1 - a - c * p.0).abs() <= BED_PEEL_M).collect();
                // a fall across needs bed on both sides of the path: where a deposit
                // covers one side, the strip left is too narrow to tilt a line by
                let side = |sign: f64| near.iter().filter(|p| p.0 * sign > 1.0).count();
                if side(1.0).min(side(-1.0)) * 10 < near.len() {
                    return start[i];
                }
                let Some((fa, fc, _)) = line_fit(&near) else { return f64::NAN };
                let done = (fa - a).abs() < 1e-4 && (fc - c).abs() < 1e-5;
                (a, c) = (fa, fc);
                if done {
                    break;
                }
            }
            let c = c.clamp(-MAX_TILT_ERROR, MAX_TILT_ERROR);
            start[i] + c
        })
        .collect();
    tilt = running_median(&tilt, BED_SMOOTH_M);
    fill_nearest(&mut tilt);
    tilt.iter().map(|t| if t.is_finite() { *t } else { 0.0 }).collect()
}

/// The bed's dish per metre of chainage: its curvature (`Cross::curv`, 1/m) and the
/// offset of its lowest (`Cross::lowest`; half way between the toes where the dish
/// is too shallow to place it). The parabola `z = a + c·n + curv·n²` through the
/// bed cells of the middle [`DISH_INNER`] of the bed between the wall toes over
/// ± [`CURV_FIT_M`], each measured from its own metre's level and tilt: from that
/// level, refitted on the cells within BED_PEEL_M of the curve until it stays, as
/// the tilt is. A bed not seen across (a deposit over one side) leaves it to its
/// neighbours; it is held to [`MAX_DISH_M`] between the bed's lowest and its
/// edges; smoothed.
fn fit_curv(by_bin: &[Vec<(f64, f64)>], bed: &[f64], cross: &Cross) -> (Vec<f64>, Vec<f64>) {
    let bins = by_bin.len();
    // the bed's inner part: its edges may be a U foot's rise, which the feet follow
    let inner = |k: usize, n: f64| {
        let (c, half) = cross.middle(k);
        (n - c).abs() <= DISH_INNER * half
    };
    let fits: Vec<(f64, f64)> = (0..bins)
        .map(|i| {
            let none = (f64::NAN, f64::NAN);
            let (left, right) = (cross.edge[0][i], cross.edge[1][i]);
            if !(left.is_finite() && right.is_finite() && bed[i].is_finite()) {
                return none;
            }
            let lo = i.saturating_sub(CURV_FIT_M);
            let hi = (i + CURV_FIT_M + 1).min(bins);
            let pts: Vec<(f64, f64)> = (lo..hi)
                .filter(|&k| bed[k].is_finite())
                .flat_map(|k| {
                    by_bin[k]
                        .iter()
                        .filter(move |c| inner(k, c.0))
                        .map(move |&(n, z)| (n, z - bed[k] - cross.tilt[k] * n))
                })
                .filter(|p| p.1 <= BED_BAND_M)
                .collect();
            let (c, half) = cross.middle(i);
            let mut q = [0.0; 3];
            for _ in 0..10 {
                let near: Vec<(f64, f64)> = pts
                    .iter()
                    .copied()
                    .filter(|p| (p.1 - q[0] - q[1] * p.0 - q[2] * p.0 * p.0).abs() <= BED_PEEL_M)
                    .collect();
                // a dish needs the bed seen across it, out to half way to each edge
                let wide = |sign: f64| near.iter().filter(|p| (p.0 - c) * sign > 0.5 * DISH_INNER * half).count();
                if wide(1.0).min(wide(-1.0)) * 10 < near.len() {
                    return none;
                }
                let Some(f) = parabola_fit(&near) else { return none };
                let done = (0..3).all(|k| (f[k] - q[k]).abs() < 1e-5);
                q = f;
                if done {
                    break;
                }
            }
            let limit = MAX_DISH_M / (half * half).max(1.0);
            let k = q[2].clamp(-limit, limit);
            // its lowest, where the dish is deep enough to place it
            let lowest = if q[2].abs() * half * half >= 2.0 * BED_PEEL_M / 5.0 {
                (-q[1] / (2.0 * q[2])).clamp(-right, left)
            } else {
                c
            };
            (k, lowest)
        })
        .collect();
    // smoothed; where no metre had a fit, no dish
    let smooth = |v: Vec<f64>| {
        let mut v = running_median(&v, CURV_FIT_M);
        fill_nearest(&mut v);
        v
    };
    let (mut curv, mut lowest) =
        (smooth(fits.iter().map(|f| f.0).collect()), smooth(fits.iter().map(|f| f.1).collect()));
    for i in 0..bins {
        if !curv[i].is_finite() {
            (curv[i], lowest[i]) = (0.0, cross.middle(i).0);
        }
    }
    (curv, lowest)
}

/// Least-squares `y = a + b x + c x²` of `(x, y)` pairs: `[a, b, c]`; `None` below 12
/// pairs or where they do not fix it.
fn parabola_fit(pts: &[(f64, f64)]) -> Option<[f64; 3]> {
    if pts.len() < 12 {
        return None;
    }
    let (mut m, mut r) = (nalgebra::Matrix3::<f64>::zeros(), nalgebra::Vector3::<f64>::zeros());
    for &(x, y) in pts {
        let j = nalgebra::Vector3::new(1.0, x, x * x);
        m += j * j.transpose();
        r += j * y;
    }
    let f = m.lu().solve(&r)?;
    f.iter().all(|v| v.is_finite()).then(|| [f[0], f[1], f[2]])
}

/// A line `|n| = toe + b·h` through the cells of a wall band, refitted without the
/// cells off it: where talus covers the wall's foot, the outermost cell of a height
/// slice is the talus, nearer the path than the wall; those are peeled off (as the
/// bed's upper cells are) until none lies more than WALL_PEEL_M, or 3 σ, off the line.
/// The first line is Theil–Sen: a talus slice at the band's foot has the leverage to
/// rotate a least-squares line past any threshold.
fn peeled_line(mut pts: Vec<(f64, f64)>) -> Option<(f64, f64)> {
    let mut first = theil_sen(&pts);
    let mut line = None;
    for _ in 0..WALL_PASSES {
        let Some((t, b)) = first.take().or_else(|| line_fit(&pts).map(|(t, b, _)| (t, b))) else { break };
        line = Some((t, b));
        let tol = (3.0 * robust_sigma(&pts, t, b)).max(WALL_PEEL_M);
        let before = pts.len();
        pts.retain(|p| (p.1 - t - b * p.0).abs() <= tol);
        if pts.len() == before {
            break;
        }
    }
    line
}

/// 1.4826 × the median absolute residual of cells about a wall line (the talus in
/// front may be a good part of them, so not their RMS).
fn robust_sigma(pts: &[(f64, f64)], t: f64, b: f64) -> f64 {
    1.4826 * crate::geom::median(pts.iter().map(|p| (p.1 - t - b * p.0).abs()).collect())
}

/// The wall line of a band's cells (`(h, |n|)`, one group a metre of chainage). A
/// deposit may stand higher than the band's foot in both epochs (a talus cone 10 m
/// up the wall at its downstream end): then the band below its top is the deposit's
/// face or a veneer on the wall, nearer the path than the wall, often by less than
/// the peeling tolerance, and it tilts even the robust line. So the upper half of the
/// band is fitted alone too. In each metre, the highest lower-half cell that stands
/// in front of that line (by more than WALL_PEEL_M or 3 σ) marks the deposit's top:
/// that cell and those below it are the deposit's, and the wall is fitted without
/// them.
fn wall_line(groups: &[&[(f64, f64)]]) -> Option<(f64, f64)> {
    let pts: Vec<(f64, f64)> = groups.iter().flat_map(|g| g.iter().copied()).collect();
    let mid = 0.5 * (WALL_BAND_M.0 + WALL_BAND_M.1);
    let upper: Vec<(f64, f64)> = pts.iter().copied().filter(|p| p.0 >= mid).collect();
    let (lo, hi) = upper.iter().fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.0), a.1.max(p.0)));
    if upper.len() >= WALL_UPPER_CELLS
        && hi - lo >= 0.5 * (WALL_BAND_M.1 - mid)
        && let Some((t, b)) = peeled_line(upper.clone())
    {
        let tol = (3.0 * robust_sigma(&upper, t, b)).max(WALL_PEEL_M);
        let in_front = |p: &(f64, f64)| p.0 < mid && p.1 - t - b * p.0 < -tol;
        let kept: Vec<(f64, f64)> = groups
            .iter()
            .flat_map(|g| {
                let top = g.iter().filter(|p| in_front(p)).map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
                g.iter().copied().filter(move |p| p.0 > top)
            })
            .collect();
        if kept.len() < pts.len() {
            return peeled_line(kept);
        }
    }
    peeled_line(pts)
}

/// The wall lines per metre of chainage and side over a given bed: `(toe, slope)`.
fn fit_walls(by_bin: &[Vec<(f64, f64)>], bed: &[f64], cross: &Cross) -> ([Vec<f64>; 2], [Vec<f64>; 2]) {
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
                    let h = z - (bed[i] + cross.at(i, n));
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
            let groups: Vec<&[(f64, f64)]> = band[i.saturating_sub(WALL_WINDOW_M)..(i + WALL_WINDOW_M + 1).min(bins)]
                .iter()
                .map(|b| b[side].as_slice())
                .collect();
            if let Some((t, b)) = wall_line(&groups) {
                (toe[side][i], slope[side][i]) = (t, b);
            }
        }
    }
    for side in 0..2 {
        // a line that cannot be a gully wall (out past the path, leaning over the
        // channel or flatter than WALL_MAX_SPREAD: a hillslope or a fan caught in the
        // band) is dropped for its neighbours'; a running median takes out the rest
        for i in 0..bins {
            let (t, b) = (toe[side][i], slope[side][i]);
            if !(t >= WALL_MIN_TOE_M && (0.0..=WALL_MAX_SPREAD).contains(&b)) {
                (toe[side][i], slope[side][i]) = (f64::NAN, f64::NAN);
            }
        }
        median_lines(&mut toe[side], &mut slope[side]);
    }
    (toe, slope)
}

/// The running median of wall lines (`|n| = toe + slope·h` per metre, NaN where none)
/// over ± WALL_WINDOW_M, gaps filled from the nearest: the medians of where the lines
/// stand at the band's foot and top. Toe and slope taken apart would pair one line's
/// toe with another's slope: a vertical back wall's toe with a leaning wall's spread,
/// a line that stands metres in front of both.
fn median_lines(toe: &mut [f64], slope: &mut [f64]) {
    let at = |h: f64| -> Vec<f64> {
        let v: Vec<f64> = toe.iter().zip(slope.iter()).map(|(t, b)| t + b * h).collect();
        let mut m = running_median(&v, WALL_WINDOW_M);
        fill_nearest(&mut m);
        m
    };
    let (lo, hi) = (at(WALL_BAND_M.0), at(WALL_BAND_M.1));
    for i in 0..toe.len() {
        // a line leaning over the channel between the two is a vertical one (NaN stays)
        let b = (hi[i] - lo[i]) / (WALL_BAND_M.1 - WALL_BAND_M.0);
        slope[i] = if b < 0.0 { 0.0 } else { b };
        toe[i] = lo[i] - slope[i] * WALL_BAND_M.0;
    }
}

/// Cells per metre of chainage along `length_m`: `(n, z)`.
fn bin_cells(cells: &[(usize, f64, f64, f64)], length_m: f64) -> Vec<Vec<(f64, f64)>> {
    let bins = length_m.ceil() as usize + 1;
    let mut by_bin: Vec<Vec<(f64, f64)>> = vec![Vec::new(); bins];
    for &(_, s, n, z) in cells {
        if s >= 0.0 && s <= length_m {
            by_bin[(s as usize).min(bins - 1)].push((n, z));
        }
    }
    by_bin
}

/// Fits the baselines of two epochs' DEMs along `length_m` of the reference path:
/// each epoch its own bed (a bed that rose as a whole is not a body), both the same
/// walls, fitted on the cells of both (the walls stand; where talus hides a wall's
/// foot in one epoch, the other may show it, and the outermost cell of a height
/// slice is taken over both). Give the same cells twice for one epoch alone.
///
/// The bed's cross fall starts geometric: where the channel runs at an angle φ to
/// the path (its centre between the wall toes drifting by `tan φ` a metre), a section
/// across the path cuts the bed's fall `g` obliquely, `z = bed + g·tan φ·n`; it is
/// then refitted on the bed cells near that line (`fit_tilt`), which a deposit
/// covering one side cannot tilt.
pub fn baselines(
    from: &[(usize, f64, f64, f64)],
    to: Option<&[(usize, f64, f64, f64)]>,
    length_m: f64,
) -> (Baseline, Baseline) {
    // `None`: an epoch compared with itself
    let same = to.is_none();
    let (bin_from, bin_to) = (bin_cells(from, length_m), bin_cells(to.unwrap_or(from), length_m));
    let both: Vec<Vec<(f64, f64)>> = if same {
        bin_from.clone()
    } else {
        bin_from.iter().zip(&bin_to).map(|(a, b)| a.iter().chain(b).copied().collect()).collect()
    };
    let bins = bin_from.len();
    let mut tilt = vec![0.0; bins];
    let bed = fit_bed(&bin_from, &Cross::tilted(tilt.clone()));
    let (toe, _) = fit_walls(&both, &bed, &Cross::tilted(tilt.clone()));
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
    let geometric = Cross::tilted(tilt);
    let bed = fit_bed(&bin_from, &geometric);
    let mut cross = Cross::tilted(fit_tilt(&bin_from, &bed, &geometric));
    let bed = fit_bed(&bin_from, &cross);
    // the bed's dish between the wall toes, then its fall and level with it
    let (toe, _) = fit_walls(&both, &bed, &cross);
    cross.edge = toe;
    (cross.curv, cross.lowest) = fit_curv(&bin_from, &bed, &cross);
    let bed = fit_bed(&bin_from, &cross);
    cross.tilt = fit_tilt(&bin_from, &bed, &Cross { tilt: geometric.tilt.clone(), ..cross.clone() });
    let bed = fit_bed(&bin_from, &cross);
    let (toe, slope) = fit_walls(&both, &bed, &cross);
    // the walls' feet (offsets from the shared wall lines over the reference bed),
    // the reference's from its own offsets
    let feet_of = |bins: &[Vec<(f64, f64)>], side: usize, sign: f64| {
        let obs = foot::observed(bins, &bed, &cross, &toe[side], &slope[side], sign);
        let (feet, followed) = foot::envelope(&obs);
        (obs, feet, followed)
    };
    let walls_from = |f: [(Vec<foot::Profile>, Vec<foot::Profile>); 2]| {
        let [(l, lf), (r, rf)] = [0, 1].map(|side| {
            let wall = |p: &[foot::Profile]| -> Vec<_> {
                (0..bins).map(|i| foot::polyline(toe[side][i], slope[side][i], &p[i])).collect()
            };
            (wall(&f[side].0), wall(&f[side].1))
        });
        Walls { stiff: [l, r], followed: [lf, rf] }
    };
    let from_feet = [(0, 1.0), (1, -1.0)].map(|(side, sign)| feet_of(&bin_from, side, sign));
    let walls = walls_from(from_feet.clone().map(|(_, f, g)| (f, g)));
    // the later epoch's feet: its own where they changed; the reference's where its
    // offsets show the same foot (`foot::unchanged`), so that a wall and a deposit
    // against it that stayed as they were get one baseline in both epochs, not two
    // envelopes each drawn through its own survey's gaps (gullygen `steep` 9's
    // unchanged talus: 263 m³ in February, 361 m³ over November's own feet)
    let to_walls = if same {
        walls.clone()
    } else {
        let to_feet = [(0, 1.0), (1, -1.0)].map(|(side, sign)| feet_of(&bin_to, side, sign));
        walls_from([0, 1].map(|side| {
            let ((seen_from, feet_from, followed_from), (seen_to, feet_to, followed_to)) =
                (&from_feet[side], &to_feet[side]);
            (0..bins)
                .map(|i| {
                    if foot::unchanged(&seen_from[i], &seen_to[i]) {
                        (feet_from[i], followed_from[i])
                    } else {
                        (feet_to[i], followed_to[i])
                    }
                })
                .unzip()
        }))
    };
    let from_base = Baseline { wall_bed: bed.clone(), bed, cross, toe, slope, walls };
    let to_bed = if same { from_base.bed.clone() } else { fit_bed(&bin_to, &from_base.cross) };
    let to_base = Baseline { walls: to_walls, ..from_base.on_bed(to_bed) };
    (from_base, to_base)
}

/// Deposit bodies of both epochs' DEMs (one aligned grid, cells placed along the
/// reference `path`) over their baselines (`baselines`). Per epoch: the bodies, the
/// thickness above the baseline cell for cell (nodata where none), and the baseline.
/// `to` is `None` for an epoch compared with itself: then both are the reference's.
pub fn bodies_of_pair(
    from: &Grid,
    to: Option<&Grid>,
    path: &Locator,
    length_m: f64,
    p: &DepositParams,
) -> [(Vec<Body>, Grid, Baseline); 2] {
    let from_cells = placed_cells(from, path);
    let Some(to) = to else {
        let (bf, bt) = baselines(&from_cells, None, length_m);
        let (a, ga) = bodies(from, &from_cells, &bf, path, length_m, p);
        return [(a.clone(), ga.clone(), bf), (a, ga, bt)];
    };
    let to_cells = placed_cells(to, path);
    let (bf, bt) = baselines(&from_cells, Some(&to_cells), length_m);
    let bed = later_bed(from, to, &from_cells, &bf, &bt);
    let bt = Baseline { walls: bt.walls, ..bf.on_bed(bed) };
    let (a, ga) = bodies(from, &from_cells, &bf, path, length_m, p);
    let (b, gb) = bodies(to, &to_cells, &bt, path, length_m, p);
    [(a, ga, bf), (b, gb, bt)]
}

/// The later epoch's bed per metre: the reference's, moved by the change of its bed
/// cells between the two DEMs, cell for cell (the densest level of the lowest
/// changes, as `fit_bed` takes levels; a deposit that came over part of the bed does
/// not lift it, a bed that rose as a whole does). Levels fitted in each epoch alone
/// differ where the surveys sampled a steep metre differently (one seen from below,
/// the other from above a step); the same cells' change does not. Where a metre has
/// too few bed cells seen in both, the later epoch's own fitted bed (`own`).
fn later_bed(from: &Grid, to: &Grid, from_cells: &[(usize, f64, f64, f64)], bf: &Baseline, own: &Baseline) -> Vec<f64> {
    let bins = bf.bed.len();
    let cell = to.cell_m;
    let mut by_bin: Vec<Vec<f64>> = vec![Vec::new(); bins];
    for &(k, s, n, z) in from_cells {
        if s < 0.0 {
            continue;
        }
        let i = (s as usize).min(bins - 1);
        let side = if n >= 0.0 { 0 } else { 1 };
        if n.abs() > bf.toe[side][i] || (z - bf.bed_at_n(s, n)).abs() > BED_PEEL_M {
            continue;
        }
        let (x, y) = from.centre(k % from.width, k / from.width);
        let (c, r) = (((x - to.x0) / cell).floor(), ((to.y0 - y) / cell).floor());
        if c < 0.0 || r < 0.0 || c as usize >= to.width || r as usize >= to.height {
            continue;
        }
        let v = to.data[r as usize * to.width + c as usize];
        if !to.is_nodata(v) {
            by_bin[i].push(v as f64 - z);
        }
    }
    let mut change: Vec<f64> = by_bin
        .iter_mut()
        .map(|d| {
            if d.len() < 10 {
                return f64::NAN;
            }
            d.sort_by(f64::total_cmp);
            densest_level(d)
        })
        .collect();
    change = running_median(&change, BED_SMOOTH_M);
    (0..bins).map(|i| if change[i].is_finite() { bf.bed[i] + change[i] } else { own.bed[i] }).collect()
}

/// Loose material stands at its angle of repose, 30–45°; a DEM cell whose surface
/// falls more steeply than this to a neighbour (tan 60°, a margin for the DEM's
/// roughness and a boulder's flank) is on rock.
const LOOSE_MAX_SLOPE: f64 = 1.732;

/// Whether cell `k`'s surface falls to one of its four neighbours more steeply than
/// loose material stands ([`LOOSE_MAX_SLOPE`]): the top of a step, not its foot (a
/// talus against a wall lies at the foot of the wall's step).
fn steeper_than_loose(dem: &Grid, k: usize) -> bool {
    let (w, h) = (dem.width, dem.height);
    let (r, c) = (k / w, k % w);
    let z = dem.data[k];
    let next = [(r > 0).then(|| k - w), (r + 1 < h).then(|| k + w), (c > 0).then(|| k - 1), (c + 1 < w).then(|| k + 1)];
    next.into_iter().flatten().any(|q| {
        let v = dem.data[q];
        v != dem.nodata && ((z - v) as f64) > LOOSE_MAX_SLOPE * dem.cell_m
    })
}

/// Deposit bodies of one epoch's DEM (its `cells` placed along `path`) over `base`,
/// and the thickness above the baseline, cell for cell (nodata where none).
fn bodies(
    dem: &Grid,
    cells: &[(usize, f64, f64, f64)],
    base: &Baseline,
    path: &Locator,
    length_m: f64,
    p: &DepositParams,
) -> (Vec<Body>, Grid) {
    // vertical thickness above the baseline, and seeds: cells thicker than the threshold
    // normal to the baseline (a vertical thickness on a steep wall is mostly the wall's
    // own position error)
    let mut thick = vec![0f64; dem.data.len()];
    let mut seed = vec![false; dem.data.len()];
    // what of a cell's thickness the wall's foot could be, followed along its gradual
    // departures
    let mut foot_could_be = vec![0f64; dem.data.len()];
    // (cell, s, normal residual, cos) of every cell below the wall band
    let mut placed: Vec<(usize, f64, f64, f64)> = Vec::new();
    for &(i, s, n, z) in cells {
        if s < 0.0 || s > length_m {
            continue;
        }
        let (b, cos) = base.at(s, n);
        let t = z - b;
        let bed = base.bed_at_n(s, n);
        if b - bed > MAX_HEIGHT_M {
            continue;
        }
        placed.push((i, s, t * cos, cos));
        if t * cos > GROW_THICKNESS_M {
            thick[i] = t;
            seed[i] = t * cos > p.min_thickness_m;
            foot_could_be[i] = (base.at_followed(s, n).0 - b).clamp(0.0, t);
        }
    }
    let mut station = vec![f64::NAN; thick.len()];
    for &(k, s, _, _) in &placed {
        station[k] = s;
    }
    let (w, h) = (dem.width, dem.height);
    // the cells within GROW_REACH_M of a seed, through cells thick enough to grow
    // into (steps of one cell, diagonals included)
    let reach = (GROW_REACH_M / dem.cell_m).round() as u32;
    let mut steps = vec![u32::MAX; thick.len()];
    let mut front: std::collections::VecDeque<usize> = (0..thick.len()).filter(|&k| seed[k]).collect();
    for &k in &front {
        steps[k] = 0;
    }
    while let Some(k) = front.pop_front() {
        if steps[k] >= reach {
            continue;
        }
        for q in neighbours(k, w, h) {
            if thick[q] > 0.0 && steps[q] == u32::MAX {
                steps[q] = steps[k] + 1;
                front.push_back(q);
            }
        }
    }
    for (t, &n) in thick.iter_mut().zip(&steps) {
        if n == u32::MAX {
            *t = 0.0;
        }
    }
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
            for q in neighbours(k, w, h) {
                if thick[q] > 0.0 && label[q] == usize::MAX {
                    label[q] = id;
                    stack.push(q);
                }
            }
        }
        for mut part in split_at_necks(members, &thick, &station, area, p.min_volume_m3) {
            part.sort_unstable();
            let t: Vec<f64> = part.iter().map(|&k| thick[k]).collect();
            out.push(body_of(dem, path, part, &t));
        }
    }
    // bodies down to half the least volume are kept for matching: a body just over
    // it in one epoch and just under in the other is the same body, not one that
    // came or went (`match_bodies` reports those reaching the least in either)
    out.retain(|b| b.volume_m3 >= MATCH_FLOOR * p.min_volume_m3);
    // the baseline's error: its spread about the bare ground, each cell's vertically
    let mut in_body = vec![false; thick.len()];
    for b in &out {
        for &k in &b.cells {
            in_body[k] = true;
        }
    }
    let bare: Vec<(f64, f64)> = placed.iter().filter(|c| !in_body[c.0]).map(|c| (c.1, c.2)).collect();
    let sigma = baseline_sigma(&bare, length_m);
    let mut vertical = vec![0f64; thick.len()];
    for &(k, s, _, cos) in &placed {
        let reach = ((s / SIGMA_REACH_M) as usize).min(sigma.len() - 1);
        vertical[k] = sigma[reach].hypot(BASELINE_TOLERANCE_M) / cos.max(0.2);
    }
    for b in out.iter_mut() {
        b.baseline_uncertainty_m3 = b.cells.iter().map(|&k| (vertical[k] + foot_could_be[k]) * area).sum();
        let on_rock: f64 = b.cells.iter().filter(|&&k| steeper_than_loose(dem, k)).map(|&k| thick[k] * area).sum();
        b.on_rock = on_rock > POOR_BASELINE_SHARE * b.volume_m3;
        b.placed = b
            .cells
            .iter()
            .map(|&k| {
                let (x, y) = dem.centre(k % dem.width, k / dem.width);
                [x, y, station[k], thick[k], vertical[k] + foot_could_be[k]]
            })
            .collect();
    }
    let mut grid = Grid { data: vec![dem.nodata; dem.data.len()], ..dem.clone() };
    for b in &out {
        for &k in &b.cells {
            grid.data[k] = thick[k] as f32;
        }
    }
    (out, grid)
}

/// A body is split where its volume per metre of chainage, averaged over
/// [`NECK_WINDOW_M`] metres, falls below this share of the largest on either side:
/// two mounds, not one. A wall's foot read as deposit for tens of metres otherwise
/// joins a collapse beside it into one body: on gullygen `nobaro` 19, 220 m³ at an
/// undercut's end (182–187 m) and a foot read 0.5 m thick from there to 222 m
/// joined the collapse from 223 m on into 946 m³ whose centroid lay 20 m off the
/// collapse's.
const NECK_SHARE: f64 = 0.1;
/// The window (m) the volume per metre is averaged over to find a neck.
const NECK_WINDOW_M: usize = 3;

/// `members` (cells, with `thick` and `station` each) split at the deepest neck of
/// its volume per metre of chainage ([`NECK_SHARE`]), where both parts hold at
/// least `min_volume_m3`, and each part again at its own. The cut lies midway
/// along the neck's metres (the cells of the metre it lies in go upstream). One
/// part, `members` itself, where there is no neck.
fn split_at_necks(
    members: Vec<usize>,
    thick: &[f64],
    station: &[f64],
    area: f64,
    min_volume_m3: f64,
) -> Vec<Vec<usize>> {
    let s0 = members.iter().map(|&k| station[k]).fold(f64::INFINITY, f64::min).floor();
    let bin = |k: usize| ((station[k] - s0).max(0.0)) as usize;
    let bins = members.iter().map(|&k| bin(k) + 1).max().unwrap_or(0);
    if bins < 2 * NECK_WINDOW_M + 1 || !s0.is_finite() {
        return vec![members];
    }
    let mut v = vec![0.0; bins];
    for &k in &members {
        v[bin(k)] += thick[k] * area;
    }
    let h = NECK_WINDOW_M / 2;
    let mean: Vec<f64> = (0..bins)
        .map(|j| {
            let (a, b) = (j.saturating_sub(h), (j + h + 1).min(bins));
            v[a..b].iter().sum::<f64>() / (b - a) as f64
        })
        .collect();
    let mut before = vec![0.0; bins];
    let mut upto = 0.0;
    for j in 0..bins {
        before[j] = upto;
        upto += v[j];
    }
    let total = upto;
    let peak_before: Vec<f64> = mean
        .iter()
        .scan(0.0f64, |m, &x| {
            let p = *m;
            *m = m.max(x);
            Some(p)
        })
        .collect();
    let mut peak_after = vec![0.0f64; bins];
    for j in (0..bins - 1).rev() {
        peak_after[j] = peak_after[j + 1].max(mean[j + 1]);
    }
    let ratio = |j: usize| mean[j] / peak_before[j].min(peak_after[j]);
    let parts_hold = |j: usize| before[j] + v[j] >= min_volume_m3 && total - before[j] - v[j] >= min_volume_m3;
    let neck = (1..bins - 1)
        .filter(|&j| parts_hold(j) && ratio(j) < NECK_SHARE)
        .min_by(|&a, &b| ratio(a).total_cmp(&ratio(b)).then(a.cmp(&b)));
    let Some(deepest) = neck else { return vec![members] };
    // cut in the middle of the neck (its metres below the share), so that a strip's
    // volume does not all go to one side
    let (mut a, mut b) = (deepest, deepest);
    while a > 1 && ratio(a - 1) < NECK_SHARE {
        a -= 1;
    }
    while b + 2 < bins && ratio(b + 1) < NECK_SHARE {
        b += 1;
    }
    let j = if parts_hold((a + b) / 2) { (a + b) / 2 } else { deepest };
    let (up, down): (Vec<usize>, Vec<usize>) = members.into_iter().partition(|&k| bin(k) <= j);
    let mut parts = split_at_necks(up, thick, station, area, min_volume_m3);
    parts.extend(split_at_necks(down, thick, station, area, min_volume_m3));
    parts
}

/// How far (m) a deposit's migration from `a` to `b` moves when the baseline is
/// off by each cell's own uncertainty, the same error under both epochs' bodies (the
/// later epoch's baseline is the reference's, carried over: [`bodies_of_pair`]):
/// lowered or raised as a whole, or tilted along the chainage from minus that much
/// at one end of the deposit to plus it at the other (either way); the largest
/// of the four. A body that keeps its shape moves with a baseline that is off
/// together with its other self; one that thinned on one side, or grew, does not.
pub fn migration_uncertainty(a: &Body, b: &Body) -> f64 {
    let stations = a.placed.iter().chain(&b.placed).map(|c| c[2]).filter(|s| s.is_finite());
    let (lo, hi) = stations.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), s| (l.min(s), h.max(s)));
    let (mid, half) = (0.5 * (lo + hi), 0.5 * (hi - lo));
    let tilt = |s: f64| if half > 0.0 && s.is_finite() { ((s - mid) / half).clamp(-1.0, 1.0) } else { 0.0 };
    let centroid = |body: &Body, err: &dyn Fn(f64) -> f64| {
        let (mut v, mut m) = (0.0, [0.0; 2]);
        for c in &body.placed {
            let t = (c[3] + err(c[2]) * c[4]).max(0.0);
            v += t;
            m = [m[0] + c[0] * t, m[1] + c[1] * t];
        }
        if v > 0.0 { Some([m[0] / v, m[1] / v]) } else { None }
    };
    let shift = |err: &dyn Fn(f64) -> f64| -> [f64; 2] {
        match (centroid(a, err), centroid(b, err)) {
            (Some(p), Some(q)) => [q[0] - p[0], q[1] - p[1]],
            _ => [f64::NAN; 2],
        }
    };
    let m0 = shift(&|_| 0.0);
    let modes: [&dyn Fn(f64) -> f64; 4] = [&|_| 1.0, &|_| -1.0, &|s| tilt(s), &|s| -tilt(s)];
    modes
        .iter()
        .map(|e| {
            let m = shift(*e);
            (m[0] - m0[0]).hypot(m[1] - m0[1])
        })
        .fold(0.0, |u, d| if d.is_nan() { f64::INFINITY } else { u.max(d) })
}

/// The body of `cells` of `dem` (thickness `t` each, m): its volume, its centroid (each
/// cell's thickness at half its height below the surface), its outline's area; no
/// baseline uncertainty yet.
fn body_of(dem: &Grid, path: &Locator, cells: Vec<usize>, t: &[f64]) -> Body {
    let area = dem.cell_m * dem.cell_m;
    let (mut v, mut m, mut tmax) = (0.0, [0.0; 3], 0.0f64);
    for (&k, &t) in cells.iter().zip(t) {
        let (x, y) = dem.centre(k % dem.width, k / dem.width);
        let z = dem.data[k] as f64 - t / 2.0;
        v += t * area;
        m = [m[0] + x * t * area, m[1] + y * t * area, m[2] + z * t * area];
        tmax = tmax.max(t);
    }
    let centroid = [m[0] / v, m[1] / v, m[2] / v];
    Body {
        station_m: path.locate(centroid[0], centroid[1]).0,
        volume_m3: v,
        centroid,
        area_m2: cells.len() as f64 * area,
        max_thickness_m: tmax,
        baseline_uncertainty_m3: 0.0,
        on_rock: false,
        placed: Vec::new(),
        cells,
    }
}

/// Cell `k` of `g` as whole cells east and north of the CRS origin: the same place on
/// two grids of one cell size whatever their extents.
fn world_cell(g: &Grid, k: usize) -> (i64, i64) {
    let (r, c) = (k / g.width, k % g.width);
    ((g.x0 / g.cell_m).round() as i64 + c as i64, (g.y0 / g.cell_m).round() as i64 - r as i64)
}

/// A body of the other epoch is inside one of this epoch's where at least this share
/// of its cells lies in it ([`split_merged`]).
const MERGE_SHARE: f64 = 0.5;

/// `bodies` (found on `grid`) with each body that holds two or more bodies of the
/// other epoch (`others`, on `other_grid`; [`MERGE_SHARE`]) split between them: each
/// of its cells goes to the one it lies nearest to through the body (a breadth-first
/// growth from the cells it shares with each). A deposit whose spreading foot
/// reached a strip or a boulder beside it, which both epochs hold apart from it in
/// the other, would otherwise carry that strip into its own centroid and read as
/// a migration towards it: gullygen `steep` 9's collapse, 2.3 m moved, read 6.8 m
/// with an 88-m³ strip 30 m upstream taken in.
pub fn split_merged(bodies: Vec<Body>, others: &[Body], grid: &Grid, other_grid: &Grid, path: &Locator) -> Vec<Body> {
    let other_cells: Vec<std::collections::BTreeSet<(i64, i64)>> =
        others.iter().map(|o| o.cells.iter().map(|&k| world_cell(other_grid, k)).collect()).collect();
    let area = grid.cell_m * grid.cell_m;
    let mut out = Vec::with_capacity(bodies.len());
    for b in bodies {
        let at: Vec<(i64, i64)> = b.cells.iter().map(|&k| world_cell(grid, k)).collect();
        let inside: Vec<usize> = (0..others.len())
            .filter(|&i| {
                let shared = at.iter().filter(|c| other_cells[i].contains(c)).count();
                shared as f64 >= MERGE_SHARE * other_cells[i].len() as f64 && shared > 0
            })
            .collect();
        if inside.len() < 2 {
            out.push(b);
            continue;
        }
        // each cell's part: the body it is nearest to through this one
        let index: std::collections::HashMap<usize, usize> = b.cells.iter().enumerate().map(|(j, &k)| (k, j)).collect();
        let mut part = vec![usize::MAX; at.len()];
        let mut front = std::collections::VecDeque::new();
        for (n, &i) in inside.iter().enumerate() {
            for (j, c) in at.iter().enumerate() {
                if part[j] == usize::MAX && other_cells[i].contains(c) {
                    part[j] = n;
                    front.push_back(j);
                }
            }
        }
        while let Some(j) = front.pop_front() {
            for k in neighbours(b.cells[j], grid.width, grid.height) {
                if let Some(&q) = index.get(&k)
                    && part[q] == usize::MAX
                {
                    part[q] = part[j];
                    front.push_back(q);
                }
            }
        }
        for n in 0..inside.len() {
            let members: Vec<usize> = (0..at.len()).filter(|&j| part[j] == n).collect();
            if members.is_empty() {
                continue;
            }
            let t: Vec<f64> = members.iter().map(|&j| b.placed[j][3]).collect();
            let mut one = body_of(grid, path, members.iter().map(|&j| b.cells[j]).collect(), &t);
            one.placed = members.iter().map(|&j| b.placed[j]).collect();
            one.baseline_uncertainty_m3 = one.placed.iter().map(|c| c[4] * area).sum();
            let rock: f64 =
                one.cells.iter().zip(&t).filter(|(k, _)| steeper_than_loose(grid, **k)).map(|(_, t)| t * area).sum();
            one.on_rock = rock > POOR_BASELINE_SHARE * one.volume_m3;
            out.push(one);
        }
    }
    out
}

/// Matches bodies across epochs (both found on DEMs of one aligned grid, `from_grid`
/// and `to_grid` giving each its cells' world positions) into deposits.
pub fn match_bodies(from: &[Body], to: &[Body], from_grid: &Grid, to_grid: &Grid, p: &DepositParams) -> Vec<Deposit> {
    let footprint = |g: &Grid, b: &Body| -> std::collections::BTreeSet<(i64, i64)> {
        b.cells.iter().map(|&k| world_cell(g, k)).collect()
    };
    let fa: Vec<_> = from.iter().map(|b| footprint(from_grid, b)).collect();
    let fb: Vec<_> = to.iter().map(|b| footprint(to_grid, b)).collect();
    let mut cand: Vec<(f64, f64, usize, usize)> = Vec::new();
    for (i, a) in from.iter().enumerate() {
        for (j, b) in to.iter().enumerate() {
            let d = (a.centroid[0] - b.centroid[0]).hypot(a.centroid[1] - b.centroid[1]);
            let touch =
                fa[i].iter().any(|c| (-1..=1).any(|dx| (-1..=1).any(|dy| fb[j].contains(&(c.0 + dx, c.1 + dy)))));
            // touching footprints match at any distance, but not a body several
            // times the other's volume: a remnant or a sliver beside a deposit that
            // came (`paper` 3's 26 m³ of baseline noise 24 m up from a new 229 m³
            // deposit would read as its migration); apart, within `match_m` with each
            // factor e between the volumes counting VOLUME_FOLD_M more, as the pairs
            // are ranked (gullygen `paper` 7: a new 225-m³ deposit 12 m from 32 m³ of
            // baseline noise had read as the noise grown seven times and moved)
            let fold = (a.volume_m3.max(1e-6) / b.volume_m3.max(1e-6)).ln().abs();
            if (touch && fold <= TOUCH_FOLD_MAX.ln()) || d + VOLUME_FOLD_M * fold <= p.match_m {
                cand.push((d + VOLUME_FOLD_M * fold, d, i, j));
            }
        }
    }
    cand.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.2.cmp(&y.2)).then(x.3.cmp(&y.3)));
    let (mut used_a, mut used_b) = (vec![false; from.len()], vec![false; to.len()]);
    let mut out = Vec::new();
    for (_, d, i, j) in cand {
        if used_a[i] || used_b[j] {
            continue;
        }
        used_a[i] = true;
        used_b[j] = true;
        let (a, b) = (&from[i], &to[j]);
        // where most of its material lies: a small body of one epoch (a baseline's
        // noise) matched to a large one of the other does not move the deposit to it
        let station_m = (a.volume_m3 * a.station_m + b.volume_m3 * b.station_m) / (a.volume_m3 + b.volume_m3).max(1e-9);
        out.push(Deposit {
            station_m,
            volume_from_m3: a.volume_m3,
            volume_to_m3: b.volume_m3,
            volume_change_m3: b.volume_m3 - a.volume_m3,
            centroid_from: Some(a.centroid),
            centroid_to: Some(b.centroid),
            migration_m: Some(d),
            area_from_m2: a.area_m2,
            area_to_m2: b.area_m2,
            unreliable: false,
            baseline_uncertainty_from_m3: a.baseline_uncertainty_m3,
            baseline_uncertainty_to_m3: b.baseline_uncertainty_m3,
            baseline_poor: a.on_rock || b.on_rock,
            migration_uncertainty_m: Some(migration_uncertainty(a, b)),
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
            unreliable: false,
            baseline_uncertainty_from_m3: a.baseline_uncertainty_m3,
            baseline_uncertainty_to_m3: 0.0,
            baseline_poor: a.on_rock,
            migration_uncertainty_m: None,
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
            unreliable: false,
            baseline_uncertainty_from_m3: 0.0,
            baseline_uncertainty_to_m3: b.baseline_uncertainty_m3,
            baseline_poor: b.on_rock,
            migration_uncertainty_m: None,
        });
    }
    out.retain(|d| d.volume_from_m3.max(d.volume_to_m3) >= p.min_volume_m3);
    for d in out.iter_mut() {
        let poor = |v: f64, u: f64| v > 0.0 && u > POOR_BASELINE_SHARE * v;
        d.baseline_poor |= poor(d.volume_from_m3, d.baseline_uncertainty_from_m3)
            || poor(d.volume_to_m3, d.baseline_uncertainty_to_m3);
    }
    out.sort_by(|a, b| a.station_m.total_cmp(&b.station_m));
    out
}

/// Whether a body stands as a deposit on its own evidence: not rock the walls' lines
/// missed (`on_rock`), and its volume at least twice what the baseline's own error
/// makes of it (1 / [`POOR_BASELINE_SHARE`]; about 2 sigma).
fn stands(b: &Body) -> bool {
    !b.on_rock && b.baseline_uncertainty_m3 <= POOR_BASELINE_SHARE * b.volume_m3
}

/// Sets apart, from `deposits` (of `match_bodies` on `from` and `to`), those whose
/// bodies stand as a deposit in no epoch: each is rock, or within twice its
/// baseline's error of no material at all, wherever it exists. They are not
/// deposits found, but bodies the baseline cannot tell from bare ground: the
/// report lists them apart and counts them in no deposit figure. Returns the
/// deposits and those bodies, each in station order.
pub fn set_apart_uncertain(deposits: Vec<Deposit>, from: &[Body], to: &[Body]) -> (Vec<Deposit>, Vec<Deposit>) {
    let stands_at =
        |c: Option<[f64; 3]>, bodies: &[Body]| c.is_some_and(|c| bodies.iter().any(|b| b.centroid == c && stands(b)));
    deposits.into_iter().partition(|d| stands_at(d.centroid_from, from) || stands_at(d.centroid_to, to))
}

/// The bodies of one epoch (`from` or not) that are part of a reported deposit.
pub fn reported(bodies: Vec<Body>, deposits: &[Deposit], from: bool) -> Vec<Body> {
    bodies
        .into_iter()
        .filter(|b| deposits.iter().any(|d| if from { d.centroid_from } else { d.centroid_to } == Some(b.centroid)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chainage::{Chainage, Locator};

    /// A straight gully along x climbing 10 %: bed 12 m wide, walls of spread 0.4
    /// (68°) 20 m high, on a 0.5 m grid; `talus` leans a shelf `top` m high on the
    /// left wall between x = 40 and 60 (its face falling at 5:7 into the bed).
    fn gully(talus: Option<f64>, stray_low: bool) -> (Grid, f64) {
        let cell = 0.5;
        let (w, h) = (200, 64);
        let mut g = Grid::new(w, h, 0.0, 16.0, cell, -9999.0);
        let mut volume = 0.0;
        for r in 0..h {
            for c in 0..w {
                let (x, y) = g.centre(c, r);
                let bed = 0.1 * x;
                let ground = bed + ((y.abs() - 6.0) / 0.4).clamp(0.0, 20.0);
                let mut z = ground;
                if let Some(top) = talus
                    && (40.0..60.0).contains(&x)
                {
                    let face = top - (6.0 + top * 0.4 - 2.0 - y).max(0.0) * 5.0 / 7.0;
                    let t = (bed + top.min(face)) - ground;
                    if t > 0.0 {
                        z += t;
                        volume += t * cell * cell;
                    }
                }
                if stray_low && r % 9 == 0 && c % 13 == 0 && y.abs() < 5.0 {
                    z -= 0.8;
                }
                g.data[r * w + c] = z as f32;
            }
        }
        (g, volume)
    }

    fn found(from: &Grid, to: &Grid) -> [(Vec<Body>, Grid, Baseline); 2] {
        found_in(from, Some(to))
    }

    fn found_in(from: &Grid, to: Option<&Grid>) -> [(Vec<Body>, Grid, Baseline); 2] {
        let path: Vec<[f64; 3]> = (0..=100).map(|i| [i as f64, 0.0, 0.1 * i as f64]).collect();
        let ch = Chainage::new(&path);
        let loc = Locator::new(&ch);
        let p = DepositParams { min_thickness_m: 0.3, min_volume_m3: 20.0, match_m: 15.0 };
        bodies_of_pair(from, to, &loc, ch.length(), &p)
    }

    /// The bare `gully` with `thickness(x, y)` (m) added over it, cell by cell.
    fn bare_plus(thickness: impl Fn(f64, f64) -> f64) -> Grid {
        let (mut g, _) = gully(None, false);
        for r in 0..g.height {
            for c in 0..g.width {
                let (x, y) = g.centre(c, r);
                g.data[r * g.width + c] += thickness(x, y) as f32;
            }
        }
        g
    }

    #[test]
    fn talus_over_the_wall_band_is_measured_from_the_wall_behind_it() {
        // an 8-m shelf reaches into the band the walls are fitted in; stray low cells
        // lie in the bed of both epochs
        let (a, volume) = gully(Some(8.0), true);
        let (b, _) = gully(None, true);
        let [(in_a, _, base_a), (in_b, _, base_b)] = found(&a, &b);
        assert_eq!(in_a.len(), 1, "{in_a:?}");
        let v = in_a[0].volume_m3;
        eprintln!("talus {v:.1} m³ (true {volume:.1})");
        // the shelf's cells in the band below its top are left out of the wall fit
        // (the one against the wall is only 0.4 m in front of it), so the toe is the
        // wall's within 0.02 m and the talus within 1 %
        assert!((v - volume).abs() < 0.03 * volume, "talus {v:.1} m³ vs {volume:.1}");
        assert!(in_b.is_empty(), "a bare gully has no deposit: {in_b:?}");
        for base in [&base_a, &base_b] {
            let worst = (5..95).map(|i| (base.toe[0][i] - 6.0).abs()).fold(0.0, f64::max);
            eprintln!("worst left toe error {worst:.2} m");
            for i in 5..95 {
                // the bed is the bed, not the stray low cells; the walls are the walls
                assert!((base.bed[i] - 0.1 * (i as f64 + 0.5)).abs() < 0.06, "bed at {i}: {}", base.bed[i]);
                for side in 0..2 {
                    assert!((base.toe[side][i] - 6.0).abs() < 0.15, "toe {side} at {i}: {}", base.toe[side][i]);
                    assert!((base.slope[side][i] - 0.4).abs() < 0.08, "spread {side} at {i}: {}", base.slope[side][i]);
                }
            }
        }
        // the same epoch alone: the wall band has the talus in front of the wall, peeled
        let [(alone, _, _), _] = found_in(&a, None);
        let v = alone[0].volume_m3;
        eprintln!("talus alone {v:.1} m³ (true {volume:.1})");
        assert!((v - volume).abs() < 0.03 * volume, "alone: talus {v:.1} m³ vs {volume:.1}");
    }

    #[test]
    fn wall_lines_are_smoothed_whole_and_a_vertical_wall_stands() {
        // seven metres of lines: a leaning wall (toe 5.3 m, spread 0.35), a notch's
        // vertical back wall at 9.9 m, and a vertical face at 4 m: the median line
        // stands where the median wall stands at the band's foot and top (toe and
        // spread taken apart: the leaning wall's toe, a vertical's spread, a line
        // 4.6 m in front of the median wall at 14 m)
        let lines = [(5.3, 0.35), (9.9, 0.0), (4.0, 0.0), (5.3, 0.35), (9.9, 0.0), (4.0, 0.0), (5.3, 0.35)];
        let (mut toe, mut slope): (Vec<f64>, Vec<f64>) = lines.iter().copied().unzip();
        median_lines(&mut toe, &mut slope);
        for h in [WALL_BAND_M.0, WALL_BAND_M.1] {
            let want = crate::geom::median(lines.iter().map(|l| l.0 + l.1 * h).collect());
            let got = toe[3] + slope[3] * h;
            assert!(
                (got - want).abs() < 1e-9,
                "at {h} m the median line stands at {got:.2} m, the median wall at {want:.2}"
            );
        }
        // on a vertical wall's line, what lies behind its foot is the wall, far up, not
        // the bed
        let (g, _) = gully(None, false);
        let [(_, _, mut base), _] = found_in(&g, None);
        for i in 0..base.bed.len() {
            base.slope[0][i] = 0.0;
            base.toe[0][i] = 6.0;
            base.walls.stiff[0][i] = foot::polyline(6.0, 0.0, &[0.0; foot::LEVELS]);
        }
        let (z, _) = base.at(50.5, 8.0);
        assert!(z - base.bed_at_n(50.5, 8.0) > MAX_HEIGHT_M, "2 m behind a vertical wall's foot: {z:.2}");
    }

    #[test]
    fn a_mound_on_a_dished_bed_is_measured_from_the_dish() {
        // the gully's bed dished 0.3 m from its edges to its middle (a thalweg), and a
        // heap against the left bank between x = 40 and 60: its top a ridge 1.5 m over
        // the bank's level at y = 5 m, falling 0.6 a metre to either side (over the
        // wall's foot and into the dish)
        let (mut bare, _) = gully(None, false);
        let mut mound = bare.clone();
        let mut volume = 0.0;
        let area = bare.cell_m * bare.cell_m;
        for r in 0..bare.height {
            for c in 0..bare.width {
                let (x, y) = bare.centre(c, r);
                let k = r * bare.width + c;
                let dish = if y.abs() < 6.0 { -0.3 * (1.0 - (y / 6.0).powi(2)) } else { 0.0 };
                bare.data[k] += dish as f32;
                let bank = 0.1 * x;
                let top = if (40.0..60.0).contains(&x) { bank + 1.5 - 0.6 * (y - 5.0).abs() } else { f64::MIN };
                let t = (top - bare.data[k] as f64).max(0.0);
                mound.data[k] = bare.data[k] + t as f32;
                volume += t * area;
            }
        }
        let [(found_bare, _, base), _] = found_in(&bare, None);
        assert!(found_bare.is_empty(), "a bare dished bed has no deposit: {found_bare:?}");
        for i in 5..95 {
            // the dish between the toes (6 m either side): 0.3 m
            let depth = base.cross.at(i, 6.0) - base.cross.at(i, 0.0);
            assert!((depth - 0.3).abs() < 0.06, "dish at {i}: {depth:.3} m");
        }
        let [(bodies, _, _), _] = found(&mound, &bare);
        assert_eq!(bodies.len(), 1, "{bodies:?}");
        // from a flat bed through the dish's densest level the heap reads 82 m³ of
        // 74 (+12 %): its side against the bank lies where the dish has risen
        let v = bodies[0].volume_m3;
        eprintln!("heap {v:.1} m³ (true {volume:.1})");
        assert!((v - volume).abs() < 0.05 * volume, "heap {v:.1} m³ vs {volume:.1}");
    }

    #[test]
    fn the_later_bed_moves_with_its_cells_not_with_its_sampling() {
        // a 30 % ramp, and a later survey that sees only the downstream half of each
        // metre: a level fitted on its own cells would read 0.075 m low
        let (mut a, _) = gully(None, false);
        for r in 0..a.height {
            for c in 0..a.width {
                a.data[r * a.width + c] += (0.2 * a.centre(c, r).0) as f32;
            }
        }
        let mut b = a.clone();
        for r in 0..b.height {
            for c in 0..b.width {
                if b.centre(c, r).0.fract() > 0.5 {
                    b.data[r * b.width + c] = b.nodata;
                }
            }
        }
        let [(in_a, _, base_a), (in_b, _, base_b)] = found(&a, &b);
        assert!(in_a.is_empty() && in_b.is_empty(), "{in_a:?} {in_b:?}");
        for i in 5..95 {
            let d = base_b.bed[i] - base_a.bed[i];
            assert!(d.abs() < 0.02, "later bed at {i}: {d:+.3} m off the reference's");
        }
        // a talus that came over part of the bed does not lift the later bed, and is
        // measured from it
        let (mut t, volume) = gully(Some(5.0), false);
        for r in 0..t.height {
            for c in 0..t.width {
                t.data[r * t.width + c] += (0.2 * t.centre(c, r).0) as f32;
            }
        }
        let [(_, _, base_a), (in_t, _, base_t)] = found(&a, &t);
        assert_eq!(in_t.len(), 1, "{in_t:?}");
        assert!((in_t[0].volume_m3 - volume).abs() < 0.05 * volume, "talus {} vs {volume}", in_t[0].volume_m3);
        for i in 5..95 {
            let d = base_t.bed[i] - base_a.bed[i];
            assert!(d.abs() < 0.02, "bed under the talus at {i}: {d:+.3} m");
        }
    }

    #[test]
    fn a_collapse_is_matched_to_its_own_volume_not_to_a_nearer_fragment() {
        // one cell a body; cells two or more apart do not touch
        let g = Grid { width: 100, height: 1, x0: 0.0, y0: 1.0, cell_m: 1.0, data: vec![0.0; 100], nodata: -9999.0 };
        let body = |x: f64, v: f64, cell: usize| Body {
            station_m: x,
            volume_m3: v,
            centroid: [x, 0.5, 0.0],
            area_m2: 1.0,
            max_thickness_m: 1.0,
            baseline_uncertainty_m3: 0.0,
            on_rock: false,
            placed: Vec::new(),
            cells: vec![cell],
        };
        let p = DepositParams { min_thickness_m: 0.3, min_volume_m3: 20.0, match_m: 15.0 };
        // 700 m³ at 10 m; later a 30 m³ fragment 7.9 m on and 760 m³ 9.7 m on
        let from = [body(10.0, 700.0, 10)];
        let to = [body(17.9, 30.0, 17), body(19.7, 760.0, 19)];
        let d = match_bodies(&from, &to, &g, &g, &p);
        let moved = d.iter().find(|d| d.volume_from_m3 > 0.0 && d.volume_to_m3 > 0.0).expect("a match");
        assert_eq!(moved.volume_to_m3, 760.0, "{d:?}");
        assert!((moved.migration_m.unwrap() - 9.7).abs() < 1e-9, "{d:?}");
        assert!(d.iter().any(|d| d.volume_from_m3 == 0.0 && d.volume_to_m3 == 30.0), "{d:?}");
        // a deposit eroded in place to under half keeps its match, over a body of its
        // old volume 6 m off
        let to = [body(10.3, 300.0, 10), body(16.0, 690.0, 16)];
        let d = match_bodies(&from, &to, &g, &g, &p);
        let kept = d.iter().find(|d| d.volume_from_m3 > 0.0 && d.volume_to_m3 > 0.0).expect("a match");
        assert_eq!(kept.volume_to_m3, 300.0, "{d:?}");
        // a new 240 m³ mound at 30 m whose footprint touches a 40 m³ fragment of
        // baseline noise at 12 m: six times its volume, and 18 m off, it did not
        // come from the fragment; the mound is new and the fragment is on its own
        let from = [body(12.0, 40.0, 12)];
        let to = [body(30.0, 240.0, 13)];
        let d = match_bodies(&from, &to, &g, &g, &p);
        assert_eq!(d.len(), 2, "{d:?}");
        assert!(d.iter().all(|d| d.migration_m.is_none()), "{d:?}");
        assert!(d.iter().any(|d| d.volume_from_m3 == 0.0 && d.volume_to_m3 == 240.0), "{d:?}");
        // of comparable volumes (a deposit that grew by half), touching, it is one
        // deposit that moved
        let to = [body(30.0, 60.0, 13)];
        let d = match_bodies(&from, &to, &g, &g, &p);
        assert_eq!(d.len(), 1, "{d:?}");
        assert!((d[0].station_m - (40.0 * 12.0 + 60.0 * 30.0) / 100.0).abs() < 1e-9, "{d:?}");
        assert!((d[0].migration_m.unwrap() - 18.0).abs() < 1e-9, "{d:?}");
        // apart, a new 225 m³ deposit 12 m from 32 m³ of baseline noise did not grow
        // out of it (the fold of volume counts 3 m each: 12 + 3 ln 7 is beyond
        // 15 m); eroded to a fifth 2.6 m on, a deposit is still itself
        let (noise, new) = ([body(10.0, 32.0, 10)], [body(22.0, 225.0, 30)]);
        let d = match_bodies(&noise, &new, &g, &g, &p);
        assert!(d.iter().all(|d| d.migration_m.is_none()), "{d:?}");
        let d = match_bodies(&[body(10.0, 345.0, 10)], &[body(12.6, 79.0, 30)], &g, &g, &p);
        assert!((d[0].migration_m.unwrap() - 2.6).abs() < 1e-9, "{d:?}");
    }

    #[test]
    fn a_body_that_took_in_a_strip_beside_it_is_split_between_the_two() {
        // a flat grid 60 m along x; bodies as the cells (column range, thickness)
        let mut g = Grid::new(120, 10, 0.0, 5.0, 0.5, -9999.0);
        g.data.iter_mut().for_each(|z| *z = 0.0);
        let path: Vec<[f64; 3]> = (0..=60).map(|i| [i as f64, 2.5, 0.0]).collect();
        let ch = Chainage::new(&path);
        let loc = Locator::new(&ch);
        let body = |parts: &[(std::ops::Range<usize>, f64)]| {
            let (mut cells, mut placed) = (Vec::new(), Vec::new());
            for (cols, t) in parts {
                for r in 2..8 {
                    for c in cols.clone() {
                        let (x, y) = g.centre(c, r);
                        cells.push(r * g.width + c);
                        placed.push([x, y, x, *t, 0.05]);
                    }
                }
            }
            let v: f64 = placed.iter().map(|c| c[3] * 0.25).sum();
            let cx = placed.iter().map(|c| c[0] * c[3] * 0.25).sum::<f64>() / v;
            let cy = placed.iter().map(|c| c[1] * c[3] * 0.25).sum::<f64>() / v;
            Body {
                station_m: cx,
                volume_m3: v,
                centroid: [cx, cy, 0.0],
                area_m2: cells.len() as f64 * 0.25,
                max_thickness_m: 1.0,
                baseline_uncertainty_m3: 0.0,
                on_rock: false,
                placed,
                cells,
            }
        };
        // February: a 30 m³ deposit at x 5-15 and a 15 m³ strip at x 35-45, apart;
        // November: the deposit 2 m on, its foot (0.1 m) reaching the strip
        let from = vec![body(&[(10..30, 1.0)]), body(&[(70..90, 0.5)])];
        let to = vec![body(&[(14..34, 1.0), (34..70, 0.1), (70..90, 0.5)])];
        let p = DepositParams { min_thickness_m: 0.3, min_volume_m3: 10.0, match_m: 15.0 };
        let whole = match_bodies(&from, &to, &g, &g, &p);
        let moved = whole.iter().find(|d| d.volume_from_m3 > 20.0).unwrap();
        assert!(moved.migration_m.unwrap_or(0.0) > 10.0, "{whole:?}");
        let split = split_merged(to.clone(), &from, &g, &g, &loc);
        assert_eq!(split.len(), 2);
        let total: f64 = split.iter().map(|b| b.volume_m3).sum();
        assert!((total - to[0].volume_m3).abs() < 1e-9);
        let d = match_bodies(&from, &split, &g, &g, &p);
        let moved = d.iter().find(|d| d.volume_from_m3 > 20.0).unwrap();
        let m = moved.migration_m.expect("matched");
        assert!(m > 1.5 && m < 3.0, "{d:?}");
        let strip = d.iter().find(|d| (d.volume_from_m3 - 15.0).abs() < 1e-9).unwrap();
        assert!(strip.volume_to_m3 > 15.0 && strip.migration_m.unwrap() < 2.0, "{d:?}");
        // neither of February's bodies holds two of November's: they stay whole
        assert_eq!(split_merged(from.clone(), &split, &g, &g, &loc), from);
    }

    #[test]
    fn a_sheet_thinner_than_the_baseline_tolerance_is_flagged_a_shelf_is_not() {
        // the 8-m shelf: its baseline uncertainty is a small share of its volume
        let (a, _) = gully(Some(8.0), false);
        let (b, _) = gully(None, false);
        let [(shelf, ga, _), (none, gb, _)] = found(&a, &b);
        let p = DepositParams { min_thickness_m: 0.3, min_volume_m3: 20.0, match_m: 15.0 };
        let d = match_bodies(&shelf, &none, &ga, &gb, &p);
        assert_eq!(d.len(), 1);
        let share = d[0].baseline_uncertainty_from_m3 / d[0].volume_from_m3;
        eprintln!("shelf {:.0} ± {:.0} m³", d[0].volume_from_m3, d[0].baseline_uncertainty_from_m3);
        assert!(share > 0.01 && share < 0.3 && !d[0].baseline_poor, "shelf: share {share:.2}");
        let (kept, apart) = set_apart_uncertain(d, &shelf, &none);
        assert!(kept.len() == 1 && apart.is_empty(), "the shelf is a deposit found: {apart:?}");
        // a 0.35-m sheet over 20 m of bed: as thick as the baseline's tolerance
        let mut sheet = b.clone();
        for r in 0..sheet.height {
            for c in 0..sheet.width {
                let (x, y) = sheet.centre(c, r);
                if (40.0..60.0).contains(&x) && y.abs() < 4.0 {
                    sheet.data[r * sheet.width + c] += 0.35;
                }
            }
        }
        let [(thin, gt, _), _] = found(&sheet, &b);
        let d = match_bodies(&thin, &none, &gt, &gb, &p);
        assert_eq!(d.len(), 1, "{d:?}");
        eprintln!("sheet {:.0} ± {:.0} m³", d[0].volume_from_m3, d[0].baseline_uncertainty_from_m3);
        assert!(d[0].baseline_poor, "a sheet as thin as the tolerance is flagged: {d:?}");
        // and, within twice its baseline's error of nothing, it is no deposit found
        assert!(d[0].baseline_uncertainty_from_m3 > POOR_BASELINE_SHARE * d[0].volume_from_m3, "{d:?}");
        let (kept, apart) = set_apart_uncertain(d, &thin, &none);
        assert!(kept.is_empty() && apart.len() == 1, "the sheet is set apart: {kept:?}");
    }

    /// A body 10 m long along x (the chainage), 4 m wide, of thickness `t(x)` in
    /// cells of 0.5 m, its baseline uncertain by `delta` a cell, moved `dx` along.
    fn slab(dx: f64, delta: f64, t: impl Fn(f64) -> f64) -> Body {
        let mut placed = Vec::new();
        for i in 0..20 {
            for j in 0..8 {
                let (x, y) = (0.25 + 0.5 * i as f64, 0.25 + 0.5 * j as f64);
                placed.push([x + dx, y, x + dx, t(x), delta]);
            }
        }
        let v: f64 = placed.iter().map(|c| c[3]).sum();
        let cx = placed.iter().map(|c| c[0] * c[3]).sum::<f64>() / v;
        Body {
            station_m: cx,
            volume_m3: v * 0.25,
            centroid: [cx, 2.0, 0.0],
            area_m2: placed.len() as f64 * 0.25,
            max_thickness_m: 1.0,
            baseline_uncertainty_m3: 0.0,
            on_rock: false,
            placed,
            cells: Vec::new(),
        }
    }

    #[test]
    fn a_body_that_keeps_its_shape_moves_with_its_baseline() {
        // the same slab 3 m on: an error under both moves both centroids alike
        let (a, b) = (slab(0.0, 0.1, |_| 0.5), slab(3.0, 0.1, |_| 0.5));
        let same = migration_uncertainty(&a, &b);
        assert!(same < 0.05, "{same}");
        // thinned on its downstream half: the error weighs the halves differently
        let thinned = slab(0.0, 0.1, |x| if x > 5.0 { 0.15 } else { 0.5 });
        let u = migration_uncertainty(&a, &thinned);
        assert!(u > 0.3 && u < 3.0, "{u}");
        // and more so with more error
        assert!(migration_uncertainty(&a, &slab(0.0, 0.2, |x| if x > 5.0 { 0.15 } else { 0.5 })) > 1.5 * u);
    }

    #[test]
    fn rock_the_wall_line_missed_is_flagged_a_talus_is_not() {
        // a lip 6 m high and 1.5 m wide standing out of the left wall's foot (x 40–60):
        // its cells fall 5–6 m to the bed and the wall beside them, steeper than loose
        // material stands; and a talus shelf whose face falls at 5:7 (35°)
        let (bare, _) = gully(None, false);
        let mut lip = bare.clone();
        for r in 0..lip.height {
            for c in 0..lip.width {
                let (x, y) = lip.centre(c, r);
                if (40.0..60.0).contains(&x) && (4.5..6.0).contains(&y) {
                    lip.data[r * lip.width + c] = (0.1 * x + 6.0) as f32;
                }
            }
        }
        let (talus, _) = gully(Some(4.0), false);
        for (g, rock) in [(&lip, true), (&talus, false)] {
            let [(bodies, _, _), _] = found(g, &bare);
            assert_eq!(bodies.len(), 1, "{bodies:?}");
            assert_eq!(bodies[0].on_rock, rock, "{:.0} m³", bodies[0].volume_m3);
        }
        // and the deposit of the lip, in February only, says its baseline is poor
        let [(a, ga, _), (b, gb, _)] = found(&lip, &bare);
        let p = DepositParams { min_thickness_m: 0.3, min_volume_m3: 20.0, match_m: 15.0 };
        let d = match_bodies(&a, &b, &ga, &gb, &p);
        assert!(d.len() == 1 && d[0].baseline_poor, "{d:?}");
        // rock in the one epoch it is in: set apart, whatever its baseline's error
        let (kept, apart) = set_apart_uncertain(d, &a, &b);
        assert!(kept.is_empty() && apart.len() == 1, "the lip is set apart: {kept:?}");
        // a deposit of two bodies stands where one of them does: the talus matched
        // to the lip stands in the later epoch
        let [(t, gt, _), _] = found(&talus, &bare);
        let d = match_bodies(&a, &t, &ga, &gt, &p);
        assert!(d.len() == 1 && d[0].baseline_poor && d[0].migration_m.is_some(), "{d:?}");
        let (kept, apart) = set_apart_uncertain(d, &a, &t);
        assert!(kept.len() == 1 && apart.is_empty(), "{apart:?}");
    }

    #[test]
    fn two_mounds_joined_by_a_long_strip_are_two_bodies() {
        // mounds 1 m high at x 20–27 and 50–58 (y −4..0), and between them a strip
        // 0.35 m thick (over min_thickness, so all of it seeds) and 0.5 m wide; with
        // `dip`, one mound 20–58 whose middle (30–48) is 0.5 m high instead
        let with = |dip: bool| {
            bare_plus(|x, y| {
                let across = (-4.0..0.0).contains(&y);
                let mound = across && ((20.0..27.0).contains(&x) || (50.0..58.0).contains(&x));
                if dip {
                    match (across && (20.0..58.0).contains(&x), (30.0..48.0).contains(&x)) {
                        (true, true) => 0.5,
                        (true, false) => 1.0,
                        _ => 0.0,
                    }
                } else if mound {
                    1.0
                } else if (27.0..50.0).contains(&x) && (-1.0..-0.5).contains(&y) {
                    0.35
                } else {
                    0.0
                }
            })
        };
        let at = |bodies: &[Body]| -> Vec<(f64, f64)> {
            let mut xs: Vec<(f64, f64)> = bodies.iter().map(|b| (b.centroid[0], b.volume_m3)).collect();
            xs.sort_by(|a, b| a.0.total_cmp(&b.0));
            xs
        };
        let [(two, _, _), _] = found_in(&with(false), None);
        let xs = at(&two);
        assert_eq!(xs.len(), 2, "(centroid x, m³): {xs:?}");
        // each centroid within a metre of its mound's (joined: x 39, between them)
        assert!((xs[0].0 - 23.5).abs() < 1.0 && (xs[1].0 - 54.0).abs() < 1.0, "{xs:?}");
        // 28 and 32 m³, with the strip's 4 m³ shared between them
        assert!((xs[0].1 + xs[1].1 - 64.0).abs() < 2.0 && xs[0].1 > 26.0 && xs[1].1 > 30.0, "{xs:?}");
        // a mound lower in its middle, by half, is one body
        let [(one, _, _), _] = found_in(&with(true), None);
        assert_eq!(one.len(), 1, "(centroid x, m³): {:?}", at(&one));
        assert!((one[0].volume_m3 - 116.0).abs() < 4.0, "{:.1} m³", one[0].volume_m3);
    }

    #[test]
    fn a_thin_strip_does_not_join_a_body_metres_away() {
        // a block 0.8 m high on the bed (x 40–48, y −3..0) in both epochs; in the
        // later one a strip 0.2 m thick and a metre wide runs on from it 13 m down the
        // bed to a boulder-sized lump 0.6 m high
        let with = |strip: bool| {
            bare_plus(|x, y| {
                let block = (40.0..48.0).contains(&x) && (-3.0..0.0).contains(&y);
                let lump = (61.0..63.0).contains(&x) && (-2.0..0.0).contains(&y);
                let run = (48.0..61.0).contains(&x) && (-1.5..-0.5).contains(&y);
                match (block, strip && lump, strip && run) {
                    (true, _, _) => 0.8,
                    (_, true, _) => 0.6,
                    (_, _, true) => 0.2,
                    _ => 0.0,
                }
            })
        };
        let (a, b) = (with(false), with(true));
        let [(in_a, _, _), (in_b, _, _)] = found(&a, &b);
        assert_eq!((in_a.len(), in_b.len()), (1, 1), "{in_a:?} / {in_b:?}");
        let (va, vb) = (in_a[0].volume_m3, in_b[0].volume_m3);
        assert!((va - 19.2).abs() < 1.5, "{va:.2} m³");
        // the strip joins the block for GROW_REACH_M at most, and the lump stays
        // apart, too small to be a body: joined whole, they would add 5 m³ and move
        // the centroid 3 m
        assert!(vb - va < 0.8, "{va:.2} -> {vb:.2} m³");
        let moved = (in_b[0].centroid[0] - in_a[0].centroid[0]).hypot(in_b[0].centroid[1] - in_a[0].centroid[1]);
        assert!(moved < 0.3, "moved {moved:.2} m");
    }
}
