//! Tables out through polars: CSV for people and spreadsheets, Parquet for
//! pandas, polars and R.

use super::{IoError, Result, atomic};
use polars::prelude::{CsvWriter, DataFrame, ParquetWriter, SerWriter};
use std::path::Path;

fn table_err(path: &Path) -> impl FnOnce(polars::error::PolarsError) -> IoError + '_ {
    move |source| IoError::Table { path: path.to_path_buf(), source }
}

/// Writes a CSV table with a header, atomically.
pub fn write_csv(path: &Path, df: &mut DataFrame) -> Result<()> {
    atomic::write_atomic(path, |tmp| {
        let mut f = atomic::create(tmp)?;
        CsvWriter::new(&mut f).include_header(true).finish(df).map_err(table_err(path))?;
        std::io::Write::flush(&mut f).map_err(|e| IoError::os(tmp, e))
    })
}

/// Writes a Parquet table, atomically.
pub fn write_parquet(path: &Path, df: &mut DataFrame) -> Result<()> {
    atomic::write_atomic(path, |tmp| {
        let f = std::fs::File::create(tmp).map_err(|e| IoError::os(tmp, e))?;
        ParquetWriter::new(f).finish(df).map_err(table_err(path))?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use polars::prelude::*;

    #[test]
    fn csv_and_parquet_are_written() {
        let dir = tempfile::tempdir().unwrap();
        let mut df = DataFrame::new(
            2,
            vec![Column::new("station_m".into(), [0.0, 10.0]), Column::new("area_m2".into(), [1.5, 2.25])],
        )
        .unwrap();
        let csv = dir.path().join("s.csv");
        write_csv(&csv, &mut df).unwrap();
        assert_eq!(std::fs::read_to_string(&csv).unwrap(), "station_m,area_m2\n0.0,1.5\n10.0,2.25\n");
        let pq = dir.path().join("s.parquet");
        write_parquet(&pq, &mut df).unwrap();
        let back = ParquetReader::new(std::fs::File::open(&pq).unwrap()).finish().unwrap();
        assert_eq!(back, df);
    }
}
