//! WEVG: the weighted elastic voxel grid (paper section 3.2.3, Eq. 12–14).
//!
//! For each point `g_k`: its density `ρ_k = 3 / (4π r̄_k³)` from the mean distance
//! `r̄_k` to its `k` nearest neighbours (Eq. 12); its elastic voxel, itself and its
//! `2N` nearest neighbours; and the output point, the ρ-weighted centroid of the
//! voxel (Eq. 13). One output point per input point, in the same order, with
//! every attribute carried (Eq. 14).
//!
//! One k-NN query per point serves both the density and the voxel; [`knn`] makes
//! them in Morton order, each bounded by the one before, and the output is the same
//! whatever the thread count. Works in 3-D (maps) and 2-D (cross sections).

use crate::cloud::PointCloud;
use crate::knn;
use rayon::prelude::*;

/// WEVG parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WevgParams {
    /// Neighbours for the density (Eq. 12).
    pub density_k: usize,
    /// `N`: the voxel is the point and its `2N` nearest neighbours (Eq. 13).
    pub half_voxel: usize,
}

impl From<&crate::params::Params> for WevgParams {
    fn from(p: &crate::params::Params) -> Self {
        WevgParams { density_k: p.wevg_density_k, half_voxel: p.wevg_half_voxel }
    }
}

/// Smoothing runs of this many points or more count their work for a progress bar.
const COUNTED_POINTS: usize = 100_000;

/// WEVG of points in `D` dimensions: the smoothed positions, same order.
pub fn wevg_points<const D: usize>(pts: &[[f64; D]], p: &WevgParams) -> Vec<[f64; D]> {
    let n = pts.len();
    let voxel = 2 * p.half_voxel + 1;
    let want = voxel.max(p.density_k + 1);
    if n <= want {
        return pts.to_vec();
    }
    let order = knn::morton_order(pts);
    let sorted: Vec<[f64; D]> = order.iter().map(|&i| pts[i]).collect();
    let rel = knn::relative(&sorted, &sorted[0]);
    let tree = knn::tree(&rel);
    // pass 1: neighbours (in sorted indices, one flat block) and density
    let mut neigh = vec![0u32; n * voxel];
    let mut rho = vec![0f64; n];
    // a map is counted; the small 2-D smoothing of each cross section is not
    let counted = n >= COUNTED_POINTS;
    if counted {
        crate::progress::begin(2 * n);
    }
    let blocks = neigh.par_chunks_mut(voxel * knn::BLOCK).zip(rho.par_chunks_mut(knn::BLOCK));
    blocks.zip(rel.par_chunks(knn::BLOCK)).enumerate().for_each(|(b, ((nbs, rs), qs))| {
        let mut chain = knn::Chain::new(&tree, want, f32::INFINITY);
        for (j, ((nb, r), q)) in nbs.chunks_mut(voxel).zip(rs.iter_mut()).zip(qs).enumerate() {
            crate::progress::tick(b * knn::BLOCK + j);
            let nn = chain.nearest(q);
            let rbar = nn.iter().skip(1).take(p.density_k).map(|r| (r.distance as f64).sqrt()).sum::<f64>()
                / p.density_k as f64;
            *r = 3.0 / (4.0 * std::f64::consts::PI * rbar.max(1e-6).powi(3));
            for (slot, hit) in nb.iter_mut().zip(&nn) {
                *slot = hit.item;
            }
        }
    });
    drop((tree, rel));
    // pass 2: density-weighted centroid of each elastic voxel, relative to the point
    let smoothed: Vec<[f64; D]> = (0..n)
        .into_par_iter()
        .map(|i| {
            crate::progress::tick(i);
            let base = sorted[i];
            let mut acc = [0.0; D];
            let mut w = 0.0;
            for &j in &neigh[i * voxel..(i + 1) * voxel] {
                let j = j as usize;
                let r = rho[j];
                for a in 0..D {
                    acc[a] += r * (sorted[j][a] - base[a]);
                }
                w += r;
            }
            let mut out = base;
            for a in 0..D {
                out[a] += acc[a] / w;
            }
            out
        })
        .collect();
    if counted {
        crate::progress::end();
    }
    drop((neigh, rho));
    let mut out = vec![[0.0; D]; n];
    for (s, &i) in order.iter().enumerate() {
        out[i] = smoothed[s];
    }
    out
}

/// WEVG of a point cloud: same points, same attributes, smoothed coordinates.
pub fn wevg(cloud: &PointCloud, p: &WevgParams) -> PointCloud {
    // smoothed first, so that the copy of the attributes is not made at WEVG's peak
    let xyz = wevg_points(&cloud.xyz, p);
    // every column but the coordinates, which are replaced
    let PointCloud { rgb, intensity, time, keyframe, unit, scalars, .. } = cloud;
    PointCloud {
        xyz,
        rgb: rgb.clone(),
        intensity: intensity.clone(),
        time: time.clone(),
        keyframe: keyframe.clone(),
        unit: unit.clone(),
        scalars: scalars.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn a_noisy_plane_becomes_flatter_and_keeps_its_points() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let pts: Vec<[f64; 3]> = (0..20_000)
            .map(|_| {
                [rng.random_range(0.0..20.0), rng.random_range(0.0..20.0), 0.05 * (rng.random::<f64>() - 0.5) * 3.4]
            })
            .collect();
        let out = wevg_points(&pts, &WevgParams { density_k: 8, half_voxel: 8 });
        assert_eq!(out.len(), pts.len());
        let rms = |v: &[[f64; 3]]| (v.iter().map(|p| p[2] * p[2]).sum::<f64>() / v.len() as f64).sqrt();
        assert!(rms(&out) < 0.5 * rms(&pts), "{} vs {}", rms(&out), rms(&pts));
        // points stay near where they were
        let moved = pts
            .iter()
            .zip(&out)
            .map(|(a, b)| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt())
            .fold(0.0, f64::max);
        assert!(moved < 1.0, "{moved}");
    }

    #[test]
    fn matches_a_naive_implementation() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let pts: Vec<[f64; 2]> = (0..400).map(|_| [rng.random_range(0.0..5.0), rng.random_range(0.0..5.0)]).collect();
        let p = WevgParams { density_k: 4, half_voxel: 3 };
        let fast = wevg_points(&pts, &p);
        let knn = |q: &[f64; 2]| {
            let mut d: Vec<(f64, usize)> =
                pts.iter().enumerate().map(|(i, r)| ((q[0] - r[0]).powi(2) + (q[1] - r[1]).powi(2), i)).collect();
            d.sort_by(|a, b| a.0.total_cmp(&b.0));
            d
        };
        let rho: Vec<f64> = pts
            .iter()
            .map(|q| {
                let d = knn(q);
                let rbar = d[1..=4].iter().map(|v| v.0.sqrt()).sum::<f64>() / 4.0;
                3.0 / (4.0 * std::f64::consts::PI * rbar.powi(3))
            })
            .collect();
        for (i, q) in pts.iter().enumerate() {
            let d = knn(q);
            let (mut c, mut w) = ([0.0; 2], 0.0);
            for &(_, j) in &d[..7] {
                c[0] += rho[j] * pts[j][0];
                c[1] += rho[j] * pts[j][1];
                w += rho[j];
            }
            // the search runs in f32, so densities agree to ~1e-7 relative
            assert!(
                (fast[i][0] - c[0] / w).abs() < 1e-6 && (fast[i][1] - c[1] / w).abs() < 1e-6,
                "point {i}: {:?} vs {:?}",
                fast[i],
                [c[0] / w, c[1] / w]
            );
        }
    }

    #[test]
    fn the_result_does_not_depend_on_the_thread_count() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let pts: Vec<[f64; 3]> = (0..5000).map(|_| [rng.random(), rng.random(), rng.random()]).collect();
        let p = WevgParams { density_k: 8, half_voxel: 8 };
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(|| wevg_points(&pts, &p));
        let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap().install(|| wevg_points(&pts, &p));
        assert!(one == two);
    }
}
