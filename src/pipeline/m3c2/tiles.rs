//! M3C2 on clouds larger than memory: the clouds are streamed once each and
//! spilled to scratch files tile by tile (a square grid over the core points, each
//! tile taking every point within reach of it: the larger of the normal radius and
//! the cylinder's half diagonal). The tiles are then measured one at a time, each
//! with the two clouds' points of that tile alone in memory.
//!
//! A core point finds in its tile every point it would find in the whole clouds,
//! in the same f32 coordinates (one origin for all tiles), so the distances are the
//! in-memory run's; only the order the neighbours' sums run in may differ.

use super::Source;
use crate::change::m3c2::{CoreChange, Indexed, M3c2Params, origin_of};
use crate::io::las::EachBatch;
use crate::io::{IoError, Result};
use std::collections::HashMap;
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};

/// At most this many tiles (two scratch files each, one cloud's open at a time).
const MAX_TILES: usize = 400;
/// Points read from a LAS/LAZ at a time while spilling.
const BATCH: usize = 1 << 20;
/// Added to the reach so that an f32 rounding at its edge stays inside a tile.
const MARGIN_M: f64 = 0.01;

/// A square grid of tiles over an XY extent, each tile taking the points within
/// `halo` of it.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    origin: [f64; 2],
    size: f64,
    nx: usize,
    ny: usize,
    halo: f64,
}

impl Grid {
    /// Tiles of `size` over `lo..hi`, grown until there are at most `max_tiles`.
    pub fn new(lo: [f64; 2], hi: [f64; 2], size: f64, halo: f64, max_tiles: usize) -> Grid {
        let mut size = size.max(1e-3);
        let count = |s: f64, k: usize| (((hi[k] - lo[k]) / s).floor() as usize + 1).max(1);
        while count(size, 0) * count(size, 1) > max_tiles.max(1) {
            size *= 1.25;
        }
        Grid { origin: lo, size, nx: count(size, 0), ny: count(size, 1), halo }
    }

    pub fn len(&self) -> usize {
        self.nx * self.ny
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The tile (x, y) lies in, the grid's edge tiles taking what lies beyond.
    pub fn own(&self, x: f64, y: f64) -> usize {
        let i = |v: f64, k: usize, n: usize| (((v - self.origin[k]) / self.size).floor().max(0.0) as usize).min(n - 1);
        i(y, 1, self.ny) * self.nx + i(x, 0, self.nx)
    }

    /// Every tile whose extent grown by the halo holds (x, y), into `out`.
    pub fn covering(&self, x: f64, y: f64, out: &mut Vec<usize>) {
        out.clear();
        let range = |v: f64, k: usize, n: usize| {
            let a = ((v - self.origin[k] - self.halo) / self.size).floor();
            let b = ((v - self.origin[k] + self.halo) / self.size).floor();
            (b >= 0.0 && a <= (n - 1) as f64).then(|| (a.max(0.0) as usize, (b as usize).min(n - 1)))
        };
        let (Some((x0, x1)), Some((y0, y1))) = (range(x, 0, self.nx), range(y, 1, self.ny)) else {
            return;
        };
        for j in y0..=y1 {
            for i in x0..=x1 {
                out.push(j * self.nx + i);
            }
        }
    }
}

/// Where the core points come from in a tiled run.
pub enum TiledCores {
    Given(Vec<[f64; 3]>),
    /// One reference point per cube of this size, as [`crate::change::m3c2::core_points`].
    Spacing(f64),
}

/// What a tiled run is asked, beyond the clouds.
pub struct TiledJob<'a> {
    pub facing: &'a (dyn Fn([f64; 3]) -> [f64; 3] + Sync),
    pub normal_radii: &'a [f64],
    pub params: &'a M3c2Params,
    /// About how many points (both clouds) one tile holds.
    pub tile_points: usize,
    /// Where the scratch files go (a folder of their own is made in it and removed).
    pub scratch: &'a Path,
}

/// One cloud's points, tile by tile, in scratch files.
struct Spilled {
    files: Vec<PathBuf>,
    counts: Vec<u64>,
}

/// Streams `source` once, writing each point to every tile that takes it; `also`
/// sees every batch in file order.
fn spill(source: &Source, grid: &Grid, dir: &Path, tag: &str, also: &mut EachBatch) -> Result<Spilled> {
    let files: Vec<PathBuf> = (0..grid.len()).map(|k| dir.join(format!("{tag}-{k}.xyz"))).collect();
    let mut writers = files
        .iter()
        .map(|f| std::fs::File::create(f).map(|w| BufWriter::with_capacity(1 << 16, w)).map_err(|e| IoError::os(f, e)))
        .collect::<Result<Vec<_>>>()?;
    let mut counts = vec![0u64; grid.len()];
    let mut near = Vec::with_capacity(4);
    source.each_batch(BATCH, &mut |batch| {
        also(batch)?;
        for p in batch {
            grid.covering(p[0], p[1], &mut near);
            let mut rec = [0u8; 24];
            for (a, v) in p.iter().enumerate() {
                rec[8 * a..8 * a + 8].copy_from_slice(&v.to_le_bytes());
            }
            for &k in &near {
                writers[k].write_all(&rec).map_err(|e| IoError::os(&files[k], e))?;
                counts[k] += 1;
            }
        }
        Ok(())
    })?;
    for (w, f) in writers.iter_mut().zip(&files) {
        w.flush().map_err(|e| IoError::os(f, e))?;
    }
    Ok(Spilled { files, counts })
}

/// A tile's points back from its scratch file.
fn read_tile(path: &Path) -> Result<Vec<[f64; 3]>> {
    let mut bytes = Vec::new();
    std::fs::File::open(path).and_then(|mut f| f.read_to_end(&mut bytes)).map_err(|e| IoError::os(path, e))?;
    let f = |b: &[u8]| f64::from_le_bytes(b.try_into().expect("8 bytes"));
    Ok(bytes.chunks_exact(24).map(|r| [f(&r[0..8]), f(&r[8..16]), f(&r[16..24])]).collect())
}

/// The tile edge that puts about `tile_points` points (both clouds) in a tile
/// grown by `halo`, at the clouds' mean density over their extent.
fn tile_size(a: &Source, b: &Source, halo: f64, tile_points: usize) -> f64 {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for s in [a, b] {
        if let Some(bb) = s.bounds() {
            for k in 0..2 {
                lo[k] = lo[k].min(bb.min[k]);
                hi[k] = hi[k].max(bb.max[k]);
            }
        }
    }
    let area = ((hi[0] - lo[0]) * (hi[1] - lo[1])).max(1.0);
    let density = (a.points() + b.points()) as f64 / area;
    let grown = (tile_points as f64 / density.max(1e-9)).sqrt();
    // a tile narrower than its halo would hold mostly other tiles' points
    (grown - 2.0 * halo).max(4.0 * halo)
}

/// M3C2 of `b` against the reference `a`, tile by tile; results in the order of
/// the core points (given, or as `core_points` orders the thinned reference).
pub fn m3c2_tiled(
    a: &Source,
    b: &Source,
    cores: TiledCores,
    job: &TiledJob,
    progress: &dyn Fn(&str),
) -> Result<Vec<CoreChange>> {
    let p = job.params;
    let max_radius = job.normal_radii.iter().copied().fold(0.0, f64::max);
    let halo = max_radius.max(p.cylinder_radius_m.hypot(p.max_distance_m)) + MARGIN_M;
    let extent = match &cores {
        TiledCores::Given(c) => c.iter().fold(([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]), |(lo, hi), q| {
            ([lo[0].min(q[0]), lo[1].min(q[1])], [hi[0].max(q[0]), hi[1].max(q[1])])
        }),
        TiledCores::Spacing(_) => {
            let bb = a.bounds().expect("a cloud with points has bounds");
            ([bb.min[0], bb.min[1]], [bb.max[0], bb.max[1]])
        }
    };
    let grid = Grid::new(extent.0, extent.1, tile_size(a, b, halo, job.tile_points), halo, MAX_TILES);
    let scratch = tempfile::Builder::new()
        .prefix(".ascdams-m3c2-")
        .tempdir_in(job.scratch)
        .map_err(|e| IoError::os(job.scratch, e))?;

    // the reference, thinned to its core points on the way where they come from it:
    // the first point of each cube in file order, as core_points takes it
    progress(&format!("M3C2: spilling {} into {} tiles of {:.0} m", a.path().display(), grid.len(), grid.size));
    let mut firsts: HashMap<(i64, i64, i64), [f64; 3]> = HashMap::new();
    let spacing = match cores {
        TiledCores::Spacing(s) => Some(s),
        TiledCores::Given(_) => None,
    };
    let (lo, hi) = extent;
    let sa = spill(a, &grid, scratch.path(), "a", &mut |batch| {
        let Some(s) = spacing else { return Ok(()) };
        for q in batch {
            // a point beyond the header's bounds would have no tile to be measured in
            if q[0] < lo[0] - MARGIN_M || q[0] > hi[0] + MARGIN_M || q[1] < lo[1] - MARGIN_M || q[1] > hi[1] + MARGIN_M
            {
                return Err(IoError::content(
                    a.path(),
                    format!(
                        "a point at ({:.3}, {:.3}) lies outside the header's bounds: rewrite the file (`pdal translate`) so its header holds its points",
                        q[0], q[1]
                    ),
                ));
            }
            let key = ((q[0] / s).floor() as i64, (q[1] / s).floor() as i64, (q[2] / s).floor() as i64);
            firsts.entry(key).or_insert(*q);
        }
        Ok(())
    })?;
    progress(&format!("M3C2: spilling {} into {} tiles", b.path().display(), grid.len()));
    let sb = spill(b, &grid, scratch.path(), "b", &mut |_| Ok(()))?;
    let cores: Vec<[f64; 3]> = match cores {
        TiledCores::Given(c) => c,
        TiledCores::Spacing(_) => {
            let mut keyed: Vec<_> = firsts.into_iter().collect();
            keyed.sort_unstable_by_key(|k| k.0);
            keyed.into_iter().map(|(_, q)| q).collect()
        }
    };

    let mut by_tile = vec![Vec::new(); grid.len()];
    for (i, c) in cores.iter().enumerate() {
        by_tile[grid.own(c[0], c[1])].push(i);
    }
    let origin = origin_of(&cores);
    let busy: Vec<usize> = (0..grid.len()).filter(|&k| !by_tile[k].is_empty()).collect();
    let mut out: Vec<Option<CoreChange>> = vec![None; cores.len()];
    crate::progress::begin(cores.len());
    for (n, &k) in busy.iter().enumerate() {
        progress(&format!(
            "M3C2 tile {} of {}: {} + {} points, {} core points",
            n + 1,
            busy.len(),
            sa.counts[k],
            sb.counts[k],
            by_tile[k].len()
        ));
        let (ta, tb) = (read_tile(&sa.files[k])?, read_tile(&sb.files[k])?);
        let tile_cores: Vec<[f64; 3]> = by_tile[k].iter().map(|&i| cores[i]).collect();
        let pair = Indexed::new(&ta, &tb, origin);
        drop((ta, tb));
        for (&i, r) in by_tile[k].iter().zip(pair.measure(&tile_cores, job.facing, job.normal_radii, p)) {
            out[i] = Some(r);
        }
    }
    crate::progress::end();
    Ok(out.into_iter().map(|r| r.expect("every core point has a tile")).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_take_their_halo_and_every_point_has_its_own() {
        let g = Grid::new([0.0, 0.0], [25.0, 9.0], 10.0, 1.0, 100);
        assert_eq!((g.nx, g.ny, g.len()), (3, 1, 3));
        let mut near = Vec::new();
        g.covering(5.0, 5.0, &mut near);
        assert_eq!(near, vec![0]);
        g.covering(10.5, 5.0, &mut near);
        assert_eq!(near, vec![0, 1], "within the halo of tile 0's edge");
        g.covering(-0.5, 5.0, &mut near);
        assert_eq!(near, vec![0], "beyond the grid, within the halo");
        g.covering(-1.5, 5.0, &mut near);
        assert!(near.is_empty(), "beyond the halo");
        assert_eq!(g.own(-3.0, 50.0), 0);
        assert_eq!(g.own(29.0, 5.0), 2);
        // a grid of too many tiles grows its tiles
        let big = Grid::new([0.0, 0.0], [1000.0, 1000.0], 1.0, 0.1, 400);
        assert!(big.len() <= 400 && big.size > 1.0);
    }
}
