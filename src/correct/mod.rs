//! DBADC: DOM- and barometer-aided deviation correction (paper section 3.2.2).
//!
//! Takes a SLAM map and keyframe trajectory in the SLAM frame (gravity-aligned,
//! heading unknown, scales drifted) to the site CRS:
//!
//! 1. [`channel`]: the channel area in the DOM (Bradley–Roth) and its centreline.
//! 2. [`path`]: the trajectory's low-pass and densification (Eq. 4–5).
//! 3. [`fit`]: the horizontal similarity with heading drift (Eq. 1–2, generalised),
//!    and without an end point or control points, [`footprint`]: the map laid on the
//!    DOM refines its scale and rotation.
//! 4. [`vertical`]: `f_e` from the barometer or the end elevation (Eq. 3), or a
//!    continuous barometric correction.
//! 5. Units (Eq. 9–11): each map point joins the unit of its nearest densified
//!    trajectory point in XY and moves with the walk where it lies along it, between
//!    that unit and the next (`unit_path = "smoothed"`: of the trajectory smoothed
//!    in XY, a keyframe's sway its own offset from its unit). **Erratum, Eq. 10**: the
//!    paper writes `ũ = u − A_j`, which moves points against their trajectory point;
//!    here `ũ = u + A_j`, then the unit's rotation, so an undrifted survey comes out
//!    unchanged and a drifted one lands on the true surface (tests against truth).
//!
//! Errors are [`CorrectError`]; the pipeline names the files.

pub mod channel;
pub mod fit;
pub mod footprint;
pub mod path;
pub mod quality;
pub mod vertical;

use crate::catalogue::{ControlPoint, ControlTie, EndPoint};
use crate::cloud::PointCloud;
use crate::io::barometer::Barometer;
use crate::io::trajectory::Trajectory;
use crate::params::{Params, UnitPath, VerticalMode};
use crate::raster::Gray;
use channel::ChannelError;
use fit::{Centreline, Tie, Warp};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use serde::Serialize;
use vertical::{VerticalError, VerticalInputs};

/// Fewest keyframes a trajectory can be corrected from.
pub const MIN_KEYFRAMES: usize = 5;
/// Median XY distance (m) of map points to the trajectory above which the map is
/// taken to be in another frame than the trajectory.
pub const MAX_MAP_OFFSET_M: f64 = 150.0;

/// Why an epoch cannot be corrected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CorrectError {
    #[error("the trajectory has {found} keyframes; at least {MIN_KEYFRAMES} are needed")]
    TooFewKeyframes { found: usize },
    #[error("the orthophoto does not cover the start point ({x:.1}, {y:.1})")]
    StartOutsideDom { x: f64, y: f64 },
    #[error("the orthophoto does not cover the end point ({x:.1}, {y:.1})")]
    EndOutsideDom { x: f64, y: f64 },
    #[error(
        "the fit failed: the corrected path lies an RMS {residual_m:.1} m from the orthophoto's channel centreline, more than {MAX_RESIDUAL_WIDTHS} × the channel's mean width ({width_m:.1} m); check `start`, `end` and the orthophoto"
    )]
    FitFailed { residual_m: f64, width_m: f64 },
    #[error(
        "no channel found in the orthophoto within {searched_m} m of the start point: check `start`, or lower `bradley_t`"
    )]
    NoChannelNearStart { searched_m: f64 },
    #[error("the channel found in the orthophoto is only {length_m:.0} m long: check the DOM and `bradley_window_m`")]
    ChannelTooShort { length_m: f64 },
    #[error("the barometer (times {:.1}..{:.1} s) does not overlap the trajectory ({:.1}..{:.1} s): different clocks?", barometer.0, barometer.1, trajectory.0, trajectory.1)]
    BarometerNoOverlap { barometer: (f64, f64), trajectory: (f64, f64) },
    #[error(
        "the barometer (times {:.1}..{:.1} s) has no sample within 60 s of the walk's {} keyframe ({t:.1} s): the climb cannot be measured; give the end point's elevation in the catalogue and drop the barometer, or supply the complete pressure log",
        barometer.0, barometer.1, if *last { "last" } else { "first" }
    )]
    BarometerUncovered { last: bool, t: f64, barometer: (f64, f64) },
    #[error("control[{index}] is tied to a time, but the trajectory has no times: tie it by `slam = [x, y]` instead")]
    ControlNoTimes { index: usize },
    #[error("control[{index}] {why}")]
    ControlOffWalk { index: usize, why: String },
    #[error("the trajectory has no times, so the barometer cannot be read at its keyframes")]
    NoTrajectoryTimes,
    #[error("no vertical reference: give a barometer or an end point with an elevation")]
    NoVerticalReference,
    #[error("the trajectory climbs only {delta_m:.2} m in the SLAM frame: no vertical scale can be fitted")]
    FlatTrajectory { delta_m: f64 },
    #[error(
        "the map's points lie a median {median_m:.0} m from the trajectory: map and trajectory are not in the same SLAM frame"
    )]
    MapFarFromTrajectory { median_m: f64 },
}

/// The inputs of one epoch's correction, in memory.
pub struct Inputs<'a> {
    pub dom: &'a Gray,
    pub trajectory: &'a Trajectory,
    pub barometer: Option<&'a Barometer>,
    pub start: [f64; 3],
    pub end: Option<EndPoint>,
    /// Horizontal standard uncertainty of `start` (m); 0: exact.
    pub start_sigma_m: f64,
    pub control: &'a [ControlPoint],
    /// The SLAM-frame map, whose footprint on the DOM refines the fit ([`footprint`]).
    pub map: Option<&'a PointCloud>,
    pub params: &'a Params,
}

/// The referred end point's horizontal uncertainty (m): a referred point is taken
/// as exact, and this keeps the fit from trading it against the centreline.
const END_SIGMA_M: f64 = 0.05;

/// How far (m) a control point's SLAM-frame position may lie from the walk.
const MAX_SLAM_TIE_M: f64 = 30.0;

/// One control point as the correction fitted it.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct ControlReport {
    pub point: Vec<f64>,
    pub accuracy_m: f64,
    /// Path fraction (0–1) of the walk where it is tied.
    pub path_fraction: f64,
    /// Horizontal distance of the corrected tied position from the point (m).
    pub miss_m: f64,
    /// Vertical miss before the control points' elevation adjustment (m), when
    /// the point has an elevation.
    pub miss_z_before_m: Option<f64>,
}

/// The correction along the walk, sampled.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct AlongSample {
    /// Horizontal distance walked from the start, corrected (m).
    pub distance_m: f64,
    pub f_h: f64,
    /// Rotation from the SLAM frame to the CRS there (degrees counter-clockwise).
    pub rotation_deg: f64,
    /// The corrected path's horizontal standard uncertainty there (m), as
    /// `keyframe_horizontal_uncertainty_m` gives it.
    #[serde(default)]
    pub horizontal_uncertainty_m: Option<f64>,
}

/// A fitted correction: everything needed to move trajectory and map points.
#[derive(Debug, Clone)]
pub struct Correction {
    pub warp: Warp,
    pub f_e: f64,
    pub start: [f64; 3],
    /// The first raw keyframe (SLAM frame): the start.
    pub origin: [f64; 3],
    /// The densified SLAM keyframes: the units' division index. The units move with
    /// the keyframes as recorded (the scans were registered at those poses), so
    /// these are not low-passed.
    pub dense: path::DensePath,
    /// The corrected units (site CRS).
    pub dense_corrected: Vec<[f64; 3]>,
    /// The smoothed, densified SLAM path the fit used (Eq. 4), and corrected: the
    /// basis of chainage and cross-section planes.
    pub smooth: path::DensePath,
    pub smooth_corrected: Vec<[f64; 3]>,
    /// The DOM centreline (site CRS).
    pub centreline: Vec<[f64; 2]>,
    pub report: CorrectionReport,
}

/// What `correction.json` holds (contract section 3 keys first).
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct CorrectionReport {
    pub f_h: f64,
    pub f_e: f64,
    pub yaw_deg: f64,
    /// The corrected trajectory's first and last keyframes; null for a georeferenced
    /// epoch without a trajectory.
    pub trajectory_start: Option<[f64; 3]>,
    pub trajectory_end: Option<[f64; 3]>,
    /// Heading drift removed over the whole path (degrees).
    pub heading_drift_deg: f64,
    /// RMS distance of the corrected path from where it keeps beside the DOM
    /// centreline, `centreline_offset_m` to its side (m).
    pub fit_residual_m: f64,
    /// The walk's fitted distance from the DOM centreline (m, positive to the
    /// centreline's left looking up the walk): where one wall is lit and the other
    /// in shade, the channel's centreline lies off the bed by metres. 0 unless
    /// `walk_beside_centreline` is set and the distance fits the DOM better.
    #[serde(default)]
    pub centreline_offset_m: f64,
    /// Mean width of the orthophoto's channel (its area over its centreline's
    /// length, m): the fit fails when `fit_residual_m` exceeds it.
    #[serde(default)]
    pub channel_width_m: f64,
    /// Length of the matched DOM centreline fragment (m).
    pub fragment_length_m: f64,
    pub fragment_chainage_m: [f64; 2],
    /// Fragment matching's own estimate, before refinement.
    pub coarse_f_h: f64,
    pub coarse_yaw_deg: f64,
    pub coarse_score: f64,
    /// Miss of the referred end point after the fit (m), when one was given.
    pub end_point_miss_m: Option<f64>,
    /// The rotation averaged over the walk (degrees); `yaw_deg` is the start's.
    #[serde(default)]
    pub yaw_mean_deg: f64,
    /// The start's fitted horizontal offset from `start` (m), when `start` was given
    /// with an accuracy (`start_accuracy_m`).
    #[serde(default)]
    pub start_shift_m: [f64; 2],
    #[serde(default)]
    pub control_points: Vec<ControlReport>,
    /// Scale and rotation along the walk (at its start, at every node of the
    /// correction and every 50 m); `f_h` is their mean.
    #[serde(default)]
    pub along: Vec<AlongSample>,
    /// Each keyframe's horizontal standard uncertainty (m, radial) after the
    /// correction, in keyframe order: what the ties (start, end, control points,
    /// each with its accuracy), the drift priors and the orthophoto's channel leave
    /// of the fit's freedom (the fit's covariance, from the curvature of its
    /// objective at the minimum, carried to each keyframe); where the map's
    /// footprint set the scale, the scale's share is the footprint's
    /// (`footprint.scale_sigma`) and the rest the fit's with its scale held. It does not know of a
    /// bias the channel's centreline may have (one wall lit, the other in shade),
    /// so where the channel alone constrains the walk it is a floor, not a bound.
    /// None where the fit's curvature does not pin it (and for a georeferenced epoch).
    #[serde(default)]
    pub keyframe_horizontal_uncertainty_m: Option<Vec<f64>>,
    /// The largest of them (m): at the end of the walk without an end point.
    #[serde(default)]
    pub horizontal_uncertainty_max_m: Option<f64>,
    pub vertical_source: vertical::VerticalSource,
    pub l_e_m: f64,
    pub delta_l_e_m: f64,
    pub barometer_climb_m: Option<f64>,
    pub weather_drift_removed_m: Option<f64>,
    /// The standard uncertainty of the corrected walk's elevation at its end,
    /// relative to its start (m): what the vertical reference leaves unknown of the
    /// climb (the barometer's weather drift where it was not removed, the weather
    /// fit's uncertainty where it was, a referred end elevation's accuracy), and
    /// past the last control point with an elevation, the share of the walk beyond
    /// it. It grows along the walk from none at the start. The elevation RMSE in
    /// `quality` is against the barometer itself, which shares its weather, and
    /// does not show it. None for a georeferenced epoch.
    #[serde(default)]
    pub elevation_uncertainty_m: Option<f64>,
    /// The barometer's weather drift fitted jointly with the vertical scale (a
    /// barometer and no end elevation): what it found, with its uncertainty, and
    /// whether the correction uses it.
    #[serde(default)]
    pub weather_fit: Option<vertical::WeatherFit>,
    /// The map's footprint on the DOM: the scale and rotation it added to the
    /// centreline fit's (none with an end point or control points, or with
    /// `fit_map_footprint = false`).
    #[serde(default)]
    pub footprint: Option<footprint::FootprintFit>,
    /// The corrected keyframes outside the orthophoto's channel: none, where the
    /// correction holds (null for a georeferenced epoch).
    #[serde(default)]
    pub outside_channel: Option<OutsideChannel>,
    pub keyframes: usize,
    pub dense_points: usize,
    pub unit_spacing_m: f64,
    pub channel_pixels: usize,
    /// The paper's Tables 3 and 4 against the references at hand.
    pub quality: quality::Quality,
    /// The epoch was georeferenced already: no correction was fitted, and the
    /// values above are the identity's.
    #[serde(default)]
    pub georeferenced: bool,
}

/// A fit whose RMS distance to the channel's centreline exceeds this many channel
/// widths has put the walk outside the channel: a failure, not a result (the
/// walker is always inside it, so a fit that holds lies within half a width).
pub const MAX_RESIDUAL_WIDTHS: f64 = 1.0;

/// The channel's mean width: its area over its centreline's length.
fn channel_width(ch: &channel::Channel, pixel_m: f64) -> f64 {
    let area = ch.mask.iter().filter(|&&m| m).count() as f64 * pixel_m * pixel_m;
    let length: f64 = ch.centreline.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum();
    if length > 0.0 { area / length } else { 0.0 }
}

/// Fits the correction of one epoch.
pub fn fit_correction(inp: &Inputs) -> Result<Correction, CorrectError> {
    let traj = inp.trajectory;
    if traj.len() < MIN_KEYFRAMES {
        return Err(CorrectError::TooFewKeyframes { found: traj.len() });
    }
    let p = inp.params;
    let start_xy = [inp.start[0], inp.start[1]];
    if inp.dom.pixel_of(start_xy[0], start_xy[1]).is_none() {
        return Err(CorrectError::StartOutsideDom { x: start_xy[0], y: start_xy[1] });
    }
    let ch = channel::extract(inp.dom, p.bradley_window_m, p.bradley_t, start_xy).map_err(|e| match e {
        ChannelError::StartOutside => CorrectError::StartOutsideDom { x: start_xy[0], y: start_xy[1] },
        ChannelError::NoChannelNearStart { searched_m } => CorrectError::NoChannelNearStart { searched_m },
        ChannelError::TooShort { length_m } => CorrectError::ChannelTooShort { length_m },
    })?;
    if let Some(e) = inp.end
        && inp.dom.pixel_of(e.xy[0], e.xy[1]).is_none()
    {
        return Err(CorrectError::EndOutsideDom { x: e.xy[0], y: e.xy[1] });
    }
    let centre = Centreline::new(&ch.centreline, 0.5);
    let width_m = channel_width(&ch, inp.dom.pixel_m());

    let smoothed = path::lowpass(&traj.xyz, p.lowpass_wavelength_m);
    let smooth = path::densify(&smoothed, traj.time.as_deref(), p.unit_spacing_m);
    let origin = traj.xyz[0];
    let xy: Vec<[f64; 2]> = smooth.xyz.iter().map(|q| [q[0], q[1]]).collect();
    // the dense path starts where the smoothed first keyframe is; the raw first
    // keyframe is the referred start point
    let off = [smooth.xyz[0][0] - origin[0], smooth.xyz[0][1] - origin[1]];
    let base = |w: &Warp| {
        let d = w.apply(0.0, off);
        [start_xy[0] + w.shift[0] + d[0], start_xy[1] + w.shift[1] + d[1]]
    };
    let last = smooth.xyz.len() - 1;
    let q_last = traj.xyz[traj.len() - 1];
    let mut ties: Vec<Tie> = inp
        .end
        .map(|e| Tie {
            xy: e.xy,
            index: last,
            offset: [q_last[0] - smooth.xyz[last][0], q_last[1] - smooth.xyz[last][1]],
            sigma_m: END_SIGMA_M,
        })
        .into_iter()
        .collect();
    let first_control = ties.len();
    for (i, cp) in inp.control.iter().enumerate() {
        ties.push(control_tie(i, cp, traj, &smooth)?);
    }
    let mut h = fit::fit(&xy, &smooth.frac, base, &centre, &ties, inp.start_sigma_m, width_m, p.walk_beside_centreline);
    if h.residual_m.is_nan() || h.residual_m > MAX_RESIDUAL_WIDTHS * width_m {
        return Err(CorrectError::FitFailed { residual_m: h.residual_m, width_m });
    }

    // the units: the recorded keyframes densified (paper), starting at the referred
    // start; or that path smoothed in XY with the keyframes' own elevations (a point
    // hangs from the height the walk had there; the low-pass would cut the bed's
    // steps), starting where the smoothed first keyframe is
    let dense = match p.unit_path {
        UnitPath::Keyframes => path::densify(&traj.xyz, traj.time.as_deref(), p.unit_spacing_m),
        UnitPath::Smoothed => {
            let units: Vec<[f64; 3]> = smoothed.iter().zip(&traj.xyz).map(|(s, r)| [s[0], s[1], r[2]]).collect();
            path::densify(&units, traj.time.as_deref(), p.unit_spacing_m)
        }
    };
    let unit_start = |w: &Warp| match p.unit_path {
        UnitPath::Keyframes => [start_xy[0] + w.shift[0], start_xy[1] + w.shift[1]],
        UnitPath::Smoothed => base(w),
    };

    let zs = (traj.xyz[0][2], traj.xyz[traj.len() - 1][2]);
    let keyframe_z: Vec<f64> = traj.xyz.iter().map(|q| q[2]).collect();
    let v = vertical::vertical(&VerticalInputs {
        barometer: inp.barometer,
        t_first_last: traj.time.as_ref().map(|t| (t[0], t[t.len() - 1])),
        z_first_last: zs,
        start_z: inp.start[2],
        end_z: inp.end.and_then(|e| e.z),
        dense_time: dense.time.as_deref(),
        continuous: p.vertical == VerticalMode::Continuous,
        keyframes: traj.time.as_deref().map(|t| (t, &keyframe_z[..])),
    })
    .map_err(|e| match e {
        VerticalError::NoReference => CorrectError::NoVerticalReference,
        VerticalError::NoTimes => CorrectError::NoTrajectoryTimes,
        VerticalError::NoOverlap { barometer, trajectory } => {
            CorrectError::BarometerNoOverlap { barometer, trajectory }
        }
        VerticalError::Uncovered { last, t, barometer } => CorrectError::BarometerUncovered { last, t, barometer },
        VerticalError::Flat { delta_m } => CorrectError::FlatTrajectory { delta_m },
    })?;

    // without an end point or control points, the map's footprint on the DOM
    // refines the centreline fit's scale and rotation (with control points, the
    // footprint past the last of them made the end worse: 0.01-0.10 % to 0.07-0.37 %
    // with two on gullygen)
    let footprint = match inp.map {
        Some(map) if p.fit_map_footprint && ties.is_empty() => {
            let fp = footprint::Footprint::new(map, &dense);
            let found = footprint::refine(&fp, &dense, unit_start, &h.warp, inp.dom);
            if found.applied {
                h.warp = footprint::perturbed(&h.warp, found.scale, found.rotation_deg.to_radians());
                let placed = fit::place(&xy, &smooth.frac, &h.warp, base(&h.warp));
                let every: Vec<usize> = (0..placed.len()).collect();
                (h.residual_m, h.fragment_m) = fit::keeping_beside(&centre, &placed, &every, h.offset_m);
            }
            Some(found)
        }
        _ => None,
    };
    let factor_z = |z: f64| inp.start[2] + v.f_e * (z - origin[2]);
    let placed_smooth = fit::place(&xy, &smooth.frac, &h.warp, base(&h.warp));
    let mut smooth_corrected: Vec<[f64; 3]> =
        placed_smooth.iter().zip(&smooth.xyz).map(|(q, t)| [q[0], q[1], factor_z(t[2])]).collect();
    let xy_units: Vec<[f64; 2]> = dense.xyz.iter().map(|q| [q[0], q[1]]).collect();
    let placed = fit::place(&xy_units, &dense.frac, &h.warp, unit_start(&h.warp));
    let mut dense_corrected: Vec<[f64; 3]> = placed
        .iter()
        .enumerate()
        .map(|(j, q)| {
            let z = match &v.dense_z {
                Some(z) => z[j],
                None => factor_z(dense.xyz[j][2]),
            };
            [q[0], q[1], z]
        })
        .collect();
    // control points with an elevation: the vertical correction passes through
    // them, adjusted linearly in the path walked between them (none at the start)
    let mut z_nodes: Vec<(f64, f64)> = vec![(0.0, 0.0)];
    let mut control_points = Vec::new();
    for (i, cp) in inp.control.iter().enumerate() {
        let t = &ties[first_control + i];
        let u = smooth.frac[t.index];
        let miss_z = cp.z.map(|z| smooth_corrected[t.index][2] - z);
        if let Some(m) = miss_z {
            z_nodes.push((u, -m));
        }
        control_points.push(ControlReport {
            point: [cp.xy[0], cp.xy[1]].into_iter().chain(cp.z).collect(),
            accuracy_m: cp.accuracy_m,
            path_fraction: u,
            miss_m: h.tie_miss_m[first_control + i],
            miss_z_before_m: miss_z,
        });
    }
    if z_nodes.len() > 1 {
        z_nodes.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (us, dzs): (Vec<f64>, Vec<f64>) = z_nodes.into_iter().unzip();
        let dz = |u: f64| fit::piecewise_linear(&us, &dzs, u);
        smooth_corrected.iter_mut().zip(&smooth.frac).for_each(|(q, &u)| q[2] += dz(u));
        dense_corrected.iter_mut().zip(&dense.frac).for_each(|(q, &u)| q[2] += dz(u));
    }
    // past the last control point with an elevation, what the reference leaves
    // unknown over the share of the walk beyond it (the climb taken as the path's)
    let last_z_tie =
        control_points.iter().filter(|c| c.miss_z_before_m.is_some()).map(|c| c.path_fraction).fold(0.0, f64::max);
    let elevation_sigma = if inp.end.and_then(|e| e.z).is_some() && v.source != vertical::VerticalSource::Barometer {
        v.end_sigma_m
    } else {
        v.end_sigma_m * (1.0 - last_z_tie)
    };
    // where the footprint found the scale, its uncertainty is the footprint's
    // (the rotation's stays the centreline fit's: docs/accuracy.md, "How well the
    // footprint knows its scale")
    if let Some(f) = footprint.as_ref().filter(|f| f.applied)
        && let (Some(ss), Some(held)) = (f.scale_sigma, &h.sigma_scale_held_m)
    {
        h.sigma_m = fit::sigma_about_start(&placed_smooth, held, ss);
    }
    let sigma = h.sigma_m.iter().all(|s| s.is_finite()).then_some(&h.sigma_m);
    let along = along_samples(&h.warp, &smooth.frac, &placed_smooth, sigma.map(Vec::as_slice));
    let keyframe_sigma: Option<Vec<f64>> = sigma.map(|s| smooth.keyframe_at.iter().map(|&i| s[i]).collect());
    let mut corr = Correction {
        warp: h.warp.clone(),
        f_e: v.f_e,
        start: inp.start,
        origin,
        dense_corrected,
        smooth,
        smooth_corrected,
        centreline: ch.centreline.clone(),
        report: CorrectionReport {
            f_h: h.warp.mean_scale(),
            f_e: v.f_e,
            yaw_deg: h.warp.yaw().to_degrees(),
            trajectory_start: None,
            trajectory_end: None,
            heading_drift_deg: h.warp.drift().to_degrees(),
            fit_residual_m: h.residual_m,
            centreline_offset_m: h.offset_m,
            channel_width_m: width_m,
            fragment_length_m: (h.fragment_m[1] - h.fragment_m[0]).abs(),
            fragment_chainage_m: h.fragment_m,
            coarse_f_h: h.coarse.0,
            coarse_yaw_deg: h.coarse.1.to_degrees(),
            coarse_score: h.coarse.2,
            end_point_miss_m: inp.end.map(|_| h.tie_miss_m[0]),
            yaw_mean_deg: h.warp.mean_rotation().to_degrees(),
            start_shift_m: h.warp.shift,
            control_points,
            along,
            horizontal_uncertainty_max_m: keyframe_sigma.as_ref().map(|s| s.iter().copied().fold(0.0, f64::max)),
            keyframe_horizontal_uncertainty_m: keyframe_sigma,
            vertical_source: v.source,
            l_e_m: v.l_e,
            delta_l_e_m: v.delta_l_e,
            barometer_climb_m: v.barometer_climb_m,
            weather_drift_removed_m: v.drift_removed_m,
            elevation_uncertainty_m: Some(elevation_sigma),
            weather_fit: v.weather,
            footprint,
            outside_channel: None,
            keyframes: traj.len(),
            dense_points: dense.xyz.len(),
            unit_spacing_m: p.unit_spacing_m,
            channel_pixels: ch.channel_pixels,
            quality: quality::Quality::default(),
            georeferenced: false,
        },
        dense,
    };
    let t = corr.correct_trajectory(traj);
    corr.report.outside_channel = Some(outside_channel(&t, &ch, inp.dom));
    corr.report.trajectory_start = t.xyz.first().copied();
    corr.report.trajectory_end = t.xyz.last().copied();
    corr.report.quality = quality::quality(&corr, traj, &t, inp.end, inp.barometer);
    Ok(corr)
}

/// The corrected keyframes that lie outside the orthophoto's channel (the walker is
/// always inside it), and the farthest of them from it.
fn outside_channel(t: &Trajectory, ch: &channel::Channel, dom: &Gray) -> OutsideChannel {
    let (w, h) = (dom.width, dom.height);
    let outside: Vec<bool> = ch.mask.iter().map(|m| !m).collect();
    let mut far: Option<Vec<f64>> = None;
    let (mut keyframes, mut farthest_m) = (0, 0.0f64);
    for q in &t.xyz {
        let d = match dom.pixel_of(q[0], q[1]) {
            Some((c, r)) if ch.mask[r * w + c] => continue,
            Some((c, r)) => {
                let far = far.get_or_insert_with(|| crate::raster::mask::distance_inside(&outside, w, h));
                far[r * w + c] * dom.pixel_m()
            }
            None => f64::INFINITY,
        };
        keyframes += 1;
        farthest_m = farthest_m.max(d);
    }
    OutsideChannel { keyframes, farthest_m }
}

/// `correction.json` `outside_channel`.
#[derive(Debug, Clone, Copy, Serialize, serde::Deserialize, PartialEq)]
pub struct OutsideChannel {
    /// Corrected keyframes outside the orthophoto's channel (its Bradley–Roth mask).
    pub keyframes: usize,
    /// How far the farthest of them lies from the channel (m; null off the DOM).
    #[serde(deserialize_with = "crate::geom::nan_if_null")]
    pub farthest_m: f64,
}

/// Whether control point `i` can be tied to the walk `traj`: its time within the
/// walk's, or its SLAM position near a keyframe.
pub fn check_control(i: usize, cp: &ControlPoint, traj: &Trajectory) -> Result<(), CorrectError> {
    match cp.tie {
        ControlTie::Time(t) => {
            let kt = traj.time.as_ref().ok_or(CorrectError::ControlNoTimes { index: i })?;
            let (t0, t1) = (kt[0], kt[kt.len() - 1]);
            if t < t0 - 1.0 || t > t1 + 1.0 {
                return Err(CorrectError::ControlOffWalk {
                    index: i,
                    why: format!("is tied to time {t:.1} s, outside the walk's {t0:.1}..{t1:.1} s"),
                });
            }
        }
        ControlTie::Slam(q) => {
            let d = traj.xyz.iter().map(|p| (p[0] - q[0]).hypot(p[1] - q[1])).fold(f64::INFINITY, f64::min);
            if d > MAX_SLAM_TIE_M {
                return Err(CorrectError::ControlOffWalk {
                    index: i,
                    why: format!(
                        "is tied to the SLAM position ({:.1}, {:.1}), {d:.0} m from the walk's nearest keyframe (at most {MAX_SLAM_TIE_M} m)",
                        q[0], q[1]
                    ),
                });
            }
        }
    }
    Ok(())
}

/// Where control point `i` lies on the smoothed dense path.
fn control_tie(i: usize, cp: &ControlPoint, traj: &Trajectory, smooth: &path::DensePath) -> Result<Tie, CorrectError> {
    check_control(i, cp, traj)?;
    let nearest = |q: [f64; 2]| {
        (0..smooth.xyz.len())
            .min_by(|&a, &b| {
                let d = |j: usize| (smooth.xyz[j][0] - q[0]).hypot(smooth.xyz[j][1] - q[1]);
                d(a).total_cmp(&d(b))
            })
            .expect("a dense path has points")
    };
    let (index, slam) = match (cp.tie, traj.time.as_ref(), smooth.time.as_ref()) {
        (ControlTie::Time(t), Some(kt), Some(dt)) => {
            // the keyframe nearest in time, and the dense point of its time
            let k = kt.partition_point(|&v| v < t).min(kt.len() - 1);
            let k = if k > 0 && (kt[k - 1] - t).abs() < (kt[k] - t).abs() { k - 1 } else { k };
            (dt.partition_point(|&v| v < kt[k]).min(dt.len() - 1), [traj.xyz[k][0], traj.xyz[k][1]])
        }
        (ControlTie::Slam(q), _, _) => (nearest(q), q),
        _ => return Err(CorrectError::ControlNoTimes { index: i }),
    };
    let p = smooth.xyz[index];
    Ok(Tie { xy: cp.xy, index, offset: [slam[0] - p[0], slam[1] - p[1]], sigma_m: cp.accuracy_m })
}

/// The correction's scale and rotation at the start, at its nodes and every 50 m.
fn along_samples(warp: &Warp, frac: &[f64], placed: &[[f64; 2]], sigma: Option<&[f64]>) -> Vec<AlongSample> {
    let mut out = Vec::new();
    let mut walked = 0.0;
    let mut next = 0.0;
    let mut node = 1;
    for i in 0..frac.len() {
        if i > 0 {
            walked += (placed[i][0] - placed[i - 1][0]).hypot(placed[i][1] - placed[i - 1][1]);
        }
        let at_node = node < warp.nodes.len() && frac[i] >= warp.nodes[node];
        if walked >= next || at_node || i + 1 == frac.len() {
            out.push(AlongSample {
                distance_m: walked,
                f_h: warp.scale_at(frac[i]),
                rotation_deg: warp.rotation_at(frac[i]).to_degrees(),
                horizontal_uncertainty_m: sigma.map(|s| s[i]),
            });
            if walked >= next {
                next += 50.0;
            }
            if at_node {
                node += 1;
            }
        }
    }
    out
}

/// The correction of a georeferenced epoch: none. Its trajectory, in site.crs
/// already, is densified into units and low-passed into the chainage path as
/// DBADC's is, and every point and keyframe stays where it is.
pub fn identity(traj: &Trajectory, p: &Params) -> Result<Correction, CorrectError> {
    if traj.len() < MIN_KEYFRAMES {
        return Err(CorrectError::TooFewKeyframes { found: traj.len() });
    }
    let smooth =
        path::densify(&path::lowpass(&traj.xyz, p.lowpass_wavelength_m), traj.time.as_deref(), p.unit_spacing_m);
    let dense = path::densify(&traj.xyz, traj.time.as_deref(), p.unit_spacing_m);
    let first = traj.xyz[0];
    Ok(Correction {
        warp: Warp::similarity(1.0, 0.0, 0.0),
        f_e: 1.0,
        start: first,
        origin: first,
        dense_corrected: dense.xyz.clone(),
        smooth_corrected: smooth.xyz.clone(),
        centreline: Vec::new(),
        report: georeferenced_report(Some(traj), dense.xyz.len(), p),
        smooth,
        dense,
    })
}

/// What `correction.json` says of a georeferenced epoch: the identity, and the
/// trajectory's ends where it has one (`trajectory` None: an epoch without one).
pub fn georeferenced_report(trajectory: Option<&Trajectory>, dense_points: usize, p: &Params) -> CorrectionReport {
    let length = trajectory.map_or(0.0, Trajectory::horizontal_length);
    CorrectionReport {
        f_h: 1.0,
        f_e: 1.0,
        yaw_deg: 0.0,
        trajectory_start: trajectory.and_then(|t| t.xyz.first().copied()),
        trajectory_end: trajectory.and_then(|t| t.xyz.last().copied()),
        heading_drift_deg: 0.0,
        fit_residual_m: 0.0,
        centreline_offset_m: 0.0,
        channel_width_m: 0.0,
        fragment_length_m: 0.0,
        fragment_chainage_m: [0.0, length],
        coarse_f_h: 1.0,
        coarse_yaw_deg: 0.0,
        coarse_score: 0.0,
        end_point_miss_m: None,
        yaw_mean_deg: 0.0,
        start_shift_m: [0.0; 2],
        control_points: Vec::new(),
        along: Vec::new(),
        keyframe_horizontal_uncertainty_m: None,
        horizontal_uncertainty_max_m: None,
        vertical_source: vertical::VerticalSource::Georeferenced,
        l_e_m: 0.0,
        delta_l_e_m: 0.0,
        barometer_climb_m: None,
        weather_drift_removed_m: None,
        elevation_uncertainty_m: None,
        weather_fit: None,
        footprint: None,
        outside_channel: None,
        keyframes: trajectory.map_or(0, Trajectory::len),
        dense_points,
        unit_spacing_m: p.unit_spacing_m,
        channel_pixels: 0,
        quality: quality::Quality::default(),
        georeferenced: true,
    }
}

impl Correction {
    /// Moves a SLAM point that belongs to dense unit `j` with the walk where the
    /// point lies along it: between `j` and the neighbour on the point's side, at the
    /// point's projection on the segment between them, the units' corrected places
    /// and rotations interpolated there. A unit moved rigidly would carry the offset
    /// along the walk from its own place at the SLAM frame's scale, a saw-tooth of
    /// up to (f_h − 1) × half the unit spacing along the walk and, where the walk
    /// climbs, (1/f_e − 1) × its gradient × that spacing vertically (±2–7 cm on
    /// `synth` and gullygen at 0.5 m units), which no rigid reach of the
    /// registration takes out.
    fn move_with(&self, j: usize, q: [f64; 3]) -> [f64; 3] {
        let xyz = &self.dense.xyz;
        let (a, f) = crate::geom::along_polyline(xyz, j, [q[0], q[1]]);
        let b = (a + 1).min(xyz.len() - 1);
        let lerp = |u: [f64; 3], v: [f64; 3]| -> [f64; 3] { std::array::from_fn(|k| u[k] + f * (v[k] - u[k])) };
        let t = lerp(xyz[a], xyz[b]);
        let c = lerp(self.dense_corrected[a], self.dense_corrected[b]);
        let frac = self.dense.frac[a] + f * (self.dense.frac[b] - self.dense.frac[a]);
        let d = crate::geom::rotate(self.warp.rotation_at(frac), [q[0] - t[0], q[1] - t[1]]);
        [c[0] + d[0], c[1] + d[1], c[2] + (q[2] - t[2])]
    }

    /// The corrected keyframes: each keyframe is a unit point, corrected with it (an
    /// offset from the unit, were there one, scaled and rotated with it).
    pub fn correct_trajectory(&self, raw: &Trajectory) -> Trajectory {
        let xyz = raw
            .xyz
            .iter()
            .enumerate()
            .map(|(k, q)| {
                let j = self.dense.keyframe_at[k.min(self.dense.keyframe_at.len() - 1)];
                let t = self.dense.xyz[j];
                let c = self.dense_corrected[j];
                let d = self.warp.apply(self.dense.frac[j], [q[0] - t[0], q[1] - t[1]]);
                [c[0] + d[0], c[1] + d[1], c[2] + self.f_e * (q[2] - t[2])]
            })
            .collect();
        Trajectory { time: raw.time.clone(), xyz }
    }

    /// The corrected map: each point joins its nearest dense unit (XY) and moves with
    /// the walk there ([`Self::move_with`]); the unit index is kept as the `unit`
    /// attribute.
    pub fn correct_map(&self, map: &PointCloud) -> Result<PointCloud, CorrectError> {
        let xy: Vec<[f64; 2]> = self.dense.xyz.iter().map(|q| [q[0], q[1]]).collect();
        let tree = ImmutableKdTree::new_from_slice(&xy).expect("a dense path has points");
        // a map in another frame than the trajectory: refuse before moving anything
        let step = (map.len() / 2000).max(1);
        let median = crate::geom::median(
            map.xyz
                .iter()
                .step_by(step)
                .map(|p| tree.query(&[p[0], p[1]]).nearest_one::<SquaredEuclidean<f64>>().execute().distance.sqrt())
                .collect(),
        );
        if median > MAX_MAP_OFFSET_M {
            return Err(CorrectError::MapFarFromTrajectory { median_m: median });
        }
        crate::progress::begin(map.len());
        let moved: Vec<([f64; 3], u32)> = map
            .xyz
            .par_iter()
            .enumerate()
            .map(|(i, p)| {
                crate::progress::tick(i);
                let j = tree.query(&[p[0], p[1]]).nearest_one::<SquaredEuclidean<f64>>().execute().item as usize;
                (self.move_with(j, *p), j as u32)
            })
            .collect();
        crate::progress::end();
        let mut out = map.clone();
        out.xyz = moved.iter().map(|m| m.0).collect();
        out.unit = Some(moved.iter().map(|m| m.1).collect());
        Ok(out)
    }
}

/// Table 3–4 figures of a corrected (or raw) trajectory against a reference one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct TrajectoryErrors {
    /// Horizontal distance between the end points (m).
    pub end_point_bias_m: f64,
    /// End-point bias over the reference's start–end displacement (%).
    pub displacement_error_pct: f64,
    /// |horizontal path length − reference's| over the reference's (%).
    pub distance_error_pct: f64,
    /// Mean elevation difference (m), keyframe by keyframe.
    pub elevation_bias_m: f64,
    pub elevation_rmse_m: f64,
}

/// Compares a trajectory with a reference of the same keyframes.
pub fn trajectory_errors(t: &[[f64; 3]], reference: &[[f64; 3]]) -> TrajectoryErrors {
    let n = t.len().min(reference.len());
    let (a, b) = (t[n - 1], reference[n - 1]);
    let bias = (a[0] - b[0]).hypot(a[1] - b[1]);
    let disp = (b[0] - reference[0][0]).hypot(b[1] - reference[0][1]);
    let len = |p: &[[f64; 3]]| p[..n].windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum::<f64>();
    let dz: Vec<f64> = (0..n).map(|i| t[i][2] - reference[i][2]).collect();
    TrajectoryErrors {
        end_point_bias_m: bias,
        displacement_error_pct: 100.0 * bias / disp.max(1e-9),
        distance_error_pct: 100.0 * (len(t) - len(reference)).abs() / len(reference).max(1e-9),
        elevation_bias_m: dz.iter().sum::<f64>() / n as f64,
        elevation_rmse_m: (dz.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A map point moves with the walk where it lies along it, not rigidly with the
    /// nearest unit: on a straight walk climbing 1 in 5, corrected by f_h 1.1 and a
    /// vertical factor of 2, every point between two units (0.5 m apart) lands on
    /// its true place. Moved rigidly with the nearest unit, a point 0.2 m past it
    /// lands 2 cm short along the walk and 4 cm low.
    #[test]
    fn a_point_between_two_units_moves_with_the_walk_there() {
        let p = Params::default();
        let traj = Trajectory { time: None, xyz: (0..41).map(|i| [i as f64, 0.0, 0.2 * i as f64]).collect() };
        let mut c = identity(&traj, &p).unwrap();
        let (f_h, f_e) = (1.1, 2.0);
        c.warp = Warp::similarity(f_h, 0.0, 0.0);
        c.dense_corrected = c.dense.xyz.iter().map(|q| [f_h * q[0], f_h * q[1], f_e * q[2]]).collect();
        for x in [3.0, 10.2, 10.45, 17.7, 25.05, 39.9] {
            // a point 5 m to the left and 1 m above the walk at SLAM chainage x
            let slam = [x, 5.0, 0.2 * x + 1.0];
            let truth = [f_h * x, 5.0, f_e * 0.2 * x + 1.0];
            let j = (0..c.dense.xyz.len())
                .min_by(|&a, &b| {
                    let d = |k: usize| (c.dense.xyz[k][0] - x).powi(2) + (c.dense.xyz[k][1] - 5.0).powi(2);
                    d(a).total_cmp(&d(b))
                })
                .unwrap();
            let got = c.move_with(j, slam);
            for a in 0..3 {
                assert!((got[a] - truth[a]).abs() < 1e-9, "x {x}: {got:?} against {truth:?}");
            }
        }
    }

    #[test]
    fn keyframes_outside_the_channel_are_counted_with_their_distance() {
        // a channel 10 pixels wide along x on a 1-m DOM, a walk down its middle
        // that strays 4 m to one side for three keyframes
        let (w, h) = (60, 40);
        let dom = Gray { width: w, height: h, geotransform: [0.0, 1.0, 0.0, 40.0, 0.0, -1.0], data: vec![0.0; w * h] };
        let mask: Vec<bool> = (0..w * h).map(|k| (15..25).contains(&(k / w))).collect();
        let ch = channel::Channel { mask, centreline: vec![[0.0, 20.0], [60.0, 20.0]], channel_pixels: 10 * w };
        let mut xyz: Vec<[f64; 3]> = (0..50).map(|i| [5.0 + i as f64, 20.0, 0.0]).collect();
        for q in &mut xyz[20..23] {
            q[1] = 29.5;
        }
        let o = outside_channel(&Trajectory { time: None, xyz }, &ch, &dom);
        assert_eq!(o.keyframes, 3);
        assert!((o.farthest_m - 5.0).abs() < 0.01, "{o:?}");
    }
}
