//! Rasters in memory: [`Grid`], the `f32` grids of DEMs, DoDs and thickness maps,
//! and [`Gray`], the orthophoto's luminance. Reading and writing them is
//! [`crate::io::raster`]'s.

/// The cells next to cell `k` of a `w` × `h` grid (row-major), diagonals included.
pub fn neighbours(k: usize, w: usize, h: usize) -> impl Iterator<Item = usize> {
    const STEPS: [(i64, i64); 8] = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)];
    let (r, c) = ((k / w) as i64, (k % w) as i64);
    STEPS.into_iter().filter_map(move |(dr, dc)| {
        let (rr, cc) = (r + dr, c + dc);
        (rr >= 0 && cc >= 0 && rr < h as i64 && cc < w as i64).then(|| rr as usize * w + cc as usize)
    })
}

/// A regular north-up grid of `f32` cells, row 0 at the north edge.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    pub width: usize,
    pub height: usize,
    /// West edge (m).
    pub x0: f64,
    /// North edge (m).
    pub y0: f64,
    /// Cell size (m), square cells.
    pub cell_m: f64,
    /// Row-major values, `width × height`.
    pub data: Vec<f32>,
    /// The value marking "no data".
    pub nodata: f32,
}

impl Grid {
    /// A grid filled with `nodata`.
    pub fn new(width: usize, height: usize, x0: f64, y0: f64, cell_m: f64, nodata: f32) -> Grid {
        Grid { width, height, x0, y0, cell_m, data: vec![nodata; width * height], nodata }
    }

    /// GDAL's geotransform of this grid.
    pub fn geotransform(&self) -> [f64; 6] {
        [self.x0, self.cell_m, 0.0, self.y0, 0.0, -self.cell_m]
    }

    /// World x, y of the centre of a cell.
    pub fn centre(&self, col: usize, row: usize) -> (f64, f64) {
        (self.x0 + (col as f64 + 0.5) * self.cell_m, self.y0 - (row as f64 + 0.5) * self.cell_m)
    }

    pub fn get(&self, col: usize, row: usize) -> f32 {
        self.data[row * self.width + col]
    }

    pub fn is_nodata(&self, v: f32) -> bool {
        v.is_nan() || v == self.nodata
    }

    /// Values other than nodata.
    pub fn valid(&self) -> impl Iterator<Item = f32> + '_ {
        self.data.iter().copied().filter(|&v| !self.is_nodata(v))
    }
}

/// A luminance image with its north-up georeferencing.
#[derive(Debug, Clone)]
pub struct Gray {
    pub width: usize,
    pub height: usize,
    pub geotransform: [f64; 6],
    pub data: Vec<f32>,
}

impl Gray {
    /// Luminance of an RGB(A) or single-band image (ITU-R BT.601 weights).
    pub fn from_bands(width: usize, height: usize, geotransform: [f64; 6], bands: &[Vec<f32>]) -> Gray {
        let data = if bands.len() >= 3 {
            (0..width * height).map(|i| 0.299 * bands[0][i] + 0.587 * bands[1][i] + 0.114 * bands[2][i]).collect()
        } else {
            bands[0].clone()
        };
        Gray { width, height, geotransform, data }
    }

    pub fn pixel_m(&self) -> f64 {
        self.geotransform[1].abs()
    }

    /// Pixel (col, row) holding a world point, if inside.
    pub fn pixel_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let g = self.geotransform;
        let c = ((x - g[0]) / g[1]).floor();
        let r = ((y - g[3]) / g[5]).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height)
            .then_some((c as usize, r as usize))
    }

    /// World centre of a pixel.
    pub fn world_of(&self, c: usize, r: usize) -> [f64; 2] {
        let g = self.geotransform;
        [g[0] + (c as f64 + 0.5) * g[1], g[3] + (r as f64 + 0.5) * g[5]]
    }
}

/// Binary masks (row-major `width × height`, `true` inside) through imageproc: the
/// morphology, components and distance transform the orthophoto's channel and the
/// DEM's valid cells need.
pub mod mask {
    use imageproc::distance_transform::{Norm, euclidean_squared_distance_transform};
    use imageproc::image::{GrayImage, Luma};
    use imageproc::morphology::{close, open};
    use imageproc::region_labelling::{Connectivity, connected_components};

    fn image(mask: &[bool], w: usize, h: usize) -> GrayImage {
        GrayImage::from_raw(w as u32, h as u32, mask.iter().map(|&m| if m { 255 } else { 0 }).collect())
            .expect("a mask of width × height")
    }

    /// Opening then closing with a 3 × 3 square: removes specks and fills pinholes.
    pub fn clean(mask: &[bool], w: usize, h: usize) -> Vec<bool> {
        let out = close(&open(&image(mask, w, h), Norm::LInf, 1), Norm::LInf, 1);
        out.into_raw().into_iter().map(|v| v > 0).collect()
    }

    /// The 8-connected component of `mask` that holds pixel `seed` (empty when the
    /// seed is outside the mask).
    pub fn component(mask: &[bool], w: usize, h: usize, seed: usize) -> Vec<bool> {
        if !mask[seed] {
            return vec![false; w * h];
        }
        let labels = connected_components(&image(mask, w, h), Connectivity::Eight, Luma([0u8])).into_raw();
        labels.iter().map(|&l| l == labels[seed]).collect()
    }

    /// `mask` with its holes filled: every pixel outside it that no 4-connected path
    /// outside it joins to the image's border.
    pub fn fill_holes(mask: &[bool], w: usize, h: usize) -> Vec<bool> {
        let outside: Vec<bool> = mask.iter().map(|&m| !m).collect();
        let labels = connected_components(&image(&outside, w, h), Connectivity::Four, Luma([0u8])).into_raw();
        let border = (0..w).chain((h - 1) * w..h * w).chain((0..h).map(|r| r * w)).chain((0..h).map(|r| r * w + w - 1));
        let mut open = vec![false; labels.iter().copied().max().unwrap_or(0) as usize + 1];
        for i in border {
            open[labels[i] as usize] = true;
        }
        mask.iter().zip(&labels).map(|(&m, &l)| m || !open[l as usize]).collect()
    }

    /// Euclidean distance (pixels) from each pixel inside the mask to the nearest
    /// pixel outside it, beyond the image's edge counting as outside; 0 outside.
    pub fn distance_inside(mask: &[bool], w: usize, h: usize) -> Vec<f64> {
        // a frame of outside pixels round the image stands for beyond its edge
        let (pw, ph) = (w + 2, h + 2);
        let mut framed = vec![true; pw * ph];
        for r in 0..h {
            for c in 0..w {
                framed[(r + 1) * pw + c + 1] = !mask[r * w + c];
            }
        }
        let d2 = euclidean_squared_distance_transform(&image(&framed, pw, ph)).into_raw();
        let mut out = Vec::with_capacity(w * h);
        for r in 0..h {
            out.extend(d2[(r + 1) * pw + 1..(r + 1) * pw + 1 + w].iter().map(|v| v.sqrt()));
        }
        out
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn a_square_with_a_hole_and_a_speck() {
            let (w, h) = (12, 10);
            let mut m = vec![false; w * h];
            for r in 2..8 {
                for c in 2..9 {
                    m[r * w + c] = true;
                }
            }
            m[4 * w + 5] = false; // a pinhole
            m[w + 11] = true; // a speck in the corner, apart
            let filled = fill_holes(&m, w, h);
            assert!(filled[4 * w + 5] && !filled[0]);
            let comp = component(&m, w, h, 3 * w + 3);
            assert!(comp[3 * w + 3] && !comp[w + 11]);
            assert_eq!(comp.iter().filter(|&&v| v).count(), 6 * 7 - 1);
            let clean = clean(&m, w, h);
            assert!(clean[4 * w + 5] && !clean[w + 11]);
            let d = distance_inside(&filled, w, h);
            assert_eq!(d[0], 0.0);
            assert_eq!(d[2 * w + 2], 1.0);
            assert_eq!(d[4 * w + 5], 3.0);
            // the image's edge counts as outside
            let all = distance_inside(&vec![true; w * h], w, h);
            assert_eq!(all[0], 1.0);
            assert_eq!(all[4 * w + 5], 5.0);
        }
    }
}
