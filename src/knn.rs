//! k nearest neighbours of every point of a map: the search both WEVG and the
//! colouring run millions of times.
//!
//! Three things make it fast, none of which changes a result:
//! - the tree holds `f32` coordinates relative to an origin (a kilometre-wide survey
//!   keeps 0.1 mm there), which halves it, in leaves of 16 points;
//! - queries run in Morton (Z-order), so neighbouring queries touch neighbouring
//!   memory;
//! - each query is bounded by the one before it: the `k` nearest of `q` lie within
//!   `d_k(p) + |q − p|` of `q`, where `d_k(p)` is the previous query's `k`-th
//!   distance (the triangle inequality), and on a map that bound prunes most of the
//!   search. Measured on a 5 M-point map, WEVG's queries took 30 % less time.
//!
//! Queries are chained in blocks of fixed size ([`BLOCK`]) that run in parallel, so
//! the results do not depend on the thread count.

use kiddo::{Eytzinger, KdTree, QueryResultItem, SquaredEuclidean, VecOfArenas};
use std::num::NonZero;

/// A k-d tree of `f32` points in leaves of 16 (measured faster than kiddo's default 32
/// for the 5–17 neighbours asked here).
pub type Tree<const D: usize> = KdTree<f32, u32, Eytzinger, VecOfArenas<f32, u32, D, 16>, D, 16>;

/// One neighbour found: `item` (its index in the tree's points), `distance` squared.
pub type Neighbour = QueryResultItem<(), u32, f32>;

/// Queries chained together; each block of this many runs on one thread.
pub const BLOCK: usize = 256;

/// `pts` relative to `origin`, in `f32`.
pub fn relative<const D: usize>(pts: &[[f64; D]], origin: &[f64; D]) -> Vec<[f32; D]> {
    pts.iter().map(|q| std::array::from_fn(|a| (q[a] - origin[a]) as f32)).collect()
}

/// The tree of points already made relative.
pub fn tree<const D: usize>(rel: &[[f32; D]]) -> Tree<D> {
    Tree::new_from_slice(rel).expect("finite points")
}

/// Morton order of points (63 / D bits an axis over their bounding box).
pub fn morton_order<const D: usize>(pts: &[[f64; D]]) -> Vec<usize> {
    use rayon::prelude::*;
    if pts.is_empty() {
        return Vec::new();
    }
    let mut lo = pts[0];
    let mut hi = pts[0];
    for p in pts {
        for k in 0..D {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let bits = 63 / D as u32;
    let scale: [f64; D] = std::array::from_fn(|k| ((1u64 << bits) - 1) as f64 / (hi[k] - lo[k]).max(1e-9));
    let code = |p: &[f64; D]| -> u64 {
        let q: [u64; D] = std::array::from_fn(|k| ((p[k] - lo[k]) * scale[k]) as u64);
        let mut c = 0u64;
        for b in (0..bits).rev() {
            for v in &q {
                c = (c << 1) | ((v >> b) & 1);
            }
        }
        c
    };
    let mut keyed: Vec<(u64, usize)> = pts.par_iter().enumerate().map(|(i, p)| (code(p), i)).collect();
    keyed.par_sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

/// One block's chain of queries: the `k` nearest within `max_dist`, nearest first.
pub struct Chain<'t, const D: usize> {
    tree: &'t Tree<D>,
    k: NonZero<usize>,
    max_d2: f32,
    /// the previous query and its `k`-th distance, when it found `k`
    prev: Option<([f32; D], f32)>,
}

impl<'t, const D: usize> Chain<'t, D> {
    /// A new chain; `max_dist` may be infinite.
    pub fn new(tree: &'t Tree<D>, k: usize, max_dist: f32) -> Self {
        Chain { tree, k: NonZero::new(k.max(1)).unwrap(), max_d2: max_dist * max_dist, prev: None }
    }

    /// The `k` nearest of `q` within the chain's distance (fewer where fewer are
    /// there), nearest first; distances squared.
    pub fn nearest(&mut self, q: &[f32; D]) -> Vec<Neighbour> {
        let k = self.k.get();
        let search = |d2: f32| {
            if d2.is_finite() {
                self.tree.query(q).nearest_n::<SquaredEuclidean<f32>>(self.k).within(d2).execute()
            } else {
                self.tree.query(q).nearest_n::<SquaredEuclidean<f32>>(self.k).execute()
            }
        };
        let bound = self.prev.map(|(p, reach)| {
            let step = p.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum::<f32>().sqrt();
            // a hair wider, for the rounding of f32 distances
            ((reach + step) * (1.0 + 1e-5) + 1e-6).powi(2)
        });
        let nn = match bound {
            Some(b) if b < self.max_d2 => {
                let found = search(b);
                if found.len() == k { found } else { search(self.max_d2) }
            }
            _ => search(self.max_d2),
        };
        self.prev = (nn.len() == k).then(|| (*q, nn[k - 1].distance.sqrt()));
        nn
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn chained_queries_find_what_single_queries_find() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        // clumps and gaps, so the bound is sometimes far off
        let pts: Vec<[f64; 3]> = (0..20_000)
            .map(|i| {
                let c = (i % 7) as f64 * 3.0;
                [c + rng.random_range(0.0..1.0), rng.random_range(0.0..(1.0 + c)), rng.random_range(0.0..0.2)]
            })
            .collect();
        let order = morton_order(&pts);
        let sorted: Vec<[f64; 3]> = order.iter().map(|&i| pts[i]).collect();
        let rel = relative(&sorted, &sorted[0]);
        let t = tree(&rel);
        for (k, max) in [(17, f32::INFINITY), (5, 0.3), (5, 0.05)] {
            let nk = NonZero::new(k).unwrap();
            for block in rel.chunks(BLOCK) {
                let mut chain = Chain::new(&t, k, max);
                for q in block {
                    let got = chain.nearest(q);
                    let want: Vec<_> = t
                        .query(q)
                        .nearest_n::<SquaredEuclidean<f32>>(nk)
                        .execute()
                        .into_iter()
                        .filter(|n| n.distance <= max * max)
                        .collect();
                    assert_eq!(got.len(), want.len());
                    for (g, w) in got.iter().zip(&want) {
                        assert_eq!(g.distance, w.distance);
                    }
                }
            }
        }
    }
}
