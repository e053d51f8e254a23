//! Correction quality in the paper's terms (its Tables 3 and 4), against the
//! references a real survey has: the referred end point on the DOM, the channel's
//! length along the DOM centreline, and the barometer (or the end elevation).
//!
//! The SLAM row is the trajectory as LIO-SAM gives it, placed at the referred start
//! point without rotation or scaling (the paper's "initial trajectory").

use super::Correction;
use super::fit::Centreline;
use super::vertical::altitude_at;
use crate::catalogue::EndPoint;
use crate::io::barometer::Barometer;
use crate::io::trajectory::Trajectory;
use serde::{Deserialize, Serialize};

/// One trajectory's errors against the references (absent where no reference).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Errors {
    /// Horizontal distance from the last keyframe to the referred end point (m).
    pub end_point_bias_m: Option<f64>,
    /// End-point bias over the straight start–end distance (%).
    pub displacement_error_pct: Option<f64>,
    /// |horizontal length of the low-passed path − the channel's length| over the channel's (%).
    pub distance_error_pct: Option<f64>,
    /// Mean and RMS of keyframe elevation − reference elevation (m).
    pub elevation_bias_m: Option<f64>,
    pub elevation_rmse_m: Option<f64>,
}

/// `correction.json` `quality`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Quality {
    /// Straight distance between the referred start and end points (m).
    pub reference_displacement_m: Option<f64>,
    /// Channel length along the DOM centreline between them (m).
    pub reference_distance_m: Option<f64>,
    /// `barometer` (every keyframe) or `end elevation` (the last keyframe only).
    pub elevation_reference: Option<String>,
    pub corrected: Errors,
    pub slam: Errors,
}

/// Horizontal length of a path.
fn length(p: &[[f64; 3]]) -> f64 {
    p.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum()
}

/// The quality of `corr` against the references at hand.
pub fn quality(
    corr: &Correction,
    raw: &Trajectory,
    corrected: &Trajectory,
    end: Option<EndPoint>,
    barometer: Option<&Barometer>,
) -> Quality {
    let start = corr.start;
    let o = raw.xyz[0];
    let slam: Vec<[f64; 3]> =
        raw.xyz.iter().map(|p| [start[0] + p[0] - o[0], start[1] + p[1] - o[1], start[2] + p[2] - o[2]]).collect();
    let centre = Centreline::new(&corr.centreline, 0.5);
    let displacement = end.map(|e| (e.xy[0] - start[0]).hypot(e.xy[1] - start[1]));
    let distance = end.map(|e| (centre.nearest(e.xy).1 - centre.nearest([start[0], start[1]]).1).abs());

    // reference elevations: (keyframe index, z)
    let mut elevation_reference = None;
    let mut refs: Vec<(usize, f64)> = Vec::new();
    if let (Some(b), Some(t)) = (barometer, raw.time.as_ref())
        && let Some(a0) = altitude_at(b, t[0], 2.0)
    {
        refs = t
            .iter()
            .enumerate()
            .filter_map(|(i, &ti)| altitude_at(b, ti, 2.0).map(|a| (i, start[2] + a - a0)))
            .collect();
        elevation_reference = Some("barometer".to_string());
    } else if let Some(z) = end.and_then(|e| e.z) {
        refs = vec![(raw.len() - 1, z)];
        elevation_reference = Some("end elevation".to_string());
    }

    let errors = |path: &[[f64; 3]], smooth_length: f64| {
        let last = path[path.len() - 1];
        let bias = end.map(|e| (last[0] - e.xy[0]).hypot(last[1] - e.xy[1]));
        let dz: Vec<f64> = refs.iter().map(|&(i, z)| path[i][2] - z).collect();
        let n = dz.len() as f64;
        Errors {
            end_point_bias_m: bias,
            displacement_error_pct: bias.zip(displacement).map(|(b, d)| 100.0 * b / d.max(1e-9)),
            distance_error_pct: distance.map(|d| 100.0 * (smooth_length - d).abs() / d.max(1e-9)),
            elevation_bias_m: (!dz.is_empty()).then(|| dz.iter().sum::<f64>() / n),
            elevation_rmse_m: (!dz.is_empty()).then(|| (dz.iter().map(|v| v * v).sum::<f64>() / n).sqrt()),
        }
    };
    Quality {
        reference_displacement_m: displacement,
        reference_distance_m: distance,
        elevation_reference,
        corrected: errors(&corrected.xyz, length(&corr.smooth_corrected)),
        slam: errors(&slam, length(&corr.smooth.xyz)),
    }
}
