//! 3-D change on walls: M3C2 (Lague, Brodu & Leroux 2013) on core points, where
//! overhangs defeat a DEM (a bank cut back under its roof).
//!
//! Core points are the reference epoch's points thinned to one per `core_spacing_m`
//! cube. At each core point the normal is the PCA normal of the reference points
//! within `normal_radius_m`, turned to face the open channel (towards the nearest
//! point of the reference trajectory), so a negative distance is retreat (erosion)
//! and a positive one growth. Each epoch's points in the cylinder of radius
//! `cylinder_radius_m` and half length `max_distance_m` along the normal give a
//! mean position along it; the distance is their difference (to − from) and the
//! level of detection `1.96 (√(σ1²/n1 + σ2²/n2) + reg)`, `reg` the registration
//! error of the alignment.

use crate::change::align::pca_normal;
use crate::knn;
use kiddo::SquaredEuclidean;
use rayon::prelude::*;
use serde::Serialize;

/// M3C2 parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct M3c2Params {
    pub core_spacing_m: f64,
    pub normal_radius_m: f64,
    pub cylinder_radius_m: f64,
    pub max_distance_m: f64,
    /// Registration error (m).
    pub registration_m: f64,
}

/// The result at one core point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CoreChange {
    pub xyz: [f64; 3],
    pub normal: [f64; 3],
    /// to − from along the normal (m), NaN where either cylinder is empty.
    pub distance_m: f64,
    pub lod_m: f64,
    pub n_from: u32,
    pub n_to: u32,
    /// Each epoch's spread along the normal in its cylinder (m), NaN where empty.
    pub sigma_from: f64,
    pub sigma_to: f64,
    /// The normal's scale (m): the one where the reference was flattest.
    pub normal_radius_m: f64,
}

impl CoreChange {
    pub fn significant(&self) -> bool {
        self.distance_m.abs() > self.lod_m
    }
}

/// One point per `spacing` cube: the first in input order (deterministic).
pub fn core_points(pts: &[[f64; 3]], spacing: f64) -> Vec<[f64; 3]> {
    let mut keyed: Vec<((i64, i64, i64), usize)> = pts
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            (((p[0] / spacing).floor() as i64, (p[1] / spacing).floor() as i64, (p[2] / spacing).floor() as i64), i)
        })
        .collect();
    keyed.par_sort_unstable();
    keyed.dedup_by_key(|k| k.0);
    keyed.into_iter().map(|(_, i)| pts[i]).collect()
}

/// A point set relative to an origin in f32 for the searches (0.1 mm over a km).
struct Cloud {
    origin: [f64; 3],
    rel: Vec<[f32; 3]>,
    tree: knn::Tree<3>,
}

impl Cloud {
    fn new(pts: &[[f64; 3]], origin: [f64; 3]) -> Cloud {
        let rel = knn::relative(pts, &origin);
        let tree = knn::tree(&rel);
        Cloud { origin, rel, tree }
    }

    fn local(&self, p: [f64; 3]) -> [f32; 3] {
        std::array::from_fn(|a| (p[a] - self.origin[a]) as f32)
    }

    /// Points within `r` of `q` (relative coordinates, f64).
    fn ball(&self, q: [f64; 3], r: f64) -> Vec<[f64; 3]> {
        let lq = self.local(q);
        self.tree
            .query(&lq)
            .within::<SquaredEuclidean<f32>>((r * r) as f32)
            .unsorted()
            .execute()
            .iter()
            .map(|hit| {
                let p = self.rel[hit.item as usize];
                [p[0] as f64 - lq[0] as f64, p[1] as f64 - lq[1] as f64, p[2] as f64 - lq[2] as f64]
            })
            .collect()
    }

    /// Mean, σ and count of the points' positions along `n` inside the cylinder of
    /// `radius` and half length `half` about the core point `c`.
    ///
    /// The cylinder is searched as a row of balls along its axis, each taking the
    /// points of its own slab `[t − w/2, t + w/2)` of the axis, `w` the cylinder's
    /// diameter; a ball of radius `w/√2` holds its slab's part of the cylinder.
    /// One ball round the whole cylinder (radius 3.04 m for 0.5 × 3 m) visits about
    /// 25 times the points inside it.
    fn cylinder(&self, c: [f64; 3], n: [f64; 3], radius: f64, half: f64) -> (f64, f64, u32) {
        let w = 2.0 * radius;
        if !(w > 0.0 && half >= 0.0) {
            return moments(0.0, 0.0, 0);
        }
        let slabs = (half / w).ceil() as i64;
        let cq = self.local(c);
        let (mut s, mut s2, mut k) = (0.0, 0.0, 0u32);
        for j in -slabs..=slabs {
            let t = j as f64 * w;
            let centre = [c[0] + t * n[0], c[1] + t * n[1], c[2] + t * n[2]];
            let lq = self.local(centre);
            let hits = self
                .tree
                .query(&lq)
                .within::<SquaredEuclidean<f32>>((0.5 * w * w * (1.0 + 1e-4)) as f32)
                .unsorted()
                .execute();
            for hit in hits {
                let q = self.rel[hit.item as usize];
                let p = [q[0] as f64 - cq[0] as f64, q[1] as f64 - cq[1] as f64, q[2] as f64 - cq[2] as f64];
                let a = p[0] * n[0] + p[1] * n[1] + p[2] * n[2];
                if a < t - 0.5 * w || a >= t + 0.5 * w {
                    continue;
                }
                let r2 = p[0] * p[0] + p[1] * p[1] + p[2] * p[2] - a * a;
                if a.abs() <= half && r2 <= radius * radius {
                    s += a;
                    s2 += a * a;
                    k += 1;
                }
            }
        }
        moments(s, s2, k)
    }
}

/// Mean and σ from a sum, a sum of squares and a count.
fn moments(s: f64, s2: f64, k: u32) -> (f64, f64, u32) {
    if k == 0 {
        return (f64::NAN, f64::NAN, 0);
    }
    let m = s / k as f64;
    (m, (s2 / k as f64 - m * m).max(0.0).sqrt(), k)
}

/// M3C2 at `cores` between `from` and `to` (aligned); `facing` gives, for a core
/// point, a point on the open side (the trajectory) its normal is turned towards.
pub fn m3c2(
    from: &[[f64; 3]],
    to: &[[f64; 3]],
    cores: &[[f64; 3]],
    facing: &(dyn Fn([f64; 3]) -> [f64; 3] + Sync),
    p: &M3c2Params,
) -> Vec<CoreChange> {
    m3c2_multiscale(from, to, cores, facing, &[p.normal_radius_m], p)
}

/// [`m3c2`] with the normal taken at each core point on the scale of `normal_radii`
/// where the reference is flattest (highest [`crate::geom::Plane::planarity`];
/// `p.normal_radius_m` is not used).
pub fn m3c2_multiscale(
    from: &[[f64; 3]],
    to: &[[f64; 3]],
    cores: &[[f64; 3]],
    facing: &(dyn Fn([f64; 3]) -> [f64; 3] + Sync),
    normal_radii: &[f64],
    p: &M3c2Params,
) -> Vec<CoreChange> {
    let pair = Indexed::new(from, to, origin_of(cores));
    crate::progress::begin(cores.len());
    let out = pair.measure(cores, facing, normal_radii, p);
    crate::progress::end();
    out
}

/// The origin of the f32 search coordinates for `cores`: the first core point.
pub fn origin_of(cores: &[[f64; 3]]) -> [f64; 3] {
    cores.first().copied().unwrap_or([0.0; 3])
}

/// Both clouds indexed for M3C2's searches, in f32 coordinates relative to one
/// origin. A part of the clouds (a tile with its margin) indexed with the origin
/// of the whole gives each core point the neighbours it has in the whole; only
/// the order their sums run in may differ.
pub struct Indexed {
    a: Cloud,
    b: Cloud,
}

impl Indexed {
    pub fn new(from: &[[f64; 3]], to: &[[f64; 3]], origin: [f64; 3]) -> Indexed {
        Indexed { a: Cloud::new(from, origin), b: Cloud::new(to, origin) }
    }

    /// [`m3c2_multiscale`] at `cores`, counting them on the running progress stage.
    pub fn measure(
        &self,
        cores: &[[f64; 3]],
        facing: &(dyn Fn([f64; 3]) -> [f64; 3] + Sync),
        normal_radii: &[f64],
        p: &M3c2Params,
    ) -> Vec<CoreChange> {
        let (a, b) = (&self.a, &self.b);
        // in an order that keeps neighbouring core points together, so that each
        // thread's searches stay in one part of the trees (in the order given, core
        // points picked at random take twice as long); each core point's result is
        // its own, so the order changes none
        let order = spatial_order(cores, SPATIAL_CELL_M);
        let measured: Vec<CoreChange> = order
            .par_iter()
            .enumerate()
            .map(|(k, &i)| {
                let c = cores[i];
                crate::progress::tick(k);
                let (mut n, mut radius) = ([0.0, 0.0, 1.0], normal_radii.first().copied().unwrap_or(f64::NAN));
                if let [r] = normal_radii {
                    n = pca_normal(a.ball(c, *r).iter().copied());
                } else {
                    let mut flattest = f64::NEG_INFINITY;
                    for &r in normal_radii {
                        let near = a.ball(c, r);
                        if let Some(plane) = crate::geom::pca_plane(near.iter().copied())
                            && plane.planarity() > flattest
                        {
                            (flattest, n, radius) = (plane.planarity(), plane.normal, r);
                        }
                    }
                }
                let f = facing(c);
                let towards = [f[0] - c[0], f[1] - c[1], f[2] - c[2]];
                if n[0] * towards[0] + n[1] * towards[1] + n[2] * towards[2] < 0.0 {
                    n = n.map(|v| -v);
                }
                let (m1, s1, n1) = a.cylinder(c, n, p.cylinder_radius_m, p.max_distance_m);
                let (m2, s2, n2) = b.cylinder(c, n, p.cylinder_radius_m, p.max_distance_m);
                let lod = if n1 > 0 && n2 > 0 {
                    1.96 * ((s1 * s1 / n1 as f64 + s2 * s2 / n2 as f64).sqrt() + p.registration_m)
                } else {
                    f64::NAN
                };
                CoreChange {
                    xyz: c,
                    normal: n,
                    distance_m: m2 - m1,
                    lod_m: lod,
                    n_from: n1,
                    n_to: n2,
                    sigma_from: s1,
                    sigma_to: s2,
                    normal_radius_m: radius,
                }
            })
            .collect();
        crate::progress::add(cores.len() % crate::progress::BATCH);
        let mut out = measured.clone();
        for (r, &i) in measured.into_iter().zip(&order) {
            out[i] = r;
        }
        out
    }
}

/// The cell of [`spatial_order`] (m): about a cylinder's length.
const SPATIAL_CELL_M: f64 = 2.0;

/// The indices of `pts` along a Morton (Z-order) curve over XY cells of `cell`,
/// ties in index order.
fn spatial_order(pts: &[[f64; 3]], cell: f64) -> Vec<usize> {
    let lo = pts.iter().fold([f64::INFINITY; 2], |m, p| [m[0].min(p[0]), m[1].min(p[1])]);
    // every second bit of a 64-bit word from the 32 bits of v
    let spread = |v: u64| {
        let mut v = v & 0xffff_ffff;
        v = (v | (v << 16)) & 0x0000_ffff_0000_ffff;
        v = (v | (v << 8)) & 0x00ff_00ff_00ff_00ff;
        v = (v | (v << 4)) & 0x0f0f_0f0f_0f0f_0f0f;
        v = (v | (v << 2)) & 0x3333_3333_3333_3333;
        (v | (v << 1)) & 0x5555_5555_5555_5555
    };
    let mut keyed: Vec<(u64, usize)> = pts
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let cx = ((p[0] - lo[0]) / cell).clamp(0.0, u32::MAX as f64) as u64;
            let cy = ((p[1] - lo[1]) / cell).clamp(0.0, u32::MAX as f64) as u64;
            (spread(cx) | (spread(cy) << 1), i)
        })
        .collect();
    keyed.par_sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

/// For each of `xyz`, the M3C2 distance of its nearest core point within
/// `reach_m` and whether that distance is significant (1 or 0); NaN and 0 where
/// no core point is that near. `cores` must not be empty.
pub fn nearest_core(xyz: &[[f64; 3]], cores: &[CoreChange], reach_m: f64) -> (Vec<f64>, Vec<f64>) {
    let o = cores[0].xyz;
    let rel: Vec<[f32; 3]> = cores.iter().map(|k| std::array::from_fn(|a| (k.xyz[a] - o[a]) as f32)).collect();
    let tree: kiddo::ImmutableKdTree<f32, 3> = kiddo::ImmutableKdTree::new_from_slice(&rel).expect("points");
    let reach = reach_m as f32;
    xyz.par_iter()
        .map(|p| {
            let q: [f32; 3] = std::array::from_fn(|a| (p[a] - o[a]) as f32);
            // a bounded search: most of a long map lies beyond the compared reach, where
            // an unbounded nearest-neighbour search visits much of the tree
            let hits = tree.query(&q).within::<SquaredEuclidean<f32>>(reach * reach).unsorted().execute();
            let Some(nn) = hits.iter().min_by(|a, b| a.distance.total_cmp(&b.distance).then(a.item.cmp(&b.item)))
            else {
                return (f64::NAN, 0.0);
            };
            let k = &cores[nn.item as usize];
            (k.distance_m, if k.significant() { 1.0 } else { 0.0 })
        })
        .unzip()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_spatial_order_is_a_permutation_that_keeps_neighbours_together() {
        let pts: Vec<[f64; 3]> = (0..64).map(|i| [((i * 37) % 64) as f64 * 3.0, ((i * 11) % 8) as f64, 0.0]).collect();
        let order = spatial_order(&pts, 2.0);
        let mut seen = order.clone();
        seen.sort();
        assert_eq!(seen, (0..64).collect::<Vec<_>>());
        // consecutive points of the curve lie closer than consecutive points given
        let step = |ix: &[usize]| -> f64 {
            ix.windows(2).map(|w| (pts[w[0]][0] - pts[w[1]][0]).hypot(pts[w[0]][1] - pts[w[1]][1])).sum()
        };
        let given: Vec<usize> = (0..64).collect();
        assert!(step(&order) < 0.5 * step(&given), "{} {}", step(&order), step(&given));
    }

    #[test]
    fn a_wall_cut_back_reads_as_retreat() {
        // a vertical wall at x = 0 facing −x (the channel), cut back 0.8 m for z in 2..4
        let wall = |cut: bool| -> Vec<[f64; 3]> {
            let mut v = Vec::new();
            for i in 0..120 {
                for j in 0..120 {
                    let (y, z) = (i as f64 * 0.05, j as f64 * 0.05);
                    let x = if cut && (2.0..4.0).contains(&z) && (2.0..4.0).contains(&y) { 0.8 } else { 0.0 };
                    v.push([x + 0.005 * ((i * 7 + j * 3) % 5) as f64, y, z]);
                }
            }
            v
        };
        let (a, b) = (wall(false), wall(true));
        let cores = vec![[0.0, 3.0, 3.0], [0.0, 1.0, 1.0]];
        let p = M3c2Params {
            core_spacing_m: 0.5,
            normal_radius_m: 0.5,
            cylinder_radius_m: 0.3,
            max_distance_m: 2.0,
            registration_m: 0.0,
        };
        let r = m3c2(&a, &b, &cores, &|_| [-10.0, 3.0, 3.0], &p);
        assert!(r[0].normal[0] < -0.99, "faces the channel: {:?}", r[0]);
        assert!((r[0].distance_m + 0.8).abs() < 0.02 && r[0].significant(), "{:?}", r[0]);
        assert!(r[1].distance_m.abs() < 0.01 && !r[1].significant(), "{:?}", r[1]);
        // several scales: a 5-cm ball holds a line of points, the 0.5 m one the plane
        let m = m3c2_multiscale(&a, &b, &cores, &|_| [-10.0, 3.0, 3.0], &[0.04, 0.5], &p);
        assert!(m[0].normal_radius_m == 0.5 && m[0].normal[0] < -0.99, "{:?}", m[0]);
        assert!((m[0].distance_m + 0.8).abs() < 0.02);
    }
}
