//! Rasters through GDAL: the DOM in, DEMs and DoDs out.
//!
//! Outputs follow what flow models and change tools expect (method notes,
//! "Facts about the formats"): square cells, an origin on a whole multiple of the
//! cell size, Float32, nodata set and the CRS recorded. GeoTIFF goes through
//! GDAL's GTiff driver (tiled, DEFLATE); the ESRI ASCII grid is written here with
//! a `.prj` beside it (ESRI WKT from GDAL), which GDAL, QGIS, GRASS, FLO-2D,
//! RAMMS and EDDA read.

use super::{IoError, Result, atomic};
use crate::raster::{Gray, Grid};
use gdal::raster::{Buffer, RasterCreationOptions};
use gdal::spatial_ref::SpatialRef;
use gdal::{Dataset, DriverManager};
use std::io::Write;
use std::path::{Path, PathBuf};

fn gdal_err(path: &Path) -> impl FnOnce(gdal::errors::GdalError) -> IoError + '_ {
    move |source| IoError::Gdal { path: path.to_path_buf(), source }
}

/// What `gdalinfo` would say first about a raster.
#[derive(Debug, Clone)]
pub struct RasterInfo {
    pub width: usize,
    pub height: usize,
    pub bands: usize,
    pub geotransform: [f64; 6],
    /// WKT of the CRS, `None` when the file has none.
    pub crs_wkt: Option<String>,
    pub crs_name: Option<String>,
    pub projected: bool,
    pub geographic: bool,
}

impl RasterInfo {
    /// Pixel size (x, y) in CRS units.
    pub fn resolution(&self) -> (f64, f64) {
        (self.geotransform[1].abs(), self.geotransform[5].abs())
    }

    /// World bounds `[xmin, ymin, xmax, ymax]` (north-up rasters).
    pub fn bounds(&self) -> [f64; 4] {
        let g = self.geotransform;
        let xs = [g[0], g[0] + g[1] * self.width as f64 + g[2] * self.height as f64];
        let ys = [g[3], g[3] + g[4] * self.width as f64 + g[5] * self.height as f64];
        [xs[0].min(xs[1]), ys[0].min(ys[1]), xs[0].max(xs[1]), ys[0].max(ys[1])]
    }

    pub fn contains(&self, x: f64, y: f64) -> bool {
        let b = self.bounds();
        x >= b[0] && x <= b[2] && y >= b[1] && y <= b[3]
    }
}

/// The most cells a grid may have (at 4 bytes a cell, 4 GB a layer): a stated cap,
/// well above a 2-km gully at 5 cm, that a stray point far off or a tiny cell
/// would exceed.
pub const MAX_GRID_CELLS: f64 = 1e9;

/// Memory available now (Linux `MemAvailable`), in bytes.
pub fn available_memory() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}

/// Refuses a grid of `width × height` cells (`bytes` each) named `what` that
/// exceeds [`MAX_GRID_CELLS`] or half the memory available, before it is allocated.
pub fn check_grid_size(
    width: f64,
    height: f64,
    bytes: f64,
    what: &str,
    cell_m: f64,
) -> std::result::Result<(), String> {
    let cells = width * height;
    let need = cells * bytes;
    if cells.is_nan() || cells > MAX_GRID_CELLS {
        return Err(format!(
            "{what} would be {width:.0} × {height:.0} cells of {cell_m} m ({cells:.3e} cells), more than the cap of {MAX_GRID_CELLS:.0e}: use a larger cell, or crop the map's stray points"
        ));
    }
    if let Some(avail) = available_memory()
        && need > avail / 2.0
    {
        return Err(format!(
            "{what} would be {width:.0} × {height:.0} cells of {cell_m} m and need {:.1} GB, more than half the {:.1} GB of memory available: use a larger cell",
            need / 1e9,
            avail / 1e9
        ));
    }
    Ok(())
}

fn info_of(path: &Path, ds: &Dataset) -> Result<RasterInfo> {
    let (width, height) = ds.raster_size();
    let srs = ds.spatial_ref().ok();
    Ok(RasterInfo {
        width,
        height,
        bands: ds.raster_count(),
        geotransform: ds.geo_transform().map_err(gdal_err(path))?,
        crs_wkt: srs.as_ref().and_then(|s| s.to_wkt().ok()).filter(|w| !w.is_empty()),
        crs_name: srs.as_ref().and_then(|s| s.name()),
        projected: srs.as_ref().is_some_and(|s| s.is_projected()),
        geographic: srs.as_ref().is_some_and(|s| s.is_geographic()),
    })
}

fn open(path: &Path) -> Result<Dataset> {
    if !path.exists() {
        return Err(IoError::os(path, std::io::Error::from(std::io::ErrorKind::NotFound)));
    }
    let len = std::fs::metadata(path).map_err(|e| IoError::os(path, e))?.len();
    if len == 0 {
        return Err(IoError::content(path, "an empty file (0 bytes), not a raster"));
    }
    Dataset::open(path).map_err(|_| {
        IoError::content(
            path,
            format!(
                "GDAL cannot read this {len}-byte file as a raster (a GeoTIFF, or another format `gdalinfo` opens): is it truncated, or another kind of file?"
            ),
        )
    })
}

/// Reads a raster's size, georeferencing and CRS without its pixels.
pub fn raster_info(path: &Path) -> Result<RasterInfo> {
    let ds = open(path)?;
    info_of(path, &ds)
}

/// A DOM: every band as `f32`, with its georeferencing.
#[derive(Debug, Clone)]
pub struct Dom {
    pub info: RasterInfo,
    /// One row-major buffer per band.
    pub bands: Vec<Vec<f32>>,
}

impl Dom {
    /// The orthophoto's luminance, as the channel finder and the figures take it.
    pub fn gray(&self) -> Gray {
        Gray::from_bands(self.info.width, self.info.height, self.info.geotransform, &self.bands)
    }
}

/// Checks that a raster can serve as a DOM: a projected CRS in metres, north up.
pub fn check_dom_info(path: &Path, info: &RasterInfo) -> Result<()> {
    if info.crs_wkt.is_none() {
        return Err(IoError::content(
            path,
            "the orthophoto has no CRS: assign the site's with `gdal_edit.py -a_srs EPSG:<code> FILE`",
        ));
    }
    if info.geographic || !info.projected {
        return Err(IoError::content(
            path,
            format!(
                "the orthophoto's CRS ({}) is not projected: it is in degrees; reproject it to the site CRS with `gdalwarp -t_srs EPSG:<code>`",
                info.crs_name.as_deref().unwrap_or("unnamed")
            ),
        ));
    }
    let g = info.geotransform;
    if g[2] != 0.0 || g[4] != 0.0 || g[5] >= 0.0 {
        return Err(IoError::content(path, "the orthophoto is rotated or not north-up: warp it with `gdalwarp` first"));
    }
    Ok(())
}

/// Reads a DOM (any raster GDAL reads) and checks its CRS.
pub fn read_dom(path: &Path) -> Result<Dom> {
    let ds = open(path)?;
    let info = info_of(path, &ds)?;
    check_dom_info(path, &info)?;
    let bands = (1..=info.bands)
        .map(|b| {
            let band = ds.rasterband(b).map_err(gdal_err(path))?;
            Ok(band.read_band_as::<f32>().map_err(gdal_err(path))?.into_shape_and_vec().1)
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Dom { info, bands })
}

/// Reads band 1 of a single-band raster (a DEM) as a [`Grid`]; north-up only.
pub fn read_grid(path: &Path) -> Result<(Grid, Option<String>)> {
    let ds = open(path)?;
    let info = info_of(path, &ds)?;
    let g = info.geotransform;
    if g[2] != 0.0 || g[4] != 0.0 || g[5] >= 0.0 || (g[1] + g[5]).abs() > 1e-9 * g[1].abs() {
        return Err(IoError::content(path, "the raster must be north-up with square cells"));
    }
    let band = ds.rasterband(1).map_err(gdal_err(path))?;
    let nodata = band.no_data_value().unwrap_or(f32::MIN as f64) as f32;
    let data = band.read_band_as::<f32>().map_err(gdal_err(path))?.into_shape_and_vec().1;
    Ok((Grid { width: info.width, height: info.height, x0: g[0], y0: g[3], cell_m: g[1], data, nodata }, info.crs_wkt))
}

/// Writes a Float32 GeoTIFF (tiled, DEFLATE) with CRS and nodata, atomically.
pub fn write_geotiff(path: &Path, grid: &Grid, crs_wkt: &str) -> Result<()> {
    atomic::write_atomic(path, |tmp| {
        let driver = DriverManager::get_driver_by_name("GTiff").map_err(gdal_err(path))?;
        let opts =
            RasterCreationOptions::from_iter(["TILED=YES", "COMPRESS=DEFLATE", "PREDICTOR=3", "BIGTIFF=IF_SAFER"]);
        let mut ds = driver
            .create_with_band_type_with_options::<f32, _>(tmp, grid.width, grid.height, 1, &opts)
            .map_err(gdal_err(path))?;
        ds.set_geo_transform(&grid.geotransform()).map_err(gdal_err(path))?;
        ds.set_projection(crs_wkt).map_err(gdal_err(path))?;
        {
            let mut band = ds.rasterband(1).map_err(gdal_err(path))?;
            band.set_no_data_value(Some(grid.nodata as f64)).map_err(gdal_err(path))?;
            // strips of rows, so a large grid is not copied whole
            let rows = (4 << 20) / grid.width.max(1) / 4;
            let rows = rows.clamp(1, grid.height.max(1));
            for r0 in (0..grid.height).step_by(rows) {
                let r1 = (r0 + rows).min(grid.height);
                let mut buf = Buffer::new((grid.width, r1 - r0), grid.data[r0 * grid.width..r1 * grid.width].to_vec());
                band.write((0, r0 as isize), (grid.width, r1 - r0), &mut buf).map_err(gdal_err(path))?;
            }
        }
        ds.close().map_err(gdal_err(path))
    })
}

/// The `.prj` companion of an ESRI ASCII grid.
pub fn prj_path(asc: &Path) -> PathBuf {
    asc.with_extension("prj")
}

/// Writes an ESRI ASCII grid (and its `.prj`), each atomically; the `.prj` first,
/// so a complete `.asc` always has its CRS beside it.
pub fn write_ascii_grid(path: &Path, grid: &Grid, crs_wkt: &str) -> Result<()> {
    let srs = SpatialRef::from_wkt(crs_wkt).map_err(gdal_err(path))?;
    srs.morph_to_esri().map_err(gdal_err(path))?;
    let esri = srs.to_wkt().map_err(gdal_err(path))?;
    let prj = prj_path(path);
    atomic::write_bytes(&prj, &esri)?;
    atomic::write_atomic(path, |tmp| {
        let mut f = atomic::create(tmp)?;
        let yll = grid.y0 - grid.cell_m * grid.height as f64;
        let mut text = format!(
            "ncols {}\nnrows {}\nxllcorner {}\nyllcorner {}\ncellsize {}\nNODATA_value {}\n",
            grid.width, grid.height, grid.x0, yll, grid.cell_m, grid.nodata
        );
        for row in grid.data.chunks(grid.width.max(1)) {
            for (i, v) in row.iter().enumerate() {
                if i > 0 {
                    text.push(' ');
                }
                if grid.is_nodata(*v) {
                    text.push_str(&grid.nodata.to_string());
                } else {
                    text.push_str(&format!("{v:.3}"));
                }
            }
            text.push('\n');
            if text.len() > 1 << 20 {
                f.write_all(text.as_bytes()).map_err(|e| IoError::os(tmp, e))?;
                text.clear();
            }
        }
        f.write_all(text.as_bytes()).and_then(|_| f.flush()).map_err(|e| IoError::os(tmp, e))
    })
}

/// The WKT of a CRS given as GDAL accepts it (`EPSG:32648`, WKT, PROJ string).
pub fn crs_wkt(definition: &str) -> std::result::Result<String, String> {
    let srs = SpatialRef::from_definition(definition).map_err(|e| e.to_string())?;
    srs.to_wkt().map_err(|e| e.to_string())
}

/// Facts about a CRS definition, for validation.
#[derive(Debug, Clone)]
pub struct CrsFacts {
    pub wkt: String,
    pub name: String,
    pub projected: bool,
    /// Metres per linear unit (1.0 for metres).
    pub linear_unit_m: f64,
}

/// Parses a CRS definition with GDAL/PROJ.
pub fn crs_facts(definition: &str) -> std::result::Result<CrsFacts, String> {
    let srs = SpatialRef::from_definition(definition).map_err(|e| e.to_string())?;
    Ok(CrsFacts {
        wkt: srs.to_wkt().map_err(|e| e.to_string())?,
        name: srs.name().unwrap_or_default(),
        projected: srs.is_projected(),
        linear_unit_m: srs.linear_units(),
    })
}

/// Whether two CRS definitions (WKT or anything GDAL accepts) describe the same CRS.
pub fn same_crs(a: &str, b: &str) -> bool {
    match (SpatialRef::from_definition(a), SpatialRef::from_definition(b)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

/// Writes an 8-bit GeoTIFF (one band per slice in `bands`), atomically: used for
/// orthophotos the synthetic generator makes.
pub fn write_geotiff_u8(path: &Path, info: (usize, usize, [f64; 6]), bands: &[Vec<u8>], crs_wkt: &str) -> Result<()> {
    let (w, h, gt) = info;
    atomic::write_atomic(path, |tmp| {
        let driver = DriverManager::get_driver_by_name("GTiff").map_err(gdal_err(path))?;
        let opts = RasterCreationOptions::from_iter(["TILED=YES", "COMPRESS=DEFLATE"]);
        let mut ds = driver
            .create_with_band_type_with_options::<u8, _>(tmp, w, h, bands.len(), &opts)
            .map_err(gdal_err(path))?;
        ds.set_geo_transform(&gt).map_err(gdal_err(path))?;
        if !crs_wkt.is_empty() {
            ds.set_projection(crs_wkt).map_err(gdal_err(path))?;
        }
        for (i, data) in bands.iter().enumerate() {
            let mut band = ds.rasterband(i + 1).map_err(gdal_err(path))?;
            let mut buf = Buffer::new((w, h), data.clone());
            band.write((0, 0), (w, h), &mut buf).map_err(gdal_err(path))?;
        }
        ds.close().map_err(gdal_err(path))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn utm() -> String {
        crs_wkt("EPSG:32648").unwrap()
    }

    #[test]
    fn geotiff_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let mut g = Grid::new(7, 5, 452_000.0, 3_430_500.0, 0.5, -9999.0);
        for (i, v) in g.data.iter_mut().enumerate() {
            if i % 3 != 0 {
                *v = 1600.0 + i as f32 * 0.25;
            }
        }
        let p = dir.path().join("dem.tif");
        write_geotiff(&p, &g, &utm()).unwrap();
        let (back, wkt) = read_grid(&p).unwrap();
        assert_eq!(back, g);
        assert!(same_crs(&wkt.unwrap(), "EPSG:32648"));
    }

    #[test]
    fn crs_facts_know_projected_from_geographic() {
        assert!(crs_facts("EPSG:32648").unwrap().projected);
        assert!(!crs_facts("EPSG:4326").unwrap().projected);
        assert!(crs_facts("EPSG:not-a-code").is_err());
    }

    #[test]
    fn a_geographic_dom_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("dom.tif");
        let wgs = crs_wkt("EPSG:4326").unwrap();
        write_geotiff_u8(&p, (4, 4, [103.5, 1e-5, 0.0, 31.0, 0.0, -1e-5]), &[vec![0; 16]], &wgs).unwrap();
        let e = read_dom(&p).unwrap_err().to_string();
        assert!(e.contains("dom.tif") && e.contains("not projected"), "{e}");
        let p2 = dir.path().join("nocrs.tif");
        write_geotiff_u8(&p2, (4, 4, [452_000.0, 1.0, 0.0, 3_430_000.0, 0.0, -1.0]), &[vec![0; 16]], "").unwrap();
        let e = read_dom(&p2).unwrap_err().to_string();
        assert!(e.contains("nocrs.tif") && e.contains("no CRS"), "{e}");
    }
}
