//! The rest of `process` against the synthetic truth: WEVG brings points closer to
//! the true surface, colouring takes the true colours, the DEM follows the true
//! floor (and not the overhangs), and the products open as they should.

mod common;

use ascdams::io::las::read_las;
use ascdams::io::raster::read_grid;
use ascdams::synth::gully::Epoch;
use ascdams::synth::{DriftModel, SynthOptions, generate};
use common::bin;
use kiddo::{ImmutableKdTree, SquaredEuclidean};

#[test]
fn smoothing_colouring_and_dem_against_truth() {
    let dir = tempfile::tempdir().unwrap();
    // the default density: below it, the floor under a 2.5 m notch gets too few returns
    let mut opts = SynthOptions::default().with_drift_model(DriftModel::Similarity);
    opts.epochs[1].survey.points = 20_000;
    // the vertical reference from the end elevation, so what remains in the
    // corrected map is the survey's noise (what WEVG is for), not a weather bias
    opts.barometer = false;
    opts.end_point = ascdams::synth::EndPointMode::Xyz;
    let g = generate(&dir.path().join("in"), &opts, &|_| {}).unwrap();
    let out = dir.path().join("out");
    let o = bin()
        .args(["process", "--quiet", "--epoch", "2023-02"])
        .arg(&g.catalogue)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ep = out.join("epochs/2023-02");
    let gully = &g.gully;
    let survey = &g.surveys[0];

    // WEVG: RMS distance to the true surface, before and after, on a sample
    let corrected = read_las(&ep.join("map_corrected.laz")).unwrap().cloud;
    let smoothed = read_las(&ep.join("map_smoothed.laz")).unwrap();
    assert_eq!(smoothed.cloud.len(), corrected.len(), "one output point per input point");
    assert!(smoothed.crs_wkt.unwrap().contains("UTM zone 48N"));
    let rms = |pts: &[[f64; 3]]| {
        let d: Vec<f64> = pts.iter().step_by(37).map(|p| gully.distance_to_surface(*p, Epoch::From)).collect();
        (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt()
    };
    let (before, after) = (rms(&corrected.xyz), rms(&smoothed.cloud.xyz));
    eprintln!(
        "RMS distance to the true surface: true points {:.3} m, corrected {before:.3} m, smoothed {after:.3} m",
        rms(&survey.true_points)
    );
    let med = |pts: &[[f64; 3]]| {
        let mut d: Vec<f64> = pts.iter().step_by(37).map(|p| gully.distance_to_surface(*p, Epoch::From)).collect();
        d.sort_by(f64::total_cmp);
        (d[d.len() / 2], d[d.len() * 9 / 10])
    };
    eprintln!(
        "median/p90: true {:?} corrected {:?} smoothed {:?}",
        med(&survey.true_points),
        med(&corrected.xyz),
        med(&smoothed.cloud.xyz)
    );
    assert!(after < 0.6 * before, "WEVG must lower the RMS distance by 40 %: {before} -> {after}");

    // colouring: every uncoloured point left has no coloured point within reach,
    // and recoloured points carry the true colour of their surface
    let rgb = smoothed.cloud.rgb.as_ref().unwrap();
    let before_rgb = corrected.rgb.as_ref().unwrap();
    let coloured: Vec<[f64; 3]> =
        (0..rgb.len()).filter(|&i| before_rgb[i] != [0, 0, 0]).map(|i| smoothed.cloud.xyz[i]).collect();
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&coloured).unwrap();
    let reach = ascdams::params::Params::default().colour_max_distance_m;
    let (mut recoloured, mut close) = (0usize, 0usize);
    for i in 0..rgb.len() {
        if before_rgb[i] != [0, 0, 0] {
            continue;
        }
        let nearest =
            tree.query(&smoothed.cloud.xyz[i]).nearest_one::<SquaredEuclidean<f64>>().execute().distance.sqrt();
        if rgb[i] == [0, 0, 0] {
            // (read back at 1 mm: a neighbour right at the reach may land either side)
            assert!(
                nearest > reach - 0.005,
                "point {i} has a coloured neighbour {nearest} m away but stayed uncoloured"
            );
        } else {
            recoloured += 1;
            let t = survey.true_colour[i];
            if (0..3).all(|k| ((rgb[i][k] / 257) as i32 - t[k] as i32).abs() <= 30) {
                close += 1;
            }
        }
    }
    let frac = close as f64 / recoloured as f64;
    eprintln!("recoloured {recoloured} points, {:.1} % within 30 of the true colour", 100.0 * frac);
    assert!(recoloured > 10_000 && frac > 0.85, "{recoloured} recoloured, {frac}");

    // DEM: aligned, follows the true floor, and takes the floor under overhangs
    let (dem, wkt) = read_grid(&ep.join("dem.tif")).unwrap();
    assert!(wkt.unwrap().contains("UTM zone 48N"));
    assert_eq!((dem.x0 / dem.cell_m).fract(), 0.0, "origin on a whole multiple of the cell");
    let (mut se, mut n, mut notch_cells, mut notch_bad) = (0.0, 0usize, 0usize, 0usize);
    let u = gully.undercuts[0];
    for r in 0..dem.height {
        for c in 0..dem.width {
            let v = dem.get(c, r);
            if dem.is_nodata(v) {
                continue;
            }
            let (x, y) = dem.centre(c, r);
            let Some(t) = gully.floor_z(x, y, Epoch::From) else { continue };
            let (s, off) = gully.locate(x, y);
            // the channel: bed and notch floor, away from the ends and pools
            let w = gully.half_width_at(s, off.signum());
            let (notch, _) = gully.notch_at(s, off.signum(), Epoch::From);
            if s < 10.0 || gully.is_pool(s) || off.abs() > w + notch {
                continue;
            }
            se += (v as f64 - t).powi(2);
            n += 1;
            if off.signum() == u.side && off.abs() > w + 0.5 && notch > 1.0 && s > u.s0 && s < u.s1 {
                notch_cells += 1;
                if (v as f64 - t).abs() > 0.5 {
                    notch_bad += 1;
                }
            }
        }
    }
    let rmse = (se / n as f64).sqrt();
    eprintln!(
        "DEM RMSE against the true floor over {n} channel cells: {rmse:.3} m; {notch_bad} of {notch_cells} cells under the overhang off by > 0.5 m"
    );
    assert!(rmse < 0.15, "DEM RMSE {rmse}");
    assert!(
        notch_cells > 20 && notch_bad * 20 <= notch_cells,
        "{notch_bad} of {notch_cells} notch cells took the overhang"
    );
    for f in ["dem.asc", "dem.prj", "hillshade.png", "correction.png"] {
        assert!(ep.join(f).exists(), "{f}");
    }
    sections_against_truth(&ep, gully, &g.truth.typical_stations_m);
    grass_reads_the_dem(&ep);
}

/// GRASS (Debian `grass-core`, as r.avaflow runs in it) builds a location from
/// `dem.tif`, imports it with `r.in.gdal`, and `r.univar` agrees with `epoch.json`.
fn grass_reads_the_dem(ep: &std::path::Path) {
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ep.join("epoch.json")).unwrap()).unwrap();
    common::grass_agrees(&ep.join("dem.tif"), &summary["dem"]);
}

/// A station row of `section_stations.csv`.
#[derive(Debug, serde::Deserialize)]
struct StationRow {
    station_m: f64,
    x: f64,
    y: f64,
    axis_x: f64,
    axis_y: f64,
    named: bool,
    bed_width_m: Option<f64>,
    area_level_m: Option<f64>,
    area_m2: Option<f64>,
    bed_z_m: Option<f64>,
}

/// Cross sections: at stations clear of deposits, boulders, notches and pools, the
/// reconstructed area and bed width against the true surface cut by the same plane.
fn sections_against_truth(ep: &std::path::Path, gully: &ascdams::synth::gully::Gully, typical: &[f64]) {
    let rows: Vec<StationRow> =
        csv::Reader::from_path(ep.join("section_stations.csv")).unwrap().deserialize().map(|r| r.unwrap()).collect();
    assert!(rows.len() > 100, "a station every 10 m of a 1-km path: {}", rows.len());
    for s in typical {
        let r = rows.iter().find(|r| (r.station_m - s).abs() < 0.06).expect("a typical station is cut");
        assert!(r.named);
        assert!(ep.join(format!("section_{:.1}.png", r.station_m)).exists());
    }
    let points = std::fs::read_to_string(ep.join("sections.csv")).unwrap();
    assert!(points.starts_with("station_m,kind,x,y,offset_m,z_m\n"));
    assert!(points.contains(",raw,") && points.contains(",reconstructed,"));

    let (mut checked, mut worst_area, mut worst_width) = (0, 0.0f64, 0.0f64);
    for r in &rows {
        let on = |o: f64, along: f64| [r.x + o * r.axis_x + along * r.axis_y, r.y + o * r.axis_y - along * r.axis_x];
        let (s, _) = gully.locate(r.x, r.y);
        let clear = s > 15.0
            && s < gully.length() - 15.0
            && !gully.undercuts.iter().any(|u| s > u.s0 - 10.0 && s < u.s1 + 10.0)
            && !gully.pools.iter().any(|&(a, b)| s > a - 5.0 && s < b + 5.0)
            && (-160..=160).all(|k| {
                [-1.5, 0.0, 1.5].iter().all(|&along| {
                    let [x, y] = on(k as f64 * 0.25, along);
                    let (s, _) = gully.locate(x, y);
                    gully.boulder_z(x, y) == 0.0 && gully.deposit_thickness(x, y, s, true, Epoch::From) == 0.0
                })
            });
        if !clear {
            continue;
        }
        // the true surface along the plane, and its bed (the floor inside the wall feet)
        let step = 0.02;
        let line: Vec<(f64, f64, bool)> = (-3000..=3000)
            .filter_map(|k| {
                let o = k as f64 * step;
                let [x, y] = on(o, 0.0);
                let (s, n) = gully.locate(x, y);
                let z = gully.floor_z(x, y, Epoch::From)?;
                Some((o, z, n.abs() < gully.half_width_at(s, n.signum())))
            })
            .collect();
        let mut bed: Vec<f64> = line.iter().filter(|l| l.2).map(|l| l.1).collect();
        bed.sort_by(f64::total_cmp);
        let bed_z = bed[bed.len() / 2];
        let level = bed_z + 5.0;
        let true_area: f64 = line.iter().map(|l| (level - l.1).max(0.0) * step).sum();
        let feet: Vec<f64> = line.iter().filter(|l| l.2).map(|l| l.0).collect();
        let true_width = feet.last().unwrap() - feet[0] + step;
        let (area, width) = (r.area_m2.unwrap(), r.bed_width_m.unwrap());
        // the tool's level is its own bed + 5 m: compare like with like
        assert!((r.area_level_m.unwrap() - r.bed_z_m.unwrap() - 5.0).abs() < 1e-9);
        let area_err = (area - true_area) / true_area;
        let width_err = width - true_width;
        eprintln!(
            "station {:6.1}: area {area:7.2} m² vs {true_area:7.2} ({:+.2} %), bed width {width:6.2} vs {true_width:6.2} m ({width_err:+.2}), bed z {:+.3} m",
            r.station_m,
            100.0 * area_err,
            r.bed_z_m.unwrap() - bed_z
        );
        worst_area = worst_area.max(area_err.abs());
        worst_width = worst_width.max(width_err.abs());
        checked += 1;
    }
    eprintln!(
        "{checked} clear sections: worst area error {:.2} %, worst bed width error {worst_width:.2} m",
        100.0 * worst_area
    );
    assert!(checked >= 10, "only {checked} clear sections to check");
    assert!(worst_area < 0.03, "section area off by {:.2} %", 100.0 * worst_area);
    assert!(worst_width < 0.3, "bed width off by {worst_width:.2} m");
}
