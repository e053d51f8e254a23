//! Georeferenced epochs (contract section 1, `georeferenced = true`): no DBADC, the
//! map and trajectory taken as they are. A SLAM epoch against a georeferenced one
//! (with and without a trajectory, on either side), and two georeferenced epochs,
//! run end to end; since the georeferenced epochs are the SLAM epochs' own
//! corrected products, their comparisons must give the SLAM pair's figures.

mod common;

use ascdams::synth::{SynthOptions, generate};
use common::bin;
use serde_json::Value;
use std::path::Path;

fn run(cat: &Path, out: &Path) {
    let o = bin().args(["run", "--quiet"]).arg(cat).arg("--out").arg(out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn summary(out: &Path, from: &str, to: &str) -> Value {
    let p = out.join(format!("comparisons/{from}__{to}/summary.json"));
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// A georeferenced epoch's catalogue entry from a processed epoch's products.
fn entry(id: &str, processed: &Path) -> String {
    format!(
        "\n[[epoch]]\nid = \"{id}\"\ndate = \"2023-11-08\"\nmap = \"{}\"\ntrajectory = \"{}\"\ngeoreferenced = true\n",
        processed.join("map_corrected.laz").display(),
        processed.join("trajectory.csv").display()
    )
}

/// The same without its trajectory: a map alone, as a UAV or TLS survey comes.
fn map_only(id: &str, processed: &Path) -> String {
    format!(
        "\n[[epoch]]\nid = \"{id}\"\ndate = \"2023-11-08\"\nmap = \"{}\"\ngeoreferenced = true\n",
        processed.join("map_corrected.laz").display()
    )
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn a_slam_epoch_against_a_georeferenced_one_and_two_georeferenced_epochs() {
    let dir = tempfile::tempdir().unwrap();
    let g = generate(&dir.path().join("in"), &SynthOptions::default().with_points(80_000), &|_| {}).unwrap();
    let slam = dir.path().join("slam");
    run(&g.catalogue, &slam);
    let reference = summary(&slam, "2023-02", "2023-11");

    // keep the products as the georeferenced epochs' inputs, outside any product folder
    let kept = dir.path().join("kept");
    for id in ["2023-02", "2023-11"] {
        let to = kept.join(id);
        std::fs::create_dir_all(&to).unwrap();
        for f in ["map_corrected.laz", "trajectory.csv"] {
            std::fs::copy(slam.join("epochs").join(id).join(f), to.join(f)).unwrap();
        }
    }
    let text = std::fs::read_to_string(&g.catalogue).unwrap();
    let head = &text[..text.find("[[comparison]]").unwrap()];
    // the maps alone on either side: the chainage runs along the SLAM epoch's path
    let mixed = format!(
        "{head}{}{}{}\n[[comparison]]\nfrom = \"2023-02\"\nto = \"uls\"\n\n[[comparison]]\nfrom = \"2023-02\"\nto = \"nov-map\"\n\n[[comparison]]\nfrom = \"feb-map\"\nto = \"2023-11\"\n",
        entry("uls", &kept.join("2023-11")),
        map_only("feb-map", &kept.join("2023-02")),
        map_only("nov-map", &kept.join("2023-11"))
    );
    let cat = dir.path().join("in/mixed.toml");
    std::fs::write(&cat, mixed).unwrap();
    let out = dir.path().join("mixed");
    let o = bin().arg("check").arg(&cat).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    run(&cat, &out);
    let corr: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("epochs/uls/correction.json")).unwrap()).unwrap();
    assert_eq!(corr["georeferenced"], Value::Bool(true));
    assert_eq!(corr["f_h"].as_f64(), Some(1.0));
    // the map is taken as it is
    let given = ascdams::io::read_map(&kept.join("2023-11/map_corrected.laz")).unwrap();
    let written = ascdams::io::read_map(&out.join("epochs/uls/map_corrected.laz")).unwrap();
    assert_eq!(given.len(), written.len());
    let moved =
        given.xyz.iter().zip(&written.xyz).map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f64::max));
    assert!(moved.fold(0.0, f64::max) < 1e-3, "a georeferenced map's points moved");
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("Georeferenced: the map and the trajectory"), "the report says so");

    // an epoch without a trajectory: no chainage of its own, no sections, and the
    // products that stand for a trajectory say so (null, or a header alone)
    let nov = out.join("epochs/nov-map");
    let corr = json(&nov.join("correction.json"));
    assert_eq!(corr["georeferenced"], Value::Bool(true));
    assert!(corr["trajectory_start"].is_null() && corr["trajectory_end"].is_null(), "{corr}");
    let summary_nov = json(&nov.join("epoch.json"));
    assert!(summary_nov["path_length_m"].is_null(), "{summary_nov}");
    assert_eq!(summary_nov["sections"].as_u64(), Some(0));
    assert_eq!(std::fs::read_to_string(nov.join("trajectory.csv")).unwrap().trim(), "time,x,y,z");
    assert!(!nov.join("correction.png").exists(), "no correction to draw");
    let written = ascdams::io::read_map(&nov.join("map_corrected.laz")).unwrap();
    assert_eq!(given.len(), written.len(), "the map is taken as it is");
    for (pair, along) in [(("2023-02", "nov-map"), "2023-02"), (("feb-map", "2023-11"), "2023-11")] {
        let s = summary(&out, pair.0, pair.1);
        assert_eq!(s["chainage_epoch"].as_str(), Some(along), "{pair:?}");
    }
    let html = std::fs::read_to_string(out.join("comparisons/feb-map__2023-11/report.html")).unwrap();
    assert!(html.contains("runs along 2023-11&#39;s corrected") || html.contains("runs along 2023-11's corrected"));
    assert!(html.contains("It came without a trajectory"), "the report says the map has none");

    // both georeferenced
    let both = format!(
        "[site]\nname = \"Georeferenced pair\"\ncrs = \"EPSG:32648\"\n{}{}\n[[comparison]]\nfrom = \"tls\"\nto = \"uls\"\n",
        entry("tls", &kept.join("2023-02")),
        entry("uls", &kept.join("2023-11"))
    );
    let cat2 = dir.path().join("in/both.toml");
    std::fs::write(&cat2, both).unwrap();
    let out2 = dir.path().join("both");
    run(&cat2, &out2);

    for (name, s) in [
        ("SLAM against georeferenced", summary(&out, "2023-02", "uls")),
        ("both georeferenced", summary(&out2, "tls", "uls")),
        ("SLAM against a map without trajectory", summary(&out, "2023-02", "nov-map")),
        ("a map without trajectory against SLAM", summary(&out, "feb-map", "2023-11")),
    ] {
        eprintln!(
            "{name}: erosion {} deposition {} net {} (the SLAM pair: {} {} {}); registration ok {}",
            s["erosion_m3"],
            s["deposition_m3"],
            s["net_m3"],
            reference["erosion_m3"],
            reference["deposition_m3"],
            reference["net_m3"],
            s["registration"]["ok"]
        );
        assert_eq!(s["registration"]["ok"], Value::Bool(true), "{name}");
        // within 5 %: at 80 k points a map alone against SLAM came within 3.1 % and
        // 2.6 % of the SLAM pair (224 / 112 m³), the others within 1 %
        for k in ["erosion_m3", "deposition_m3"] {
            let (a, b) = (s[k].as_f64().unwrap(), reference[k].as_f64().unwrap());
            assert!((a - b).abs() <= 0.05 * b.max(10.0), "{name} {k}: {a} vs {b}");
        }
    }
}

/// Two epochs without a trajectory have no chainage to compare along: `check`
/// refuses the pair, naming the catalogue and the comparison, before any work.
#[test]
fn two_maps_without_trajectories_are_refused_at_check() {
    let dir = tempfile::tempdir().unwrap();
    let g = generate(&dir.path().join("in"), &SynthOptions::default().with_points(20_000), &|_| {}).unwrap();
    let feb = g.catalogue.parent().unwrap().join("2023-02");
    let map = std::fs::read_dir(&feb)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "laz" || x == "las" || x == "pcd"))
        .expect("a synth map");
    let cat = dir.path().join("in/maps.toml");
    let epoch = |id: &str| {
        format!(
            "\n[[epoch]]\nid = \"{id}\"\ndate = \"2023-11-08\"\nmap = \"{}\"\ngeoreferenced = true\n",
            map.display()
        )
    };
    let text = format!(
        "[site]\nname = \"Maps\"\ncrs = \"EPSG:32648\"\n{}{}\n[[comparison]]\nfrom = \"a\"\nto = \"b\"\n",
        epoch("a"),
        epoch("b")
    );
    std::fs::write(&cat, text).unwrap();
    let o = bin().arg("check").arg(&cat).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("maps.toml") && err.contains("comparison[0]") && err.contains("neither epoch has a `trajectory`"),
        "{err}"
    );
    // each epoch alone is fine, and processes; `compare` of the two refuses, with
    // nothing written
    std::fs::write(&cat, format!("[site]\nname = \"Maps\"\ncrs = \"EPSG:32648\"\n{}{}", epoch("a"), epoch("b")))
        .unwrap();
    let o = bin().arg("check").arg(&cat).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.path().join("out");
    let o = bin().args(["process", "--quiet"]).arg(&cat).arg("--out").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = bin()
        .args(["compare", "--quiet"])
        .arg(&cat)
        .args(["--from", "a", "--to", "b", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("maps.toml") && err.contains("have no trajectory"), "{err}");
    assert!(!out.join("comparisons/a__b/summary.json").exists(), "a refused comparison writes nothing");
}
