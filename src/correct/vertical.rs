//! The vertical correction (paper Eq. 3, and past it).
//!
//! Barometric altitude comes from the ICAO standard atmosphere,
//! `z = (1 − (p/p0)^(1/5.25588)) / 2.25577e-5` with `p0 = 101325 Pa`; the sensor
//! temperature an Xsens reports is the sensor's, not the air's, so it is not used.
//! Pressures at an instant are the median of the samples within a few seconds
//! (robust to spikes, tolerant of gaps: the window widens until it holds samples).
//!
//! - **factor** (Eq. 3): `f_e = L_e / ΔL_e`, `L_e` the barometric climb between the
//!   first and last keyframe (or, without a barometer, the referred end elevation
//!   minus the start's), `ΔL_e` the SLAM climb; elevations are
//!   `z_start + f_e (z − z_first)`.
//! - **continuous**: every unit's elevation from the barometer at its time, the
//!   weather drift removed as a linear trend between the start and end references
//!   when the end elevation is known.

use crate::io::barometer::Barometer;

/// Altitude (m) of a pressure (Pa) in the standard atmosphere.
pub fn isa_altitude_m(p_pa: f64) -> f64 {
    (1.0 - (p_pa / 101_325.0).powf(1.0 / 5.255_88)) / 2.255_77e-5
}

/// Barometric altitude at time `t`: the median pressure of the samples within
/// `half_s` seconds; across a gap, the medians of the last and first 5 s (at least
/// 50 samples) before and after it, interpolated in time (up to 60 s away). `None` when no sample is that near.
pub fn altitude_at(b: &Barometer, t: f64, half_s: f64) -> Option<f64> {
    let lo = b.time.partition_point(|&x| x < t - half_s);
    let mid = b.time.partition_point(|&x| x < t);
    let hi = b.time.partition_point(|&x| x <= t + half_s);
    if mid - lo >= 3 && hi - mid >= 3 {
        // keep the window symmetric about t, so a climb does not bias the median
        let h = (t - b.time[lo]).min(b.time[hi - 1] - t);
        let lo = b.time.partition_point(|&x| x < t - h);
        let hi = b.time.partition_point(|&x| x <= t + h);
        if mid - lo >= 3 && hi - mid >= 3 {
            return Some(isa_altitude_m(crate::geom::median(b.pressure_pa[lo..hi].to_vec())));
        }
    }
    // each side of a gap: the samples of its last (first) BRIDGE_S seconds, at
    // least N of them (a burst of spikes at the gap's edge is outvoted)
    const N: usize = 50;
    const BRIDGE_S: f64 = 5.0;
    const MIN_SIDE: usize = 10;
    let before = if mid == 0 {
        0..0
    } else {
        let edge = b.time[mid - 1];
        b.time.partition_point(|&x| x < edge - BRIDGE_S).min(mid.saturating_sub(N))..mid
    };
    let after = if mid == b.len() {
        mid..mid
    } else {
        let edge = b.time[mid];
        mid..b.time.partition_point(|&x| x <= edge + BRIDGE_S).max((mid + N).min(b.len()))
    };
    // a side of a handful of samples (the series' first or last instants) is not
    // enough to outvote a spike
    let side = |r: std::ops::Range<usize>| {
        (r.len() >= MIN_SIDE).then(|| {
            let tm = b.time[r.clone()].iter().sum::<f64>() / r.len() as f64;
            (tm, crate::geom::median(b.pressure_pa[r].to_vec()))
        })
    };
    let p = match (side(before), side(after)) {
        (Some((t0, p0)), Some((t1, p1))) if t - t0 <= 60.0 && t1 - t <= 60.0 => p0 + (t - t0) / (t1 - t0) * (p1 - p0),
        (Some((t0, p0)), _) if (t - t0).abs() <= 60.0 => p0,
        (_, Some((t1, p1))) if (t1 - t).abs() <= 60.0 => p1,
        _ => return None,
    };
    Some(isa_altitude_m(p))
}

/// Where the vertical scale came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VerticalSource {
    Barometer,
    EndElevation,
    ContinuousBarometer,
    /// None needed: the epoch is georeferenced.
    Georeferenced,
}

/// The vertical correction.
#[derive(Debug, Clone)]
pub struct Vertical {
    pub f_e: f64,
    pub source: VerticalSource,
    /// `L_e`: the reference climb (m).
    pub l_e: f64,
    /// `ΔL_e`: the SLAM climb (m).
    pub delta_l_e: f64,
    /// The barometer's own climb, where it was read (m).
    pub barometer_climb_m: Option<f64>,
    /// The weather drift removed in continuous mode (m of false climb).
    pub drift_removed_m: Option<f64>,
    /// Continuous mode: elevation of each dense point.
    pub dense_z: Option<Vec<f64>>,
}

/// The vertical reference inputs.
pub struct VerticalInputs<'a> {
    pub barometer: Option<&'a Barometer>,
    /// Times of the first and last keyframe.
    pub t_first_last: Option<(f64, f64)>,
    /// SLAM elevation of the first and last keyframe.
    pub z_first_last: (f64, f64),
    pub start_z: f64,
    pub end_z: Option<f64>,
    /// Dense-point times (continuous mode).
    pub dense_time: Option<&'a [f64]>,
    pub continuous: bool,
}

/// Why the vertical scale cannot be found.
#[derive(Debug, Clone, PartialEq)]
pub enum VerticalError {
    NoReference,
    NoTimes,
    NoOverlap {
        barometer: (f64, f64),
        trajectory: (f64, f64),
    },
    /// The barometer overlaps the walk but has no sample near its first (`last` false)
    /// or last keyframe.
    Uncovered {
        last: bool,
        t: f64,
        barometer: (f64, f64),
    },
    Flat {
        delta_m: f64,
    },
}

/// Computes the vertical correction.
pub fn vertical(v: &VerticalInputs) -> Result<Vertical, VerticalError> {
    let delta_l_e = v.z_first_last.1 - v.z_first_last.0;
    let baro_climb = match v.barometer {
        None => None,
        Some(b) => {
            let (t0, t1) = v.t_first_last.ok_or(VerticalError::NoTimes)?;
            let span = b.span().unwrap_or((0.0, 0.0));
            if span.0 > t1 || span.1 < t0 {
                return Err(VerticalError::NoOverlap { barometer: span, trajectory: (t0, t1) });
            }
            let at = |t: f64, last: bool| {
                altitude_at(b, t, 2.0).ok_or(VerticalError::Uncovered { last, t, barometer: span })
            };
            let (a0, a1) = (at(t0, false)?, at(t1, true)?);
            Some((a0, a1 - a0))
        }
    };
    let end_climb = v.end_z.map(|z| z - v.start_z);
    let l_e = match (baro_climb, end_climb) {
        (Some((_, c)), _) => c,
        (None, Some(c)) => c,
        (None, None) => return Err(VerticalError::NoReference),
    };
    if delta_l_e.abs() < 0.5 {
        return Err(VerticalError::Flat { delta_m: delta_l_e });
    }
    let source = if baro_climb.is_some() { VerticalSource::Barometer } else { VerticalSource::EndElevation };
    let mut out = Vertical {
        f_e: l_e / delta_l_e,
        source,
        l_e,
        delta_l_e,
        barometer_climb_m: baro_climb.map(|b| b.1),
        drift_removed_m: None,
        dense_z: None,
    };
    if v.continuous
        && let (Some(b), Some((a0, climb)), Some(times), Some((t0, t1))) =
            (v.barometer, baro_climb, v.dense_time, v.t_first_last)
    {
        let drift = end_climb.map_or(0.0, |e| climb - e);
        let mut z = Vec::with_capacity(times.len());
        let mut last = a0;
        for &t in times {
            let a = altitude_at(b, t, 2.0).unwrap_or(last);
            last = a;
            let f = if t1 > t0 { ((t - t0) / (t1 - t0)).clamp(0.0, 1.0) } else { 0.0 };
            z.push(v.start_z + (a - a0) - drift * f);
        }
        out.source = VerticalSource::ContinuousBarometer;
        out.drift_removed_m = Some(drift);
        if let Some(e) = end_climb {
            out.l_e = e;
            out.f_e = e / delta_l_e;
        }
        out.dense_z = Some(z);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::survey::isa_pressure_pa;

    #[test]
    fn altitude_inverts_the_standard_atmosphere() {
        for z in [0.0, 1600.0, 1750.5, 3000.0] {
            assert!((isa_altitude_m(isa_pressure_pa(z)) - z).abs() < 1e-6);
        }
    }

    fn baro(drift_pa: f64) -> Barometer {
        // climbs 150 m over 1000 s, with a spike and a gap
        let mut b = Barometer::default();
        for i in 0..50_000 {
            let t = i as f64 * 0.02;
            if (300.0..310.0).contains(&t) {
                continue;
            }
            let mut p = isa_pressure_pa(1600.0 + 0.15 * t) + drift_pa * t / 1000.0;
            if i == 100 {
                p += 500.0;
            }
            b.time.push(t);
            b.pressure_pa.push(p);
        }
        b
    }

    #[test]
    fn factor_from_barometer_and_from_end_elevation() {
        let b = baro(0.0);
        let v = vertical(&VerticalInputs {
            barometer: Some(&b),
            t_first_last: Some((2.0, 998.0)),
            z_first_last: (0.0, 300.0),
            start_z: 1600.3,
            end_z: None,
            dense_time: None,
            continuous: false,
        })
        .unwrap();
        assert!((v.f_e - 0.15 * 996.0 / 300.0).abs() < 1e-3, "{}", v.f_e);
        let v = vertical(&VerticalInputs {
            barometer: None,
            t_first_last: None,
            z_first_last: (0.0, 300.0),
            start_z: 1600.0,
            end_z: Some(1750.0),
            dense_time: None,
            continuous: false,
        })
        .unwrap();
        assert!((v.f_e - 0.5).abs() < 1e-12);
    }

    #[test]
    fn continuous_mode_removes_weather_drift() {
        let b = baro(30.0); // 30 Pa ≈ 2.7 m of false climb
        let times: Vec<f64> = (0..=100).map(|i| 2.0 + 9.96 * i as f64).collect();
        let v = vertical(&VerticalInputs {
            barometer: Some(&b),
            t_first_last: Some((2.0, 998.0)),
            z_first_last: (0.0, 300.0),
            start_z: 1600.3,
            end_z: Some(1600.3 + 0.15 * 996.0),
            dense_time: Some(&times),
            continuous: true,
        })
        .unwrap();
        let z = v.dense_z.unwrap();
        for (t, z) in times.iter().zip(&z) {
            assert!((z - (1600.0 + 0.15 * t)).abs() < 0.1, "t {t}: {z}");
        }
        assert!(v.drift_removed_m.unwrap() < -2.0, "{:?}", v.drift_removed_m);
    }

    #[test]
    fn no_overlap_is_an_error() {
        let b = baro(0.0);
        let e = vertical(&VerticalInputs {
            barometer: Some(&b),
            t_first_last: Some((5000.0, 6000.0)),
            z_first_last: (0.0, 300.0),
            start_z: 1600.0,
            end_z: None,
            dense_time: None,
            continuous: false,
        })
        .unwrap_err();
        assert!(matches!(e, VerticalError::NoOverlap { .. }));
    }
}
