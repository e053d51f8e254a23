//! `ascdams m3c2 REFERENCE COMPARED` (contract section 2.1): M3C2 between any two
//! georeferenced clouds. The stage is `change::m3c2`; reading the clouds, the core
//! points and the orientation, and writing the CSV or LAZ, happen here. Clouds of
//! more points than [`M3c2Job::max_points`] are measured tile by tile ([`tiles`]).

pub mod tiles;

use crate::change::m3c2::{CoreChange, M3c2Params, core_points, m3c2_multiscale};
use crate::cloud::{Bounds, PointCloud};
use crate::io::las::{EachBatch, Fields, LasWriteOptions, read_las_fields, stream_xyz, summarize_las, write_las};
use crate::io::{self, IoError, atomic, extension, raster::same_crs};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Where the core points come from.
#[derive(Debug, Clone)]
pub enum Cores {
    File(PathBuf),
    /// One reference point per cube of this size (m).
    Spacing(f64),
}

/// Which way the normals face.
#[derive(Debug, Clone, PartialEq)]
pub enum Orient {
    /// Along +z (py4dgeo's and CloudCompare's default).
    Up,
    /// Towards a point.
    Point([f64; 3]),
    /// Towards the nearest keyframe of a trajectory (a walked or flown path).
    Trajectory(PathBuf),
}

impl Orient {
    /// `up` (or `+z`), `X,Y,Z`, or `trajectory:FILE`.
    pub fn parse(s: &str) -> Result<Orient, String> {
        let s = s.trim();
        if s.eq_ignore_ascii_case("up") || s == "+z" {
            return Ok(Orient::Up);
        }
        if let Some(f) = s.strip_prefix("trajectory:") {
            return Ok(Orient::Trajectory(PathBuf::from(f)));
        }
        let v: Vec<f64> = s.split(',').filter_map(|t| t.trim().parse().ok()).collect();
        match v[..] {
            [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(Orient::Point([x, y, z])),
            _ => Err(format!("--orient takes up, X,Y,Z or trajectory:FILE, not '{s}'")),
        }
    }
}

/// What `ascdams m3c2` is asked.
#[derive(Debug, Clone)]
pub struct M3c2Job {
    pub reference: PathBuf,
    pub compared: PathBuf,
    pub cores: Cores,
    /// One radius, or several: the normal at each core point is taken on the one
    /// where the reference is flattest.
    pub normal_radii: Vec<f64>,
    pub cylinder_radius_m: f64,
    pub cylinder_half_length_m: f64,
    pub registration_error_m: f64,
    pub orient: Orient,
    /// `.csv` or `.laz` / `.las`.
    pub out: PathBuf,
    /// Clouds of more points than this (both together) are measured tile by tile,
    /// each tile with about this many points in memory.
    pub max_points: usize,
}

/// [`M3c2Job::max_points`] unless told otherwise: about 1.4 GB of clouds, trees
/// and results in memory (70 bytes a point: 701 MB at 5 M + 5 M points and 500 k
/// core points, `benches/m3c2_cli.sh`). Tiles are no slower: the same bench tile
/// by tile at 0.5–9 M points a tile took 11.3–13.3 s against 14.2 s in one piece.
pub const DEFAULT_MAX_POINTS: usize = 20_000_000;

/// A cloud to measure: a LAS/LAZ file, read when needed (streamed when tiled), or
/// a PCD or text cloud, read whole.
pub enum Source {
    Las { path: PathBuf, points: u64, bounds: Option<Bounds>, crs: Option<String> },
    Memory { path: PathBuf, xyz: Vec<[f64; 3]> },
}

impl Source {
    /// A LAS/LAZ file by its header; any other cloud read whole.
    pub fn open(path: &Path) -> Result<Source, IoError> {
        match extension(path).as_str() {
            "las" | "laz" => {
                let s = summarize_las(path)?;
                let crs = s.crs_wkt.filter(|w| !w.is_empty());
                Ok(Source::Las { path: path.into(), points: s.points, bounds: s.bounds, crs })
            }
            _ => Ok(Source::Memory { path: path.into(), xyz: read_cloud(path)?.0 }),
        }
    }

    pub fn path(&self) -> &Path {
        match self {
            Source::Las { path, .. } | Source::Memory { path, .. } => path,
        }
    }

    pub fn points(&self) -> u64 {
        match self {
            Source::Las { points, .. } => *points,
            Source::Memory { xyz, .. } => xyz.len() as u64,
        }
    }

    /// The CRS the file records (LAS/LAZ only).
    pub fn crs(&self) -> Option<&str> {
        match self {
            Source::Las { crs, .. } => crs.as_deref(),
            Source::Memory { .. } => None,
        }
    }

    /// The header's bounds of a LAS/LAZ, the points' of any other cloud.
    pub fn bounds(&self) -> Option<Bounds> {
        match self {
            Source::Las { bounds, .. } => *bounds,
            Source::Memory { xyz, .. } => (!xyz.is_empty()).then(|| bounds_of(xyz)),
        }
    }

    /// The points, `batch` at a time, in file order.
    pub fn each_batch(&self, batch: usize, each: &mut EachBatch) -> Result<(), IoError> {
        match self {
            Source::Las { path, .. } => stream_xyz(path, batch, each),
            Source::Memory { xyz, .. } => xyz.chunks(batch.max(1)).try_for_each(each),
        }
    }

    /// Every point, in memory.
    pub fn into_xyz(self) -> Result<Vec<[f64; 3]>, IoError> {
        match self {
            Source::Las { path, .. } => Ok(read_las_fields(&path, Fields::XYZ)?.cloud.xyz),
            Source::Memory { xyz, .. } => Ok(xyz),
        }
    }
}

/// The smallest box holding `pts` (not empty).
fn bounds_of(pts: &[[f64; 3]]) -> Bounds {
    let (min, max) = pts.iter().fold(([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]), |(lo, hi), p| {
        (std::array::from_fn(|k| lo[k].min(p[k])), std::array::from_fn(|k| hi[k].max(p[k])))
    });
    Bounds { min, max }
}

/// What `m3c2` found, in numbers.
#[derive(Debug, Clone)]
pub struct M3c2Summary {
    pub cores: usize,
    pub defined: usize,
    pub significant: usize,
    pub median_distance_m: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum M3c2Error {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error("{0}")]
    Usage(String),
}

/// A cloud of any supported kind, and its CRS where the format records one.
fn read_cloud(path: &Path) -> Result<(Vec<[f64; 3]>, Option<String>), IoError> {
    match extension(path).as_str() {
        "las" | "laz" => {
            let f = read_las_fields(path, Fields::XYZ)?;
            Ok((f.cloud.xyz, f.crs_wkt.filter(|w| !w.is_empty())))
        }
        "pcd" => Ok((io::read_map(path)?.xyz, None)),
        _ => Ok((io::text::read_xyz(path)?, None)),
    }
}

fn usage(s: impl Into<String>) -> M3c2Error {
    M3c2Error::Usage(s.into())
}

/// Runs M3C2 as `ascdams m3c2` does and writes `job.out`; `progress` is told each
/// step of a tiled run.
pub fn run_m3c2(job: &M3c2Job, progress: &dyn Fn(&str)) -> Result<M3c2Summary, M3c2Error> {
    let positive = |v: f64, what: &str| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(usage(format!("{what} must be a positive number of metres, found {v}")))
        }
    };
    if job.normal_radii.is_empty() {
        return Err(usage("--normal-radius needs at least one radius"));
    }
    for r in &job.normal_radii {
        positive(*r, "--normal-radius")?;
    }
    positive(job.cylinder_radius_m, "--cyl-radius")?;
    positive(job.cylinder_half_length_m, "--cyl-halflen")?;
    if !(job.registration_error_m.is_finite() && job.registration_error_m >= 0.0) {
        return Err(usage(format!("--reg-error must be 0 m or more, found {}", job.registration_error_m)));
    }
    let kind = extension(&job.out);
    if !matches!(kind.as_str(), "csv" | "laz" | "las") {
        return Err(usage(format!("--out {} must end in .csv, .laz or .las", job.out.display())));
    }
    let (a, b) = (Source::open(&job.reference)?, Source::open(&job.compared)?);
    for src in [&a, &b] {
        if src.points() == 0 {
            return Err(IoError::content(src.path(), "the cloud has no points").into());
        }
    }
    if let (Some(x), Some(y)) = (a.crs(), b.crs())
        && !same_crs(x, y)
    {
        return Err(usage(format!(
            "{} and {} are in different CRSs: reproject one onto the other's (`pdal translate … --filters.reprojection.out_srs=…`)",
            job.reference.display(),
            job.compared.display()
        )));
    }
    let crs_a = a.crs().map(str::to_string);
    let given = match &job.cores {
        Cores::File(p) => {
            let (c, crs_c) = read_cloud(p)?;
            if let (Some(x), Some(y)) = (&crs_a, &crs_c)
                && !same_crs(x, y)
            {
                return Err(usage(format!(
                    "the core points {} are not in {}'s CRS",
                    p.display(),
                    job.reference.display()
                )));
            }
            if c.is_empty() {
                return Err(IoError::content(p, "no core points").into());
            }
            Some(c)
        }
        Cores::Spacing(s) => {
            positive(*s, "--core-spacing")?;
            None
        }
    };
    let tiled = a.points() + b.points() > job.max_points as u64;
    // core points that lie outside both clouds (beyond a cylinder's reach of their
    // bounds) are a mistake of frame or file, not change to measure
    if let Some(cores) = &given {
        let reach = job.cylinder_half_length_m.max(job.cylinder_radius_m);
        let boxes: Vec<Bounds> = [&a, &b].iter().filter_map(|s| s.bounds()).collect();
        let inside = |p: &[f64; 3]| {
            boxes.iter().any(|bb| (0..3).all(|k| p[k] >= bb.min[k] - reach && p[k] <= bb.max[k] + reach))
        };
        if !cores.iter().any(inside) {
            return Err(usage(format!(
                "{}: every core point lies outside both clouds (more than {reach} m beyond their bounds): another frame or CRS?",
                match &job.cores {
                    Cores::File(p) => p.display().to_string(),
                    Cores::Spacing(_) => unreachable!("given cores come from a file"),
                }
            )));
        }
    }
    let facing: Box<dyn Fn([f64; 3]) -> [f64; 3] + Sync> = match &job.orient {
        Orient::Up => Box::new(|c: [f64; 3]| [c[0], c[1], c[2] + 1.0]),
        Orient::Point(q) => {
            let q = *q;
            Box::new(move |_| q)
        }
        Orient::Trajectory(p) => {
            let t = io::trajectory::read_trajectory(p)?;
            let tree = crate::knn::tree(&crate::knn::relative(&t.xyz, &t.xyz[0]));
            let (o, xyz) = (t.xyz[0], t.xyz.clone());
            Box::new(move |c: [f64; 3]| {
                let q = std::array::from_fn(|k| (c[k] - o[k]) as f32);
                let nn = tree.query(&q).nearest_one::<kiddo::SquaredEuclidean<f32>>().execute();
                xyz[nn.item as usize]
            })
        }
    };
    let params = M3c2Params {
        core_spacing_m: match job.cores {
            Cores::Spacing(s) => s,
            Cores::File(_) => f64::NAN,
        },
        normal_radius_m: job.normal_radii[0],
        cylinder_radius_m: job.cylinder_radius_m,
        max_distance_m: job.cylinder_half_length_m,
        registration_m: job.registration_error_m,
    };
    let result = if tiled {
        let cores = match (given, &job.cores) {
            (Some(c), _) => tiles::TiledCores::Given(c),
            (None, Cores::Spacing(s)) => tiles::TiledCores::Spacing(*s),
            (None, Cores::File(_)) => unreachable!("a file's core points are read above"),
        };
        let scratch = job.out.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let tj = tiles::TiledJob {
            facing: &*facing,
            normal_radii: &job.normal_radii,
            params: &params,
            tile_points: job.max_points,
            scratch,
        };
        tiles::m3c2_tiled(&a, &b, cores, &tj, progress)?
    } else {
        let (a, b) = (a.into_xyz()?, b.into_xyz()?);
        let cores = given.unwrap_or_else(|| core_points(&a, params.core_spacing_m));
        m3c2_multiscale(&a, &b, &cores, &*facing, &job.normal_radii, &params)
    };
    if kind == "csv" {
        write_csv(&job.out, &result)?
    } else {
        write_cloud(&job.out, &result, crs_a)?
    }
    let defined: Vec<f64> = result.iter().map(|r| r.distance_m).filter(|d| d.is_finite()).collect();
    Ok(M3c2Summary {
        cores: result.len(),
        defined: defined.len(),
        significant: result.iter().filter(|r| r.significant()).count(),
        median_distance_m: crate::geom::median(defined),
    })
}

/// One row per core point, in the order given (contract 2.1's header).
fn write_csv(path: &Path, r: &[CoreChange]) -> Result<(), IoError> {
    let mut s = String::with_capacity(r.len() * 120 + 80);
    s.push_str("x,y,z,distance,uncertainty,significant,std1,std2,n1,n2,nx,ny,nz\n");
    // 0.1 mm for positions, a micrometre for distances and spreads, 1e-6 for the
    // normal's components: far below what a survey resolves
    let num = |s: &mut String, v: f64| {
        if v.is_finite() {
            let _ = write!(s, "{v:.6}");
        }
    };
    for c in r {
        let _ = write!(s, "{:.4},{:.4},{:.4},", c.xyz[0], c.xyz[1], c.xyz[2]);
        num(&mut s, c.distance_m);
        s.push(',');
        num(&mut s, c.lod_m);
        let _ = write!(s, ",{},", c.significant());
        num(&mut s, c.sigma_from);
        s.push(',');
        num(&mut s, c.sigma_to);
        let _ = writeln!(s, ",{},{},{:.6},{:.6},{:.6}", c.n_from, c.n_to, c.normal[0], c.normal[1], c.normal[2]);
    }
    atomic::write_bytes(path, s)
}

/// The core points with the same values as Extra Bytes attributes.
fn write_cloud(path: &Path, r: &[CoreChange], crs_wkt: Option<String>) -> Result<(), IoError> {
    let mut cloud = PointCloud::from_xyz(r.iter().map(|c| c.xyz).collect());
    type Attribute = (&'static str, fn(&CoreChange) -> f64);
    let cols: [Attribute; 10] = [
        ("distance", |c| c.distance_m),
        ("uncertainty", |c| c.lod_m),
        ("significant", |c| c.significant() as u8 as f64),
        ("std1", |c| c.sigma_from),
        ("std2", |c| c.sigma_to),
        ("n1", |c| c.n_from as f64),
        ("n2", |c| c.n_to as f64),
        ("nx", |c| c.normal[0]),
        ("ny", |c| c.normal[1]),
        ("nz", |c| c.normal[2]),
    ];
    for (name, f) in cols {
        cloud.scalars.insert(name.into(), r.iter().map(f).collect());
    }
    write_las(path, &cloud, &LasWriteOptions { point_format: Some(6), crs_wkt })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orientations_parse() {
        assert_eq!(Orient::parse("up").unwrap(), Orient::Up);
        assert_eq!(Orient::parse("+z").unwrap(), Orient::Up);
        assert_eq!(Orient::parse("1, 2,3.5").unwrap(), Orient::Point([1.0, 2.0, 3.5]));
        assert_eq!(Orient::parse("trajectory:t.csv").unwrap(), Orient::Trajectory("t.csv".into()));
        assert!(Orient::parse("sideways").is_err());
    }
}
