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
//!
//! **The weather told apart from SLAM's vertical scale.** Without an end
//! elevation, the barometer's climb from the first to the last keyframe holds the
//! weather's drift over the walk as well as the climb, and Eq. 3 scales the walk
//! by both. Weather drifts smoothly in time; SLAM's vertical error grows with the
//! height climbed. So every keyframe's barometric altitude is fitted at once as
//! `a + f_e (z − z_first) + w (t − t_first)` (least squares: `f_e` the vertical
//! scale, `w` the weather's rate, `a` the barometer's offset), which separates the
//! two wherever the walk's climb is not proportional to its time (pauses, changes
//! of gradient, a descent). The fit's uncertainty is a block jackknife over ten
//! stretches of the walk (neighbouring keyframes share their errors), in
//! quadrature with what a weather that is not quite linear does to it: the drift
//! the fit finds in a bump of [`WEATHER_CURVATURE_PA`] (`4f(1 − f)`, `f` the
//! walk's fraction of time; the scale of the semi-diurnal pressure tide's
//! curvature over an hour's walk, about 1 hPa amplitude at 12 h), and in a wave of
//! [`WEATHER_WAVE_PA`] one walk long at its worst phase. On a climb nearly in
//! proportion to time a tenth of a metre of either moves the fitted drift by a
//! metre or more, and the fit is then not used. Where the
//! weather's drift over the walk is known to better than [`WEATHER_MAX_SIGMA_M`]
//! and lies more than [`WEATHER_MIN_SIGMAS`] uncertainties from none, `f_e` is the
//! fit's and the drift is removed (`vertical_source` `barometer_weather`);
//! elsewhere Eq. 3 stands, and `correction.json` gives the fit with its
//! uncertainty and says it was not used.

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
    /// The barometer with its weather drift fitted and removed ([`WeatherFit`]).
    BarometerWeather,
}

/// The weather's drift fitted jointly with the vertical scale (module doc).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WeatherFit {
    /// The vertical scale the fit finds (null where the walk leaves it undetermined,
    /// and then the uncertainties too).
    #[serde(deserialize_with = "crate::geom::nan_if_null")]
    pub f_e: f64,
    /// The jackknife's standard uncertainty of `f_e` (a weather that is not linear
    /// not included: `drift_sigma_m` carries that).
    #[serde(deserialize_with = "crate::geom::nan_if_null")]
    pub f_e_sigma: f64,
    /// The weather's false climb over the walk, first to last keyframe (m), and its
    /// standard uncertainty: the jackknife's and the curvature's in quadrature.
    #[serde(deserialize_with = "crate::geom::nan_if_null")]
    pub drift_m: f64,
    #[serde(deserialize_with = "crate::geom::nan_if_null")]
    pub drift_sigma_m: f64,
    /// Keyframes with a barometric altitude, fitted.
    pub keyframes: usize,
    /// RMS of the fit's residuals (m).
    #[serde(deserialize_with = "crate::geom::nan_if_null")]
    pub residual_rms_m: f64,
    /// The drift the fit finds in a weather bump of 1 m (`4f(1 − f)`), and in a wave
    /// of 1 m amplitude one walk long at its worst phase: how much the walk
    /// amplifies a weather that is not linear (0 for a walk that tells them apart
    /// perfectly).
    #[serde(default, deserialize_with = "crate::geom::nan_if_null")]
    pub curvature_gain: f64,
    #[serde(default, deserialize_with = "crate::geom::nan_if_null")]
    pub wave_gain: f64,
    /// The drift's uncertainty from the jackknife alone (m).
    #[serde(default, deserialize_with = "crate::geom::nan_if_null")]
    pub drift_jackknife_sigma_m: f64,
    /// Whether the correction uses it: its drift known to [`WEATHER_MAX_SIGMA_M`]
    /// and more than [`WEATHER_MIN_SIGMAS`] of its uncertainty from none.
    pub used: bool,
}

/// The weather's drift over the walk must be known to this (m, one standard
/// uncertainty) for the fit to replace Eq. 3's factor.
pub const WEATHER_MAX_SIGMA_M: f64 = 1.0;
/// ... and found this many standard uncertainties from none: removing a drift the
/// fit cannot tell from zero would add its uncertainty for nothing.
pub const WEATHER_MIN_SIGMAS: f64 = 2.0;
/// The curvature of the weather over a walk of [`WEATHER_CURVATURE_S`] the fit must
/// withstand (Pa, the middle of the walk off the straight line between its ends):
/// the semi-diurnal tide's, 1 hPa amplitude at a 12-h period, over that walk.
pub const WEATHER_CURVATURE_PA: f64 = 2.5;
/// ... and it grows with the square of the walk's duration.
pub const WEATHER_CURVATURE_S: f64 = 3000.0;
/// The amplitude of a pressure wave as long as the walk the fit must withstand (Pa).
pub const WEATHER_WAVE_PA: f64 = 1.0;
/// Metres of barometric altitude a pascal (at the gully's height, near enough).
const M_PER_PA: f64 = 0.09;
/// A pressure tendency to expect where the walk does not show the weather's own
/// (Pa an hour, one standard deviation): 1 hPa in 3 h, where synoptic codes start
/// to call the pressure rising or falling rather than steady.
pub const WEATHER_TENDENCY_PA_PER_H: f64 = 100.0 / 3.0;
/// The standard uncertainty of a referred end elevation (m).
pub const REFERRED_END_SIGMA_M: f64 = 0.05;
/// Keyframes with a barometric altitude the fit needs at the least.
const WEATHER_MIN_KEYFRAMES: usize = 30;
/// Stretches of the walk of the jackknife.
const JACKKNIFE_BLOCKS: usize = 10;

/// `[a, f_e, w]` of `alt ≈ a + f_e dz + w dt` by least squares (columns scaled to
/// their ranges first); None where the walk leaves them undetermined.
fn weather_solve(rows: &[(f64, f64, f64)], z_range: f64, t_range: f64) -> Option<[f64; 3]> {
    use nalgebra::{Matrix3, Vector3};
    let (mut a, mut b) = (Matrix3::zeros(), Vector3::zeros());
    for &(dz, dt, alt) in rows {
        let x = Vector3::new(1.0, dz / z_range, dt / t_range);
        a += x * x.transpose();
        b += x * alt;
    }
    let c = a.lu().solve(&b)?;
    c.iter().all(|v| v.is_finite()).then(|| [c[0], c[1] / z_range, c[2] / t_range])
}

/// The joint fit of the keyframes' barometric altitudes (module doc); None without
/// enough keyframes with an altitude, or a climb too small to scale.
pub fn weather_fit(b: &Barometer, times: &[f64], slam_z: &[f64]) -> Option<WeatherFit> {
    let (t0, z0) = (*times.first()?, *slam_z.first()?);
    let rows: Vec<(f64, f64, f64)> =
        times.iter().zip(slam_z).filter_map(|(&t, &z)| altitude_at(b, t, 2.0).map(|a| (z - z0, t - t0, a))).collect();
    if rows.len() < WEATHER_MIN_KEYFRAMES {
        return None;
    }
    let span = (times[times.len() - 1] - t0).max(1e-9);
    let z_range = rows.iter().map(|r| r.0.abs()).fold(0.0, f64::max);
    if z_range < 0.5 {
        return None;
    }
    let n = rows.len();
    // a climb in proportion to time (to the barometer's resolution) leaves them apart
    // undetermined
    let undetermined = WeatherFit {
        f_e: f64::NAN,
        f_e_sigma: f64::INFINITY,
        drift_m: f64::NAN,
        drift_sigma_m: f64::INFINITY,
        keyframes: n,
        residual_rms_m: f64::NAN,
        curvature_gain: f64::INFINITY,
        wave_gain: f64::INFINITY,
        drift_jackknife_sigma_m: f64::INFINITY,
        used: false,
    };
    let Some(full) = weather_solve(&rows, z_range, span) else { return Some(undetermined) };
    let k = JACKKNIFE_BLOCKS.min(n / 3).max(2);
    let mut parts = Vec::with_capacity(k);
    for j in 0..k {
        let (lo, hi) = (j * n / k, (j + 1) * n / k);
        let kept: Vec<(f64, f64, f64)> = rows[..lo].iter().chain(&rows[hi..]).copied().collect();
        match weather_solve(&kept, z_range, span) {
            Some(p) => parts.push(p),
            None => return Some(undetermined),
        }
    }
    let spread = |i: usize| {
        let m = parts.iter().map(|p| p[i]).sum::<f64>() / k as f64;
        ((k - 1) as f64 / k as f64 * parts.iter().map(|p| (p[i] - m).powi(2)).sum::<f64>()).sqrt()
    };
    let rms =
        (rows.iter().map(|r| (r.2 - full[0] - full[1] * r.0 - full[2] * r.1).powi(2)).sum::<f64>() / n as f64).sqrt();
    // the drift a unit of a weather shape puts into the fit: the fit of the shape
    let gain_of = |shape: &dyn Fn(f64) -> f64| {
        let rows: Vec<(f64, f64, f64)> = rows.iter().map(|r| (r.0, r.1, shape(r.1 / span))).collect();
        weather_solve(&rows, z_range, span).map_or(f64::INFINITY, |c| c[2] * span)
    };
    let gain = gain_of(&|f| 4.0 * f * (1.0 - f)).abs();
    let tau = 2.0 * std::f64::consts::PI;
    let wave = gain_of(&|f| (tau * f).sin()).hypot(gain_of(&|f| (tau * f).cos()));
    let curvature_m = WEATHER_CURVATURE_PA * M_PER_PA * (span / WEATHER_CURVATURE_S).powi(2);
    let jackknife = spread(2) * span;
    let drift_sigma_m = jackknife.hypot(gain * curvature_m).hypot(wave * WEATHER_WAVE_PA * M_PER_PA);
    Some(WeatherFit {
        f_e: full[1],
        f_e_sigma: spread(1),
        drift_m: full[2] * span,
        drift_sigma_m,
        keyframes: n,
        residual_rms_m: rms,
        curvature_gain: gain,
        wave_gain: wave,
        drift_jackknife_sigma_m: jackknife,
        used: drift_sigma_m <= WEATHER_MAX_SIGMA_M && full[2].abs() * span > WEATHER_MIN_SIGMAS * drift_sigma_m,
    })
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
    /// The weather fitted with the vertical scale, where it was tried (a barometer,
    /// no end elevation).
    pub weather: Option<WeatherFit>,
    /// The standard uncertainty of the walk's elevation at its end relative to its
    /// start (m): what the vertical reference leaves unknown ([`end_sigma_m`]).
    pub end_sigma_m: f64,
}

/// What the vertical reference leaves unknown of the climb from the first keyframe
/// to the last (m, one standard uncertainty):
/// - an end elevation referred: its own [`REFERRED_END_SIGMA_M`];
/// - the barometer with the weather's drift fitted and removed: the fit's
///   `drift_sigma_m`;
/// - the barometer with none removed (Eq. 3, or continuous without an end): the
///   whole weather drift over the walk stays in the climb; the joint fit, where it
///   was solved, says how much that may be, its estimate and its uncertainty in
///   quadrature (an expected squared error), else a pressure tendency of
///   [`WEATHER_TENDENCY_PA_PER_H`] over the walk's duration.
pub fn end_sigma_m(removed_by_end: bool, weather: Option<&WeatherFit>, duration_s: f64) -> f64 {
    if removed_by_end {
        return REFERRED_END_SIGMA_M;
    }
    match weather {
        Some(w) if w.used => w.drift_sigma_m,
        Some(w) if w.drift_m.is_finite() && w.drift_sigma_m.is_finite() => w.drift_m.hypot(w.drift_sigma_m),
        _ => WEATHER_TENDENCY_PA_PER_H * M_PER_PA * duration_s / 3600.0,
    }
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
    /// Every keyframe's time and SLAM elevation, for the weather's fit.
    pub keyframes: Option<(&'a [f64], &'a [f64])>,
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
        weather: None,
        end_sigma_m: REFERRED_END_SIGMA_M,
    };
    // without an end elevation, the barometer's climb holds the weather's drift:
    // fitted apart where the walk allows
    if let (Some(b), None, Some((times, zs))) = (v.barometer, end_climb, v.keyframes) {
        out.weather = weather_fit(b, times, zs);
        if let Some(w) = out.weather.filter(|w| w.used) {
            out.f_e = w.f_e;
            out.l_e = w.f_e * delta_l_e;
            out.source = VerticalSource::BarometerWeather;
            out.drift_removed_m = Some(w.drift_m);
        }
    }
    if v.continuous
        && let (Some(b), Some((a0, climb)), Some(times), Some((t0, t1))) =
            (v.barometer, baro_climb, v.dense_time, v.t_first_last)
    {
        let drift = match (end_climb, out.weather) {
            (Some(e), _) => climb - e,
            (None, Some(w)) if w.used => w.drift_m,
            _ => 0.0,
        };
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
    if let Some((_, climb)) = baro_climb {
        let duration = v.t_first_last.map_or(0.0, |(t0, t1)| t1 - t0);
        out.end_sigma_m = match end_climb {
            // Eq. 3 by the barometer beside a referred end elevation: the two
            // climbs' difference is the weather's drift left in it
            Some(e) if !v.continuous => (climb - e).hypot(REFERRED_END_SIGMA_M),
            _ => end_sigma_m(end_climb.is_some(), out.weather.as_ref(), duration),
        };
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
            keyframes: None,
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
            keyframes: None,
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
            keyframes: None,
        })
        .unwrap();
        let z = v.dense_z.unwrap();
        for (t, z) in times.iter().zip(&z) {
            assert!((z - (1600.0 + 0.15 * t)).abs() < 0.1, "t {t}: {z}");
        }
        assert!(v.drift_removed_m.unwrap() < -2.0, "{:?}", v.drift_removed_m);
    }

    /// A walk of `n` keyframes over 1000 s climbing 150 m (SLAM's climb `scale`
    /// times the true one), pausing for its middle fifth when `pause`, under a
    /// barometer that drifts `drift_pa` over the walk.
    fn walk(pause: bool, scale: f64, drift_pa: f64) -> (Barometer, Vec<f64>, Vec<f64>, Vec<f64>) {
        let climb = |t: f64| {
            let f = t / 1000.0;
            150.0
                * if !pause {
                    f
                } else if f < 0.4 {
                    f / 0.8
                } else if f < 0.6 {
                    0.5
                } else {
                    0.5 + (f - 0.6) / 0.8
                }
        };
        let mut b = Barometer::default();
        for i in 0..50_000 {
            let t = i as f64 * 0.02;
            // 0.1 m of noise a sample, deterministic
            let noise = 1.2 * (((i * 7919) % 1000) as f64 / 1000.0 - 0.5);
            b.time.push(t);
            b.pressure_pa.push(isa_pressure_pa(1600.0 + climb(t)) + drift_pa * t / 1000.0 + noise);
        }
        let times: Vec<f64> = (0..200).map(|k| 2.0 + 4.98 * k as f64).collect();
        let truth: Vec<f64> = times.iter().map(|&t| 1600.0 + climb(t)).collect();
        let slam: Vec<f64> = truth.iter().map(|z| (z - 1600.0) * scale).collect();
        (b, times, slam, truth)
    }

    fn weather_inputs<'a>(b: &'a Barometer, times: &'a [f64], slam: &'a [f64]) -> VerticalInputs<'a> {
        VerticalInputs {
            barometer: Some(b),
            t_first_last: Some((times[0], times[times.len() - 1])),
            z_first_last: (slam[0], slam[slam.len() - 1]),
            start_z: 1600.0 + 150.0 * times[0] / 1000.0 / 0.8,
            end_z: None,
            dense_time: None,
            continuous: false,
            keyframes: Some((times, slam)),
        }
    }

    #[test]
    fn a_pause_tells_the_weather_from_the_vertical_scale() {
        // 40 Pa over the walk: about 3.6 m of false climb, 2.4 % of the scale
        let (b, times, slam, _) = walk(true, 1.9, 40.0);
        let v = vertical(&weather_inputs(&b, &times, &slam)).unwrap();
        let w = v.weather.expect("fitted");
        assert!(w.used, "{w:?}");
        assert_eq!(v.source, VerticalSource::BarometerWeather);
        assert!((v.f_e - 1.0 / 1.9).abs() < 0.002 / 1.9, "f_e {} against {}", v.f_e, 1.0 / 1.9);
        assert!((w.drift_m + 3.6).abs() < 0.4, "drift {w:?}");
        assert!(w.drift_sigma_m <= WEATHER_MAX_SIGMA_M && w.drift_sigma_m > 0.0, "{w:?}");
        // Eq. 3's factor alone takes the drift for climb
        let eq3 = v.barometer_climb_m.unwrap() / v.delta_l_e;
        assert!((eq3 - 1.0 / 1.9).abs() > 0.01 / 1.9, "{eq3}");
    }

    #[test]
    fn a_weather_that_is_not_linear_stays_within_the_stated_uncertainty() {
        // the pause walk under a drift of 40 Pa and a bump of 5 Pa, twice the
        // curvature the fit budgets for
        let (mut b, times, slam, _) = walk(true, 1.9, 40.0);
        for (t, p) in b.time.iter().zip(b.pressure_pa.iter_mut()) {
            let f = t / 1000.0;
            *p += 5.0 * 4.0 * f * (1.0 - f);
        }
        let v = vertical(&weather_inputs(&b, &times, &slam)).unwrap();
        let w = v.weather.expect("fitted");
        // the true false climb over the walk: the drift alone (the bump is 0 at both ends)
        let truth = -40.0 * (times[times.len() - 1] - times[0]) / 1000.0 * 0.0898;
        assert!((w.drift_m - truth).abs() < 2.0 * w.drift_sigma_m, "{w:?} against {truth}");
    }

    #[test]
    fn a_drift_the_fit_cannot_tell_from_none_is_left_alone() {
        let (b, times, slam, _) = walk(true, 1.9, 0.0);
        let v = vertical(&weather_inputs(&b, &times, &slam)).unwrap();
        let w = v.weather.expect("fitted");
        assert!(!w.used && w.drift_m.abs() <= WEATHER_MIN_SIGMAS * w.drift_sigma_m, "{w:?}");
        assert_eq!(v.source, VerticalSource::Barometer);
    }

    #[test]
    fn a_steady_climb_cannot_tell_them_apart_and_says_so() {
        let (b, times, slam, _) = walk(false, 1.9, 40.0);
        let v = vertical(&weather_inputs(&b, &times, &slam)).unwrap();
        let w = v.weather.expect("tried");
        assert!(!w.used && (w.drift_sigma_m > WEATHER_MAX_SIGMA_M || w.drift_sigma_m.is_infinite()), "{w:?}");
        assert_eq!(v.source, VerticalSource::Barometer, "Eq. 3 stands");
        assert!((v.f_e - v.barometer_climb_m.unwrap() / v.delta_l_e).abs() < 1e-12);
    }

    #[test]
    fn the_elevation_uncertainty_covers_the_weather_left_in_the_climb() {
        // the climb's error at the end against what is stated of it: a steady climb
        // keeps the weather's drift in it (Eq. 3), and with nothing to tell it by, the
        // tool expects a common pressure tendency (10 Pa over the walk's 1000 s, 36 Pa
        // an hour, about one standard deviation of it); a pause removes most of a
        // drift four times as fast. (40 Pa on the steady climb would read 3.9 m at the
        // end: a tendency four times the expected one, which no fit of such a walk can
        // show, and is left out.)
        let end_error = |v: &Vertical, slam: &[f64], truth: &[f64]| {
            v.f_e * (slam[slam.len() - 1] - slam[0]) - (truth[truth.len() - 1] - truth[0])
        };
        for (pause, drift_pa) in [(false, 10.0), (false, -10.0), (true, 40.0), (true, -40.0), (true, 0.0)] {
            let (b, times, slam, truth) = walk(pause, 1.9, drift_pa);
            let v = vertical(&weather_inputs(&b, &times, &slam)).unwrap();
            let err = end_error(&v, &slam, &truth);
            assert!(
                err.abs() <= 2.0 * v.end_sigma_m,
                "pause {pause}, {drift_pa} Pa: {err} m against ±{}",
                v.end_sigma_m
            );
            if pause && drift_pa != 0.0 {
                // removed, and said to be: the fit's own uncertainty, under a metre
                assert_eq!(v.source, VerticalSource::BarometerWeather);
                assert!(v.end_sigma_m <= WEATHER_MAX_SIGMA_M, "{}", v.end_sigma_m);
            } else if !pause {
                // the whole drift is left, near a metre of it
                assert!(err.abs() > 0.7 && v.end_sigma_m > 0.7, "{err} against ±{}", v.end_sigma_m);
            }
        }
        // an end elevation referred and used (continuous): its own accuracy
        let (b, times, slam, truth) = walk(false, 1.9, 40.0);
        let dense: Vec<f64> = times.clone();
        let v = vertical(&VerticalInputs {
            end_z: Some(truth[truth.len() - 1]),
            start_z: truth[0],
            continuous: true,
            dense_time: Some(&dense),
            ..weather_inputs(&b, &times, &slam)
        })
        .unwrap();
        assert_eq!(v.end_sigma_m, REFERRED_END_SIGMA_M);
        // no fit to say how much: a pressure tendency over the walk's 990 s
        let tendency = end_sigma_m(false, None, 990.0);
        assert!((tendency - 0.825).abs() < 0.01, "{tendency}");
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
            keyframes: None,
        })
        .unwrap_err();
        assert!(matches!(e, VerticalError::NoOverlap { .. }));
    }
}
