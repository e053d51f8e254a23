//! The tables of an epoch's products, as polars data frames.

use crate::sections::Section;
use polars::prelude::{Column, DataFrame};

/// `sections.{parquet,csv}`: every section's raw projected points and reconstructed
/// profile, one row a point: `station_m, kind (raw | reconstructed), x, y, offset_m, z_m`.
pub fn section_points(sections: &[Section]) -> DataFrame {
    let rows: usize = sections.iter().map(|s| s.raw.len() + s.profile.len()).sum();
    let (mut station, mut kind, mut x, mut y, mut off, mut z) = (
        Vec::with_capacity(rows),
        Vec::with_capacity(rows),
        Vec::with_capacity(rows),
        Vec::with_capacity(rows),
        Vec::with_capacity(rows),
        Vec::with_capacity(rows),
    );
    for s in sections {
        for (name, pts) in [("raw", &s.raw), ("reconstructed", &s.profile)] {
            for p in pts {
                let w = s.station.world(p[0]);
                station.push(s.station.station_m);
                kind.push(name);
                x.push(w[0]);
                y.push(w[1]);
                off.push(p[0]);
                z.push(p[1]);
            }
        }
    }
    DataFrame::new(
        rows,
        vec![
            Column::new("station_m".into(), station),
            Column::new("kind".into(), kind),
            Column::new("x".into(), x),
            Column::new("y".into(), y),
            Column::new("offset_m".into(), off),
            Column::new("z_m".into(), z),
        ],
    )
    .expect("columns of one length")
}

/// `section_stations.{parquet,csv}`: one row a station: its plane (the trajectory
/// point, the offset axis) and the section's measurements (empty where the profile
/// does not tell).
pub fn section_stations(sections: &[Section]) -> DataFrame {
    let col = |name: &str, f: &dyn Fn(&Section) -> f64| {
        Column::new(name.into(), sections.iter().map(f).collect::<Vec<f64>>())
    };
    let opt = |name: &str, f: &dyn Fn(&Section) -> Option<f64>| {
        Column::new(name.into(), sections.iter().map(f).collect::<Vec<Option<f64>>>())
    };
    DataFrame::new(
        sections.len(),
        vec![
            col("station_m", &|s| s.station.station_m),
            col("x", &|s| s.station.centre[0]),
            col("y", &|s| s.station.centre[1]),
            col("z", &|s| s.station.centre[2]),
            col("axis_x", &|s| s.station.axis[0]),
            col("axis_y", &|s| s.station.axis[1]),
            Column::new("named".into(), sections.iter().map(|s| s.station.named).collect::<Vec<bool>>()),
            Column::new("points".into(), sections.iter().map(|s| s.metrics.points as u64).collect::<Vec<u64>>()),
            opt("thalweg_offset_m", &|s| s.metrics.thalweg.map(|t| t[0])),
            opt("thalweg_z_m", &|s| s.metrics.thalweg.map(|t| t[1])),
            opt("bed_z_m", &|s| s.metrics.bed_z_m),
            opt("bed_width_m", &|s| s.metrics.bed_width_m),
            opt("area_level_m", &|s| s.metrics.area_level_m),
            opt("area_m2", &|s| s.metrics.area_m2),
        ],
    )
    .expect("columns of one length")
}

/// `trajectory_smoothed.csv`: the corrected, smoothed, densified trajectory with its
/// chainage (`station_m, x, y, z`): the basis of stations, read back by `compare`.
pub fn path_table(path: &crate::chainage::Chainage) -> DataFrame {
    let v = path.vertices();
    DataFrame::new(
        v.len(),
        vec![
            Column::new("station_m".into(), path.stations().to_vec()),
            Column::new("x".into(), v.iter().map(|p| p[0]).collect::<Vec<f64>>()),
            Column::new("y".into(), v.iter().map(|p| p[1]).collect::<Vec<f64>>()),
            Column::new("z".into(), v.iter().map(|p| p[2]).collect::<Vec<f64>>()),
        ],
    )
    .expect("columns of one length")
}

/// Reads `trajectory_smoothed.csv` back: its vertices (none for an epoch without a
/// trajectory).
pub fn read_path(path: &std::path::Path) -> crate::io::Result<Vec<[f64; 3]>> {
    use crate::io::IoError;
    #[derive(serde::Deserialize)]
    struct Row {
        x: f64,
        y: f64,
        z: f64,
    }
    let mut r = csv::Reader::from_path(path).map_err(|e| IoError::content(path, e.to_string()))?;
    let mut out = Vec::new();
    for (i, row) in r.deserialize::<Row>().enumerate() {
        let row =
            row.map_err(|e| IoError::Line { path: path.to_path_buf(), line: i as u64 + 2, detail: e.to_string() })?;
        out.push([row.x, row.y, row.z]);
    }
    // none: an epoch without a trajectory (georeferenced) writes the header only
    if out.len() == 1 {
        return Err(IoError::content(path, "the smoothed trajectory has one point: a path needs two"));
    }
    Ok(out)
}
