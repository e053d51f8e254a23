//! `ascdams`: SLAM LiDAR surveys of debris-flow gullies turned into corrected
//! maps, cross sections, DEMs and multi-temporal change reports, after the
//! AscDAMs method (DBADC deviation correction, WEVG smoothing, cross-section
//! extraction) and going past it where the method notes say.
//!
//! The library is laid out as the pipeline: [`catalogue`] (what the user asks for),
//! [`io`] (every file format, at the edges), [`cloud`] (the in-memory point cloud),
//! [`check`] (validating inputs before any work), one module per stage, and
//! [`products`] (what the stages write, where, and how the report reads it back).

pub mod catalogue;
pub mod chainage;
pub mod change;
pub mod check;
pub mod cloud;
pub mod colour;
pub mod correct;
pub mod dem;
pub mod export;
pub mod geom;
pub mod io;
pub mod knn;
pub mod params;
pub mod pipeline;
pub mod plot;
pub mod products;
pub mod progress;
pub mod raster;
pub mod report;
pub mod sections;
pub mod smooth;
pub mod synth;

pub use catalogue::Catalogue;
pub use cloud::PointCloud;
