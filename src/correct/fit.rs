//! The horizontal fit of the SLAM trajectory to the DOM centreline (paper Eq. 1–2,
//! generalised).
//!
//! Eq. 2 fits a scale only, but the SLAM frame's heading is unknown and drifts, so
//! the fit here is a similarity anchored at the referred start point, with a slow
//! heading drift: every increment of the smoothed SLAM path is scaled by `f_h` and
//! rotated by `θ + κ·λ`, `λ` the fraction of the path walked. The fit runs in two
//! steps that need no hint of the heading:
//!
//! 1. **Fragment matching (Eq. 1)**: the heading profile of the trajectory along its
//!    arc length is correlated with the centreline's along `f·s`, for every scale
//!    `f` on a fine logarithmic grid; for each `f` the best yaw is the circular mean
//!    of the heading differences, and the score their mean resultant length. The
//!    best `(f, θ)` says which fragment of the centreline the walk matches.
//! 2. **Refinement**: Nelder–Mead over `(ln f, θ, κ)` minimising the mean squared
//!    (capped) distance of the corrected path to the centreline, plus, when the
//!    catalogue gives a referred end point, the squared miss of the end point, which
//!    then dominates.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use std::f64::consts::PI;

/// The horizontal correction: scale, yaw and heading drift over the path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Similarity {
    pub f_h: f64,
    /// Rotation from the SLAM frame to the CRS at the start (rad, counter-clockwise).
    pub yaw: f64,
    /// Heading drift over the whole path (rad): the rotation at the end is `yaw + drift`.
    pub drift: f64,
}

impl Similarity {
    pub fn rotation_at(&self, frac: f64) -> f64 {
        self.yaw + self.drift * frac
    }
}

/// Places a path (xy) by integrating its increments through `sim` from `base`.
pub fn place(xy: &[[f64; 2]], frac: &[f64], sim: &Similarity, base: [f64; 2]) -> Vec<[f64; 2]> {
    let mut out = Vec::with_capacity(xy.len());
    let mut p = base;
    out.push(p);
    for i in 1..xy.len() {
        let a = sim.rotation_at(0.5 * (frac[i] + frac[i - 1]));
        let (dx, dy) = (xy[i][0] - xy[i - 1][0], xy[i][1] - xy[i - 1][1]);
        p = [p[0] + sim.f_h * (a.cos() * dx - a.sin() * dy), p[1] + sim.f_h * (a.sin() * dx + a.cos() * dy)];
        out.push(p);
    }
    out
}

/// Resamples a polyline every `step` of arc length.
pub fn resample(line: &[[f64; 2]], step: f64) -> Vec<[f64; 2]> {
    let mut out = vec![line[0]];
    let mut carry = 0.0;
    for w in line.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let mut d = step - carry;
        while d <= len {
            let f = d / len;
            out.push([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]);
            d += step;
        }
        carry = len - (d - step);
    }
    out
}

fn headings(line: &[[f64; 2]]) -> Vec<f64> {
    line.windows(2).map(|w| (w[1][1] - w[0][1]).atan2(w[1][0] - w[0][0])).collect()
}

/// Result of the horizontal fit.
#[derive(Debug, Clone)]
pub struct HorizontalFit {
    pub sim: Similarity,
    /// The coarse fragment-matching estimate and its score (mean resultant length, 0–1).
    pub coarse: (f64, f64, f64),
    /// RMS distance of the corrected path to the DOM centreline (m).
    pub residual_m: f64,
    /// Chainage range of the matched centreline fragment (m from the centreline start).
    pub fragment_m: [f64; 2],
    /// Miss of the referred end point (m), when one is given.
    pub end_miss_m: Option<f64>,
}

/// The centreline as a search structure.
pub struct Centreline {
    pub points: Vec<[f64; 2]>,
    pub step_m: f64,
    tree: ImmutableKdTree<f64, 2>,
}

impl Centreline {
    pub fn new(line: &[[f64; 2]], step_m: f64) -> Centreline {
        let points = resample(line, step_m);
        let tree = ImmutableKdTree::new_from_slice(&points).expect("a centreline has points");
        Centreline { points, step_m, tree }
    }

    /// Distance (m) to the nearest centreline point and its chainage.
    pub fn nearest(&self, p: [f64; 2]) -> (f64, f64) {
        let r = self.tree.query(&p).nearest_one::<SquaredEuclidean<f64>>().execute();
        (r.distance.sqrt(), r.item as f64 * self.step_m)
    }

    pub fn length(&self) -> f64 {
        (self.points.len() - 1) as f64 * self.step_m
    }
}

/// Step 1: heading-profile correlation over scale (Eq. 1).
pub fn match_fragment(path_xy: &[[f64; 2]], centre: &Centreline) -> (f64, f64, f64) {
    let step = 1.0;
    let t = resample(path_xy, step);
    let c = resample(&centre.points, step);
    let (ht, hc) = (headings(&t), headings(&c));
    let lc = hc.len() as f64 * step;
    let lt = ht.len() as f64 * step;
    let mut best = (1.0, 0.0, -1.0);
    let mut f: f64 = 0.3;
    while f < 3.5 {
        // the walk must fit within the centreline
        if f * lt <= lc + 10.0 {
            let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
            for (i, h) in ht.iter().enumerate().step_by(2) {
                let j = ((i as f64 + 0.5) * step * f / step) as usize;
                if j >= hc.len() {
                    break;
                }
                let d = hc[j] - h;
                sx += d.cos();
                sy += d.sin();
                n += 1.0;
            }
            if n >= 10.0 {
                let r = (sx * sx + sy * sy).sqrt() / n;
                if r > best.2 {
                    best = (f, sy.atan2(sx), r);
                }
            }
        }
        f *= 1.002;
    }
    best
}

fn nelder_mead(f: impl Fn(&[f64; 3]) -> f64, x0: [f64; 3], step: [f64; 3], iters: usize) -> ([f64; 3], f64) {
    let mut simplex: Vec<([f64; 3], f64)> = vec![(x0, f(&x0))];
    for k in 0..3 {
        let mut x = x0;
        x[k] += step[k];
        simplex.push((x, f(&x)));
    }
    for _ in 0..iters {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let centroid = {
            let mut c = [0.0; 3];
            for (x, _) in &simplex[..3] {
                for k in 0..3 {
                    c[k] += x[k] / 3.0;
                }
            }
            c
        };
        let worst = simplex[3];
        let along = |t: f64| -> [f64; 3] { [0, 1, 2].map(|k| centroid[k] + t * (worst.0[k] - centroid[k])) };
        let xr = along(-1.0);
        let fr = f(&xr);
        if fr < simplex[0].1 {
            let xe = along(-2.0);
            let fe = f(&xe);
            simplex[3] = if fe < fr { (xe, fe) } else { (xr, fr) };
        } else if fr < simplex[2].1 {
            simplex[3] = (xr, fr);
        } else {
            let xc = along(0.5);
            let fc = f(&xc);
            if fc < worst.1 {
                simplex[3] = (xc, fc);
            } else {
                let best = simplex[0].0;
                for s in simplex.iter_mut().skip(1) {
                    s.0 = [0, 1, 2].map(|k| best[k] + 0.5 * (s.0[k] - best[k]));
                    s.1 = f(&s.0);
                }
            }
        }
        let spread =
            simplex.iter().map(|s| s.1).fold(f64::MIN, f64::max) - simplex.iter().map(|s| s.1).fold(f64::MAX, f64::min);
        if spread < 1e-10 {
            break;
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    simplex[0]
}

/// Distance (m) beyond which a path sample counts as an outlier.
const CAP_M: f64 = 15.0;

/// A heading drift is kept only when it lowers the objective by more than this
/// fraction: walker wander alone buys a fraction of a percent with a spurious drift,
/// a real one (tenths of a degree and up over a kilometre) buys far more.
const DRIFT_GAIN: f64 = 0.02;

/// The referred end point and where the path must meet it.
#[derive(Debug, Clone, Copy)]
pub struct EndConstraint {
    pub xy: [f64; 2],
    /// Dense index of the path's last point.
    pub index: usize,
    /// The last raw keyframe's offset from that point (SLAM frame): its sway.
    pub offset: [f64; 2],
}

impl EndConstraint {
    fn miss(&self, placed: &[[f64; 2]], sim: &Similarity) -> f64 {
        let a = sim.rotation_at(1.0);
        let (dx, dy) = (self.offset[0], self.offset[1]);
        let p = placed[self.index];
        let e = [p[0] + sim.f_h * (a.cos() * dx - a.sin() * dy), p[1] + sim.f_h * (a.sin() * dx + a.cos() * dy)];
        (e[0] - self.xy[0]).hypot(e[1] - self.xy[1])
    }
}

/// Steps 1 and 2: the horizontal similarity of the smoothed dense path.
///
/// `path_xy`/`frac` are the smoothed dense SLAM path and its path fractions; `base`
/// maps the path's first point (the start, after removing the sway offset); `end`
/// is the referred end point and `end_index` the dense index that should reach it.
pub fn fit(
    path_xy: &[[f64; 2]],
    frac: &[f64],
    base: impl Fn(&Similarity) -> [f64; 2],
    centre: &Centreline,
    end: Option<EndConstraint>,
) -> HorizontalFit {
    let coarse = match_fragment(path_xy, centre);
    // relative to the first point, samples every ~2 m
    let every = (path_xy.len() / 600).max(1);
    let idx: Vec<usize> = (0..path_xy.len()).step_by(every).chain(std::iter::once(path_xy.len() - 1)).collect();
    let objective = |x: &[f64; 3], with_drift: bool| -> f64 {
        let sim = Similarity { f_h: x[0].exp(), yaw: x[1], drift: if with_drift { x[2] } else { 0.0 } };
        let placed = place(path_xy, frac, &sim, base(&sim));
        let mut j = idx.iter().map(|&i| centre.nearest(placed[i]).0.min(CAP_M).powi(2)).sum::<f64>() / idx.len() as f64;
        if let Some(e) = &end {
            j += 1000.0 * e.miss(&placed, &sim).powi(2);
        }
        j
    };
    let mut starts = vec![[coarse.0.ln(), coarse.1, 0.0]];
    if let Some(e) = &end {
        // the similarity that puts the end point right, heading drift ignored
        let b = base(&Similarity { f_h: 1.0, yaw: 0.0, drift: 0.0 });
        let k = e.index;
        let (dx, dy) = (path_xy[k][0] + e.offset[0] - path_xy[0][0], path_xy[k][1] + e.offset[1] - path_xy[0][1]);
        let (ex, ey) = (e.xy[0] - b[0], e.xy[1] - b[1]);
        let f = ex.hypot(ey) / dx.hypot(dy).max(1e-9);
        starts.push([f.ln(), ey.atan2(ex) - dy.atan2(dx), 0.0]);
    }
    let solve = |with_drift: bool| {
        let obj = |x: &[f64; 3]| objective(x, with_drift);
        let mut best = ([0.0; 3], f64::INFINITY);
        for s in &starts {
            let r = nelder_mead(obj, *s, [0.02, 2f64.to_radians(), 0.5f64.to_radians()], 600);
            let r = nelder_mead(obj, r.0, [0.002, 0.2f64.to_radians(), 0.1f64.to_radians()], 600);
            if r.1 < best.1 {
                best = r;
            }
        }
        if !with_drift {
            best.0[2] = 0.0;
        }
        best
    };
    let (plain, drifting) = (solve(false), solve(true));
    let best = if drifting.1 < plain.1 * (1.0 - DRIFT_GAIN) { drifting } else { plain };
    let x = best.0;
    let yaw = (x[1] + PI).rem_euclid(2.0 * PI) - PI;
    let sim = Similarity { f_h: x[0].exp(), yaw, drift: x[2] };
    let placed = place(path_xy, frac, &sim, base(&sim));
    let d: Vec<(f64, f64)> = idx.iter().map(|&i| centre.nearest(placed[i])).collect();
    let residual_m = (d.iter().map(|v| v.0 * v.0).sum::<f64>() / d.len() as f64).sqrt();
    let fragment_m = [d.first().map_or(0.0, |v| v.1), d.last().map_or(0.0, |v| v.1)];
    let end_miss_m = end.map(|e| e.miss(&placed, &sim));
    HorizontalFit { sim, coarse, residual_m, fragment_m, end_miss_m }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A winding line, and the same line seen through an unknown similarity.
    fn line() -> Vec<[f64; 2]> {
        let mut p = [0.0, 0.0];
        let mut out = vec![p];
        for i in 0..1200 {
            let s = i as f64;
            let h = 0.6 * (2.0 * PI * s / 400.0).sin() + 0.3 * (2.0 * PI * s / 170.0).cos();
            p = [p[0] + h.cos(), p[1] + h.sin()];
            out.push(p);
        }
        out
    }

    #[test]
    fn recovers_scale_and_any_yaw_without_a_hint() {
        let truth = line();
        let centre = Centreline::new(&truth, 0.5);
        for yaw_deg in [-170.0f64, -120.0, 0.0, 63.0, 150.0] {
            let sim = Similarity { f_h: 0.856, yaw: yaw_deg.to_radians(), drift: 0.0 };
            // SLAM path: the first 1000 m, inverse-transformed
            let slam: Vec<[f64; 2]> = truth[..1000]
                .iter()
                .map(|p| {
                    let a = -sim.yaw;
                    let (x, y) = (p[0] / sim.f_h, p[1] / sim.f_h);
                    [a.cos() * x - a.sin() * y, a.sin() * x + a.cos() * y]
                })
                .collect();
            let s = super::super::path::arc_length(&slam.iter().map(|p| [p[0], p[1], 0.0]).collect::<Vec<_>>());
            let frac: Vec<f64> = s.iter().map(|v| v / s.last().unwrap()).collect();
            let fit = fit(&slam, &frac, |_| [0.0, 0.0], &centre, None);
            assert!((fit.sim.f_h / 0.856 - 1.0).abs() < 0.005, "yaw {yaw_deg}: f_h {}", fit.sim.f_h);
            let dyaw = ((fit.sim.yaw - sim.yaw + PI).rem_euclid(2.0 * PI) - PI).to_degrees();
            assert!(dyaw.abs() < 0.5, "yaw {yaw_deg}: off by {dyaw}");
            assert!(fit.residual_m < 0.3, "{}", fit.residual_m);
        }
    }
}
