//! Input and output at the edges of the pipeline: every file format lives here,
//! so the stages work on in-memory types only.
//!
//! | module | reads | writes |
//! |---|---|---|
//! | [`las`] | LAS 1.2–1.4 and LAZ, every point format | LAS/LAZ 1.4 with a WKT CRS, millimetre scale |
//! | [`pcd`] | PCD `ascii`, `binary`, `binary_compressed` | the same three |
//! | [`trajectory`] | LIO-SAM PCD, TUM text, CSV | CSV `time,x,y,z` |
//! | [`barometer`] | CSV `time,pressure_pa[,temperature_c]` | |
//! | [`raster`] | any raster GDAL reads (the DOM) | Float32 GeoTIFF, ESRI ASCII grid |
//! | [`table`] | | CSV and Parquet through polars |
//!
//! Every writer goes through [`atomic::write_atomic`]: the product is written to a
//! hidden temporary file beside its final name and renamed into place only when
//! complete, so a failed or killed run leaves no half-written product.

pub mod atomic;
pub mod barometer;
pub mod las;
pub mod pcd;
pub mod raster;
pub mod table;
pub mod text;
pub mod trajectory;

use std::path::{Path, PathBuf};

pub use atomic::write_atomic;

/// An input or output problem, always naming the file.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    /// The operating system refused (missing file, permission, full disk...).
    #[error("{}: {source}", path.display())]
    Os { path: PathBuf, source: std::io::Error },
    /// The file is not valid in its format; `detail` says where and why.
    #[error("{}: not a valid {format} file: {detail}", path.display())]
    Format { path: PathBuf, format: &'static str, detail: String },
    /// A text table with a bad line.
    #[error("{}: line {line}: {detail}", path.display())]
    Line { path: PathBuf, line: u64, detail: String },
    /// The file is valid but its content cannot be used for this purpose.
    #[error("{}: {detail}", path.display())]
    Content { path: PathBuf, detail: String },
    /// The LAS/LAZ library refused the file.
    #[error("{}: LAS/LAZ: {source}", path.display())]
    Las { path: PathBuf, source: ::las::Error },
    /// GDAL refused the file.
    #[error("{}: GDAL: {source}", path.display())]
    Gdal { path: PathBuf, source: gdal::errors::GdalError },
    /// Polars could not write a table.
    #[error("{}: table: {source}", path.display())]
    Table { path: PathBuf, source: polars::error::PolarsError },
}

/// Result of an I/O operation.
pub type Result<T> = std::result::Result<T, IoError>;

/// `$body` with `$p` bound to the path of any variant of `$e`.
macro_rules! with_path {
    ($e:expr, $p:ident => $body:expr) => {
        match $e {
            IoError::Os { path: $p, .. }
            | IoError::Format { path: $p, .. }
            | IoError::Line { path: $p, .. }
            | IoError::Content { path: $p, .. }
            | IoError::Las { path: $p, .. }
            | IoError::Gdal { path: $p, .. }
            | IoError::Table { path: $p, .. } => $body,
        }
    };
}

impl IoError {
    /// The file the problem is about.
    pub fn path(&self) -> &Path {
        with_path!(self, path => path)
    }

    /// The same error, naming `to` where it named `from`.
    pub(crate) fn naming(mut self, from: &Path, to: &Path) -> Self {
        with_path!(&mut self, path => {
            if path == from {
                *path = to.to_path_buf();
            }
        });
        self
    }

    pub(crate) fn os(path: &Path, source: std::io::Error) -> Self {
        IoError::Os { path: path.to_path_buf(), source }
    }

    pub(crate) fn format(path: &Path, format: &'static str, detail: impl Into<String>) -> Self {
        IoError::Format { path: path.to_path_buf(), format, detail: detail.into() }
    }

    pub(crate) fn content(path: &Path, detail: impl Into<String>) -> Self {
        IoError::Content { path: path.to_path_buf(), detail: detail.into() }
    }

    pub(crate) fn line(path: &Path, line: u64, detail: impl Into<String>) -> Self {
        IoError::Line { path: path.to_path_buf(), line, detail: detail.into() }
    }
}

/// The lower-case extension of a path, or "" when it has none.
pub(crate) fn extension(path: &Path) -> String {
    path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase()
}

/// Reads a point cloud in any supported map format, chosen by extension
/// (`.las`, `.laz`, `.pcd`).
pub fn read_map(path: &Path) -> Result<crate::cloud::PointCloud> {
    read_map_noted(path).map(|(c, _)| c)
}

/// [`read_map`], and notes on what was read past or dropped (NaN points, bytes
/// beyond the declared points), for the user to see.
pub fn read_map_noted(path: &Path) -> Result<(crate::cloud::PointCloud, Vec<String>)> {
    match extension(path).as_str() {
        "las" | "laz" => Ok((las::read_las(path)?.cloud, Vec::new())),
        "pcd" => {
            let pcd = pcd::read_pcd(path)?;
            let (cloud, nan) = pcd.to_cloud_counted(path)?;
            let mut notes = Vec::new();
            if nan > 0 {
                notes.push(format!("{nan} of {} points have a NaN coordinate and were dropped", pcd.points));
            }
            if pcd.trailing_bytes > 0 {
                notes
                    .push(format!("{} bytes past POINTS {} × the record were ignored", pcd.trailing_bytes, pcd.points));
            }
            Ok((cloud, notes))
        }
        other => Err(IoError::content(path, format!("unknown map format '.{other}': give a .las, .laz or .pcd file"))),
    }
}
