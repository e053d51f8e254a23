//! Flow-model exports: the channel DEM, optionally burnt into a coarser surrounding
//! DEM the user gives, and the loose-deposit thickness (r.avaflow's maximum
//! entrainment depth), both on one square, aligned grid that GRASS, r.avaflow and
//! EDDA read.
//!
//! The grid's origin is a whole multiple of its cell. The surrounding DEM is
//! resampled onto it bilinearly; the channel DEM (finer, as a rule) is averaged
//! into each cell it covers, or sampled bilinearly where the grid is finer, and
//! replaces the surrounding DEM, blended over `feather_m` inward from its edge so
//! the seam is no step a flow would see.

use crate::raster::{Grid, mask};

/// Nodata of the exported rasters (as the DEM's).
pub const NODATA: f32 = crate::dem::NODATA;

/// Largest grid exported (cells); beyond it the user picks a coarser cell.
pub const MAX_CELLS: usize = 400_000_000;

/// The exported grids.
#[derive(Debug, Clone)]
pub struct FlowGrids {
    pub dem: Grid,
    /// Loose-deposit thickness (m), 0 where none, nodata off the DEM.
    pub entrainment: Option<Grid>,
    /// Cells taken (wholly or in part) from the channel DEM.
    pub channel_cells: usize,
}

/// Why an export cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExportError {
    #[error("the export grid would have {cells} cells of {cell_m} m (at most {MAX_CELLS}): choose a coarser --cell-m")]
    TooLarge { cells: usize, cell_m: f64 },
    #[error("the cell size must be positive, found {0}")]
    BadCell(f64),
}

/// The square grid of `cell_m` with an origin on whole multiples of it, covering
/// `[x0, x1] × [y0, y1]`.
pub fn aligned_grid([x0, x1, y0, y1]: [f64; 4], cell_m: f64) -> Result<Grid, ExportError> {
    if cell_m.is_nan() || cell_m <= 0.0 {
        return Err(ExportError::BadCell(cell_m));
    }
    let gx0 = (x0 / cell_m).floor() * cell_m;
    let gy0 = (y1 / cell_m).ceil() * cell_m;
    let width = ((x1 - gx0) / cell_m).ceil().max(1.0) as usize;
    let height = ((gy0 - y0) / cell_m).ceil().max(1.0) as usize;
    let cells = width.saturating_mul(height);
    if cells > MAX_CELLS {
        return Err(ExportError::TooLarge { cells, cell_m });
    }
    Ok(Grid::new(width, height, gx0, gy0, cell_m, NODATA))
}

/// Extent `[x0, x1, y0, y1]` of a grid.
pub fn extent(g: &Grid) -> [f64; 4] {
    [g.x0, g.x0 + g.width as f64 * g.cell_m, g.y0 - g.height as f64 * g.cell_m, g.y0]
}

/// Bilinear value of `g` at `(x, y)` between its cell centres; where a neighbour is
/// nodata, the nearest cell's value (or nodata).
pub fn bilinear(g: &Grid, x: f64, y: f64) -> Option<f32> {
    let fc = (x - g.x0) / g.cell_m - 0.5;
    let fr = (g.y0 - y) / g.cell_m - 0.5;
    let (c0, r0) = (fc.floor(), fr.floor());
    let (tx, ty) = (fc - c0, fr - r0);
    let at = |c: f64, r: f64| -> Option<f32> {
        if c < 0.0 || r < 0.0 || c >= g.width as f64 || r >= g.height as f64 {
            return None;
        }
        let v = g.get(c as usize, r as usize);
        (!g.is_nodata(v)).then_some(v)
    };
    match (at(c0, r0), at(c0 + 1.0, r0), at(c0, r0 + 1.0), at(c0 + 1.0, r0 + 1.0)) {
        (Some(a), Some(b), Some(c), Some(d)) => {
            let (tx, ty) = (tx as f32, ty as f32);
            Some((a * (1.0 - tx) + b * tx) * (1.0 - ty) + (c * (1.0 - tx) + d * tx) * ty)
        }
        _ => at((fc + 0.5).floor(), (fr + 0.5).floor()),
    }
}

/// `src` on `target`'s cells: the mean of the source cells whose centres fall in a
/// target cell when the target is coarser, bilinear otherwise; nodata where none.
pub fn resample(src: &Grid, target: &Grid) -> Grid {
    let mut out = Grid { data: vec![NODATA; target.width * target.height], nodata: NODATA, ..target.clone() };
    if target.cell_m >= src.cell_m * 0.999 {
        let mut sum = vec![0f64; out.data.len()];
        let mut n = vec![0u32; out.data.len()];
        for (i, v) in src.data.iter().enumerate() {
            if src.is_nodata(*v) {
                continue;
            }
            let (x, y) = src.centre(i % src.width, i / src.width);
            let c = ((x - target.x0) / target.cell_m).floor();
            let r = ((target.y0 - y) / target.cell_m).floor();
            if c < 0.0 || r < 0.0 || c >= target.width as f64 || r >= target.height as f64 {
                continue;
            }
            let k = r as usize * target.width + c as usize;
            sum[k] += *v as f64;
            n[k] += 1;
        }
        for k in 0..out.data.len() {
            if n[k] > 0 {
                out.data[k] = (sum[k] / n[k] as f64) as f32;
            }
        }
    } else {
        for r in 0..target.height {
            for c in 0..target.width {
                let (x, y) = target.centre(c, r);
                if let Some(v) = bilinear(src, x, y) {
                    out.data[r * target.width + c] = v;
                }
            }
        }
    }
    out
}

/// The flow-model grids of `cell_m`: the channel DEM alone (on its own extent), or
/// burnt into `base` (on the base's extent), with the entrainment thickness.
pub fn flow_grids(
    channel: &Grid,
    entrainment: Option<&Grid>,
    base: Option<&Grid>,
    cell_m: f64,
    feather_m: f64,
) -> Result<FlowGrids, ExportError> {
    let target = aligned_grid(extent(base.unwrap_or(channel)), cell_m)?;
    let ch = resample(channel, &target);
    let mut dem = match base {
        Some(b) => resample(b, &target),
        None => ch.clone(),
    };
    let valid: Vec<bool> = ch.data.iter().map(|v| !ch.is_nodata(*v)).collect();
    // distance (m) from each valid cell to the nearest invalid cell or the grid's edge
    let dist: Vec<f64> =
        mask::distance_inside(&valid, target.width, target.height).into_iter().map(|d| d * cell_m).collect();
    let mut channel_cells = 0;
    for k in 0..dem.data.len() {
        if !valid[k] {
            continue;
        }
        channel_cells += 1;
        let base_v = dem.data[k];
        dem.data[k] = if dem.is_nodata(base_v) || feather_m <= 0.0 {
            ch.data[k]
        } else {
            let w = (dist[k] / feather_m).clamp(0.0, 1.0) as f32;
            w * ch.data[k] + (1.0 - w) * base_v
        };
    }
    let entrainment = entrainment.map(|t| {
        let mut e = resample(t, &target);
        for k in 0..e.data.len() {
            if dem.is_nodata(dem.data[k]) {
                e.data[k] = NODATA;
            } else if e.is_nodata(e.data[k]) {
                e.data[k] = 0.0;
            }
        }
        e
    });
    Ok(FlowGrids { dem, entrainment, channel_cells })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(w: usize, h: usize, x0: f64, y0: f64, cell: f64, f: impl Fn(f64, f64) -> f32) -> Grid {
        let mut g = Grid::new(w, h, x0, y0, cell, NODATA);
        for r in 0..h {
            for c in 0..w {
                let (x, y) = g.centre(c, r);
                g.data[r * w + c] = f(x, y);
            }
        }
        g
    }

    #[test]
    fn a_plane_resamples_to_itself_and_the_channel_replaces_the_base_inside() {
        // base: 10 m cells, z = 0.01 x + 1000; channel: 0.5 m cells 2 m below it
        let base = plane(40, 30, 1000.0, 5300.0, 10.0, |x, _| (0.01 * x + 1000.0) as f32);
        let channel = plane(200, 100, 1103.0, 5203.0, 0.5, |x, _| (0.01 * x + 998.0) as f32);
        let g = flow_grids(&channel, None, Some(&base), 1.0, 5.0).unwrap();
        assert_eq!((g.dem.x0 % 1.0, g.dem.y0 % 1.0), (0.0, 0.0), "aligned origin");
        assert_eq!((g.dem.width, g.dem.height), (400, 300));
        let at = |x: f64, y: f64| {
            let c = ((x - g.dem.x0) / 1.0) as usize;
            let r = ((g.dem.y0 - y) / 1.0) as usize;
            g.dem.get(c, r) as f64
        };
        // far from the channel: the base, bilinear on a plane is exact
        assert!((at(1050.5, 5250.5) - (0.01 * 1050.5 + 1000.0)).abs() < 1e-3);
        // deep inside: the channel
        assert!((at(1150.5, 5178.5) - (0.01 * 1150.5 + 998.0)).abs() < 1e-3);
        // at its edge: between the two
        let edge = at(1103.5, 5178.5);
        assert!(edge < 0.01 * 1103.5 + 1000.0 - 0.05 && edge > 0.01 * 1103.5 + 998.0 + 0.05, "{edge}");
        assert_eq!(g.channel_cells, 100 * 50);
    }

    #[test]
    fn entrainment_is_zero_off_the_deposits_and_nodata_off_the_dem() {
        let channel = plane(20, 20, 0.0, 20.0, 1.0, |_, _| 100.0);
        let mut t = Grid::new(20, 20, 0.0, 20.0, 1.0, NODATA);
        t.data[5 * 20 + 5] = 1.5;
        let g = flow_grids(&channel, Some(&t), None, 1.0, 0.0).unwrap();
        let e = g.entrainment.unwrap();
        assert_eq!(e.get(5, 5), 1.5);
        assert_eq!(e.get(6, 5), 0.0);
        assert!((g.dem.get(3, 3) - 100.0).abs() < 1e-6);
        assert!(matches!(aligned_grid([0.0, 1e6, 0.0, 1e6], 0.01), Err(ExportError::TooLarge { .. })));
    }
}
