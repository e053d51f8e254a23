//! What the tool writes opens in the tools users have: laspy (PyPI `laspy` with
//! `lazrs`) for LAS/LAZ and `gdalinfo` (Debian `gdal-bin`) for rasters. CI
//! installs both; a missing tool fails the test with the command to install it.

mod common;

use ascdams::PointCloud;
use ascdams::io::las::{LasWriteOptions, read_las, write_las};
use ascdams::io::raster::{crs_wkt, write_ascii_grid, write_geotiff};
use ascdams::raster::Grid;
use std::path::Path;
use std::process::Command;

fn utm_cloud(n: usize) -> PointCloud {
    let mut c = PointCloud::from_xyz(
        (0..n)
            .map(|i| {
                let t = i as f64;
                // sub-millimetre parts everywhere, around E 452000 N 3430000
                [452_000.0 + t * 0.173_219_7, 3_430_000.0 + (t * 0.01).sin() * 400.0 + 0.000_4, 1600.0 + t * 0.013_3]
            })
            .collect(),
    );
    c.rgb =
        Some((0..n).map(|i| [(i * 331 % 65536) as u16, (i * 7 % 256) as u16, (65535 - i % 65536) as u16]).collect());
    c.intensity = Some((0..n).map(|i| (i * 17 % 65536) as u16).collect());
    c.time = Some((0..n).map(|i| 1_676_012_345.0 + i as f64 * 0.000_25).collect());
    c
}

fn laspy_dump(path: &Path) -> serde_json::Value {
    let script = r#"
import json, sys, laspy
las = laspy.read(sys.argv[1])
h = las.header
wkt = [v for v in h.vlrs if v.record_id == 2112]
out = {
    "n": int(h.point_count),
    "format": int(h.point_format.id),
    "version": str(h.version),
    "x": [float(v) for v in las.x], "y": [float(v) for v in las.y], "z": [float(v) for v in las.z],
    "wkt_bit": bool(h.global_encoding.wkt),
    "wkt": wkt[0].string if wkt else None,
}
dims = set(las.point_format.dimension_names)
if "red" in dims:
    out["rgb"] = [[int(r), int(g), int(b)] for r, g, b in zip(las.red, las.green, las.blue)]
print(json.dumps(out))
"#;
    let out = common::python().arg("-c").arg(script).arg(path).output().expect("python3");
    assert!(
        out.status.success(),
        "laspy could not read {}: {}\n(install it with `pip install laspy lazrs`)",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn las_and_laz_round_trip_in_every_point_format_and_laspy_agrees() {
    let dir = tempfile::tempdir().unwrap();
    let cloud = utm_cloud(3000);
    let wkt = crs_wkt("EPSG:32648").unwrap();
    for format in [0u8, 1, 2, 3, 6, 7, 8] {
        for ext in ["las", "laz"] {
            let path = dir.path().join(format!("f{format}.{ext}"));
            let opts = LasWriteOptions { point_format: Some(format), crs_wkt: Some(wkt.clone()) };
            write_las(&path, &cloud, &opts).unwrap();

            let back = read_las(&path).unwrap();
            assert_eq!(back.point_format, format);
            assert_eq!(back.cloud.len(), cloud.len());
            let has_rgb = matches!(format, 2 | 3 | 7 | 8);
            for (a, b) in cloud.xyz.iter().zip(&back.cloud.xyz) {
                for k in 0..3 {
                    assert!((a[k] - b[k]).abs() <= 0.000_5 + 1e-9, "format {format} {ext}: {a:?} vs {b:?}");
                }
            }
            if has_rgb {
                assert_eq!(back.cloud.rgb, cloud.rgb, "format {format} {ext}: RGB must be exact");
            }
            assert_eq!(back.cloud.intensity, cloud.intensity);

            let py = laspy_dump(&path);
            assert_eq!(py["n"], 3000);
            assert_eq!(py["format"], format as u64);
            assert_eq!(py["version"], "1.4");
            assert_eq!(py["wkt_bit"], true, "global encoding must flag the WKT CRS");
            assert!(py["wkt"].as_str().unwrap().contains("UTM zone 48N"), "{}", py["wkt"]);
            for (i, p) in cloud.xyz.iter().enumerate() {
                for (k, axis) in ["x", "y", "z"].iter().enumerate() {
                    let v = py[axis][i].as_f64().unwrap();
                    assert!((v - p[k]).abs() <= 0.000_5 + 1e-9, "laspy {axis}[{i}] {v} vs {}", p[k]);
                }
            }
            if has_rgb {
                let rgb: Vec<[u16; 3]> = serde_json::from_value(py["rgb"].clone()).unwrap();
                assert_eq!(&rgb, cloud.rgb.as_ref().unwrap(), "laspy sees the same colours");
            }
        }
    }
}

/// A LAZ file another tool wrote (laspy with lazrs: its own chunks, an Extra Bytes
/// dimension of its own) reads as laspy reads it, chunk boundaries and the partial
/// last chunk included, in a point format with layers (7) and one without (3).
#[test]
fn laz_written_by_laspy_reads_as_laspy_reads_it() {
    let dir = tempfile::tempdir().unwrap();
    let script = r#"
import sys, numpy as np, laspy
n, fmt, path = 123457, int(sys.argv[2]), sys.argv[1]
h = laspy.LasHeader(point_format=fmt, version="1.4" if fmt >= 6 else "1.2")
h.scales = [0.001, 0.001, 0.001]
h.offsets = [452000.0, 3430000.0, 1000.0]
h.add_extra_dim(laspy.ExtraBytesParams(name="reflectance", type=np.float32))
las = laspy.LasData(h)
i = np.arange(n)
las.x = 452000.0 + i * 0.0137
las.y = 3430000.0 + np.sin(i * 0.001) * 50.0
las.z = 1600.0 + (i % 977) * 0.011
las.intensity = (i * 13) % 65536
las.gps_time = 1.7e9 + i * 1e-4
las.red, las.green, las.blue = (i * 3) % 65536, (i * 5) % 65536, (i * 7) % 65536
las.reflectance = (i % 1000) * 0.25 - 40.0
las.write(path, laz_backend=laspy.LazBackend.LazrsParallel)
"#;
    for format in [7u8, 3] {
        let path = dir.path().join(format!("laspy{format}.laz"));
        let out = common::python().arg("-c").arg(script).arg(&path).arg(format.to_string()).output().expect("python3");
        assert!(
            out.status.success(),
            "laspy could not write {}: {}",
            path.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        let c = read_las(&path).unwrap().cloud;
        let n = 123_457;
        assert_eq!(c.len(), n, "format {format}");
        let (xyz, rgb, t) = (&c.xyz, c.rgb.as_ref().unwrap(), c.time.as_ref().unwrap());
        let (int, refl) = (c.intensity.as_ref().unwrap(), &c.scalars["reflectance"]);
        for i in [0, 1, 49_999, 50_000, 50_001, 99_999, 100_000, n - 1] {
            let f = i as f64;
            let want =
                [452_000.0 + f * 0.0137, 3_430_000.0 + (f * 0.001).sin() * 50.0, 1600.0 + (i % 977) as f64 * 0.011];
            for k in 0..3 {
                assert!((xyz[i][k] - want[k]).abs() <= 0.000_5 + 1e-9, "format {format} point {i}: {:?}", xyz[i]);
            }
            assert_eq!(int[i] as usize, i * 13 % 65536, "format {format} point {i}");
            assert_eq!(rgb[i], [(i * 3 % 65536) as u16, (i * 5 % 65536) as u16, (i * 7 % 65536) as u16]);
            assert!((t[i] - (1.7e9 + f * 1e-4)).abs() < 1e-6, "format {format} point {i}: time {}", t[i]);
            assert_eq!(refl[i], (i % 1000) as f64 * 0.25 - 40.0, "format {format} point {i}");
        }
    }
}

fn gdalinfo(path: &Path) -> serde_json::Value {
    let out = Command::new("gdalinfo")
        .arg("-json")
        .arg(path)
        .output()
        .unwrap_or_else(|e| panic!("gdalinfo not runnable ({e}): install it with `apt-get install gdal-bin`"));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn geotiff_and_ascii_grid_show_crs_geotransform_and_nodata_in_gdalinfo() {
    let dir = tempfile::tempdir().unwrap();
    let mut g = Grid::new(40, 30, 452_000.0, 3_430_015.0, 0.5, -9999.0);
    for (i, v) in g.data.iter_mut().enumerate() {
        if i % 4 != 0 {
            *v = 1600.0 + (i as f32) * 0.01;
        }
    }
    let wkt = crs_wkt("EPSG:32648").unwrap();
    let tif = dir.path().join("dem.tif");
    let asc = dir.path().join("dem.asc");
    write_geotiff(&tif, &g, &wkt).unwrap();
    write_ascii_grid(&asc, &g, &wkt).unwrap();
    for (path, driver) in [(&tif, "GTiff"), (&asc, "AAIGrid")] {
        let info = gdalinfo(path);
        assert_eq!(info["driverShortName"], driver);
        assert_eq!(info["size"], serde_json::json!([40, 30]));
        let gt: Vec<f64> = serde_json::from_value(info["geoTransform"].clone()).unwrap();
        let want = [452_000.0, 0.5, 0.0, 3_430_015.0, 0.0, -0.5];
        for k in 0..6 {
            assert!((gt[k] - want[k]).abs() < 1e-6, "{driver} geotransform {gt:?}");
        }
        let crs = info["coordinateSystem"]["wkt"].as_str().unwrap_or("");
        assert!(crs.contains("UTM zone 48N"), "{driver}: CRS missing: {crs}");
        let band = &info["bands"][0];
        assert_eq!(band["noDataValue"].as_f64(), Some(-9999.0), "{driver}");
        assert_eq!(band["type"], "Float32", "{driver}");
    }
}
