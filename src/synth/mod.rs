//! Synthetic survey pairs with ground truth (`ascdams synth`).
//!
//! There is no public field data of a gully surveyed twice by backpack SLAM, so
//! the project makes its own with the truth attached: a true gully surface
//! ([`gully`]), a walked survey of it in each epoch with LiDAR-like points, sway,
//! colour and SLAM drift ([`survey`]), an orthophoto ([`dom`]), a barometer
//! series, and `truth.json` holding the true correction of each epoch and the
//! true volume changes, deposits and migration of the comparison, under the key
//! names of the outside contract (section 3).
//!
//! Same seed and options, same bytes.

pub mod dom;
pub mod gully;
pub mod plots;
pub mod survey;

use crate::cloud::PointCloud;
use crate::io::barometer::write_barometer;
use crate::io::las::{LasWriteOptions, write_las};
use crate::io::pcd::{Pcd, PcdEncoding, PcdValues, write_pcd};
use crate::io::raster::{crs_wkt, write_geotiff_u8};
use crate::io::trajectory::{Trajectory, write_trajectory_csv, write_tum};
use crate::io::{IoError, Result, atomic};
use gully::{Epoch, Gully, GullySpec, Shape};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
pub use survey::DriftModel;
use survey::{Drift, Survey, SurveySpec};

/// The map's file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum MapFormat {
    /// `GlobalMap.laz`
    Laz,
    /// `GlobalMap.pcd`, binary, as LIO-SAM saves it
    Pcd,
}

/// The trajectory's file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum TrajectoryFormat {
    /// LIO-SAM `transformations.pcd` (x y z intensity roll pitch yaw time)
    Transformations,
    /// LIO-SAM `trajectory.pcd` (x y z intensity, no time)
    Trajectory,
    /// TUM text `trajectory.tum`
    Tum,
    /// CSV `trajectory.csv` (time,x,y,z)
    Csv,
}

/// Which referred end point the catalogue gives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum EndPointMode {
    None,
    Xy,
    Xyz,
}

/// Everything that decides a synthetic pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SynthOptions {
    pub seed: u64,
    pub crs: String,
    pub gully: GullySpec,
    pub epochs: [EpochOptions; 2],
    pub map_format: MapFormat,
    pub trajectory_format: TrajectoryFormat,
    pub barometer: bool,
    pub end_point: EndPointMode,
    pub dom_pixel_m: f64,
    pub barometer_noise_pa: f64,
    pub weather_drift_pa_per_h: f64,
    /// Both epochs survey the first epoch's gully (a repeat survey with its own walk,
    /// drift and noise): every true change is zero.
    #[serde(default)]
    pub no_change: bool,
    /// Also write `truth/<epoch>_points_true.laz`: each map point's true position
    /// (world, before the range noise), in the map's order, with what it lies on
    /// (`part`: 0 bed, 1 wall, 2 hillslope) and the deposit on it (`deposit_m`).
    #[serde(default)]
    pub true_points: bool,
}

/// One epoch's survey and drift.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochOptions {
    pub id: String,
    pub date: String,
    pub survey: SurveySpec,
    pub drift: Drift,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions {
            seed: 1,
            crs: "EPSG:32648".into(),
            gully: GullySpec::default(),
            epochs: [
                EpochOptions {
                    id: "2023-02".into(),
                    date: "2023-02-10".into(),
                    survey: SurveySpec::first(),
                    // the paper's raw SLAM: 16.8 % horizontal and ~3× vertical over-estimate
                    drift: Drift::similarity(0.856, 0.33, 63.0, 1.0).walk(0.008, 3),
                },
                EpochOptions {
                    id: "2023-11".into(),
                    date: "2023-11-08".into(),
                    survey: SurveySpec::second(),
                    drift: Drift::similarity(1.09, 0.45, -41.0, -0.8).walk(0.006, 2),
                },
            ],
            map_format: MapFormat::Laz,
            trajectory_format: TrajectoryFormat::Transformations,
            barometer: true,
            end_point: EndPointMode::Xy,
            dom_pixel_m: 1.0,
            barometer_noise_pa: 5.0,
            weather_drift_pa_per_h: 3.0,
            no_change: false,
            true_points: false,
        }
    }
}

impl SynthOptions {
    /// A survey with no drift at all (scale 1, yaw 0): corrections must leave it unchanged.
    /// The gully these options generate (its own seed is the options' seed).
    pub fn gully_model(&self) -> Gully {
        Gully::new(GullySpec { seed: self.seed, ..self.gully.clone() })
    }

    pub fn undrifted(mut self) -> Self {
        for e in &mut self.epochs {
            e.drift = Drift::similarity(1.0, 1.0, 0.0, 0.0);
        }
        self
    }

    /// The drift in the form `model` gives (the scales, yaws and heading drifts kept).
    pub fn with_drift_model(mut self, model: DriftModel) -> Self {
        for (i, e) in self.epochs.iter_mut().enumerate() {
            let d = &e.drift;
            let base = Drift::similarity(d.f_h, d.f_e, d.yaw_deg, d.heading_drift_deg);
            e.drift = match model {
                DriftModel::Similarity => base,
                DriftModel::Walk => base.walk([0.008, 0.006][i], [3, 2][i]),
            };
        }
        self
    }

    /// Scales the point counts (e.g. 0.01 for quick tests).
    pub fn with_points(mut self, from: usize) -> Self {
        let ratio = self.epochs[1].survey.points as f64 / self.epochs[0].survey.points as f64;
        self.epochs[0].survey.points = from;
        self.epochs[1].survey.points = (from as f64 * ratio) as usize;
        self
    }
}

/// The true correction of one epoch (contract section 3's `correction.json` keys).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochTruth {
    pub f_h: f64,
    pub f_e: f64,
    pub yaw_deg: f64,
    pub heading_drift_deg: f64,
    /// Each keyframe's true rotation SLAM → world (degrees) and horizontal scale
    /// factor: with the `walk` drift model they vary along the walk.
    #[serde(default)]
    pub keyframe_yaw_deg: Vec<f64>,
    #[serde(default)]
    pub keyframe_f_h: Vec<f64>,
    pub trajectory_start: [f64; 3],
    pub trajectory_end: [f64; 3],
    /// The true trajectory, `time,x,y,z`, relative to truth.json.
    pub true_trajectory: String,
    pub keyframes: usize,
    pub points: usize,
    /// Horizontal length of the sway-free walking path (m): the chainage range.
    pub path_length_m: f64,
    /// The catalogue's files for this epoch, relative to truth.json.
    pub map: String,
    pub trajectory: String,
    pub barometer: Option<String>,
}

/// A deposit as the contract's `summary.json` lists it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DepositTruth {
    pub name: String,
    pub station_m: f64,
    pub volume_from_m3: f64,
    pub volume_to_m3: f64,
    pub centroid_from: Option<[f64; 3]>,
    pub centroid_to: Option<[f64; 3]>,
    pub migration_m: Option<f64>,
}

/// The true change between the epochs (contract section 3's `summary.json` keys).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComparisonTruth {
    pub from: String,
    pub to: String,
    pub erosion_m3: f64,
    pub deposition_m3: f64,
    pub net_m3: f64,
    pub station_range_m: [f64; 2],
    pub deposits: Vec<DepositTruth>,
    /// Deposits of the `from` epoch beyond the common range (not compared).
    pub deposits_outside_range: Vec<DepositTruth>,
    /// The undercut wall reach that retreats, by how much (horizontal, m): change a
    /// DEM cannot see (under an overhang), for 3-D wall change.
    pub bank_retreat_m: f64,
    pub bank_retreat_station_m: [f64; 2],
    /// Aggradation reach, its thickness and its volume (part of `deposition_m3`).
    pub aggradation_station_m: [f64; 2],
    pub aggradation_m: f64,
    #[serde(default)]
    pub aggradation_volume_m3: f64,
}

/// `truth.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    pub options: SynthOptions,
    pub crs: String,
    pub epochs: std::collections::BTreeMap<String, EpochTruth>,
    pub comparisons: std::collections::BTreeMap<String, ComparisonTruth>,
    pub dom: String,
    /// Named stations worth a look (m of the first epoch's chainage).
    pub typical_stations_m: Vec<f64>,
}

pub use crate::chainage::Chainage;

/// Integrates `f(x, y)` over a box with the midpoint rule on cells of `h` metres.
pub fn integrate_box(b: [f64; 4], h: f64, f: impl Fn(f64, f64) -> f64 + Sync) -> f64 {
    use rayon::prelude::*;
    let nx = ((b[2] - b[0]) / h).ceil() as usize;
    let ny = ((b[3] - b[1]) / h).ceil() as usize;
    // rows in parallel, summed in a fixed order: the same bits whatever the thread count
    let rows: Vec<f64> = (0..nx)
        .into_par_iter()
        .map(|i| {
            let x = b[0] + (i as f64 + 0.5) * h;
            (0..ny).map(|j| f(x, b[1] + (j as f64 + 0.5) * h)).sum::<f64>() * h * h
        })
        .collect();
    rows.iter().sum()
}

fn union(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [a[0].min(b[0]), a[1].min(b[1]), a[2].max(b[2]), a[3].max(b[3])]
}

/// Centroid of a deposit body: exact in xy, z by integration over its footprint.
fn centroid(g: &Gully, shape: &Shape, epoch: Epoch) -> [f64; 3] {
    let b = shape.bbox();
    let v = shape.volume();
    let zmom = integrate_box(b, 0.05, |x, y| {
        let t = shape.thickness(x, y);
        if t <= 0.0 {
            return 0.0;
        }
        let top = g.floor_z(x, y, epoch).unwrap_or(0.0);
        (top - t / 2.0) * t
    });
    let c = shape.centroid_xy();
    [c[0], c[1], zmom / v]
}

/// The true comparison of the pair.
pub fn comparison_truth(g: &Gully, from: &Survey, to: &Survey, ids: (&str, &str)) -> ComparisonTruth {
    let ch = Chainage::new(&from.smooth_path);
    let last = to.smooth_path.last().unwrap();
    let first = to.smooth_path[0];
    let range = [ch.station_of(first[0], first[1]), ch.station_of(last[0], last[1])];
    let mut deposits = Vec::new();
    let mut outside = Vec::new();
    let (mut erosion, mut deposition) = (0.0, 0.0);
    for d in &g.deposits {
        let cf = d.from.map(|s| centroid(g, &s, Epoch::From));
        let ct = d.to.map(|s| centroid(g, &s, Epoch::To));
        let reference = cf.or(ct).unwrap();
        let station = ch.station_of(reference[0], reference[1]);
        let t = DepositTruth {
            name: d.name.clone(),
            station_m: station,
            volume_from_m3: d.from.map_or(0.0, |s| s.volume()),
            volume_to_m3: d.to.map_or(0.0, |s| s.volume()),
            centroid_from: cf,
            centroid_to: ct,
            migration_m: match (cf, ct) {
                (Some(a), Some(b)) => Some((a[0] - b[0]).hypot(a[1] - b[1])),
                _ => None,
            },
        };
        if station < range[0] || station > range[1] {
            outside.push(t);
            continue;
        }
        deposits.push(t);
        if d.from != d.to {
            let bbox = match (d.from, d.to) {
                (Some(a), Some(b)) => union(a.bbox(), b.bbox()),
                (Some(a), None) | (None, Some(a)) => a.bbox(),
                (None, None) => continue,
            };
            let diff =
                |x: f64, y: f64| d.to.map_or(0.0, |s| s.thickness(x, y)) - d.from.map_or(0.0, |s| s.thickness(x, y));
            deposition += integrate_box(bbox, 0.02, |x, y| diff(x, y).max(0.0));
            erosion += integrate_box(bbox, 0.02, |x, y| (-diff(x, y)).max(0.0));
        }
    }
    // the aggradation reach: thickness over the bed, (1 − κn) area element
    let a = g.aggradation;
    let agg_station =
        [ch.station_of(g.centre(a.s0)[0], g.centre(a.s0)[1]), ch.station_of(g.centre(a.s1)[0], g.centre(a.s1)[1])];
    let ds = 0.01;
    let mut s = a.s0 + ds / 2.0;
    let mut aggradation = 0.0;
    while s < a.s1 {
        let (wl, wr) = (g.half_width_at(s, 1.0), g.half_width_at(s, -1.0));
        let t0 = g.tangent_at(s - ds / 2.0);
        let t1 = g.tangent_at(s + ds / 2.0);
        let kappa = (t0[0] * t1[1] - t0[1] * t1[0]) / ds;
        aggradation += a.at(s) * ((wl + wr) - kappa * (wl * wl - wr * wr) / 2.0) * ds;
        s += ds;
    }
    deposition += aggradation;
    let u = g.undercuts.iter().find(|u| u.side > 0.0).unwrap();
    let bank =
        [ch.station_of(g.centre(u.s0)[0], g.centre(u.s0)[1]), ch.station_of(g.centre(u.s1)[0], g.centre(u.s1)[1])];
    ComparisonTruth {
        from: ids.0.into(),
        to: ids.1.into(),
        erosion_m3: erosion,
        deposition_m3: deposition,
        net_m3: deposition - erosion,
        station_range_m: range,
        deposits,
        deposits_outside_range: outside,
        bank_retreat_m: g.spec.bank_retreat_m,
        bank_retreat_station_m: bank,
        aggradation_station_m: agg_station,
        aggradation_m: a.thickness_m,
        aggradation_volume_m3: aggradation,
    }
}

fn rel(root: &Path, p: &Path) -> String {
    p.strip_prefix(root).unwrap_or(p).to_string_lossy().replace('\\', "/")
}

fn write_trajectory(path: &Path, t: &Trajectory, format: TrajectoryFormat) -> Result<()> {
    let axis = |k: usize| PcdValues::F4(t.xyz.iter().map(|p| p[k] as f32).collect());
    let index = PcdValues::F4((0..t.len()).map(|i| i as f32).collect());
    match format {
        TrajectoryFormat::Csv => write_trajectory_csv(path, t),
        TrajectoryFormat::Tum => write_tum(path, t),
        TrajectoryFormat::Trajectory => write_pcd(
            path,
            &Pcd::from_columns(
                vec![("x".into(), axis(0)), ("y".into(), axis(1)), ("z".into(), axis(2)), ("intensity".into(), index)],
                PcdEncoding::Binary,
            ),
        ),
        TrajectoryFormat::Transformations => {
            let yaw: Vec<f32> = (0..t.len())
                .map(|i| {
                    let (a, b) = if i + 1 < t.len() { (i, i + 1) } else { (i.saturating_sub(1), i) };
                    (t.xyz[b][1] - t.xyz[a][1]).atan2(t.xyz[b][0] - t.xyz[a][0]) as f32
                })
                .collect();
            let zeros = || PcdValues::F4(vec![0.0; t.len()]);
            let time = t.time.clone().ok_or_else(|| IoError::content(path, "transformations.pcd needs times"))?;
            write_pcd(
                path,
                &Pcd::from_columns(
                    vec![
                        ("x".into(), axis(0)),
                        ("y".into(), axis(1)),
                        ("z".into(), axis(2)),
                        ("intensity".into(), index),
                        ("roll".into(), zeros()),
                        ("pitch".into(), zeros()),
                        ("yaw".into(), PcdValues::F4(yaw)),
                        ("time".into(), PcdValues::F8(time)),
                    ],
                    PcdEncoding::Binary,
                ),
            )
        }
    }
}

fn trajectory_name(format: TrajectoryFormat) -> &'static str {
    match format {
        TrajectoryFormat::Transformations => "transformations.pcd",
        TrajectoryFormat::Trajectory => "trajectory.pcd",
        TrajectoryFormat::Tum => "trajectory.tum",
        TrajectoryFormat::Csv => "trajectory.csv",
    }
}

/// A generated pair in memory (for tests and the demo), as well as on disk.
pub struct Generated {
    pub gully: Gully,
    pub surveys: [Survey; 2],
    pub truth: Truth,
    pub catalogue: PathBuf,
    pub dom: dom::DomImage,
}

/// `truth/<epoch>_points_true.laz` (`SynthOptions::true_points`): each map point's
/// true position, `part` (0 bed or a notch's floor, 1 a wall or a notch's wall or
/// roof, 2 hillslope) and `deposit_m`, the deposit or aggradation on it in `epoch`.
fn write_true_points(path: &Path, g: &Gully, s: &survey::Survey, epoch: Epoch) -> Result<()> {
    use gully::Part;
    use rayon::prelude::*;
    let (part, deposit): (Vec<f64>, Vec<f64>) = s
        .true_points
        .par_iter()
        .zip(&s.true_part)
        .map(|(p, &on)| {
            let code = match on {
                Part::Bed | Part::NotchFloor => 0.0,
                Part::Wall | Part::NotchWall | Part::NotchRoof => 1.0,
                Part::Hillslope => 2.0,
            };
            // deposits lie on the bed, a notch's floor and the walls' upward faces
            // (`Gully::surface_point`)
            let d = if matches!(on, Part::Bed | Part::NotchFloor | Part::Wall) {
                g.deposit_thickness(p[0], p[1], g.locate(p[0], p[1]).0, on == Part::Bed, epoch)
            } else {
                0.0
            };
            (code, d)
        })
        .unzip();
    let mut t = PointCloud { xyz: s.true_points.clone(), ..PointCloud::default() };
    t.scalars.insert("part".into(), part);
    t.scalars.insert("deposit_m".into(), deposit);
    write_las(path, &t, &LasWriteOptions::default())
}

fn fmt_point(v: &[f64]) -> String {
    format!("[{}]", v.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>().join(", "))
}

/// Generates a synthetic survey pair under `out` and returns it.
pub fn generate(out: &Path, opts: &SynthOptions, progress: &dyn Fn(&str)) -> Result<Generated> {
    let crs = crs_wkt(&opts.crs).map_err(|e| IoError::content(Path::new(&opts.crs), format!("not a CRS: {e}")))?;
    let g = opts.gully_model();
    progress("walking the surveys");
    let walk = |i: usize, epoch: Epoch| {
        let e = &opts.epochs[i];
        let seed = opts.seed.wrapping_mul(31).wrapping_add(i as u64 + 1);
        survey::walk(&g, epoch, &e.survey, &e.drift, seed, opts.barometer_noise_pa, opts.weather_drift_pa_per_h)
    };
    let surveys = [walk(0, Epoch::From), walk(1, if opts.no_change { Epoch::From } else { Epoch::To })];

    progress("rendering the orthophoto");
    let dom = dom::render(&g, opts.dom_pixel_m, 150.0, opts.seed);
    let dom_path = out.join("dom/orthophoto.tif");
    write_geotiff_u8(&dom_path, (dom.width, dom.height, dom.geotransform), &dom.bands, &crs)?;

    let mut epoch_truth = std::collections::BTreeMap::new();
    let mut cat = format!(
        "# Synthetic survey pair written by `ascdams synth --seed {}`; truth in truth.json.\n[site]\nname = \"Synthetic Gully {}\"\ncrs  = \"{}\"\n",
        opts.seed, opts.seed, opts.crs
    );
    for (i, s) in surveys.iter().enumerate() {
        let e = &opts.epochs[i];
        progress(&format!("writing epoch {}", e.id));
        let dir = out.join(&e.id);
        let map_path = match opts.map_format {
            MapFormat::Laz => {
                let p = dir.join("GlobalMap.laz");
                write_las(&p, &s.map, &LasWriteOptions::default())?;
                p
            }
            MapFormat::Pcd => {
                let p = dir.join("GlobalMap.pcd");
                write_pcd(&p, &Pcd::from_cloud(&without_extras(&s.map), PcdEncoding::Binary, false))?;
                p
            }
        };
        let traj_path = dir.join(trajectory_name(opts.trajectory_format));
        let mut slam = s.slam.clone();
        if opts.trajectory_format == TrajectoryFormat::Trajectory {
            slam.time = None;
        }
        write_trajectory(&traj_path, &slam, opts.trajectory_format)?;
        let baro_path = if opts.barometer {
            let p = dir.join("pressure.csv");
            write_barometer(&p, &s.barometer)?;
            Some(p)
        } else {
            None
        };
        if opts.true_points {
            let epoch = if i == 0 || opts.no_change { Epoch::From } else { Epoch::To };
            write_true_points(&out.join("truth").join(format!("{}_points_true.laz", e.id)), &g, s, epoch)?;
        }
        let truth_traj = out.join("truth").join(format!("{}_trajectory.csv", e.id));
        write_trajectory_csv(&truth_traj, &s.truth)?;
        let start = s.truth.xyz[0];
        let end = *s.truth.xyz.last().unwrap();
        cat.push_str(&format!(
            "\n[[epoch]]\nid         = \"{}\"\ndate       = \"{}\"\nmap        = \"{}\"\ntrajectory = \"{}\"\n",
            e.id,
            e.date,
            rel(out, &map_path),
            rel(out, &traj_path)
        ));
        if let Some(b) = &baro_path {
            cat.push_str(&format!("barometer  = \"{}\"\n", rel(out, b)));
        }
        cat.push_str(&format!("dom        = \"{}\"\nstart      = {}\n", rel(out, &dom_path), fmt_point(&start)));
        match opts.end_point {
            EndPointMode::None => {}
            EndPointMode::Xy => cat.push_str(&format!("end        = {}\n", fmt_point(&end[..2]))),
            EndPointMode::Xyz => cat.push_str(&format!("end        = {}\n", fmt_point(&end))),
        }
        epoch_truth.insert(
            e.id.clone(),
            EpochTruth {
                f_h: e.drift.f_h,
                f_e: e.drift.f_e,
                yaw_deg: e.drift.yaw_deg,
                heading_drift_deg: e.drift.heading_drift_deg,
                keyframe_yaw_deg: s.drift.yaw_rad.iter().map(|a| a.to_degrees()).collect(),
                keyframe_f_h: s.drift.f_h.clone(),
                trajectory_start: start,
                trajectory_end: end,
                true_trajectory: rel(out, &truth_traj),
                keyframes: s.truth.len(),
                points: s.map.len(),
                path_length_m: Chainage::new(&s.smooth_path).length(),
                map: rel(out, &map_path),
                trajectory: rel(out, &traj_path),
                barometer: baro_path.as_ref().map(|p| rel(out, p)),
            },
        );
    }
    let ids = (opts.epochs[0].id.as_str(), opts.epochs[1].id.as_str());
    cat.push_str(&format!("\n[[comparison]]\nfrom = \"{}\"\nto   = \"{}\"\n", ids.0, ids.1));
    progress("computing the true change");
    let mut cmp = comparison_truth(&g, &surveys[0], &surveys[1], ids);
    if opts.no_change {
        cmp.erosion_m3 = 0.0;
        cmp.deposition_m3 = 0.0;
        cmp.net_m3 = 0.0;
        cmp.bank_retreat_m = 0.0;
        cmp.aggradation_m = 0.0;
        for d in cmp.deposits.iter_mut().chain(cmp.deposits_outside_range.iter_mut()) {
            d.volume_to_m3 = d.volume_from_m3;
            d.centroid_to = d.centroid_from;
            d.migration_m = d.centroid_from.map(|_| 0.0);
        }
        cmp.deposits.retain(|d| d.centroid_from.is_some());
    }
    let mut typical: Vec<f64> = cmp.deposits.iter().map(|d| d.station_m).collect();
    typical.push((cmp.bank_retreat_station_m[0] + cmp.bank_retreat_station_m[1]) / 2.0);
    typical.sort_by(f64::total_cmp);
    // the typical stations are cut and plotted by `process`
    let list: Vec<String> = typical.iter().map(|s| format!("{s:.1}")).collect();
    let at = cat.find("\n[[epoch]]").unwrap_or(cat.len());
    cat.insert_str(at, &format!("\n[defaults]\nstations_m = [{}]\n", list.join(", ")));
    let truth = Truth {
        options: opts.clone(),
        crs: opts.crs.clone(),
        epochs: epoch_truth,
        comparisons: [(format!("{}__{}", ids.0, ids.1), cmp)].into_iter().collect(),
        dom: rel(out, &dom_path),
        typical_stations_m: typical,
    };
    let json = serde_json::to_string_pretty(&truth).expect("truth serialises");
    atomic::write_bytes(&out.join("truth.json"), &json)?;
    let catalogue = out.join("catalogue.toml");
    atomic::write_atomic(&catalogue, |tmp| std::fs::write(tmp, &cat).map_err(|e| IoError::os(tmp, e)))?;
    Ok(Generated { gully: g, surveys, truth, catalogue, dom })
}

/// The cloud without the columns PCD maps have no field for (LIO-SAM's maps are x y z intensity).
fn without_extras(c: &PointCloud) -> PointCloud {
    PointCloud { keyframe: None, unit: None, scalars: Default::default(), ..c.clone() }
}

/// Reads `truth.json`.
pub fn read_truth(path: &Path) -> Result<Truth> {
    let text = std::fs::read_to_string(path).map_err(|e| IoError::os(path, e))?;
    serde_json::from_str(&text).map_err(|e| IoError::format(path, "truth.json", e.to_string()))
}
