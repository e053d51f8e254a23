//! Rasters in memory: [`Grid`], the `f32` grids of DEMs, DoDs and thickness maps,
//! and [`Gray`], the orthophoto's luminance. Reading and writing them is
//! [`crate::io::raster`]'s.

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
