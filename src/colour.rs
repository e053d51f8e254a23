//! Map colouring (paper section 3.2.1): uncoloured points take the colour of
//! their nearest coloured neighbours.
//!
//! Points of colour `(0, 0, 0)` are uncoloured. Each takes the mean colour of its
//! `k` nearest coloured points within `max_distance_m`; a point with no coloured
//! point that near stays uncoloured, and is dropped only when asked (the paper
//! drops them; by default geometry is kept).

use crate::cloud::PointCloud;
use crate::knn;
use rayon::prelude::*;

/// Colouring parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColourParams {
    pub k: usize,
    pub max_distance_m: f64,
    pub drop_uncoloured: bool,
}

impl From<&crate::params::Params> for ColourParams {
    fn from(p: &crate::params::Params) -> Self {
        ColourParams { k: p.colour_k, max_distance_m: p.colour_max_distance_m, drop_uncoloured: p.drop_uncoloured }
    }
}

/// What colouring did.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ColourStats {
    pub coloured_before: usize,
    pub recoloured: usize,
    pub still_uncoloured: usize,
    pub dropped: usize,
}

/// Recolours `cloud` (taken, so that no copy of a map is made); a cloud without
/// colour is returned as it is.
pub fn recolour(cloud: PointCloud, p: &ColourParams) -> (PointCloud, ColourStats) {
    let Some(rgb) = &cloud.rgb else {
        let n = cloud.len();
        return (cloud, ColourStats { coloured_before: 0, recoloured: 0, still_uncoloured: n, dropped: 0 });
    };
    let coloured: Vec<usize> = (0..cloud.len()).filter(|&i| rgb[i] != [0, 0, 0]).collect();
    let mut stats = ColourStats { coloured_before: coloured.len(), recoloured: 0, still_uncoloured: 0, dropped: 0 };
    if coloured.is_empty() {
        stats.still_uncoloured = cloud.len();
        return (cloud, stats);
    }
    let origin = cloud.xyz[coloured[0]];
    let pts: Vec<[f64; 3]> = coloured.iter().map(|&i| cloud.xyz[i]).collect();
    let tree = knn::tree(&knn::relative(&pts, &origin));
    // the uncoloured points, queried in Morton order
    let todo: Vec<usize> = (0..cloud.len()).filter(|&i| rgb[i] == [0, 0, 0]).collect();
    let todo_xyz: Vec<[f64; 3]> = todo.iter().map(|&i| cloud.xyz[i]).collect();
    let order: Vec<usize> = knn::morton_order(&todo_xyz).into_iter().map(|j| todo[j]).collect();
    let queries: Vec<[f64; 3]> = order.iter().map(|&i| cloud.xyz[i]).collect();
    let queries = knn::relative(&queries, &origin);
    crate::progress::begin(queries.len());
    let found: Vec<[u16; 3]> = queries
        .par_chunks(knn::BLOCK)
        .enumerate()
        .flat_map_iter(|(b, qs)| {
            // bounded by the farthest neighbour allowed: far from any coloured point an
            // unbounded search would visit much of the tree for nothing
            let mut chain = knn::Chain::new(&tree, p.k, p.max_distance_m as f32);
            let tree_rgb = |item: u32| rgb[coloured[item as usize]];
            qs.iter().enumerate().map(move |(j, q)| {
                crate::progress::tick(b * knn::BLOCK + j);
                let near = chain.nearest(q);
                if near.is_empty() {
                    return [0, 0, 0];
                }
                let mut s = [0u64; 3];
                for r in &near {
                    let c = tree_rgb(r.item);
                    for a in 0..3 {
                        s[a] += c[a] as u64;
                    }
                }
                // never (0, 0, 0): that would read as uncoloured
                s.map(|v| ((v / near.len() as u64) as u16).max(1))
            })
        })
        .collect();
    let mut new = rgb.clone();
    for (&i, c) in order.iter().zip(found) {
        new[i] = c;
    }
    crate::progress::end();
    stats.recoloured = new.iter().zip(rgb).filter(|(n, o)| **o == [0, 0, 0] && **n != [0, 0, 0]).count();
    stats.still_uncoloured = new.iter().filter(|c| **c == [0, 0, 0]).count();
    let mut out = cloud;
    out.rgb = Some(new);
    if p.drop_uncoloured && stats.still_uncoloured > 0 {
        let keep: Vec<usize> = (0..out.len()).filter(|&i| out.rgb.as_ref().unwrap()[i] != [0, 0, 0]).collect();
        stats.dropped = out.len() - keep.len();
        out = out.select(&keep);
    }
    (out, stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uncoloured_points_take_their_neighbours_colour() {
        let mut c =
            PointCloud::from_xyz((0..100).map(|i| [i as f64 * 0.1, 0.0, 0.0]).chain([[50.0, 0.0, 0.0]]).collect());
        c.rgb = Some(
            (0..101)
                .map(|i| {
                    if i % 3 == 0 && i < 50 {
                        [1000, 2000, 3000]
                    } else if i % 3 == 0 && i < 100 {
                        [9000, 9000, 9000]
                    } else {
                        [0, 0, 0]
                    }
                })
                .collect(),
        );
        let (out, st) = recolour(c.clone(), &ColourParams { k: 2, max_distance_m: 1.0, drop_uncoloured: false });
        let rgb = out.rgb.as_ref().unwrap();
        assert_eq!(rgb[10], [1000, 2000, 3000]);
        assert_eq!(rgb[80], [9000, 9000, 9000]);
        assert_eq!(rgb[100], [0, 0, 0], "nothing coloured within reach");
        assert_eq!(st.still_uncoloured, 1);
        let (out, st) = recolour(c, &ColourParams { k: 2, max_distance_m: 1.0, drop_uncoloured: true });
        assert_eq!((out.len(), st.dropped), (100, 1));
    }
}
