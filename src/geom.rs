//! Small geometry and statistics shared by the stages: the PCA plane and the
//! height plane of a set of points, the median, a 2-D rotation.

use nalgebra::{Matrix3, Rotation2, Vector2, Vector3};

/// A plane fitted by PCA (total least squares): through `centre`, unit `normal`
/// (z ≥ 0 by convention), and the RMS orthogonal distance of the points to it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub centre: [f64; 3],
    pub normal: [f64; 3],
    pub rms: f64,
    /// The scatter matrix's eigenvalues, smallest first.
    pub eigenvalues: [f64; 3],
}

impl Plane {
    /// `(λ2 − λ3) / λ1` (λ1 the largest): near 1 for points on a plane, near 0 for
    /// a line or a ball (Lague et al. 2013 take the normal at the scale where the
    /// cloud is flattest; py4dgeo measures flatness so).
    pub fn planarity(&self) -> f64 {
        let [l3, l2, l1] = self.eigenvalues;
        if l1 > 0.0 { (l2 - l3) / l1 } else { 0.0 }
    }
}

/// The PCA plane of the points; `None` for fewer than 3.
pub fn pca_plane(pts: impl Iterator<Item = [f64; 3]> + Clone) -> Option<Plane> {
    let (mut m, mut n) = ([0.0; 3], 0.0);
    for p in pts.clone() {
        for a in 0..3 {
            m[a] += p[a];
        }
        n += 1.0;
    }
    if n < 3.0 {
        return None;
    }
    let m = m.map(|v| v / n);
    let mut c = Matrix3::zeros();
    for p in pts {
        let d = Vector3::new(p[0] - m[0], p[1] - m[1], p[2] - m[2]);
        c += d * d.transpose();
    }
    let e = c.symmetric_eigen();
    let i = (0..3).min_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b])).unwrap();
    let v = e.eigenvectors.column(i);
    let s = if v[2] < 0.0 { -1.0 } else { 1.0 };
    let mut ev = [e.eigenvalues[0], e.eigenvalues[1], e.eigenvalues[2]];
    ev.sort_by(f64::total_cmp);
    Some(Plane {
        centre: m,
        normal: [s * v[0], s * v[1], s * v[2]],
        rms: (e.eigenvalues[i].max(0.0) / n).sqrt(),
        eigenvalues: ev,
    })
}

/// The least-squares height plane `z = a + b x + c y` of the points (vertical
/// residuals) and its RMS vertical residual: a floor's height where [`pca_plane`]
/// gives a surface's orientation. The DEM's floor under an overhang is this one:
/// fitted by the PCA plane instead, the undercut bank of `synth` seed 3 grew a false
/// body of 141 m³ where this plane leaves one of 100 m³.
pub fn height_plane(pts: &[[f64; 3]]) -> ([f64; 3], f64) {
    let n = pts.len() as f64;
    let (mut sx, mut sy, mut sz, mut sxx, mut syy, mut sxy, mut sxz, mut syz) =
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for p in pts {
        sx += p[0];
        sy += p[1];
        sz += p[2];
        sxx += p[0] * p[0];
        syy += p[1] * p[1];
        sxy += p[0] * p[1];
        sxz += p[0] * p[2];
        syz += p[1] * p[2];
    }
    let m = Matrix3::new(n, sx, sy, sx, sxx, sxy, sy, sxy, syy);
    let c = m.lu().solve(&Vector3::new(sz, sxz, syz)).unwrap_or_else(|| Vector3::new(sz / n, 0.0, 0.0));
    let c = [c[0], c[1], c[2]];
    let rms = (pts.iter().map(|p| (p[2] - c[0] - c[1] * p[0] - c[2] * p[1]).powi(2)).sum::<f64>() / n).sqrt();
    (c, rms)
}

/// The median (upper of the two middle values) of `v`; NaN when empty.
pub fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f64::total_cmp).1
}

/// `v` turned anticlockwise by `angle` (radians).
pub fn rotate(angle: f64, v: [f64; 2]) -> [f64; 2] {
    let r = Rotation2::new(angle) * Vector2::new(v[0], v[1]);
    [r.x, r.y]
}

/// `v` turned clockwise by `angle` (radians): [`rotate`] undone.
pub fn rotate_back(angle: f64, v: [f64; 2]) -> [f64; 2] {
    let r = Rotation2::new(angle).inverse() * Vector2::new(v[0], v[1]);
    [r.x, r.y]
}

/// Where (x, y) lies along a polyline, given `k`, the vertex nearest to it: the
/// segment `(k0, k0 + 1)` it projects onto (the one after `k`, or else the one
/// before) and the fraction along it, within [0, 1] (`(k, 0)` on a single vertex).
pub fn along_polyline(line: &[[f64; 3]], k: usize, p: [f64; 2]) -> (usize, f64) {
    let on = |a: usize| {
        let (t0, t1) = (line[a], line[a + 1]);
        let (dx, dy) = (t1[0] - t0[0], t1[1] - t0[1]);
        ((p[0] - t0[0]) * dx + (p[1] - t0[1]) * dy) / (dx * dx + dy * dy).max(1e-12)
    };
    let next = if k + 1 < line.len() { on(k) } else { -1.0 };
    if next >= 0.0 {
        (k, next.min(1.0))
    } else if k > 0 {
        (k - 1, on(k - 1).clamp(0.0, 1.0))
    } else {
        (k, 0.0)
    }
}

/// Reads a number that is `null` in JSON (serde_json writes NaN so) as NaN.
pub fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::NAN))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tilted_plane_is_recovered() {
        let pts: Vec<[f64; 3]> =
            (0..100).map(|i| [(i % 10) as f64, (i / 10) as f64, 2.0 + 0.5 * (i % 10) as f64]).collect();
        let p = pca_plane(pts.iter().copied()).unwrap();
        let want = [-0.5 / 1.25f64.sqrt(), 0.0, 1.0 / 1.25f64.sqrt()];
        assert!((0..3).all(|a| (p.normal[a] - want[a]).abs() < 1e-9) && p.rms < 1e-9, "{p:?}");
    }
}
