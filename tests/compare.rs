//! `compare` against the synthetic truth: common chainage, the volume budget,
//! deposits and their migration, the wall retreat under the overhang (M3C2), and
//! an epoch compared with itself.

mod common;

use ascdams::synth::gully::Epoch;
use ascdams::synth::{SynthOptions, generate};
use common::bin;
use serde_json::Value;

fn run(args: &[&std::ffi::OsStr]) {
    let o = bin().args(args).output().unwrap();
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
}

/// `process` every epoch of `cat` into `out`.
fn process(cat: &std::path::Path, out: &std::path::Path) {
    run(&["process".as_ref(), "--quiet".as_ref(), cat.as_os_str(), "--out".as_ref(), out.as_os_str()]);
}

/// `compare --from --to` into `out`, and the comparison's `summary.json`.
fn compare(cat: &std::path::Path, out: &std::path::Path, from: &str, to: &str) -> Value {
    run(&[
        "compare".as_ref(),
        "--quiet".as_ref(),
        cat.as_os_str(),
        "--from".as_ref(),
        from.as_ref(),
        "--to".as_ref(),
        to.as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    let summary = out.join(format!("comparisons/{from}__{to}/summary.json"));
    serde_json::from_str(&std::fs::read_to_string(summary).unwrap()).unwrap()
}

#[test]
fn compare_against_truth() {
    let dir = tempfile::tempdir().unwrap();
    let g = generate(&dir.path().join("in"), &SynthOptions::default(), &|_| {}).unwrap();
    let out = dir.path().join("out");
    process(&g.catalogue, &out);
    let s = compare(&g.catalogue, &out, "2023-02", "2023-11");
    let cmp = out.join("comparisons/2023-02__2023-11");
    let t = &g.truth.comparisons["2023-02__2023-11"];
    let f = |k: &str| s[k].as_f64().unwrap_or_else(|| panic!("summary.json has no number {k}"));

    // the common chainage
    let range = [s["station_range_m"][0].as_f64().unwrap(), s["station_range_m"][1].as_f64().unwrap()];
    eprintln!("station range {range:?} vs true {:?}", t.station_range_m);
    assert!((range[0] - t.station_range_m[0]).abs() < 5.0 && (range[1] - t.station_range_m[1]).abs() < 5.0);

    // the volume budget from the DoD
    eprintln!(
        "erosion {:.1} ± {:.1} m³ (true {:.1}), deposition {:.1} ± {:.1} m³ (true {:.1}), net {:+.1} ± {:.1} m³ (true {:+.1}); sections: {}",
        f("erosion_m3"),
        f("erosion_uncertainty_m3"),
        t.erosion_m3,
        f("deposition_m3"),
        f("deposition_uncertainty_m3"),
        t.deposition_m3,
        f("net_m3"),
        f("net_uncertainty_m3"),
        t.net_m3,
        s["volumes_from_sections"]
    );
    assert!(f("erosion_m3") > 0.0 && f("deposition_m3") > 0.0);
    assert!((f("net_m3") - (f("deposition_m3") - f("erosion_m3"))).abs() < 1e-6);
    for (k, truth) in [("erosion_m3", t.erosion_m3), ("deposition_m3", t.deposition_m3)] {
        assert!((f(k) - truth).abs() < 0.15 * truth, "{k}: {} vs {truth}", f(k));
        let u = f(&k.replace("_m3", "_uncertainty_m3"));
        assert!((f(k) - truth).abs() <= u, "{k}: {} ± {u} vs {truth}", f(k));
    }
    assert!((f("net_m3") - t.net_m3).abs() < (0.1 * t.net_m3.abs()).max(30.0), "net {} vs {}", f("net_m3"), t.net_m3);

    // deposits: every true one over 100 m³ is found near its centroid, in the epochs it exists in
    let found = s["deposits"].as_array().unwrap();
    let centroid = |v: &Value| v.as_array().map(|a| [a[0].as_f64().unwrap(), a[1].as_f64().unwrap()]);
    for d in t.deposits.iter().filter(|d| d.volume_from_m3.max(d.volume_to_m3) > 100.0) {
        let near = |mine: Option<[f64; 2]>, truth: Option<[f64; 3]>| match (mine, truth) {
            (Some(a), Some(b)) => (a[0] - b[0]).hypot(a[1] - b[1]) < 10.0,
            _ => false,
        };
        let hit = found
            .iter()
            .find(|r| {
                near(centroid(&r["centroid_from"]), d.centroid_from) || near(centroid(&r["centroid_to"]), d.centroid_to)
            })
            .unwrap_or_else(|| panic!("deposit {} not found", d.name));
        let (vf, vt) = (hit["volume_from_m3"].as_f64().unwrap(), hit["volume_to_m3"].as_f64().unwrap());
        eprintln!(
            "deposit {:10} at {:6.1} m: volume {vf:6.1} -> {vt:6.1} m³ (true {:6.1} -> {:6.1}), migration {} (true {:?})",
            d.name,
            hit["station_m"].as_f64().unwrap(),
            d.volume_from_m3,
            d.volume_to_m3,
            hit["migration_m"],
            d.migration_m
        );
        assert_eq!(hit["centroid_from"].is_null(), d.centroid_from.is_none(), "{}: presence in from", d.name);
        assert_eq!(hit["centroid_to"].is_null(), d.centroid_to.is_none(), "{}: presence in to", d.name);
        for (mine, truth) in [(vf, d.volume_from_m3), (vt, d.volume_to_m3)] {
            assert!((mine - truth).abs() <= 0.15 * truth.max(1.0), "{}: {mine} vs {truth}", d.name);
        }
        // today's accuracy (issue 6 aims at 1 m)
        if let (Some(m), Some(tm)) = (hit["migration_m"].as_f64(), d.migration_m) {
            assert!((m - tm).abs() < 2.0, "{}: migration {m} vs {tm}", d.name);
        }
    }

    // the bank cut back under the overhang: M3C2 on the notch's back wall
    let cores = ascdams::io::las::read_las(&cmp.join("m3c2.laz")).unwrap().cloud;
    let gully = &g.gully;
    let u = gully.undercuts.iter().find(|u| u.side > 0.0).unwrap();
    let dist = &cores.scalars["m3c2_distance_m"];
    let mut back: Vec<f64> = Vec::new();
    for (i, p) in cores.xyz.iter().enumerate() {
        let (st, n) = gully.locate(p[0], p[1]);
        if n.signum() != u.side || st < u.s0 + 8.0 || st > u.s1 - 8.0 || !dist[i].is_finite() {
            continue;
        }
        let (depth, height) = gully.notch_at(st, u.side, Epoch::From);
        let wall = gully.half_width_at(st, u.side) + depth;
        let h = p[2] - gully.bed_z(st);
        if (n.abs() - wall).abs() < 0.4 && h > 0.6 && h < height - 0.6 {
            back.push(dist[i]);
        }
    }
    back.sort_by(f64::total_cmp);
    assert!(back.len() >= 20, "{} core points on the notch's back wall", back.len());
    let median = back[back.len() / 2];
    eprintln!("M3C2 on {} back-wall core points: median {median:.3} m (true −{:.2} m)", back.len(), t.bank_retreat_m);
    assert!((median + t.bank_retreat_m).abs() < 0.1, "retreat {median} vs {}", t.bank_retreat_m);

    // contract columns and products
    let sections = std::fs::read_to_string(cmp.join("sections.csv")).unwrap();
    assert!(sections.starts_with("station_m,x,y,erosion_area_m2,deposition_area_m2,net_area_m2"));
    for f in ["dod.tif", "deposits.csv", "sections.parquet", "profiles.parquet", "map_change.laz", "map_to_aligned.laz"]
    {
        assert!(cmp.join(f).exists(), "{f}");
    }

    // an epoch compared with itself: nothing changed
    let s = compare(&g.catalogue, &out, "2023-02", "2023-02");
    assert_eq!(s["erosion_m3"].as_f64(), Some(0.0));
    assert_eq!(s["deposition_m3"].as_f64(), Some(0.0));
    assert!(s["net_m3"].as_f64().unwrap().abs() <= s["net_uncertainty_m3"].as_f64().unwrap());
    for d in s["deposits"].as_array().unwrap() {
        assert_eq!(d["volume_from_m3"], d["volume_to_m3"], "{d}");
        assert_eq!(d["migration_m"].as_f64(), Some(0.0), "{d}");
    }
}

#[test]
fn a_repeat_survey_of_an_unchanged_gully_shows_no_change() {
    // both epochs walk the February gully, with their own drift, walk and noise
    let dir = tempfile::tempdir().unwrap();
    let opts = SynthOptions { no_change: true, ..SynthOptions::default() };
    let g = generate(&dir.path().join("in"), &opts, &|_| {}).unwrap();
    let out = dir.path().join("out");
    process(&g.catalogue, &out);
    let s = compare(&g.catalogue, &out, "2023-02", "2023-11");
    let f = |k: &str| s[k].as_f64().unwrap();
    eprintln!(
        "no change: erosion {:.1} ± {:.1}, deposition {:.1} ± {:.1}, net {:+.1} ± {:.1} m³",
        f("erosion_m3"),
        f("erosion_uncertainty_m3"),
        f("deposition_m3"),
        f("deposition_uncertainty_m3"),
        f("net_m3"),
        f("net_uncertainty_m3")
    );
    assert!(f("net_m3").abs() <= f("net_uncertainty_m3"));
    // what noise passes the level of detection is small beside the real budget
    assert!(f("erosion_m3") < 100.0 && f("deposition_m3") < 100.0);
    let truth = &g.truth.comparisons["2023-02__2023-11"];
    for d in &truth.deposits {
        let hit = s["deposits"].as_array().unwrap().iter().find(|r| {
            let c = &r["centroid_from"];
            let t = d.centroid_from.unwrap();
            !c.is_null() && (c[0].as_f64().unwrap() - t[0]).hypot(c[1].as_f64().unwrap() - t[1]) < 10.0
        });
        let Some(hit) = hit else { panic!("deposit {} not found", d.name) };
        let (vf, vt) = (hit["volume_from_m3"].as_f64().unwrap(), hit["volume_to_m3"].as_f64().unwrap());
        eprintln!("deposit {}: {vf:.1} -> {vt:.1} m³, migration {}", d.name, hit["migration_m"]);
        assert!((vt - vf).abs() < 0.05 * vf, "{}: {vf} -> {vt}", d.name);
        assert!(hit["migration_m"].as_f64().unwrap() < 0.5, "{}", d.name);
    }
}
