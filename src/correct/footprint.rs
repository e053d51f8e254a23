//! The map's footprint on the orthophoto: the walk's scale and rotation refined to
//! where the LiDAR map and the DOM agree most.
//!
//! The centreline fit ([`super::fit`]) sees only where the walk goes. Along a
//! channel that bends little it leaves the scale loose, and the DOM's centreline
//! lies off the bed by a lit wall's width that changes along the gully, so without
//! an end point the walk's far end lands metres short or long. The map holds much
//! more of the channel than the walk: where the bed widens and narrows, where the
//! walls rise and top out, where water gave no return. The orthophoto shows the
//! same places in its own way (bright gravel, lit and shaded walls, dark water and
//! vegetation).
//!
//! The map is rasterised once in the SLAM frame at [`CELL_M`]: each cell within
//! [`BAND_M`] of the walk gets a class, "no point" or its lowest point's height
//! above the walk there in one of four bands (the bed under the scanner, the wall's
//! foot, the wall, above it). A cell moves with its correction unit, as the map's
//! points do. The two images need not look alike, only depend on each other: the
//! objective is their mutual information (the joint histogram of class and grey
//! level, the grey levels binned at the DOM's own quantiles; Viola & Wells 1997,
//! Mastin et al. 2009 for LiDAR and aerial images). It is searched over one scale
//! factor and one rotation about the start, applied to the whole correction, on a
//! grid around the centreline fit's own, with a lateral offset of the image free
//! beside them: a lit wall as bright as the bed, or a shadow, puts the DOM's edges
//! metres to one side of the map's, which a rotation about the start would
//! otherwise take up (docs/accuracy.md, "The map's footprint on the DOM").

use super::fit::{Warp, place};
use super::path::DensePath;
use crate::cloud::PointCloud;
use crate::raster::Gray;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Cell size of the footprint (m, SLAM frame): the DOM's metre pixels.
pub const CELL_M: f64 = 1.0;
/// Cells farther than this from the walk (m) are left out: the channel and its
/// banks, not the hillslopes' far noise.
pub const BAND_M: f64 = 40.0;
/// Class bounds (m above the walk's scanner): below the first
/// lies the bed the walker stands on; then the wall's foot, the wall, above it.
const HEIGHT_BOUNDS_M: [f64; 3] = [-0.5, 3.0, 13.0];
const CLASSES: usize = HEIGHT_BOUNDS_M.len() + 2;
/// Grey-level bins (equal counts over the band at the centreline fit's placing).
const GREY_BINS: usize = 16;
/// The search: the scale factor within ±[`SCALE_REACH`] in steps of
/// [`SCALE_STEP`], the rotation within ±[`ROTATION_REACH_DEG`] in steps of
/// [`ROTATION_STEP_DEG`], the image's lateral offset within ±[`ACROSS_REACH_M`] in
/// steps of [`ACROSS_STEP_M`]. A reach wide enough for the centreline fit's errors
/// on walks without an end point (up to 1.5 % and a fraction of a degree) and for
/// a lit wall's width.
const SCALE_REACH: f64 = 0.03;
const SCALE_STEP: f64 = 0.001;
const ROTATION_REACH_DEG: f64 = 0.6;
const ROTATION_STEP_DEG: f64 = 0.1;
const ACROSS_REACH_M: f64 = 6.0;
const ACROSS_STEP_M: f64 = 0.5;
/// The walk's stretches (equal shares of its path) the footprint's cells are told
/// apart by for the jackknife of the scale found.
const BLOCKS: usize = 10;
/// The jackknife's grid: the scale and rotation within this many steps of the best.
const JACK_REACH: i64 = 2;

/// Two numbers in (0, 1) from `k` (splitmix64), the same on every run.
fn jitter(k: u64) -> (f64, f64) {
    let mut z = k.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    let unit = |b: u64| (b as f64 + 0.5) / 4_294_967_296.0;
    (unit(z >> 32), unit(z & 0xFFFF_FFFF))
}

/// The map's cells in the SLAM frame, each with its unit and class.
pub struct Footprint {
    /// Each cell's centre less its unit's position (SLAM frame).
    offset: Vec<[f64; 2]>,
    unit: Vec<u32>,
    class: Vec<u8>,
    /// Each cell's stretch of the walk (of [`BLOCKS`], by its unit's path share).
    block: Vec<u8>,
    /// Each unit's left normal (SLAM frame, unit length).
    left: Vec<[f64; 2]>,
}

impl Footprint {
    /// Rasterises the SLAM-frame `map` about the correction units `units`. Cells
    /// and heights are in the SLAM frame's metres: the scans hang from the walk in
    /// the LiDAR's true metres (a unit moves rigidly, [`super::Correction`]), only
    /// the walk's odometry has SLAM's scales.
    pub fn new(map: &PointCloud, units: &DensePath) -> Footprint {
        let xy: Vec<[f64; 2]> = units.xyz.iter().map(|q| [q[0], q[1]]).collect();
        let (band, cell) = (BAND_M, CELL_M);
        let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for q in &xy {
            x0 = x0.min(q[0] - band);
            y0 = y0.min(q[1] - band);
            x1 = x1.max(q[0] + band);
            y1 = y1.max(q[1] + band);
        }
        let (w, h) = (((x1 - x0) / cell).ceil() as usize + 1, ((y1 - y0) / cell).ceil() as usize + 1);
        // lowest point of every cell (one pass: a parallel fold would allocate a
        // grid per task for a few nanoseconds of work a point)
        let mut lowest = vec![f64::INFINITY; w * h];
        for p in &map.xyz {
            let (c, r) = (((p[0] - x0) / cell).floor(), ((p[1] - y0) / cell).floor());
            if c >= 0.0 && r >= 0.0 && (c as usize) < w && (r as usize) < h {
                let k = r as usize * w + c as usize;
                lowest[k] = lowest[k].min(p[2]);
            }
        }
        let tree = ImmutableKdTree::new_from_slice(&xy).expect("a dense path has points");
        let cells: Vec<([f64; 2], u32, u8)> = (0..w * h)
            .into_par_iter()
            .filter_map(|k| {
                // each cell is sampled at a place of its own within it, so that the
                // cells do not fall on the DOM's pixel centres all at once at some
                // placing (partial-volume interpolation's artefact: the information
                // peaks wherever the two grids align)
                let (u, v) = jitter(k as u64);
                let c = [x0 + ((k % w) as f64 + u) * cell, y0 + ((k / w) as f64 + v) * cell];
                let near = tree.query(&c).nearest_one::<SquaredEuclidean<f64>>().execute();
                if near.distance > band * band {
                    return None;
                }
                let j = near.item as usize;
                // beyond either end of the walk, what the scanner did not see ahead
                // or behind is no image of anything: the DOM's channel goes on there
                if j == 0 || j + 1 == units.xyz.len() {
                    let k = if j == 0 { 1 } else { j - 1 };
                    let (t, u) = (units.xyz[j], units.xyz[k]);
                    if (c[0] - t[0]) * (t[0] - u[0]) + (c[1] - t[1]) * (t[1] - u[1]) > 0.0 {
                        return None;
                    }
                }
                let class = if lowest[k].is_finite() {
                    let dz = lowest[k] - units.xyz[j][2];
                    1 + HEIGHT_BOUNDS_M.partition_point(|&b| b <= dz) as u8
                } else {
                    0
                };
                Some((c, j as u32, class))
            })
            .collect();
        let n = units.xyz.len();
        let left = (0..n)
            .map(|j| {
                let (a, b) = (units.xyz[j.saturating_sub(1)], units.xyz[(j + 1).min(n - 1)]);
                let len = (b[0] - a[0]).hypot(b[1] - a[1]).max(1e-9);
                [-(b[1] - a[1]) / len, (b[0] - a[0]) / len]
            })
            .collect();
        Footprint {
            offset: cells
                .iter()
                .map(|c| {
                    let t = units.xyz[c.1 as usize];
                    [c.0[0] - t[0], c.0[1] - t[1]]
                })
                .collect(),
            unit: cells.iter().map(|c| c.1).collect(),
            class: cells.iter().map(|c| c.2).collect(),
            block: cells
                .iter()
                .map(|c| ((units.frac[c.1 as usize] * BLOCKS as f64) as usize).min(BLOCKS - 1) as u8)
                .collect(),
            left,
        }
    }

    pub fn len(&self) -> usize {
        self.offset.len()
    }

    pub fn is_empty(&self) -> bool {
        self.offset.is_empty()
    }

    /// Where cell `k` lies when the units are placed at `placed`, turned by `turn`
    /// (each unit's rotation's sine and cosine), moved `across_m` to the walk's left.
    fn at(&self, k: usize, placed: &[[f64; 2]], turn: &[(f64, f64)], across_m: f64) -> [f64; 2] {
        let (o, j) = (self.offset[k], self.unit[k] as usize);
        let (sin, cos) = turn[j];
        let n = self.left[j];
        let v = [o[0] + across_m * n[0], o[1] + across_m * n[1]];
        [placed[j][0] + cos * v[0] - sin * v[1], placed[j][1] + sin * v[0] + cos * v[1]]
    }

    /// The joint histograms, one for each stretch of the walk ([`BLOCKS`]), of the
    /// cells' classes and the DOM's grey-level bins (`bins`, one per pixel) where
    /// the cells lie when the units are placed at `placed` by `warp`, each cell
    /// moved `across_m` to the walk's left. Each cell adds its four nearest pixels'
    /// bins by their bilinear weights (partial-volume interpolation), so the
    /// histogram varies smoothly with the placing.
    fn histograms(
        &self,
        units: &DensePath,
        placed: &[[f64; 2]],
        warp: &Warp,
        across_m: f64,
        dom: &Gray,
        bins: &[u8],
    ) -> [Joint; BLOCKS] {
        let turn = turns(units, warp);
        let g = dom.geotransform;
        let (w, h) = (dom.width, dom.height);
        let mut joint = [[[0.0f64; GREY_BINS]; CLASSES]; BLOCKS];
        for (k, &class) in self.class.iter().enumerate() {
            let p = self.at(k, placed, &turn, across_m);
            let fc = (p[0] - g[0]) / g[1] - 0.5;
            let fr = (p[1] - g[3]) / g[5] - 0.5;
            if fc < 0.0 || fr < 0.0 || fc >= (w - 1) as f64 || fr >= (h - 1) as f64 {
                continue;
            }
            let (c, r) = (fc as usize, fr as usize);
            let (tc, tr) = (fc - c as f64, fr - r as f64);
            let row = &mut joint[self.block[k] as usize][class as usize];
            let k = r * w + c;
            row[bins[k] as usize] += (1.0 - tc) * (1.0 - tr);
            row[bins[k + 1] as usize] += tc * (1.0 - tr);
            row[bins[k + w] as usize] += (1.0 - tc) * tr;
            row[bins[k + w + 1] as usize] += tc * tr;
        }
        joint
    }
}

/// Each unit's rotation under `warp`, as its sine and cosine.
fn turns(units: &DensePath, warp: &Warp) -> Vec<(f64, f64)> {
    units.frac.iter().map(|&u| warp.rotation_at(u).sin_cos()).collect()
}

/// A joint histogram: a row of grey-level bins for each class.
type Joint = [[f64; GREY_BINS]; CLASSES];

/// The sum of the stretches' histograms, less the one `left_out` where given.
fn sum_of(joints: &[Joint], left_out: Option<usize>) -> Joint {
    let mut sum = [[0.0; GREY_BINS]; CLASSES];
    for (_, j) in joints.iter().enumerate().filter(|&(b, _)| Some(b) != left_out) {
        for (s, r) in sum.iter_mut().zip(j) {
            s.iter_mut().zip(r).for_each(|(a, v)| *a += v);
        }
    }
    sum
}

/// Mutual information (nats) of a joint histogram's rows and columns.
fn mutual_information(joint: &Joint) -> f64 {
    let n: f64 = joint.iter().flatten().sum();
    if n == 0.0 {
        return 0.0;
    }
    let rows: Vec<f64> = joint.iter().map(|r| r.iter().sum::<f64>() / n).collect();
    let cols: Vec<f64> = (0..GREY_BINS).map(|b| joint.iter().map(|r| r[b]).sum::<f64>() / n).collect();
    let mut mi = 0.0;
    for (a, r) in joint.iter().enumerate() {
        for (b, &v) in r.iter().enumerate() {
            if v > 0.0 {
                let p = v / n;
                mi += p * (p / (rows[a] * cols[b])).ln();
            }
        }
    }
    mi
}

/// What the footprint found (`correction.json` `footprint`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FootprintFit {
    /// Cells of the map's footprint compared with the DOM.
    pub cells: usize,
    /// The scale factor and rotation (degrees) the footprint asks for on top of
    /// the centreline fit's, about the start.
    pub scale: f64,
    pub rotation_deg: f64,
    /// How far (m, to the walk's left) the DOM's image of the channel lies from the
    /// map's where they agree most: not a correction, the difference between what
    /// the orthophoto shows (a lit wall as bright as the bed, a shadow) and where
    /// the map's heights change. Left free, it keeps that difference from being
    /// taken up by the rotation.
    pub across_m: f64,
    /// Mutual information at the centreline fit's placing and at the footprint's (nats).
    pub information_before: f64,
    pub information_after: f64,
    /// Whether the correction uses it: not where the best lies on the search's edge.
    pub applied: bool,
    /// The standard uncertainty of `scale` (a share, 0.001 = 0.1 %), by the
    /// jackknife over ten stretches of the walk; none where a stretch left out
    /// moves the best beyond the search's reach of it. (The jackknife's spread of
    /// the rotation is not given: a bias the whole walk shares, such as a lit
    /// wall's, moves the rotation found, and no stretch left out shows it.)
    #[serde(default)]
    pub scale_sigma: Option<f64>,
}

/// `warp` with every segment's scale multiplied by `scale` and `rotation` (rad)
/// added: a similarity about the start.
pub fn perturbed(warp: &Warp, scale: f64, rotation: f64) -> Warp {
    let mut w = warp.clone();
    w.log_scale.iter_mut().for_each(|g| *g += scale.ln());
    w.heading.iter_mut().for_each(|h| *h += rotation);
    w
}

/// Vertex of the parabola through three equally spaced values, as an offset in
/// steps from the middle one (within ±0.5).
fn parabola_peak(a: f64, b: f64, c: f64) -> f64 {
    let d = a - 2.0 * b + c;
    if d < 0.0 { (0.5 * (a - c) / d).clamp(-0.5, 0.5) } else { 0.0 }
}

/// The peak of the quadratic surface fitted by least squares to `values` at the
/// grid's steps `(a, b)`; none where the surface has no maximum.
fn quadratic_peak(grid: &[(i64, i64)], values: &[f64]) -> Option<[f64; 2]> {
    let rows: Vec<[f64; 6]> = grid
        .iter()
        .map(|&(a, b)| {
            let (a, b) = (a as f64, b as f64);
            [1.0, a, b, a * a, a * b, b * b]
        })
        .collect();
    let x = nalgebra::DMatrix::from_fn(rows.len(), 6, |r, c| rows[r][c]);
    let y = nalgebra::DVector::from_column_slice(values);
    let c = (x.transpose() * &x).cholesky()?.solve(&(x.transpose() * y));
    let hess = nalgebra::Matrix2::new(2.0 * c[3], c[4], c[4], 2.0 * c[5]);
    // a maximum: the curvature negative both ways
    if hess[(0, 0)] >= 0.0 || hess.determinant() <= 0.0 {
        return None;
    }
    let peak = -hess.try_inverse()? * nalgebra::Vector2::new(c[1], c[2]);
    Some([peak[0], peak[1]])
}

/// The standard uncertainty (in the search's steps) of the scale found, by the
/// delete-one jackknife over the walk's stretches: the best placing
/// found again with each stretch's cells left out in turn, from the quadratic
/// surface through the information on `grid` (steps about the best; `joints` each
/// point's histograms), and the spread of those placings' scales, `(g − 1) / g`
/// times their sum of squares for `g` stretches with cells. Stretches lie side by side
/// along the walk, so what their cells share (a lit wall over a reach, the DOM's
/// shading there) stays within one. None where a placing has no peak or finds one
/// beyond the grid's reach: there the footprint does not pin the correction.
fn jackknife(grid: &[(i64, i64)], joints: &[[Joint; BLOCKS]]) -> Option<f64> {
    let with_cells: Vec<usize> =
        (0..BLOCKS).filter(|&b| joints.iter().any(|j| j[b].iter().flatten().sum::<f64>() > 0.0)).collect();
    let g = with_cells.len();
    if g < 3 {
        return None;
    }
    let mut peaks = Vec::with_capacity(g);
    for &b in &with_cells {
        let values: Vec<f64> = joints.iter().map(|j| mutual_information(&sum_of(j, Some(b)))).collect();
        let p = quadratic_peak(grid, &values)?;
        if p.iter().any(|v| v.abs() > (JACK_REACH + 1) as f64) {
            return None;
        }
        peaks.push(p);
    }
    let mean = peaks.iter().map(|p| p[0]).sum::<f64>() / g as f64;
    let squares: f64 = peaks.iter().map(|p| (p[0] - mean).powi(2)).sum();
    Some(((g - 1) as f64 / g as f64 * squares).sqrt())
}

/// Searches the scale and rotation about the start at which the footprint, placed
/// with `units` by `start_of` (the first unit's position for a warp), agrees most
/// with the DOM.
pub fn refine(
    fp: &Footprint,
    units: &DensePath,
    start_of: impl Fn(&Warp) -> [f64; 2] + Sync,
    warp: &Warp,
    dom: &Gray,
) -> FootprintFit {
    let xy: Vec<[f64; 2]> = units.xyz.iter().map(|q| [q[0], q[1]]).collect();
    // the grey levels' bins: equal counts of the DOM's pixels under the cells as the
    // centreline fit places them
    let placed = place(&xy, &units.frac, warp, start_of(warp));
    let turn = turns(units, warp);
    let mut under: Vec<f64> = (0..fp.len())
        .filter_map(|k| {
            let q = fp.at(k, &placed, &turn, 0.0);
            let (c, r) = dom.pixel_of(q[0], q[1])?;
            Some(dom.data[r * dom.width + c] as f64)
        })
        .collect();
    under.sort_by(f64::total_cmp);
    let bounds: Vec<f64> = if under.is_empty() {
        Vec::new()
    } else {
        (1..GREY_BINS).map(|b| under[b * (under.len() - 1) / GREY_BINS]).collect()
    };
    let bins: Vec<u8> = dom.data.iter().map(|&v| bounds.partition_point(|&b| b <= v as f64) as u8).collect();
    let ns = (SCALE_REACH / SCALE_STEP).round() as i64;
    let nr = (ROTATION_REACH_DEG / ROTATION_STEP_DEG).round() as i64;
    let na = (ACROSS_REACH_M / ACROSS_STEP_M).round() as i64;
    let joints = |i: f64, j: f64, across: f64| {
        let w = perturbed(warp, 1.0 + i * SCALE_STEP, (j * ROTATION_STEP_DEG).to_radians());
        let placed = place(&xy, &units.frac, &w, start_of(&w));
        fp.histograms(units, &placed, &w, across, dom, &bins)
    };
    let value = |i: f64, j: f64, across: f64| mutual_information(&sum_of(&joints(i, j, across), None));
    let argmax = |v: &[f64]| (0..v.len()).fold(0, |b, k| if v[k] > v[b] { k } else { b });
    let best_of = |pts: &[(i64, i64)], across: f64| {
        let v: Vec<f64> = pts.par_iter().map(|&(i, j)| value(i as f64, j as f64, across)).collect();
        pts[argmax(&v)]
    };
    // every other step of the grid
    let coarse: Vec<(i64, i64)> =
        (-ns..=ns).step_by(2).flat_map(|i| (-nr..=nr).step_by(2).map(move |j| (i, j))).collect();
    // coordinate ascent, twice: the offset across at the current scale and
    // rotation; then scale and rotation at that offset, on the coarse grid, then on
    // the full grid within two steps of the coarse grid's best
    let (mut i, mut j, mut across) = (0i64, 0i64, 0.0);
    let mut before = f64::NAN;
    let offs: Vec<f64> = (-na..=na).map(|k| k as f64 * ACROSS_STEP_M).collect();
    for round in 0..2 {
        let v: Vec<f64> = offs.par_iter().map(|&a| value(i as f64, j as f64, a)).collect();
        if round == 0 {
            before = v[na as usize];
        }
        across = offs[argmax(&v)];
        let (ci, cj) = best_of(&coarse, across);
        let fine: Vec<(i64, i64)> = (ci - 2..=ci + 2)
            .filter(|i| i.abs() <= ns)
            .flat_map(|i| (cj - 2..=cj + 2).filter(|j| j.abs() <= nr).map(move |j| (i, j)))
            .collect();
        (i, j) = best_of(&fine, across);
    }
    let on_edge = i.abs() == ns;
    let at = |i: i64, j: i64| value(i as f64, j as f64, across);
    let mid = at(i, j);
    let di = if i.abs() < ns { parabola_peak(at(i - 1, j), mid, at(i + 1, j)) } else { 0.0 };
    let dj = if j.abs() < nr { parabola_peak(at(i, j - 1), mid, at(i, j + 1)) } else { 0.0 };
    let (si, sj) = (i as f64 + di, j as f64 + dj);
    let spread = if on_edge || j.abs() + JACK_REACH > nr || i.abs() + JACK_REACH > ns {
        None
    } else {
        let grid: Vec<(i64, i64)> =
            (-JACK_REACH..=JACK_REACH).flat_map(|a| (-JACK_REACH..=JACK_REACH).map(move |b| (a, b))).collect();
        let at_grid: Vec<[Joint; BLOCKS]> =
            grid.par_iter().map(|&(a, b)| joints((i + a) as f64, (j + b) as f64, across)).collect();
        jackknife(&grid, &at_grid)
    };
    FootprintFit {
        cells: fp.len(),
        scale: 1.0 + si * SCALE_STEP,
        rotation_deg: sj * ROTATION_STEP_DEG,
        scale_sigma: spread.map(|s| s * SCALE_STEP),
        information_before: before,
        across_m: across,
        information_after: value(si, sj, across),
        applied: !on_edge && !fp.is_empty(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::correct::path::densify;

    /// A straight channel along x whose bed widens and narrows, with walls lit on
    /// one side and shaded on the other: the DOM, one pixel a metre.
    fn half_width(x: f64) -> f64 {
        5.0 + 2.0 * (2.0 * std::f64::consts::PI * x / 90.0).sin() + (2.0 * std::f64::consts::PI * x / 37.0).sin()
    }

    fn dom() -> Gray {
        let (w, h) = (400, 120);
        let gt = [-50.0, 1.0, 0.0, 60.0, 0.0, -1.0];
        let mut data = vec![0.0f32; w * h];
        for r in 0..h {
            for c in 0..w {
                let (x, y) = (gt[0] + c as f64 + 0.5, gt[3] - r as f64 - 0.5);
                let a = y.abs() - half_width(x);
                data[r * w + c] = if a < 0.0 {
                    200.0
                } else if a < 8.0 {
                    if y > 0.0 { 150.0 } else { 100.0 }
                } else {
                    70.0
                };
            }
        }
        Gray { width: w, height: h, geotransform: gt, data }
    }

    /// The same channel surveyed by a walk whose SLAM distances are `1/scale` of
    /// the true ones; the scans hang from it in metres (the LiDAR's ranges are
    /// true, the odometry's scale is not), the bed 1.5 m under the scanner, the
    /// walls rising 1.5 m a metre, the ground beyond them 14 m up.
    fn survey(scale: f64) -> (PointCloud, DensePath) {
        let mut xyz = Vec::new();
        for i in 0..600 {
            for k in -70..=70 {
                let (x, y) = (i as f64 * 0.5, k as f64 * 0.5);
                let a = y.abs() - half_width(x);
                let z = if a < 0.0 {
                    -1.5
                } else if a < 8.0 {
                    1.5 * a
                } else {
                    14.0
                };
                xyz.push([x / scale, y, z]);
            }
        }
        let walk: Vec<[f64; 3]> = (0..=300).map(|i| [i as f64 / scale, 0.0, 0.0]).collect();
        (PointCloud::from_xyz(xyz), densify(&walk, None, 0.5))
    }

    #[test]
    fn the_footprint_finds_the_scale_the_walk_lacks() {
        let dom = dom();
        for scale in [1.012, 0.992, 0.985] {
            let (map, units) = survey(scale);
            let fp = Footprint::new(&map, &units);
            let found = refine(&fp, &units, |_| [0.0, 0.0], &Warp::similarity(1.0, 0.0, 0.0), &dom);
            assert!(found.applied, "{found:?}");
            assert!((found.scale - scale).abs() < 0.002, "scale {scale}: {found:?}");
            assert!(found.rotation_deg.abs() < 0.1 && found.across_m.abs() <= 0.5, "scale {scale}: {found:?}");
            assert!(found.information_after > found.information_before, "{found:?}");
            // the jackknife's uncertainty covers the scale's error (0.02-0.10 % here,
            // σ 0.12-0.22 %), is not as wide as the search's reach, and not a third
            // of itself (the spread without the jackknife's factor g − 1)
            let sigma = found.scale_sigma.expect("a jackknife over the walk's stretches");
            assert!(sigma > 0.0008 && sigma < 0.004, "scale {scale}: σ {sigma}");
            assert!((found.scale - scale).abs() <= 3.0 * sigma + 1e-4, "scale {scale}: {found:?}");
        }
    }

    #[test]
    fn a_quadratic_surface_has_its_peak_found_and_a_bowl_none() {
        // a paraboloid with its peak at (0.3, −0.2) steps
        let grid: Vec<(i64, i64)> = (-2..=2).flat_map(|a| (-2..=2).map(move |b| (a, b))).collect();
        let surface = |a: f64, b: f64| 1.0 - (a - 0.3).powi(2) - 0.5 * (b + 0.2).powi(2);
        let peak = quadratic_peak(&grid, &grid.iter().map(|&(a, b)| surface(a as f64, b as f64)).collect::<Vec<_>>());
        let peak = peak.expect("a maximum");
        assert!((peak[0] - 0.3).abs() < 1e-9 && (peak[1] + 0.2).abs() < 1e-9, "{peak:?}");
        // a bowl has no maximum
        assert!(
            quadratic_peak(&grid, &grid.iter().map(|&(a, b)| -surface(a as f64, b as f64)).collect::<Vec<_>>())
                .is_none()
        );
    }

    #[test]
    fn a_lateral_offset_of_the_image_is_not_taken_for_a_rotation() {
        // the DOM's channel 2 m to the walk's left of where the map has it (a lit
        // wall as bright as the bed): the offset across takes it, not the rotation
        let mut dom = dom();
        dom.geotransform[3] += 2.0;
        let (map, units) = survey(1.0);
        let fp = Footprint::new(&map, &units);
        let found = refine(&fp, &units, |_| [0.0, 0.0], &Warp::similarity(1.0, 0.0, 0.0), &dom);
        assert!((found.across_m - 2.0).abs() <= 0.5, "{found:?}");
        assert!(found.rotation_deg.abs() < 0.1 && (found.scale - 1.0).abs() < 0.002, "{found:?}");
    }

    #[test]
    fn perturbed_is_a_similarity_about_the_start() {
        let w = Warp {
            nodes: vec![0.0, 0.4, 1.0],
            log_scale: vec![0.1, -0.05],
            heading: vec![0.3, 0.5, 0.2],
            shift: [0.0; 2],
        };
        let xy: Vec<[f64; 2]> = (0..50).map(|i| [i as f64, (i as f64 * 0.2).sin() * 5.0]).collect();
        let frac: Vec<f64> = (0..50).map(|i| i as f64 / 49.0).collect();
        let base = [10.0, -3.0];
        let (s, a) = (1.013, 0.004);
        let before = place(&xy, &frac, &w, base);
        let after = place(&xy, &frac, &perturbed(&w, s, a), base);
        for (p, q) in before.iter().zip(&after) {
            let d = crate::geom::rotate(a, [s * (p[0] - base[0]), s * (p[1] - base[1])]);
            assert!((q[0] - base[0] - d[0]).abs() < 1e-9 && (q[1] - base[1] - d[1]).abs() < 1e-9);
        }
    }
}
