//! Map colouring (paper section 3.2.1): uncoloured points take the colour of
//! their nearest coloured neighbours.
//!
//! Points of colour `(0, 0, 0)` are uncoloured. Each takes the mean colour of its
//! `k` nearest coloured points within `max_distance_m`; a point with no coloured
//! point that near stays uncoloured, and is dropped only when asked (the paper
//! drops them; by default geometry is kept).

use crate::cloud::PointCloud;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use std::num::NonZero;

/// Colouring parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColourParams {
    pub k: usize,
    pub max_distance_m: f64,
    pub drop_uncoloured: bool,
}

/// What colouring did.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ColourStats {
    pub coloured_before: usize,
    pub recoloured: usize,
    pub still_uncoloured: usize,
    pub dropped: usize,
}

/// Recolours `cloud` in place of a copy; a cloud without colour is returned as is.
pub fn recolour(cloud: &PointCloud, p: &ColourParams) -> (PointCloud, ColourStats) {
    let Some(rgb) = &cloud.rgb else {
        return (
            cloud.clone(),
            ColourStats { coloured_before: 0, recoloured: 0, still_uncoloured: cloud.len(), dropped: 0 },
        );
    };
    let coloured: Vec<usize> = (0..cloud.len()).filter(|&i| rgb[i] != [0, 0, 0]).collect();
    let mut stats = ColourStats { coloured_before: coloured.len(), recoloured: 0, still_uncoloured: 0, dropped: 0 };
    if coloured.is_empty() {
        stats.still_uncoloured = cloud.len();
        return (cloud.clone(), stats);
    }
    let pts: Vec<[f64; 3]> = coloured.iter().map(|&i| cloud.xyz[i]).collect();
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&pts).expect("points");
    let k = NonZero::new(p.k.max(1)).unwrap();
    let max2 = p.max_distance_m * p.max_distance_m;
    crate::progress::begin(cloud.len());
    let new: Vec<[u16; 3]> = (0..cloud.len())
        .into_par_iter()
        .map(|i| {
            crate::progress::tick(i);
            if rgb[i] != [0, 0, 0] {
                return rgb[i];
            }
            // bounded by the farthest neighbour allowed: far from any coloured point an
            // unbounded search would visit much of the tree for nothing
            let nn = tree.query(&cloud.xyz[i]).nearest_n::<SquaredEuclidean<f64>>(k).within(max2).execute();
            let near: Vec<_> = nn.iter().filter(|r| r.distance <= max2).collect();
            if near.is_empty() {
                return [0, 0, 0];
            }
            let mut s = [0u64; 3];
            for r in &near {
                let c = rgb[coloured[r.item as usize]];
                for a in 0..3 {
                    s[a] += c[a] as u64;
                }
            }
            // never (0, 0, 0): that would read as uncoloured
            s.map(|v| ((v / near.len() as u64) as u16).max(1))
        })
        .collect();
    crate::progress::end();
    stats.recoloured = new.iter().zip(rgb).filter(|(n, o)| **o == [0, 0, 0] && **n != [0, 0, 0]).count();
    stats.still_uncoloured = new.iter().filter(|c| **c == [0, 0, 0]).count();
    let mut out = cloud.clone();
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
        let (out, st) = recolour(&c, &ColourParams { k: 2, max_distance_m: 1.0, drop_uncoloured: false });
        let rgb = out.rgb.as_ref().unwrap();
        assert_eq!(rgb[10], [1000, 2000, 3000]);
        assert_eq!(rgb[80], [9000, 9000, 9000]);
        assert_eq!(rgb[100], [0, 0, 0], "nothing coloured within reach");
        assert_eq!(st.still_uncoloured, 1);
        let (out, st) = recolour(&c, &ColourParams { k: 2, max_distance_m: 1.0, drop_uncoloured: true });
        assert_eq!((out.len(), st.dropped), (100, 1));
    }
}
