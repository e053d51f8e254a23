//! The synthetic orthophoto (DOM): an 8-bit RGB image around the gully in which
//! the channel bed is brighter than the walls and the vegetated hillslopes, as in
//! the paper's satellite and UAV images, with shadow along overhanging reaches.

use super::gully::{Epoch, Gully};
use rayon::prelude::*;

/// An RGB orthophoto in memory.
#[derive(Debug, Clone)]
pub struct DomImage {
    pub width: usize,
    pub height: usize,
    pub geotransform: [f64; 6],
    /// Red, green, blue bands, row-major.
    pub bands: [Vec<u8>; 3],
}

fn hash(ix: i64, iy: i64, seed: u64) -> f64 {
    let mut h =
        (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F) ^ seed;
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Smooth value noise in [0, 1) at feature size `scale` (m).
pub fn value_noise(x: f64, y: f64, scale: f64, seed: u64) -> f64 {
    let (fx, fy) = (x / scale, y / scale);
    let (ix, iy) = (fx.floor() as i64, fy.floor() as i64);
    let (tx, ty) = (fx - ix as f64, fy - iy as f64);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let a = hash(ix, iy, seed) + sx * (hash(ix + 1, iy, seed) - hash(ix, iy, seed));
    let b = hash(ix, iy + 1, seed) + sx * (hash(ix + 1, iy + 1, seed) - hash(ix, iy + 1, seed));
    a + sy * (b - a)
}

/// Renders the DOM of the `from` epoch's surface at `pixel_m` resolution, covering
/// the gully with `margin_m` around it; the origin is a whole multiple of the pixel.
pub fn render(g: &Gully, pixel_m: f64, margin_m: f64, seed: u64) -> DomImage {
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in g.centreline() {
        x0 = x0.min(p[0]);
        y0 = y0.min(p[1]);
        x1 = x1.max(p[0]);
        y1 = y1.max(p[1]);
    }
    let west = ((x0 - margin_m) / pixel_m).floor() * pixel_m;
    let north = ((y1 + margin_m) / pixel_m).ceil() * pixel_m;
    let width = ((x1 + margin_m - west) / pixel_m).ceil() as usize;
    let height = ((north - (y0 - margin_m)) / pixel_m).ceil() as usize;
    let rows: Vec<Vec<[u8; 3]>> = (0..height)
        .into_par_iter()
        .map(|r| {
            let y = north - (r as f64 + 0.5) * pixel_m;
            (0..width)
                .map(|c| {
                    let x = west + (c as f64 + 0.5) * pixel_m;
                    pixel(g, x, y, seed)
                })
                .collect()
        })
        .collect();
    let mut bands =
        [Vec::with_capacity(width * height), Vec::with_capacity(width * height), Vec::with_capacity(width * height)];
    for row in rows {
        for px in row {
            for k in 0..3 {
                bands[k].push(px[k]);
            }
        }
    }
    DomImage { width, height, geotransform: [west, pixel_m, 0.0, north, 0.0, -pixel_m], bands }
}

fn pixel(g: &Gully, x: f64, y: f64, seed: u64) -> [u8; 3] {
    let tex = value_noise(x, y, 6.0, seed) - 0.5 + 0.5 * (value_noise(x, y, 1.5, seed ^ 7) - 0.5);
    let (s, n) = g.locate(x, y);
    let shade =
        |c: [f64; 3], k: f64| -> [u8; 3] { [0, 1, 2].map(|i| (c[i] * (1.0 + k * tex)).clamp(0.0, 255.0) as u8) };
    let vegetation = shade([62.0, 98.0, 48.0], 0.6);
    if s < 0.0 || s > g.length() {
        return vegetation;
    }
    let side = if n >= 0.0 { 1.0 } else { -1.0 };
    let a = n.abs();
    let w = g.half_width_at(s, side);
    let reach = w + g.wall_height_at(s, side) / g.wall_angle_at(s, side).tan();
    if a <= w {
        // the bed: bright loose sediment; darker in the shadow of an overhang
        let (notch, _) = g.notch_at(s, side, Epoch::From);
        if notch > 0.0 && a > w - 3.0 {
            return shade([95.0, 92.0, 90.0], 0.3);
        }
        let deposit = g.deposit_thickness(x, y, s, true, Epoch::From) > 0.05;
        let base = if deposit { [205.0, 200.0, 192.0] } else { [188.0, 184.0, 176.0] };
        shade(base, 0.25)
    } else if a <= reach {
        shade([112.0, 104.0, 96.0], 0.35)
    } else {
        vegetation
    }
}
