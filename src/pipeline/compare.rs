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

use super::{PipelineError, epoch_dir, reuse, tables};
use crate::catalogue::Catalogue;
use crate::change::{
    self, Change, EpochData, SectionVolumes, WallChange,
    align::Alignment,
    dod::{Budget, ReachBudget},
};
use crate::cloud::PointCloud;
use crate::correct::channel::Gray;
use crate::io::atomic;
use crate::io::las::{Fields, LasWriteOptions, read_las, read_las_fields, write_las};
use crate::io::raster::{Grid, read_dom, write_ascii_grid, write_geotiff};
use crate::io::table::{write_csv, write_parquet};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use polars::prelude::{Column, DataFrame};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::geom::nan_if_null;

/// `summary.json` (contract keys first). Where `registration.ok` is false, the
/// volumes are `null` and no deposit is listed: they would be misregistration.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct Summary {
    pub from: String,
    pub to: String,
    #[serde(deserialize_with = "nan_if_null")]
    pub erosion_m3: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub deposition_m3: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub net_m3: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub lod_m: f64,
    pub station_range_m: [f64; 2],
    pub deposits: Vec<change::deposits::Deposit>,
    /// How well the epochs were registered, reach by reach (contract section 3).
    pub registration: change::align::Registration,
    #[serde(deserialize_with = "nan_if_null")]
    pub erosion_uncertainty_m3: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub deposition_uncertainty_m3: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub net_uncertainty_m3: f64,
    /// The DoD's budget in full (the volumes above come from it; null when the
    /// epochs could not be registered).
    pub dod: Option<Budget>,
    /// The DoD's budget reach by reach along the chainage.
    pub budget_along_chainage: Vec<ReachBudget>,
    /// Volumes between the matched sections, as a cross-check.
    pub volumes_from_sections: Option<SectionVolumes>,
    pub alignment: Alignment,
    pub wall_change: WallChange,
    pub sections: usize,
    /// Deposits present in the later epoch and their volume: the loose material the
    /// next flow can entrain (`entrainment.tif` holds their thickness).
    pub loose_deposits_to: usize,
    #[serde(deserialize_with = "nan_if_null")]
    pub loose_volume_to_m3: f64,
    /// The stations the report shows in cross section: the largest changes and the
    /// named ones.
    pub report_stations: Vec<ReportStation>,
}

/// A station the report shows in cross section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct ReportStation {
    pub station_m: f64,
    pub erosion_area_m2: f64,
    pub deposition_area_m2: f64,
    pub named: bool,
}

/// Sections of the largest change shown in the report.
const REPORT_LARGEST: usize = 3;

/// Indices of the matched sections the report shows: the `REPORT_LARGEST` of the
/// largest erosion plus deposition area, then the named stations, in station order.
fn report_sections(c: &Change) -> Vec<usize> {
    let mut by_change: Vec<usize> = (0..c.sections.len()).collect();
    let area = |i: usize| c.sections[i].erosion_area_m2 + c.sections[i].deposition_area_m2;
    by_change.sort_by(|&a, &b| area(b).total_cmp(&area(a)).then(a.cmp(&b)));
    let mut pick: Vec<usize> = by_change.into_iter().filter(|&i| area(i) > 0.0).take(REPORT_LARGEST).collect();
    pick.extend((0..c.from_sections.len()).filter(|&i| c.from_sections[i].station.named));
    pick.sort_unstable();
    pick.dedup();
    pick
}

impl Summary {
    pub fn of(c: &Change) -> Summary {
        let b = c.dod.budget;
        let ok = c.registration.ok;
        let v = |x: f64| if ok { x } else { f64::NAN };
        let deposits = if ok { c.deposits.clone() } else { Vec::new() };
        Summary {
            from: c.from.clone(),
            to: c.to.clone(),
            erosion_m3: v(b.erosion_m3),
            deposition_m3: v(b.deposition_m3),
            net_m3: v(b.net_m3),
            lod_m: b.lod_m,
            station_range_m: c.station_range_m,
            registration: c.registration.clone(),
            erosion_uncertainty_m3: v(b.erosion_uncertainty_m3),
            deposition_uncertainty_m3: v(b.deposition_uncertainty_m3),
            net_uncertainty_m3: v(b.net_uncertainty_m3),
            dod: ok.then_some(b),
            budget_along_chainage: if ok { c.dod.along.clone() } else { Vec::new() },
            volumes_from_sections: ok.then_some(c.section_volumes),
            alignment: c.alignment.clone(),
            wall_change: c.wall,
            sections: c.sections.len(),
            loose_deposits_to: deposits.iter().filter(|d| d.centroid_to.is_some()).count(),
            loose_volume_to_m3: v(deposits.iter().filter(|d| d.centroid_to.is_some()).map(|d| d.volume_to_m3).sum()),
            deposits,
            report_stations: report_sections(c)
                .into_iter()
                .map(|i| {
                    let s = &c.sections[i];
                    ReportStation {
                        station_m: s.station_m,
                        erosion_area_m2: s.erosion_area_m2,
                        deposition_area_m2: s.deposition_area_m2,
                        named: c.from_sections[i].station.named,
                    }
                })
                .collect(),
        }
    }
}

/// What a comparison produced.
pub struct CompareOutput {
    pub dir: PathBuf,
    pub summary: Summary,
    pub seconds: f64,
    /// The products were there already, from the same epochs and parameters.
    pub reused: bool,
}

/// The folder of a comparison's products.
pub fn comparison_dir(out: &Path, from: &str, to: &str) -> PathBuf {
    out.join("comparisons").join(crate::catalogue::comparison_folder(from, to))
}

/// A processed epoch as `compare` reads it back: the corrected map's points and
/// the corrected, smoothed trajectory.
pub struct Loaded {
    pub xyz: Vec<[f64; 3]>,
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

/// The reference's smoothed map with the M3C2 distance of its nearest core point.
pub const CHANGE_MAP: &str = "map_change.laz";

/// Reads a processed epoch's products under `out` (an error if it is not processed).
pub fn load(out: &Path, id: &str) -> Result<Loaded, PipelineError> {
    let dir = epoch_dir(out, id);
    let need = |name: &str| {
        let f = dir.join(name);
        if f.exists() { Ok(f) } else { Err(PipelineError::NotProcessed { epoch: id.into(), file: f }) }
    };
    let io_err = |source| PipelineError::Io { epoch: id.into(), source };
    let map = read_las_fields(&need("map_corrected.laz")?, Fields::XYZ).map_err(io_err)?;
    let path = tables::read_path(&need("trajectory_smoothed.csv")?).map_err(io_err)?;
    Ok(Loaded { xyz: map.cloud.xyz, path })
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

/// Compares two processed epochs and writes the products and `report.html`, unless
/// they are there already from the same epochs' products and parameters (and not
/// `force`).
pub fn compare_epochs(
    cat: &Catalogue,
    from_id: &str,
    to_id: &str,
    out: &Path,
    opts: &CompareOptions,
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
        let summary = crate::report::read_json(&dir.join("summary.json")).map_err(io_err)?;
        return Ok(CompareOutput { dir, summary, seconds: started.elapsed().as_secs_f64(), reused: true });
    }
    progress(&format!("reading epochs {from_id} and {to_id}"));
    let a = load(out, from_id)?;
    let b = if from_id == to_id { None } else { Some(load(out, to_id)?) };
    let b_ref = b.as_ref().unwrap_or(&a);
    let from = EpochData { id: from_id, xyz: &a.xyz, path: &a.path, params: &from_epoch.params };
    let to = EpochData { id: to_id, xyz: &b_ref.xyz, path: &b_ref.path, params: &to_epoch.params };
    let c = change::compare(&from, &to, progress)
        .map_err(|source| PipelineError::Change { catalogue: cat.path.clone(), source })?;

    progress("writing the comparison's products");
    reuse::invalidate(&dir).map_err(io_err)?;
    let summary = Summary::of(&c);
    let mut tables: Vec<(&str, DataFrame)> =
        vec![("sections", section_table(&c)), ("deposits", deposit_table(&c)), ("profiles", profile_table(&c))];
    for (name, df) in tables.iter_mut() {
        write_parquet(&dir.join(format!("{name}.parquet")), df).map_err(io_err)?;
        write_csv(&dir.join(format!("{name}.csv")), df).map_err(io_err)?;
    }
    write_geotiff(&dir.join("dod.tif"), &c.dod.grid, &cat.site.crs_wkt).map_err(io_err)?;
    super::figures::write_diverging_raster(&dir.join("dod_cells.png"), &c.dod.grid, 1.0).map_err(io_err)?;
    if std::env::var_os("ASCDAMS_DEBUG").is_some() {
        for (name, g) in [("thickness_from", &c.thickness_from), ("thickness_to", &c.thickness_to)] {
            super::figures::write_diverging_raster(&dir.join(format!("{name}.png")), g, 3.0).map_err(io_err)?;
            write_geotiff(&dir.join(format!("{name}.tif")), g, &cat.site.crs_wkt).map_err(io_err)?;
        }
    }
    let entrainment = entrainment(&c);
    write_geotiff(&dir.join("entrainment.tif"), &entrainment, &cat.site.crs_wkt).map_err(io_err)?;
    write_ascii_grid(&dir.join("entrainment.asc"), &entrainment, &cat.site.crs_wkt).map_err(io_err)?;
    let mut lod = Grid {
        data: c.dod.lod_m.iter().map(|v| if v.is_finite() { *v } else { c.dod.grid.nodata }).collect(),
        ..c.dod.grid.clone()
    };
    lod.nodata = c.dod.grid.nodata;
    write_geotiff(&dir.join("dod_lod.tif"), &lod, &cat.site.crs_wkt).map_err(io_err)?;
    // the point clouds two at a time: LAZ compression runs on one core a file
    let las = LasWriteOptions { point_format: None, crs_wkt: Some(cat.site.crs_wkt.clone()) };
    let smoothed_path = epoch_dir(out, from_id).join("map_smoothed.laz");
    let (clouds, change_map) = rayon::join(
        || {
            write_las(&dir.join("m3c2.laz"), &core_cloud(&c), &las)?;
            write_las(&dir.join("map_to_aligned.laz"), &PointCloud::from_xyz(c.to_aligned.clone()), &las)
        },
        || {
            if !opts.full_clouds || !smoothed_path.exists() {
                // one from an earlier run would not match the products beside it
                return match std::fs::remove_file(dir.join(CHANGE_MAP)) {
                    Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                        Err(crate::io::IoError::os(&dir.join(CHANGE_MAP), e))
                    }
                    _ => Ok(()),
                };
            }
            let smoothed = read_las(&smoothed_path)?.cloud;
            write_las(&dir.join(CHANGE_MAP), &with_core_change(smoothed, &c), &las)
        },
    );
    clouds.map_err(io_err)?;
    change_map.map_err(io_err)?;

    progress("drawing the report's figures");
    report_figures(&dir, &c, [from_epoch, to_epoch], &a.path, &b_ref.path).map_err(io_err)?;
    let json = serde_json::to_string_pretty(&summary).expect("summary serialises");
    let f = dir.join("summary.json");
    atomic::write_bytes(&f, json).map_err(io_err)?;
    let pair = [(from_id.to_string(), to_id.to_string())];
    crate::report::write_report(cat, out, &dir.join("report.html"), &pair).map_err(io_err)?;
    if let Some(key) = &key {
        reuse::record(&dir, key).map_err(io_err)?;
    }
    Ok(CompareOutput { dir, summary, seconds: started.elapsed().as_secs_f64(), reused: false })
}

/// The report's figures (see [`crate::report::figures`]).
fn report_figures(
    dir: &Path,
    c: &Change,
    epochs: [&crate::catalogue::Epoch; 2],
    from_path: &[[f64; 3]],
    to_path: &[[f64; 3]],
) -> crate::io::Result<()> {
    use crate::report::{self, figures};
    // the reference's orthophoto, or the later epoch's (a georeferenced epoch may have none)
    let gray = match epochs.iter().find_map(|e| e.dom.as_ref()) {
        Some(p) => {
            let dom = read_dom(p)?;
            Some(Gray::from_bands(dom.info.width, dom.info.height, dom.info.geotransform, &dom.bands))
        }
        None => None,
    };
    let chain = crate::chainage::Chainage::new(from_path);
    let loc = crate::chainage::Locator::new(&chain);
    let station = |p: [f64; 3]| loc.locate(p[0], p[1]).0;
    let to_aligned: Vec<[f64; 3]> = to_path.iter().map(|q| c.alignment.apply_located(*q, &station)).collect();
    figures::trajectories(
        &dir.join(report::FIG_TRAJECTORIES),
        gray.as_ref(),
        (&c.from, from_path),
        (&c.to, &to_aligned),
    )?;
    figures::long_profile(&dir.join(report::FIG_PROFILE), c)?;
    figures::dod_map(&dir.join(report::FIG_DOD), c, from_path)?;
    figures::budget_along(&dir.join(report::FIG_ALONG), (&c.from, &c.to), &c.dod.along)?;
    figures::walls(&dir.join(report::FIG_WALLS), c, from_path)?;
    // overlays of this run's stations only: an earlier run's would be taken for this one's
    let picked = report_sections(c);
    let names: Vec<String> = picked.iter().map(|&i| report::section_figure(c.sections[i].station_m)).collect();
    super::figures::remove_stale_plots(dir, "fig_section_", &names);
    for (&i, name) in picked.iter().zip(&names) {
        let ids = (c.from.as_str(), c.to.as_str());
        figures::section_overlay(&dir.join(name), ids, &c.from_sections[i], &c.to_sections[i], &c.sections[i])?;
    }
    Ok(())
}

/// The later epoch's loose-deposit thickness on its DEM's grid, for r.avaflow's
/// maximum entrainment depth: each deposit body's thickness above the channel's
/// baseline, 0 elsewhere on the DEM, nodata off it.
fn entrainment(c: &Change) -> Grid {
    let dem = &c.to_dem.z;
    let mut g = Grid { data: vec![dem.nodata; dem.data.len()], ..dem.clone() };
    for (k, v) in dem.data.iter().enumerate() {
        if !dem.is_nodata(*v) {
            g.data[k] = 0.0;
        }
    }
    let t = &c.thickness_to;
    for b in &c.bodies_to {
        for &k in &b.cells {
            let v = t.data[k];
            if !t.is_nodata(v) && v > 0.0 {
                g.data[k] = v;
            }
        }
    }
    g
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
    use rayon::prelude::*;
    let n = cloud.len();
    if c.cores.is_empty() {
        cloud.scalars.insert("m3c2_distance_m".into(), vec![f64::NAN; n]);
        return cloud;
    }
    let o = c.cores[0].xyz;
    let rel: Vec<[f32; 3]> = c.cores.iter().map(|k| std::array::from_fn(|a| (k.xyz[a] - o[a]) as f32)).collect();
    let tree: ImmutableKdTree<f32, 3> = ImmutableKdTree::new_from_slice(&rel).expect("points");
    let reach = (1.5 * c.core_spacing_m) as f32;
    let (dist, sig): (Vec<f64>, Vec<f64>) = cloud
        .xyz
        .par_iter()
        .map(|p| {
            let q: [f32; 3] = std::array::from_fn(|a| (p[a] - o[a]) as f32);
            // a bounded search: most of a long map lies beyond the compared reach, where
            // an unbounded nearest-neighbour search visits much of the tree
            let hits = tree.query(&q).within::<SquaredEuclidean<f32>>(reach * reach).unsorted().execute();
            let Some(nn) = hits.iter().min_by(|a, b| a.distance.total_cmp(&b.distance).then(a.item.cmp(&b.item)))
            else {
                return (f64::NAN, 0.0);
            };
            let k = &c.cores[nn.item as usize];
            (k.distance_m, if k.significant() { 1.0 } else { 0.0 })
        })
        .unzip();
    cloud.scalars.insert("m3c2_distance_m".into(), dist);
    cloud.scalars.insert("m3c2_significant".into(), sig);
    cloud
}
