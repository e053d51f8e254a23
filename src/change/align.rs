//! Epoch registration: the later epoch brought onto the reference along the chainage.
//!
//! Each epoch was corrected on its own. Where SLAM's drift is not one similarity
//! (the heading drifts with time while the walker's speed varies, the scale
//! wanders), two corrected epochs differ by a deformation that grows and turns
//! along the walk: metres at the far end of a kilometre, and not one rigid
//! motion. So the later epoch is registered reach by reach, coarse to fine:
//!
//! 1. **Coarse**: in every reach (a window of ±[`REACH_HALF_M`] of the reference's
//!    chainage, one every [`REACH_STEP_M`]), both epochs' height maps (mean z of
//!    1-m and 2-m cells) are matched by an exhaustive search over horizontal shifts
//!    of up to [`SEARCH_M`] and yaws of up to [`SEARCH_DEG`]; the vertical shift is
//!    the median height difference. Walls make the height map steep across the
//!    channel and the bed's relief, boulders and bends pin it along the channel.
//!    The search is then repeated finer round the median of the neighbouring
//!    reaches, so a reach whose relief leaves a direction free follows its
//!    neighbours instead of a chance minimum.
//! 2. **Fine**: point-to-plane ICP (Chen & Medioni) per reach, rotation and
//!    translation about the reach's centre, from the coarse estimate, with a robust
//!    band that shrinks from a metre to three robust standard deviations of the
//!    residuals (1.4826 × their median |r|) and Tukey's biweight inside it: deposits
//!    that moved, eroded banks and aggraded beds fall outside it as the outliers
//!    they are. Then a direct search along the channel ([`slide`]) on the faces
//!    that see that direction, and the fit again from its best shift: ICP alone
//!    stays near its coarse start along a channel of walls.
//! 3. **Level** ([`level_reaches`]): the vertical drift between two walks is
//!    smooth along the chainage, so a reach whose vertical shift, or whose vertical
//!    gradient along the channel, departs from its neighbours' by more than three
//!    robust spreads of all such departures was pulled by change (an aggraded
//!    stretch's ramps) and takes its neighbours' instead.
//! 4. **Blend**: a point takes the transforms of the two reaches its chainage lies
//!    between, weighted linearly: one smooth deformation along the chainage,
//!    rotation included.
//!
//! [`check`] then measures how well that worked without trusting the fit's own
//! inliers: the |distance| of every (sampled) surface point of the aligned epoch
//! to the reference's surface, reach by reach.

use crate::geom::median;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, Matrix6, Rotation2, Rotation3, Vector2, Vector3, Vector6};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::HashMap;
use std::num::NonZero;

/// Most reference points the surface (and its normals) is built on.
const MAX_REFERENCE: usize = 600_000;
/// Most later-epoch points the fine fit uses.
const MAX_MOVING: usize = 240_000;
/// Most later-epoch points the coarse height maps are made from.
const MAX_MOVING_GRID: usize = 800_000;
const NORMAL_K: usize = 12;
/// Fine-fit iterations per reach, at most.
const MAX_ITERATIONS: usize = 15;
/// The fine fit's damping, a fraction of its normal matrix's trace.
const DAMPING: f64 = 1e-6;
/// Fewest stable pairs a reach's transform is fitted from.
const MIN_REACH_PAIRS: usize = 300;
/// Reach centres are this far apart along the chainage (m).
pub const REACH_STEP_M: f64 = 20.0;
/// A reach's window reaches this far either side of its centre (m).
pub const REACH_HALF_M: f64 = 30.0;
/// The coarse search's horizontal reach (m) and yaw (degrees) either way.
pub const SEARCH_M: f64 = 12.0;
pub const SEARCH_DEG: f64 = 3.0;
/// A reach's fit stops once it has moved the reach this much (m) beyond
/// [`SEARCH_M`] across the ground.
const GIVE_UP_BEYOND_M: f64 = 3.0;
/// A surface whose normal is steeper than this from the vertical (|n_z| below it)
/// is a wall, bank or lip: stable ground. Flatter ones (the bed, terraces, deposit
/// tops) are where material settles and beds aggrade, and a uniform aggradation over
/// a reach is indistinguishable from a vertical shift on them alone: the fit weighs
/// them by [`FLAT_WEIGHT`], and the check leaves them out.
pub const FLAT_NZ: f64 = 0.85;
const FLAT_WEIGHT: f64 = 0.1;
/// The fine fit's robust band at its start (m) and at its narrowest.
const BAND_START_M: f64 = 1.0;
const BAND_FLOOR_M: f64 = 0.05;
/// The along-channel search after the fine fit reaches this far either way (m), on
/// points whose normal is within 75° of the channel's direction (|cos| ≥ 0.25).
const SLIDE_M: f64 = 2.0;
const SLIDE_FACING: f64 = 0.25;
/// The search caps each residual at the fine fit's band, but at least this (m).
const SLIDE_CAP_FLOOR_M: f64 = 0.15;

/// The fitted registration: per reach, a rigid transform about the reach's centre,
/// blended along the chainage. The top-level rigid fields summarise it as the one
/// rigid transform nearest to it (for the report; points move by [`Alignment::apply_at`]).
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Alignment {
    pub rotation: [[f64; 3]; 3],
    pub centre: [f64; 3],
    pub translation: [f64; 3],
    /// Rotation about the vertical (degrees, counter-clockwise) and its tilt (degrees).
    pub yaw_deg: f64,
    pub tilt_deg: f64,
    /// Fine-fit iterations, summed over the reaches.
    pub iterations: usize,
    /// Pairs inside the final robust bands, of those found, summed over the reaches.
    pub stable_pairs: usize,
    pub pairs: usize,
    /// Median |point-to-plane distance| of the pairs within 2 m before the
    /// registration, and of the final inliers after (m).
    #[serde(deserialize_with = "crate::geom::nan_if_null")]
    pub median_residual_before_m: f64,
    #[serde(deserialize_with = "crate::geom::nan_if_null")]
    pub median_residual_after_m: f64,
    /// RMS point-to-plane distance of the final inliers (m): the registration error
    /// (with the scanner's noise in it) the level of detection uses.
    #[serde(deserialize_with = "crate::geom::nan_if_null")]
    pub rms_residual_after_m: f64,
    /// The reaches, in chainage order.
    pub reaches: Vec<Reach>,
}

/// The transform of one reach: `p ↦ R (p − centre) + centre + translation`.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Reach {
    pub station_m: f64,
    pub centre: [f64; 3],
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
    pub yaw_deg: f64,
    pub tilt_deg: f64,
    /// What the coarse search found: horizontal and vertical shift (m), yaw (degrees),
    /// and its cost (trimmed mean |height difference|, m).
    pub coarse_shift: [f64; 3],
    pub coarse_yaw_deg: f64,
    pub coarse_cost_m: f64,
    pub stable_pairs: usize,
    /// RMS residual of the reach's inliers (m) and the band that kept them.
    pub rms_m: f64,
    pub band_m: f64,
    /// One-sigma uncertainty of the translation in its least determined direction
    /// (m), and that direction (unit): a straight reach of plain walls leaves the
    /// along-channel shift loose.
    pub weak_sigma_m: f64,
    pub weak_direction: [f64; 3],
    /// The horizontal direction the chainage grows in at the reach (unit; zero in an
    /// alignment written before it was kept).
    #[serde(default)]
    pub along: [f64; 3],
    /// One-sigma uncertainty of the reach's shift along the channel, from how far
    /// the reaches' shifts along it depart from their neighbours' ([`along_sigmas`];
    /// m; zero in an alignment written before it was kept).
    #[serde(default)]
    pub along_sigma_m: f64,
    /// The vertical shift taken out of the reach's own fit, where it departed from
    /// its neighbours' (m; zero where it did not).
    #[serde(default)]
    pub levelled_m: f64,
    /// The vertical gradient along the channel (m/m) the reach takes in place of its
    /// own fit's, where that departed from its neighbours' heights'.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub levelled_slope: Option<f64>,
    /// The vertical shift (m) by which the reach departed from its neighbours'
    /// course as `levelled_m` would, but kept, for the change left out of its fit
    /// could not have pulled it that way ([`Rise::against`]): its own fit and its
    /// neighbours' disagree by this much, and its height is known no better.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub departure_kept_m: Option<f64>,
    /// Which way the cells its fit left out as changed lie ([`Rise`]).
    #[serde(skip)]
    pub rise: Rise,
}

impl Reach {
    fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        rigid(&self.rotation, self.centre, self.translation, p)
    }

    /// The reach's own vertical gradient along the channel (m/m): how its vertical
    /// shift grows a metre downstream of its centre.
    fn slope(&self) -> f64 {
        let r = &self.rotation;
        r[2][0] * self.along[0] + r[2][1] * self.along[1] + (r[2][2] - 1.0) * self.along[2]
    }

    /// [`Reach::apply`], with its vertical gradient along the channel replaced by
    /// `levelled_slope` where that is set: the part of the vertical shift its own
    /// gradient gives `p` (the gradient times `p`'s distance along the channel from
    /// the reach's centre) is the levelled gradient's instead.
    fn apply_levelled(&self, p: [f64; 3]) -> [f64; 3] {
        let mut q = self.apply(p);
        if let Some(g) = self.levelled_slope {
            let d: f64 = (0..3).map(|k| (p[k] - self.centre[k]) * self.along[k]).sum();
            q[2] += (g - self.slope()) * d;
        }
        q
    }
}

fn rigid(r: &[[f64; 3]; 3], c: [f64; 3], t: [f64; 3], p: [f64; 3]) -> [f64; 3] {
    let d = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
    std::array::from_fn(|i| r[i][0] * d[0] + r[i][1] * d[1] + r[i][2] * d[2] + c[i] + t[i])
}

fn to_array(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

fn yaw_tilt(m: &Matrix3<f64>) -> (f64, f64) {
    (m[(1, 0)].atan2(m[(0, 0)]).to_degrees(), m[(2, 2)].clamp(-1.0, 1.0).acos().to_degrees())
}

impl Alignment {
    /// The identity (an epoch compared with itself needs nothing).
    pub fn identity() -> Alignment {
        Alignment {
            rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            centre: [0.0; 3],
            translation: [0.0; 3],
            yaw_deg: 0.0,
            tilt_deg: 0.0,
            iterations: 0,
            stable_pairs: 0,
            pairs: 0,
            median_residual_before_m: 0.0,
            median_residual_after_m: 0.0,
            rms_residual_after_m: 0.0,
            reaches: Vec::new(),
        }
    }

    /// Moves a later-epoch point at the reference's chainage `s` onto the reference:
    /// the two reaches round `s`, blended linearly (the rigid summary where no
    /// reach was fitted).
    pub fn apply_at(&self, p: [f64; 3], s: f64) -> [f64; 3] {
        let r = &self.reaches;
        match r.len() {
            0 => self.apply(p),
            1 => r[0].apply_levelled(p),
            n => {
                let i = r.partition_point(|x| x.station_m <= s).clamp(1, n - 1);
                let (a, b) = (&r[i - 1], &r[i]);
                let f = ((s - a.station_m) / (b.station_m - a.station_m)).clamp(0.0, 1.0);
                let (pa, pb) = (a.apply_levelled(p), b.apply_levelled(p));
                std::array::from_fn(|k| pa[k] + f * (pb[k] - pa[k]))
            }
        }
    }

    /// Moves a later-epoch point onto the reference, its chainage found by `station`
    /// where it lands (twice: a point several metres off moves to its reach).
    pub fn apply_located(&self, p: [f64; 3], station: &dyn Fn([f64; 3]) -> f64) -> [f64; 3] {
        let q = self.apply_at(p, station(p));
        self.apply_at(p, station(q))
    }

    /// Moves a later-epoch point by the rigid summary alone.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        rigid(&self.rotation, self.centre, self.translation, p)
    }

    /// The reaches that cover stations `a` to `b`: those centred in the range and
    /// the one either side of it.
    fn covering(&self, a: f64, b: f64) -> &[Reach] {
        let r = &self.reaches;
        if r.is_empty() {
            return r;
        }
        let lo = r.partition_point(|x| x.station_m <= a).saturating_sub(1);
        let hi = r.partition_point(|x| x.station_m <= b).min(r.len() - 1);
        &r[lo..=hi]
    }

    /// The largest horizontal shift of the reaches that cover stations `a` to `b` (m).
    pub fn shift_over(&self, a: f64, b: f64) -> f64 {
        self.max_over(a, b, |r| r.translation[0].hypot(r.translation[1]))
    }

    /// The larger of `f` of the two reaches round `s` (0 without reaches).
    fn max_round(&self, s: f64, f: impl Fn(&Reach) -> f64) -> f64 {
        let r = &self.reaches;
        if r.is_empty() {
            return 0.0;
        }
        let i = r.partition_point(|x| x.station_m <= s);
        f(&r[i.saturating_sub(1)]).max(f(&r[i.min(r.len() - 1)]))
    }

    /// The largest of `f` of the reaches that cover stations `a` to `b` (0 without).
    fn max_over(&self, a: f64, b: f64, f: impl Fn(&Reach) -> f64) -> f64 {
        self.covering(a, b).iter().map(f).fold(0.0, f64::max)
    }

    /// The largest one-sigma translation uncertainty of the reaches round `s` (m).
    pub fn weak_sigma_at(&self, s: f64) -> f64 {
        self.max_round(s, |r| r.weak_sigma_m)
    }

    /// The largest one-sigma translation uncertainty of the reaches that cover
    /// stations `a` to `b` (m).
    pub fn weak_sigma_over(&self, a: f64, b: f64) -> f64 {
        self.max_over(a, b, |r| r.weak_sigma_m)
    }

    /// The larger along-channel uncertainty (`along_sigma_m`) of the two reaches
    /// round `s` (m).
    pub fn along_sigma_at(&self, s: f64) -> f64 {
        self.max_round(s, |r| r.along_sigma_m)
    }

    /// The largest along-channel uncertainty of the reaches that cover stations `a`
    /// to `b` (m).
    pub fn along_sigma_over(&self, a: f64, b: f64) -> f64 {
        self.max_over(a, b, |r| r.along_sigma_m)
    }
}

/// The reference surface: a sample of its points, relative to their centroid, with
/// PCA normals and a k-d tree.
pub struct Surface {
    centre: [f64; 3],
    pts: Vec<[f64; 3]>,
    normals: Vec<[f64; 3]>,
    tree: ImmutableKdTree<f64, 3>,
    /// The median distance between neighbouring points (m): a sparse cloud's
    /// nearest point to a true pair is this far off along the surface.
    spacing_m: f64,
    /// Where the reference is: [`Near`].
    near: Near,
}

/// A pair sought no farther than this (m) is sought only in the cubes of this size
/// next to the reference's. An exact nearest-point search from far off the surface
/// (an epoch the fit slides metres away) visits much of the tree to prove its
/// answer: the unit test of a 30 m shift spent 95 % of its 68 s there, 9 s with
/// this.
const NEAR_CELL_M: f64 = 2.5;
/// At most this many columns (8 bytes each): a longer survey's are larger.
const NEAR_MAX_COLUMNS: usize = 4_000_000;

/// The reference's extent on a grid of [`NEAR_CELL_M`] columns: per column, the
/// lowest and highest cube (of that size) of a reference point in it or in the
/// eight columns around it. A point whose cube lies more than one cube below or
/// above that range, or outside the grid, has no reference point within
/// `NEAR_CELL_M`.
struct Near {
    /// The columns' and cubes' size (m): `NEAR_CELL_M`, or more over an extent of
    /// more than [`NEAR_MAX_COLUMNS`] of them.
    cell: f64,
    origin: [f64; 2],
    width: usize,
    height: usize,
    /// `(lowest, highest)` cube per column, row-major; `(i32::MAX, i32::MIN)` where empty.
    z: Vec<(i32, i32)>,
}

impl Near {
    fn new(pts: &[[f64; 3]]) -> Near {
        let (lo, hi) = pts.iter().fold(([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]), |(lo, hi), p| {
            ([lo[0].min(p[0]), lo[1].min(p[1])], [hi[0].max(p[0]), hi[1].max(p[1])])
        });
        let area = (hi[0] - lo[0] + 2.0 * NEAR_CELL_M) * (hi[1] - lo[1] + 2.0 * NEAR_CELL_M);
        let cell = NEAR_CELL_M.max((area / NEAR_MAX_COLUMNS as f64).sqrt());
        // one empty column of margin on each side
        let origin = [lo[0] - cell, lo[1] - cell];
        let width = ((hi[0] - origin[0]) / cell) as usize + 2;
        let height = ((hi[1] - origin[1]) / cell) as usize + 2;
        let mut own = vec![(i32::MAX, i32::MIN); width * height];
        for p in pts {
            let k = ((p[1] - origin[1]) / cell) as usize * width + ((p[0] - origin[0]) / cell) as usize;
            let c = (p[2] / cell).floor() as i32;
            own[k] = (own[k].0.min(c), own[k].1.max(c));
        }
        let mut z = own.clone();
        for r in 1..height - 1 {
            for c in 1..width - 1 {
                let k = r * width + c;
                for n in
                    [k - width - 1, k - width, k - width + 1, k - 1, k + 1, k + width - 1, k + width, k + width + 1]
                {
                    z[n] = (z[n].0.min(own[k].0), z[n].1.max(own[k].1));
                }
            }
        }
        Near { cell, origin, width, height, z }
    }

    /// Whether a reference point may lie within `self.cell` of `q`.
    fn may_reach(&self, q: &Vector3<f64>) -> bool {
        let (x, y) = ((q.x - self.origin[0]) / self.cell, (q.y - self.origin[1]) / self.cell);
        if !(x >= 0.0 && y >= 0.0 && (x as usize) < self.width && (y as usize) < self.height) {
            return false;
        }
        let (a, b) = self.z[y as usize * self.width + x as usize];
        let c = (q.z / self.cell).floor() as i32;
        a <= c.saturating_add(1) && c.saturating_sub(1) <= b
    }
}

impl Surface {
    /// The surface of `reference` (`None` for fewer than a dozen points).
    pub fn new(reference: &[[f64; 3]]) -> Option<Surface> {
        let refs = stride_sample(reference, MAX_REFERENCE);
        if refs.len() < NORMAL_K {
            return None;
        }
        let n = refs.len() as f64;
        let centre: [f64; 3] = std::array::from_fn(|a| refs.iter().map(|p| p[a]).sum::<f64>() / n);
        let pts: Vec<[f64; 3]> = refs.iter().map(|p| [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]]).collect();
        let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&pts).expect("points");
        let normals = normals(&pts, &tree);
        let k2 = NonZero::new(2).unwrap();
        let step = pts.len().div_ceil(2000).max(1);
        let spacing_m = median(
            pts.iter()
                .step_by(step)
                .map(|q| tree.query(q).nearest_n::<SquaredEuclidean<f64>>(k2).execute()[1].distance.sqrt())
                .collect(),
        );
        let near = Near::new(&pts);
        Some(Surface { centre, pts, normals, tree, spacing_m, near })
    }

    fn rel(&self, p: [f64; 3]) -> Vector3<f64> {
        Vector3::new(p[0] - self.centre[0], p[1] - self.centre[1], p[2] - self.centre[2])
    }

    /// A point's pair (relative coordinates): its residual along the nearest
    /// reference point's normal, that normal, and the squared distance to that point;
    /// none beyond `max_m`.
    fn pair(&self, q: &Vector3<f64>, max_m: f64) -> Option<(f64, Vector3<f64>, f64)> {
        if max_m <= self.near.cell && !self.near.may_reach(q) {
            return None;
        }
        let nn = self.tree.query(&[q.x, q.y, q.z]).nearest_one::<SquaredEuclidean<f64>>().execute();
        if nn.distance > max_m * max_m {
            return None;
        }
        let r = self.pts[nn.item as usize];
        let nv = Vector3::from(self.normals[nn.item as usize]);
        Some(((q - Vector3::new(r[0], r[1], r[2])).dot(&nv), nv, nn.distance))
    }

    /// The |distance| of a world point to the surface: along the nearest reference
    /// point's normal where that point lies within `near_m`, else the distance to it,
    /// at most `cap_m`.
    /// With it, whether that reference point's surface is steep (a wall's, stable
    /// ground: [`FLAT_NZ`]).
    pub fn distance(&self, p: [f64; 3], near_m: f64, cap_m: f64) -> (f64, bool) {
        let q = self.rel(p);
        let nn = self.tree.query(&[q.x, q.y, q.z]).nearest_one::<SquaredEuclidean<f64>>().execute();
        let d = nn.distance.sqrt();
        let nv = Vector3::from(self.normals[nn.item as usize]);
        let steep = nv.z.abs() < FLAT_NZ;
        if d > near_m {
            return (d.min(cap_m), steep);
        }
        let r = self.pts[nn.item as usize];
        ((q - Vector3::new(r[0], r[1], r[2])).dot(&nv).abs(), steep)
    }
}

/// Unit normals of `pts` by PCA of each point's `NORMAL_K` nearest neighbours.
pub fn normals(pts: &[[f64; 3]], tree: &ImmutableKdTree<f64, 3>) -> Vec<[f64; 3]> {
    let k = NonZero::new(NORMAL_K.min(pts.len()).max(1)).unwrap();
    pts.par_iter()
        .map(|q| {
            let nn = tree.query(q).nearest_n::<SquaredEuclidean<f64>>(k).execute();
            let idx: Vec<usize> = nn.iter().map(|r| r.item as usize).collect();
            pca_normal(idx.iter().map(|&i| pts[i]))
        })
        .collect()
}

/// The direction of least spread of a set of points (unit; z ≥ 0 by convention;
/// up for fewer than 3 points).
pub fn pca_normal(pts: impl Iterator<Item = [f64; 3]> + Clone) -> [f64; 3] {
    crate::geom::pca_plane(pts).map_or([0.0, 0.0, 1.0], |p| p.normal)
}

/// A Morton curve through points ([`crate::knn::morton_order`]): the order to query
/// the reference's tree in, so that neighbouring queries touch neighbouring memory
/// (a map's points, sampled by stride, lie metres apart in their stored order).
fn curve(pts: &[Vector3<f64>]) -> Vec<usize> {
    crate::knn::morton_order(&pts.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>())
}

/// `f(i)` of every point index, evaluated along `order` (a [`curve`]) and returned
/// in the indices' own order, so that what is summed from them stays the same.
fn along<T: Send>(order: &[usize], f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let got: Vec<T> = order.par_iter().map(|&i| f(i)).collect();
    let mut out: Vec<Option<T>> = std::iter::repeat_with(|| None).take(order.len()).collect();
    for (&i, v) in order.iter().zip(got) {
        out[i] = Some(v);
    }
    out.into_iter().map(|v| v.expect("a curve visits every point")).collect()
}

fn stride_sample(pts: &[[f64; 3]], max: usize) -> Vec<[f64; 3]> {
    let step = pts.len().div_ceil(max.max(1)).max(1);
    pts.iter().step_by(step).copied().collect()
}

/// Mean height of square cells (`cell` m) of a cloud.
struct HeightMap {
    cell: f64,
    cells: HashMap<(i64, i64), (f64, u32)>,
}

impl HeightMap {
    fn new(pts: &[[f64; 3]], cell: f64) -> HeightMap {
        let mut cells: HashMap<(i64, i64), (f64, u32)> = HashMap::new();
        for p in pts {
            let e = cells.entry(((p[0] / cell).floor() as i64, (p[1] / cell).floor() as i64)).or_default();
            e.0 += p[2];
            e.1 += 1;
        }
        HeightMap { cell, cells }
    }

    fn mean(&self, key: (i64, i64)) -> Option<f64> {
        self.cells.get(&key).filter(|c| c.1 >= 2).map(|c| c.0 / c.1 as f64)
    }
}

/// A dense patch of a height map, for the search's lookups (NaN: no data).
struct Patch {
    i0: i64,
    j0: i64,
    w: usize,
    h: usize,
    cell: f64,
    z: Vec<f64>,
}

impl Patch {
    fn of(m: &HeightMap, lo: [f64; 2], hi: [f64; 2]) -> Patch {
        let (i0, j0) = ((lo[0] / m.cell).floor() as i64, (lo[1] / m.cell).floor() as i64);
        let (i1, j1) = ((hi[0] / m.cell).ceil() as i64, (hi[1] / m.cell).ceil() as i64);
        let (w, h) = ((i1 - i0 + 1).max(1) as usize, (j1 - j0 + 1).max(1) as usize);
        let mut z = vec![f64::NAN; w * h];
        for j in 0..h {
            for i in 0..w {
                if let Some(v) = m.mean((i0 + i as i64, j0 + j as i64)) {
                    z[j * w + i] = v;
                }
            }
        }
        Patch { i0, j0, w, h, cell: m.cell, z }
    }

    /// Bilinear height at a world position (NaN where a corner has no data).
    fn at(&self, x: f64, y: f64) -> f64 {
        let (u, v) = (x / self.cell - 0.5 - self.i0 as f64, y / self.cell - 0.5 - self.j0 as f64);
        let (iu, iv) = (u.floor(), v.floor());
        if iu < 0.0 || iv < 0.0 || iu as usize + 1 >= self.w || iv as usize + 1 >= self.h {
            return f64::NAN;
        }
        let (i, j, fu, fv) = (iu as usize, iv as usize, u - iu, v - iv);
        let z = |a: usize, b: usize| self.z[b * self.w + a];
        let (z00, z10, z01, z11) = (z(i, j), z(i + 1, j), z(i, j + 1), z(i + 1, j + 1));
        (z00 * (1.0 - fu) + z10 * fu) * (1.0 - fv) + (z01 * (1.0 - fu) + z11 * fu) * fv
    }
}

/// A candidate of the coarse search: yaw (rad) about the reach's centre and
/// horizontal shift, with the vertical shift and the cost it gives.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Coarse {
    yaw: f64,
    t: [f64; 2],
    dz: f64,
    cost: f64,
}

/// The reference cells of one reach: (x, y, z) of their centres, and whether each
/// is steep (a wall's: the vertical shift is taken on those).
struct ReachCells {
    station_m: f64,
    centre: [f64; 3],
    cells: Vec<[f64; 3]>,
    steep: Vec<bool>,
}

/// How well `c` lays the later epoch's height patch on the reference cells: the
/// vertical shift is the median difference, the cost the mean |difference| about it
/// (each at most 2 m), with a penalty for cells the patch does not cover.
fn coarse_cost(rc: &ReachCells, patch: &Patch, yaw: f64, t: [f64; 2]) -> Option<(f64, f64)> {
    let (cells, o) = (&rc.cells, rc.centre);
    let back = Rotation2::new(yaw).inverse();
    let mut d: Vec<f64> = Vec::with_capacity(cells.len());
    let mut d_steep: Vec<f64> = Vec::with_capacity(cells.len());
    for (p, &steep) in cells.iter().zip(&rc.steep) {
        // the later epoch's position that lands on p: R(−yaw)(p − o − t) + o
        let q = back * Vector2::new(p[0] - o[0] - t[0], p[1] - o[1] - t[1]);
        let z = patch.at(q.x + o[0], q.y + o[1]);
        if z.is_finite() {
            d.push(p[2] - z);
            if steep {
                d_steep.push(p[2] - z);
            }
        }
    }
    if d.len() * 3 < cells.len() || d.len() < 20 {
        return None;
    }
    let dz = median(if d_steep.len() >= 20 { d_steep } else { d.clone() });
    let cover = d.len() as f64 / cells.len() as f64;
    let cost = d.iter().map(|v| (v - dz).abs().min(2.0)).sum::<f64>() / d.len() as f64 + 2.0 * (1.0 - cover);
    Some((dz, cost))
}

/// The best candidate on a grid of yaws and shifts round `about`.
fn search(cells: &ReachCells, patch: &Patch, about: Coarse, span: (f64, f64), step: (f64, f64), prior: f64) -> Coarse {
    let ny = (span.0 / step.0).round() as i64;
    let nt = (span.1 / step.1).round() as i64;
    let mut best = Coarse { cost: f64::INFINITY, ..about };
    for a in -ny..=ny {
        let yaw = about.yaw + a as f64 * step.0;
        for i in -nt..=nt {
            for j in -nt..=nt {
                let t = [about.t[0] + i as f64 * step.1, about.t[1] + j as f64 * step.1];
                if let Some((dz, cost)) = coarse_cost(cells, patch, yaw, t) {
                    // a faint pull towards the centre of the search breaks ties in a
                    // direction the relief leaves free
                    let cost = cost + prior * ((t[0] - about.t[0]).powi(2) + (t[1] - about.t[1]).powi(2));
                    if cost < best.cost {
                        best = Coarse { yaw, t, dz, cost };
                    }
                }
            }
        }
    }
    best
}

/// The component-wise median of candidates.
fn median_coarse(c: &[Coarse]) -> Coarse {
    Coarse {
        yaw: median(c.iter().map(|c| c.yaw).collect()),
        t: [median(c.iter().map(|c| c.t[0]).collect()), median(c.iter().map(|c| c.t[1]).collect())],
        dz: median(c.iter().map(|c| c.dz).collect()),
        cost: median(c.iter().map(|c| c.cost).collect()),
    }
}

/// Point-to-plane ICP of `pts` (relative to the surface's centroid) about `o`
/// (relative), from `rot`/`t`, its robust band starting at `band0` and the points in
/// `changed` cells left out. Returns the reach's fit.
fn fine_fit(
    surface: &Surface,
    pts: &[Vector3<f64>],
    o: Vector3<f64>,
    mut rot: Rotation3<f64>,
    mut t: Vector3<f64>,
    (changed, band0): (&Changed, f64),
) -> Option<(Rotation3<f64>, Vector3<f64>, FitStats)> {
    let mut band = band0;
    let mut prev_band = f64::INFINITY;
    let mut stats = FitStats::default();
    let order = curve(pts);
    for it in 0..MAX_ITERATIONS {
        stats.iterations = it + 1;
        let pairs: Vec<(Vector3<f64>, f64, Vector3<f64>)> = along(&order, |i| {
            let q = rot * (pts[i] - o) + o + t;
            if changed.contains(&cell_of(&q)) {
                return None;
            }
            surface.pair(&q, (2.5 * band).max(0.5).max(3.0 * surface.spacing_m)).map(|(r, nv, _)| (q, r, nv))
        })
        .into_iter()
        .flatten()
        .collect();
        if pairs.len() < MIN_REACH_PAIRS {
            return None;
        }
        let steep: Vec<f64> = pairs.iter().filter(|p| p.2.z.abs() < FLAT_NZ).map(|p| p.1.abs()).collect();
        let med_abs = if steep.len() >= MIN_REACH_PAIRS / 3 {
            median(steep)
        } else {
            median(pairs.iter().map(|p| p.1.abs()).collect())
        };
        band = (3.0 * 1.4826 * med_abs).clamp(BAND_FLOOR_M, band);
        let (mut a, mut b) = (Matrix6::zeros(), Vector6::zeros());
        let (mut n, mut wsum, mut r2) = (0usize, 0.0, 0.0);
        for (q, r, nv) in &pairs {
            if r.abs() > band {
                continue;
            }
            let class = if nv.z.abs() < FLAT_NZ { 1.0 } else { FLAT_WEIGHT };
            let w = class * (1.0 - (r / band).powi(2)).powi(2);
            let c = (q - o).cross(nv);
            let j = Vector6::new(c.x, c.y, c.z, nv.x, nv.y, nv.z);
            a += w * j * j.transpose();
            b -= w * j * *r;
            n += 1;
            wsum += w;
            r2 += w * r * r;
        }
        if n < MIN_REACH_PAIRS {
            return None;
        }
        stats.pairs = pairs.len();
        stats.stable = n;
        stats.band = band;
        stats.rms = (r2 / wsum.max(1e-12)).sqrt();
        // damped, only enough to keep the solve conditioned: a direction the reach's
        // relief leaves free has no gradient and keeps its coarse value. (At 1e-4 of
        // the trace, the damping shrank the step along a weak direction to a third or
        // less, and most fits stopped at MAX_ITERATIONS short of their minimum.)
        let damp = DAMPING * a.trace();
        let a_d = a + Matrix6::identity() * damp;
        let x = a_d.lu().solve(&b)?;
        // the translation's covariance: the residual variance through the normal
        // matrix (rotation's coupling included)
        if let Some(inv) = a_d.try_inverse() {
            let var = r2 / wsum.max(1e-12);
            let ct: Matrix3<f64> = inv.fixed_view::<3, 3>(3, 3).into_owned() * var * (wsum / n as f64);
            let e = ct.symmetric_eigen();
            let k = (0..3).max_by(|&i, &j| e.eigenvalues[i].total_cmp(&e.eigenvalues[j])).unwrap();
            stats.weak_sigma = e.eigenvalues[k].max(0.0).sqrt();
            let v = e.eigenvectors.column(k);
            stats.weak_direction = [v[0], v[1], v[2]];
        }
        let step = Rotation3::new(Vector3::new(x[0], x[1], x[2]));
        rot = step * rot;
        t = step * t + Vector3::new(x[3], x[4], x[5]);
        // a reach slid this far is not registered whatever its fit ends at
        // (`ReachCheck::beyond_search`): no use fitting it further
        if t.x.hypot(t.y) > SEARCH_M + GIVE_UP_BEYOND_M {
            break;
        }
        let settled = band >= prev_band;
        prev_band = band;
        if settled && x.fixed_rows::<3>(0).norm() < 2e-5 && x.fixed_rows::<3>(3).norm() < 1e-3 {
            break;
        }
    }
    Some((rot, t, stats))
}

/// Cells of a reach (relative frame, [`CHANGE_CELL_M`] cubes) that the fit leaves out.
type Changed = std::collections::HashSet<[i64; 3]>;

/// The cube of [`CHANGE_CELL_M`] a point lies in.
fn cell_of(q: &Vector3<f64>) -> [i64; 3] {
    [q.x, q.y, q.z].map(|v| (v / CHANGE_CELL_M).floor() as i64)
}

/// Size of the cells in which a reach's change is told from its noise (m), the pairs
/// a cell needs for that, and the least offset (m) a cell's median must show.
const CHANGE_CELL_M: f64 = 2.0;
const CHANGE_CELL_PAIRS: usize = 12;
const CHANGE_FLOOR_M: f64 = 0.03;

/// The cells where the later epoch, under a reach's fit, lies off the reference as
/// a whole: the median of a cell's point-to-plane residuals (its normals turned to
/// agree) beyond three robust spreads of the reach's cell medians, and at least
/// [`CHANGE_FLOOR_M`]. A deposit's thin margin, a talus' toe or an aggraded
/// stretch's ramp lies inside the robust band point by point, all on one side, and
/// pulls the fit with it; cell by cell it shows as change.
/// With them, which way the change lies (`rise`, [`Rise`]).
fn changed_cells(
    surface: &Surface,
    pts: &[Vector3<f64>],
    o: Vector3<f64>,
    (rot, t): (&Rotation3<f64>, &Vector3<f64>),
    band: f64,
) -> (Changed, Rise) {
    let mut pairs: Vec<([i64; 3], f64, Vector3<f64>)> = along(&curve(pts), |i| {
        let q = rot * (pts[i] - o) + o + t;
        surface.pair(&q, (2.5 * band).max(0.5)).map(|(r, nv, _)| (cell_of(&q), r, nv))
    })
    .into_iter()
    .flatten()
    .collect();
    // stable: by cell, then in the points' order
    pairs.sort_by_key(|p| p.0);
    // per cell: its cube, its median residual, and that offset's vertical part
    // (the residual lies along the cell's first normal) times its pairs
    let cells: Vec<([i64; 3], f64, f64)> = pairs
        .chunk_by(|a, b| a.0 == b.0)
        .filter(|c| c.len() >= CHANGE_CELL_PAIRS)
        .map(|c| {
            let n0 = c[0].2;
            let m = median(c.iter().map(|p| if p.2.dot(&n0) < 0.0 { -p.1 } else { p.1 }).collect());
            (c[0].0, m, m * n0.z * c.len() as f64)
        })
        .collect();
    if cells.len() < 10 {
        return (Changed::new(), Rise::default());
    }
    // the cells' own spread: neighbouring points share their keyframe's pose error,
    // so a cell's median scatters more than its points' noise over √n would say
    let spread = 1.4826 * median(cells.iter().map(|c| c.1.abs()).collect());
    let limit = (3.0 * spread).max(CHANGE_FLOOR_M);
    let changed: Vec<&([i64; 3], f64, f64)> = cells.iter().filter(|c| c.1.abs() > limit).collect();
    let (sum, abs) = changed.iter().fold((0.0, 0.0), |(s, a), c| (s + c.2, a + c.2.abs()));
    let rise = Rise(if abs > 0.0 { sum / abs } else { 0.0 });
    (changed.into_iter().map(|c| c.0).collect(), rise)
}

/// Which way a reach's changed cells lie from the reference, vertically: from −1
/// (all below: erosion) through 0 (none, or as much each way) to +1 (all above:
/// deposition), their offsets' vertical parts weighted by their pairs. Change left
/// in a fit pulls it towards itself: deposition lowers a reach's vertical shift,
/// erosion raises it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Rise(pub f64);

/// A reach's changed cells lie this much more on one side than the other
/// ([`Rise`]) for its departure from its neighbours' heights the other way to be
/// told from a pull (`level_reaches`).
const RISE_ONE_SIDED: f64 = 0.5;

impl Rise {
    /// Whether a vertical departure `dev` of a reach (m, its shift above its
    /// neighbours') goes against the pull of its change: deposition could not have
    /// raised it, nor erosion lowered it.
    fn against(self, dev: f64) -> bool {
        (self.0 >= RISE_ONE_SIDED && dev > 0.0) || (self.0 <= -RISE_ONE_SIDED && dev < 0.0)
    }
}

/// A point's squared point-to-plane residual capped at `cap` (paired within `2·cap`,
/// or three point spacings), with its reference normal; an unpaired point counts as
/// capped, with no normal.
fn capped_sq(surface: &Surface, q: &Vector3<f64>, cap: f64) -> (f64, Option<Vector3<f64>>) {
    match surface.pair(q, (2.0 * cap).max(3.0 * surface.spacing_m)) {
        Some((r, nv, _)) => (r.powi(2).min(cap * cap), Some(nv)),
        None => (cap * cap, None),
    }
}

/// How well a reach's points lie on the reference under `(rot, t)` about `o`: the
/// mean of their [`capped_sq`] residuals, weighted as the fine fit weighs them
/// (flat surfaces by [`FLAT_WEIGHT`]). Summed in the points' order.
fn capped_cost(
    surface: &Surface,
    pts: &[Vector3<f64>],
    o: Vector3<f64>,
    rot: &Rotation3<f64>,
    t: &Vector3<f64>,
    cap: f64,
) -> f64 {
    let each: Vec<(f64, f64)> = along(&curve(pts), |i| {
        let (r2, nv) = capped_sq(surface, &(rot * (pts[i] - o) + o + t), cap);
        let w = match nv {
            Some(nv) if nv.z.abs() >= FLAT_NZ => FLAT_WEIGHT,
            _ => 1.0,
        };
        (w * r2, w)
    });
    let (sum, w) = each.iter().fold((0.0, 0.0), |a, e| (a.0 + e.0, a.1 + e.1));
    sum / w.max(1e-12)
}

/// A reach is fitted again from its neighbours' transforms where its own fit moves
/// its centre this far (m) from where they would.
const RESTART_M: f64 = 0.3;
/// Fits that lay a reach's points within this fraction of the best one's capped
/// cost are as good as it.
const TIE: f64 = 0.02;

/// The shift along the channel (`dir`, horizontal unit, relative frame) that best
/// lays the reach's across-facing surfaces (risers of a step-pool bed, boulders' and
/// bends' faces: points whose own normal `nrm` faces along `dir`) on the reference,
/// by direct search over ±[`SLIDE_M`]: the sum of their squared point-to-plane
/// residuals, each capped at `cap` (re-paired at every shift).
///
/// ICP alone cannot be trusted with this direction: walls, most of a reach's surface,
/// are indifferent to it, and the robust band that the walls' small residuals shrink
/// rejects exactly the faces that are misplaced along it, so the fit stays near its
/// coarse start.
fn slide(
    surface: &Surface,
    pts: &[Vector3<f64>],
    nrm: &[Vector3<f64>],
    o: Vector3<f64>,
    (rot, t): (&Rotation3<f64>, &Vector3<f64>),
    dir: Vector3<f64>,
    cap: f64,
) -> f64 {
    let faces: Vec<Vector3<f64>> = pts
        .iter()
        .zip(nrm)
        .filter(|(_, n)| (rot * *n).dot(&dir).abs() >= SLIDE_FACING)
        .map(|(p, _)| rot * (p - o) + o + t)
        .collect();
    if faces.len() < MIN_REACH_PAIRS / 3 {
        return 0.0;
    }
    // summed in the points' order, so the same whatever the thread count
    let order = curve(&faces);
    let cost = |u: f64| -> f64 { along(&order, |i| capped_sq(surface, &(faces[i] + dir * u), cap).0).iter().sum() };
    let best = |about: f64, span: f64, step: f64| -> f64 {
        let n = (span / step).round() as i64;
        let mut b = (f64::INFINITY, about);
        for i in -n..=n {
            let u = about + i as f64 * step;
            let c = cost(u);
            // ties (a reach with no such faces) keep the smaller shift
            if c < b.0 - 1e-12 || (c <= b.0 + 1e-12 && u.abs() < b.1.abs()) {
                b = (c, u);
            }
        }
        b.1
    };
    let u = best(0.0, SLIDE_M, 0.2);
    best(u, 0.2, 0.04)
}

/// The horizontal direction in which the chainage grows at `p` (unit; x where it
/// does not change there).
fn along_channel(station: &(dyn Fn([f64; 3]) -> f64 + Sync), p: [f64; 3]) -> Vector3<f64> {
    let h = 2.0;
    let ds = |a: usize| {
        let (mut lo, mut hi) = (p, p);
        lo[a] -= h;
        hi[a] += h;
        station(hi) - station(lo)
    };
    let g = Vector3::new(ds(0), ds(1), 0.0);
    if g.norm() > 1e-9 { g.normalize() } else { Vector3::x() }
}

#[derive(Debug, Clone, Copy, Default)]
struct FitStats {
    iterations: usize,
    pairs: usize,
    stable: usize,
    band: f64,
    rms: f64,
    weak_sigma: f64,
    weak_direction: [f64; 3],
    /// Which way the cells left out as changed lie.
    rise: Rise,
}

/// Registers `moving` (the later epoch) onto `reference`, reach by reach along the
/// reference's chainage (`station` gives a point's).
pub fn align(reference: &[[f64; 3]], moving: &[[f64; 3]], station: &(dyn Fn([f64; 3]) -> f64 + Sync)) -> Alignment {
    register(reference, moving, station).0
}

fn align_on(
    surface: &Surface,
    reference: &[[f64; 3]],
    moving: &[[f64; 3]],
    mov: &[[f64; 3]],
    station: &(dyn Fn([f64; 3]) -> f64 + Sync),
) -> Alignment {
    let before = {
        let res: Vec<f64> =
            mov.par_iter().filter_map(|p| surface.pair(&surface.rel(*p), 2.0).map(|x| x.0.abs())).collect();
        median(res)
    };
    // 1. coarse: height maps of both epochs at 2 m and 1 m
    let ref_grid = stride_sample(reference, MAX_MOVING_GRID);
    let mov_grid = stride_sample(moving, MAX_MOVING_GRID);
    let ((ref2, ref1), (mov2, mov1)) = rayon::join(
        || (HeightMap::new(&ref_grid, 2.0), HeightMap::new(&ref_grid, 1.0)),
        || (HeightMap::new(&mov_grid, 2.0), HeightMap::new(&mov_grid, 1.0)),
    );
    // each cell: its station, centre and whether it is steeper than 45° (from its
    // neighbours' heights)
    let cell_stations = |m: &HeightMap| -> Vec<(f64, [f64; 3], bool)> {
        // (cell key, (mean height, count))
        type Cell<'a> = (&'a (i64, i64), &'a (f64, u32));
        let mut keys: Vec<Cell> = m.cells.iter().filter(|c| c.1.1 >= 2).collect();
        keys.sort_unstable_by_key(|k| *k.0);
        keys.par_iter()
            .map(|(k, v)| {
                let z = v.0 / v.1 as f64;
                let p = [(k.0 as f64 + 0.5) * m.cell, (k.1 as f64 + 0.5) * m.cell, z];
                let grad = [(1, 0), (-1, 0), (0, 1), (0, -1)]
                    .iter()
                    .filter_map(|d| m.mean((k.0 + d.0, k.1 + d.1)))
                    .map(|n| (n - z).abs() / m.cell)
                    .fold(0.0, f64::max);
                (station(p), p, grad > 1.0)
            })
            .collect()
    };
    let (cells2, cells1) = (cell_stations(&ref2), cell_stations(&ref1));
    // the reaches: where the later epoch has points (its stations as it lies)
    let mov_st: Vec<f64> = mov.par_iter().map(|p| station(*p)).collect();
    let mut sorted = mov_st.clone();
    sorted.sort_by(f64::total_cmp);
    let (lo, hi) = (sorted[sorted.len() / 100], sorted[sorted.len() - 1 - sorted.len() / 100]);
    let count = (((hi - lo) / REACH_STEP_M).floor() as usize + 1).max(1);
    let centres: Vec<f64> = (0..count).map(|k| lo + (k as f64 + 0.5) * ((hi - lo) / count as f64)).collect();
    let cells_of = |all: &[(f64, [f64; 3], bool)], s: f64| -> ReachCells {
        let inside: Vec<&(f64, [f64; 3], bool)> = all.iter().filter(|c| (c.0 - s).abs() <= REACH_HALF_M).collect();
        let cells: Vec<[f64; 3]> = inside.iter().map(|c| c.1).collect();
        let steep: Vec<bool> = inside.iter().map(|c| c.2).collect();
        let n = cells.len().max(1) as f64;
        let centre = std::array::from_fn(|a| cells.iter().map(|p| p[a]).sum::<f64>() / n);
        ReachCells { station_m: s, centre, cells, steep }
    };
    let patch_of = |m: &HeightMap, rc: &ReachCells, margin: f64| {
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for p in &rc.cells {
            for a in 0..2 {
                lo[a] = lo[a].min(p[a] - margin);
                hi[a] = hi[a].max(p[a] + margin);
            }
        }
        Patch::of(m, lo, hi)
    };
    let zero = Coarse { yaw: 0.0, t: [0.0; 2], dz: 0.0, cost: f64::INFINITY };
    let margin = SEARCH_M + REACH_HALF_M * SEARCH_DEG.to_radians() + 4.0;
    // pass 1: each reach on its own, ±SEARCH_M at 2 m, then ±2 m at 0.5 m on 1-m cells
    let first: Vec<Option<Coarse>> = centres
        .par_iter()
        .map(|&s| {
            let rc2 = cells_of(&cells2, s);
            if rc2.cells.len() < 40 {
                return None;
            }
            let p2 = patch_of(&mov2, &rc2, margin);
            let c = search(&rc2, &p2, zero, (SEARCH_DEG.to_radians(), SEARCH_M), (1.5f64.to_radians(), 2.0), 0.0);
            // then finer on 1-m cells, where the later epoch is dense enough for them
            let rc1 = cells_of(&cells1, s);
            let p1 = patch_of(&mov1, &rc1, margin);
            let fine = search(&rc1, &p1, c, (1.5f64.to_radians(), 2.0), (0.75f64.to_radians(), 0.5), 0.0);
            let c = if fine.cost.is_finite() { fine } else { c };
            c.cost.is_finite().then_some(c)
        })
        .collect();
    // pass 2: round the median of the neighbouring reaches, finer, with a faint pull
    let coarse: Vec<Option<(Coarse, ReachCells)>> = (0..count)
        .into_par_iter()
        .map(|k| {
            let near: Vec<Coarse> = (k.saturating_sub(2)..(k + 3).min(count)).filter_map(|i| first[i]).collect();
            if near.is_empty() {
                return None;
            }
            let prior = median_coarse(&near);
            // on 1-m cells, or 2-m ones where the later epoch is too sparse for those
            let mut found = None;
            for (all, moved, least) in [(&cells1, &mov1, 80), (&cells2, &mov2, 40)] {
                let rc = cells_of(all, centres[k]);
                if rc.cells.len() < least {
                    continue;
                }
                let p = patch_of(moved, &rc, margin);
                let c = search(&rc, &p, prior, (1.0f64.to_radians(), 1.5), (0.5f64.to_radians(), 0.25), 0.005);
                if c.cost.is_finite() {
                    found = Some((c, rc));
                    break;
                }
            }
            found
        })
        .collect();

    // 2. fine: ICP per reach from its coarse estimate
    let rel_mov: Vec<Vector3<f64>> = mov.iter().map(|p| surface.rel(*p)).collect();
    // the later epoch's own normals, for the along-channel search
    let mov_normals: Vec<Vector3<f64>> = {
        let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(mov).expect("points");
        normals(mov, &tree).into_iter().map(Vector3::from).collect()
    };
    let mut by_station: Vec<usize> = (0..mov.len()).collect();
    by_station.sort_by(|&a, &b| mov_st[a].total_cmp(&mov_st[b]).then(a.cmp(&b)));
    // the reach's points: the later epoch's where the coarse estimate puts them
    // (candidates by their own chainage, within the shift of it), with their normals
    let start =
        |c: &Coarse| (Rotation3::from_axis_angle(&Vector3::z_axis(), c.yaw), Vector3::new(c.t[0], c.t[1], c.dz));
    let reach_points = |c: &Coarse, rc: &ReachCells| -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let o = surface.rel(rc.centre);
        let (rot0, t0) = start(c);
        let slack = REACH_HALF_M + c.t[0].hypot(c.t[1]) + 2.0;
        let a = by_station.partition_point(|&i| mov_st[i] < rc.station_m - slack);
        let b = by_station.partition_point(|&i| mov_st[i] <= rc.station_m + slack);
        let mut idx: Vec<usize> = by_station[a..b].to_vec();
        idx.sort_unstable();
        idx.iter()
            .map(|&i| (rel_mov[i], mov_normals[i]))
            .filter(|(p, _)| {
                let q = rot0 * (*p - o) + o + t0;
                let w = [q.x + surface.centre[0], q.y + surface.centre[1], q.z + surface.centre[2]];
                (station(w) - rc.station_m).abs() <= REACH_HALF_M
            })
            .unzip()
    };
    // ICP, then along the channel by direct search, and ICP again from there
    let fit_from = |pts: &[Vector3<f64>], nrm: &[Vector3<f64>], rc: &ReachCells, rot0, t0| {
        let o = surface.rel(rc.centre);
        let none = Changed::new();
        let (rot, t, st) = fine_fit(surface, pts, o, rot0, t0, (&none, BAND_START_M))?;
        let dir = along_channel(station, rc.centre);
        let u = slide(surface, pts, nrm, o, (&rot, &t), dir, st.band.max(SLIDE_CAP_FLOOR_M));
        let (rot, t, st) =
            if u != 0.0 { fine_fit(surface, pts, o, rot, t + dir * u, (&none, BAND_START_M))? } else { (rot, t, st) };
        // again without the cells that changed as a whole
        let (changed, rise) = changed_cells(surface, pts, o, (&rot, &t), st.band);
        if changed.is_empty() {
            return Some((rot, t, st));
        }
        // from where it is, its band at twice the one it ended with
        let (rot, t, st) =
            fine_fit(surface, pts, o, rot, t, (&changed, (2.0 * st.band).min(BAND_START_M))).unwrap_or((rot, t, st));
        Some((rot, t, FitStats { rise, ..st }))
    };
    type Fit = (Rotation3<f64>, Vector3<f64>, FitStats);
    // a reach's fit with its points and their normals
    type ReachFit = (Fit, Vec<Vector3<f64>>, Vec<Vector3<f64>>);
    let first: Vec<Option<ReachFit>> = coarse
        .par_iter()
        .map(|c| {
            let (c, rc) = c.as_ref()?;
            let (pts, nrm) = reach_points(c, rc);
            let (rot0, t0) = start(c);
            let fit = fit_from(&pts, &nrm, rc, rot0, t0)?;
            Some((fit, pts, nrm))
        })
        .collect();
    // a reach whose coarse start lay in another basin than its neighbours' fits: on
    // gullygen `paper` 3 the 0.45 m aggradation led one reach's coarse search 1 m
    // off along the one wall it has, where ICP found a minimum as low (to 1 %) as the
    // one its neighbours imply. Where a reach's fit moves its centre more than
    // RESTART_M from where its neighbours (two either side, the median) would, it is
    // fitted again from each adjacent neighbour's transform, and of the fits that lay
    // its points within TIE of the best, the one nearest the neighbours' is kept
    let moved_by = |n: usize, o: Vector3<f64>| -> Option<Vector3<f64>> {
        let (Some(Some((_, nrc))), Some(Some((nf, _, _)))) = (coarse.get(n), first.get(n)) else { return None };
        let on = surface.rel(nrc.centre);
        // the neighbour's transform about `o`: its translation there
        Some(nf.0 * (o - on) + on - o + nf.1)
    };
    let fits: Vec<Option<(Reach, usize, usize)>> = (0..count)
        .into_par_iter()
        .map(|k| {
            let ((c, rc), (own, pts, nrm)) = (coarse[k].as_ref()?, first[k].as_ref()?);
            let o = surface.rel(rc.centre);
            let near: Vec<Vector3<f64>> =
                [k.wrapping_sub(2), k.wrapping_sub(1), k + 1, k + 2].iter().filter_map(|&n| moved_by(n, o)).collect();
            let expected =
                (near.len() >= 2).then(|| Vector3::from_fn(|a, _| median(near.iter().map(|v| v[a]).collect())));
            let mut best = *own;
            if let Some(e) = expected.filter(|e| (e - own.1).norm() > RESTART_M) {
                let cap = own.2.band.max(SLIDE_CAP_FLOOR_M);
                let mut cands = vec![(capped_cost(surface, pts, o, &own.0, &own.1, cap), *own)];
                for n in [k.wrapping_sub(1), k + 1] {
                    let (Some(t_n), Some(Some((nf, _, _)))) = (moved_by(n, o), first.get(n)) else { continue };
                    if let Some(f) = fit_from(pts, nrm, rc, nf.0, t_n) {
                        cands.push((capped_cost(surface, pts, o, &f.0, &f.1, cap), f));
                    }
                }
                let least = cands.iter().map(|c| c.0).fold(f64::INFINITY, f64::min);
                let tied: Vec<Fit> = cands.into_iter().filter(|c| c.0 <= least * (1.0 + TIE)).map(|c| c.1).collect();
                // fits as good as each other this far apart: the reach does not tell
                // which is right, and its translation is that uncertain
                let spread = tied.iter().flat_map(|a| tied.iter().map(move |b| (a.1 - b.1).norm())).fold(0.0, f64::max);
                if let Some(f) = tied.into_iter().min_by(|a, b| (a.1 - e).norm().total_cmp(&(b.1 - e).norm())) {
                    best = f;
                    best.2.weak_sigma = best.2.weak_sigma.max(spread / 2.0);
                }
            }
            let (rot, t, st) = best;
            let m = *rot.matrix();
            let (yaw_deg, tilt_deg) = yaw_tilt(&m);
            let reach = Reach {
                station_m: rc.station_m,
                centre: rc.centre,
                rotation: to_array(&m),
                translation: [t.x, t.y, t.z],
                yaw_deg,
                tilt_deg,
                coarse_shift: [c.t[0], c.t[1], c.dz],
                coarse_yaw_deg: c.yaw.to_degrees(),
                coarse_cost_m: c.cost,
                stable_pairs: st.stable,
                rms_m: st.rms,
                band_m: st.band,
                weak_sigma_m: st.weak_sigma,
                weak_direction: st.weak_direction,
                along: along_channel(station, rc.centre).into(),
                along_sigma_m: 0.0,
                levelled_m: 0.0,
                levelled_slope: None,
                departure_kept_m: None,
                rise: st.rise,
            };
            Some((reach, st.iterations, st.pairs))
        })
        .collect();
    let mut al = Alignment::identity();
    al.median_residual_before_m = before;
    for (r, it, pairs) in fits.into_iter().flatten() {
        al.iterations += it;
        al.pairs += pairs;
        al.stable_pairs += r.stable_pairs;
        al.reaches.push(r);
    }
    if al.reaches.is_empty() {
        return al;
    }
    level_reaches(&mut al.reaches);
    along_sigmas(&mut al.reaches);
    summarise(&mut al);
    // the residual after: each point by the blended deformation, inliers of a
    // robust band over all of them
    let res: Vec<f64> = mov
        .par_iter()
        .filter_map(|p| {
            let q = al.apply_located(*p, station);
            surface.pair(&surface.rel(q), 0.5).map(|x| x.0)
        })
        .collect();
    let med_abs = median(res.iter().map(|r| r.abs()).collect());
    let band = (3.0 * 1.4826 * med_abs).max(BAND_FLOOR_M);
    let stable: Vec<f64> = res.into_iter().filter(|r| r.abs() <= band).collect();
    al.median_residual_after_m = median(stable.iter().map(|r| r.abs()).collect());
    al.rms_residual_after_m = (stable.iter().map(|r| r * r).sum::<f64>() / stable.len().max(1) as f64).sqrt();
    al
}

/// The reaches a reach's height is judged against lie within this of it (m).
const LEVEL_SPAN_M: f64 = 60.0;
/// A reach departs from its neighbours where it lies beyond this many robust
/// spreads of all the reaches' departures from theirs (the rule the changed cubes
/// of a reach are found by), and by at least the floor (m; m/m for gradients).
const LEVEL_SPREADS: f64 = 3.0;
const LEVEL_FLOOR_M: f64 = 0.02;
const LEVEL_FLOOR_SLOPE: f64 = 0.0005;

/// The vertical shift and its gradient along the chainage at reach `k`, as a
/// tricube-weighted line through the other reaches' vertical shifts within
/// [`LEVEL_SPAN_M`] has them (`k` itself left out; `w` their robust weights).
fn neighbours_line(st: &[f64], z: &[f64], w: &[f64], k: usize) -> Option<(f64, f64)> {
    let near: Vec<(f64, f64, f64)> = (0..st.len())
        .filter(|&i| i != k)
        .map(|i| (st[i] - st[k], z[i], w[i] * (1.0 - ((st[i] - st[k]) / LEVEL_SPAN_M).abs().powi(3)).max(0.0).powi(3)))
        .filter(|c| c.2 > 0.0)
        .collect();
    let sw: f64 = near.iter().map(|c| c.2).sum();
    if near.len() < 2 || sw <= 0.0 {
        return None;
    }
    let mx = near.iter().map(|c| c.2 * c.0).sum::<f64>() / sw;
    let my = near.iter().map(|c| c.2 * c.1).sum::<f64>() / sw;
    let sxx: f64 = near.iter().map(|c| c.2 * (c.0 - mx).powi(2)).sum();
    let sxy: f64 = near.iter().map(|c| c.2 * (c.0 - mx) * (c.1 - my)).sum();
    let slope = if sxx > 1e-9 * sw { sxy / sxx } else { 0.0 };
    Some((my - slope * mx, slope))
}

/// Which of `dev` lie beyond [`LEVEL_SPREADS`] robust spreads of them all (and
/// beyond `floor`), and Tukey weights for the rest.
fn departures(dev: &[f64], floor: f64) -> Vec<f64> {
    let spread = 1.4826 * median(dev.iter().map(|d| d.abs()).collect());
    let limit = (LEVEL_SPREADS * spread).max(floor);
    dev.iter().map(|d| if d.abs() > limit { 0.0 } else { (1.0 - (d / limit).powi(2)).powi(2) }).collect()
}

/// The reaches' heights held to one smooth course along the chainage. SLAM's and
/// the barometer's vertical drift is smooth along a walk; a reach whose vertical
/// shift departs from its neighbours' by much more than they depart from each
/// other was pulled by change it could not tell from ground (the ramp at the end
/// of an aggraded stretch lies inside the robust band and all on one side). Each
/// reach's vertical shift at its centre is judged against a robust local line
/// through its neighbours' ([`neighbours_line`], three reweightings); a reach that
/// departs ([`departures`]) takes the line's height (what was taken out is kept in
/// `levelled_m`), unless it departs the way the change left out of its fit could
/// not have pulled it ([`Rise::against`]): two maps' own deformations differ by a
/// few centimetres from reach to reach, and a reach that is right departs when its
/// neighbours were pulled (`synth` seed 1: the reach past the aggradation's end, 5
/// cm above the two pulled before it and where the repeat survey puts it, had been
/// levelled down 5.5 cm with the sheet's deposition in it). Then each reach's own
/// vertical gradient along the channel is
/// judged the same way against the gradient of the line through its neighbours'
/// heights; a reach that departs takes that gradient (`levelled_slope`).
fn level_reaches(reaches: &mut [Reach]) {
    let n = reaches.len();
    if n < 5 {
        return;
    }
    let st: Vec<f64> = reaches.iter().map(|r| r.station_m).collect();
    let z: Vec<f64> = reaches.iter().map(|r| r.translation[2]).collect();
    let mut w = vec![1.0; n];
    let mut dev = vec![0.0; n];
    for _ in 0..3 {
        for (k, d) in dev.iter_mut().enumerate() {
            *d = neighbours_line(&st, &z, &w, k).map_or(0.0, |(h, _)| z[k] - h);
        }
        w = departures(&dev, LEVEL_FLOOR_M);
        if w.iter().all(|&x| x == 0.0) {
            return;
        }
    }
    for (k, r) in reaches.iter_mut().enumerate().filter(|(k, _)| w[*k] == 0.0) {
        if r.rise.against(dev[k]) {
            r.departure_kept_m = Some(dev[k]);
        } else {
            r.translation[2] -= dev[k];
            r.levelled_m = dev[k];
        }
    }
    // the gradients, against the heights as levelled
    let z: Vec<f64> = reaches.iter().map(|r| r.translation[2]).collect();
    let ones = vec![1.0; n];
    let line: Vec<Option<f64>> = (0..n).map(|k| neighbours_line(&st, &z, &ones, k).map(|(_, g)| g)).collect();
    let dev: Vec<f64> = (0..n).map(|k| line[k].map_or(0.0, |g| reaches[k].slope() - g)).collect();
    let w = departures(&dev, LEVEL_FLOOR_SLOPE);
    for (k, r) in reaches.iter_mut().enumerate() {
        if w[k] == 0.0 {
            r.levelled_slope = line[k];
        }
    }
}

/// Reaches whose centres lie farther apart than this many [`REACH_STEP_M`] are
/// not neighbours: a gap where no reach was fitted lies between them.
const NEIGHBOUR_STEPS: f64 = 1.5;
/// The reaches either side of a reach whose departures its along-channel
/// uncertainty is taken over.
const ALONG_WINDOW: usize = 2;

/// Each reach's one-sigma uncertainty along the channel (`along_sigma_m`), from
/// the reaches themselves rather than from the fit's normal equations.
///
/// The fit's covariance counts its tens of thousands of pairs as independent and
/// reads 2–8 mm in the loosest direction, where the reaches lie centimetres to
/// decimetres off along the channel (docs/accuracy.md, against every point's
/// truth): the error is shared by the whole reach (walls that look alike a metre
/// on, a step's face fitted to the next), not noise its points would average out.
/// The drift between two walks is smooth over a reach's 20 m, so a reach's shift
/// along the channel less the line through its neighbours' (their shifts at their
/// centres, interpolated to its own) is that error's: for equal errors σ at each,
/// its variance is σ²(1 + w₁² + w₂²) for the line's weights (1.5 σ² midway; 6 σ²
/// at an end, where the line is the next two reaches' extrapolated). Each reach
/// takes the larger of the rms of those departures, so scaled, over itself and
/// [`ALONG_WINDOW`] reaches either side, and their robust spread (1.4826 × median)
/// over all reaches: a stretch whose reaches disagree is uncertain, and no reach is
/// surer than the reaches' typical error. Neighbouring reaches share points (their
/// windows overlap), which makes their errors alike and the departures smaller;
/// against every point's truth it still errs on the cautious side (docs/accuracy.md,
/// "The registration's uncertainty along the channel").
fn along_sigmas(reaches: &mut [Reach]) {
    let n = reaches.len();
    let shift = |r: &Reach| r.translation[0] * r.along[0] + r.translation[1] * r.along[1];
    let near = |a: &Reach, b: &Reach| (a.station_m - b.station_m).abs() <= NEIGHBOUR_STEPS * REACH_STEP_M;
    // each reach's departure from the line through two neighbours (either side of
    // it, or the next two on one side at an end or a gap), in units of σ (None
    // without two)
    let dep: Vec<Option<f64>> = (0..n)
        .map(|k| {
            let r = &reaches[k];
            let at = |j: Option<usize>| j.and_then(|j| reaches.get(j));
            let (b1, a1) = (at(k.checked_sub(1)).filter(|b| near(b, r)), at(Some(k + 1)).filter(|a| near(a, r)));
            let b2 = b1.and_then(|b| at(k.checked_sub(2)).filter(|c| near(c, b)));
            let a2 = a1.and_then(|a| at(Some(k + 2)).filter(|c| near(c, a)));
            let (p, q) = match (b1, a1, b2, a2) {
                (Some(b), Some(a), _, _) => (b, a),
                (None, Some(a), _, Some(c)) => (a, c),
                (Some(b), None, Some(c), _) => (c, b),
                _ => return None,
            };
            let w = (r.station_m - p.station_m) / (q.station_m - p.station_m);
            let line = shift(p) + w * (shift(q) - shift(p));
            Some((shift(r) - line) / (1.0 + w * w + (1.0 - w) * (1.0 - w)).sqrt())
        })
        .collect();
    let all: Vec<f64> = dep.iter().flatten().map(|d| d.abs()).collect();
    let typical = if all.is_empty() { 0.0 } else { 1.4826 * median(all) };
    for k in 0..n {
        let window: Vec<f64> = dep[k.saturating_sub(ALONG_WINDOW)..(k + ALONG_WINDOW + 1).min(n)]
            .iter()
            .flatten()
            .map(|d| d * d)
            .collect();
        let local = if window.is_empty() { 0.0 } else { (window.iter().sum::<f64>() / window.len() as f64).sqrt() };
        reaches[k].along_sigma_m = local.max(typical);
    }
}

/// The top-level rigid fields: the rigid transform nearest to the reaches' motion
/// of their own centres (Kabsch).
fn summarise(al: &mut Alignment) {
    let src: Vec<Vector3<f64>> = al.reaches.iter().map(|r| Vector3::from(r.centre)).collect();
    let dst: Vec<Vector3<f64>> = al.reaches.iter().map(|r| Vector3::from(r.apply(r.centre))).collect();
    let n = src.len() as f64;
    let cs = src.iter().sum::<Vector3<f64>>() / n;
    let cd = dst.iter().sum::<Vector3<f64>>() / n;
    let mut h = Matrix3::zeros();
    for (a, b) in src.iter().zip(&dst) {
        h += (a - cs) * (b - cd).transpose();
    }
    // a line of centres leaves the rotation about it free: yaw only, from the median
    let yaw = median(al.reaches.iter().map(|r| r.yaw_deg).collect()).to_radians();
    let rot = if src.len() >= 3 {
        let svd = h.svd(true, true);
        let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
        let mut d = Matrix3::identity();
        d[(2, 2)] = (vt.transpose() * u.transpose()).determinant().signum();
        let r = vt.transpose() * d * u.transpose();
        if yaw_tilt(&r).1 < 2.0 { r } else { *Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).matrix() }
    } else {
        *Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).matrix()
    };
    let (yaw_deg, tilt_deg) = yaw_tilt(&rot);
    al.rotation = to_array(&rot);
    al.centre = [cs.x, cs.y, cs.z];
    al.translation = [cd.x - cs.x, cd.y - cs.y, cd.z - cs.z];
    al.yaw_deg = yaw_deg;
    al.tilt_deg = tilt_deg;
}

/// The registration check of one reach of chainage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct ReachCheck {
    /// Centre of the reach and its ends (m).
    pub station_m: f64,
    pub station_from_m: f64,
    pub station_to_m: f64,
    /// Median and 90th percentile of the |distance| between the epochs (m), over
    /// every sampled point of the aligned epoch in the reach on stable surfaces (walls,
    /// banks and lips: steeper than [`FLAT_NZ`]; beds and deposit tops, where change
    /// settles, are left out), inliers of the fit or not.
    #[serde(deserialize_with = "crate::geom::nan_if_null")]
    pub median_m: f64,
    #[serde(deserialize_with = "crate::geom::nan_if_null")]
    pub p90_m: f64,
    pub points: usize,
    /// One-sigma translation uncertainty of the fit in its least determined
    /// direction (m).
    pub weak_sigma_m: f64,
    /// One-sigma uncertainty of the registration along the channel
    /// ([`Reach::along_sigma_m`] of the reaches covering it; m).
    #[serde(default)]
    pub along_sigma_m: f64,
    /// The reach's surfaces fit about equally well at positions more than
    /// `2 ·` [`AMBIGUOUS_TOLERANCES`] tolerances apart (`weak_sigma_m`, half their
    /// spread, beyond that many): the registration cannot tell which is right,
    /// however small the median.
    #[serde(default)]
    pub ambiguous: bool,
    /// The fit moved the reach farther than the coarse search looks ([`SEARCH_M`]
    /// horizontally): it slid there along the walls from the search's edge, and no
    /// position round it was searched. In a channel that looks alike along its
    /// length, such a slide fits anywhere, however small the median; corrected
    /// epochs this far apart are no drift the tool can vouch for.
    #[serde(default)]
    pub beyond_search: bool,
    /// The median is within the tolerance, the fit is neither ambiguous nor beyond
    /// the search, and the reach has points to judge by.
    pub ok: bool,
}

/// `summary.json`'s `registration`.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Registration {
    /// False when the epochs could not be brought onto each other: fewer than half
    /// of the compared reaches pass. Then no volumes are reported.
    pub ok: bool,
    /// A reach passes when its median |distance| is at most this (m).
    pub tolerance_m: f64,
    pub reach_length_m: f64,
    pub reaches: Vec<ReachCheck>,
    /// Chainage ranges `[first, last]` whose reaches fail: volumes and deposits there
    /// are unreliable.
    pub unreliable_ranges_m: Vec<[f64; 2]>,
    /// Median and 90th percentile over the whole compared range (m).
    #[serde(deserialize_with = "crate::geom::nan_if_null")]
    pub median_m: f64,
    #[serde(deserialize_with = "crate::geom::nan_if_null")]
    pub p90_m: f64,
    /// The compared chainage the check covers.
    pub range_m: [f64; 2],
}

impl Registration {
    /// An epoch compared with itself: registered by definition.
    pub fn exact(range: [f64; 2], tolerance_m: f64, reach_length_m: f64) -> Registration {
        Registration {
            ok: true,
            tolerance_m,
            reach_length_m,
            reaches: Vec::new(),
            unreliable_ranges_m: Vec::new(),
            median_m: 0.0,
            p90_m: 0.0,
            range_m: range,
        }
    }

    /// Whether chainage `s` lies in an unreliable range.
    pub fn unreliable_at(&self, s: f64) -> bool {
        self.unreliable_ranges_m.iter().any(|r| s >= r[0] && s <= r[1])
    }
}

/// A reach fails the check where its fits as good as each other lie more than twice
/// this many tolerances apart. At one (0.3 m apart at the default 0.15 m) it failed
/// 3 of 13 reaches of gullygen `steep` 7 and flagged 3 of its 4 deposits, all of
/// them measured right, and 5 of 16 of `paper` 3, flagging 1 of its 4 deposits and
/// not the body there that is no deposit; at two it fails none of the 11 cases of
/// benches/accuracy.sh (their largest half-spread is 0.22 m).
const AMBIGUOUS_TOLERANCES: f64 = 2.0;
/// Most aligned points the check measures.
const MAX_CHECK: usize = 400_000;
/// Fewest points a reach is judged by.
const MIN_CHECK_POINTS: usize = 200;
/// A point whose nearest reference point is farther than this has no counterpart:
/// its distance is that point's, at most `CHECK_CAP_M`.
const CHECK_NEAR_M: f64 = 1.0;
const CHECK_CAP_M: f64 = 10.0;

/// The registration check over the compared `range`: the aligned epoch's points
/// (`aligned`, at the reference's chainage `stations`) against the reference's
/// surface, reach by reach of `reach_m`.
pub fn check(
    surface: &Surface,
    aligned: &[[f64; 3]],
    station: &(dyn Fn([f64; 3]) -> f64 + Sync),
    range: [f64; 2],
    reach_m: f64,
    tolerance_m: f64,
    alignment: &Alignment,
) -> Registration {
    let pts = stride_sample(aligned, MAX_CHECK);
    // stable surfaces: every point whose nearest reference surface is steep
    let measured: Vec<(f64, f64)> = pts
        .par_iter()
        .filter_map(|p| {
            let s = station(*p);
            if s < range[0] || s > range[1] {
                return None;
            }
            let (d, steep) = surface.distance(*p, CHECK_NEAR_M, CHECK_CAP_M);
            steep.then_some((s, d))
        })
        .collect();
    let count = (((range[1] - range[0]) / reach_m).ceil() as usize).max(1);
    let len = (range[1] - range[0]) / count as f64;
    let mut bins: Vec<Vec<f64>> = vec![Vec::new(); count];
    for &(s, d) in &measured {
        bins[(((s - range[0]) / len) as usize).min(count - 1)].push(d);
    }
    let pct = |v: &mut Vec<f64>, q: f64| {
        v.sort_by(f64::total_cmp);
        if v.is_empty() { f64::NAN } else { v[((v.len() - 1) as f64 * q).round() as usize] }
    };
    let reaches: Vec<ReachCheck> = bins
        .iter_mut()
        .enumerate()
        .map(|(k, v)| {
            let (a, b) = (range[0] + k as f64 * len, range[0] + (k + 1) as f64 * len);
            let (median_m, p90_m) = (pct(v, 0.5), pct(v, 0.9));
            let weak = alignment.weak_sigma_over(a, b);
            let ambiguous = weak > AMBIGUOUS_TOLERANCES * tolerance_m;
            let beyond_search = alignment.shift_over(a, b) > SEARCH_M;
            ReachCheck {
                station_m: 0.5 * (a + b),
                station_from_m: a,
                station_to_m: b,
                median_m,
                p90_m,
                points: v.len(),
                weak_sigma_m: weak,
                along_sigma_m: alignment.along_sigma_over(a, b),
                ambiguous,
                beyond_search,
                ok: v.len() >= MIN_CHECK_POINTS && median_m <= tolerance_m && !ambiguous && !beyond_search,
            }
        })
        .collect();
    let mut unreliable: Vec<[f64; 2]> = Vec::new();
    for r in reaches.iter().filter(|r| !r.ok) {
        match unreliable.last_mut() {
            Some(last) if (last[1] - r.station_from_m).abs() < 1e-9 => last[1] = r.station_to_m,
            _ => unreliable.push([r.station_from_m, r.station_to_m]),
        }
    }
    let passing = reaches.iter().filter(|r| r.ok).count();
    let mut all: Vec<f64> = measured.iter().map(|m| m.1).collect();
    let (median_m, p90_m) = (pct(&mut all, 0.5), pct(&mut all, 0.9));
    Registration {
        ok: passing * 2 >= reaches.len() && passing > 0,
        tolerance_m,
        reach_length_m: len,
        reaches,
        unreliable_ranges_m: unreliable,
        median_m,
        p90_m,
        range_m: range,
    }
}

/// Registers and checks in one go, sharing the reference's surface.
pub fn register(
    reference: &[[f64; 3]],
    moving: &[[f64; 3]],
    station: &(dyn Fn([f64; 3]) -> f64 + Sync),
) -> (Alignment, Option<Surface>) {
    let Some(surface) = Surface::new(reference) else { return (Alignment::identity(), None) };
    let mov = stride_sample(moving, MAX_MOVING);
    if mov.len() < 10 {
        return (Alignment::identity(), Some(surface));
    }
    let al = align_on(&surface, reference, moving, &mov, station);
    (al, Some(surface))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A winding channel (floor with ribs, two walls) along x, 240 m long, with a
    /// mound on it.
    fn channel(mound: bool) -> Vec<[f64; 3]> {
        let mut pts = Vec::new();
        for i in 0..960 {
            for j in 0..100 {
                let (x, v) = (i as f64 * 0.25, j as f64 * 0.3 - 15.0);
                let bend = 4.0 * (x / 35.0).sin();
                let v = v + bend;
                let floor = 0.05 * x + 0.3 * (x / 3.0).sin();
                let half = 6.0 + 1.5 * (x / 8.0).sin();
                let off = (v - bend).abs();
                let z = if off < half { floor } else { floor + (off - half) * 2.5 };
                let bump = if mound && (x - 120.0).hypot(v - bend) < 4.0 { 1.5 } else { 0.0 };
                pts.push([x, v, z + bump]);
            }
        }
        pts
    }

    /// The later epoch: drifted by a yaw (about the start) and a shift that grow
    /// along the channel: 0.2 % of stretch along it, a lateral offset of 3.9 m and a
    /// local rotation of 2.2° at the far end, 0.9 m up.
    fn drifted(p: [f64; 3]) -> [f64; 3] {
        let f = p[0] / 240.0;
        let yaw = (1.5 * f).to_radians();
        let r = crate::geom::rotate(yaw, [p[0], p[1]]);
        [r[0] + 0.3 + 0.5 * f, r[1] - 0.2 + 3.0 * f, p[2] + 0.12 + 0.8 * f]
    }

    #[test]
    fn follows_a_drift_that_grows_along_the_channel_despite_a_change() {
        let reference = channel(false);
        let moving: Vec<[f64; 3]> = channel(true).iter().map(|p| drifted(*p)).collect();
        let station = |p: [f64; 3]| p[0];
        let (a, surface) = register(&reference, &moving, &station);
        let surface = surface.unwrap();
        assert!(a.reaches.len() >= 8, "{}", a.reaches.len());
        // stable points go back where they were: across the channel and vertically to
        // a few centimetres; along it to 0.4 m at the wall tops (this channel's walls are
        // plain for tens of metres, and its ribbed floor is a flat surface the fit
        // weighs little)
        for p in [[100.0, -11.0, 0.0], [200.0, 9.0, 0.0], [60.0, 8.0, 0.0], [15.0, 0.0, 0.0]] {
            let truth = reference.iter().min_by(|a, b| {
                let d = |q: &[f64; 3]| (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
                d(a).total_cmp(&d(b))
            });
            let truth = *truth.unwrap();
            let back = a.apply_located(drifted(truth), &station);
            let (along, across, up) =
                ((back[0] - truth[0]).abs(), (back[1] - truth[1]).abs(), (back[2] - truth[2]).abs());
            assert!(along < 0.4 && across < 0.05 && up < 0.05, "{truth:?} -> {back:?}");
        }
        let aligned: Vec<[f64; 3]> = moving.par_iter().map(|p| a.apply_located(*p, &station)).collect();
        let reg = check(&surface, &aligned, &station, [10.0, 230.0], 50.0, 0.1, &a);
        assert!(reg.ok && reg.unreliable_ranges_m.is_empty(), "{reg:?}");
        assert!(reg.reaches.iter().all(|r| r.median_m < 0.04), "{reg:?}");
        // unaligned, the check fails
        let raw = check(&surface, &moving, &station, [10.0, 230.0], 50.0, 0.1, &a);
        assert!(!raw.ok && raw.reaches.iter().filter(|r| !r.ok).count() >= 3, "{raw:?}");
        // a reach whose fits as good as each other lie 0.6 m apart fails, and only
        // the check reaches it covers
        let mut unsure = a.clone();
        let k = unsure.reaches.iter().position(|r| (r.station_m - 120.0).abs() < 12.0).expect("a reach near 120 m");
        let at = unsure.reaches[k].station_m;
        unsure.reaches[k].weak_sigma_m = 0.3;
        let reg = check(&surface, &aligned, &station, [10.0, 230.0], 50.0, 0.1, &unsure);
        let stations: Vec<f64> = unsure.reaches.iter().map(|r| r.station_m).collect();
        for r in &reg.reaches {
            // the reaches centred in the check's, and the nearest beyond either end
            let below = stations.iter().rev().find(|&&s| s <= r.station_from_m);
            let above = stations.iter().find(|&&s| s > r.station_to_m);
            let covers = (r.station_from_m..=r.station_to_m).contains(&at) || below == Some(&at) || above == Some(&at);
            assert_eq!(r.ambiguous, covers, "{r:?}");
            assert_eq!(r.ok, !covers, "{r:?}");
            assert_eq!(reg.unreliable_at(r.station_m), covers, "{reg:?}");
        }
        assert!(reg.ok, "{reg:?}");
    }

    /// A straight channel 60 m long (a bed 12 m wide, walls rising 2.5 in 1 to 8 m)
    /// with scanner noise (σ 2 cm vertically, seeded); where `patch` is set, a
    /// layer 10 cm thick (along the wall's normal) on the left wall's lower 5 m from
    /// 20 to 40 m: thinner than a noisy fit's robust band, all on one side.
    fn straight(seed: u64, patch: bool) -> Vec<[f64; 3]> {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, 0.02).unwrap();
        let mut pts = Vec::new();
        for i in 0..240 {
            for j in 0..134 {
                let (x, v) = (i as f64 * 0.25, j as f64 * 0.15 - 10.0);
                let h = (v.abs() - 6.0).max(0.0) * 2.5;
                let on = patch && (20.0..40.0).contains(&x) && v > 6.0 && h < 5.0;
                // 0.1 m along the normal of a wall rising 2.5 in 1 is 0.1·√7.25 up
                let lift = if on { 0.1 * 7.25f64.sqrt() } else { 0.0 };
                pts.push([x, v, 0.02 * x + h + lift + noise.sample(&mut rng)]);
            }
        }
        pts
    }

    #[test]
    fn cells_that_changed_as_a_whole_are_told_from_noise() {
        let surface = Surface::new(&straight(1, false)).unwrap();
        let moving: Vec<Vector3<f64>> = straight(2, true).into_iter().map(|p| surface.rel(p)).collect();
        let o = surface.rel([30.0, 0.0, 0.0]);
        let (changed, rise) = changed_cells(&surface, &moving, o, (&Rotation3::identity(), &Vector3::zeros()), 0.15);
        // the patch's cells (in the relative frame), those whose points all lie on it
        let on_patch = |c: &[i64; 3]| {
            moving.iter().filter(|q| cell_of(q) == *c).all(|q| {
                let p = [q.x + surface.centre[0], q.y + surface.centre[1], q.z + surface.centre[2]];
                let h = (p[1].abs() - 6.0).max(0.0) * 2.5;
                (20.0..40.0).contains(&p[0]) && p[1] > 6.0 && h < 5.0
            })
        };
        let mut cells: Vec<[i64; 3]> = moving.iter().map(cell_of).collect();
        cells.sort_unstable();
        cells.dedup();
        let patch: Vec<&[i64; 3]> = cells.iter().filter(|c| on_patch(c)).collect();
        let found = patch.iter().filter(|c| changed.contains(**c)).count();
        let elsewhere = changed.iter().filter(|c| !on_patch(c)).count();
        eprintln!("patch cells {}, found {found}, elsewhere {elsewhere} of {}", patch.len(), cells.len());
        assert!(patch.len() >= 15, "{}", patch.len());
        assert!(found * 10 >= patch.len() * 9, "{found} of {}", patch.len());
        // beyond it, a few of its edge cells at most
        assert!(elsewhere <= 10, "{elsewhere} of {}", cells.len());
        // the patch lies above the reference's wall: deposition
        assert!(rise.0 > 0.9, "rise {rise:?}");
        // the same survey without the patch: nothing changed
        let plain: Vec<Vector3<f64>> = straight(2, false).into_iter().map(|p| surface.rel(p)).collect();
        let (none, _) = changed_cells(&surface, &plain, o, (&Rotation3::identity(), &Vector3::zeros()), 0.15);
        eprintln!("without the patch: {}", none.len());
        assert!(none.len() <= 3, "{}", none.len());
    }

    /// `Near` never rules out a query that has a reference point within
    /// `NEAR_CELL_M`, and rules out those farther than four of them from every one.
    #[test]
    fn the_reference_extent_rules_out_only_what_is_far() {
        let reference = channel(true);
        let near = Near::new(&reference);
        let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&reference).expect("points");
        let (mut close, mut far, mut far_ruled_out) = (0, 0, 0);
        for k in 0..40_000u64 {
            // a deterministic scatter over and round the channel's box
            let h = |m: u64| ((k.wrapping_mul(m) >> 7) % 100_000) as f64 / 100_000.0;
            let q = Vector3::new(-20.0 + 280.0 * h(2_654_435_761), -40.0 + 80.0 * h(40_503), -15.0 + 40.0 * h(97_531));
            let d = tree.query(&[q.x, q.y, q.z]).nearest_one::<SquaredEuclidean<f64>>().execute().distance.sqrt();
            if d <= NEAR_CELL_M {
                close += 1;
                assert!(near.may_reach(&q), "{q:?} is {d:.2} m from the reference");
            } else if d > 4.0 * NEAR_CELL_M {
                far += 1;
                far_ruled_out += usize::from(!near.may_reach(&q));
            }
        }
        eprintln!("{close} near, {far} far of which {far_ruled_out} ruled out");
        assert!(close > 1000 && far > 1000, "{close} {far}");
        assert_eq!(far_ruled_out, far);
        // a survey 20 km corner to corner: larger columns, as many as allowed
        let long = [[0.0, 0.0, 0.0], [14_000.0, 14_000.0, 900.0]];
        let near = Near::new(&long);
        assert!(near.cell > NEAR_CELL_M && near.width * near.height <= NEAR_MAX_COLUMNS + 4 * 5700, "{}", near.cell);
        for p in long {
            let q = Vector3::new(p[0] + 0.7 * near.cell, p[1] - 0.7 * near.cell, p[2] + 0.7 * near.cell);
            assert!(near.may_reach(&q), "{q:?}");
        }
        assert!(!near.may_reach(&Vector3::new(7000.0, 7000.0, 450.0)));
    }

    #[test]
    fn a_shift_beyond_the_search_is_not_registered() {
        let reference = channel(false);
        let moving: Vec<[f64; 3]> = channel(false).iter().map(|p| [p[0] + 5.0, p[1] + 30.0, p[2]]).collect();
        let station = |p: [f64; 3]| p[0];
        let (a, surface) = register(&reference, &moving, &station);
        let aligned: Vec<[f64; 3]> = moving.par_iter().map(|p| a.apply_located(*p, &station)).collect();
        let reg = check(&surface.unwrap(), &aligned, &station, [10.0, 230.0], 50.0, 0.1, &a);
        assert!(!reg.ok, "{reg:?}");
    }

    /// Reaches every 20 m along x whose vertical shift follows a smooth drift
    /// (1 cm per 20 m and a gentle curve, ±4 mm of noise); the reach at index 9 is
    /// pulled 8 cm down, and the one at index 15 given a pitch of 4 mm/m against
    /// the drift's 0.5 mm/m.
    fn drifting_reaches() -> (Vec<Reach>, impl Fn(f64) -> f64) {
        let drift = |x: f64| 0.0005 * x + 0.02 * (x / 150.0).sin();
        let reaches = (0..30)
            .map(|i| {
                let x = 20.0 * i as f64;
                let noise = 0.004 * ((i * 7919 % 13) as f64 / 6.0 - 1.0);
                let dz = drift(x) + noise - if i == 9 { 0.08 } else { 0.0 };
                let pitch: f64 = if i == 15 { 0.004 } else { 0.0005 };
                // a rotation about y by the pitch: z grows by `pitch` a metre along x
                let (s, c) = (pitch.atan().sin(), pitch.atan().cos());
                Reach {
                    station_m: x,
                    centre: [x, 0.0, 0.0],
                    rotation: [[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]],
                    translation: [0.0, 0.0, dz],
                    yaw_deg: 0.0,
                    tilt_deg: 0.0,
                    coarse_shift: [0.0; 3],
                    coarse_yaw_deg: 0.0,
                    coarse_cost_m: 0.0,
                    stable_pairs: 1000,
                    rms_m: 0.01,
                    band_m: 0.03,
                    weak_sigma_m: 0.0,
                    weak_direction: [1.0, 0.0, 0.0],
                    along: [1.0, 0.0, 0.0],
                    along_sigma_m: 0.0,
                    levelled_m: 0.0,
                    levelled_slope: None,
                    departure_kept_m: None,
                    rise: Rise::default(),
                }
            })
            .collect();
        (reaches, drift)
    }

    #[test]
    fn the_uncertainty_along_the_channel_is_the_reaches_own_scatter() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (quiet, loud) = (Normal::new(0.0, 0.05).unwrap(), Normal::new(0.0, 0.25).unwrap());
        // a smooth drift along the channel (x), each reach off it by its own error;
        // reaches 40-44 five times as far, and reach 70 alone beyond a gap
        let drift = |x: f64| 0.3 + 0.001 * x + 0.05 * (x / 200.0).sin();
        let make = |noisy: bool, rng: &mut rand_chacha::ChaCha8Rng| -> Vec<Reach> {
            let (mut reaches, _) = drifting_reaches();
            let proto = reaches.remove(0);
            (0..72)
                .filter(|i| *i != 69)
                .map(|i| {
                    let x = 20.0 * i as f64;
                    let e = match (noisy, i) {
                        (false, _) => 0.0,
                        (true, 40..=44) => loud.sample(rng),
                        (true, _) => quiet.sample(rng),
                    };
                    Reach {
                        station_m: x,
                        centre: [x, 0.0, 0.0],
                        translation: [drift(x) + e, 0.0, 0.0],
                        ..proto.clone()
                    }
                })
                .collect()
        };
        // the drift alone is no error
        let mut smooth = make(false, &mut rng);
        along_sigmas(&mut smooth);
        assert!(
            smooth.iter().all(|r| r.along_sigma_m < 0.005),
            "{:?}",
            smooth.iter().map(|r| r.along_sigma_m).collect::<Vec<_>>()
        );
        let mut reaches = make(true, &mut rng);
        along_sigmas(&mut reaches);
        let sigma = |r: &Reach| r.along_sigma_m;
        let at = |k: usize| reaches.iter().find(|r| (r.station_m - 20.0 * k as f64).abs() < 1e-9).map(sigma).unwrap();
        let calm: Vec<f64> = (0..30).map(at).collect();
        let typical = median(calm.clone());
        assert!(typical > 0.035 && typical < 0.08, "calm reaches: {typical} for 0.05");
        assert!((40..=44).all(|k| at(k) > 2.5 * typical), "loud: {:?}", (40..=44).map(at).collect::<Vec<_>>());
        // alone, a reach has nothing to be judged against and takes the typical error
        let alone = at(71).min(at(70));
        assert!(alone >= 0.7 * typical, "{alone}");
    }

    #[test]
    fn a_reach_pulled_off_its_neighbours_course_takes_theirs() {
        let (mut reaches, drift) = drifting_reaches();
        level_reaches(&mut reaches);
        // the pulled reach is put back on the drift, and only it
        let r = &reaches[9];
        assert!((r.translation[2] - drift(r.station_m)).abs() < 0.01, "{}", r.translation[2] - drift(r.station_m));
        assert!((r.levelled_m + 0.08).abs() < 0.015, "levelled by {}", r.levelled_m);
        let moved: Vec<usize> = (0..reaches.len()).filter(|&k| reaches[k].levelled_m != 0.0).collect();
        assert_eq!(moved, vec![9]);
        // the steep reach takes the drift's gradient, and only it
        let tilted: Vec<usize> = (0..reaches.len()).filter(|&k| reaches[k].levelled_slope.is_some()).collect();
        assert_eq!(tilted, vec![15]);
        let g = reaches[15].levelled_slope.unwrap();
        let true_g = (drift(301.0) - drift(299.0)) / 2.0;
        assert!((g - true_g).abs() < 0.0004, "gradient {g} against {true_g}");
        // a point 10 m downstream of the steep reach's centre, 3 m up, moves by
        // the levelled gradient, not the reach's own (4 cm there)
        let p = [310.0, 2.0, 3.0];
        let q = reaches[15].apply_levelled(p);
        let want = reaches[15].translation[2] + g * 10.0;
        assert!((q[2] - p[2] - want).abs() < 0.002, "{} against {}", q[2] - p[2], want);
        // and a reach left alone moves a point as its own fit does
        assert_eq!(reaches[3].apply_levelled(p), reaches[3].apply(p));
    }

    /// A reach that departs upwards from its neighbours' course while the change
    /// left out of its fit lies above the reference (deposition, which pulls a fit
    /// down) was not pulled there: it keeps its height. The same departure with no
    /// change, or with erosion, is levelled as before.
    #[test]
    fn a_reach_above_its_neighbours_is_not_levelled_for_deposition_in_it() {
        let (base, drift) = drifting_reaches();
        // reach 9 as its own fit put it, `off` above the drift, with its change's rise
        let levelled = |off: f64, rise: f64| {
            let mut reaches = base.clone();
            reaches[9].translation[2] = drift(reaches[9].station_m) + off;
            reaches[9].rise = Rise(rise);
            level_reaches(&mut reaches);
            // a departure kept is said, and only then
            assert_eq!(reaches[9].departure_kept_m.is_some(), reaches[9].levelled_m == 0.0);
            if let Some(d) = reaches[9].departure_kept_m {
                assert!((d - off).abs() < 0.015, "kept {d} against {off}");
            }
            assert!(reaches.iter().enumerate().all(|(k, r)| k == 9 || r.departure_kept_m.is_none()));
            reaches[9].levelled_m
        };
        assert_eq!(levelled(0.08, 0.9), 0.0, "deposition in it");
        for (off, rise, what) in [(0.08, 0.0, "no change"), (0.08, -0.9, "erosion"), (0.08, 0.3, "as much each way")] {
            let l = levelled(off, rise);
            assert!((l - off).abs() < 0.015, "{what}: levelled by {l}");
        }
        // below its neighbours: deposition pulls that way, erosion does not
        assert!((levelled(-0.08, 0.9) + 0.08).abs() < 0.015, "pulled down by deposition");
        assert_eq!(levelled(-0.08, -0.9), 0.0, "erosion in it");
    }
}
