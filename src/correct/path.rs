//! The trajectory's low-pass and densification (paper Eq. 4–5).
//!
//! The low-pass is a Gaussian kernel in horizontal arc length, fitted locally
//! linearly (a local-linear kernel smoother), so the ends are not pulled inwards
//! as a plain moving average or a periodic FFT filter would pull them. Its
//! amplitude response is `exp(−2π²σ²/λ²)`; `σ = 0.1874 λc` puts the half-amplitude
//! point at the cut-off wavelength `λc`: a walker's sway (1–2 m) is gone, the
//! gully's bends (tens to hundreds of metres) stay. The smoothed keyframes are
//! then densified by linear interpolation to a fixed spacing (the unit length).

/// Horizontal arc length at each vertex.
pub fn arc_length(xyz: &[[f64; 3]]) -> Vec<f64> {
    let mut s = vec![0.0; xyz.len()];
    for i in 1..xyz.len() {
        s[i] = s[i - 1] + (xyz[i][0] - xyz[i - 1][0]).hypot(xyz[i][1] - xyz[i - 1][1]);
    }
    s
}

/// Local-linear Gaussian smoothing of keyframes in arc length (cut-off `wavelength_m`).
pub fn lowpass(xyz: &[[f64; 3]], wavelength_m: f64) -> Vec<[f64; 3]> {
    let s = arc_length(xyz);
    let sigma = 0.1874 * wavelength_m;
    let reach = 3.0 * sigma;
    let n = xyz.len();
    let mut out = Vec::with_capacity(n);
    let mut lo = 0;
    for k in 0..n {
        while s[k] - s[lo] > reach {
            lo += 1;
        }
        let (mut sw, mut sx, mut sxx) = (0.0, 0.0, 0.0);
        let mut sy = [0.0; 3];
        let mut sxy = [0.0; 3];
        let mut i = lo;
        while i < n && s[i] - s[k] <= reach {
            let d = s[i] - s[k];
            let w = (-0.5 * (d / sigma).powi(2)).exp();
            sw += w;
            sx += w * d;
            sxx += w * d * d;
            for a in 0..3 {
                sy[a] += w * xyz[i][a];
                sxy[a] += w * d * xyz[i][a];
            }
            i += 1;
        }
        let det = sw * sxx - sx * sx;
        let mut p = [0.0; 3];
        for a in 0..3 {
            // value of the weighted line at d = 0
            p[a] = if det.abs() > 1e-12 * sw * sw.max(1.0) { (sxx * sy[a] - sx * sxy[a]) / det } else { sy[a] / sw };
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
    fn densify_spacing_and_fractions() {
        let d = densify(&[[0.0, 0.0, 0.0], [2.0, 0.0, 1.0], [2.0, 3.0, 1.0]], Some(&[0.0, 10.0, 20.0]), 0.5);
        assert_eq!(d.xyz.len(), 4 + 6 + 1);
        assert_eq!(d.keyframe_at, vec![0, 4, 10]);
        assert!((d.time.as_ref().unwrap()[2] - 5.0).abs() < 1e-12);
        assert!((d.frac[4] - 0.4).abs() < 1e-12 && d.frac[10] == 1.0);
    }
}
