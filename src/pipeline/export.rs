//! `export`: an epoch's flow-model grids under `OUT/exports/<id>/`: `flow_dem.tif`
//! and `flow_dem.asc` (the channel DEM, burnt into `--base-dem` when given),
//! `entrainment.tif` and `entrainment.asc` (the loose-deposit thickness from the
//! latest comparison ending at this epoch) and `export.json` (their statistics, as
//! GRASS `r.univar` gives them).

use super::PipelineError;
use crate::catalogue::Catalogue;
use crate::dem::{self, DemStats};
use crate::export::{self, FlowGrids};
use crate::io::raster::{read_grid, same_crs, write_ascii_grid, write_geotiff};
use crate::io::{IoError, atomic};
use crate::products::{comparison_dir, epoch_dir};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// `export.json`.
#[derive(Debug, Clone, Serialize)]
pub struct ExportSummary {
    pub epoch: String,
    pub cell_m: f64,
    pub feather_m: f64,
    pub base_dem: Option<String>,
    /// The comparison whose later-epoch deposits give the entrainment depth.
    pub entrainment_from: Option<String>,
    pub channel_cells: usize,
    pub dem: DemStats,
    pub entrainment: Option<DemStats>,
}

/// What an export wrote.
pub struct ExportOutput {
    pub dir: PathBuf,
    pub summary: ExportSummary,
}

/// The folder of an epoch's exports.
pub fn export_dir(out: &Path, id: &str) -> PathBuf {
    out.join("exports").join(id)
}

/// Exports epoch `id`'s grids at `cell_m` (its DEM's cell by default).
pub fn export_epoch(
    cat: &Catalogue,
    id: &str,
    out: &Path,
    base_dem: Option<&Path>,
    cell_m: Option<f64>,
    feather_m: f64,
) -> Result<ExportOutput, PipelineError> {
    let io_err = |source| PipelineError::Io { epoch: id.into(), source };
    let dem_path = epoch_dir(out, id).join("dem.tif");
    if !dem_path.exists() {
        return Err(PipelineError::NotProcessed { epoch: id.into(), file: dem_path });
    }
    let (channel, _) = read_grid(&dem_path).map_err(io_err)?;
    let base = match base_dem {
        Some(p) => {
            let (g, crs) = read_grid(p).map_err(io_err)?;
            if !same_crs(crs.as_deref().unwrap_or(""), &cat.site.crs_wkt) {
                let detail = format!(
                    "the base DEM's CRS is not the site's ({}): reproject it with `gdalwarp -t_srs {} {} base_{}.tif`",
                    cat.site.crs,
                    cat.site.crs,
                    p.display(),
                    id
                );
                return Err(io_err(IoError::content(p, detail)));
            }
            Some(g)
        }
        None => None,
    };
    // the entrainment depth: the latest comparison that ends at this epoch
    let source = cat
        .comparisons
        .iter()
        .rev()
        .map(|c| (c.from.clone(), c.to.clone()))
        .chain(cat.epochs.iter().map(|e| (e.id.clone(), id.to_string())))
        .filter(|(_, to)| to == id)
        .map(|(from, to)| comparison_dir(out, &from, &to))
        .find(|d| d.join("entrainment.tif").exists());
    let entrainment = match &source {
        Some(d) => Some(read_grid(&d.join("entrainment.tif")).map_err(io_err)?.0),
        None => None,
    };
    let cell = cell_m.unwrap_or(channel.cell_m);
    let FlowGrids { dem: flow, entrainment: ent, channel_cells } =
        export::flow_grids(&channel, entrainment.as_ref(), base.as_ref(), cell, feather_m)
            .map_err(|e| io_err(IoError::content(&dem_path, e.to_string())))?;
    let dir = export_dir(out, id);
    let crs = &cat.site.crs_wkt;
    write_geotiff(&dir.join("flow_dem.tif"), &flow, crs).map_err(io_err)?;
    write_ascii_grid(&dir.join("flow_dem.asc"), &flow, crs).map_err(io_err)?;
    if let Some(e) = &ent {
        write_geotiff(&dir.join("entrainment.tif"), e, crs).map_err(io_err)?;
        write_ascii_grid(&dir.join("entrainment.asc"), e, crs).map_err(io_err)?;
    }
    let summary = ExportSummary {
        epoch: id.into(),
        cell_m: cell,
        feather_m,
        base_dem: base_dem.map(|p| p.display().to_string()),
        entrainment_from: source.as_ref().and_then(|d| d.file_name()).map(|n| n.to_string_lossy().into_owned()),
        channel_cells,
        dem: dem::stats(&flow),
        entrainment: ent.as_ref().map(dem::stats),
    };
    let json = serde_json::to_string_pretty(&summary).expect("summary serialises");
    let f = dir.join("export.json");
    atomic::write_bytes(&f, json).map_err(io_err)?;
    Ok(ExportOutput { dir, summary })
}
