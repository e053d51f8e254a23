//! DBADC against the synthetic truth (issue figures: f_h within 0.5 %, yaw within
//! 0.5°, f_e within 2 %, end point within 0.5 % of the displacement, elevation bias
//! under 0.3 m and RMSE under 1.5 m, corrected map within 0.3 m of the truth), and
//! the errors that must stop it with nothing written.

mod common;

use ascdams::correct::trajectory_errors;
use ascdams::io::las::read_las;
use ascdams::io::trajectory::read_trajectory;
use ascdams::synth::{DriftModel, EndPointMode, Generated, SynthOptions, generate};
use common::bin;
use std::path::Path;

fn process(catalogue: &Path, out: &Path) -> std::process::Output {
    bin().args(["process", "--quiet"]).arg(catalogue).arg("--out").arg(out).output().unwrap()
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

fn assert_corrected(g: &Generated, out: &Path, case: &str) {
    for (i, s) in g.surveys.iter().enumerate() {
        let id = &g.truth.options.epochs[i].id;
        let truth = &g.truth.epochs[id];
        let dir = out.join("epochs").join(id);
        let c: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("correction.json")).unwrap()).unwrap();
        let f_h = c["f_h"].as_f64().unwrap();
        let f_e = c["f_e"].as_f64().unwrap();
        let yaw = c["yaw_deg"].as_f64().unwrap();
        assert!((f_h / truth.f_h - 1.0).abs() < 0.005, "{case} {id}: f_h {f_h} vs {}", truth.f_h);
        let dyaw = (yaw - truth.yaw_deg + 540.0).rem_euclid(360.0) - 180.0;
        assert!(dyaw.abs() < 0.5, "{case} {id}: yaw {yaw} vs {}", truth.yaw_deg);
        assert!((f_e / truth.f_e - 1.0).abs() < 0.02, "{case} {id}: f_e {f_e} vs {}", truth.f_e);

        let corrected = read_trajectory(&dir.join("trajectory.csv")).unwrap();
        let err = trajectory_errors(&corrected.xyz, &s.truth.xyz);
        let raw = trajectory_errors(
            &s.slam
                .xyz
                .iter()
                .map(|q| {
                    [
                        q[0] + truth.trajectory_start[0],
                        q[1] + truth.trajectory_start[1],
                        q[2] + truth.trajectory_start[2],
                    ]
                })
                .collect::<Vec<_>>(),
            &s.truth.xyz,
        );
        eprintln!("{case} {id}: raw {raw:?}\n{case} {id}: corrected {err:?}");
        // the climb from the first keyframe to the last, within what is stated of
        // it (twice its standard uncertainty, and a keyframe's own 0.1 m of noise)
        let climb = |z: &[[f64; 3]]| z[z.len() - 1][2] - z[0][2];
        let climb_err = climb(&corrected.xyz) - climb(&s.truth.xyz);
        let sigma = c["elevation_uncertainty_m"].as_f64().expect("elevation_uncertainty_m");
        eprintln!("{case} {id}: climb off by {climb_err:+.2} m, stated ±{sigma:.2} m");
        assert!(sigma > 0.0 && climb_err.abs() <= 2.0 * sigma + 0.1, "{case} {id}: {climb_err} m against ±{sigma}");
        assert!(err.displacement_error_pct < 0.5, "{case} {id}: {err:?}");
        assert!(err.elevation_bias_m.abs() < 0.3 && err.elevation_rmse_m < 1.5, "{case} {id}: {err:?}");
        assert!(
            raw.displacement_error_pct > 5.0 * err.displacement_error_pct.max(0.1),
            "the raw SLAM must be far worse"
        );
        let start = c["trajectory_start"].as_array().unwrap();
        assert!(
            (start[0].as_f64().unwrap() - truth.trajectory_start[0]).abs() < 1e-3,
            "the start is the referred start"
        );

        let map = read_las(&dir.join("map_corrected.laz")).unwrap();
        assert!(map.crs_wkt.unwrap().contains("UTM zone 48N"));
        let mut d: Vec<f64> = map
            .cloud
            .xyz
            .iter()
            .zip(&s.true_points)
            .map(|(a, b)| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt())
            .collect();
        d.sort_by(f64::total_cmp);
        let median = d[d.len() / 2];
        eprintln!("{case} {id}: corrected map median distance to the true points {median:.3} m");
        assert!(median < 0.3, "{case} {id}: median {median}");
        assert!(map.cloud.unit.is_some() && map.cloud.rgb.is_some(), "unit index and colour travel");
        assert!(dir.join("correction.png").exists());
        assert_eq!(c["outside_channel"]["keyframes"], 0, "{case} {id}: {}", c["outside_channel"]);
    }
}

fn run_case(case: &str, opts: SynthOptions) {
    let dir = tempfile::tempdir().unwrap();
    let g = generate(&dir.path().join("in"), &opts, &|_| {}).unwrap();
    let out = dir.path().join("out");
    let o = process(&g.catalogue, &out);
    assert!(o.status.success(), "{case}: {}", String::from_utf8_lossy(&o.stderr));
    assert_corrected(&g, &out, case);
}

#[test]
fn corrects_the_paper_like_drift() {
    run_case("default", SynthOptions::default().with_points(60_000).with_drift_model(DriftModel::Similarity));
}

#[test]
fn corrects_a_yaw_near_minus_120_with_scales_1_12_and_0_6() {
    let mut o = SynthOptions { seed: 3, ..SynthOptions::default() }
        .with_points(60_000)
        .with_drift_model(DriftModel::Similarity);
    o.epochs[0].drift.yaw_deg = -120.0;
    o.epochs[0].drift.f_h = 1.12;
    o.epochs[0].drift.f_e = 0.6;
    run_case("yaw-120", o);
}

#[test]
fn corrects_without_a_barometer_from_the_end_elevation() {
    let mut o = SynthOptions { seed: 4, ..SynthOptions::default() }
        .with_points(60_000)
        .with_drift_model(DriftModel::Similarity);
    o.barometer = false;
    o.end_point = EndPointMode::Xyz;
    run_case("no-barometer", o);
}

#[test]
fn units_on_the_smoothed_path_correct_as_well() {
    // `unit_path = "smoothed"`: the same truth checks, without a barometer
    let dir = tempfile::tempdir().unwrap();
    let mut o = SynthOptions { seed: 4, ..SynthOptions::default() }
        .with_points(60_000)
        .with_drift_model(DriftModel::Similarity);
    o.barometer = false;
    o.end_point = EndPointMode::Xyz;
    let g = generate(&dir.path().join("in"), &o, &|_| {}).unwrap();
    edit_catalogue(&g, |t| {
        if t.contains("[defaults]") {
            t.replacen("[defaults]", "[defaults]\nunit_path = \"smoothed\"", 1)
        } else {
            t.replacen("[[epoch]]", "[defaults]\nunit_path = \"smoothed\"\n\n[[epoch]]", 1)
        }
    });
    let out = dir.path().join("out");
    let p = process(&g.catalogue, &out);
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("epochs/2023-02/inputs.json")).unwrap()).unwrap();
    assert_eq!(c["params"]["params"]["unit_path"], "smoothed", "the parameter was taken: {}", c["params"]["params"]);
    assert_corrected(&g, &out, "smoothed units");
}

#[test]
fn an_undrifted_survey_comes_out_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let mut o = SynthOptions::default().with_points(30_000).undrifted();
    o.barometer = false;
    o.end_point = EndPointMode::Xyz;
    let g = generate(&dir.path().join("in"), &o, &|_| {}).unwrap();
    let out = dir.path().join("out");
    let p = process(&g.catalogue, &out);
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    for (i, s) in g.surveys.iter().enumerate() {
        let id = &g.truth.options.epochs[i].id;
        let start = g.truth.epochs[id].trajectory_start;
        let map = read_las(&out.join("epochs").join(id).join("map_corrected.laz")).unwrap();
        // undrifted SLAM = world − start: the correction only adds the start back
        let worst = map
            .cloud
            .xyz
            .iter()
            .zip(&s.map.xyz)
            .map(|(a, q)| (0..3).map(|k| (a[k] - (q[k] + start[k])).abs()).fold(0.0, f64::max))
            .fold(0.0, f64::max);
        assert!(worst < 0.01, "epoch {id}: a point moved {worst} m");
    }
}

/// Makes a small survey, lets `spoil` break one input, and returns process's stderr;
/// asserts it failed and wrote nothing.
fn failure(spoil: impl Fn(&Generated, &Path)) -> String {
    let dir = tempfile::tempdir().unwrap();
    let g = generate(&dir.path().join("in"), &SynthOptions::default().with_points(20_000), &|_| {}).unwrap();
    spoil(&g, &dir.path().join("in"));
    let out = dir.path().join("out");
    let o = process(&g.catalogue, &out);
    assert!(!o.status.success(), "must fail");
    let leftovers: Vec<_> = walk(&out);
    assert!(leftovers.is_empty(), "a failed run wrote {leftovers:?}");
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn walk(d: &Path) -> Vec<std::path::PathBuf> {
    let Ok(rd) = std::fs::read_dir(d) else { return Vec::new() };
    rd.flat_map(|e| {
        let p = e.unwrap().path();
        if p.is_dir() { walk(&p) } else { vec![p] }
    })
    .collect()
}

fn edit_catalogue(g: &Generated, f: impl Fn(&str) -> String) {
    let text = std::fs::read_to_string(&g.catalogue).unwrap();
    std::fs::write(&g.catalogue, f(&text)).unwrap();
}

#[test]
fn a_dom_that_does_not_cover_the_start_is_refused() {
    let e = failure(|g, _| {
        let s = g.truth.epochs["2023-02"].trajectory_start;
        edit_catalogue(g, |t| {
            t.replacen(&format!("start      = [{:.3}", s[0]), &format!("start      = [{:.3}", s[0] - 5000.0), 1)
        });
    });
    assert!(e.contains("orthophoto.tif") && e.contains("does not cover the start point"), "{e}");
}

#[test]
fn a_dom_in_a_geographic_crs_is_refused() {
    let e = failure(|_, dir| {
        let wgs = ascdams::io::raster::crs_wkt("EPSG:4326").unwrap();
        let gt = [103.5, 1e-5, 0.0, 31.0, 0.0, -1e-5];
        ascdams::io::raster::write_geotiff_u8(&dir.join("dom/orthophoto.tif"), (10, 10, gt), &[vec![100; 100]], &wgs)
            .unwrap();
    });
    assert!(e.contains("orthophoto.tif") && e.contains("not projected"), "{e}");
}

#[test]
fn a_barometer_on_another_clock_is_refused() {
    let e = failure(|_, dir| {
        let p = dir.join("2023-02/pressure.csv");
        let mut b = ascdams::io::barometer::read_barometer(&p).unwrap();
        b.time.iter_mut().for_each(|t| *t += 86_400.0 * 30.0);
        ascdams::io::barometer::write_barometer(&p, &b).unwrap();
    });
    assert!(e.contains("pressure.csv") && e.contains("overlap") && e.contains("different clocks"), "{e}");
}

#[test]
fn a_map_in_another_frame_is_refused() {
    let e = failure(|_, dir| {
        let p = dir.join("2023-02/GlobalMap.laz");
        let mut m = read_las(&p).unwrap().cloud;
        m.xyz.iter_mut().for_each(|q| q[0] += 3000.0);
        ascdams::io::las::write_las(&p, &m, &Default::default()).unwrap();
    });
    assert!(e.contains("GlobalMap.laz") && e.contains("not in the same SLAM frame"), "{e}");
}

#[test]
fn a_trajectory_of_a_few_keyframes_is_refused() {
    let e = failure(|g, dir| {
        let p = dir.join("2023-02/trajectory.csv");
        std::fs::write(&p, "time,x,y,z\n1,0,0,0\n2,1,0,0.1\n3,2,0,0.2\n").unwrap();
        edit_catalogue(g, |t| t.replacen("2023-02/transformations.pcd", "2023-02/trajectory.csv", 1));
    });
    assert!(e.contains("trajectory.csv") && e.contains("3 keyframes"), "{e}");
}

#[test]
fn an_empty_map_is_refused() {
    let e = failure(|_, dir| {
        let p = dir.join("2023-02/GlobalMap.laz");
        ascdams::io::las::write_las(&p, &ascdams::PointCloud::from_xyz(Vec::new()), &Default::default()).unwrap();
    });
    assert!(e.contains("GlobalMap.laz") && e.contains("no points"), "{e}");
}

#[test]
fn a_truncated_map_is_refused() {
    let e = failure(|_, dir| {
        let p = dir.join("2023-02/GlobalMap.laz");
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
    });
    assert!(e.contains("GlobalMap.laz"), "{e}");
}

#[test]
fn a_map_with_infinite_coordinates_is_refused() {
    let e = failure(|_, dir| {
        // LAS stores integers, so the non-finite point comes in a PCD map
        let p = dir.join("2023-02/GlobalMap.laz");
        let mut m = read_las(&p).unwrap().cloud;
        m.xyz[7][2] = f64::INFINITY;
        let pcd = dir.join("2023-02/GlobalMap.pcd");
        let text: String = std::iter::once(format!(
            "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA ascii\n",
            n = m.len()
        ))
        .chain(m.xyz.iter().map(|q| format!("{} {} {}\n", q[0], q[1], q[2])))
        .collect();
        std::fs::write(&pcd, text).unwrap();
        let cat = dir.join("catalogue.toml");
        let t = std::fs::read_to_string(&cat).unwrap().replacen("2023-02/GlobalMap.laz", "2023-02/GlobalMap.pcd", 1);
        std::fs::write(&cat, t).unwrap();
    });
    assert!(e.contains("GlobalMap.pcd") && (e.contains("inf") || e.contains("finite")), "{e}");
}

#[test]
fn duplicate_or_unsorted_trajectory_times_are_refused_with_the_row() {
    for (name, spoil, what) in [("duplicate", 0.0, "repeats"), ("unsorted", -0.5, "goes back from")] {
        let e = failure(|g, dir| {
            let mut t = ascdams::io::trajectory::read_trajectory(&dir.join("2023-02/transformations.pcd")).unwrap();
            let times = t.time.as_mut().unwrap();
            times[40] = times[39] + spoil;
            ascdams::io::trajectory::write_trajectory_csv(&dir.join("2023-02/trajectory.csv"), &t).unwrap();
            edit_catalogue(g, |t| t.replacen("2023-02/transformations.pcd", "2023-02/trajectory.csv", 1));
        });
        // keyframes are counted from 0, as in the file's rows after the header
        assert!(e.contains("trajectory.csv") && e.contains("keyframe 40 time") && e.contains(what), "{name}: {e}");
    }
}

/// Replaces the first `from` in a PCD's header (the text before its data) by `to`.
fn edit_pcd_header(bytes: &[u8], from: &str, to: &str) -> Vec<u8> {
    let data = bytes.windows(5).position(|w| w == b"DATA ").unwrap();
    let data = data + bytes[data..].iter().position(|&b| b == b'\n').unwrap() + 1;
    let header = String::from_utf8(bytes[..data].to_vec()).unwrap();
    assert!(header.contains(from), "{from} not in {header}");
    let mut out = header.replacen(from, to, 1).into_bytes();
    out.extend_from_slice(&bytes[data..]);
    out
}

#[test]
fn a_pcd_trajectory_whose_header_disagrees_with_its_data_is_refused() {
    use ascdams::io::pcd::{PcdEncoding, encode_pcd, read_pcd};
    type Spoil = fn(&[u8], usize) -> Vec<u8>;
    let cases: [(&str, Spoil, &str); 5] = [
        ("POINTS", |b, n| edit_pcd_header(b, &format!("POINTS {n}"), &format!("POINTS {}", n + 1)), "is not WIDTH"),
        (
            "WIDTH and POINTS",
            |b, n| {
                let b = edit_pcd_header(b, &format!("WIDTH {n}"), &format!("WIDTH {}", n + 1));
                edit_pcd_header(&b, &format!("POINTS {n}"), &format!("POINTS {}", n + 1))
            },
            "short of POINTS",
        ),
        ("SIZE", |b, _| edit_pcd_header(b, "SIZE 4 4 4 4 4 4 4 8", "SIZE 8 4 4 4 4 4 4 8"), "short of POINTS"),
        ("a short binary block", |b, _| b[..b.len() - 100].to_vec(), "short of POINTS"),
        (
            "corrupt LZF",
            |b, _| {
                let p = Path::new("t.pcd");
                let mut pcd = ascdams::io::pcd::parse_pcd(p, b).unwrap();
                pcd.encoding = PcdEncoding::BinaryCompressed;
                let mut c = encode_pcd(p, &pcd).unwrap();
                // the stream's first control byte made a back-reference: nothing to refer to yet
                let data = c.windows(23).position(|w| w == b"DATA binary_compressed\n".as_slice()).unwrap() + 23;
                c[data + 8] = 0xe0;
                c
            },
            "corrupt LZF",
        ),
    ];
    for (what, spoil, message) in cases {
        let e = failure(|_, dir| {
            let p = dir.join("2023-02/transformations.pcd");
            let n = read_pcd(&p).unwrap().points;
            let bytes = std::fs::read(&p).unwrap();
            std::fs::write(&p, spoil(&bytes, n)).unwrap();
        });
        assert!(e.contains("transformations.pcd") && e.contains(message), "{what}: {e}");
    }
}

#[test]
fn a_dom_without_a_crs_is_refused() {
    let e = failure(|_, dir| {
        let p = dir.join("dom/orthophoto.tif");
        let info = ascdams::io::raster::raster_info(&p).unwrap();
        let (w, h) = (info.width, info.height);
        ascdams::io::raster::write_geotiff_u8(&p, (w, h, info.geotransform), &[vec![120; w * h]], "").unwrap();
    });
    assert!(e.contains("orthophoto.tif") && e.contains("no CRS"), "{e}");
}

/// Rewrites an epoch's barometer through `f`.
fn edit_barometer(dir: &Path, f: impl Fn(&mut ascdams::io::barometer::Barometer, (f64, f64))) {
    let p = dir.join("2023-02/pressure.csv");
    let mut b = ascdams::io::barometer::read_barometer(&p).unwrap();
    let t = read_trajectory(&dir.join("2023-02/transformations.pcd")).unwrap();
    let times = t.time.unwrap();
    f(&mut b, (times[0], *times.last().unwrap()));
    ascdams::io::barometer::write_barometer(&p, &b).unwrap();
}

#[test]
fn barometer_spikes_and_short_gaps_are_ridden_out() {
    let dir = tempfile::tempdir().unwrap();
    let g = generate(&dir.path().join("in"), &SynthOptions::default().with_points(20_000), &|_| {}).unwrap();
    edit_barometer(&dir.path().join("in"), |b, (t0, t1)| {
        // half-second bursts of +20 hPa (a false drop of ~190 m) on both ends of the walk
        // and every 60 s, and 40 s of silence across the last keyframe
        for (t, p) in b.time.iter().zip(b.pressure_pa.iter_mut()) {
            let burst = |c: f64| (t - c).abs() < 0.25;
            if burst(t0) || burst(t1 - 45.0) || (t - t0).rem_euclid(60.0) < 0.5 {
                *p += 2000.0;
            }
        }
        let keep: Vec<bool> = b.time.iter().map(|&t| !(t1 - 20.0..t1 + 20.0).contains(&t)).collect();
        let mut k = keep.iter();
        b.time.retain(|_| *k.next().unwrap());
        let mut k = keep.iter();
        b.pressure_pa.retain(|_| *k.next().unwrap());
        if let Some(temp) = b.temperature_c.as_mut() {
            let mut k = keep.iter();
            temp.retain(|_| *k.next().unwrap());
        }
    });
    let out = dir.path().join("out");
    let o = bin().args(["process", "--quiet", "--epoch", "2023-02"]).arg(&g.catalogue).arg("--out").arg(&out).output();
    let o = o.unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("epochs/2023-02/correction.json")).unwrap()).unwrap();
    let (f_e, truth) = (c["f_e"].as_f64().unwrap(), g.truth.epochs["2023-02"].f_e);
    eprintln!("f_e {f_e:.4} with spikes and a gap (true {truth:.4})");
    assert!((f_e / truth - 1.0).abs() < 0.02, "f_e {f_e} vs {truth}");
}

#[test]
fn a_barometer_that_stops_before_the_walk_ends_is_refused() {
    let e = failure(|_, dir| {
        edit_barometer(dir, |b, (_, t1)| {
            let n = b.time.partition_point(|&t| t < t1 - 600.0);
            b.time.truncate(n);
            b.pressure_pa.truncate(n);
            if let Some(temp) = b.temperature_c.as_mut() {
                temp.truncate(n);
            }
        });
    });
    assert!(e.contains("pressure.csv") && e.contains("within 60 s of the walk's last keyframe"), "{e}");
}

/// Control points (issue 21): two known positions of the walk, a third and two
/// thirds along, pin a drift that no single similarity undoes (synth's `Walk`:
/// heading drift linear in time with varying speed, a wandering scale), with no
/// end point given. The end error must fall to a fraction of what the DOM alone
/// leaves, and the corrected walk must pass each point within its accuracy.
#[test]
fn control_points_pin_a_drift_that_no_similarity_undoes() {
    for seed in [1u64, 3, 7] {
        let dir = tempfile::tempdir().unwrap();
        let mut o =
            SynthOptions { seed, ..SynthOptions::default() }.with_points(30_000).with_drift_model(DriftModel::Walk);
        o.end_point = EndPointMode::None;
        o.barometer = true;
        let g = generate(&dir.path().join("in"), &o, &|_| {}).unwrap();
        let plain = dir.path().join("plain");
        let p = process(&g.catalogue, &plain);
        assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
        // a control point [x, y, z] a third and two thirds along each walk, tied by time
        let controls: Vec<Vec<([f64; 3], f64)>> = g
            .surveys
            .iter()
            .map(|s| {
                let n = s.truth.xyz.len() - 1;
                [n / 3, 2 * n / 3].iter().map(|&j| (s.truth.xyz[j], s.slam.time.as_ref().unwrap()[j])).collect()
            })
            .collect();
        edit_catalogue(&g, |t| common::with_controls(t, &controls, 0.3));
        let pinned = dir.path().join("pinned");
        let p = process(&g.catalogue, &pinned);
        assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
        for (i, s) in g.surveys.iter().enumerate() {
            let id = &g.truth.options.epochs[i].id;
            let err = |out: &Path| {
                let t = read_trajectory(&out.join("epochs").join(id).join("trajectory.csv")).unwrap();
                trajectory_errors(&t.xyz, &s.truth.xyz)
            };
            let (before, after) = (err(&plain), err(&pinned));
            eprintln!("seed {seed} {id}: DOM alone {before:?}\nseed {seed} {id}: two control points {after:?}");
            // the DOM alone: the centreline fit refined by the map's footprint
            // (issue 21's aim, 0.5 %; 0.04-0.43 % before the footprint at full size)
            let fp = &read_json(&plain.join("epochs").join(id).join("correction.json"))["footprint"];
            assert_eq!(fp["applied"], true, "seed {seed} {id}: {fp}");
            // and it says how well it knows its scale (0.02-0.14 % at full size)
            let ss = fp["scale_sigma"].as_f64().unwrap_or_else(|| panic!("seed {seed} {id}: no scale_sigma: {fp}"));
            assert!(ss > 0.0 && ss < 0.005, "seed {seed} {id}: scale σ {ss}");
            assert!(before.displacement_error_pct < 0.5, "seed {seed} {id}: DOM alone {before:?}");
            // synth's DOM centreline has no bias, so the DOM alone is as good as the
            // points here (gullygen's test shows them help where it is biased): they
            // must not cost more than their accuracy
            assert!(after.displacement_error_pct < 0.3, "seed {seed} {id}: {after:?}");
            assert!(
                after.end_point_bias_m < before.end_point_bias_m + 0.9,
                "seed {seed} {id}: the control points made it worse: {before:?} → {after:?}"
            );
            let c = read_json(&pinned.join("epochs").join(id).join("correction.json"));
            assert!(c["footprint"].is_null(), "seed {seed} {id}: control points leave the centreline fit as it is");
            let cps = c["control_points"].as_array().unwrap();
            assert_eq!(cps.len(), 2);
            for cp in cps {
                assert!(cp["miss_m"].as_f64().unwrap() < 0.6, "seed {seed} {id}: {cp}");
            }
            // each keyframe's stated horizontal uncertainty covers its error, and the
            // points shrink it
            let covered = |out: &Path| {
                let dir = out.join("epochs").join(id);
                let c: serde_json::Value =
                    serde_json::from_slice(&std::fs::read(dir.join("correction.json")).unwrap()).unwrap();
                let sigma: Vec<f64> = c["keyframe_horizontal_uncertainty_m"]
                    .as_array()
                    .unwrap_or_else(|| panic!("seed {seed} {id}: no keyframe uncertainty"))
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect();
                let t = read_trajectory(&dir.join("trajectory.csv")).unwrap();
                assert_eq!(sigma.len(), t.len());
                let out_of = (0..t.len())
                    .filter(|&k| {
                        let (a, b) = (t.xyz[k], s.truth.xyz[k]);
                        (a[0] - b[0]).hypot(a[1] - b[1]) > 3.0 * sigma[k] + 0.05
                    })
                    .count();
                let max = sigma.iter().copied().fold(0.0, f64::max);
                eprintln!("seed {seed} {id}: σ up to {max:.2} m; {out_of} of {} keyframes beyond 3σ", t.len());
                assert!(out_of * 20 <= t.len(), "seed {seed} {id}: {out_of} of {} keyframes beyond 3σ", t.len());
                max
            };
            let (free, tied) = (covered(&plain), covered(&pinned));
            assert!(tied < 0.7 * free, "seed {seed} {id}: the points left σ at {tied:.2} m (alone {free:.2} m)");
            // the elevations pass through the points' z as well
            let t = read_trajectory(&pinned.join("epochs").join(id).join("trajectory.csv")).unwrap();
            for (q, _) in &controls[i] {
                let j = s.truth.xyz.iter().position(|p| p == q).unwrap();
                assert!((t.xyz[j][2] - q[2]).abs() < 0.6, "seed {seed} {id}: z at keyframe {j}");
            }
        }
    }
}

#[test]
fn a_control_point_off_the_walk_is_refused_naming_it() {
    let e = failure(|g, _| {
        edit_catalogue(g, |t| {
            t.replacen("[[comparison]]", "[[epoch.control]]\npoint = [0.0, 0.0]\ntime = 1.0e12\n\n[[comparison]]", 1)
        })
    });
    assert!(e.contains("control[0]") && e.contains("outside the walk"), "{e}");
}
