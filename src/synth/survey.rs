//! The simulated survey: a walker with a backpack scanner along the bed, the
//! points it records, the SLAM drift that distorts them, and the barometer.

use super::gully::{Epoch, Gully, Part};
use crate::cloud::PointCloud;
use crate::io::barometer::Barometer;
use crate::io::trajectory::Trajectory;
use nalgebra::{Rotation3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// How the walker walks and the scanner scans.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SurveySpec {
    /// Fraction of the gully's length walked from its foot (the second survey was
    /// blocked by water).
    pub coverage: f64,
    /// Map points to record, about.
    pub points: usize,
    /// Keyframe spacing along the path (m), as LIO-SAM's distance threshold.
    pub keyframe_spacing_m: f64,
    /// Farthest return (m).
    pub max_range_m: f64,
    /// LiDAR range noise, one sigma (m): the scanner's ±3 cm.
    pub range_noise_m: f64,
    /// Per-keyframe pose jitter of the scan (sensor sway), one sigma: translation (m).
    pub jitter_m: f64,
    /// Per-keyframe pose jitter, one sigma: rotation (degrees).
    pub jitter_deg: f64,
    /// Fraction of points that fall in the camera's view and carry colour.
    pub camera_half_fov_deg: f64,
    /// Time of the first keyframe (s, absolute).
    pub start_time_s: f64,
    /// Mean walking speed (m/s): the paper's 1 km took 3280 s.
    pub speed_m_s: f64,
}

impl SurveySpec {
    pub fn first() -> SurveySpec {
        SurveySpec {
            coverage: 0.97,
            points: 1_500_000,
            keyframe_spacing_m: 1.0,
            max_range_m: 40.0,
            range_noise_m: 0.03,
            jitter_m: 0.03,
            jitter_deg: 0.25,
            camera_half_fov_deg: 34.5,
            start_time_s: 1_676_012_400.0,
            speed_m_s: 0.33,
        }
    }

    pub fn second() -> SurveySpec {
        SurveySpec { coverage: 0.55, points: 900_000, start_time_s: 1_699_430_400.0, ..SurveySpec::first() }
    }
}

/// The SLAM drift: the frame's unknown yaw, scale errors and a slow heading drift.
///
/// With `in_time`, `scale_wander` and `pauses` at their defaults (false, 0, 0) it is
/// one similarity plus a heading drift linear in keyframe index (≈ arc length): the
/// very form DBADC fits. The `walk` model ([`Drift::walk`]) is what real SLAM does
/// more nearly: the heading drifts with elapsed time while the walker's speed varies
/// and pauses, and the horizontal scale wanders along the walk, so that no single
/// similarity undoes it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Drift {
    /// Horizontal scale factor that corrects the SLAM frame (true = f_h × SLAM).
    pub f_h: f64,
    /// Vertical scale factor that corrects the SLAM frame (true Δz = f_e × SLAM Δz).
    pub f_e: f64,
    /// Rotation from the SLAM frame to the site CRS, degrees counter-clockwise.
    pub yaw_deg: f64,
    /// Heading drift reached at the last keyframe (degrees), growing linearly with
    /// the keyframe index: keyframe k is rotated by `yaw + drift·k/(K−1)` (or with
    /// elapsed time, with `in_time`).
    pub heading_drift_deg: f64,
    /// The heading drifts linearly in elapsed time (pauses included) instead of in
    /// keyframe index.
    #[serde(default)]
    pub in_time: bool,
    /// Relative amplitude of the horizontal scale's wander along the walk: keyframe
    /// k's step is scaled by `f_h·(1 + a·sin(2π s/λ₁ + φ)·cos(2π s/λ₂))`.
    #[serde(default)]
    pub scale_wander: f64,
    /// Stops of the walker (1–4 min each) at random keyframes: with `in_time`, the
    /// heading keeps drifting while the path stands still.
    #[serde(default)]
    pub pauses: usize,
}

/// Which form the SLAM drift of `synth` takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum DriftModel {
    /// One similarity and a heading drift linear in arc length (what DBADC fits exactly).
    Similarity,
    /// Heading drift linear in time with varying speed and pauses, and a horizontal
    /// scale that wanders along the walk: no single similarity undoes it.
    Walk,
}

/// Wavelengths of the scale's wander along the walk (m).
const WANDER_M: [f64; 2] = [380.0, 1100.0];

/// The drift of each keyframe: its rotation SLAM → world (rad) and its horizontal
/// scale factor.
#[derive(Debug, Clone, PartialEq)]
pub struct DriftProfile {
    pub yaw_rad: Vec<f64>,
    pub f_h: Vec<f64>,
}

impl Drift {
    /// One similarity (scale `f_h`, vertical `f_e`, `yaw_deg`) and a heading drift
    /// linear in keyframe index.
    pub fn similarity(f_h: f64, f_e: f64, yaw_deg: f64, heading_drift_deg: f64) -> Drift {
        Drift { f_h, f_e, yaw_deg, heading_drift_deg, in_time: false, scale_wander: 0.0, pauses: 0 }
    }

    /// The same drift in the `walk` form: heading drift in time, `pauses` stops, and
    /// a scale wander of `wander` (relative).
    pub fn walk(mut self, wander: f64, pauses: usize) -> Drift {
        self.in_time = true;
        self.scale_wander = wander;
        self.pauses = pauses;
        self
    }

    /// Each keyframe's drift, from the keyframes' chainage `stations` (m) and `times` (s).
    pub fn profile(&self, stations: &[f64], times: &[f64], phase: f64) -> DriftProfile {
        let n = stations.len();
        let (t0, t1) = (times.first().copied().unwrap_or(0.0), times.last().copied().unwrap_or(0.0));
        let frac = |k: usize| {
            if self.in_time && t1 > t0 {
                (times[k] - t0) / (t1 - t0)
            } else if n > 1 {
                k as f64 / (n - 1) as f64
            } else {
                0.0
            }
        };
        let yaw_rad = (0..n).map(|k| (self.yaw_deg + self.heading_drift_deg * frac(k)).to_radians()).collect();
        let f_h = stations
            .iter()
            .map(|&s| {
                let w = (2.0 * PI * s / WANDER_M[0] + phase).sin() * (2.0 * PI * s / WANDER_M[1] + 0.7 * phase).cos();
                self.f_h * (1.0 + self.scale_wander * w)
            })
            .collect();
        DriftProfile { yaw_rad, f_h }
    }
}

impl DriftProfile {
    /// The true trajectory from the SLAM one: the exact inverse of the drift,
    /// anchored at the true start (`f_e`: the vertical factor).
    pub fn correct(&self, slam: &[[f64; 3]], start: [f64; 3], f_e: f64) -> Vec<[f64; 3]> {
        let mut out = Vec::with_capacity(slam.len());
        let mut p = start;
        out.push(p);
        for k in 1..slam.len() {
            let (a, f) = (self.yaw_rad[k], self.f_h[k]);
            let (dx, dy, dz) = (slam[k][0] - slam[k - 1][0], slam[k][1] - slam[k - 1][1], slam[k][2] - slam[k - 1][2]);
            let d = crate::geom::rotate(a, [dx, dy]);
            p = [p[0] + f * d[0], p[1] + f * d[1], p[2] + f_e * dz];
            out.push(p);
        }
        out
    }
}

/// One walked survey: true and SLAM trajectories, the SLAM map, and the barometer.
#[derive(Debug, Clone)]
pub struct Survey {
    /// True keyframe positions (world) and times.
    pub truth: Trajectory,
    /// True sway-free walking path at the keyframes (world), for chainage.
    pub smooth_path: Vec<[f64; 3]>,
    /// Keyframes in the SLAM frame.
    pub slam: Trajectory,
    /// The SLAM global map (SLAM frame), with colour, intensity, time, keyframe.
    pub map: PointCloud,
    /// The true position of each map point (world, noise-free), for tests.
    pub true_points: Vec<[f64; 3]>,
    /// Whether a point's colour is in the camera view (else stored as 0).
    pub true_colour: Vec<[u8; 3]>,
    /// The part of the cross section each map point lies on.
    pub true_part: Vec<Part>,
    pub barometer: Barometer,
    /// Each keyframe's drift.
    pub drift: DriftProfile,
}

/// Sensor height above the bed (m).
const SENSOR_HEIGHT_M: f64 = 1.4;

/// The walker's lateral offset from the centreline (m), smooth and sway.
fn walker_offsets(g: &Gully, s: f64, phase: f64) -> (f64, f64) {
    let w = g.half_width_at(s, 1.0).min(g.half_width_at(s, -1.0));
    let wander = 0.35 * w * (2.0 * PI * s / 140.0 + phase).sin() * (2.0 * PI * s / 57.0 + 1.3 * phase).cos();
    let sway = 0.18 * (2.0 * PI * s / 1.7 + phase).sin();
    (wander, sway)
}

/// Standard-atmosphere pressure (Pa) at altitude `z` (m): ICAO, p0 = 101325 Pa, T0 = 288.15 K.
pub fn isa_pressure_pa(z: f64) -> f64 {
    101_325.0 * (1.0 - 2.255_77e-5 * z).powf(5.255_88)
}

/// Walks the gully and records a survey.
pub fn walk(
    g: &Gully,
    epoch: Epoch,
    spec: &SurveySpec,
    drift: &Drift,
    seed: u64,
    barometer_noise_pa: f64,
    weather_drift_pa_per_h: f64,
) -> Survey {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let phase = rng.random_range(0.0..2.0 * PI);
    let s_end = (g.length() * spec.coverage).min(g.length() - 2.0);
    let s_start = 2.0;
    // keyframes every `keyframe_spacing_m` of centreline chainage (≈ path length)
    let k_count = ((s_end - s_start) / spec.keyframe_spacing_m).floor() as usize + 1;
    let mut truth = Vec::with_capacity(k_count);
    let mut smooth = Vec::with_capacity(k_count);
    let mut headings = Vec::with_capacity(k_count);
    let mut stations = Vec::with_capacity(k_count);
    for k in 0..k_count {
        let s = s_start + k as f64 * spec.keyframe_spacing_m;
        let (wander, sway) = walker_offsets(g, s, phase);
        let floor = g.bed_z(s) + if epoch == Epoch::To { g.aggradation.at(s) } else { 0.0 };
        let bob = 0.04 * (2.0 * PI * s / 0.85 + phase).sin();
        let [x, y] = g.world_xy(s, wander + sway);
        let [xs, ys] = g.world_xy(s, wander);
        truth.push([x, y, floor + SENSOR_HEIGHT_M + bob]);
        smooth.push([xs, ys, floor + SENSOR_HEIGHT_M]);
        let t = g.tangent_at(s);
        headings.push(t[1].atan2(t[0]));
        stations.push(s);
    }
    // stops of the walker: at `pauses` keyframes, 1–4 minutes standing
    let stops: Vec<(usize, f64)> =
        (0..drift.pauses).map(|_| (rng.random_range(1..k_count.max(2)), rng.random_range(60.0..240.0))).collect();
    let mut times = Vec::with_capacity(k_count);
    let mut t = spec.start_time_s;
    for k in 0..k_count {
        if k > 0 {
            let d = ((truth[k][0] - truth[k - 1][0]).powi(2) + (truth[k][1] - truth[k - 1][1]).powi(2)).sqrt();
            let speed = spec.speed_m_s * (1.0 + 0.25 * (2.0 * PI * stations[k] / 90.0 + phase).sin());
            t += d / speed + stops.iter().filter(|s| s.0 == k).map(|s| s.1).sum::<f64>();
        }
        times.push(t);
    }
    let profile = drift.profile(&stations, &times, phase);

    // SLAM keyframes: the inverse of `DriftProfile::correct`, from `first`, the
    // first's SLAM position
    let drifted = |path: &[[f64; 3]], first: [f64; 3]| {
        let mut slam = Vec::with_capacity(k_count);
        let mut q = first;
        slam.push(q);
        for k in 1..k_count {
            let (a, f_h) = (profile.yaw_rad[k], profile.f_h[k]);
            let (dx, dy, dz) = (path[k][0] - path[k - 1][0], path[k][1] - path[k - 1][1], path[k][2] - path[k - 1][2]);
            let d = crate::geom::rotate_back(a, [dx, dy]);
            q = [q[0] + d[0] / f_h, q[1] + d[1] / f_h, q[2] + dz / drift.f_e];
            slam.push(q);
        }
        slam
    };
    let slam = drifted(&truth, [0.0; 3]);
    // the sway-free walking line in the SLAM frame, which the map hangs from: the
    // same drift, from the first keyframe's sway and bob as they are (a rigid offset)
    let off = crate::geom::rotate_back(profile.yaw_rad[0], [smooth[0][0] - truth[0][0], smooth[0][1] - truth[0][1]]);
    let slam_smooth = drifted(&smooth, [off[0], off[1], smooth[0][2] - truth[0][2]]);

    // points, keyframe by keyframe, each keyframe with its own seeded generator
    let per_kf = (spec.points / k_count).max(1);
    let noise = Normal::new(0.0, spec.range_noise_m).unwrap();
    let chunks: Vec<_> = (0..k_count)
        .into_par_iter()
        .map(|k| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (k as u64 + 1));
            let jit_t = Normal::new(0.0, spec.jitter_m.max(1e-12)).unwrap();
            let jit_r = Normal::new(0.0, spec.jitter_deg.max(1e-12).to_radians()).unwrap();
            let jitter =
                Rotation3::from_euler_angles(jit_r.sample(&mut rng), jit_r.sample(&mut rng), jit_r.sample(&mut rng));
            let jitter_t = Vector3::new(jit_t.sample(&mut rng), jit_t.sample(&mut rng), jit_t.sample(&mut rng));
            let sensor = Vector3::from(truth[k]);
            let half_fov = spec.camera_half_fov_deg.to_radians();
            // (sway error, true point, colour, in the camera's view, intensity, time,
            // the part it lies on)
            type Sample = ([f64; 3], [f64; 3], [u8; 3], bool, u16, f64, Part);
            let mut out: Vec<Sample> = Vec::with_capacity(per_kf);
            let scale_s = 8.0_f64;
            let atan_r = (spec.max_range_m / scale_s).atan();
            let mut tries = 0;
            while out.len() < per_kf && tries < per_kf * 30 {
                tries += 1;
                let u: f64 = rng.random_range(-1.0..1.0);
                let s = stations[k] + scale_s * (u * atan_r).tan();
                if s < 0.0 || s > g.length() {
                    continue;
                }
                let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                let (v, parts) = g.side_profile(s, side, epoch);
                // sample by length over all but the hillslope
                let lens: Vec<f64> = (0..parts.len())
                    .map(|i| {
                        if parts[i] == Part::Hillslope {
                            0.0
                        } else {
                            (v[i + 1][0] - v[i][0]).hypot(v[i + 1][1] - v[i][1])
                        }
                    })
                    .collect();
                let total: f64 = lens.iter().sum();
                let mut r = rng.random_range(0.0..total);
                let mut seg = 0;
                while seg + 1 < lens.len() && r > lens[seg] {
                    r -= lens[seg];
                    seg += 1;
                }
                let f = if lens[seg] > 0.0 { r / lens[seg] } else { 0.0 };
                let n_abs = v[seg][0] + f * (v[seg + 1][0] - v[seg][0]);
                let z_rel = v[seg][1] + f * (v[seg + 1][1] - v[seg][1]);
                let part = parts[seg];
                if matches!(part, Part::Bed | Part::NotchFloor) && g.is_pool(s) {
                    continue;
                }
                let p = g.surface_point(s, side, n_abs, z_rel, part, epoch);
                let rel = Vector3::from(p) - sensor;
                let d = rel.norm();
                if d > spec.max_range_m || d < 0.5 {
                    continue;
                }
                if rng.random::<f64>() > 1.0 / (1.0 + (d / 15.0).powi(2)) {
                    continue;
                }
                let dir = rel / d;
                let measured = rel + dir * noise.sample(&mut rng);
                // the scan's pose error (sway), as a world-frame displacement of the point
                let err = (jitter * measured + jitter_t) - rel;
                let err = [err.x, err.y, err.z];
                let colour = g.colour(p, part, s, side, epoch);
                let bearing = (rel.y.atan2(rel.x) - headings[k] + 3.0 * PI).rem_euclid(2.0 * PI) - PI;
                let elev = (rel.z / rel.xy().norm().max(1e-9)).atan();
                let seen = bearing.abs() < half_fov && elev.abs() < 21.0f64.to_radians();
                let intensity = match part {
                    Part::Bed | Part::NotchFloor => 40,
                    Part::Wall | Part::Hillslope => 75,
                    _ => 60,
                } + rng.random_range(0..20u16);
                out.push((err, p, colour, seen, intensity, times[k] + rng.random_range(0.0..0.1), part));
            }
            out
        })
        .collect();

    let n: usize = chunks.iter().map(Vec::len).sum();
    let mut map = PointCloud::default();
    map.xyz.reserve(n);
    let mut rgb = Vec::with_capacity(n);
    let mut intensity = Vec::with_capacity(n);
    let mut ptime = Vec::with_capacity(n);
    let mut keyframe = Vec::with_capacity(n);
    let mut true_points = Vec::with_capacity(n);
    let mut true_colour = Vec::with_capacity(n);
    let mut true_part = Vec::with_capacity(n);
    let colour_noise = 6u8;
    let mut crng = ChaCha8Rng::seed_from_u64(seed ^ 0xC010_0C01);
    let anchor = Anchor::new(&smooth, &slam_smooth, &profile);
    for (k, chunk) in chunks.into_iter().enumerate() {
        for (err, p, c, seen, i, t, part) in chunk {
            map.xyz.push(anchor.to_slam(p, err));
            true_points.push(p);
            true_colour.push(c);
            true_part.push(part);
            let stored = if seen {
                let j = |v: u8, r: &mut ChaCha8Rng| {
                    (v as i32 + r.random_range(-(colour_noise as i32)..=colour_noise as i32)).clamp(1, 255) as u16 * 257
                };
                [j(c[0], &mut crng), j(c[1], &mut crng), j(c[2], &mut crng)]
            } else {
                [0, 0, 0]
            };
            rgb.push(stored);
            intensity.push(i);
            ptime.push(t);
            keyframe.push(k as u32);
        }
    }
    map.rgb = Some(rgb);
    map.intensity = Some(intensity);
    map.time = Some(ptime);
    map.keyframe = Some(keyframe);

    let barometer = barometer_series(&truth, &times, seed, barometer_noise_pa, weather_drift_pa_per_h);
    Survey {
        truth: Trajectory { time: Some(times.clone()), xyz: truth },
        smooth_path: smooth,
        slam: Trajectory { time: Some(times), xyz: slam },
        map,
        true_points,
        true_colour,
        true_part,
        barometer,
        drift: profile,
    }
}

/// How a true point maps into the SLAM frame: it moves rigidly with the walking
/// line where it lies (the sway-free path, interpolated between the two keyframes
/// it falls between), the paper's hypothesis that units are internally accurate
/// (section 3.2.2), which is what SLAM's scan-to-map matching makes of overlapping
/// scans: one consistent map whose drift is that of the nearby walk. The walker's
/// sway is motion inside that map, so it does not tear it: a point far off the path
/// does not change its drift as the walker steps from side to side. The observing
/// scan's own pose error (sway) is added on top, rotated into the SLAM frame.
struct Anchor<'a> {
    truth: &'a [[f64; 3]],
    slam: &'a [[f64; 3]],
    /// Each keyframe's rotation SLAM → world (rad).
    yaws: Vec<f64>,
    tree: kiddo::ImmutableKdTree<f64, 2>,
}

impl<'a> Anchor<'a> {
    fn new(truth: &'a [[f64; 3]], slam: &'a [[f64; 3]], drift: &DriftProfile) -> Self {
        let xy: Vec<[f64; 2]> = truth.iter().map(|p| [p[0], p[1]]).collect();
        let tree = kiddo::ImmutableKdTree::new_from_slice(&xy).expect("a trajectory has keyframes");
        let yaws = drift.yaw_rad.clone();
        Anchor { truth, slam, yaws, tree }
    }

    /// A unit is rigid: the LiDAR ranges at true scale; only its keyframe's pose
    /// carries the drift, so the unit is rotated back by its keyframe's yaw.
    fn rigid(&self, k: usize, p: [f64; 3], err: [f64; 3]) -> [f64; 3] {
        let r = [p[0] + err[0] - self.truth[k][0], p[1] + err[1] - self.truth[k][1], p[2] + err[2] - self.truth[k][2]];
        let d = crate::geom::rotate(-self.yaws[k], [r[0], r[1]]);
        [self.slam[k][0] + d[0], self.slam[k][1] + d[1], self.slam[k][2] + r[2]]
    }

    fn to_slam(&self, p: [f64; 3], err: [f64; 3]) -> [f64; 3] {
        let n = self.truth.len();
        let k = self.tree.query(&[p[0], p[1]]).nearest_one::<kiddo::SquaredEuclidean<f64>>().execute().item as usize;
        if n < 2 {
            return self.rigid(k, p, err);
        }
        // the segment (k0, k0+1) the point projects onto
        let (k0, f) = crate::geom::along_polyline(self.truth, k, [p[0], p[1]]);
        let a = self.rigid(k0, p, err);
        let b = self.rigid(k0 + 1, p, err);
        [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2])]
    }
}

/// 50 Hz pressure from the sensor's true altitude through the standard atmosphere,
/// with weather drift, a slow oscillation, noise, jittered sampling and a few gaps;
/// the temperature column is the sensor's (warmer than the air), as Xsens reports it.
fn barometer_series(truth: &[[f64; 3]], times: &[f64], seed: u64, noise_pa: f64, drift_pa_per_h: f64) -> Barometer {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xBA20);
    let noise = Normal::new(0.0, noise_pa.max(1e-9)).unwrap();
    let (t0, t1) = (times[0] - 5.0, times[times.len() - 1] + 5.0);
    let gaps: Vec<(f64, f64)> = (0..3)
        .map(|_| {
            let a = rng.random_range(t0 + 60.0..t1 - 60.0);
            (a, a + rng.random_range(2.0..8.0))
        })
        .collect();
    let phase = rng.random_range(0.0..2.0 * PI);
    let mut b = Barometer { temperature_c: Some(Vec::new()), ..Default::default() };
    let mut k = 0;
    let mut i = 0u64;
    loop {
        let t = t0 + i as f64 * 0.02 + rng.random_range(-0.002..0.002);
        i += 1;
        if t > t1 {
            break;
        }
        if gaps.iter().any(|&(a, z)| t >= a && t <= z) {
            continue;
        }
        while k + 1 < times.len() && times[k + 1] < t {
            k += 1;
        }
        let z = if t <= times[0] {
            truth[0][2]
        } else if k + 1 >= times.len() {
            truth[times.len() - 1][2]
        } else {
            let f = (t - times[k]) / (times[k + 1] - times[k]);
            truth[k][2] + f * (truth[k + 1][2] - truth[k][2])
        };
        let weather = drift_pa_per_h * (t - t0) / 3600.0 + 1.0 * (2.0 * PI * (t - t0) / 2400.0 + phase).sin();
        b.time.push(t);
        b.pressure_pa.push(isa_pressure_pa(z) + weather + noise.sample(&mut rng));
        b.temperature_c.as_mut().unwrap().push(31.0 + 2.0 * ((t - t0) / 1800.0).sin() + rng.random_range(-0.2..0.2));
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::gully::GullySpec;

    #[test]
    fn the_drift_inverts_exactly() {
        let g = Gully::new(GullySpec::default());
        let spec = SurveySpec { points: 20_000, coverage: 0.3, ..SurveySpec::first() };
        let drift = Drift::similarity(0.856, 0.33, 73.0, 1.0).walk(0.01, 2);
        let s = walk(&g, Epoch::From, &spec, &drift, 7, 5.0, 15.0);
        let back = s.drift.correct(&s.slam.xyz, s.truth.xyz[0], drift.f_e);
        for (a, b) in back.iter().zip(&s.truth.xyz) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 1e-6);
            }
        }
        assert!(s.map.len() > 15_000, "{}", s.map.len());
        let coloured = s.map.rgb.as_ref().unwrap().iter().filter(|c| **c != [0, 0, 0]).count();
        let frac = coloured as f64 / s.map.len() as f64;
        assert!((0.05..0.4).contains(&frac), "coloured fraction {frac}");
    }
}
