//! The channel in the orthophoto: Bradley–Roth adaptive thresholding on an
//! integral image, clean-up, the connected component holding the start point,
//! and its centreline as an ordered world polyline from the start.
//!
//! Bradley & Roth (2007) mark a pixel as foreground when it differs from the mean
//! of its `s × s` window by more than a fraction `t`. Debris-flow beds are brighter
//! than the walls and vegetated slopes beside them (paper section 3.2.2), so a pixel
//! is channel when it is brighter than `(1 + t)` times its window mean. The
//! centreline is the path through the component from the start pixel to the pixel
//! geodesically farthest from it, routed along the ridge of the distance transform
//! (Dijkstra, cost falling with distance from the banks), then smoothed.

use crate::raster::{Gray, mask};
use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

/// Mean of every pixel's `(2·half + 1)²` window, clipped at the edges, from an
/// integral image (summed-area table). Written here, not imageproc's
/// `integral_image`: that takes 8-bit pixels only, and the window means are taken of
/// the blurred luminance, which is not 8-bit.
fn window_means(img: &Gray, half: usize) -> Vec<f64> {
    let (w, h) = (img.width, img.height);
    let mut integral = vec![0f64; (w + 1) * (h + 1)];
    for r in 0..h {
        let mut row = 0f64;
        for c in 0..w {
            row += img.data[r * w + c] as f64;
            integral[(r + 1) * (w + 1) + c + 1] = integral[r * (w + 1) + c + 1] + row;
        }
    }
    let mut means = vec![0f64; w * h];
    for r in 0..h {
        let (r0, r1) = (r.saturating_sub(half), (r + half + 1).min(h));
        for c in 0..w {
            let (c0, c1) = (c.saturating_sub(half), (c + half + 1).min(w));
            let sum = integral[r1 * (w + 1) + c1] - integral[r0 * (w + 1) + c1] - integral[r1 * (w + 1) + c0]
                + integral[r0 * (w + 1) + c0];
            means[r * w + c] = sum / ((r1 - r0) * (c1 - c0)) as f64;
        }
    }
    means
}

/// Bradley–Roth: `true` where a pixel is brighter than `(1 + t)` × its window mean.
pub fn bradley_roth(img: &Gray, window_px: usize, t: f64) -> Vec<bool> {
    let means = window_means(img, (window_px / 2).max(1));
    img.data.iter().zip(&means).map(|(&v, &m)| v as f64 > m * (1.0 + t)).collect()
}

/// Mean over a `(2r+1)²` box.
pub fn box_blur(img: &Gray, r: usize) -> Gray {
    let data = window_means(img, r).into_iter().map(|m| m as f32).collect();
    Gray { data, ..img.clone() }
}

/// The extracted channel.
#[derive(Debug, Clone)]
pub struct Channel {
    /// The cleaned component holding the start, row-major like the DOM.
    pub mask: Vec<bool>,
    /// Ordered centreline from the start, world xy, about every pixel.
    pub centreline: Vec<[f64; 2]>,
    /// Channel pixels found before taking the start's component.
    pub channel_pixels: usize,
}

/// Why no channel could be found.
#[derive(Debug, Clone, PartialEq)]
pub enum ChannelError {
    StartOutside,
    NoChannelNearStart { searched_m: f64 },
    TooShort { length_m: f64 },
}

/// Extracts the channel and its centreline from the start point `start_xy`.
pub fn extract(img: &Gray, window_m: f64, t: f64, start_xy: [f64; 2]) -> Result<Channel, ChannelError> {
    let (w, h) = (img.width, img.height);
    let px = img.pixel_m();
    let window = ((window_m / px).round() as usize) | 1;
    // a light blur first, so the bed's own texture does not punch holes in it
    let blurred = box_blur(img, ((1.5 / px).round() as usize).max(1));
    let raw = bradley_roth(&blurred, window.max(3), t);
    let mask = mask::clean(&raw, w, h);
    let channel_pixels = mask.iter().filter(|&&m| m).count();
    let (c0, r0) = img.pixel_of(start_xy[0], start_xy[1]).ok_or(ChannelError::StartOutside)?;
    // the channel pixel nearest the start, within 20 m
    let reach = (20.0 / px).ceil() as i64;
    let mut seed = None;
    let mut best = i64::MAX;
    for dr in -reach..=reach {
        for dc in -reach..=reach {
            let (r, c) = (r0 as i64 + dr, c0 as i64 + dc);
            if r >= 0 && c >= 0 && (r as usize) < h && (c as usize) < w && mask[r as usize * w + c as usize] {
                let d = dr * dr + dc * dc;
                if d < best {
                    best = d;
                    seed = Some(r as usize * w + c as usize);
                }
            }
        }
    }
    let seed = seed.ok_or(ChannelError::NoChannelNearStart { searched_m: 20.0 })?;
    // holes filled: pools, boulders and dark deposits inside the channel would bend
    // its centreline around them
    let comp = mask::fill_holes(&mask::component(&mask, w, h, seed), w, h);
    let dist = mask::distance_inside(&comp, w, h);

    // geodesic (BFS) distance from the seed: the far end of the channel
    let mut geo = vec![u32::MAX; w * h];
    geo[seed] = 0;
    let mut q = VecDeque::from([seed]);
    let mut far = seed;
    while let Some(i) = q.pop_front() {
        if geo[i] > geo[far] {
            far = i;
        }
        let (r, c) = ((i / w) as i64, (i % w) as i64);
        for (dr, dc) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
            let (rr, cc) = (r + dr, c + dc);
            if rr >= 0 && cc >= 0 && (rr as usize) < h && (cc as usize) < w {
                let j = rr as usize * w + cc as usize;
                if comp[j] && geo[j] == u32::MAX {
                    geo[j] = geo[i] + 1;
                    q.push_back(j);
                }
            }
        }
    }

    // Dijkstra along the distance-transform ridge, seed -> far end
    let mut cost = vec![f64::INFINITY; w * h];
    let mut prev = vec![usize::MAX; w * h];
    let mut heap = BinaryHeap::new();
    cost[seed] = 0.0;
    heap.push(Reverse((0u64, seed)));
    while let Some(Reverse((ck, i))) = heap.pop() {
        let c_i = ck as f64 / 1e6;
        if c_i > cost[i] {
            continue;
        }
        if i == far {
            break;
        }
        let (r, c) = ((i / w) as i64, (i % w) as i64);
        for dr in -1..=1i64 {
            for dc in -1..=1i64 {
                if dr == 0 && dc == 0 {
                    continue;
                }
                let (rr, cc) = (r + dr, c + dc);
                if rr < 0 || cc < 0 || rr as usize >= h || cc as usize >= w {
                    continue;
                }
                let j = rr as usize * w + cc as usize;
                if !comp[j] {
                    continue;
                }
                let step = if dr != 0 && dc != 0 { std::f64::consts::SQRT_2 } else { 1.0 };
                let nc = c_i + step / (dist[j] + 0.5).powi(2);
                if nc < cost[j] {
                    cost[j] = nc;
                    prev[j] = i;
                    heap.push(Reverse(((nc * 1e6) as u64, j)));
                }
            }
        }
    }
    let mut path = vec![far];
    while let Some(&i) = path.last() {
        if i == seed || prev[i] == usize::MAX {
            break;
        }
        path.push(prev[i]);
    }
    path.reverse();
    let raw_line: Vec<[f64; 2]> = path.iter().map(|&i| img.world_of(i % w, i / w)).collect();
    // moving average over ~5 m to remove the pixel staircase
    let k = ((2.5 / px).round() as usize).max(1);
    let centreline: Vec<[f64; 2]> = (0..raw_line.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(k), (i + k + 1).min(raw_line.len()));
            let n = (b - a) as f64;
            let s = raw_line[a..b].iter().fold([0.0, 0.0], |s, p| [s[0] + p[0], s[1] + p[1]]);
            [s[0] / n, s[1] / n]
        })
        .collect();
    let length_m: f64 = centreline.windows(2).map(|p| (p[1][0] - p[0][0]).hypot(p[1][1] - p[0][1])).sum();
    if length_m < 20.0 {
        return Err(ChannelError::TooShort { length_m });
    }
    Ok(Channel { mask: comp, centreline, channel_pixels })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bright L-shaped channel on a darker textured ground.
    fn image() -> Gray {
        let (w, h) = (200, 150);
        let mut data = vec![0f32; w * h];
        for r in 0..h {
            for c in 0..w {
                let tex = ((r * 7 + c * 13) % 17) as f32;
                let in_channel = ((60..72).contains(&r) && (10..150).contains(&c))
                    || ((138..150).contains(&c) && (10..72).contains(&r));
                data[r * w + c] = if in_channel { 190.0 + tex } else { 80.0 + 2.0 * tex };
            }
        }
        Gray { width: w, height: h, geotransform: [1000.0, 1.0, 0.0, 2000.0, 0.0, -1.0], data }
    }

    #[test]
    fn finds_the_channel_and_orders_its_centreline_from_the_start() {
        let img = image();
        let ch = extract(&img, 30.0, 0.15, [1012.0, 2000.0 - 66.0]).unwrap();
        let first = ch.centreline[0];
        let last = *ch.centreline.last().unwrap();
        assert!((first[0] - 1012.0).abs() < 4.0 && (first[1] - 1934.0).abs() < 4.0, "{first:?}");
        // the far end is the top of the L's upright
        assert!((last[0] - 1144.0).abs() < 5.0 && last[1] > 1980.0, "{last:?}");
        // the centreline runs down the middle of the horizontal arm
        let mid: Vec<_> = ch.centreline.iter().filter(|p| p[0] > 1040.0 && p[0] < 1120.0).collect();
        assert!(mid.iter().all(|p| (p[1] - 1934.0).abs() < 1.5), "off-centre");
    }

    #[test]
    fn a_start_off_the_channel_is_an_error() {
        let img = image();
        assert_eq!(extract(&img, 30.0, 0.15, [0.0, 0.0]).unwrap_err(), ChannelError::StartOutside);
        assert!(matches!(extract(&img, 30.0, 0.15, [1050.0, 1870.0]), Err(ChannelError::NoChannelNearStart { .. })));
    }
}
