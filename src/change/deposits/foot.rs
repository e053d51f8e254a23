//! The walls' feet below the fitted wall band.
//!
//! A wall line `|n| = toe + b·h` fitted 7–14 m above the bed says where the wall
//! stands up there; a real wall's foot is seldom on that line taken down to the bed.
//! A U-shaped foot flattens into the bed (inside the line), a V foot meets it, an
//! undercut's floor reaches behind it, and the bed's own edges rise towards the walls.
//! Read as a straight line, a U foot is a strip of "deposit" a metre or two thick
//! along the whole gully, and bodies grow into it.
//!
//! So the foot is measured: in every metre of chainage, on each side and at each of
//! [`LEVELS_M`] heights above the bed, the outermost place where the surface is lower
//! than that height (coming in from the wall; the second outermost cell, so one stray
//! cell does not move it), as an offset from the wall line. A deposit against the
//! wall moves that place inwards over its length, tens of metres, and abruptly at
//! its ends; the foot changes shape gradually (with the wall's height, angle and the
//! channel's width). The foot is therefore the *outer envelope* of the offsets along the
//! chainage: a Whittaker smoother refitted without the offsets well inside it (as
//! spectroscopy takes a baseline from under its peaks), stiff enough to bridge a
//! deposit's length and loose enough to pass a change of foot over [`PERIOD_M`].
//! Each epoch has its own feet where they changed: where a bank retreated between
//! the surveys, the reference's wall stands in front of the later one's, and is no
//! deposit (measured from the other epoch, a wall behind a deposit that moved is not
//! used). Where a metre's offsets show the same foot in both ([`unchanged`]), the
//! later epoch takes the reference's: one wall, one baseline, for what stayed.

use crate::geom::median;

/// Heights above the bed (m) at which the foot is followed, up to the wall band.
pub const LEVELS_M: [f64; 12] = [0.15, 0.3, 0.6, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 7.0];
/// Number of levels.
pub const LEVELS: usize = LEVELS_M.len();
/// The foot's outward offset from the wall line at each level (m).
pub type Profile = [f64; LEVELS];

/// Cells up to this far (m) outside the wall line count: an undercut's floor.
const REACH_M: f64 = 4.0;
/// A crossing is interpolated between cells at most this far apart (m).
const MAX_GAP_M: f64 = 1.5;
/// Offsets are held to this far (m) inside the wall line.
const MAX_INWARD_M: f64 = 12.0;
/// Offsets more than this (m) inside the envelope are a deposit's or a boulder's...
const TOL_M: f64 = 0.25;
/// Offsets more than this (m) outside it are an undercut's floor, reaching behind the
/// wall for a few tens of metres: the envelope would follow it and then, stiff, leave
/// the foot on both sides of it as "inside"; they count as little.
const OUTER_TOL_M: f64 = 1.0;
/// ...and count this much against 1 for the others.
const INNER_WEIGHT: f64 = 1e-3;
/// The envelope follows changes of the foot over this period (m) at half power, and
/// bridges what is shorter: the smoother's stiffness is `(PERIOD_M / 2π)⁴`.
const PERIOD_M: f64 = 70.0;
/// The metres this close (m) to an offset inside the envelope count as little: a
/// deposit's tapering ends, inside by less than the tolerance.
const TAPER_M: usize = 2;
/// Half-width (m) of the running median the envelope starts from: longer than a
/// deposit or an undercut reach.
const MEDIAN_HALF_M: usize = 50;

/// Per metre of chainage, one side's offsets of the surface from the wall line at
/// each level, NaN where not seen. `by_bin` holds each metre's cells `(n, z)`, the
/// bed is `z = bed + cross(n)`, the wall line `|n| = toe + slope·h`; `sign` picks the
/// side (+1 left, −1 right).
pub fn observed(
    by_bin: &[Vec<(f64, f64)>],
    bed: &[f64],
    cross: &super::Cross,
    toe: &[f64],
    slope: &[f64],
    sign: f64,
) -> Vec<Profile> {
    by_bin
        .iter()
        .enumerate()
        .map(|(i, cells)| {
            let mut out = [f64::NAN; LEVELS];
            let (t, b) = (toe[i], slope[i]);
            if !(bed[i].is_finite() && t.is_finite() && b.is_finite()) {
                return out;
            }
            // (|n|, height above the bed), outermost first
            let mut side: Vec<(f64, f64)> = cells
                .iter()
                .filter(|c| c.0 * sign > 0.0)
                .map(|&(n, z)| (n.abs(), z - bed[i] - cross.at(i, n)))
                .collect();
            side.sort_by(|p, q| q.0.total_cmp(&p.0));
            for (k, &h) in LEVELS_M.iter().enumerate() {
                let line = t + b * h;
                // the second cell below the level, coming in, and the nearest one
                // outside it at or above the level: the crossing between them
                let (mut above, mut below) = (None::<(f64, f64)>, 0);
                for &c in side.iter().filter(|c| c.0 <= line + REACH_M) {
                    if c.1 >= h {
                        above = Some(c);
                        continue;
                    }
                    below += 1;
                    if below < 2 {
                        continue;
                    }
                    let a = match above {
                        Some(u) if u.0 - c.0 <= MAX_GAP_M && u.1 > c.1 => c.0 + (h - c.1) * (u.0 - c.0) / (u.1 - c.1),
                        _ => c.0,
                    };
                    out[k] = (a - line).clamp(-MAX_INWARD_M, REACH_M);
                    break;
                }
            }
            out
        })
        .collect()
}

/// Whether two epochs' offsets of one metre (`observed`) show the same foot: seen
/// in both at half the levels or more, and within [`TOL_M`] of each other at each
/// level seen in both.
pub fn unchanged(a: &Profile, b: &Profile) -> bool {
    let both: Vec<f64> =
        a.iter().zip(b).filter(|(x, y)| x.is_finite() && y.is_finite()).map(|(x, y)| (x - y).abs()).collect();
    both.len() * 2 >= LEVELS && both.iter().all(|&d| d <= TOL_M)
}

/// The foot along the chainage from one epoch's offsets (`observed`): per level,
/// their outer envelope; 0 (the wall line) where none was seen. Second, the same
/// foot where it follows its own course along the inward departures that come or go
/// gradually ([`GRADUAL_M_PER_M`]): the foot a body there may be, for its baseline's
/// uncertainty.
pub fn envelope(offsets: &[Profile]) -> (Vec<Profile>, Vec<Profile>) {
    let mut out = vec![[0.0; LEVELS]; offsets.len()];
    let mut followed_out = out.clone();
    for k in 0..LEVELS {
        let level: Vec<f64> = offsets.iter().map(|p| p[k]).collect();
        let (z, tol) = upper_envelope(&level);
        let followed = following_gradual_departures(&level, &z, tol);
        for i in 0..level.len() {
            out[i][k] = z[i].clamp(-MAX_INWARD_M, REACH_M);
            followed_out[i][k] = followed[i].clamp(-MAX_INWARD_M, REACH_M);
        }
    }
    (out, followed_out)
}

/// A departure inside the envelope whose depth reaches half its most at least
/// `1 / GRADUAL_M_PER_M` metres of chainage per metre of that half from one of its
/// ends comes or goes as a wall's foot changes shape (a U foot widening over tens of
/// metres), not as a deposit ends (at its face, in a few metres). Gradual at both
/// ends it is likely the foot; at one, it may be either (a lobe tapering upstream).
const GRADUAL_M_PER_M: f64 = 0.1;

/// `z` where, along the runs of offsets more than `tol` inside it that depart
/// gradually at one end at least, the offsets themselves (a running median over
/// ± 2 m) stand instead.
fn following_gradual_departures(y: &[f64], z: &[f64], tol: f64) -> Vec<f64> {
    let n = y.len();
    let inside: Vec<bool> = (0..n).map(|i| y[i].is_finite() && y[i] <= z[i] - tol).collect();
    let local = super::running_median(y, 2);
    let mut out = z.to_vec();
    let mut i = 0;
    while i < n {
        if !inside[i] {
            i += 1;
            continue;
        }
        let a = i;
        while i < n && (inside[i] || !y[i].is_finite()) {
            i += 1;
        }
        let depth: Vec<f64> = (a..i).map(|k| z[k] - y[k]).collect();
        let half = 0.5 * depth.iter().copied().filter(|v| v.is_finite()).fold(0.0, f64::max);
        // metres from each end to where the depth first reaches that half
        let from_start = depth.iter().position(|v| *v >= half).unwrap_or(0) + 1;
        let from_end = depth.len() - depth.iter().rposition(|v| *v >= half).unwrap_or(depth.len() - 1);
        if half < GRADUAL_M_PER_M * from_start.max(from_end) as f64 {
            for k in a..i {
                if local[k].is_finite() {
                    out[k] = local[k];
                }
            }
        }
    }
    out
}

/// The outer envelope of `y` (NaN = missing), and the tolerance it took offsets
/// inside it by. It starts from a running median over
/// ± [`MEDIAN_HALF_M`], which no deposit or undercut shorter than that moves; the
/// offsets more than [`TOL_M`] (or 2.5 robust σ of their noise) inside it, or
/// [`OUTER_TOL_M`] outside, are left out and a Whittaker smoother fitted to the rest;
/// once more about that. Offsets near it count at full weight on both sides, so it
/// follows a foot that curves either way (a one-sided fit lies above a concave foot
/// like a tangent, and trimming without end ratchets outwards). Missing everywhere
/// (or nearly) gives 0.
fn upper_envelope(y: &[f64]) -> (Vec<f64>, f64) {
    let seen = y.iter().filter(|v| v.is_finite()).count();
    if seen < 3 {
        let m = y.iter().copied().filter(|v| v.is_finite()).fold(f64::NAN, f64::max);
        return (vec![if m.is_finite() { m } else { 0.0 }; y.len()], TOL_M);
    }
    let lambda = (PERIOD_M / std::f64::consts::TAU).powi(4);
    // the offsets' noise from their differences metre to metre, which a deposit
    // changes only at its ends
    let d = median(y.windows(2).map(|p| (p[1] - p[0]).abs()).filter(|v| v.is_finite()).collect());
    let tol = if d.is_finite() { TOL_M.max(2.5 * 1.4826 * d / std::f64::consts::SQRT_2) } else { TOL_M };
    let yy: Vec<f64> = y.iter().map(|v| if v.is_finite() { *v } else { 0.0 }).collect();
    let mut z = super::running_median(y, MEDIAN_HALF_M);
    super::fill_nearest(&mut z);
    for _ in 0..2 {
        let mut w: Vec<f64> = (0..y.len())
            .map(|i| match y[i].is_finite() {
                false => 0.0,
                true if y[i] < z[i] + OUTER_TOL_M.max(tol) => 1.0,
                true => INNER_WEIGHT,
            })
            .collect();
        // a deposit's metres and its tapering ends, which lie inside by less
        for i in (0..y.len()).filter(|&i| y[i] <= z[i] - tol) {
            let (lo, hi) = (i.saturating_sub(TAPER_M), (i + TAPER_M + 1).min(y.len()));
            w[lo..hi].iter_mut().for_each(|v| *v = v.min(INNER_WEIGHT));
        }
        z = whittaker(&yy, &w, lambda);
    }
    (z, tol)
}

/// The Whittaker smoother: `z` minimising `Σ wᵢ(yᵢ − zᵢ)² + λ Σ (Δ²z)ᵢ²`, the
/// pentadiagonal system `(W + λ DᵀD) z = W y` solved by banded Cholesky.
fn whittaker(y: &[f64], w: &[f64], lambda: f64) -> Vec<f64> {
    let n = y.len();
    if n < 3 {
        let sw: f64 = w.iter().sum();
        let m = if sw > 0.0 { y.iter().zip(w).map(|(a, b)| a * b).sum::<f64>() / sw } else { 0.0 };
        return vec![m; n];
    }
    // A's lower band: a[i][d] = A(i, i − d)
    let mut a = vec![[0.0f64; 3]; n];
    for r in 0..n - 2 {
        // row r of D is (1, −2, 1) at columns r, r+1, r+2
        let cols = [r, r + 1, r + 2];
        let v = [1.0, -2.0, 1.0];
        for p in 0..3 {
            for q in 0..=p {
                a[cols[p]][p - q] += lambda * v[p] * v[q];
            }
        }
    }
    for i in 0..n {
        a[i][0] += w[i];
    }
    // A = L Lᵀ, l[i][d] = L(i, i − d)
    let mut l = vec![[0.0f64; 3]; n];
    for i in 0..n {
        for d in (0..3).rev() {
            if d > i {
                continue;
            }
            let j = i - d;
            let mut sum = a[i][d];
            for k in i.saturating_sub(2)..j {
                sum -= l[i][i - k] * l[j][j - k];
            }
            l[i][d] = if d == 0 { sum.max(1e-12).sqrt() } else { sum / l[j][0] };
        }
    }
    let mut x: Vec<f64> = (0..n).map(|i| w[i] * y[i]).collect();
    for i in 0..n {
        for d in 1..3.min(i + 1) {
            x[i] -= l[i][d] * x[i - d];
        }
        x[i] /= l[i][0];
    }
    for i in (0..n).rev() {
        for d in 1..3 {
            if i + d < n {
                x[i] -= l[i + d][d] * x[i + d];
            }
        }
        x[i] /= l[i][0];
    }
    x
}

/// One side's wall in one metre: the heights of [`LEVELS_M`] (with 0 below them)
/// and their offsets `|n|`, outward and never turning back in.
pub fn polyline(toe: f64, slope: f64, foot: &Profile) -> [(f64, f64); LEVELS + 1] {
    let mut pts = [(0.0, 0.0); LEVELS + 1];
    for k in 0..LEVELS {
        pts[k + 1] = (LEVELS_M[k], toe + slope * LEVELS_M[k] + foot[k]);
    }
    // the foot below the lowest level: the lowest segment taken down to the bed
    let (h1, n1) = pts[1];
    let (h2, n2) = pts[2];
    pts[0] = (0.0, (n1 - h1 * (n2 - n1) / (h2 - h1)).clamp(0.0, n1.max(0.0)));
    for k in 1..=LEVELS {
        pts[k].1 = pts[k].1.max(pts[k - 1].1);
    }
    pts
}

/// The height above the bed of a wall `polyline` at offset `a` = |n|, and its
/// spread `dn/dh` there; `None` inside its foot (the bed's).
pub fn height_at(pts: &[(f64, f64); LEVELS + 1], slope: f64, a: f64) -> Option<(f64, f64)> {
    if a < pts[0].1 {
        return None;
    }
    for k in 0..LEVELS {
        let ((h0, n0), (h1, n1)) = (pts[k], pts[k + 1]);
        if a < n1 && n1 > n0 {
            let spread = (n1 - n0) / (h1 - h0);
            return Some((h0 + (a - n0) / spread, spread));
        }
    }
    let (h, n) = pts[LEVELS];
    Some((h + (a - n) / slope, slope))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn whittaker_passes_a_line_and_the_envelope_bridges_a_dip() {
        // a second-difference penalty leaves a straight line as it is
        let y: Vec<f64> = (0..200).map(|i| 0.5 + 0.01 * i as f64).collect();
        let z = whittaker(&y, &vec![1.0; 200], 1e5);
        assert!(y.iter().zip(&z).all(|(a, b)| (a - b).abs() < 1e-6));
        // a slow foot (period 400 m) with a 46-m deposit 5 m deep and scanner noise:
        // the envelope stays on the foot
        let foot = |i: usize| -1.5 + (i as f64 / 400.0 * std::f64::consts::TAU).sin();
        let y: Vec<f64> = (0..600)
            .map(|i| {
                let noise = 0.05 * ((i * 7919 % 13) as f64 / 6.0 - 1.0);
                foot(i) + noise - if (280..326).contains(&i) { 5.0 } else { 0.0 }
            })
            .collect();
        let (z, _) = upper_envelope(&y);
        let (at, worst) =
            (20..580).map(|i| (i, (z[i] - foot(i)).abs())).fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        assert!(worst < 0.2, "envelope off the foot by {worst:.2} m at {at}");
        let dip = (280..326).map(|i| foot(i) - z[i]).fold(0.0, f64::max);
        assert!(dip < 0.15, "the envelope sinks {dip:.2} m into the deposit");
    }

    #[test]
    fn a_foot_that_widens_gradually_is_followed_a_deposit_is_not() {
        // one level's offsets: a U foot widening to 3 m inside the wall line over 40 m
        // and narrowing over 40 m (200–280 m), and a deposit 46 m long and 3 m deep
        // whose ends fall in 2 m (400–445 m), with scanner noise
        let y: Vec<f64> = (0..600)
            .map(|i: usize| {
                let x = i as f64;
                let u = if (200.0..280.0).contains(&x) { -3.0 * (1.0 - ((x - 240.0) / 40.0).abs()) } else { 0.0 };
                let d =
                    if (400..446).contains(&i) { -3.0 * ((i - 400).min(445 - i) as f64 / 2.0).min(1.0) } else { 0.0 };
                u + d + 0.05 * ((i * 7919 % 13) as f64 / 6.0 - 1.0)
            })
            .collect();
        let offsets: Vec<Profile> = y.iter().map(|v| [*v; LEVELS]).collect();
        let (stiff, followed) = envelope(&offsets);
        let foot =
            |i: usize| if (200..280).contains(&i) { -3.0 * (1.0 - ((i as f64 - 240.0) / 40.0).abs()) } else { 0.0 };
        // the foot followed along its gradual departure, to within the noise
        let off = (205..275).map(|i| (followed[i][0] - foot(i)).abs()).fold(0.0, f64::max);
        assert!(off < 0.3, "the followed foot is {off:.2} m off the U");
        // the stiff envelope bridges the U as it would a deposit, more than a metre
        // outside it at its deepest
        assert!(stiff[240][0] - foot(240) > 1.0, "stiff envelope at the U's deepest: {:.2}", stiff[240][0]);
        // the deposit, abrupt at its ends, is bridged by both
        for e in [&stiff, &followed] {
            let dip = (402..444).map(|i| -e[i][0]).fold(0.0, f64::max);
            assert!(dip < 0.2, "an envelope sinks {dip:.2} m into the deposit");
        }
    }

    #[test]
    fn a_polyline_is_inverted_and_stays_outward() {
        // a U foot: 2 m inside the line at the bed, closing to it by 7 m
        let foot: Profile = std::array::from_fn(|k| -2.0 * (1.0 - LEVELS_M[k] / 7.0));
        let pts = polyline(6.0, 0.4, &foot);
        assert!(pts.windows(2).all(|w| w[1].1 >= w[0].1));
        for h in [0.5f64, 1.2, 3.3, 6.5, 9.0] {
            let a = 6.0 + 0.4 * h - 2.0 * (1.0 - h / 7.0).max(0.0);
            let (got, _) = height_at(&pts, 0.4, a).unwrap();
            assert!((got - h).abs() < 1e-9, "{h}: {got}");
        }
        assert!(height_at(&pts, 0.4, 3.0).is_none());
    }

    #[test]
    fn a_foot_seen_alike_in_both_surveys_is_unchanged() {
        let a: Profile = [0.1, 0.0, -0.3, -0.5, -0.6, -0.4, -0.2, 0.0, 0.1, 0.2, 0.2, 0.1];
        let mut b = a.map(|v| v + 0.2);
        assert!(unchanged(&a, &b));
        // a deposit against the wall in one of them moves two levels in by a metre
        b[2] -= 1.0;
        b[3] -= 1.0;
        assert!(!unchanged(&a, &b));
        // seen at fewer than half the levels in one: not known to be the same
        let mut c = [f64::NAN; LEVELS];
        c[..5].copy_from_slice(&a[..5]);
        assert!(!unchanged(&a, &c));
        c[5] = a[5];
        assert!(unchanged(&a, &c));
    }
}
