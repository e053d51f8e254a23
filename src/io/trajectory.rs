//! SLAM keyframe trajectories: LIO-SAM PCD, TUM text and CSV in; CSV out.
//!
//! - `transformations.pcd` (`x y z intensity roll pitch yaw time`) and
//!   `trajectory.pcd` (`x y z intensity`, no time): any PCD with `x y z`, and
//!   `time` where present.
//! - TUM (evo's exchange format): `timestamp tx ty tz qx qy qz qw` per line, `#` comments.
//! - CSV with a header holding at least `time,x,y,z` (`time` may be empty or absent).
//!
//! The format is chosen by extension: `.pcd`, `.csv`, anything else is TUM.
//! Keyframes must be finite, at least two, and, where times are given, strictly
//! increasing: SLAM keyframes are in time order, so anything else means a broken
//! export and is refused with the offending row.

use super::{IoError, Result, atomic, extension, pcd, table};
use polars::prelude::{Column, DataFrame};
use std::path::Path;

/// A keyframe trajectory in one frame (SLAM or world), keyframes in time order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    /// Keyframe times in seconds, where the source has them.
    pub time: Option<Vec<f64>>,
    /// Keyframe positions in metres.
    pub xyz: Vec<[f64; 3]>,
}

impl Trajectory {
    pub fn len(&self) -> usize {
        self.xyz.len()
    }

    pub fn is_empty(&self) -> bool {
        self.xyz.is_empty()
    }

    /// Path length along the keyframes, horizontal (XY) only.
    pub fn horizontal_length(&self) -> f64 {
        self.xyz.windows(2).map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt()).sum()
    }

    /// Duration in seconds, where times are known.
    pub fn duration(&self) -> Option<f64> {
        let t = self.time.as_ref()?;
        Some(t.last()? - t.first()?)
    }

    /// Checks the keyframes; `path` names the source in the error.
    pub fn validate(&self, path: &Path) -> Result<()> {
        if let Some(i) = self.xyz.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(IoError::content(path, format!("keyframe {i} has a non-finite position {:?}", self.xyz[i])));
        }
        if let Some(t) = &self.time {
            if let Some(i) = t.iter().position(|v| !v.is_finite()) {
                return Err(IoError::content(path, format!("keyframe {i} has a non-finite time")));
            }
            if let Some(i) = t.windows(2).position(|w| w[1] <= w[0]) {
                let what = if t[i + 1] == t[i] { "repeats" } else { "goes back from" };
                return Err(IoError::content(
                    path,
                    format!(
                        "keyframe {} time {} {what} keyframe {} time {}: times must strictly increase",
                        i + 1,
                        t[i + 1],
                        i,
                        t[i]
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// Reads a trajectory in any supported form, chosen by extension.
pub fn read_trajectory(path: &Path) -> Result<Trajectory> {
    let bytes = std::fs::read(path).map_err(|e| IoError::os(path, e))?;
    parse_trajectory(path, &bytes)
}

/// Parses a trajectory file's bytes, its form chosen by `path`'s extension (which
/// the messages name): LIO-SAM PCD, CSV `time,x,y,z`, or TUM otherwise.
pub fn parse_trajectory(path: &Path, bytes: &[u8]) -> Result<Trajectory> {
    let traj = match extension(path).as_str() {
        "pcd" => pcd_trajectory(path, &pcd::parse_pcd(path, bytes)?)?,
        "csv" => parse_csv_trajectory(path, bytes)?,
        _ => parse_tum(path, bytes)?,
    };
    traj.validate(path)?;
    Ok(traj)
}

fn pcd_trajectory(path: &Path, p: &pcd::Pcd) -> Result<Trajectory> {
    let col =
        |n: &str| p.column_f64(n).ok_or_else(|| IoError::format(path, "PCD trajectory", format!("no '{n}' field")));
    let (x, y, z) = (col("x")?, col("y")?, col("z")?);
    Ok(Trajectory { time: p.column_f64("time"), xyz: (0..p.points).map(|i| [x[i], y[i], z[i]]).collect() })
}

fn parse_tum(path: &Path, bytes: &[u8]) -> Result<Trajectory> {
    let text = std::str::from_utf8(bytes)
        .map_err(|e| IoError::format(path, "TUM trajectory", format!("not UTF-8 text ({e})")))?;
    let mut t = Trajectory { time: Some(Vec::new()), xyz: Vec::new() };
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let vals: Vec<f64> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .enumerate()
            .map(|(j, s)| s.parse::<f64>().map_err(|_| j + 1))
            .collect::<std::result::Result<_, _>>()
            .map_err(|j| {
                IoError::line(
                    path,
                    k as u64 + 1,
                    format!("value {j} is not a number: not TUM 'timestamp tx ty tz qx qy qz qw'"),
                )
            })?;
        if vals.len() != 8 {
            return Err(IoError::line(
                path,
                k as u64 + 1,
                format!("TUM lines have 8 numbers (timestamp tx ty tz qx qy qz qw), this one has {}", vals.len()),
            ));
        }
        t.time.as_mut().unwrap().push(vals[0]);
        t.xyz.push([vals[1], vals[2], vals[3]]);
    }
    Ok(t)
}

/// Column positions of a CSV header, by name (case-insensitive, trimmed).
pub(crate) fn header_index(headers: &csv::StringRecord, name: &str) -> Option<usize> {
    headers.iter().position(|h| h.trim().eq_ignore_ascii_case(name))
}

/// A CSV header in words for an error: its column names when they look like
/// names, else only how many fields it has (the file may be no CSV at all, and
/// its content is not for an error message to repeat).
pub(crate) fn header_words(headers: &csv::StringRecord) -> String {
    let name_like = |h: &str| {
        h.len() <= 40 && h.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | ' ' | '(' | ')'))
    };
    if headers.iter().all(name_like) {
        format!("found columns {}", headers.iter().collect::<Vec<_>>().join(", "))
    } else {
        format!("line 1 is no header of named columns ({} fields)", headers.len())
    }
}

/// A CSV reader over a file's bytes, as every CSV input is read: fields trimmed, `#`
/// comments skipped.
pub(crate) fn csv_reader(bytes: &[u8]) -> csv::Reader<&[u8]> {
    csv::ReaderBuilder::new().trim(csv::Trim::All).comment(Some(b'#')).from_reader(bytes)
}

pub(crate) fn csv_err(path: &Path, e: csv::Error) -> IoError {
    match e.position() {
        Some(p) => IoError::line(path, p.line(), e.to_string()),
        None => IoError::format(path, "CSV", e.to_string()),
    }
}

/// A numeric field of a CSV record; `None` when empty.
pub(crate) fn csv_number(path: &Path, rec: &csv::StringRecord, idx: usize, name: &str) -> Result<Option<f64>> {
    let line = rec.position().map_or(0, |p| p.line());
    match rec.get(idx).map(str::trim) {
        None | Some("") => Ok(None),
        Some(s) => s
            .parse::<f64>()
            .map(Some)
            .map_err(|_| IoError::line(path, line, format!("{name} (column {}) is not a number", idx + 1))),
    }
}

fn parse_csv_trajectory(path: &Path, bytes: &[u8]) -> Result<Trajectory> {
    let mut rdr = csv_reader(bytes);
    let headers = rdr.headers().map_err(|e| csv_err(path, e))?.clone();
    let need = |n: &str| {
        header_index(&headers, n).ok_or_else(|| {
            IoError::format(
                path,
                "trajectory CSV",
                format!("the header has no '{n}' column (need time,x,y,z; {})", header_words(&headers)),
            )
        })
    };
    let (ix, iy, iz) = (need("x")?, need("y")?, need("z")?);
    let it = header_index(&headers, "time");
    let mut xyz = Vec::new();
    let mut times = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| csv_err(path, e))?;
        let line = rec.position().map_or(0, |p| p.line());
        let mut p = [0.0; 3];
        for (k, (i, n)) in [(ix, "x"), (iy, "y"), (iz, "z")].into_iter().enumerate() {
            p[k] = csv_number(path, &rec, i, n)?.ok_or_else(|| IoError::line(path, line, format!("{n} is empty")))?;
        }
        xyz.push(p);
        times.push(match it {
            Some(i) => csv_number(path, &rec, i, "time")?,
            None => None,
        });
    }
    let time = if times.iter().all(Option::is_some) && !times.is_empty() {
        Some(times.into_iter().map(Option::unwrap).collect())
    } else if times.iter().all(Option::is_none) {
        None
    } else {
        return Err(IoError::content(path, "some rows have a time and others not: give every time or none"));
    };
    Ok(Trajectory { time, xyz })
}

/// The trajectory as a table `time,x,y,z` (time null where unknown).
pub fn trajectory_frame(t: &Trajectory) -> DataFrame {
    let time: Vec<Option<f64>> = match &t.time {
        Some(v) => v.iter().copied().map(Some).collect(),
        None => vec![None; t.len()],
    };
    let axis = |k: usize| t.xyz.iter().map(|p| p[k]).collect::<Vec<f64>>();
    DataFrame::new(
        t.len(),
        vec![
            Column::new("time".into(), time),
            Column::new("x".into(), axis(0)),
            Column::new("y".into(), axis(1)),
            Column::new("z".into(), axis(2)),
        ],
    )
    .expect("columns of equal length")
}

/// Writes `time,x,y,z` CSV (time empty where unknown), atomically.
pub fn write_trajectory_csv(path: &Path, t: &Trajectory) -> Result<()> {
    table::write_csv(path, &mut trajectory_frame(t))
}

/// Writes a TUM text trajectory (identity orientation; times required), atomically.
pub fn write_tum(path: &Path, t: &Trajectory) -> Result<()> {
    let times = t.time.as_ref().ok_or_else(|| IoError::content(path, "TUM needs keyframe times"))?;
    let mut s = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for (ti, p) in times.iter().zip(&t.xyz) {
        s.push_str(&format!("{ti:.6} {} {} {} 0 0 0 1\n", p[0], p[1], p[2]));
    }
    atomic::write_bytes(path, s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_round_trip_and_tum() {
        let dir = tempfile::tempdir().unwrap();
        let t = Trajectory {
            time: Some(vec![1_676_000_000.123456, 1_676_000_001.5, 1_676_000_003.0]),
            xyz: vec![[0.0, 0.0, 0.0], [1.25, -0.5, 0.125], [2.5, -1.0, 0.3]],
        };
        let csv = dir.path().join("t.csv");
        write_trajectory_csv(&csv, &t).unwrap();
        let back = read_trajectory(&csv).unwrap();
        assert_eq!(back.xyz, t.xyz);
        assert!((back.time.unwrap()[0] - 1_676_000_000.123456).abs() < 1e-6);
        let tum = dir.path().join("t.txt");
        write_tum(&tum, &t).unwrap();
        assert_eq!(read_trajectory(&tum).unwrap().xyz, t.xyz);
        assert!((t.horizontal_length() - 2.0 * (1.25f64.powi(2) + 0.25).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn csv_without_times_writes_empty_time() {
        let dir = tempfile::tempdir().unwrap();
        let t = Trajectory { time: None, xyz: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]] };
        let csv = dir.path().join("t.csv");
        write_trajectory_csv(&csv, &t).unwrap();
        let text = std::fs::read_to_string(&csv).unwrap();
        assert!(text.starts_with("time,x,y,z\n,0.0,0.0,0.0\n"), "{text}");
        assert_eq!(read_trajectory(&csv).unwrap(), t);
    }

    #[test]
    fn bad_rows_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.csv");
        std::fs::write(&p, "time,x,y,z\n1,0,0,0\n2,1,zz,0\n").unwrap();
        let e = read_trajectory(&p).unwrap_err().to_string();
        assert!(e.contains("t.csv") && e.contains("line 3") && e.contains("y (column 3)"), "{e}");
        std::fs::write(&p, "time,x,y,z\n1,0,0,0\n1,1,0,0\n").unwrap();
        let e = read_trajectory(&p).unwrap_err().to_string();
        assert!(e.contains("repeats"), "{e}");
        std::fs::write(&p, "t,x,y\n1,0,0\n").unwrap();
        let e = read_trajectory(&p).unwrap_err().to_string();
        assert!(e.contains("'z'"), "{e}");
        let tum = dir.path().join("t.txt");
        std::fs::write(&tum, "# c\n1 0 0 0 0 0 0 1\n2 0 0\n").unwrap();
        let e = read_trajectory(&tum).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("8 numbers"), "{e}");
    }
}
