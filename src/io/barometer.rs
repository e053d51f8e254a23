//! Barometer series: CSV with a header holding `time` (s, the trajectory's clock)
//! and `pressure_pa` (Pa), and optionally `temperature_c` (°C).
//!
//! Samples may be irregular and have gaps; they must be finite, in time order
//! and physically plausible (10–120 kPa), else the row is named in the error.
//! Handling of noise and spikes belongs to the correction stage, not here.

use super::trajectory::{csv_err, csv_number, csv_reader, header_index, header_words};
use super::{IoError, Result, atomic};
use std::path::Path;

/// A barometer series.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Barometer {
    pub time: Vec<f64>,
    pub pressure_pa: Vec<f64>,
    pub temperature_c: Option<Vec<f64>>,
}

impl Barometer {
    pub fn len(&self) -> usize {
        self.time.len()
    }

    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }

    /// First and last sample time.
    pub fn span(&self) -> Option<(f64, f64)> {
        Some((*self.time.first()?, *self.time.last()?))
    }

    /// Mean sampling rate in Hz.
    pub fn rate_hz(&self) -> Option<f64> {
        let (a, b) = self.span()?;
        (self.len() > 1 && b > a).then(|| (self.len() - 1) as f64 / (b - a))
    }

    /// The longest interval between two samples, in seconds.
    pub fn largest_gap_s(&self) -> f64 {
        self.time.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max)
    }
}

/// Plausible air pressure range, Pa (a typo such as hPa for Pa falls outside).
const PLAUSIBLE_PA: std::ops::RangeInclusive<f64> = 10_000.0..=120_000.0;

/// Reads a barometer CSV.
pub fn read_barometer(path: &Path) -> Result<Barometer> {
    let bytes = std::fs::read(path).map_err(|e| IoError::os(path, e))?;
    parse_barometer(path, &bytes)
}

/// Parses a barometer CSV's bytes (`path` names it in messages).
pub fn parse_barometer(path: &Path, bytes: &[u8]) -> Result<Barometer> {
    let mut rdr = csv_reader(bytes);
    let headers = rdr.headers().map_err(|e| csv_err(path, e))?.clone();
    let need = |n: &str| {
        header_index(&headers, n).ok_or_else(|| {
            IoError::format(
                path,
                "barometer CSV",
                format!("the header has no '{n}' column (need time,pressure_pa; {})", header_words(&headers)),
            )
        })
    };
    let (it, ip) = (need("time")?, need("pressure_pa")?);
    let itemp = header_index(&headers, "temperature_c");
    let mut b = Barometer { temperature_c: itemp.map(|_| Vec::new()), ..Default::default() };
    for rec in rdr.records() {
        let rec = rec.map_err(|e| csv_err(path, e))?;
        let line = rec.position().map_or(0, |p| p.line());
        let t = csv_number(path, &rec, it, "time")?.ok_or_else(|| IoError::line(path, line, "time is empty"))?;
        let p = csv_number(path, &rec, ip, "pressure_pa")?
            .ok_or_else(|| IoError::line(path, line, "pressure_pa is empty"))?;
        if !t.is_finite() || !p.is_finite() {
            return Err(IoError::line(path, line, "time and pressure_pa must be finite numbers"));
        }
        if !PLAUSIBLE_PA.contains(&p) {
            return Err(IoError::line(
                path,
                line,
                format!("pressure_pa {p} is not a plausible air pressure in Pa (10000–120000; hPa or kPa given?)"),
            ));
        }
        if let Some(&last) = b.time.last()
            && t <= last
        {
            return Err(IoError::line(
                path,
                line,
                format!("time {t} does not come after {last}: samples must be in time order"),
            ));
        }
        b.time.push(t);
        b.pressure_pa.push(p);
        if let (Some(i), Some(temps)) = (itemp, b.temperature_c.as_mut()) {
            temps.push(csv_number(path, &rec, i, "temperature_c")?.unwrap_or(f64::NAN));
        }
    }
    if b.len() < 2 {
        return Err(IoError::content(
            path,
            format!("a barometer series needs at least 2 samples, this one has {}", b.len()),
        ));
    }
    Ok(b)
}

/// Writes a barometer CSV atomically.
pub fn write_barometer(path: &Path, b: &Barometer) -> Result<()> {
    let mut s = String::with_capacity(b.len() * 40);
    match &b.temperature_c {
        Some(_) => s.push_str("time,pressure_pa,temperature_c\n"),
        None => s.push_str("time,pressure_pa\n"),
    }
    for i in 0..b.len() {
        s.push_str(&format!("{:.3},{:.2}", b.time[i], b.pressure_pa[i]));
        if let Some(t) = &b.temperature_c {
            s.push_str(&format!(",{:.2}", t[i]));
        }
        s.push('\n');
    }
    atomic::write_bytes(path, s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_irregular_series_with_temperature() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.csv");
        let b = Barometer {
            time: vec![10.0, 10.02, 10.05, 30.0],
            pressure_pa: vec![83_000.0, 83_000.5, 82_999.0, 82_990.0],
            temperature_c: Some(vec![5.0, 5.1, 5.0, 4.9]),
        };
        write_barometer(&p, &b).unwrap();
        let back = read_barometer(&p).unwrap();
        assert_eq!(back, b);
        assert!((back.largest_gap_s() - 19.95).abs() < 1e-9);
        assert!((back.rate_hz().unwrap() - 3.0 / 20.0).abs() < 1e-12);
    }

    #[test]
    fn problems_name_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.csv");
        std::fs::write(&p, "time,pressure_pa\n1,83000\n2,830\n").unwrap();
        let e = read_barometer(&p).unwrap_err().to_string();
        assert!(e.contains("p.csv") && e.contains("line 3") && e.contains("plausible"), "{e}");
        std::fs::write(&p, "time,pressure_pa\n2,83000\n1,83000\n").unwrap();
        assert!(read_barometer(&p).unwrap_err().to_string().contains("time order"));
        std::fs::write(&p, "time,pressure\n2,83000\n").unwrap();
        assert!(read_barometer(&p).unwrap_err().to_string().contains("'pressure_pa'"));
    }
}
