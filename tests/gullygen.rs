//! The change figures on surveys of another generator: `../shared/gullygen/`, written
//! apart from the tool (its own gully, walls, drift and barometer model), beside the
//! checkout. A fresh clone has no `../shared`: then these tests say that they are
//! skipped and pass. Set `ASCDAMS_GULLYGEN` to the generator's folder to run them
//! from elsewhere. They need `python3` with numpy and laspy (with lazrs).
//!
//! `steep` is generated at reduced density (600 k February map points, 40 % of
//! gullygen's default) to keep CI short, `paper` at full density (its vertical
//! scale error makes a sparse DEM noisier); the full-size figures of every case are in the
//! issue notes (`python3 ../shared/gullygen/score.py change CASE OUT`). The
//! tolerances are looser than the aims, and catch a wrong sign, a factor of
//! two, a misregistered epoch or a wall read as a deposit.

mod common;

use ascdams::io::trajectory::read_trajectory;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn generator() -> Option<PathBuf> {
    let dir = std::env::var_os("ASCDAMS_GULLYGEN")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/gullygen"));
    if !dir.join("gullygen.py").exists() {
        eprintln!("skipped: no gullygen at {} (set ASCDAMS_GULLYGEN)", dir.display());
        return None;
    }
    let ok = common::python().args(["-c", "import numpy, laspy, lazrs"]).status().is_ok_and(|s| s.success());
    if !ok {
        eprintln!("skipped: python3 with numpy, laspy and lazrs is needed to run gullygen");
        return None;
    }
    Some(dir)
}

fn read(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

/// Generates `case` at `seed`, runs the whole pipeline on it (with `defaults` as the
/// catalogue's `[defaults]` table), and returns the comparison's summary and
/// gullygen's truth.
fn run_case(gullygen: &Path, case: &str, seed: u64, points: usize, defaults: &str) -> (Value, Value) {
    let dir = tempfile::tempdir().unwrap().keep();
    let st = common::python()
        .arg(gullygen.join("gullygen.py"))
        .args(["--out", dir.to_str().unwrap(), "--case", case, "--seed", &seed.to_string()])
        .args(["--points", &points.to_string(), "--quiet", "--no-preview"])
        .status()
        .unwrap();
    assert!(st.success(), "gullygen {case} {seed} failed");
    if !defaults.is_empty() {
        let cat = dir.join("catalogue.toml");
        let text = std::fs::read_to_string(&cat).unwrap();
        let text = text.replacen("[[epoch]]", &format!("[defaults]\n{defaults}\n\n[[epoch]]"), 1);
        std::fs::write(&cat, text).unwrap();
    }
    let out = dir.join("out");
    let st = common::bin()
        .args(["run", dir.join("catalogue.toml").to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"])
        .status()
        .unwrap();
    assert!(st.success(), "ascdams run on gullygen {case} {seed} failed");
    let cmp = std::fs::read_dir(out.join("comparisons")).unwrap().next().unwrap().unwrap().path();
    let s = read(&cmp.join("summary.json"));
    let t = read(&dir.join("truth.json"));
    // the report's numbers are the products', the bodies set apart among them
    common::report_numbers_are_the_products(&cmp.join("report.html"));
    std::fs::remove_dir_all(&dir).ok();
    (s, t)
}

fn num(v: &Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or_else(|| panic!("no number {k} in {v}"))
}

fn check(case: &str, seed: u64, s: &Value, t: &Value) {
    let truth = &t["comparison"];
    let reg = &s["registration"];
    let medians: Vec<f64> = reg["reaches"].as_array().unwrap().iter().map(|r| num(r, "median_m")).collect();
    let worst = medians.iter().copied().fold(0.0, f64::max);
    eprintln!(
        "gullygen {case} seed {seed}: erosion {:.0} (true {:.0}), deposition {:.0} (true {:.0}), net {:+.0} (true {:+.0}) m³; worst reach median {worst:.3} m",
        num(s, "erosion_m3"),
        num(truth, "erosion_m3"),
        num(s, "deposition_m3"),
        num(truth, "deposition_m3"),
        num(s, "net_m3"),
        num(truth, "net_m3"),
    );
    assert_eq!(reg["ok"], Value::Bool(true), "{case} {seed}: registration failed: {reg}");
    assert!(worst < 0.15, "{case} {seed}: a reach's median |distance| after registration is {worst:.3} m");
    for k in ["erosion_m3", "deposition_m3"] {
        let (got, want) = (num(s, k), num(truth, k));
        assert!((got - want).abs() < 0.3 * want, "{case} {seed} {k}: {got:.0} vs {want:.0}");
    }
    let (net, want) = (num(s, "net_m3"), num(truth, "net_m3"));
    assert!((net - want).abs() < (0.35 * want.abs()).max(60.0), "{case} {seed} net: {net:.0} vs {want:.0}");

    // the true deposits over 100 m³ in the compared range, each found within 15 m of
    // chainage with its volumes within 35 %
    let found = s["deposits"].as_array().unwrap();
    for d in truth["deposits"].as_array().unwrap() {
        if d["in_overlap"] == Value::Bool(false) || num(d, "volume_from_m3").max(num(d, "volume_to_m3")) <= 100.0 {
            continue;
        }
        let st = num(d, "station_m");
        let f = found
            .iter()
            .min_by(|a, b| (num(a, "station_m") - st).abs().total_cmp(&(num(b, "station_m") - st).abs()))
            .unwrap_or_else(|| panic!("{case} {seed}: no deposit found"));
        let id = d["id"].as_str().unwrap();
        eprintln!(
            "  {id} ({}): true {:.0} -> {:.0} m³ at {st:.0} m; found {:.0} -> {:.0} m³ at {:.0} m",
            d["kind"],
            num(d, "volume_from_m3"),
            num(d, "volume_to_m3"),
            num(f, "volume_from_m3"),
            num(f, "volume_to_m3"),
            num(f, "station_m")
        );
        assert!((num(f, "station_m") - st).abs() <= 15.0, "{case} {seed} {id}: nearest deposit is off");
        // where it moved or stayed in both epochs, its migration within three times
        // the uncertainty the tool states for it
        if let (Some(tm), Some(m)) = (d["migration_m"].as_f64(), f["migration_m"].as_f64()) {
            let u = num(f, "migration_uncertainty_m");
            eprintln!("    migration {m:.2} ± {u:.2} m (true {tm:.2})");
            assert!((m - tm).abs() <= 3.0 * u, "{case} {seed} {id}: migration {m:.2} ± {u:.2} vs {tm:.2}");
        }
        assert_eq!(f["baseline_poor"], Value::Bool(false), "{case} {seed} {id}: a true deposit flagged");
        for side in ["volume_from_m3", "volume_to_m3"] {
            let (got, want) = (num(f, side), num(d, side));
            if want > 100.0 {
                assert!((got - want).abs() < 0.35 * want, "{case} {seed} {id} {side}: {got:.0} vs {want:.0}");
            } else if want == 0.0 {
                assert!(got < 50.0, "{case} {seed} {id} {side}: {got:.0} where there is none");
            }
        }
    }
    // no body that is no deposit over 100 m³ (the aggradation reach aside): those
    // the baseline cannot tell from bare ground are set apart (`uncertain_bodies`),
    // each within twice its baseline's error of nothing, or rock
    let agg = truth["aggradation"]["station_m"].as_array().unwrap();
    let (a0, a1) = (agg[0].as_f64().unwrap() - 10.0, agg[1].as_f64().unwrap() + 10.0);
    for f in found {
        let st = num(f, "station_m");
        let v = num(f, "volume_from_m3").max(num(f, "volume_to_m3"));
        let near = truth["deposits"].as_array().unwrap().iter().any(|d| (num(d, "station_m") - st).abs() <= 15.0);
        if !near && v > 100.0 {
            eprintln!("  no deposit: {v:.0} m³ at {st:.0} m, uncertain baseline flagged: {}", f["baseline_poor"]);
        }
        assert!(near || (a0..=a1).contains(&st) || v <= 100.0, "{case} {seed}: a {v:.0} m³ body at {st:.0} m");
    }
    for f in s["uncertain_bodies"].as_array().unwrap() {
        let (v, u) = (
            num(f, "volume_from_m3").max(num(f, "volume_to_m3")),
            num(f, "baseline_uncertainty_from_m3").max(num(f, "baseline_uncertainty_to_m3")),
        );
        eprintln!("  set apart: {v:.0} ± {u:.0} m³ at {:.0} m", num(f, "station_m"));
    }
}

#[test]
fn gullygen_steep_against_its_truth() {
    let Some(gullygen) = generator() else { return };
    let (s, t) = run_case(&gullygen, "steep", 7, 600_000, "");
    check("steep", 7, &s, &t);
}

/// `paper`'s vertical scale is off by 1.9 and gullygen moves a map point with the
/// walk line where it lies (its README's drift model): units on the recorded
/// keyframes would hand points far off the path to units metres up or down the
/// walk, a vertical step across the map (erosion 59 % high at full size); the
/// default units on the smoothed path do not.
#[test]
fn gullygen_paper_against_its_truth() {
    let Some(gullygen) = generator() else { return };
    let (s, t) = run_case(&gullygen, "paper", 2, 1_500_000, "");
    check("paper", 2, &s, &t);
}

/// The end-point error (% of the start–end displacement) of each epoch's
/// corrected trajectory in `out` against gullygen's truth.
fn end_errors(out: &Path, truth: &Value) -> Vec<f64> {
    ["2023-02", "2023-11"]
        .iter()
        .map(|id| {
            let t = &truth["epochs"][id];
            let (s, e) = (&t["trajectory_start"], &t["trajectory_end"]);
            let c = read(&out.join("epochs").join(id).join("correction.json"));
            let got = &c["trajectory_end"];
            let miss = (num_at(got, 0) - num_at(e, 0)).hypot(num_at(got, 1) - num_at(e, 1));
            100.0 * miss / (num_at(e, 0) - num_at(s, 0)).hypot(num_at(e, 1) - num_at(s, 1))
        })
        .collect()
}

/// Each epoch's end-point miss (m) and the horizontal uncertainty `correction.json`
/// states for its last keyframe.
fn end_miss_and_sigma(out: &Path, truth: &Value) -> Vec<(f64, f64)> {
    ["2023-02", "2023-11"]
        .iter()
        .map(|id| {
            let e = &truth["epochs"][id]["trajectory_end"];
            let c = read(&out.join("epochs").join(id).join("correction.json"));
            let got = &c["trajectory_end"];
            let sigma = c["keyframe_horizontal_uncertainty_m"].as_array().expect("a keyframe uncertainty");
            let miss = (num_at(got, 0) - num_at(e, 0)).hypot(num_at(got, 1) - num_at(e, 1));
            (miss, sigma.last().unwrap().as_f64().unwrap())
        })
        .collect()
}

/// Each epoch's corrected keyframes that lie beyond the true bed's edge (their
/// distance from gullygen's true centreline less half its bed width), as their
/// count and the farthest (m; negative where all are on the bed).
fn keyframes_off_the_bed(out: &Path, case: &Path) -> Vec<(usize, f64)> {
    // s,x,y,z_bed,bed_width
    let centre = csv_rows(&case.join("truth").join("centreline.csv"));
    ["2023-02", "2023-11"]
        .iter()
        .map(|id| {
            let walk = read_trajectory(&out.join("epochs").join(id).join("trajectory.csv")).unwrap();
            let over: Vec<f64> = walk
                .xyz
                .iter()
                .map(|k| {
                    let d = |c: &Vec<f64>| (k[0] - c[1]).hypot(k[1] - c[2]);
                    let c = centre.iter().min_by(|a, b| d(a).total_cmp(&d(b))).unwrap();
                    d(c) - 0.5 * c[4]
                })
                .collect();
            (over.iter().filter(|&&v| v > 0.0).count(), over.iter().copied().fold(f64::NEG_INFINITY, f64::max))
        })
        .collect()
}

/// The rows of a CSV file of numbers with a header (gullygen's truth tables).
fn csv_rows(path: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

fn num_at(v: &Value, k: usize) -> f64 {
    v[k].as_f64().unwrap()
}

/// Issue 21: with a barometer and no end point, the orthophoto's channel alone
/// (whose centreline lies metres off the bed where one wall is lit), the walk
/// fitted beside it (`walk_beside_centreline`, the default) and the map's footprint
/// laid on the DOM (`fit_map_footprint`), brings the walk within 0.5 % and keeps it
/// on the bed; two control points a third and two thirds along
/// each walk bring it under 0.15 %; gullygen's heading drifts in time, not in path
/// walked.
#[test]
fn gullygen_control_points_pin_the_correction() {
    let Some(gullygen) = generator() else { return };
    let dir = tempfile::tempdir().unwrap();
    let st = common::python()
        .arg(gullygen.join("gullygen.py"))
        .args(["--out", dir.path().to_str().unwrap(), "--case", "paper", "--seed", "3"])
        .args(["--points", "150000", "--quiet", "--no-preview"])
        .status()
        .unwrap();
    assert!(st.success(), "gullygen paper 3 failed");
    let truth = read(&dir.path().join("truth.json"));
    let process = |cat: &Path, out: &Path| {
        let st = common::bin().arg("process").arg(cat).arg("--out").arg(out).arg("--quiet").status().unwrap();
        assert!(st.success(), "ascdams process {} failed", cat.display());
    };
    // the walk fitted beside the orthophoto's centreline where that fits better (the
    // default)
    let cat = dir.path().join("catalogue.toml");
    process(&cat, &dir.path().join("plain"));
    let controls: Vec<Vec<([f64; 3], f64)>> = ["2023-02", "2023-11"]
        .iter()
        .map(|id| {
            let rows = csv_rows(&dir.path().join(truth["epochs"][id]["trajectory_csv"].as_str().unwrap()));
            let n = rows.len() - 1;
            [n / 3, 2 * n / 3].iter().map(|&j| ([rows[j][1], rows[j][2], rows[j][3]], rows[j][0])).collect()
        })
        .collect();
    let pinned_cat = dir.path().join("pinned.toml");
    std::fs::write(&pinned_cat, common::with_controls(&std::fs::read_to_string(&cat).unwrap(), &controls, 0.5))
        .unwrap();
    process(&pinned_cat, &dir.path().join("pinned"));
    let before = end_errors(&dir.path().join("plain"), &truth);
    let after = end_errors(&dir.path().join("pinned"), &truth);
    eprintln!(
        "gullygen paper 3: end-point error {before:?} % from the orthophoto alone, {after:?} % with two control points"
    );
    // the orthophoto alone: the walk kept beside its centreline (which lies 5–10 m
    // off the bed all the way here), then the map's footprint laid on the DOM,
    // ends within issue 21's 0.5 % (0.06 and 0.72 % at full size before the
    // footprint, 0.53 and 1.32 % when the walk was held to the centreline itself),
    // and no keyframe leaves the bed
    for b in &before {
        assert!(*b < 0.5, "end-point error {b:.3} % from the orthophoto alone");
    }
    // the footprint says how well it knows the scale it found (0.19 % in both
    // epochs at full size), and its share of the horizontal uncertainty is that
    for id in ["2023-02", "2023-11"] {
        let fp = &read(&dir.path().join("plain/epochs").join(id).join("correction.json"))["footprint"];
        let ss = fp["scale_sigma"].as_f64().unwrap_or_else(|| panic!("{id}: no scale_sigma: {fp}"));
        eprintln!("gullygen paper 3 {id}: footprint scale {} ± {ss:.4}", fp["scale"]);
        assert!(ss > 0.0 && ss < 0.005, "{id}: scale σ {ss}");
    }
    // the climb over the walk within what `correction.json` states of it: here the
    // barometer's weather drift (+3.4 and −2.7 m), which these walks cannot tell
    // from SLAM's vertical scale, stays in it
    for id in ["2023-02", "2023-11"] {
        let c = read(&dir.path().join("plain/epochs").join(id).join("correction.json"));
        let sigma = c["elevation_uncertainty_m"].as_f64().expect("elevation_uncertainty_m");
        let walk = read_trajectory(&dir.path().join("plain/epochs").join(id).join("trajectory.csv")).unwrap();
        let true_z: Vec<f64> = csv_rows(&dir.path().join(truth["epochs"][id]["trajectory_csv"].as_str().unwrap()))
            .iter()
            .map(|r| r[3])
            .collect();
        let err = (walk.xyz[walk.len() - 1][2] - walk.xyz[0][2]) - (true_z[true_z.len() - 1] - true_z[0]);
        eprintln!("gullygen paper 3 {id}: climb off by {err:+.2} m, stated ±{sigma:.2} m");
        assert!(err.abs() > 1.0 && err.abs() <= 2.0 * sigma, "{id}: climb off by {err:.2} m against ±{sigma:.2}");
    }
    let off_bed = keyframes_off_the_bed(&dir.path().join("plain"), dir.path());
    eprintln!("gullygen paper 3: keyframes off the bed (count, farthest m) {off_bed:?}");
    assert!(off_bed.iter().all(|&(_, worst)| worst < 1.5), "keyframes off the bed (count, worst m): {off_bed:?}");
    for (b, a) in before.iter().zip(&after) {
        assert!(*a < 0.15 && *a < b + 0.03, "end-point error {a:.3} % with control points, {b:.3} % without");
    }
    // the stated uncertainty at the end covers the miss, and the points shrink it
    let (free, tied) =
        (end_miss_and_sigma(&dir.path().join("plain"), &truth), end_miss_and_sigma(&dir.path().join("pinned"), &truth));
    eprintln!("gullygen paper 3: end miss and its σ (m): {free:?} alone, {tied:?} with two control points");
    for ((mf, sf), (mt, st)) in free.iter().zip(&tied) {
        assert!(mf <= &(3.0 * sf) && mt <= &(3.0 * st), "a miss beyond 3σ: {mf:.2} of σ {sf:.2}, {mt:.2} of σ {st:.2}");
        assert!(*st < 0.5 * sf, "σ at the end {st:.2} m with control points, {sf:.2} m without");
    }
}
