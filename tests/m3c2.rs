//! `ascdams m3c2` against py4dgeo 1.2 on the same clouds, core points and
//! parameters (a pair of processed `synth` epochs: no public pair is reachable
//! through the package registries), its output formats, and bad input.

mod common;

use ascdams::synth::{SynthOptions, generate};
use common::bin;
use std::path::Path;

/// The two processed epochs' corrected maps of a 150 k-point synthetic pair.
fn epochs(dir: &Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let g = generate(&dir.join("in"), &SynthOptions::default().with_points(150_000), &|_| {}).unwrap();
    let out = dir.join("out");
    let o = bin().args(["process", "--quiet"]).arg(&g.catalogue).arg("--out").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (out.join("epochs/2023-02/map_corrected.laz"), out.join("epochs/2023-11/map_corrected.laz"))
}

/// Rows of a CSV with a header, as name → column.
fn columns(path: &Path) -> std::collections::BTreeMap<String, Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let mut cols: std::collections::BTreeMap<String, Vec<String>> = head.iter().map(|h| (h.clone(), vec![])).collect();
    for l in lines {
        for (h, v) in head.iter().zip(l.split(',')) {
            cols.get_mut(h).unwrap().push(v.to_string());
        }
    }
    cols
}

fn py4dgeo_available() -> bool {
    let ok = common::python()
        .args(["-c", "import py4dgeo; assert py4dgeo.__version__.startswith('1.2')"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        eprintln!("skipped: python3 with py4dgeo 1.2 is needed (`./scripts/setup test` installs it)");
    }
    ok
}

#[test]
fn agrees_with_py4dgeo_on_the_same_cores_and_parameters() {
    if !py4dgeo_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = epochs(dir.path());
    let ours = dir.path().join("ours.csv");
    let o = bin()
        .args(["m3c2", "--quiet"])
        .arg(&a)
        .arg(&b)
        .args(["--core-spacing", "1.0", "--normal-radius", "2.0", "--cyl-radius", "1.0", "--cyl-halflen", "3.0"])
        .arg("--out")
        .arg(&ours)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    eprintln!("{}", String::from_utf8_lossy(&o.stdout).trim());
    let mine = columns(&ours);
    let n = mine["x"].len();
    assert!(n > 5000, "{n} core points");

    // py4dgeo on the same core points (ours, in order) and parameters, every
    // coordinate shifted to the first core point (py4dgeo searches in single
    // precision, 0.25 m at UTM northings; the distances do not move with a shift)
    let theirs = dir.path().join("py4dgeo.csv");
    let script = r#"
import sys, numpy as np, py4dgeo
a, b, cores, out = sys.argv[1:5]
e1, e2 = py4dgeo.read_from_las(a, b)
c = np.loadtxt(cores, delimiter=",", skiprows=1, usecols=(0, 1, 2))
o = c[0].copy()
e1, e2 = py4dgeo.Epoch(e1.cloud - o), py4dgeo.Epoch(e2.cloud - o)
m = py4dgeo.M3C2(epochs=(e1, e2), corepoints=c - o, cyl_radius=1.0, normal_radii=(2.0,), max_distance=3.0, registration_error=0.0)
d, u = m.run()
np.savetxt(out, np.column_stack([d, u["lodetection"], u["num_samples1"], u["num_samples2"]]), delimiter=",", header="distance,lod,n1,n2", comments="")
"#;
    let py = common::python().arg("-c").arg(script).arg(&a).arg(&b).arg(&ours).arg(&theirs).output();
    let py = py.unwrap();
    assert!(py.status.success(), "py4dgeo: {}", String::from_utf8_lossy(&py.stderr));
    let other = columns(&theirs);
    assert_eq!(other["distance"].len(), n, "one row per core point");
    let num = |s: &str| s.parse::<f64>().ok().filter(|v| v.is_finite());
    let (mut diffs, mut only_one, mut n_differs) = (Vec::new(), 0usize, 0usize);
    for i in 0..n {
        match (num(&mine["distance"][i]), num(&other["distance"][i])) {
            (Some(x), Some(y)) => diffs.push((x - y).abs()),
            (None, None) => {}
            _ => only_one += 1,
        }
        if mine["n1"][i].parse::<f64>().unwrap() != other["n1"][i].parse::<f64>().unwrap() {
            n_differs += 1;
        }
    }
    diffs.sort_by(f64::total_cmp);
    let (median, p95) = (diffs[diffs.len() / 2], diffs[diffs.len() * 95 / 100]);
    eprintln!(
        "against py4dgeo 1.2 on {n} core points: |difference| median {median:.2e} m, 95th percentile {p95:.2e} m; defined by one tool only: {only_one} ({:.2} %); reference counts differ at {n_differs}",
        100.0 * only_one as f64 / n as f64
    );
    assert!(median <= 0.01, "median |difference| {median}");
    assert!(only_one as f64 <= 0.01 * n as f64, "{only_one} of {n} defined by one tool only");

    // the same as LAZ, with the same values as attributes
    let laz = dir.path().join("ours.laz");
    let o = bin()
        .args(["m3c2", "--quiet"])
        .arg(&a)
        .arg(&b)
        .arg("--cores")
        .arg(&ours)
        .args(["--normal-radius", "2.0", "--cyl-radius", "1.0", "--cyl-halflen", "3.0", "--out"])
        .arg(&laz)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let back = ascdams::io::las::read_las(&laz).unwrap();
    assert_eq!(back.cloud.len(), n);
    let d = &back.cloud.scalars["distance"];
    for i in (0..n).step_by(97) {
        match num(&mine["distance"][i]) {
            Some(x) => assert!((d[i] - x).abs() < 1e-6, "row {i}: {} vs {x}", d[i]),
            None => assert!(d[i].is_nan(), "row {i}"),
        }
    }
}

#[test]
fn multiscale_normals_and_text_clouds() {
    // a tilted plane sampled on a jittered grid, raised 0.3 m in the later cloud;
    // written as text with a CloudCompare header and a PDAL one
    let dir = tempfile::tempdir().unwrap();
    let plane = |lift: f64, seed: usize| -> String {
        let mut s = String::from("//X,Y,Z,Intensity\n");
        for i in 0..120 {
            for j in 0..120 {
                let h = ((i * 7919 + j * 104729 + seed) % 1000) as f64 / 1000.0;
                let (x, y) = (i as f64 * 0.1 + 0.03 * h, j as f64 * 0.1 + 0.03 * (1.0 - h));
                s.push_str(&format!("{x},{y},{},0\n", 0.2 * x + lift + 0.005 * (h - 0.5)));
            }
        }
        s
    };
    let (a, b) = (dir.path().join("a.txt"), dir.path().join("b.xyz"));
    std::fs::write(&a, plane(0.0, 1)).unwrap();
    std::fs::write(&b, plane(0.3, 2).replacen("//X,Y,Z,Intensity", "X Y Z Intensity", 1).replace(',', " ")).unwrap();
    let cores = dir.path().join("cores.csv");
    std::fs::write(&cores, "\"X\",\"Y\",\"Z\"\n6.0,6.0,1.2\n3.0,8.0,0.6\n").unwrap();
    let out = dir.path().join("m.csv");
    let o = bin()
        .args(["m3c2", "--quiet"])
        .arg(&a)
        .arg(&b)
        .arg("--cores")
        .arg(&cores)
        .args(["--normal-radius", "0.05,0.5,1.0", "--cyl-radius", "0.3", "--cyl-halflen", "1.0", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c = columns(&out);
    // the plane's normal leans back from +z by atan(0.2); the lift along it is 0.3 cos
    let want = 0.3 / (1.0f64 + 0.04).sqrt();
    for (i, ((d, nz), sig)) in c["distance"].iter().zip(&c["nz"]).zip(&c["significant"]).enumerate() {
        let (d, nz): (f64, f64) = (d.parse().unwrap(), nz.parse().unwrap());
        assert!((d - want).abs() < 0.01 && (nz - 1.0 / 1.04f64.sqrt()).abs() < 0.01, "row {i}: {d} {nz}");
        assert_eq!(sig, "true");
    }
    assert_eq!(c["distance"].len(), 2);
}

#[test]
fn clouds_that_cannot_be_compared_are_refused_with_nothing_written() {
    let dir = tempfile::tempdir().unwrap();
    let cloud = |crs: &str, name: &str, dx: f64| {
        let mut c = ascdams::PointCloud::from_xyz(
            (0..2000)
                .map(|i| [452_000.0 + dx + (i % 50) as f64 * 0.2, 3_430_000.0 + (i / 50) as f64 * 0.2, 1600.0])
                .collect(),
        );
        c.intensity = None;
        let p = dir.path().join(name);
        let wkt = ascdams::io::raster::crs_wkt(crs).unwrap();
        ascdams::io::las::write_las(
            &p,
            &c,
            &ascdams::io::las::LasWriteOptions { point_format: None, crs_wkt: Some(wkt) },
        )
        .unwrap();
        p
    };
    let a = cloud("EPSG:32648", "a.laz", 0.0);
    let other = cloud("EPSG:32647", "other.laz", 0.0);
    let far_cores = dir.path().join("far.csv");
    std::fs::write(&far_cores, "x,y,z\n100,100,100\n").unwrap();
    let no_header = dir.path().join("bare.txt");
    std::fs::write(&no_header, "452000 3430000 1600\n452001 3430000 1600\n").unwrap();
    let out = dir.path().join("out.csv");
    let base = ["--normal-radius", "1", "--cyl-radius", "0.5", "--cyl-halflen", "2"];
    for (b, cores, words) in [
        (&other, None, vec!["a.laz", "other.laz", "different CRSs"]),
        (&no_header, None, vec!["bare.txt", "no header naming X, Y and Z"]),
        (&a, Some(&far_cores), vec!["far.csv", "outside both clouds"]),
    ] {
        let mut cmd = bin();
        cmd.args(["m3c2", "--quiet"]).arg(&a).arg(b).args(base).arg("--out").arg(&out);
        match cores {
            Some(c) => cmd.arg("--cores").arg(c),
            None => cmd.args(["--core-spacing", "1"]),
        };
        let o = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{b:?} must fail");
        for w in words {
            assert!(err.contains(w), "'{w}' not in {err}");
        }
        assert!(!out.exists(), "written after: {err}");
    }
}

/// Clouds of more points than `--max-points` are spilled to tiles and measured a
/// tile at a time; every core point still finds the neighbours it has in the whole
/// clouds, so the output is the in-memory run's, row for row.
#[test]
fn clouds_beyond_the_memory_budget_are_measured_tile_by_tile_to_the_same_result() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = epochs(dir.path());
    let run = |out: &Path, extra: &[&str]| {
        let o = bin()
            .arg("m3c2")
            .arg(&a)
            .arg(&b)
            .args(["--normal-radius", "1.0,2.0", "--cyl-radius", "0.5", "--cyl-halflen", "3.0", "--out"])
            .arg(out)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    let results = dir.path().join("results");
    std::fs::create_dir(&results).unwrap();
    let (whole, tiled) = (results.join("whole.csv"), results.join("tiled.csv"));
    let log = run(&whole, &["--core-spacing", "1.0"]);
    assert!(!log.contains("tile"), "{log}");
    let log = run(&tiled, &["--core-spacing", "1.0", "--max-points", "40000"]);
    let tiles = log.lines().filter(|l| l.contains("M3C2 tile")).count();
    assert!(tiles >= 4, "measured in {tiles} tiles: {log}");
    let (w, t) = (columns(&whole), columns(&tiled));
    let n = w["x"].len();
    assert!(n > 5000 && t["x"].len() == n, "{n} core points, {} tiled", t["x"].len());
    for col in ["x", "y", "z", "n1", "n2", "significant"] {
        assert_eq!(w[col], t[col], "column {col}");
    }
    let num = |s: &str| s.parse::<f64>().ok();
    for col in ["distance", "uncertainty", "nx", "ny", "nz"] {
        for (i, (p, q)) in w[col].iter().zip(&t[col]).enumerate() {
            match (num(p), num(q)) {
                (Some(x), Some(y)) => assert!((x - y).abs() <= 2e-6, "{col} row {i}: {x} vs {y}"),
                (None, None) => {}
                _ => panic!("{col} row {i}: '{p}' against '{q}'"),
            }
        }
    }
    assert!(w["distance"].iter().filter(|d| !d.is_empty()).count() > n / 4, "distances measured");
    // given core points, in their order
    let given = results.join("given.csv");
    run(&given, &["--cores", whole.to_str().unwrap(), "--max-points", "40000"]);
    let g = columns(&given);
    assert_eq!(g["n1"], w["n1"]);
    assert_eq!(g["x"], w["x"]);
    // the scratch files are gone
    let left: Vec<_> = std::fs::read_dir(&results).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left.len(), 3, "{left:?}");
}
