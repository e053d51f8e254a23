//! Cross sections (paper section 3.2.4, Eq. 15–17).
//!
//! At each station along the corrected, smoothed trajectory:
//!
//! 1. **Points**: the units `j−a … j+a` around the station (Eq. 15), `j` the unit
//!    nearest the station. Units here are the Voronoi cells of the smoothed,
//!    densified trajectory (the paper's), so another epoch's points, assigned to the
//!    reference epoch's units, are cut by the same planes.
//! 2. **Projection** onto the plane through the station `t''_j` with normal
//!    `n = t''_{j+a} − t''_{j−a}`. **Erratum, Eq. 16**: the foot of a point `u` on
//!    the plane is `u − α n` with `α = (u − t)·n / ‖n‖²`; the paper divides by `‖n‖`,
//!    which puts the foot off the plane unless `‖n‖ = 1`. The normal is taken
//!    horizontal, so the plane is vertical and a section's `z` is elevation (as
//!    hydraulic sections are drawn); its offset axis points to the left of the
//!    direction of travel.
//! 3. **2-D WEVG** of the projected points (Eq. 12–13 in the plane).
//! 4. **Ordering.** The paper orders wall points by height and ground points by
//!    width, which fails under an overhang (the notch floor and the roof share
//!    widths and heights). Here the smoothed points are gathered into small cells,
//!    the cells joined by their Euclidean minimum spanning tree, and the tree's
//!    longest path is the profile, end to end: it runs along the notch floor, up its
//!    back wall and out along the roof as the surface does.
//! 5. **Densify** the ordered profile by linear interpolation at a fixed step (Eq. 17).
//!
//! Each section keeps its raw projected points and the reconstructed profile, and
//! measures the thalweg, the bed level and width (wall toes from lines fitted to the
//! lower walls) and the flow area below a stated depth above the bed.

use crate::chainage::Chainage;
use crate::params::Params;
use crate::smooth::{WevgParams, wevg_points};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use serde::Serialize;

/// Side of the cells the smoothed section is gathered into before ordering (m).
pub const ORDER_CELL_M: f64 = 0.25;
/// More cells than this are gathered at twice the cell size (the spanning tree is
/// quadratic in cells).
const MAX_CELLS: usize = 4000;
/// A cell of fewer points than this with no other cell within `ISOLATED_M` is an outlier.
const SPARSE_CELL: usize = 3;
const ISOLATED_M: f64 = 2.0;
/// The ordered cells are averaged over this many on each side: the zigzag of the
/// longest path between neighbouring cells of a thick band goes, a corner stays sharp
/// to about a cell.
const SMOOTH_CELLS: usize = 2;
/// Bed: profile within this height of the thalweg (m).
const BED_BAND_M: f64 = 1.0;
/// Walls: the lower wall between these heights above the bed (m) is fitted with a line
/// whose foot at bed level is the toe.
const WALL_FIT_M: (f64, f64) = (1.0, 4.0);

/// Cross-section parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct SectionParams {
    pub spacing_m: f64,
    pub units_a: usize,
    pub stations_m: Vec<f64>,
    /// Eq. 17: spacing of the densified profile (m).
    pub step_m: f64,
    /// Flow area: below this height above the bed (m).
    pub area_depth_m: f64,
    pub wevg: WevgParams,
}

impl From<&Params> for SectionParams {
    fn from(p: &Params) -> Self {
        SectionParams {
            spacing_m: p.section_spacing_m,
            units_a: p.section_units_a,
            stations_m: p.stations_m.clone(),
            step_m: p.section_step_m,
            area_depth_m: p.section_area_depth_m,
            wevg: WevgParams::from(p),
        }
    }
}

/// A station: where a section plane crosses the trajectory, and the plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Station {
    pub station_m: f64,
    /// The trajectory point `t''_j` at the station (site CRS).
    pub centre: [f64; 3],
    /// The plane's horizontal unit normal: the direction of travel.
    pub normal: [f64; 2],
    /// The section's offset axis (horizontal unit vector, left of travel).
    pub axis: [f64; 2],
    /// A station the user named (plotted), not only a regular one.
    pub named: bool,
}

impl Station {
    /// A station at chainage `s` with its plane normal over a chord of `± half_chord_m`.
    pub fn at(path: &Chainage, s: f64, half_chord_m: f64, named: bool) -> Station {
        let normal = path.direction(s, half_chord_m);
        Station { station_m: s, centre: path.at(s), normal, axis: [-normal[1], normal[0]], named }
    }

    /// Signed distance of a point from the plane (m, positive ahead).
    pub fn distance(&self, p: &[f64; 3]) -> f64 {
        (p[0] - self.centre[0]) * self.normal[0] + (p[1] - self.centre[1]) * self.normal[1]
    }

    /// A point's section coordinates `[offset, z]`: its foot on the plane (Eq. 16 with
    /// the erratum, `u − α n`, `α = (u − t)·n/‖n‖²`) measured along the offset axis.
    pub fn project(&self, p: &[f64; 3]) -> [f64; 2] {
        let (dx, dy) = (p[0] - self.centre[0], p[1] - self.centre[1]);
        let alpha = dx * self.normal[0] + dy * self.normal[1]; // ‖n‖ = 1
        let foot = [dx - alpha * self.normal[0], dy - alpha * self.normal[1]];
        [foot[0] * self.axis[0] + foot[1] * self.axis[1], p[2]]
    }

    /// World x, y of a section offset.
    pub fn world(&self, offset: f64) -> [f64; 2] {
        [self.centre[0] + offset * self.axis[0], self.centre[1] + offset * self.axis[1]]
    }
}

/// Half the chord over which a station's plane normal is taken on `path` (a
/// corrected, densified trajectory): the `units_a` units either side of the station
/// (Eq. 15), each as long as the path's own spacing, which carries the correction's
/// scale; at least 0.5 m. One function for `process`, which cuts an epoch's sections,
/// and `compare`, which cuts both epochs by the reference's planes: so the reference's
/// planes are the same in both.
pub fn half_chord_m(path: &Chainage, units_a: usize) -> f64 {
    let spacing = path.length() / path.vertices().len().saturating_sub(1).max(1) as f64;
    (units_a as f64 * spacing).max(0.5)
}

/// The stations along `path`: every `spacing_m` from 0, and the named ones (sorted;
/// a named station on a regular one marks it named), each with its plane normal
/// over [`half_chord_m`]. Also returns the named stations beyond the path, which
/// are not cut.
pub fn stations(path: &Chainage, p: &SectionParams) -> (Vec<Station>, Vec<f64>) {
    let half_chord_m = half_chord_m(path, p.units_a);
    let len = path.length();
    let mut at: Vec<(f64, bool)> =
        (0..=(len / p.spacing_m).floor() as usize).map(|k| (k as f64 * p.spacing_m, false)).collect();
    let mut beyond = Vec::new();
    for &s in &p.stations_m {
        if s > len {
            beyond.push(s);
        } else if let Some(r) = at.iter_mut().find(|r| (r.0 - s).abs() < 1e-6) {
            r.1 = true;
        } else {
            at.push((s, true));
        }
    }
    at.sort_by(|a, b| a.0.total_cmp(&b.0));
    (at.into_iter().map(|(s, named)| Station::at(path, s, half_chord_m, named)).collect(), beyond)
}

/// Measurements of one reconstructed profile (m, m²; `None` where the profile does
/// not reach far enough to tell).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Metrics {
    pub points: usize,
    /// Lowest point of the profile `[offset, z]`.
    pub thalweg: Option<[f64; 2]>,
    /// Bed level: median of the profile within 1 m of the thalweg.
    pub bed_z_m: Option<f64>,
    /// Between the wall toes: lines fitted to each lower wall (1–4 m above the bed),
    /// taken down to the bed level.
    pub bed_width_m: Option<f64>,
    /// The level the flow area is measured below.
    pub area_level_m: Option<f64>,
    pub area_m2: Option<f64>,
}

/// One cross section.
#[derive(Debug, Clone, PartialEq)]
pub struct Section {
    pub station: Station,
    /// The projected points `[offset, z]`.
    pub raw: Vec<[f64; 2]>,
    /// The reconstructed profile, ordered and densified.
    pub profile: Vec<[f64; 2]>,
    pub metrics: Metrics,
}

/// Cuts a section at `station` from candidate points (the caller's units or slab).
pub fn cut(points: impl Iterator<Item = [f64; 3]>, station: &Station, p: &SectionParams) -> Section {
    let raw: Vec<[f64; 2]> = points.map(|q| station.project(&q)).collect();
    let smoothed = wevg_points::<2>(&raw, &p.wevg);
    let profile = densify(&order(&smoothed), p.step_m);
    let metrics = measure(&profile, raw.len(), p.area_depth_m);
    Section { station: *station, raw, profile, metrics }
}

/// Map points grouped by their correction unit (the `unit` attribute).
#[derive(Debug, Clone)]
pub struct Units {
    start: Vec<usize>,
    index: Vec<u32>,
}

impl Units {
    /// Groups point indices by unit (`units[i]` is point `i`'s unit, below `count`).
    pub fn new(units: &[u32], count: usize) -> Units {
        let mut start = vec![0usize; count + 1];
        for &u in units {
            start[u as usize + 1] += 1;
        }
        for j in 0..count {
            start[j + 1] += start[j];
        }
        let mut next = start.clone();
        let mut index = vec![0u32; units.len()];
        for (i, &u) in units.iter().enumerate() {
            index[next[u as usize]] = i as u32;
            next[u as usize] += 1;
        }
        Units { start, index }
    }

    /// The points of units `j − a … j + a` (clamped to the units there are).
    pub fn around(&self, j: usize, a: usize) -> impl Iterator<Item = usize> + '_ {
        let n = self.start.len() - 1;
        let (lo, hi) = (j.saturating_sub(a), (j + a + 1).min(n));
        self.index[self.start[lo]..self.start[hi.max(lo)]].iter().map(|&i| i as usize)
    }
}

/// Each point's unit: the index of its nearest vertex (XY) of the smoothed, densified
/// path. The paper's units come from the low-passed trajectory (Eq. 4–5), whose
/// Voronoi cells are slabs across the channel; a swaying raw path's would not be (its
/// far walls go to the sway's extremes).
pub fn assign_units(xyz: &[[f64; 3]], path: &[[f64; 3]]) -> Vec<u32> {
    let xy: Vec<[f64; 2]> = path.iter().map(|q| [q[0], q[1]]).collect();
    let tree: ImmutableKdTree<f64, 2> = ImmutableKdTree::new_from_slice(&xy).expect("a path has points");
    xyz.par_iter()
        .map(|p| tree.query(&[p[0], p[1]]).nearest_one::<SquaredEuclidean<f64>>().execute().item as u32)
        .collect()
}

/// Sections of one epoch's points: at each station, the units `j ± a` around the
/// vertex `j` of the smoothed, densified `path` nearest the station. Stations run in
/// parallel; the result is in station order.
pub fn cut_epoch(xyz: &[[f64; 3]], path: &[[f64; 3]], stations: &[Station], p: &SectionParams) -> Vec<Section> {
    // (none for an epoch without a trajectory, whose path is empty)
    if stations.is_empty() {
        return Vec::new();
    }
    let groups = Units::new(&assign_units(xyz, path), path.len());
    stations
        .par_iter()
        .map(|st| {
            let j = nearest_xy(path, st.centre);
            cut(groups.around(j, p.units_a).map(|i| xyz[i]), st, p)
        })
        .collect()
}

fn nearest_xy(pts: &[[f64; 3]], q: [f64; 3]) -> usize {
    let d = |p: &[f64; 3]| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
    (0..pts.len()).min_by(|&a, &b| d(&pts[a]).total_cmp(&d(&pts[b]))).unwrap_or(0)
}

/// Orders a smoothed section into a profile: cells' mean points, joined by their
/// Euclidean minimum spanning tree, along the tree's longest path, from the lower
/// offset end; lightly smoothed (a 5-cell mean) to remove the zigzag between cells.
pub fn order(pts: &[[f64; 2]]) -> Vec<[f64; 2]> {
    if pts.len() < 2 {
        return pts.to_vec();
    }
    let mut cell = ORDER_CELL_M;
    let mut cells = gather(pts, cell);
    while cells.len() > MAX_CELLS {
        cell *= 2.0;
        cells = gather(pts, cell);
    }
    let cells = drop_isolated(cells);
    let nodes: Vec<[f64; 2]> = cells.iter().map(|c| c.0).collect();
    if nodes.len() < 2 {
        return nodes;
    }
    let parent = prim(&nodes);
    let mut path = longest_path(&nodes, &parent);
    if nodes[path[0]][0] > nodes[*path.last().unwrap()][0] {
        path.reverse();
    }
    let line: Vec<[f64; 2]> = path.iter().map(|&i| nodes[i]).collect();
    // a mean over ± SMOOTH_CELLS cells, narrowing at the ends so they stay put
    (0..line.len())
        .map(|i| {
            let h = SMOOTH_CELLS.min(i).min(line.len() - 1 - i);
            let win = &line[i - h..=i + h];
            std::array::from_fn(|a| win.iter().map(|p| p[a]).sum::<f64>() / win.len() as f64)
        })
        .collect()
}

/// Mean point and count of each occupied cell, in cell order.
fn gather(pts: &[[f64; 2]], cell: f64) -> Vec<([f64; 2], usize)> {
    let mut keyed: Vec<((i64, i64), usize)> = pts
        .iter()
        .enumerate()
        .map(|(i, p)| (((p[0] / cell).floor() as i64, (p[1] / cell).floor() as i64), i))
        .collect();
    keyed.sort_unstable();
    let mut out: Vec<([f64; 2], usize)> = Vec::new();
    let mut k = 0;
    while k < keyed.len() {
        let key = keyed[k].0;
        let (mut sum, mut n) = ([0.0; 2], 0usize);
        while k < keyed.len() && keyed[k].0 == key {
            let p = pts[keyed[k].1];
            sum = [sum[0] + p[0], sum[1] + p[1]];
            n += 1;
            k += 1;
        }
        out.push(([sum[0] / n as f64, sum[1] / n as f64], n));
    }
    out
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// Cells with few points and nothing near are stray returns, not surface.
fn drop_isolated(cells: Vec<([f64; 2], usize)>) -> Vec<([f64; 2], usize)> {
    let keep: Vec<bool> = (0..cells.len())
        .into_par_iter()
        .map(|i| {
            cells[i].1 >= SPARSE_CELL
                || cells.iter().enumerate().any(|(j, c)| j != i && dist2(c.0, cells[i].0) <= ISOLATED_M * ISOLATED_M)
        })
        .collect();
    cells.into_iter().zip(keep).filter(|(_, k)| *k).map(|(c, _)| c).collect()
}

/// Prim's algorithm on the complete graph: each node's parent in the minimum spanning
/// tree rooted at node 0 (`usize::MAX` for the root).
fn prim(nodes: &[[f64; 2]]) -> Vec<usize> {
    let n = nodes.len();
    let mut in_tree = vec![false; n];
    let mut best = vec![f64::INFINITY; n];
    let mut parent = vec![usize::MAX; n];
    best[0] = 0.0;
    for _ in 0..n {
        let mut u = usize::MAX;
        for v in 0..n {
            if !in_tree[v] && (u == usize::MAX || best[v] < best[u]) {
                u = v;
            }
        }
        in_tree[u] = true;
        for v in 0..n {
            if !in_tree[v] {
                let d = dist2(nodes[u], nodes[v]);
                if d < best[v] {
                    best[v] = d;
                    parent[v] = u;
                }
            }
        }
    }
    parent
}

/// The longest path of a tree (given by parents), as node indices.
fn longest_path(nodes: &[[f64; 2]], parent: &[usize]) -> Vec<usize> {
    let n = nodes.len();
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (v, &p) in parent.iter().enumerate() {
        if p != usize::MAX {
            adj[v].push(p);
            adj[p].push(v);
        }
    }
    // distances and parents from a source, by an explicit stack
    let walk = |src: usize| {
        let mut dist = vec![f64::NAN; n];
        let mut from = vec![usize::MAX; n];
        dist[src] = 0.0;
        let mut stack = vec![src];
        while let Some(u) = stack.pop() {
            for &v in &adj[u] {
                if dist[v].is_nan() {
                    dist[v] = dist[u] + dist2(nodes[u], nodes[v]).sqrt();
                    from[v] = u;
                    stack.push(v);
                }
            }
        }
        let far = (0..n).max_by(|&a, &b| dist[a].total_cmp(&dist[b]).then(b.cmp(&a))).unwrap();
        (far, from)
    };
    let (a, _) = walk(0);
    let (b, from) = walk(a);
    let mut path = vec![b];
    while *path.last().unwrap() != a {
        path.push(from[*path.last().unwrap()]);
    }
    path
}

/// Eq. 17: the polyline resampled by linear interpolation every `step` along it
/// (its ends kept).
pub fn densify(line: &[[f64; 2]], step: f64) -> Vec<[f64; 2]> {
    if line.len() < 2 {
        return line.to_vec();
    }
    let mut out = vec![line[0]];
    let mut carry = 0.0; // length since the last emitted point
    for w in line.windows(2) {
        let len = dist2(w[0], w[1]).sqrt();
        let mut at = step - carry;
        while at < len {
            let f = at / len;
            out.push([w[0][0] + f * (w[1][0] - w[0][0]), w[0][1] + f * (w[1][1] - w[0][1])]);
            at += step;
        }
        carry = len - (at - step);
    }
    let last = *line.last().unwrap();
    if dist2(*out.last().unwrap(), last) > 1e-12 {
        out.push(last);
    }
    out
}

/// Thalweg, bed level and width, and flow area of an ordered profile.
pub fn measure(profile: &[[f64; 2]], points: usize, area_depth_m: f64) -> Metrics {
    let mut m = Metrics { points, thalweg: None, bed_z_m: None, bed_width_m: None, area_level_m: None, area_m2: None };
    let Some(t) = (0..profile.len()).min_by(|&a, &b| profile[a][1].total_cmp(&profile[b][1])) else {
        return m;
    };
    m.thalweg = Some(profile[t]);
    let bed_z =
        crate::geom::median(profile.iter().map(|p| p[1]).filter(|z| *z <= profile[t][1] + BED_BAND_M).collect());
    m.bed_z_m = Some(bed_z);
    let toe = |dir: isize| wall_toe(profile, t, dir, bed_z);
    if let (Some(l), Some(r)) = (toe(-1), toe(1)) {
        m.bed_width_m = Some(r - l).filter(|w| *w > 0.0);
    }
    let level = bed_z + area_depth_m;
    m.area_level_m = Some(level);
    m.area_m2 = area_below(profile, t, level);
    m
}

/// The toe of the wall on one side of the thalweg (`dir` −1 towards lower offsets):
/// walking out from the thalweg to where the profile first rises above the fitted
/// band, the run of profile just before it within the band is the lower wall.
fn wall_toe(profile: &[[f64; 2]], from: usize, dir: isize, bed_z: f64) -> Option<f64> {
    let (lo, hi) = (bed_z + WALL_FIT_M.0, bed_z + WALL_FIT_M.1);
    let mut i = from as isize;
    let inside = |i: isize| i >= 0 && (i as usize) < profile.len();
    while inside(i) && profile[i as usize][1] <= hi {
        i += dir;
    }
    if !inside(i) {
        return None;
    }
    let mut run = Vec::new();
    let mut k = i - dir;
    while inside(k) && profile[k as usize][1] >= lo && profile[k as usize][1] <= hi {
        run.push(profile[k as usize]);
        k -= dir;
    }
    if run.len() < 5 {
        return None;
    }
    // offset as a line in z (walls are steep), taken down to the bed
    let n = run.len() as f64;
    let (mz, mo) = (run.iter().map(|p| p[1]).sum::<f64>() / n, run.iter().map(|p| p[0]).sum::<f64>() / n);
    let szz: f64 = run.iter().map(|p| (p[1] - mz).powi(2)).sum();
    let szo: f64 = run.iter().map(|p| (p[1] - mz) * (p[0] - mo)).sum();
    if szz <= 1e-9 {
        return None;
    }
    Some(mo + szo / szz * (bed_z - mz))
}

/// Area between the profile and the level `z`: the part of the profile around the
/// thalweg `t` that lies below the level, closed along the level (shoelace, so a
/// notch under the level counts as the open space it is). `None` when the profile
/// ends below the level on either side.
pub fn area_below(profile: &[[f64; 2]], t: usize, level: f64) -> Option<f64> {
    let crossing = |dir: isize| -> Option<(usize, [f64; 2])> {
        let mut i = t as isize;
        loop {
            let j = i + dir;
            if j < 0 || j as usize >= profile.len() {
                return None;
            }
            let (a, b) = (profile[i as usize], profile[j as usize]);
            if b[1] >= level {
                let f = if b[1] > a[1] { (level - a[1]) / (b[1] - a[1]) } else { 1.0 };
                return Some((i as usize, [a[0] + f * (b[0] - a[0]), level]));
            }
            i = j;
        }
    };
    let (li, lp) = crossing(-1)?;
    let (ri, rp) = crossing(1)?;
    let mut poly = vec![lp];
    poly.extend_from_slice(&profile[li..=ri]);
    poly.push(rp);
    let twice: f64 = (0..poly.len())
        .map(|k| {
            let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum();
    Some(twice.abs() / 2.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A trapezoid channel: bed 10 m wide at z 0, walls at 60° up to 12 m, and a
    /// 3 m deep, 2 m high notch under the right wall.
    fn channel(notch: bool) -> Vec<[f64; 2]> {
        let cot = 1.0 / 60f64.to_radians().tan();
        let mut v = vec![[-5.0 - 12.0 * cot, 12.0], [-5.0, 0.0]];
        if notch {
            v.extend([[8.0, 0.0], [8.0, 2.0], [5.0 + 2.0 * cot, 2.0]]);
        } else {
            v.push([5.0, 0.0]);
        }
        v.push([5.0 + 12.0 * cot, 12.0]);
        v
    }

    /// Points along a polyline every `step`, jittered deterministically by `noise`.
    fn sample(line: &[[f64; 2]], step: f64, noise: f64) -> Vec<[f64; 2]> {
        let mut out = Vec::new();
        let mut k = 0u64;
        for w in line.windows(2) {
            let len = dist2(w[0], w[1]).sqrt();
            let (nx, nz) = ((w[1][1] - w[0][1]) / len, -(w[1][0] - w[0][0]) / len);
            let steps = (len / step) as usize;
            for i in 0..steps {
                k = k.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let e = noise * (((k >> 33) as f64 / (1u64 << 31) as f64) * 2.0 - 1.0);
                let f = i as f64 / steps as f64;
                out.push([w[0][0] + f * (w[1][0] - w[0][0]) + e * nx, w[0][1] + f * (w[1][1] - w[0][1]) + e * nz]);
            }
        }
        out
    }

    /// The chord follows the path's own spacing (the correction's scale), so an
    /// epoch's planes are the same whoever cuts them.
    #[test]
    fn the_half_chord_is_the_units_of_the_path() {
        for (spacing, a, want) in [(0.43, 2, 0.86), (0.545, 3, 1.635), (0.1, 2, 0.5)] {
            let path: Vec<[f64; 3]> = (0..200).map(|i| [i as f64 * spacing, 0.0, 0.0]).collect();
            let got = half_chord_m(&Chainage::new(&path), a);
            assert!((got - want).abs() < 1e-9, "spacing {spacing}, a {a}: {got} against {want}");
        }
    }

    #[test]
    fn projection_puts_points_on_the_plane() {
        // Eq. 16 erratum: with a non-unit normal, α must divide by ‖n‖²
        let st =
            Station { station_m: 0.0, centre: [10.0, 20.0, 5.0], normal: [0.6, 0.8], axis: [-0.8, 0.6], named: false };
        let p = [10.0 + 3.0 * 0.6 - 2.0 * 0.8, 20.0 + 3.0 * 0.8 + 2.0 * 0.6, 7.0];
        assert!((st.distance(&p) - 3.0).abs() < 1e-12);
        let [o, z] = st.project(&p);
        assert!((o - 2.0).abs() < 1e-12 && z == 7.0);
        let w = st.world(o);
        assert!(st.distance(&[w[0], w[1], 0.0]).abs() < 1e-12);
    }

    #[test]
    fn area_and_width_of_a_known_trapezoid() {
        let p = SectionParams {
            spacing_m: 10.0,
            units_a: 2,
            stations_m: vec![],
            step_m: 0.1,
            area_depth_m: 5.0,
            wevg: WevgParams { density_k: 8, half_voxel: 8 },
        };
        let cot = 1.0 / 60f64.to_radians().tan();
        // shuffled so the order has to be found
        let mut pts = sample(&channel(false), 0.05, 0.03);
        let n = pts.len();
        for i in 0..n {
            pts.swap(i, (i * 7919) % n);
        }
        let st = Station { station_m: 0.0, centre: [0.0; 3], normal: [1.0, 0.0], axis: [0.0, 1.0], named: false };
        let sec = cut(pts.iter().map(|q| [0.0, q[0], q[1]]), &st, &p);
        let m = sec.metrics;
        let true_area = 5.0 * (10.0 + 5.0 * cot); // trapezoid of depth 5
        assert!((m.area_m2.unwrap() - true_area).abs() / true_area < 0.02, "{m:?} vs {true_area}");
        assert!((m.bed_width_m.unwrap() - 10.0).abs() < 0.1, "{m:?}");
        assert!(m.bed_z_m.unwrap().abs() < 0.03);
        // ordered from the lower-offset end, monotone in arc length, evenly spaced
        assert!(sec.profile[0][0] < sec.profile.last().unwrap()[0]);
        for w in sec.profile.windows(2) {
            assert!(dist2(w[0], w[1]).sqrt() <= 0.1 + 1e-9);
        }
    }

    #[test]
    fn a_notch_is_followed_and_counted_as_open_space() {
        let cot = 1.0 / 60f64.to_radians().tan();
        let pts = sample(&channel(true), 0.05, 0.0);
        let prof = densify(&order(&pts), 0.1);
        let m = measure(&prof, pts.len(), 5.0);
        // the trapezoid's area plus the notch behind the right toe (the notch is 3 m deep
        // at the floor; its roof joins the wall at 2 m, so the wall's toe is 2·cot further out)
        let notch = 2.0 * (3.0 - 2.0 * cot) + 0.5 * 2.0 * (2.0 * cot);
        let true_area = 5.0 * (10.0 + 5.0 * cot) + notch;
        assert!((m.area_m2.unwrap() - true_area).abs() / true_area < 0.02, "{m:?} vs {true_area}");
        // the profile visits the notch's back wall
        assert!(prof.iter().any(|p| (p[0] - 8.0).abs() < 0.15 && p[1] > 0.5 && p[1] < 1.5));
    }

    #[test]
    fn densify_keeps_ends_and_spacing() {
        let d = densify(&[[0.0, 0.0], [1.0, 0.0], [1.0, 0.55]], 0.25);
        assert_eq!(d.len(), 8);
        assert_eq!(d[4], [1.0, 0.0]);
        assert_eq!(*d.last().unwrap(), [1.0, 0.55]);
    }

    #[test]
    fn units_group_points() {
        let u = Units::new(&[2, 0, 2, 1, 4], 5);
        let mut got: Vec<usize> = u.around(1, 1).collect();
        got.sort();
        assert_eq!(got, vec![0, 1, 2, 3]);
        assert_eq!(u.around(2, 0).collect::<Vec<_>>(), vec![0, 2]);
        assert_eq!(u.around(4, 0).collect::<Vec<_>>(), vec![4]);
        assert_eq!(u.around(0, 10).count(), 5);
    }
}
