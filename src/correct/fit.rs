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

use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use std::f64::consts::PI;

/// The horizontal correction along the walk: a scale on each segment between nodes
/// (path fractions `0 = u₀ < … < uₙ = 1`) and a rotation that varies linearly
/// between them. One segment is the paper's similarity with a heading drift linear
/// in the path walked; control points add nodes, so the correction is as free as
/// the points that pin it. `shift` is the start's fitted horizontal offset (m),
/// non-zero only when the start is given with an accuracy.
#[derive(Debug, Clone, PartialEq)]
pub struct Warp {
    pub nodes: Vec<f64>,
    /// ln of each segment's scale (`nodes.len() − 1` of them).
    pub log_scale: Vec<f64>,
    /// Rotation from the SLAM frame to the CRS at each node (rad, counter-clockwise).
    pub heading: Vec<f64>,
    pub shift: [f64; 2],
}

impl Warp {
    /// One segment: scale `f_h`, rotation `yaw` at the start and `yaw + drift` at the end.
    pub fn similarity(f_h: f64, yaw: f64, drift: f64) -> Warp {
        Warp { nodes: vec![0.0, 1.0], log_scale: vec![f_h.ln()], heading: vec![yaw, yaw + drift], shift: [0.0; 2] }
    }

    fn segment(&self, u: f64) -> usize {
        self.nodes[1..self.nodes.len() - 1].partition_point(|&n| n <= u)
    }

    pub fn rotation_at(&self, u: f64) -> f64 {
        piecewise_linear(&self.nodes, &self.heading, u)
    }

    pub fn scale_at(&self, u: f64) -> f64 {
        self.log_scale[self.segment(u)].exp()
    }

    /// Rotation at the start (rad).
    pub fn yaw(&self) -> f64 {
        self.heading[0]
    }

    /// Rotation at the end less the rotation at the start (rad).
    pub fn drift(&self) -> f64 {
        self.heading[self.heading.len() - 1] - self.heading[0]
    }

    /// The scale averaged over the path walked.
    pub fn mean_scale(&self) -> f64 {
        self.nodes.windows(2).zip(&self.log_scale).map(|(w, g)| (w[1] - w[0]) * g.exp()).sum()
    }

    /// The rotation averaged over the path walked (rad).
    pub fn mean_rotation(&self) -> f64 {
        self.nodes.windows(2).zip(self.heading.windows(2)).map(|(w, h)| (w[1] - w[0]) * 0.5 * (h[0] + h[1])).sum()
    }

    /// Moves an offset `d` (SLAM frame) at path fraction `u` as the correction does there.
    pub fn apply(&self, u: f64, d: [f64; 2]) -> [f64; 2] {
        let (a, f) = (self.rotation_at(u), self.scale_at(u));
        let r = crate::geom::rotate(a, d);
        [f * r[0], f * r[1]]
    }
}

/// The polyline through `(xs[k], ys[k])` (`xs` ascending) at `u`, constant past its ends.
pub fn piecewise_linear(xs: &[f64], ys: &[f64], u: f64) -> f64 {
    let k = xs.partition_point(|&x| x <= u);
    if k == 0 {
        return ys[0];
    }
    if k == xs.len() {
        return ys[k - 1];
    }
    let f = (u - xs[k - 1]) / (xs[k] - xs[k - 1]).max(1e-12);
    ys[k - 1] + f * (ys[k] - ys[k - 1])
}

/// Places a path (xy) by integrating its increments through `warp` from `base`.
pub fn place(xy: &[[f64; 2]], frac: &[f64], warp: &Warp, base: [f64; 2]) -> Vec<[f64; 2]> {
    let mut out = Vec::with_capacity(xy.len());
    let mut p = base;
    out.push(p);
    for i in 1..xy.len() {
        let d = warp.apply(0.5 * (frac[i] + frac[i - 1]), [xy[i][0] - xy[i - 1][0], xy[i][1] - xy[i - 1][1]]);
        p = [p[0] + d[0], p[1] + d[1]];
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
    pub warp: Warp,
    /// The coarse fragment-matching estimate and its score (mean resultant length, 0–1).
    pub coarse: (f64, f64, f64),
    /// RMS distance of the corrected path from where it keeps beside the centreline (m).
    pub residual_m: f64,
    /// The walk's fitted distance from the DOM's centreline (m, positive to the
    /// centreline's left looking up the walk).
    pub offset_m: f64,
    /// Chainage range of the matched centreline fragment (m from the centreline start).
    pub fragment_m: [f64; 2],
    /// Miss of each tie (m), in the order given.
    pub tie_miss_m: Vec<f64>,
    /// Each point of the path's horizontal standard uncertainty (m, radial): the
    /// fit's covariance (the objective's curvature at its minimum, the objective
    /// being a χ² of the ties, the priors and the centreline's evidence) carried to
    /// the point, and in quadrature the scale's wander the warp cannot follow
    /// ([`SCALE_CHANGE_PRIOR`] of the path to the nearest tied place); NaN where the
    /// curvature does not pin the correction.
    pub sigma_m: Vec<f64>,
    /// Without ties (one segment), the same with the scale held, as where the
    /// map's footprint finds it apart from this fit ([`sigma_about_start`]): what
    /// the rotation, the heading drift, the start and the distance from the
    /// centreline leave, and the scale's wander.
    pub sigma_scale_held_m: Option<Vec<f64>>,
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
        let (d, s) = self.signed(p);
        (d.abs(), s)
    }

    /// Signed distance (m, positive to the left of the centreline's direction) to
    /// the nearest centreline point, and its chainage.
    pub fn signed(&self, p: [f64; 2]) -> (f64, f64) {
        let r = self.tree.query(&p).nearest_one::<SquaredEuclidean<f64>>().execute();
        let i = r.item as usize;
        let n = self.points.len();
        let (a, b) = (self.points[i.saturating_sub(1)], self.points[(i + 1).min(n - 1)]);
        let t = [b[0] - a[0], b[1] - a[1]];
        let q = self.points[i];
        let v = [p[0] - q[0], p[1] - q[1]];
        let cross = t[0] * v[1] - t[1] * v[0];
        (r.distance.sqrt().copysign(cross), i as f64 * self.step_m)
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

/// A solver's best parameter vector and its objective's value.
type Solved = (Vec<f64>, f64);

/// An objective over a parameter vector, as argmin's solvers take it.
struct Objective<F>(F);

impl<F: Fn(&[f64]) -> f64> CostFunction for Objective<F> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, x: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        // argmin's simplex cannot order a NaN (it stops with an error): a parameter
        // vector the objective cannot evaluate is as bad as any can be
        let v = (self.0)(x);
        Ok(if v.is_nan() { f64::INFINITY } else { v })
    }
}

/// Nelder–Mead downhill simplex (argmin's) from `x0` with initial steps `step`, for
/// at most `iters` iterations or until the simplex's costs agree to 1e-10.
fn nelder_mead(f: impl Fn(&[f64]) -> f64, x0: &[f64], step: &[f64], iters: usize) -> (Vec<f64>, f64) {
    let mut simplex = vec![x0.to_vec()];
    for k in 0..x0.len() {
        let mut x = x0.to_vec();
        x[k] += step[k];
        simplex.push(x);
    }
    let solver = NelderMead::new(simplex).with_sd_tolerance(1e-10).expect("a tolerance of 1e-10 is valid");
    let run = Executor::new(Objective(&f), solver)
        .configure(|s| s.max_iters(iters as u64))
        .timer(false)
        .run()
        .expect("a cost that is never NaN keeps the simplex ordered");
    let state = run.state();
    match &state.best_param {
        Some(x) => (x.clone(), state.best_cost),
        None => (x0.to_vec(), f(x0)),
    }
}

/// Distance (m) beyond which a path sample counts as an outlier.
const CAP_M: f64 = 15.0;

/// Without control points, a heading drift is kept only when it lowers the
/// objective by more than this fraction: walker wander alone buys a fraction of a
/// percent with a spurious drift, a real one (tenths of a degree and up over a
/// kilometre) buys far more. With them, the drift's priors govern it instead.
const DRIFT_GAIN: f64 = 0.02;

/// With the walk's end point given, the walk's distance from the centreline is
/// kept only where it lowers the objective by more than this fraction. Held at both
/// ends, a walk fitted on a centreline that lies off the bed by a lit wall's width
/// is bowed onto it in between: gullygen `nobaro` 1–3 came out 9.9–10.9 m off at
/// mid-walk (7.3–8.0 m rms), seed 1's map turned by up to 3°; beside the line,
/// 1.0–2.5 m (0.7–1.7 m rms), at distances of 5.9–9.3 m, which lowered seed 1's
/// objective by 56–57 %. Where the centreline has no such bias (`synth`'s DOM), a
/// distance buys 0.3–4.3 % from the walker's wander and a drift traded against it
/// (seed 3: 0.84 m, the walk 0.4 m worse rms; seed 4 at 098d034: 1.4 m with a drift
/// 1.3° too large).
const HELD_DISTANCE_GAIN: f64 = 0.15;

/// A world point the corrected path must pass: the referred end point or a control
/// point, tied to a dense index of the path.
#[derive(Debug, Clone, Copy)]
pub struct Tie {
    pub xy: [f64; 2],
    /// Dense index of the path point it is tied to.
    pub index: usize,
    /// The tied SLAM position's offset from that point (SLAM frame): a keyframe's
    /// sway, or where a SLAM-frame position lies off the smoothed path.
    pub offset: [f64; 2],
    /// Horizontal standard uncertainty (m).
    pub sigma_m: f64,
}

impl Tie {
    /// The corrected tied position.
    fn placed(&self, placed: &[[f64; 2]], frac: &[f64], warp: &Warp) -> [f64; 2] {
        let d = warp.apply(frac[self.index], self.offset);
        let p = placed[self.index];
        [p[0] + d[0], p[1] + d[1]]
    }

    fn miss(&self, placed: &[[f64; 2]], frac: &[f64], warp: &Warp) -> f64 {
        let e = self.placed(placed, frac, warp);
        (e[0] - self.xy[0]).hypot(e[1] - self.xy[1])
    }
}

/// The heading drift over a whole walk that a correction with control points (two
/// segments or more) takes as one standard deviation (rad): SLAM's yaw drift is of the order of a degree a kilometre.
const DRIFT_PRIOR: f64 = 2.0 * PI / 180.0;

/// How much the heading drift's rate may change from one segment between ties to
/// the next (rad per walk): gyro bias wanders slowly, the centreline's bias does not.
const DRIFT_CHANGE_PRIOR: f64 = 0.25 * PI / 180.0;

/// How much the scale may change from one segment between ties to the next (ln).
const SCALE_CHANGE_PRIOR: f64 = 0.005;

/// Ties closer than this (path fraction) to the previous node add no node of their own.
const MIN_SEGMENT: f64 = 0.02;

/// The nodes of the warp: the start, every tie at least [`MIN_SEGMENT`] beyond the
/// previous node, and the end.
fn nodes_of(ties: &[Tie], frac: &[f64]) -> Vec<f64> {
    let mut u: Vec<f64> = ties.iter().map(|t| frac[t.index]).collect();
    u.sort_by(f64::total_cmp);
    let mut nodes = vec![0.0];
    for v in u {
        if v - nodes[nodes.len() - 1] >= MIN_SEGMENT && 1.0 - v >= MIN_SEGMENT {
            nodes.push(v);
        }
    }
    nodes.push(1.0);
    nodes
}

/// Steps 1 and 2: the horizontal correction of the smoothed dense path.
///
/// `path_xy`/`frac` are the smoothed dense SLAM path and its path fractions; `base`
/// maps the path's first point (the start, after removing the sway offset) for a
/// warp (its `shift` included); `ties` are the points the path must pass;
/// `start_sigma_m` the start's horizontal accuracy (0: exact); `width_m` the
/// channel's mean width, which sets how much the centreline's evidence weighs
/// against the ties'.
///
/// With `beside`, the walk may keep beside the DOM's centreline at a constant
/// distance, fitted, not on it: where one wall is lit and the other in shade, the
/// bright band the channel is found as is the bed and the lit wall, and its
/// centreline lies off the bed by half the lit wall's width, metres on one side all
/// the way. A fit held to the centreline itself bends the walk's heading and scale
/// to reach it from the start, which is where the walk is.
#[allow(clippy::too_many_arguments)]
pub fn fit(
    path_xy: &[[f64; 2]],
    frac: &[f64],
    base: impl Fn(&Warp) -> [f64; 2] + Sync,
    centre: &Centreline,
    ties: &[Tie],
    start_sigma_m: f64,
    width_m: f64,
    beside: bool,
) -> HorizontalFit {
    let coarse = match_fragment(path_xy, centre);
    let nodes = nodes_of(ties, frac);
    let segs = nodes.len() - 1;
    let free_start = start_sigma_m > 0.0;
    // relative to the first point, samples every ~2 m
    let every = (path_xy.len() / 600).max(1);
    let idx: Vec<usize> = (0..path_xy.len()).step_by(every).chain(std::iter::once(path_xy.len() - 1)).collect();
    // The centreline's evidence: its samples' mean squared distance, weighed as
    // one independent sample every two channel widths of path, each with the
    // spread of a walker anywhere across the middle half of the channel.
    let slam_length: f64 = path_xy.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum();
    let w = width_m.max(1.0);
    let weight = ((coarse.0 * slam_length / (2.0 * w)).max(1.0)) / (w * w / 16.0);
    // the walk's distance from the centreline, the last parameter: within the
    // channel, so a fit that puts it beyond half the channel's width pays for it
    let off = 2 * segs + 1 + if free_start { 2 } else { 0 };
    let warp_of = |x: &[f64], with_drift: bool| -> Warp {
        let heading: Vec<f64> = (0..=segs).map(|k| if with_drift { x[segs + k] } else { x[segs] }).collect();
        let log_scale = x[..segs].to_vec();
        let shift = if free_start { [x[2 * segs + 1], x[2 * segs + 2]] } else { [0.0; 2] };
        Warp { nodes: nodes.clone(), log_scale, heading, shift }
    };
    let objective = |x: &[f64], with_drift: bool| -> f64 {
        let warp = warp_of(x, with_drift);
        let placed = place(path_xy, frac, &warp, base(&warp));
        let centre_term =
            idx.iter().map(|&i| (centre.signed(placed[i]).0 - x[off]).abs().min(CAP_M).powi(2)).sum::<f64>()
                / idx.len() as f64;
        let tie_term: f64 = ties.iter().map(|t| (t.miss(&placed, frac, &warp) / t.sigma_m).powi(2)).sum();
        let start_term =
            if free_start { (warp.shift[0].powi(2) + warp.shift[1].powi(2)) / start_sigma_m.powi(2) } else { 0.0 };
        // the centreline's bias (one wall lit, the other in shade) bends the heading
        // and the scale where ties leave them free: priors keep the drift to what
        // SLAM heading drift is, and its rate and the scale from jumping between
        // segments (past the last tie, the walk keeps the drift and scale it had)
        let drift_term: f64 = if segs == 1 {
            0.0
        } else {
            let rate = |k: usize| (warp.heading[k + 1] - warp.heading[k]) / (nodes[k + 1] - nodes[k]);
            let size: f64 = (0..segs).map(|k| (rate(k) / DRIFT_PRIOR).powi(2) * (nodes[k + 1] - nodes[k])).sum();
            let change: f64 = (1..segs).map(|k| ((rate(k) - rate(k - 1)) / DRIFT_CHANGE_PRIOR).powi(2)).sum();
            let scale: f64 =
                (1..segs).map(|k| ((warp.log_scale[k] - warp.log_scale[k - 1]) / SCALE_CHANGE_PRIOR).powi(2)).sum();
            size + change + scale
        };
        let beyond = (x[off].abs() - 0.5 * w).max(0.0);
        weight * centre_term + tie_term + start_term + drift_term + beyond * beyond
    };
    let pack = |g: &[f64], h: &[f64]| -> Vec<f64> {
        let mut x = g.to_vec();
        x.extend_from_slice(h);
        if free_start {
            x.extend_from_slice(&[0.0, 0.0]);
        }
        x.push(0.0);
        x
    };
    let mut starts = vec![pack(&vec![coarse.0.ln(); segs], &vec![coarse.1; segs + 1])];
    if !ties.is_empty() {
        // each segment's chord similarity between the known points at its ends,
        // heading drift ignored; a segment past the last tie takes its neighbour's
        let b = base(&Warp::similarity(1.0, 0.0, 0.0));
        let mut known: Vec<(f64, [f64; 2], [f64; 2])> = vec![(0.0, b, path_xy[0])];
        for t in ties {
            let k = t.index;
            known.push((frac[k], t.xy, [path_xy[k][0] + t.offset[0], path_xy[k][1] + t.offset[1]]));
        }
        known.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut g = vec![f64::NAN; segs];
        let mut rot = vec![f64::NAN; segs];
        for pair in known.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            let (dw, ds) = ([b.1[0] - a.1[0], b.1[1] - a.1[1]], [b.2[0] - a.2[0], b.2[1] - a.2[1]]);
            if ds[0].hypot(ds[1]) < 1.0 {
                continue;
            }
            let k = nodes.partition_point(|&n| n <= 0.5 * (a.0 + b.0)).saturating_sub(1).min(segs - 1);
            g[k] = (dw[0].hypot(dw[1]) / ds[0].hypot(ds[1])).ln();
            rot[k] = dw[1].atan2(dw[0]) - ds[1].atan2(ds[0]);
        }
        for k in 0..segs {
            if g[k].is_nan() {
                let near = (0..segs).filter(|&j| !g[j].is_nan()).min_by_key(|&j| j.abs_diff(k));
                (g[k], rot[k]) = near.map_or((coarse.0.ln(), coarse.1), |j| (g[j], rot[j]));
            }
        }
        // unwrap the rotations onto one branch
        for k in 1..segs {
            rot[k] = rot[k - 1] + ((rot[k] - rot[k - 1] + PI).rem_euclid(2.0 * PI) - PI);
        }
        let h: Vec<f64> = (0..=segs)
            .map(|k| match k {
                0 => rot[0],
                _ if k == segs => rot[segs - 1],
                _ => 0.5 * (rot[k - 1] + rot[k]),
            })
            .collect();
        starts.push(pack(&g, &h));
    }
    let steps = |scale: f64| -> Vec<f64> {
        let mut s = vec![0.02 * scale; segs];
        s.extend(std::iter::repeat_n(2f64.to_radians() * scale, segs + 1));
        if free_start {
            s.extend_from_slice(&[start_sigma_m * scale, start_sigma_m * scale]);
        }
        s.push(2.0 * scale);
        s
    };
    let iters = 200 * (2 * segs + 4);
    // `held`: the walk's distance from the centreline held at that value
    let solve = |with_drift: bool, held: Option<f64>| {
        let obj = |x: &[f64]| match held {
            Some(b) => {
                let mut y = x.to_vec();
                y[off] = b;
                objective(&y, with_drift)
            }
            None => objective(x, with_drift),
        };
        let mut best = (Vec::new(), f64::INFINITY);
        for s in &starts {
            let r = nelder_mead(obj, s, &steps(1.0), iters);
            let r = nelder_mead(obj, &r.0, &steps(0.1), iters);
            if r.1 < best.1 {
                best = r;
            }
        }
        if let Some(b) = held {
            best.0[off] = b;
        }
        best
    };
    // The walk's distance from the centreline is kept, as the heading drift is,
    // only where it lowers the objective by more than DRIFT_GAIN (on gullygen it
    // halves it): with both ends of the walk held (the start, a tie), a drift bows
    // the walk to one side in between and so does a distance, which would otherwise
    // stand in for a drift that is there. With the walk's end point given, the
    // distance must buy more (HELD_DISTANCE_GAIN).
    let at = |held: Option<f64>| (solve(false, held), solve(true, held));
    let end_given = ties.iter().any(|t| t.index + 1 == path_xy.len());
    let (on, off_line) = if !beside {
        (at(Some(0.0)), None)
    } else {
        let (on, off_line) = rayon::join(|| at(Some(0.0)), || at(None));
        (on, Some(off_line))
    };
    let least = |f: &(Solved, Solved)| f.0.1.min(f.1.1);
    let gain = if end_given { HELD_DISTANCE_GAIN } else { DRIFT_GAIN };
    let (offset, (plain, drifting)) = match off_line {
        Some(b) if least(&b) < least(&on) * (1.0 - gain) => (true, b),
        _ => (false, on),
    };
    // With control points (two segments or more), the drift is always fitted: its
    // priors (DRIFT_PRIOR and the change between segments) already hold it to what
    // SLAM's heading drift is, and the segment past the last tie has only the drift
    // to carry the heading on. Held to the first segment's heading instead, that
    // segment ended 0.26-0.53 % of the walk off on gullygen `paper` 1 and `steep` 7
    // in November (one control point halfway), where the gain rule had dropped a
    // true drift of -0.6 and +1.2 degrees.
    let with_drift = segs > 1 || drifting.1 < plain.1 * (1.0 - DRIFT_GAIN);
    let best = if with_drift { &drifting.0 } else { &plain.0 };
    // the parameters in play: the scales, the headings (one without drift), the start
    let mut active: Vec<usize> = (0..segs).collect();
    active.extend(if with_drift { segs..2 * segs + 1 } else { segs..segs + 1 });
    if free_start {
        active.extend([2 * segs + 1, 2 * segs + 2]);
    }
    if offset {
        active.push(off);
    }
    let h = steps(0.05);
    let positions = |x: &[f64]| {
        let w = warp_of(x, with_drift);
        place(path_xy, frac, &w, base(&w))
    };
    let chi2 = |x: &[f64]| objective(x, with_drift);
    let axes: Vec<Vec<(usize, f64)>> = active.iter().map(|&k| vec![(k, h[k])]).collect();
    let tied: Vec<usize> = ties.iter().map(|t| t.index).collect();
    let wandered = wander(&positions(best), &tied);
    let with_wander = |mut s: Vec<f64>| {
        s.iter_mut().zip(&wandered).for_each(|(s, w)| *s = s.hypot(*w));
        s
    };
    let sigma_m = with_wander(uncertainty(&chi2, &positions, best, &axes));
    // without ties, where the footprint may set the scale: the same with it held
    let sigma_scale_held_m = ties.is_empty().then(|| {
        let held: Vec<Vec<(usize, f64)>> = axes.iter().filter(|a| a[0].0 >= segs).cloned().collect();
        with_wander(uncertainty(&chi2, &positions, best, &held))
    });
    let mut warp = warp_of(best, with_drift);
    let turn = (warp.heading[0] + PI).rem_euclid(2.0 * PI) - PI - warp.heading[0];
    warp.heading.iter_mut().for_each(|h| *h += turn);
    let placed = place(path_xy, frac, &warp, base(&warp));
    let offset_m = best[off];
    let (residual_m, fragment_m) = keeping_beside(centre, &placed, &idx, offset_m);
    let tie_miss_m = ties.iter().map(|t| t.miss(&placed, frac, &warp)).collect();
    HorizontalFit { warp, coarse, residual_m, fragment_m, tie_miss_m, sigma_m, sigma_scale_held_m, offset_m }
}

/// What the warp cannot follow at each of the path's points `placed`: SLAM's scale
/// wanders within a segment as it does between segments (the prior's 0.5 %), so a
/// point is uncertain by that much of the path between it and the nearest tied
/// place (the start, and the points `tied`).
fn wander(placed: &[[f64; 2]], tied: &[usize]) -> Vec<f64> {
    let walked = super::path::arc_length(&placed.iter().map(|p| [p[0], p[1], 0.0]).collect::<Vec<_>>());
    let at: Vec<f64> = std::iter::once(0.0).chain(tied.iter().map(|&i| walked[i])).collect();
    walked.iter().map(|w| SCALE_CHANGE_PRIOR * at.iter().map(|t| (w - t).abs()).fold(f64::INFINITY, f64::min)).collect()
}

/// Each of the path's points' horizontal standard uncertainty (m, radial) where
/// the scale about its start (`placed[0]`) was found apart from the centreline
/// fit, as the map's footprint finds it without ties: what the fit leaves with the
/// scale held (`held_m`, [`HorizontalFit::sigma_scale_held_m`]) and the scale's own
/// uncertainty (`scale_sigma`, a share) over the point's distance from the start,
/// in quadrature.
pub fn sigma_about_start(placed: &[[f64; 2]], held_m: &[f64], scale_sigma: f64) -> Vec<f64> {
    let s0 = placed[0];
    placed.iter().zip(held_m).map(|(p, h)| h.hypot(scale_sigma * (p[0] - s0[0]).hypot(p[1] - s0[1]))).collect()
}

/// The RMS distance of the path points `placed[idx]` from where they keep
/// `offset_m` beside the centreline, and the chainage range of the fragment they
/// span (first and last of `idx`).
pub fn keeping_beside(centre: &Centreline, placed: &[[f64; 2]], idx: &[usize], offset_m: f64) -> (f64, [f64; 2]) {
    let residual =
        (idx.iter().map(|&i| (centre.signed(placed[i]).0 - offset_m).powi(2)).sum::<f64>() / idx.len() as f64).sqrt();
    (residual, [centre.nearest(placed[idx[0]]).1, centre.nearest(placed[idx[idx.len() - 1]]).1])
}

/// The radial standard uncertainty of each of the positions `place(x)` gives, from
/// the Laplace approximation at the minimum `x` of the χ² `objective` over the
/// directions `dirs` from it (each a step of some parameters, `(index, step)`; the
/// others held): the covariance in those steps is twice the inverse of the
/// objective's Hessian along them (central differences), carried to each position
/// through its Jacobian. NaN everywhere where the Hessian is not positive definite.
fn uncertainty(
    objective: &dyn Fn(&[f64]) -> f64,
    place: &dyn Fn(&[f64]) -> Vec<[f64; 2]>,
    x: &[f64],
    dirs: &[Vec<(usize, f64)>],
) -> Vec<f64> {
    let n = dirs.len();
    let at = |moves: &[(usize, f64)]| {
        let mut y = x.to_vec();
        for &(k, d) in moves {
            for &(i, step) in &dirs[k] {
                y[i] += d * step;
            }
        }
        y
    };
    let f0 = objective(x);
    let mut hess = nalgebra::DMatrix::<f64>::zeros(n, n);
    for i in 0..n {
        let (fp, fm) = (objective(&at(&[(i, 1.0)])), objective(&at(&[(i, -1.0)])));
        hess[(i, i)] = fp - 2.0 * f0 + fm;
        for j in 0..i {
            let f = |a: f64, b: f64| objective(&at(&[(i, a), (j, b)]));
            let v = (f(1.0, 1.0) - f(1.0, -1.0) - f(-1.0, 1.0) + f(-1.0, -1.0)) / 4.0;
            hess[(i, j)] = v;
            hess[(j, i)] = v;
        }
    }
    let placed0 = place(x);
    if n == 0 {
        return vec![0.0; placed0.len()];
    }
    let Some(chol) = hess.cholesky() else { return vec![f64::NAN; placed0.len()] };
    let cov = chol.inverse() * 2.0;
    // each position's derivative along each direction
    let jac: Vec<Vec<[f64; 2]>> = (0..n)
        .map(|k| {
            let (p, m) = (place(&at(&[(k, 1.0)])), place(&at(&[(k, -1.0)])));
            p.iter().zip(&m).map(|(a, b)| [(a[0] - b[0]) / 2.0, (a[1] - b[1]) / 2.0]).collect()
        })
        .collect();
    (0..placed0.len())
        .map(|i| {
            let mut var = 0.0;
            for a in 0..n {
                for b in 0..n {
                    var += cov[(a, b)] * (jac[a][i][0] * jac[b][i][0] + jac[a][i][1] * jac[b][i][1]);
                }
            }
            var.max(0.0).sqrt()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scale_found_apart_adds_its_share_of_the_distance_from_the_start() {
        // a walk bending back towards its start: the distance, not the path, counts
        let placed: Vec<[f64; 2]> =
            (0..=200).map(|i| if i <= 100 { [i as f64, 0.0] } else { [100.0, (i - 100) as f64] }).collect();
        let held = vec![0.3; placed.len()];
        let s = sigma_about_start(&placed, &held, 0.002);
        assert!((s[0] - 0.3).abs() < 1e-12);
        assert!((s[100] - 0.3f64.hypot(0.2)).abs() < 1e-12);
        assert!((s[200] - 0.3f64.hypot(0.002 * 100.0 * 2f64.sqrt())).abs() < 1e-12);
    }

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

    /// A walk that keeps 6 m to the right of the centreline all the way (the
    /// centreline of a channel whose left wall is lit): the fit finds that distance,
    /// with its sign, and ends where the walk ends, instead of bending the walk's
    /// heading and scale to put it on the centreline.
    #[test]
    fn a_walk_beside_the_centreline_keeps_its_distance() {
        let centre_line = line();
        let centre = Centreline::new(&centre_line, 0.5);
        let n = centre_line.len();
        let walk: Vec<[f64; 2]> = (0..1000usize)
            .map(|i| {
                let (a, b) = (centre_line[i.saturating_sub(1)], centre_line[(i + 1).min(n - 1)]);
                let l = (b[0] - a[0]).hypot(b[1] - a[1]);
                let right = [(b[1] - a[1]) / l, -(b[0] - a[0]) / l];
                [centre_line[i][0] + 6.0 * right[0], centre_line[i][1] + 6.0 * right[1]]
            })
            .collect();
        let sim = Warp::similarity(0.9, 40f64.to_radians(), 0.0);
        let slam: Vec<[f64; 2]> =
            walk.iter().map(|p| crate::geom::rotate(-sim.yaw(), [p[0] / 0.9, p[1] / 0.9])).collect();
        let s = super::super::path::arc_length(&slam.iter().map(|p| [p[0], p[1], 0.0]).collect::<Vec<_>>());
        let frac: Vec<f64> = s.iter().map(|v| v / s.last().unwrap()).collect();
        let fit = fit(&slam, &frac, |_| walk[0], &centre, &[], 0.0, 20.0, true);
        assert!((fit.offset_m + 6.0).abs() < 0.3, "offset {}", fit.offset_m);
        assert!((fit.warp.mean_scale() / 0.9 - 1.0).abs() < 0.003, "f_h {}", fit.warp.mean_scale());
        let placed = place(&slam, &frac, &fit.warp, walk[0]);
        let (end, want) = (placed[placed.len() - 1], walk[walk.len() - 1]);
        let miss = (end[0] - want[0]).hypot(end[1] - want[1]);
        assert!(miss < 1.0, "ends {miss:.2} m off");
        assert!(fit.residual_m < 0.3, "{}", fit.residual_m);
        // with the end point given, too: held on the centreline, the walk would be
        // bowed onto it between its ends (gullygen `nobaro`: 8 m rms)
        let last = slam.len() - 1;
        let end = [Tie { xy: walk[last], index: last, offset: [0.0; 2], sigma_m: 0.1 }];
        let held = super::fit(&slam, &frac, |_| walk[0], &centre, &end, 0.0, 20.0, true);
        assert!((held.offset_m + 6.0).abs() < 0.3, "offset with the end given {}", held.offset_m);
        let placed = place(&slam, &frac, &held.warp, walk[0]);
        let worst = placed.iter().zip(&walk).map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1])).fold(0.0, f64::max);
        assert!(worst < 1.0, "with the end given the walk lies {worst:.2} m off");
    }

    #[test]
    fn recovers_scale_and_any_yaw_without_a_hint() {
        let truth = line();
        let centre = Centreline::new(&truth, 0.5);
        for yaw_deg in [-170.0f64, -120.0, 0.0, 63.0, 150.0] {
            let sim = Warp::similarity(0.856, yaw_deg.to_radians(), 0.0);
            // SLAM path: the first 1000 m, inverse-transformed
            let slam: Vec<[f64; 2]> =
                truth[..1000].iter().map(|p| crate::geom::rotate(-sim.yaw(), [p[0] / 0.856, p[1] / 0.856])).collect();
            let s = super::super::path::arc_length(&slam.iter().map(|p| [p[0], p[1], 0.0]).collect::<Vec<_>>());
            let frac: Vec<f64> = s.iter().map(|v| v / s.last().unwrap()).collect();
            let fit = fit(&slam, &frac, |_| [0.0, 0.0], &centre, &[], 0.0, 10.0, true);
            assert!(
                (fit.warp.mean_scale() / 0.856 - 1.0).abs() < 0.005,
                "yaw {yaw_deg}: f_h {}",
                fit.warp.mean_scale()
            );
            let dyaw = ((fit.warp.yaw() - sim.yaw() + PI).rem_euclid(2.0 * PI) - PI).to_degrees();
            assert!(dyaw.abs() < 0.5, "yaw {yaw_deg}: off by {dyaw}");
            assert!(fit.residual_m < 0.3, "{}", fit.residual_m);
        }
    }
}
