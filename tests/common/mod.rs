//! Small survey inputs made on the fly for integration tests.
#![allow(dead_code)]

use ascdams::PointCloud;
use ascdams::io::barometer::{Barometer, write_barometer};
use ascdams::io::las::{LasWriteOptions, write_las};
use ascdams::io::raster::{crs_wkt, write_geotiff_u8};
use ascdams::io::trajectory::{Trajectory, write_trajectory_csv};
use std::path::{Path, PathBuf};

/// The `ascdams` binary built for these tests.
pub fn bin() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_ascdams"))
}

/// The Python the tests run laspy, gullygen and py4dgeo with: `target/python`'s
/// (the virtual environment `scripts/setup test` makes when the system's Python
/// lacks them), else `python3`.
pub fn python() -> std::process::Command {
    let venv = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/python/bin/python3");
    std::process::Command::new(if venv.is_file() { venv.into_os_string() } else { "python3".into() })
}

/// Writes a tiny but complete epoch under `dir/<id>/` and a shared DOM under
/// `dir/dom/`, and returns the catalogue text referring to them.
pub fn write_epoch_files(dir: &Path, id: &str) {
    let d = dir.join(id);
    std::fs::create_dir_all(&d).unwrap();
    let n = 50;
    let traj = Trajectory {
        time: Some((0..n).map(|i| 1000.0 + i as f64).collect()),
        xyz: (0..n).map(|i| [i as f64, 0.1 * i as f64, 0.05 * i as f64]).collect(),
    };
    write_trajectory_csv(&d.join("trajectory.csv"), &traj).unwrap();
    let cloud =
        PointCloud::from_xyz((0..2000).map(|i| [i as f64 * 0.025, (i % 7) as f64 - 3.0, (i % 5) as f64]).collect());
    write_las(&d.join("map.laz"), &cloud, &LasWriteOptions::default()).unwrap();
    let baro = Barometer {
        time: (0..500).map(|i| 999.0 + i as f64 * 0.1).collect(),
        pressure_pa: (0..500).map(|i| 83_000.0 - i as f64 * 0.05).collect(),
        temperature_c: None,
    };
    write_barometer(&d.join("pressure.csv"), &baro).unwrap();
    let dom = dir.join("dom/dom.tif");
    if !dom.exists() {
        let (w, h) = (100, 80);
        let gt = [452_000.0, 1.0, 0.0, 3_430_080.0, 0.0, -1.0];
        let px: Vec<u8> = (0..w * h).map(|i| (i % 251) as u8).collect();
        write_geotiff_u8(&dom, (w, h, gt), &[px], &crs_wkt("EPSG:32648").unwrap()).unwrap();
    }
}

pub const CATALOGUE: &str = r#"[site]
name = "Test Gully"
crs  = "EPSG:32648"

[defaults]
dem_cell_m = 0.25

[[epoch]]
id         = "2023-02"
date       = "2023-02-10"
map        = "2023-02/map.laz"
trajectory = "2023-02/trajectory.csv"
barometer  = "2023-02/pressure.csv"
dom        = "dom/dom.tif"
start      = [452010.0, 3430040.0, 1650.0]
end        = [452060.0, 3430050.0]

[[epoch]]
id         = "2023-11"
date       = 2023-11-08
map        = "2023-11/map.laz"
trajectory = "2023-11/trajectory.csv"
dom        = "dom/dom.tif"
start      = [452010.0, 3430040.0, 1650.0]
end        = [452060.0, 3430050.0, 1700.0]
[epoch.params]
dem_cell_m = 0.1

[[comparison]]
from = "2023-02"
to   = "2023-11"
"#;

/// A folder with two tiny epochs and a valid catalogue; returns (tempdir, catalogue path).
pub fn survey() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    write_epoch_files(dir.path(), "2023-02");
    write_epoch_files(dir.path(), "2023-11");
    let cat = dir.path().join("catalogue.toml");
    std::fs::write(&cat, CATALOGUE).unwrap();
    (dir, cat)
}

/// GRASS (Debian `grass-core`, as r.avaflow runs in it) builds a location from
/// `raster`'s CRS, imports it with `r.in.gdal`, and `r.univar` and `g.region` agree
/// with the tool's statistics `stats` (a `DemStats` as JSON); the location is UTM 48N.
pub fn grass_agrees(raster: &Path, stats: &serde_json::Value) {
    let dir = tempfile::tempdir().unwrap();
    let loc = dir.path().join("site");
    let grass = |args: &[&std::ffi::OsStr]| {
        let o = std::process::Command::new("grass").args(args).output().unwrap_or_else(|e| {
            panic!("GRASS is needed for this test (apt-get install grass-core): {e}");
        });
        assert!(o.status.success(), "grass {args:?}: {}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    grass(&["-e".as_ref(), "-c".as_ref(), raster.as_os_str(), loc.as_os_str()]);
    let exec = |script: &str| {
        grass(&[loc.join("PERMANENT").as_os_str(), "--exec".as_ref(), "sh".as_ref(), "-c".as_ref(), script.as_ref()])
    };
    let univar =
        exec(&format!("r.in.gdal input={} output=r && g.region raster=r && r.univar -g map=r", raster.display()));
    let region = exec("g.region -g && g.proj -j");
    let key = |out: &str, key: &str| -> f64 {
        out.lines()
            .find_map(|l| l.strip_prefix(&format!("{key}=")))
            .unwrap_or_else(|| panic!("no {key}= in GRASS's output:\n{out}"))
            .parse()
            .unwrap()
    };
    let value = |k: &str| key(&univar, k);
    let f = |k: &str| stats[k].as_f64().unwrap_or_else(|| panic!("no {k} in {stats}"));
    eprintln!(
        "GRASS r.univar of {}: n {} min {} max {} mean {} stddev {}; tool: {} {} {} {} {}",
        raster.display(),
        value("n"),
        value("min"),
        value("max"),
        value("mean"),
        value("stddev"),
        f("data_cells"),
        f("min_m"),
        f("max_m"),
        f("mean_m"),
        f("stddev_m")
    );
    assert_eq!(value("n"), f("data_cells"));
    assert_eq!(value("null_cells"), f("nodata_cells"));
    for (g, t) in [("min", "min_m"), ("max", "max_m"), ("mean", "mean_m"), ("stddev", "stddev_m")] {
        assert!((value(g) - f(t)).abs() < 1e-4, "{g}: GRASS {} vs tool {}", value(g), f(t));
    }
    assert_eq!(key(&region, "nsres"), f("cell_m"));
    assert_eq!(key(&region, "ewres"), f("cell_m"));
    assert_eq!((key(&region, "w"), key(&region, "n")), (f("x0"), f("y0")));
    assert_eq!(key(&region, "cols"), f("width"));
    assert_eq!(key(&region, "rows"), f("height"));
    assert!(region.contains("+proj=utm") && region.contains("+zone=48"), "GRASS's location is not UTM 48N:\n{region}");
}

/// `catalogue` with control points added: for the k-th `[[epoch]]`, one
/// `[[epoch.control]]` per `(point [x, y, z], time)` of `controls[k]`, with
/// `accuracy_m`.
#[allow(dead_code)]
pub fn with_controls(catalogue: &str, controls: &[Vec<([f64; 3], f64)>], accuracy_m: f64) -> String {
    let mut out = String::new();
    for (k, block) in catalogue.split("[[epoch]]").enumerate() {
        if k == 0 {
            out.push_str(block);
            continue;
        }
        let (head, rest) = block.split_once("[[comparison]]").map_or((block, None), |(a, b)| (a, Some(b)));
        out.push_str(&format!("[[epoch]]{}\n", head.trim_end()));
        for (q, t) in &controls[k - 1] {
            out.push_str(&format!(
                "\n[[epoch.control]]\npoint = [{}, {}, {}]\ntime = {t}\naccuracy_m = {accuracy_m}\n",
                q[0], q[1], q[2]
            ));
        }
        out.push('\n');
        if let Some(r) = rest {
            out.push_str(&format!("[[comparison]]{r}"));
        }
    }
    out
}

/// The numbers of `html` marked with their source (`data-file`, `data-key`,
/// `data-decimals`) equal the JSON products they name, as shown; and every file it
/// refers to is there.
pub fn report_numbers_are_the_products(html: &std::path::Path) {
    let here = html.parent().unwrap();
    let text = std::fs::read_to_string(html).unwrap();
    let attr = |tag: &str, name: &str| -> String {
        let k = format!("{name}=\"");
        let i = tag.find(&k).unwrap_or_else(|| panic!("no {name} in {tag}")) + k.len();
        tag[i..i + tag[i..].find('"').unwrap()].to_string()
    };
    let mut files: std::collections::HashMap<String, serde_json::Value> = Default::default();
    let mut checked = std::collections::BTreeSet::new();
    let mut rest = text.as_str();
    while let Some(i) = rest.find("<span class=\"n\"") {
        let tag_end = i + rest[i..].find('>').unwrap();
        let tag = &rest[i..tag_end];
        let shown = &rest[tag_end + 1..tag_end + rest[tag_end..].find("</span>").unwrap()];
        let (file, key, decimals) = (attr(tag, "data-file"), attr(tag, "data-key"), attr(tag, "data-decimals"));
        let json = files
            .entry(file.clone())
            .or_insert_with(|| serde_json::from_str(&std::fs::read_to_string(here.join(&file)).unwrap()).unwrap());
        let mut v = &*json;
        for part in key.split('.') {
            v = match part.parse::<usize>() {
                Ok(n) => &v[n],
                Err(_) => &v[part],
            };
        }
        let value = v.as_f64().unwrap_or_else(|| panic!("{file} {key}: {v}"));
        let d: usize = decimals.parse().unwrap();
        assert_eq!(shown, format!("{value:.d$}"), "{}: {file} {key}", html.display());
        checked.insert(format!("{file} {key}"));
        rest = &rest[tag_end..];
    }
    let summary = checked.iter().filter(|k| k.contains("summary.json")).count();
    eprintln!(
        "{}: {} numbers checked against the products, {summary} from summary.json",
        html.display(),
        checked.len()
    );
    for key in ["erosion_m3", "deposition_m3", "net_m3", "lod_m", "deposits.0.volume_from_m3", "deposits.1.migration_m"]
    {
        assert!(checked.iter().any(|k| k.ends_with(&format!("summary.json {key}"))), "{key} is not in the report");
    }
    // each body set apart as no deposit found is in the deposit table, marked
    for (file, json) in &files {
        let apart = json["uncertain_bodies"].as_array().map_or(0, |a| a.len());
        for i in 0..apart {
            let key = format!("{file} uncertain_bodies.{i}.volume_change_m3");
            assert!(checked.contains(&key), "{key} is not in the report");
        }
        if apart > 0 {
            eprintln!("{file}: {apart} bodies set apart, each in the deposit table");
            assert!(text.contains("not counted as deposits") && text.contains("not counted: may be"), "{file}");
        }
    }
    for quote in ["src=\"", "href=\""] {
        for (i, _) in text.match_indices(quote) {
            let start = i + quote.len();
            let f = &text[start..start + text[start..].find('"').unwrap()];
            assert!(here.join(f).is_file(), "{}: {f} is missing", html.display());
        }
    }
}
