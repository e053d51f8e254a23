//! Epoch alignment: the later epoch registered onto the reference on stable ground.
//!
//! Each epoch was corrected on its own, so decimetres of correction error remain
//! between them; unremoved, they read as change. A rigid transform (rotation and
//! translation) is fitted by point-to-plane ICP (Chen & Medioni) from a sample of
//! the later epoch to the reference, whose normals come from a PCA of 12
//! neighbours. It is robust to the real changes: a pair counts only when its
//! residual lies within 3 robust standard deviations (1.4826 × MAD) of the
//! residuals' median, so deposits that moved, eroded banks and aggraded beds are
//! left out as the outliers they are, and what is fitted is the stable ground.
//! Then each 50-m reach gets its own translation, fitted on the pairs within the
//! rigid fit's stable band: the correction errors of two walks vary along them, by
//! less than that band; a larger difference is change and is left to be measured.
//! Within the band the pairs are weighted by Tukey's biweight (1 − (r/band)²)²: an
//! aggraded bed's edge, half inside the band, pulled a least-squares reach shift
//! 0.05 m towards the aggradation and hid 11 % of its volume (seed 3).

use crate::geom::median;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix6, Rotation3, Vector3, Vector6};
use rayon::prelude::*;
use serde::Serialize;
use std::num::NonZero;

/// Most reference points the normals are estimated on.
const MAX_REFERENCE: usize = 600_000;
/// Most later-epoch points the fit uses.
const MAX_MOVING: usize = 150_000;
const NORMAL_K: usize = 12;
const MAX_ITERATIONS: usize = 40;
/// Fewest stable pairs a reach's translation is fitted from.
const MIN_REACH_PAIRS: usize = 300;

/// The fitted alignment `p ↦ R (p − c) + c + t` (c: the reference sample's centroid).
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Alignment {
    pub rotation: [[f64; 3]; 3],
    pub centre: [f64; 3],
    pub translation: [f64; 3],
    /// Rotation about the vertical (degrees, counter-clockwise) and its tilt (degrees).
    pub yaw_deg: f64,
    pub tilt_deg: f64,
    pub iterations: usize,
    /// Pairs on stable ground in the last iteration, of those within reach.
    pub stable_pairs: usize,
    pub pairs: usize,
    /// Median |point-to-plane distance| on stable ground before and after (m).
    pub median_residual_before_m: f64,
    pub median_residual_after_m: f64,
    /// RMS point-to-plane distance on stable ground after (m): the registration error
    /// (with the scanner's noise in it) the level of detection uses.
    pub rms_residual_after_m: f64,
    /// Translations of each reach after the rigid fit (the epochs' correction errors
    /// vary along the walk), interpolated linearly in chainage between reach centres.
    pub reaches: Vec<ReachShift>,
}

/// The translation of one reach (at `station_m`, its centre).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct ReachShift {
    pub station_m: f64,
    pub shift: [f64; 3],
    pub stable_pairs: usize,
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

    /// The reach translation at chainage `s`.
    pub fn shift_at(&self, s: f64) -> [f64; 3] {
        let r = &self.reaches;
        match r.len() {
            0 => [0.0; 3],
            1 => r[0].shift,
            n => {
                let i = r.partition_point(|x| x.station_m <= s).clamp(1, n - 1);
                let (a, b) = (r[i - 1], r[i]);
                let f = ((s - a.station_m) / (b.station_m - a.station_m)).clamp(0.0, 1.0);
                std::array::from_fn(|k| a.shift[k] + f * (b.shift[k] - a.shift[k]))
            }
        }
    }

    /// Moves a later-epoch point at chainage `s` onto the reference: the rigid fit,
    /// then its reach's translation.
    pub fn apply_at(&self, p: [f64; 3], s: f64) -> [f64; 3] {
        let q = self.apply(p);
        let d = self.shift_at(s);
        [q[0] + d[0], q[1] + d[1], q[2] + d[2]]
    }

    /// Moves a later-epoch point onto the reference by the rigid fit alone.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        let d = [p[0] - self.centre[0], p[1] - self.centre[1], p[2] - self.centre[2]];
        std::array::from_fn(|i| r[i][0] * d[0] + r[i][1] * d[1] + r[i][2] * d[2] + self.centre[i] + self.translation[i])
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

fn stride_sample(pts: &[[f64; 3]], max: usize) -> Vec<[f64; 3]> {
    let step = pts.len().div_ceil(max.max(1)).max(1);
    pts.iter().step_by(step).copied().collect()
}

/// Aligns `moving` (the later epoch) onto `reference`; pairs farther apart than
/// `reach_m` are not the same surface and are left out. After the rigid fit, each
/// `reach_len_m` of chainage (`station` gives a point's) gets its own translation,
/// fitted on its stable pairs the same way.
pub fn align(
    reference: &[[f64; 3]],
    moving: &[[f64; 3]],
    reach_m: f64,
    station: &(dyn Fn([f64; 3]) -> f64 + Sync),
    reach_len_m: f64,
) -> Alignment {
    let refs = stride_sample(reference, MAX_REFERENCE);
    let mov = stride_sample(moving, MAX_MOVING);
    if refs.len() < NORMAL_K || mov.len() < 10 {
        return Alignment::identity();
    }
    let n = refs.len() as f64;
    let centre: [f64; 3] = std::array::from_fn(|a| refs.iter().map(|p| p[a]).sum::<f64>() / n);
    let rel = |p: &[f64; 3]| [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]];
    let refs: Vec<[f64; 3]> = refs.iter().map(rel).collect();
    let mov: Vec<[f64; 3]> = mov.iter().map(rel).collect();
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&refs).expect("points");
    let norms = normals(&refs, &tree);

    let mut rot = Rotation3::identity();
    let mut t = Vector3::zeros();
    let reach2 = reach_m * reach_m;
    // a moved point's pair: its residual along the nearest reference point's normal,
    // and that normal; none beyond reach
    let pair = |q: &Vector3<f64>| -> Option<(f64, Vector3<f64>)> {
        let nn = tree.query(&[q.x, q.y, q.z]).nearest_one::<SquaredEuclidean<f64>>().execute();
        if nn.distance > reach2 {
            return None;
        }
        let r = refs[nn.item as usize];
        let nv = Vector3::from(norms[nn.item as usize]);
        Some(((q - Vector3::new(r[0], r[1], r[2])).dot(&nv), nv))
    };
    let mut report = (0, 0, f64::NAN, f64::NAN, f64::NAN);
    let mut iterations = 0;
    let mut stable_band = f64::INFINITY;
    for it in 0..MAX_ITERATIONS {
        iterations = it + 1;
        // pairs: (moved point, residual along the reference normal, normal)
        let pairs: Vec<(Vector3<f64>, f64, Vector3<f64>)> = mov
            .par_iter()
            .filter_map(|p| {
                let q = rot * Vector3::new(p[0], p[1], p[2]) + t;
                pair(&q).map(|(r, nv)| (q, r, nv))
            })
            .collect();
        if pairs.len() < 10 {
            break;
        }
        let res: Vec<f64> = pairs.iter().map(|p| p.1).collect();
        let med = median(res.clone());
        let mad = median(res.iter().map(|r| (r - med).abs()).collect());
        let band = (3.0 * 1.4826 * mad).max(0.01);
        let stable: Vec<&(Vector3<f64>, f64, Vector3<f64>)> =
            pairs.iter().filter(|p| (p.1 - med).abs() <= band).collect();
        let abs_med = median(stable.iter().map(|p| p.1.abs()).collect());
        let rms = (stable.iter().map(|p| p.1 * p.1).sum::<f64>() / stable.len() as f64).sqrt();
        if it == 0 {
            report.2 = abs_med;
        }
        report = (stable.len(), pairs.len(), report.2, abs_med, rms);
        stable_band = band;
        // linearised point-to-plane step: minimise Σ ((q × n)·ω + n·δ + r)²
        let (mut a, mut b) = (Matrix6::zeros(), Vector6::zeros());
        for (q, r, nv) in &stable {
            let c = q.cross(nv);
            let j = Vector6::new(c.x, c.y, c.z, nv.x, nv.y, nv.z);
            a += j * j.transpose();
            b -= j * *r;
        }
        let Some(x) = a.lu().solve(&b) else { break };
        let step = Rotation3::new(Vector3::new(x[0], x[1], x[2]));
        rot = step * rot;
        t = step * t + Vector3::new(x[3], x[4], x[5]);
        if x.fixed_rows::<3>(0).norm() < 1e-7 && x.fixed_rows::<3>(3).norm() < 1e-5 {
            break;
        }
    }
    let m = rot.matrix();
    let mut al = Alignment {
        rotation: std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)])),
        centre,
        translation: [t.x, t.y, t.z],
        yaw_deg: m[(1, 0)].atan2(m[(0, 0)]).to_degrees(),
        tilt_deg: m[(2, 2)].clamp(-1.0, 1.0).acos().to_degrees(),
        iterations,
        stable_pairs: report.0,
        pairs: report.1,
        median_residual_before_m: report.2,
        median_residual_after_m: report.3,
        rms_residual_after_m: report.4,
        reaches: Vec::new(),
    };
    // the reaches, in world coordinates of the rigidly moved sample
    let world = |q: &Vector3<f64>| [q.x + centre[0], q.y + centre[1], q.z + centre[2]];
    let moved: Vec<Vector3<f64>> = mov.iter().map(|p| rot * Vector3::new(p[0], p[1], p[2]) + t).collect();
    let stations: Vec<f64> = moved.par_iter().map(|q| station(world(q))).collect();
    let (lo, hi) = stations.iter().fold((f64::MAX, f64::MIN), |a, &s| (a.0.min(s), a.1.max(s)));
    if hi > lo {
        let count = (((hi - lo) / reach_len_m).ceil() as usize).max(1);
        let mut shifts = vec![Vector3::zeros(); count];
        let mut used = vec![0usize; count];
        let reach_of = |s: f64| (((s - lo) / reach_len_m) as usize).min(count - 1);
        for _ in 0..3 {
            let pairs: Vec<(usize, f64, Vector3<f64>)> = moved
                .par_iter()
                .zip(&stations)
                .filter_map(|(q, &s)| {
                    let k = reach_of(s);
                    pair(&(q + shifts[k])).map(|(r, nv)| (k, r, nv))
                })
                .collect();
            for k in 0..count {
                // stable ground as the rigid fit saw it: a reach's own median would be
                // pulled by a change that covers much of it (an aggraded bed)
                let (mut a, mut b) = (nalgebra::Matrix3::zeros(), Vector3::zeros());
                let mut n = 0;
                for (_, r, nv) in pairs.iter().filter(|p| p.0 == k && p.1.abs() <= stable_band) {
                    // Tukey's biweight: the pairs near the band's edge count for little
                    let w = (1.0 - (r / stable_band).powi(2)).powi(2);
                    a += w * nv * nv.transpose();
                    b -= w * nv * *r;
                    n += 1;
                }
                used[k] = n;
                if n < MIN_REACH_PAIRS {
                    continue;
                }
                // damped, so a reach without walls in some direction keeps its shift there
                let damp = 1e-3 * a.trace();
                if let Some(x) = (a + nalgebra::Matrix3::identity() * damp).lu().solve(&b) {
                    shifts[k] += x;
                }
            }
        }
        let known: Vec<usize> = (0..count).filter(|&k| used[k] >= MIN_REACH_PAIRS).collect();
        al.reaches = known
            .iter()
            .map(|&k| ReachShift {
                station_m: lo + (k as f64 + 0.5) * reach_len_m,
                shift: [shifts[k].x, shifts[k].y, shifts[k].z],
                stable_pairs: used[k],
            })
            .collect();
        // the residual after the reaches
        let res: Vec<f64> = moved
            .par_iter()
            .zip(&stations)
            .filter_map(|(q, &s)| {
                let d = al.shift_at(s);
                pair(&(q + Vector3::new(d[0], d[1], d[2]))).map(|(r, _)| r)
            })
            .collect();
        let stable: Vec<f64> = res.into_iter().filter(|r| r.abs() <= stable_band).collect();
        al.stable_pairs = stable.len();
        al.median_residual_after_m = median(stable.iter().map(|r| r.abs()).collect());
        al.rms_residual_after_m = (stable.iter().map(|r| r * r).sum::<f64>() / stable.len().max(1) as f64).sqrt();
    }
    al
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A folded surface (floor and two walls, like a channel) with a mound on it.
    fn channel(mound: bool) -> Vec<[f64; 3]> {
        let mut pts = Vec::new();
        for i in 0..200 {
            for j in 0..120 {
                let (x, v) = (i as f64 * 0.25, j as f64 * 0.25 - 15.0);
                // ribs along the floor and a bend in the walls pin the shift along the channel
                let floor = 0.02 * x + 0.3 * (x / 3.0).sin();
                let wall = 6.0 + 1.5 * (x / 8.0).sin() * v.signum();
                let z = if v.abs() < wall.abs() { floor } else { floor + (v.abs() - wall.abs()) * 2.5 };
                let bump = if mound && (x - 25.0).hypot(v) < 4.0 { 1.5 } else { 0.0 };
                pts.push([x, v, z + bump]);
            }
        }
        pts
    }

    #[test]
    fn recovers_a_known_shift_despite_a_change() {
        let reference = channel(false);
        let (yaw, shift) = (0.2f64.to_radians(), [0.15, -0.2, 0.12]);
        // the later epoch: a mound was deposited, and its frame is off by yaw and shift
        let moving: Vec<[f64; 3]> = channel(true)
            .iter()
            .map(|p| {
                let (c, s) = (yaw.cos(), yaw.sin());
                [c * p[0] - s * p[1] + shift[0], s * p[0] + c * p[1] + shift[1], p[2] + shift[2]]
            })
            .collect();
        let a = align(&reference, &moving, 2.0, &|p| p[0], 100.0);
        assert!((a.yaw_deg + 0.2).abs() < 0.02, "{a:?}");
        // points on stable ground go back where they were
        for p in [[5.0, 0.0, 0.1], [40.0, -12.0, 15.8], [45.0, 10.0, 10.9], [10.0, 10.0, 3.0]] {
            let (c, s) = (yaw.cos(), yaw.sin());
            let m = [c * p[0] - s * p[1] + shift[0], s * p[0] + c * p[1] + shift[1], p[2] + shift[2]];
            let back = a.apply_at(m, p[0]);
            let err = ((back[0] - p[0]).powi(2) + (back[1] - p[1]).powi(2) + (back[2] - p[2]).powi(2)).sqrt();
            assert!(err < 0.02, "{p:?} -> {back:?}");
        }
        assert!(a.median_residual_after_m < 0.01 && a.median_residual_before_m > 0.05, "{a:?}");
        assert!(a.stable_pairs < a.pairs, "the mound is left out");
    }
}
