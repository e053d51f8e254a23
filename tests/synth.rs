//! `ascdams synth`: the files and truth.json agree with each other and with the
//! surface model, every flag's output passes `ascdams check`, and the same seed
//! gives the same bytes.

mod common;

use ascdams::io::trajectory::read_trajectory;
use ascdams::synth::gully::{Epoch, Gully};
use ascdams::synth::{Chainage, SynthOptions, generate, integrate_box, read_truth};
use common::bin;
use std::path::Path;

fn synth(out: &Path, extra: &[&str]) {
    let o = bin().args(["synth", "--quiet", "--points", "20000", "--out"]).arg(out).args(extra).output().unwrap();
    assert!(o.status.success(), "synth {extra:?} failed: {}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn truth_volumes_agree_with_integrating_the_surface_model() {
    let dir = tempfile::tempdir().unwrap();
    let opts = SynthOptions::default().with_points(20_000);
    let generated = generate(dir.path(), &opts, &|_| {}).unwrap();
    let g: &Gully = &generated.gully;
    let cmp = generated.truth.comparisons.values().next().unwrap();
    // integrate the floor difference (what any DEM of difference sees) on a 10 cm grid
    // over every changed region: the changed deposits and the aggradation reach
    let mut regions = Vec::new();
    for d in &g.deposits {
        if d.from != d.to {
            let bb: Vec<[f64; 4]> = [d.from, d.to].iter().flatten().map(|s| s.bbox()).collect();
            regions
                .push(bb.iter().fold(bb[0], |a, b| [a[0].min(b[0]), a[1].min(b[1]), a[2].max(b[2]), a[3].max(b[3])]));
        }
    }
    let a = g.aggradation;
    let mut bb = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
    let mut s = a.s0;
    while s <= a.s1 {
        for n in [-14.0, 14.0] {
            let p = g.world_xy(s, n);
            bb = [bb[0].min(p[0]), bb[1].min(p[1]), bb[2].max(p[0]), bb[3].max(p[1])];
        }
        s += 1.0;
    }
    regions.push(bb);
    let (mut ero, mut dep) = (0.0, 0.0);
    for r in regions {
        let diff = |x: f64, y: f64| match (g.floor_z(x, y, Epoch::To), g.floor_z(x, y, Epoch::From)) {
            (Some(t), Some(f)) => t - f,
            _ => 0.0,
        };
        dep += integrate_box(r, 0.1, |x, y| diff(x, y).max(0.0));
        ero += integrate_box(r, 0.1, |x, y| (-diff(x, y)).max(0.0));
    }
    assert!(cmp.erosion_m3 > 100.0 && cmp.deposition_m3 > 500.0, "{cmp:?}");
    assert!((ero - cmp.erosion_m3).abs() / cmp.erosion_m3 < 0.005, "erosion {ero} vs truth {}", cmp.erosion_m3);
    assert!(
        (dep - cmp.deposition_m3).abs() / cmp.deposition_m3 < 0.005,
        "deposition {dep} vs truth {}",
        cmp.deposition_m3
    );
    assert!((cmp.net_m3 - (cmp.deposition_m3 - cmp.erosion_m3)).abs() < 1e-6);

    // the deposits of the contract: a collapse with unchanged volume that migrates,
    // a partly eroded one, a new one absent in `from`
    let by = |n: &str| cmp.deposits.iter().find(|d| d.name == n).unwrap_or_else(|| panic!("no {n}"));
    let c = by("collapse");
    assert!((c.volume_from_m3 - c.volume_to_m3).abs() < 1e-6 && c.volume_from_m3 > 300.0);
    let m = c.migration_m.unwrap();
    assert!((5.0..15.0).contains(&m), "collapse migration {m}");
    let e = by("eroded");
    assert!((e.volume_to_m3 / e.volume_from_m3 - 0.55).abs() < 1e-9);
    let nw = by("new");
    assert!(nw.centroid_from.is_none() && nw.migration_m.is_none() && nw.volume_from_m3 == 0.0);
    assert!(cmp.deposits_outside_range.iter().any(|d| d.name == "stable_high"));
    // the common range is the second, shorter survey's
    let len_to = generated.truth.epochs["2023-11"].path_length_m;
    assert!(
        (cmp.station_range_m[1] - cmp.station_range_m[0] - len_to).abs() < 0.05 * len_to,
        "{:?} vs {len_to}",
        cmp.station_range_m
    );
    // centroid z lies between the floor and the top of the body
    let cz = c.centroid_from.unwrap()[2];
    let floor = g.floor_z(c.centroid_from.unwrap()[0], c.centroid_from.unwrap()[1], Epoch::From).unwrap();
    assert!(cz < floor && cz > floor - 6.0, "centroid z {cz} floor {floor}");
}

#[test]
fn the_true_correction_maps_the_slam_trajectory_onto_the_true_one() {
    let dir = tempfile::tempdir().unwrap();
    synth(dir.path(), &["--yaw-deg", "-120", "--f-h", "1.12", "--f-e", "0.6"]);
    let truth = read_truth(&dir.path().join("truth.json")).unwrap();
    for (i, (id, t)) in truth.epochs.iter().enumerate() {
        let slam = read_trajectory(&dir.path().join(&t.trajectory)).unwrap();
        let true_traj = read_trajectory(&dir.path().join(&t.true_trajectory)).unwrap();
        let drift = &truth.options.epochs[i].drift;
        assert_eq!(&truth.options.epochs[i].id, id);
        assert_eq!((drift.f_h, drift.yaw_deg), (t.f_h, t.yaw_deg));
        assert!(drift.in_time && drift.scale_wander > 0.0, "synth's default drift is the walk model");
        let profile = ascdams::synth::survey::DriftProfile {
            yaw_rad: t.keyframe_yaw_deg.iter().map(|a| a.to_radians()).collect(),
            f_h: t.keyframe_f_h.clone(),
        };
        let corrected = profile.correct(&slam.xyz, t.trajectory_start, t.f_e);
        assert_eq!(corrected.len(), true_traj.len());
        let worst = corrected
            .iter()
            .zip(&true_traj.xyz)
            .map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f64::max))
            .fold(0.0, f64::max);
        assert!(worst < 0.001, "epoch {id}: worst keyframe error {worst} m");
        let last = true_traj.xyz.last().unwrap();
        assert!((0..3).all(|k| (t.trajectory_end[k] - last[k]).abs() < 1e-9), "{:?} vs {last:?}", t.trajectory_end);
        assert_eq!(slam.time.as_ref().unwrap()[3], true_traj.time.as_ref().unwrap()[3], "times to the microsecond");
    }
    assert_eq!(truth.epochs["2023-02"].f_h, 1.12);
    assert_eq!(truth.epochs["2023-02"].yaw_deg, -120.0);
    // the raw SLAM end point is far off, as in the paper
    let t = &truth.epochs["2023-02"];
    let ch = Chainage::new(&read_trajectory(&dir.path().join(&t.true_trajectory)).unwrap().xyz);
    assert!(ch.length() > 1000.0, "a 1-km walk, got {}", ch.length());
}

#[test]
fn every_flag_value_gives_inputs_that_check_accepts() {
    let root = tempfile::tempdir().unwrap();
    let cases: [&[&str]; 4] = [
        &["--map-format", "laz", "--trajectory-format", "transformations"],
        &["--map-format", "pcd", "--trajectory-format", "trajectory", "--no-barometer"],
        &["--map-format", "laz", "--trajectory-format", "tum", "--end-point", "xyz"],
        &["--map-format", "pcd", "--trajectory-format", "csv", "--no-barometer", "--undrifted", "--end-point", "xyz"],
    ];
    for (i, case) in cases.iter().enumerate() {
        let out = root.path().join(format!("c{i}"));
        synth(&out, case);
        let o = bin().arg("check").arg(out.join("catalogue.toml")).output().unwrap();
        assert!(o.status.success(), "check of {case:?}: {}", String::from_utf8_lossy(&o.stderr));
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(text.contains("2023-02") && text.contains("2023-11") && text.contains("all inputs readable"), "{text}");
        if case.contains(&"--no-barometer") {
            assert!(!text.contains("barometer "), "{text}");
        } else {
            assert!(text.contains("Hz"), "{text}");
        }
    }
    let info = std::process::Command::new("gdalinfo").arg(root.path().join("c0/dom/orthophoto.tif")).output().unwrap();
    let info = String::from_utf8_lossy(&info.stdout);
    assert!(info.contains("UTM zone 48N") && info.contains("Band 3"), "{info}");
}

#[test]
fn the_same_seed_gives_the_same_bytes() {
    let root = tempfile::tempdir().unwrap();
    let (a, b, c) = (root.path().join("a"), root.path().join("b"), root.path().join("c"));
    synth(&a, &["--seed", "5"]);
    synth(&b, &["--seed", "5"]);
    synth(&c, &["--seed", "6"]);
    let files = |d: &Path| {
        let mut v: Vec<_> = walk(d).into_iter().map(|p| p.strip_prefix(d).unwrap().to_path_buf()).collect();
        v.sort();
        v
    };
    assert_eq!(files(&a), files(&b));
    assert!(files(&a).len() >= 10, "{:?}", files(&a));
    for f in files(&a) {
        assert!(std::fs::read(a.join(&f)).unwrap() == std::fs::read(b.join(&f)).unwrap(), "{} differs", f.display());
    }
    let m = Path::new("2023-02/GlobalMap.laz");
    assert!(std::fs::read(a.join(m)).unwrap() != std::fs::read(c.join(m)).unwrap(), "another seed, another survey");
}

#[test]
fn plots_are_written_on_request() {
    let dir = tempfile::tempdir().unwrap();
    synth(dir.path(), &["--plots"]);
    for p in ["plots/dom.png", "plots/sections.png"] {
        let bytes = std::fs::read(dir.path().join(p)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG") && bytes.len() > 20_000, "{p}: {} bytes", bytes.len());
    }
}

fn walk(d: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(d).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() { out.extend(walk(&p)) } else { out.push(p) }
    }
    out
}

#[test]
fn true_points_lie_on_the_model_in_the_maps_order() {
    let dir = tempfile::tempdir().unwrap();
    let opts = SynthOptions { true_points: true, ..SynthOptions::default().with_points(20_000) };
    let generated = generate(dir.path(), &opts, &|_| {}).unwrap();
    let g = &generated.gully;
    for (k, (s, epoch)) in generated.surveys.iter().zip([Epoch::From, Epoch::To]).enumerate() {
        let id = &opts.epochs[k].id;
        let t = ascdams::io::las::read_las(&dir.path().join(format!("truth/{id}_points_true.laz"))).unwrap().cloud;
        // one true point per map point, in the map's order
        assert_eq!(t.len(), s.map.len(), "{id}");
        let far = t.xyz.iter().zip(&s.true_points).filter(|(a, b)| (0..3).any(|i| (a[i] - b[i]).abs() > 0.002)).count();
        assert_eq!(far, 0, "{id}: true points out of the map's order");
        let (part, deposit) = (&t.scalars["part"], &t.scalars["deposit_m"]);
        // a bed point bare in this epoch lies on the floor; one under a deposit lies
        // the deposit's thickness above the bare February floor there
        let (mut bare, mut covered) = (Vec::new(), Vec::new());
        for (i, p) in t.xyz.iter().enumerate() {
            if part[i] != 0.0 {
                continue;
            }
            let Some(floor) = g.floor_z(p[0], p[1], Epoch::From) else { continue };
            if deposit[i] == 0.0 && epoch == Epoch::From {
                bare.push((p[2] - floor).abs());
            } else if deposit[i] > 0.3 && epoch == Epoch::To {
                covered.push((p[2] - floor - deposit[i]).abs());
            }
        }
        let median = |mut v: Vec<f64>| -> f64 {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        assert!(part.iter().filter(|&&v| v == 1.0).count() > t.len() / 4, "{id}: walls");
        if epoch == Epoch::From {
            assert!(bare.len() > 1000 && median(bare) < 0.01, "{id}: bare bed off the floor");
        } else {
            // the aggradation (0.6 m) and the deposits: hundreds of covered bed points
            let n = covered.len();
            assert!(n > 100 && median(covered) < 0.02, "{id}: covered bed: {n} points");
        }
    }
}
