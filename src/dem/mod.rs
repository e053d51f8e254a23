//! The channel DEM (paper section 4.1) for flow models (r.avaflow, EDDA, FLO-2D).
//!
//! Square cells on an origin that is a whole multiple of the cell size, so grids
//! of different epochs align cell for cell (as GCD wants). Each cell takes the
//! **floor**: a plane fitted to the cell's points, refitted after dropping the
//! points more than 0.3 m above it until none is, then read at the cell centre.
//! Under an overhang a cell holds floor, back wall and roof; the refits peel the
//! upper layers off and leave the floor, so no cell takes the overhang's
//! elevation; on a plain slope nothing is dropped and the plane gives the centre.
//! Empty cells within `fill_m` of data are filled by inverse-distance weighting of
//! the data cells around them; farther ones stay nodata.
//!
//! Points are bucketed by sorting on their cell index, so memory is the points'
//! keys plus one output grid (a 0.1 m grid of a 1-km gully's bounding box is about
//! 70 M cells, 280 MB of f32, held once).

use crate::cloud::PointCloud;
use crate::raster::Grid;
use rayon::prelude::*;

/// The value written for cells without data.
pub const NODATA: f32 = -9999.0;

/// DEM parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DemParams {
    pub cell_m: f64,
    pub fill_m: f64,
}

impl From<&crate::params::Params> for DemParams {
    fn from(p: &crate::params::Params) -> Self {
        DemParams { cell_m: p.dem_cell_m, fill_m: p.dem_fill_m }
    }
}

/// A DEM's statistics over its data cells (as `r.univar` and `gdalinfo -stats` give them).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DemStats {
    pub cell_m: f64,
    pub width: usize,
    pub height: usize,
    /// West and north edges (m).
    pub x0: f64,
    pub y0: f64,
    pub data_cells: usize,
    pub nodata_cells: usize,
    pub min_m: Option<f64>,
    pub max_m: Option<f64>,
    pub mean_m: Option<f64>,
    /// Population standard deviation (as `r.univar`'s).
    pub stddev_m: Option<f64>,
}

/// Statistics of a grid's data cells, computed on the f32 values written.
pub fn stats(g: &Grid) -> DemStats {
    let vals: Vec<f64> = g.data.iter().filter(|v| !g.is_nodata(**v)).map(|v| *v as f64).collect();
    let n = vals.len();
    let mean = (n > 0).then(|| vals.iter().sum::<f64>() / n as f64);
    DemStats {
        cell_m: g.cell_m,
        width: g.width,
        height: g.height,
        x0: g.x0,
        y0: g.y0,
        data_cells: n,
        nodata_cells: g.data.len() - n,
        min_m: vals.iter().copied().reduce(f64::min),
        max_m: vals.iter().copied().reduce(f64::max),
        mean_m: mean,
        stddev_m: mean.map(|m| (vals.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n as f64).sqrt()),
    }
}

/// Height above a cell's floor plane beyond which a point is not floor (m).
const ABOVE_FLOOR_M: f64 = 0.3;

/// RMS orthogonal residual (m) of a PCA plane up to which a cell holds one surface:
/// the scanner's noise and scan-to-scan jitter, even on a wall near vertical (where a
/// vertical residual would be many times larger).
const ONE_SURFACE_RMS_M: f64 = 0.12;
/// Fewest points for a cell's σ (fewer give a floor, but no σ for differencing).
pub const MIN_POINTS_FOR_SIGMA: usize = 5;

/// One cell's floor: its elevation, its σ (the vertical spread of the points it
/// was fitted to: the cell's noise and roughness; NaN with too few points) and
/// whether the cell held several layers (an overhang: a DEM cannot tell change there).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Floor {
    z: f64,
    sigma: f64,
    layered: bool,
}

/// The floor of one cell from its points (x, y relative to the centre).
///
/// One surface (a PCA plane, not near vertical, fits within 0.12 m RMS orthogonally): the plane at the
/// centre, σ its vertical spread (orthogonal RMS over the normal's z, so a steep
/// cell, where a small horizontal error is a large vertical one, gets a large σ).
/// Several (an overhang: floor, back wall, roof): the lowest layer, the points within
/// 0.5 m of the 5th percentile, then planes refitted after dropping points more
/// than 0.3 m above them.
fn cell_floor(pts: &mut Vec<[f64; 3]>) -> Floor {
    if pts.len() < 3 {
        let z = pts.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
        return Floor { z, sigma: f64::NAN, layered: false };
    }
    let lo = pts.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
    let hi = pts.iter().map(|p| p[2]).fold(f64::NEG_INFINITY, f64::max);
    let enough = pts.len() >= MIN_POINTS_FOR_SIGMA;
    let pl = crate::geom::pca_plane(pts.iter().copied()).expect("3 points or more");
    let [nx, ny, nz] = pl.normal;
    // (a near-vertical "plane" is a face, or an overhang seen edge-on: layers)
    if pl.rms <= ONE_SURFACE_RMS_M && nz > 0.1 {
        let z = pl.centre[2] + (nx * pl.centre[0] + ny * pl.centre[1]) / nz;
        let sigma = (pl.rms / nz).clamp(pl.rms, (hi - lo).max(pl.rms));
        return Floor { z: z.clamp(lo, hi), sigma: if enough { sigma } else { f64::NAN }, layered: false };
    }
    let clamp = |v: f64, pts: &[[f64; 3]]| {
        let lo = pts.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min);
        let hi = pts.iter().map(|p| p[2]).fold(f64::NEG_INFINITY, f64::max);
        v.clamp(lo, hi)
    };
    let mut z: Vec<f64> = pts.iter().map(|p| p[2]).collect();
    z.sort_by(f64::total_cmp);
    let low = z[(z.len() as f64 * 0.05) as usize];
    pts.retain(|p| p[2] <= low + 0.5);
    let (mut value, mut sigma) = (low, f64::NAN);
    for _ in 0..8 {
        if pts.len() < 3 {
            break;
        }
        let (c, rms) = crate::geom::height_plane(pts);
        (value, sigma) = (clamp(c[0], pts), rms);
        let before = pts.len();
        pts.retain(|p| p[2] - (c[0] + c[1] * p[0] + c[2] * p[1]) <= ABOVE_FLOOR_M);
        if pts.len() == before {
            break;
        }
    }
    Floor { z: value, sigma: if enough { sigma } else { f64::NAN }, layered: true }
}

/// A floor DEM with what differencing needs besides elevations, cell for cell.
#[derive(Debug, Clone)]
pub struct Dem {
    pub z: Grid,
    /// RMS residual of each cell's floor fit (m); NaN where filled or empty.
    pub sigma_m: Vec<f32>,
    /// Cells that held several layers (under an overhang).
    pub layered: Vec<bool>,
    /// Points each cell was fitted to (0 where filled or empty).
    pub count: Vec<u32>,
}

/// Grids a cloud into a floor DEM.
pub fn grid(cloud: &PointCloud, p: &DemParams) -> Grid {
    build(cloud, p).z
}

/// The grid's corner (x0, y0) and size in cells over bounds `b`.
fn layout(b: &crate::cloud::Bounds, cell: f64) -> (f64, f64, usize, usize) {
    let x0 = (b.min[0] / cell).floor() * cell;
    let y0 = (b.max[1] / cell).ceil() * cell;
    let width = (((b.max[0] - x0) / cell).floor() as usize + 1).max(1);
    let height = (((y0 - b.min[1]) / cell).floor() as usize + 1).max(1);
    (x0, y0, width, height)
}

/// Bytes [`build`] holds per cell (height, σ, count, layering, and the fill's copy).
const BYTES_PER_CELL: f64 = 17.0;

/// Refuses, before anything is allocated, a DEM of `cloud` at `p` whose grid would
/// exceed [`crate::io::raster::MAX_GRID_CELLS`] or half the memory available now.
pub fn check_size(cloud: &PointCloud, p: &DemParams) -> Result<(), String> {
    let Some(b) = cloud.bounds() else { return Ok(()) };
    let (w, h) = ((b.max[0] - b.min[0]) / p.cell_m + 2.0, (b.max[1] - b.min[1]) / p.cell_m + 2.0);
    crate::io::raster::check_grid_size(w, h, BYTES_PER_CELL, "the DEM", p.cell_m)
}

/// Grids a cloud into a floor DEM with each cell's σ and layering.
pub fn build(cloud: &PointCloud, p: &DemParams) -> Dem {
    let cell = p.cell_m;
    let Some(b) = cloud.bounds() else {
        return Dem {
            z: Grid::new(0, 0, 0.0, 0.0, cell, NODATA),
            sigma_m: Vec::new(),
            layered: Vec::new(),
            count: Vec::new(),
        };
    };
    let (x0, y0, width, height) = layout(&b, cell);
    let mut keyed: Vec<(u64, u32)> = cloud
        .xyz
        .par_iter()
        .enumerate()
        .map(|(i, q)| {
            let c = (((q[0] - x0) / cell).floor() as u64).min(width as u64 - 1);
            let r = (((y0 - q[1]) / cell).floor() as u64).min(height as u64 - 1);
            (r * width as u64 + c, i as u32)
        })
        .collect();
    keyed.par_sort_unstable();
    // cell runs
    let mut starts = Vec::new();
    for i in 0..keyed.len() {
        if i == 0 || keyed[i].0 != keyed[i - 1].0 {
            starts.push(i);
        }
    }
    starts.push(keyed.len());
    let values: Vec<(u64, Floor, u32)> = starts
        .par_windows(2)
        .map(|w| {
            let key = keyed[w[0]].0;
            let (r, c) = (key / width as u64, key % width as u64);
            let cx = x0 + (c as f64 + 0.5) * cell;
            let cy = y0 - (r as f64 + 0.5) * cell;
            let mut pts: Vec<[f64; 3]> = keyed[w[0]..w[1]]
                .iter()
                .map(|&(_, i)| {
                    let q = cloud.xyz[i as usize];
                    [q[0] - cx, q[1] - cy, q[2]]
                })
                .collect();
            let n = pts.len() as u32;
            (key, cell_floor(&mut pts), n)
        })
        .collect();
    let mut g = Grid::new(width, height, x0, y0, cell, NODATA);
    let mut sigma_m = vec![f32::NAN; width * height];
    let mut layered = vec![false; width * height];
    let mut count = vec![0u32; width * height];
    for (k, f, n) in values {
        let k = k as usize;
        (g.data[k], sigma_m[k], layered[k], count[k]) = (f.z as f32, f.sigma as f32, f.layered, n);
    }
    fill_gaps(&mut g, p.fill_m);
    Dem { z: g, sigma_m, layered, count }
}

/// Fills nodata cells within `fill_m` of data by inverse-distance weighting.
pub fn fill_gaps(g: &mut Grid, fill_m: f64) {
    let r = (fill_m / g.cell_m).floor() as i64;
    if r < 1 {
        return;
    }
    let (w, h) = (g.width as i64, g.height as i64);
    let src = g.data.clone();
    let nodata = g.nodata;
    let filled: Vec<(usize, f32)> = (0..g.data.len())
        .into_par_iter()
        .filter(|&i| src[i] == nodata)
        .filter_map(|i| {
            let (row, col) = (i as i64 / w, i as i64 % w);
            let (mut s, mut ws) = (0.0f64, 0.0f64);
            for dr in -r..=r {
                for dc in -r..=r {
                    let (rr, cc) = (row + dr, col + dc);
                    let d2 = (dr * dr + dc * dc) as f64;
                    if rr < 0 || cc < 0 || rr >= h || cc >= w || d2 > (r * r) as f64 {
                        continue;
                    }
                    let v = src[(rr * w + cc) as usize];
                    if v != nodata {
                        s += v as f64 / d2;
                        ws += 1.0 / d2;
                    }
                }
            }
            (ws > 0.0).then(|| (i, (s / ws) as f32))
        })
        .collect();
    for (i, v) in filled {
        g.data[i] = v;
    }
}

/// Hillshade (0–255) of a DEM: sun from the north-west at 45°, nodata black.
pub fn hillshade(g: &Grid) -> Vec<u8> {
    let (w, h) = (g.width, g.height);
    let (az, alt) = (315f64.to_radians(), 45f64.to_radians());
    let at = |c: i64, r: i64, c0: usize, r0: usize| -> f64 {
        let (cc, rr) = (c.clamp(0, w as i64 - 1) as usize, r.clamp(0, h as i64 - 1) as usize);
        let v = g.data[rr * w + cc];
        if g.is_nodata(v) { g.data[r0 * w + c0] as f64 } else { v as f64 }
    };
    (0..w * h)
        .into_par_iter()
        .map(|i| {
            let (r, c) = (i / w, i % w);
            if g.is_nodata(g.data[i]) {
                return 0;
            }
            let (ci, ri) = (c as i64, r as i64);
            let dzdx = (at(ci + 1, ri, c, r) - at(ci - 1, ri, c, r)) / (2.0 * g.cell_m);
            let dzdy = (at(ci, ri - 1, c, r) - at(ci, ri + 1, c, r)) / (2.0 * g.cell_m);
            let slope = dzdx.hypot(dzdy).atan();
            let aspect = dzdy.atan2(-dzdx);
            let v =
                alt.sin() * slope.cos() + alt.cos() * slope.sin() * (az - std::f64::consts::FRAC_PI_2 - aspect).cos();
            (v.max(0.0) * 254.0 + 1.0) as u8
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_under_an_overhang_takes_the_floor() {
        // floor at 0, back wall 0..2.5 and roof at 2.5 in one cell
        let mut pts: Vec<[f64; 3]> = Vec::new();
        for i in 0..20 {
            for j in 0..5 {
                let (f, g) = (i as f64 / 20.0 - 0.5, j as f64 / 5.0 - 0.5);
                pts.push([f * 0.4, g * 0.4, 0.02 * f]);
                pts.push([0.2, f * 0.4, 1.25 + 2.5 * g]);
                pts.push([f * 0.4, g * 0.2 - 0.15, 2.5]);
            }
        }
        let f = cell_floor(&mut pts);
        assert!(f.z.abs() < 0.1 && f.layered && f.sigma < 0.1, "{f:?}");
        // a plain 60° slope: the plane through the centre
        let mut slope: Vec<[f64; 3]> = (0..49)
            .map(|i| {
                let (x, y) = ((i % 7) as f64 / 6.0 - 0.5, (i / 7) as f64 / 6.0 - 0.5);
                [x * 0.5, y * 0.5, 10.0 + x * 0.5 * 3f64.sqrt()]
            })
            .collect();
        let f = cell_floor(&mut slope);
        assert!((f.z - 10.0).abs() < 1e-9 && !f.layered && f.sigma < 1e-6, "{f:?}");
    }

    #[test]
    fn grid_is_aligned_and_filled_only_near_data() {
        let mut xyz = Vec::new();
        for i in 0..200 {
            for j in 0..200 {
                let (x, y) = (1000.03 + i as f64 * 0.05, 2000.07 + j as f64 * 0.05);
                if !(4.0..5.0).contains(&(x - 1000.0)) {
                    xyz.push([x, y, 0.5 * x - 480.0]);
                }
            }
        }
        let g = grid(&PointCloud::from_xyz(xyz), &DemParams { cell_m: 0.5, fill_m: 1.0 });
        assert_eq!(g.x0 % 0.5, 0.0);
        assert_eq!(g.y0 % 0.5, 0.0);
        let v = g.get(5, 5);
        let (cx, _cy) = (g.x0 + 5.5 * 0.5, g.y0 - 5.5 * 0.5);
        assert!((v as f64 - (0.5 * cx - 480.0)).abs() < 1e-3, "{v}");
        // the 1 m strip without points is filled (within 1 m of data)
        assert!(g.data.iter().all(|&v| v != NODATA) || g.width < 20);
    }
}
