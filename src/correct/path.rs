//! The trajectory's low-pass and densification (paper Eq. 4–5).
//!
//! The low-pass is a Gaussian kernel in horizontal arc length, fitted locally by a
//! parabola (a local-quadratic kernel smoother), so neither the ends nor the bends
//! are pulled inwards as a plain moving average or a periodic FFT filter would pull
//! them. Its amplitude response is `(1 + x)·e^(−x)`, `x = 2π²σ²/λ²` (the Gaussian's
//! `e^(−x)` for a local line); `σ = 0.2916 λc` puts the half-amplitude point at the
//! cut-off wavelength `λc`: a walker's sway (1–2 m) is gone, the gully's bends (tens
//! to hundreds of metres) stay. The smoothed keyframes are then densified by linear
//! interpolation to a fixed spacing (the unit length).

/// Horizontal arc length at each vertex.
pub fn arc_length(xyz: &[[f64; 3]]) -> Vec<f64> {
    let mut s = vec![0.0; xyz.len()];
    for i in 1..xyz.len() {
        s[i] = s[i - 1] + (xyz[i][0] - xyz[i - 1][0]).hypot(xyz[i][1] - xyz[i - 1][1]);
    }
    s
}

/// Local-quadratic Gaussian smoothing of keyframes in arc length (cut-off `wavelength_m`).
///
/// A local-linear (or plain kernel) smoother cuts every bend by about `σ²κ/2`: at
/// the default cut-off (`σ` = 3.75 m for a line), 0.25 m on a walking line that
/// bends at a radius of 28 m. The units hang from this line, and the correction
/// scales the line by `f_h` but moves each point rigidly with its unit, so a line
/// cut by `e` leaves the map off by `(f_h − 1)·e` across the channel, towards the
/// inside of the bend: on `synth` 1, one epoch's walls 1.5 cm wider than the
/// other's, which the registration traded for a 2.5 cm vertical offset of the bed.
/// A local quadratic has no bias on a constant curvature; the sway, at wavelengths
/// of 1–2 m, is still far outside its pass band.
pub fn lowpass(xyz: &[[f64; 3]], wavelength_m: f64) -> Vec<[f64; 3]> {
    let s = arc_length(xyz);
    let sigma = 0.2916 * wavelength_m;
    let reach = 3.0 * sigma;
    let n = xyz.len();
    let mut out = Vec::with_capacity(n);
    let mut lo = 0;
    for k in 0..n {
        while s[k] - s[lo] > reach {
            lo += 1;
        }
        // weighted moments Σw dᵖ (p = 0..4) and Σw dᵖ y (p = 0..2), d in units of σ
        let mut m = [0.0f64; 5];
        let mut my = [[0.0f64; 3]; 3];
        let mut i = lo;
        while i < n && s[i] - s[k] <= reach {
            let d = (s[i] - s[k]) / sigma;
            let w = (-0.5 * d * d).exp();
            let mut dp = w;
            for (p, mp) in m.iter_mut().enumerate() {
                *mp += dp;
                if p < 3 {
                    for a in 0..3 {
                        my[p][a] += dp * xyz[i][a];
                    }
                }
                dp *= d;
            }
            i += 1;
        }
        let normal = nalgebra::Matrix3::new(m[0], m[1], m[2], m[1], m[2], m[3], m[2], m[3], m[4]);
        let mut p = [0.0; 3];
        // the fitted parabola's value at d = 0; a local line (then the mean) where
        // too few keyframes are near to fix a parabola (the walk's very ends)
        let quad = (normal.determinant().abs() > 1e-9 * m[0].powi(3)).then(|| normal.try_inverse()).flatten();
        let det = m[0] * m[2] - m[1] * m[1];
        for a in 0..3 {
            p[a] = match quad {
                Some(inv) => inv[(0, 0)] * my[0][a] + inv[(0, 1)] * my[1][a] + inv[(0, 2)] * my[2][a],
                None if det.abs() > 1e-12 * m[0] * m[0].max(1.0) => (m[2] * my[0][a] - m[1] * my[1][a]) / det,
                None => my[0][a] / m[0],
            };
        }
        out.push(p);
    }
    out
}

/// The smoothed, densified trajectory: the division index of the correction units.
#[derive(Debug, Clone)]
pub struct DensePath {
    pub xyz: Vec<[f64; 3]>,
    /// Interpolated times, where the keyframes have them.
    pub time: Option<Vec<f64>>,
    /// Dense index of each smoothed keyframe.
    pub keyframe_at: Vec<usize>,
    /// Cumulative horizontal path fraction (0 at the start, 1 at the end).
    pub frac: Vec<f64>,
}

/// Densifies `smoothed` keyframes by linear interpolation every `spacing_m` (horizontal).
pub fn densify(smoothed: &[[f64; 3]], time: Option<&[f64]>, spacing_m: f64) -> DensePath {
    let mut xyz = Vec::new();
    let mut t = time.map(|_| Vec::new());
    let mut keyframe_at = Vec::with_capacity(smoothed.len());
    for k in 0..smoothed.len() {
        keyframe_at.push(xyz.len());
        if k + 1 == smoothed.len() {
            xyz.push(smoothed[k]);
            if let (Some(t), Some(src)) = (t.as_mut(), time) {
                t.push(src[k]);
            }
            break;
        }
        let (a, b) = (smoothed[k], smoothed[k + 1]);
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let steps = ((len / spacing_m).ceil() as usize).max(1);
        for i in 0..steps {
            let f = i as f64 / steps as f64;
            xyz.push([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2])]);
            if let (Some(t), Some(src)) = (t.as_mut(), time) {
                t.push(src[k] + f * (src[k + 1] - src[k]));
            }
        }
    }
    let s = arc_length(&xyz);
    let total = s.last().copied().unwrap_or(0.0).max(1e-12);
    DensePath { frac: s.iter().map(|v| v / total).collect(), xyz, time: t, keyframe_at }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lowpass_removes_sway_keeps_bends_and_ends() {
        // a bend of 200 m wavelength plus 1.7 m sway
        let xyz: Vec<[f64; 3]> = (0..600)
            .map(|i| {
                let x = i as f64;
                [
                    x,
                    20.0 * (2.0 * std::f64::consts::PI * x / 200.0).sin()
                        + 0.3 * (2.0 * std::f64::consts::PI * x / 1.7).sin(),
                    0.1 * x,
                ]
            })
            .collect();
        let sm = lowpass(&xyz, 20.0);
        for (i, p) in sm.iter().enumerate() {
            let bend = 20.0 * (2.0 * std::f64::consts::PI * i as f64 / 200.0).sin();
            assert!((p[1] - bend).abs() < 0.35, "at {i}: {} vs {bend}", p[1]);
            assert!((p[2] - 0.1 * i as f64).abs() < 0.05, "a straight ramp passes unchanged");
        }
        assert!((sm[0][0]).abs() < 0.3 && (sm[599][0] - 599.0).abs() < 0.3, "ends stay put");
    }

    #[test]
    fn lowpass_keeps_a_tight_bend() {
        // a walk round an arc of radius 28 m with 0.18 m of sway at 1.7 m, one
        // keyframe a metre: a local line cuts it by σ²/2R = 0.25 m at the default
        // cut-off, which the map inherits times (f_h − 1); the parabola must not
        let r = 28.0;
        let xyz: Vec<[f64; 3]> = (0..120)
            .map(|i| {
                let s = i as f64;
                let rr = r + 0.18 * (2.0 * std::f64::consts::PI * s / 1.7).sin();
                [rr * (s / r).cos(), rr * (s / r).sin(), 0.0]
            })
            .collect();
        let sm = lowpass(&xyz, 20.0);
        for (i, p) in sm.iter().enumerate().skip(20).take(80) {
            let off = p[0].hypot(p[1]) - r;
            assert!(off.abs() < 0.03, "at {i}: {off:+.3} m off the arc");
        }
    }

    #[test]
    fn densify_spacing_and_fractions() {
        let d = densify(&[[0.0, 0.0, 0.0], [2.0, 0.0, 1.0], [2.0, 3.0, 1.0]], Some(&[0.0, 10.0, 20.0]), 0.5);
        assert_eq!(d.xyz.len(), 4 + 6 + 1);
        assert_eq!(d.keyframe_at, vec![0, 4, 10]);
        assert!((d.time.as_ref().unwrap()[2] - 5.0).abs() < 1e-12);
        assert!((d.frac[4] - 0.4).abs() < 1e-12 && d.frac[10] == 1.0);
    }
}
