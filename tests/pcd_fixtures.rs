//! PCD files written by PCL itself (tests/data/pcd/make_fixtures.sh) read to the
//! values they were made from, in all three encodings.

use ascdams::io::pcd::{PcdEncoding, read_pcd};
use ascdams::io::trajectory::read_trajectory;
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/pcd").join(name)
}

struct Expected {
    x: f32,
    y: f32,
    z: f32,
    intensity: f32,
    rgb: [u16; 3],
    normal: [f32; 3],
    ring: u64,
    label: u64,
    offset: i64,
    big: i64,
    small: i64,
    word: i64,
    bigu: u64,
    time: f64,
}

fn expected(i: usize) -> Expected {
    let f = i as f64;
    let (r, g, b) = ((i * 20) % 256, 255 - i * 7, 17 * (i % 15));
    Expected {
        x: (452000.25 + f * 1.5) as f32,
        y: (-3.125 * f) as f32,
        z: (1600.0 + 0.5 * f) as f32,
        intensity: (i * 10) as f32,
        rgb: [r as u16 * 257, g as u16 * 257, b as u16 * 257],
        normal: [(0.1 * f) as f32, (-0.2 * f) as f32, 1.0],
        ring: (i % 16) as u64,
        label: 200 + i as u64,
        offset: -1000 + i as i64 * 250,
        big: (1i64 << 40) + i as i64,
        small: -5 + i as i64,
        word: -30000 + i as i64,
        bigu: (1u64 << 33) + i as u64,
        time: 1676012345.123456 + f * 0.1,
    }
}

#[test]
fn pcl_ascii_binary_and_compressed_read_to_the_same_values() {
    for (name, enc, time_tol) in [
        ("source_ascii.pcd", PcdEncoding::Ascii, 1e-6),
        // PCL's ASCII writer keeps 12 significant digits: times to 10 ms
        ("pcl_ascii.pcd", PcdEncoding::Ascii, 0.006),
        ("pcl_binary.pcd", PcdEncoding::Binary, 1e-6),
        ("pcl_binary_compressed.pcd", PcdEncoding::BinaryCompressed, 1e-6),
    ] {
        let path = fixture(name);
        let pcd = read_pcd(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(pcd.encoding, enc, "{name}");
        assert_eq!(pcd.points, 12);
        assert!(pcd.field("_").is_none(), "{name}: padding must be skipped");
        let col = |n: &str| pcd.column_f64(n).unwrap_or_else(|| panic!("{name}: no {n}"));
        let normal = pcd.field("normal").unwrap();
        assert_eq!(normal.count, 3);
        let cloud = pcd.to_cloud(&path).unwrap();
        for i in 0..12 {
            let e = expected(i);
            assert_eq!(col("x")[i] as f32, e.x, "{name} x[{i}]");
            assert_eq!(col("y")[i] as f32, e.y);
            assert_eq!(col("z")[i] as f32, e.z);
            assert_eq!(col("intensity")[i] as f32, e.intensity);
            assert_eq!(cloud.rgb.as_ref().unwrap()[i], e.rgb, "{name} rgb[{i}]");
            for k in 0..3 {
                let v = match &normal.values {
                    ascdams::io::pcd::PcdValues::F4(v) => v[i * 3 + k],
                    other => panic!("normal stored as {other:?}"),
                };
                assert!((v - e.normal[k]).abs() < 1e-6, "{name} normal[{i}][{k}] {v}");
            }
            assert_eq!(col("ring")[i] as u64, e.ring);
            assert_eq!(col("label")[i] as u64, e.label);
            assert_eq!(col("offset")[i] as i64, e.offset);
            assert_eq!(col("big")[i] as i64, e.big);
            assert_eq!(col("small")[i] as i64, e.small);
            assert_eq!(col("word")[i] as i64, e.word);
            assert_eq!(col("bigu")[i] as u64, e.bigu);
            assert!((col("time")[i] - e.time).abs() < time_tol, "{name} time[{i}] {}", col("time")[i]);
            assert!((cloud.time.as_ref().unwrap()[i] - e.time).abs() < time_tol);
            assert_eq!(cloud.xyz[i][0], e.x as f64);
        }
    }
}

#[test]
fn lio_sam_transformations_keep_microsecond_times() {
    let path = fixture("lio_transformations.pcd");
    let pcd = read_pcd(&path).unwrap();
    let names: Vec<_> = pcd.fields.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, ["x", "y", "z", "intensity", "roll", "pitch", "yaw", "time"]);
    let rec: usize = pcd.fields.iter().map(|f| f.ty.size() * f.count).sum();
    assert_eq!(rec, 36, "LIO-SAM's PointTypePose is 36 bytes on disk");
    let t = read_trajectory(&path).unwrap();
    assert_eq!(t.len(), 20);
    let times = t.time.unwrap();
    for (i, ti) in times.iter().enumerate() {
        let want = 1676012345.0 + i as f64 * 1.000001 + 0.000007;
        assert!((ti - want).abs() < 0.5e-6, "time[{i}] {ti} vs {want}");
        assert_eq!(t.xyz[i][0], (i as f64 * 0.75) as f32 as f64);
    }
}
