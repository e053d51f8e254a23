//! `ascdams dod` on two small GeoTIFFs with known change: the budget against a
//! computation by hand, the raw difference against GDAL's (`gdal_calc.py`), a grid
//! that is not aligned, and bad input refused with nothing written.

mod common;

use ascdams::io::raster::{crs_wkt, read_grid, write_geotiff};
use ascdams::raster::Grid;
use common::bin;
use serde_json::Value;
use std::path::Path;

const NODATA: f32 = -9999.0;

/// 60 × 40 cells of 0.5 m: a tilted plane with a pseudo-random roughness of
/// ±0.04 m, and (in the newer) a pit 0.6 m deep, a fan 0.25 m high and a hole.
fn dems() -> (Grid, Grid) {
    let (w, h, cell) = (60, 40, 0.5);
    let mut old = Grid::new(w, h, 452_000.0, 3_430_020.0, cell, NODATA);
    let mut new = old.clone();
    for r in 0..h {
        for c in 0..w {
            let k = r * w + c;
            let (x, y) = old.centre(c, r);
            let rough = |s: usize| ((s * 7919) % 17) as f64 / 16.0 * 0.08 - 0.04;
            let base = 1600.0 + 0.05 * (x - 452_000.0) + 0.02 * (y - 3_430_000.0);
            old.data[k] = (base + rough(k)) as f32;
            let mut z = base + rough(k * 3 + 1);
            if (10..20).contains(&c) && (10..18).contains(&r) {
                z -= 0.6;
            }
            if (35..50).contains(&c) && (5..25).contains(&r) {
                z += 0.25;
            }
            new.data[k] = z as f32;
        }
    }
    for k in [0, 5, 333, 1200] {
        new.data[k] = NODATA;
    }
    old.data[77] = NODATA;
    (old, new)
}

/// The GCD budget of `new − old` by hand: (erosion, deposition, error volume of
/// erosion, of deposition, cells below) for a per-cell threshold and error.
fn by_hand(old: &Grid, new: &Grid, t: f64, delta: f64) -> (f64, f64, f64, f64, usize) {
    let a = old.cell_m * old.cell_m;
    let (mut e, mut d, mut ee, mut de, mut below) = (0.0, 0.0, 0.0, 0.0, 0);
    for (o, n) in old.data.iter().zip(&new.data) {
        if *o == NODATA || *n == NODATA {
            continue;
        }
        let dz = *n as f64 - *o as f64;
        if dz.abs() <= t {
            below += 1;
        } else if dz < 0.0 {
            e += -dz * a;
            ee += delta * a;
        } else {
            d += dz * a;
            de += delta * a;
        }
    }
    (e, d, ee, de, below)
}

fn write(dir: &Path, name: &str, g: &Grid, crs: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    write_geotiff(&p, g, &crs_wkt(crs).unwrap()).unwrap();
    p
}

fn budget(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("budget.json")).unwrap()).unwrap()
}

fn close(got: &Value, key: &str, want: f64) {
    let g = got[key].as_f64().unwrap_or_else(|| panic!("no {key}"));
    assert!((g - want).abs() <= 1e-3 * want.abs().max(1e-6), "{key}: {g} vs {want} by hand");
}

#[test]
fn a_known_change_is_budgeted_as_by_hand_and_its_difference_is_gdals() {
    let dir = tempfile::tempdir().unwrap();
    let (old, new) = dems();
    let (a, b) = (write(dir.path(), "old.tif", &old, "EPSG:32648"), write(dir.path(), "new.tif", &new, "EPSG:32648"));

    // a minimum level of detection
    let out = dir.path().join("lod");
    let o = bin().args(["dod", "--quiet"]).arg(&a).arg(&b).arg("--out").arg(&out).args(["--lod", "0.1"]).output();
    let o = o.unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    eprintln!("{}", String::from_utf8_lossy(&o.stdout).trim());
    let s = budget(&out);
    let (e, d, ee, de, below) = by_hand(&old, &new, 0.1, 0.1);
    eprintln!("by hand: erosion {e:.3}, deposition {d:.3} m³; tool: {} {}", s["erosion_m3"], s["deposition_m3"]);
    // the pit: 10 × 8 cells of 0.25 m² at 0.6 m, within the roughness
    assert!((e - 80.0 * 0.25 * 0.6).abs() < 0.05 * e, "the test's own pit: {e}");
    close(&s, "erosion_m3", e);
    close(&s, "deposition_m3", d);
    close(&s, "net_m3", d - e);
    close(&s, "erosion_uncertainty_m3", ee);
    close(&s, "deposition_uncertainty_m3", de);
    close(&s, "net_uncertainty_m3", ee.hypot(de));
    assert_eq!(s["cells_below_lod"].as_u64().unwrap() as usize, below);
    assert_eq!(s["resampled"], Value::Bool(false));
    for f in ["dod.tif", "lod.tif", "budget.json", "dod.png"] {
        assert!(out.join(f).is_file(), "{f}");
    }

    // propagated σ and a probabilistic threshold at 95 %
    let s_dod = 0.05f64.hypot(0.08);
    for (conf, t) in [(None, s_dod), (Some("0.95"), 1.959964 * s_dod)] {
        let out = dir.path().join(format!("sigma{}", conf.unwrap_or("")));
        let mut cmd = bin();
        cmd.args(["dod", "--quiet"]).arg(&a).arg(&b).arg("--out").arg(&out);
        cmd.args(["--sigma-old", "0.05", "--sigma-new", "0.08"]);
        if let Some(c) = conf {
            cmd.args(["--confidence", c]);
        }
        let o = cmd.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s = budget(&out);
        let (e, d, ee, de, _) = by_hand(&old, &new, t, s_dod);
        close(&s, "erosion_m3", e);
        close(&s, "deposition_m3", d);
        close(&s, "erosion_uncertainty_m3", 1.96 * ee);
        close(&s, "deposition_uncertainty_m3", 1.96 * de);
        close(&s, "lod_m", t);
    }

    // the raw difference is GDAL's
    let raw = dir.path().join("gdal.tif");
    let calc = std::process::Command::new("gdal_calc.py")
        .arg("-A")
        .arg(&a)
        .arg("-B")
        .arg(&b)
        .arg("--calc=B-A")
        .arg(format!("--NoDataValue={NODATA}"))
        .arg(format!("--outfile={}", raw.display()))
        .arg("--quiet")
        .output()
        .unwrap_or_else(|e| panic!("gdal_calc.py is needed (apt-get install gdal-bin): {e}"));
    assert!(calc.status.success(), "{}", String::from_utf8_lossy(&calc.stderr));
    let (theirs, _) = read_grid(&raw).unwrap();
    let (mine, _) = read_grid(&out.join("dod.tif")).unwrap();
    let mut worst = 0f64;
    let mut compared = 0;
    for (m, t) in mine.data.iter().zip(&theirs.data) {
        assert_eq!(mine.is_nodata(*m), theirs.is_nodata(*t), "the same cells have no difference");
        if !mine.is_nodata(*m) {
            worst = worst.max((*m as f64 - *t as f64).abs());
            compared += 1;
        }
    }
    eprintln!("raw difference against gdal_calc.py: {compared} cells, largest gap {worst:e} m");
    assert!(compared > 2000 && worst < 1e-4, "{worst}");
}

#[test]
fn a_grid_that_is_not_aligned_is_resampled_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let (old, new) = dems();
    // the newer DEM on a grid shifted by a quarter cell, one cell finer
    let mut shifted = Grid::new(130, 90, 451_999.125, 3_430_020.375, 0.25, NODATA);
    let fine = ascdams::change::gcd::resample_onto(&new, &shifted);
    shifted.data = fine.data;
    let a = write(dir.path(), "old.tif", &old, "EPSG:32648");
    let b = write(dir.path(), "new.tif", &shifted, "EPSG:32648");
    let out = dir.path().join("out");
    let o = bin().args(["dod", "--quiet"]).arg(&a).arg(&b).arg("--out").arg(&out).args(["--lod", "0.1"]).output();
    let o = o.unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("resampled"), "{said}");
    let s = budget(&out);
    assert_eq!(s["resampled"], Value::Bool(true));
    let (e, d, ..) = by_hand(&old, &new, 0.1, 0.1);
    // twice bilinear on a pit's edges: within 10 %
    for (k, want) in [("erosion_m3", e), ("deposition_m3", d)] {
        let got = s[k].as_f64().unwrap();
        assert!((got - want).abs() < 0.1 * want, "{k}: {got} vs {want}");
    }
}

#[test]
fn dems_that_cannot_be_differenced_are_refused_with_nothing_written() {
    let dir = tempfile::tempdir().unwrap();
    let (old, new) = dems();
    let a = write(dir.path(), "old.tif", &old, "EPSG:32648");
    let other = write(dir.path(), "other_crs.tif", &new, "EPSG:32647");
    let junk = dir.path().join("junk.tif");
    std::fs::write(&junk, b"not a raster").unwrap();
    let far = {
        let mut g = new.clone();
        g.x0 += 10_000.0;
        write(dir.path(), "far.tif", &g, "EPSG:32648")
    };
    for (b, extra, words) in [
        (&other, vec![], vec!["old.tif", "other_crs.tif", "different CRSs"]),
        (&junk, vec![], vec!["junk.tif", "cannot read"]),
        (&far, vec![], vec!["far.tif", "do not overlap"]),
        (&a, vec!["--lod", "0.1", "--sigma-old", "0.05", "--sigma-new", "0.05"], vec!["not both"]),
        (&a, vec!["--sigma-old", "0.05"], vec!["go together"]),
    ] {
        let out = dir.path().join("out");
        let o = bin().args(["dod", "--quiet"]).arg(&a).arg(b).arg("--out").arg(&out).args(&extra).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{b:?} {extra:?} must fail");
        for w in words {
            assert!(err.contains(w), "'{w}' not in {err}");
        }
        let left: Vec<_> = std::fs::read_dir(&out).map(|d| d.flatten().map(|e| e.path()).collect()).unwrap_or_default();
        assert!(left.is_empty(), "written: {left:?}");
    }
}
