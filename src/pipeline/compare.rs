//! `compare`: reads two processed epochs, runs the change stages and writes the
//! comparison's products under `OUT/comparisons/<from>__<to>/` (contract section 3):
//! `summary.json`, `sections.{csv,parquet}`, `deposits.{csv,parquet}`, `dod.tif`,
//! `profiles.{csv,parquet}` (both epochs' reconstructed profiles at each station),
//! `dod_lod.tif` (the per-cell level of detection), `map_to_aligned.laz` (the later
//! epoch's corrected map aligned onto the reference),
//! `m3c2.laz` (core points with their 3-D change) and, with
//! [`CompareOptions::full_clouds`], `map_change.laz` (the reference epoch's smoothed
//! map with the M3C2 distance of its nearest core point, for CloudCompare). Every
//! product is written after every stage has succeeded.

use super::{PipelineError, reuse, tables};
use crate::catalogue::Catalogue;
use crate::change::{self, Change, EpochData};
use crate::cloud::PointCloud;
use crate::io::atomic;
use crate::io::las::{Fields, LasWriteOptions, read_las, read_las_fields, write_las};
use crate::io::raster::{read_dom, write_ascii_grid, write_geotiff};
use crate::io::table::{write_csv, write_parquet};
use crate::products::{
    CHANGE_MAP, FIG_ALONG, FIG_DOD, FIG_PROFILE, FIG_TRAJECTORIES, FIG_WALLS, M3C2_CORES, MAP_CORRECTED, MAP_SMOOTHED,
    MAP_TO_ALIGNED, SUMMARY_JSON, Summary, TRAJECTORY_SMOOTHED, comparison_dir, epoch_dir, read_json, report_sections,
    section_figure,
};
use crate::raster::Grid;
use polars::prelude::{Column, DataFrame};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What a comparison produced.
pub struct CompareOutput {
    pub dir: PathBuf,
    pub summary: Summary,
    pub seconds: f64,
    /// The products were there already, from the same epochs and parameters.
    pub reused: bool,
    /// What the products were made from, for the record that lets a later run
    /// reuse them ([`reuse::record`], once everything in the folder is written);
    /// `None` when an epoch has no record of its own.
    pub key: Option<reuse::Key>,
}

/// A processed epoch as `compare` reads it back: the corrected map's points (read,
/// or borrowed from [`Held`]) and the corrected, smoothed trajectory (empty for an
/// epoch without one).
pub struct Loaded<'a> {
    pub xyz: std::borrow::Cow<'a, [[f64; 3]]>,
    pub path: Vec<[f64; 3]>,
}

/// How `compare` runs, beyond its epochs.
#[derive(Debug, Clone, Copy, Default)]
pub struct CompareOptions {
    /// Run again even where the products are there from the same epochs and parameters.
    pub force: bool,
    /// Also write [`CHANGE_MAP`]: a diagnostic most users never open, and the
    /// largest of the comparison's products (the reference's whole map again).
    pub full_clouds: bool,
}

/// Epochs' corrected maps already in memory, by epoch id, as their products store
/// them ([`crate::io::las::stored_xyz`]): `run` hands `compare` the epochs it has
/// just processed instead of having it read them back.
pub type Held = std::collections::BTreeMap<String, Vec<[f64; 3]>>;

/// Reads a processed epoch's products under `out` (an error if it is not processed).
pub fn load(out: &Path, id: &str) -> Result<Loaded<'static>, PipelineError> {
    static NONE: Held = Held::new();
    load_held(out, id, &NONE)
}

/// [`load`], the map taken from `held` where it is there.
fn load_held<'a>(out: &Path, id: &str, held: &'a Held) -> Result<Loaded<'a>, PipelineError> {
    let dir = epoch_dir(out, id);
    let need = |name: &str| {
        let f = dir.join(name);
        if f.exists() { Ok(f) } else { Err(PipelineError::NotProcessed { epoch: id.into(), file: f }) }
    };
    let io_err = |source| PipelineError::Io { epoch: id.into(), source };
    let file = need(MAP_CORRECTED)?;
    let xyz = match held.get(id) {
        Some(xyz) => std::borrow::Cow::Borrowed(&xyz[..]),
        None => std::borrow::Cow::Owned(read_las_fields(&file, Fields::XYZ).map_err(io_err)?.cloud.xyz),
    };
    let path = tables::read_path(&need(TRAJECTORY_SMOOTHED)?).map_err(io_err)?;
    Ok(Loaded { xyz, path })
}

/// What a comparison's products are made from: both epochs' products (standing for
/// them, their records' keys) and the reference's parameters. `None` when an epoch
/// has no record (processed by an older version): then it always runs.
fn comparison_key(out: &Path, cat: &Catalogue, from: &str, to: &str) -> Option<reuse::Key> {
    let mut inputs = std::collections::BTreeMap::new();
    for (role, id) in [("from", from), ("to", to)] {
        let dir = epoch_dir(out, id);
        let r = reuse::read(&dir)?;
        // relative to OUT: the same products in another folder give the same record
        let record = format!("epochs/{id}/{}", reuse::RECORD);
        inputs.insert(role.to_string(), reuse::Input { path: record, blake3: r.key.key, bytes: 0 });
    }
    let params = serde_json::json!({ "params": cat.epoch(from)?.params, "crs": cat.site.crs_wkt });
    Some(reuse::Key::of(inputs, params))
}

/// Compares two processed epochs and writes the products, unless they are there
/// already from the same epochs' products and parameters (and not `force`). The
/// comparison's `report.html` and its reuse record are the orchestrator's
/// ([`super::compare_and_report`]).
pub fn compare_epochs(
    cat: &Catalogue,
    from_id: &str,
    to_id: &str,
    out: &Path,
    opts: &CompareOptions,
    progress: &dyn Fn(&str),
) -> Result<CompareOutput, PipelineError> {
    compare_held(cat, (from_id, to_id), out, opts, &Held::new(), progress)
}

/// [`compare_epochs`], with the maps of `held` taken from memory.
pub fn compare_held(
    cat: &Catalogue,
    (from_id, to_id): (&str, &str),
    out: &Path,
    opts: &CompareOptions,
    held: &Held,
    progress: &dyn Fn(&str),
) -> Result<CompareOutput, PipelineError> {
    let started = Instant::now();
    let from_epoch = cat.epoch(from_id).expect("the caller checked the ids");
    let to_epoch = cat.epoch(to_id).expect("the caller checked the ids");
    if let Some((a, b)) = cat.comparison_folder_clash(from_id, to_id) {
        return Err(PipelineError::Refused {
            catalogue: cat.path.clone(),
            detail: format!(
                "{from_id} -> {to_id} and {a} -> {b} would write one folder, comparisons/{}: an id holds '__', which joins the two ids; rename an epoch",
                crate::catalogue::comparison_folder(from_id, to_id)
            ),
        });
    }
    let dir = comparison_dir(out, from_id, to_id);
    let io_err = |source| PipelineError::Io { epoch: from_id.into(), source };
    let key = comparison_key(out, cat, from_id, to_id);
    if let Some(key) = &key
        && !opts.force
        && reuse::fresh(&dir, key)
        && (!opts.full_clouds || dir.join(CHANGE_MAP).exists())
    {
        let summary = read_json(&dir.join(SUMMARY_JSON)).map_err(io_err)?;
        return Ok(CompareOutput { dir, summary, seconds: started.elapsed().as_secs_f64(), reused: true, key: None });
    }
    progress(&format!("reading epochs {from_id} and {to_id}"));
    let a = load_held(out, from_id, held)?;
    let b = if from_id == to_id { None } else { Some(load_held(out, to_id, held)?) };
    let b_ref = b.as_ref().unwrap_or(&a);
    let from = EpochData { id: from_id, xyz: &a.xyz, path: &a.path, params: &from_epoch.params };
    let to = EpochData { id: to_id, xyz: &b_ref.xyz, path: &b_ref.path, params: &to_epoch.params };
    let c = change::compare(&from, &to, progress)
        .map_err(|source| PipelineError::Change { catalogue: cat.path.clone(), source })?;

    progress("writing the comparison's products and the report's figures");
    reuse::invalidate(&dir).map_err(io_err)?;
    let summary = Summary::of(&c);
    // the point clouds (LAZ, compressed in parallel chunks) beside the tables, rasters
    // and figures, which are mostly one core's work
    let las = LasWriteOptions { point_format: None, crs_wkt: Some(cat.site.crs_wkt.clone()) };
    let smoothed_path = epoch_dir(out, from_id).join(MAP_SMOOTHED);
    let ((clouds, change_map), rest) = super::beside(
        || {
            rayon::join(
                || {
                    write_las(&dir.join(M3C2_CORES), &core_cloud(&c), &las)?;
                    write_las(&dir.join(MAP_TO_ALIGNED), &PointCloud::from_xyz(c.to_aligned.clone()), &las)
                },
                || {
                    if !opts.full_clouds || !smoothed_path.exists() {
                        // one from an earlier run would not match the products beside it
                        return atomic::remove_if_present(&dir.join(CHANGE_MAP));
                    }
                    let smoothed = read_las(&smoothed_path)?.cloud;
                    write_las(&dir.join(CHANGE_MAP), &with_core_change(smoothed, &c), &las)
                },
            )
        },
        || -> crate::io::Result<()> {
            let mut tables: Vec<(&str, DataFrame)> =
                vec![("sections", section_table(&c)), ("deposits", deposit_table(&c)), ("profiles", profile_table(&c))];
            for (name, df) in tables.iter_mut() {
                write_parquet(&dir.join(format!("{name}.parquet")), df)?;
                write_csv(&dir.join(format!("{name}.csv")), df)?;
            }
            write_geotiff(&dir.join("dod.tif"), &c.dod.grid, &cat.site.crs_wkt)?;
            super::figures::write_diverging_raster(&dir.join("dod_cells.png"), &c.dod.grid, 1.0)?;
            if std::env::var_os("ASCDAMS_DEBUG").is_some() {
                for (name, g) in [("thickness_from", &c.thickness_from), ("thickness_to", &c.thickness_to)] {
                    super::figures::write_diverging_raster(&dir.join(format!("{name}.png")), g, 3.0)?;
                    write_geotiff(&dir.join(format!("{name}.tif")), g, &cat.site.crs_wkt)?;
                }
            }
            let entrainment = c.entrainment();
            write_geotiff(&dir.join("entrainment.tif"), &entrainment, &cat.site.crs_wkt)?;
            write_ascii_grid(&dir.join("entrainment.asc"), &entrainment, &cat.site.crs_wkt)?;
            let mut lod = Grid {
                data: c.dod.lod_m.iter().map(|v| if v.is_finite() { *v } else { c.dod.grid.nodata }).collect(),
                ..c.dod.grid.clone()
            };
            lod.nodata = c.dod.grid.nodata;
            write_geotiff(&dir.join("dod_lod.tif"), &lod, &cat.site.crs_wkt)?;
            report_figures(&dir, &c, [from_epoch, to_epoch], &b_ref.path)
        },
    );
    clouds.map_err(io_err)?;
    change_map.map_err(io_err)?;
    rest.map_err(io_err)?;
    let json = serde_json::to_string_pretty(&summary).expect("summary serialises");
    let f = dir.join(SUMMARY_JSON);
    atomic::write_bytes(&f, json).map_err(io_err)?;
    Ok(CompareOutput { dir, summary, seconds: started.elapsed().as_secs_f64(), reused: false, key })
}

/// The report's figures (see [`crate::report::figures`]).
fn report_figures(
    dir: &Path,
    c: &Change,
    epochs: [&crate::catalogue::Epoch; 2],
    to_path: &[[f64; 3]],
) -> crate::io::Result<()> {
    use crate::report::figures;
    // the reference's orthophoto, or the later epoch's (a georeferenced epoch may have none)
    let gray = match epochs.iter().find_map(|e| e.dom.as_ref()) {
        Some(p) => {
            let dom = read_dom(p)?;
            Some(dom.gray())
        }
        None => None,
    };
    let chain = crate::chainage::Chainage::new(&c.chainage_path);
    let loc = crate::chainage::Locator::new(&chain);
    let station = |p: [f64; 3]| loc.locate(p[0], p[1]).0;
    let to_aligned: Vec<[f64; 3]> = to_path.iter().map(|q| c.alignment.apply_located(*q, &station)).collect();
    let from_path = if c.chainage_epoch == c.from { &c.chainage_path[..] } else { &[] };
    figures::trajectories(
        &dir.join(FIG_TRAJECTORIES),
        gray.as_ref(),
        (&c.from, from_path),
        (&c.to, &to_aligned),
        &chain,
    )?;
    figures::long_profile(&dir.join(FIG_PROFILE), c)?;
    figures::dod_map(&dir.join(FIG_DOD), c, &c.chainage_path)?;
    figures::budget_along(&dir.join(FIG_ALONG), (&c.from, &c.to), &c.dod.along)?;
    figures::walls(&dir.join(FIG_WALLS), c, &c.chainage_path)?;
    // overlays of this run's stations only: an earlier run's would be taken for this one's
    let picked = report_sections(c);
    let names: Vec<String> = picked.iter().map(|&i| section_figure(c.sections[i].station_m)).collect();
    super::figures::remove_stale_plots(dir, "fig_section_", &names);
    for (&i, name) in picked.iter().zip(&names) {
        let ids = (c.from.as_str(), c.to.as_str());
        figures::section_overlay(&dir.join(name), ids, &c.from_sections[i], &c.to_sections[i], &c.sections[i])?;
    }
    Ok(())
}

/// `sections.csv`: one row a matched section.
fn section_table(c: &Change) -> DataFrame {
    let s = &c.sections;
    let col = |name: &str, f: &dyn Fn(&change::sections::SectionChange) -> f64| {
        Column::new(name.into(), s.iter().map(f).collect::<Vec<f64>>())
    };
    DataFrame::new(
        s.len(),
        vec![
            col("station_m", &|r| r.station_m),
            col("x", &|r| r.x),
            col("y", &|r| r.y),
            col("erosion_area_m2", &|r| r.erosion_area_m2),
            col("deposition_area_m2", &|r| r.deposition_area_m2),
            col("net_area_m2", &|r| r.net_area_m2),
            col("lod_m", &|r| r.lod_m),
            col("sigma_from_m", &|r| r.sigma_from_m),
            col("sigma_to_m", &|r| r.sigma_to_m),
            col("window_from_m", &|r| r.window_m[0]),
            col("window_to_m", &|r| r.window_m[1]),
        ],
    )
    .expect("columns of one length")
}

/// `deposits.csv`: one row a deposit, centroids split into columns (empty where absent).
fn deposit_table(c: &Change) -> DataFrame {
    let d = &c.deposits;
    let col = |name: &str, f: &dyn Fn(&change::deposits::Deposit) -> Option<f64>| {
        Column::new(name.into(), d.iter().map(f).collect::<Vec<Option<f64>>>())
    };
    DataFrame::new(
        d.len(),
        vec![
            col("station_m", &|r| Some(r.station_m)),
            col("volume_from_m3", &|r| Some(r.volume_from_m3)),
            col("volume_to_m3", &|r| Some(r.volume_to_m3)),
            col("volume_change_m3", &|r| Some(r.volume_change_m3)),
            col("from_x", &|r| r.centroid_from.map(|p| p[0])),
            col("from_y", &|r| r.centroid_from.map(|p| p[1])),
            col("from_z", &|r| r.centroid_from.map(|p| p[2])),
            col("to_x", &|r| r.centroid_to.map(|p| p[0])),
            col("to_y", &|r| r.centroid_to.map(|p| p[1])),
            col("to_z", &|r| r.centroid_to.map(|p| p[2])),
            col("migration_m", &|r| r.migration_m),
            col("migration_uncertainty_m", &|r| r.migration_uncertainty_m),
            col("area_from_m2", &|r| Some(r.area_from_m2)),
            col("area_to_m2", &|r| Some(r.area_to_m2)),
            col("baseline_uncertainty_from_m3", &|r| Some(r.baseline_uncertainty_from_m3)),
            col("baseline_uncertainty_to_m3", &|r| Some(r.baseline_uncertainty_to_m3)),
            Column::new("baseline_poor".into(), d.iter().map(|r| r.baseline_poor).collect::<Vec<bool>>()),
            Column::new("registration_unreliable".into(), d.iter().map(|r| r.unreliable).collect::<Vec<bool>>()),
        ],
    )
    .expect("columns of one length")
}

/// `profiles.csv`: both epochs' reconstructed profiles, `station_m, epoch, offset_m, z_m`.
fn profile_table(c: &Change) -> DataFrame {
    let (mut st, mut ep, mut off, mut z) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (id, secs) in [(&c.from, &c.from_sections), (&c.to, &c.to_sections)] {
        for s in secs.iter() {
            for p in &s.profile {
                st.push(s.station.station_m);
                ep.push(id.as_str());
                off.push(p[0]);
                z.push(p[1]);
            }
        }
    }
    DataFrame::new(
        st.len(),
        vec![
            Column::new("station_m".into(), st),
            Column::new("epoch".into(), ep),
            Column::new("offset_m".into(), off),
            Column::new("z_m".into(), z),
        ],
    )
    .expect("columns of one length")
}

/// The core points with their change as attributes.
fn core_cloud(c: &Change) -> PointCloud {
    let mut cloud = PointCloud::from_xyz(c.cores.iter().map(|k| k.xyz).collect());
    let mut put = |name: &str, f: &dyn Fn(&change::m3c2::CoreChange) -> f64| {
        cloud.scalars.insert(name.into(), c.cores.iter().map(f).collect());
    };
    put("m3c2_distance_m", &|k| k.distance_m);
    put("m3c2_lod_m", &|k| k.lod_m);
    put("m3c2_significant", &|k| if k.significant() { 1.0 } else { 0.0 });
    put("normal_x", &|k| k.normal[0]);
    put("normal_y", &|k| k.normal[1]);
    put("normal_z", &|k| k.normal[2]);
    put("n_from", &|k| k.n_from as f64);
    put("n_to", &|k| k.n_to as f64);
    cloud.scalars.insert("station_m".into(), c.core_stations_m.clone());
    cloud
}

/// The reference's smoothed map with its nearest core point's M3C2 distance (NaN
/// beyond a core spacing).
fn with_core_change(mut cloud: PointCloud, c: &Change) -> PointCloud {
    if c.cores.is_empty() {
        cloud.scalars.insert("m3c2_distance_m".into(), vec![f64::NAN; cloud.len()]);
        return cloud;
    }
    let (dist, sig) = change::m3c2::nearest_core(&cloud.xyz, &c.cores, 1.5 * c.core_spacing_m);
    cloud.scalars.insert("m3c2_distance_m".into(), dist);
    cloud.scalars.insert("m3c2_significant".into(), sig);
    cloud
}
