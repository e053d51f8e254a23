//! Splits a comparison's DoD volumes by what the synthetic truth says happened in
//! each counted cell, and the DoD's mean error and raw sum by true change and place:
//! `cargo run --release --example dod_truth -- SYNTH_DIR CMP_DIR`.
use ascdams::io::raster::read_grid;
use ascdams::synth::gully::Epoch;
use ascdams::synth::read_truth;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let truth = read_truth(std::path::Path::new(&args[1]).join("truth.json").as_path()).unwrap();
    let g = truth.options.gully_model();
    let dir = std::path::Path::new(&args[2]);
    let (dod, _) = read_grid(&dir.join("dod.tif")).unwrap();
    let (lod, _) = read_grid(&dir.join("dod_lod.tif")).unwrap();
    let a = dod.cell_m * dod.cell_m;
    // FROM_DEM=path: the reference epoch's dem.tif, to split each error into the
    // reference's and the later epoch's
    let from_dem = std::env::var("FROM_DEM").ok().map(|p| read_grid(std::path::Path::new(&p)).unwrap().0);
    // by class and place: (Σ from error, cells)
    let mut ferr = [[[0.0f64; 2]; 3]; 3];
    // true deposition on the bed by thickness (< 0.3, < 0.8, < 1.5 m, more) and by the
    // later surface's slope (< 10°, < 20°, < 30°, more): (Σ error, cells)
    let mut by_td = [[0.0f64; 2]; 4];
    let mut by_slope = [[0.0f64; 2]; 4];
    let mut by_station: std::collections::BTreeMap<i64, [f64; 3]> = Default::default();
    // unchanged bed and walls by 25 m: (Σ error bed, cells, Σ error wall, cells)
    let mut still: std::collections::BTreeMap<i64, [f64; 4]> = Default::default();
    // (counted erosion, counted deposition) split by true change: none, true erosion, true deposition
    let mut tab = [[0.0f64; 2]; 3];
    // (Σ error, cells, Σ dz·a, Σ true dz·a) by class and place (bed, wall 0-3 m, higher)
    let mut err = [[[0.0f64; 4]; 3]; 3];
    let (mut true_ero, mut true_dep) = (0.0, 0.0);
    let mut fp: std::collections::BTreeMap<String, f64> = Default::default();
    for r in 0..dod.height {
        for c in 0..dod.width {
            let v = dod.get(c, r);
            if dod.is_nodata(v) {
                continue;
            }
            let (x, y) = dod.centre(c, r);
            let (Some(f), Some(t)) = (g.floor_z(x, y, Epoch::From), g.floor_z(x, y, Epoch::To)) else { continue };
            let td = t - f;
            if td > 0.0 {
                true_dep += td * a
            } else {
                true_ero -= td * a
            }
            let class = if td.abs() < 0.05 {
                0
            } else if td < 0.0 {
                1
            } else {
                2
            };
            let l = lod.get(c, r) as f64;
            let d = v as f64;
            {
                let (st, _) = g.locate(x, y);
                let h = f - g.bed_z(st);
                let reach = (st / 25.0).floor() as i64 * 25;
                let place = if h < 0.3 {
                    0
                } else if h < 3.0 {
                    1
                } else {
                    2
                };
                if let Some(fd) = &from_dem {
                    let (fc, fr) = (((x - fd.x0) / fd.cell_m).floor(), ((fd.y0 - y) / fd.cell_m).floor());
                    if fc >= 0.0 && fr >= 0.0 && (fc as usize) < fd.width && (fr as usize) < fd.height {
                        let fv = fd.get(fc as usize, fr as usize);
                        if !fd.is_nodata(fv) {
                            ferr[class][place][0] += fv as f64 - f;
                            ferr[class][place][1] += 1.0;
                        }
                    }
                }
                if class == 0 {
                    let e = still.entry(reach).or_default();
                    let k = if place == 0 { 0 } else { 2 };
                    e[k] += d - td;
                    e[k + 1] += 1.0;
                }
                if class == 2 && place == 0 {
                    let k = [0.3, 0.8, 1.5].iter().filter(|&&b| td >= b).count();
                    let e = by_station.entry(reach).or_default();
                    e[0] += d - td;
                    e[1] += 1.0;
                    e[2] += td;
                    by_td[k][0] += d - td;
                    by_td[k][1] += 1.0;
                    let h = 0.25;
                    let z = |dx: f64, dy: f64| g.floor_z(x + dx, y + dy, Epoch::To);
                    if let (Some(a1), Some(a2), Some(b1), Some(b2)) = (z(h, 0.0), z(-h, 0.0), z(0.0, h), z(0.0, -h)) {
                        let sl = (((a1 - a2) / (2.0 * h)).powi(2) + ((b1 - b2) / (2.0 * h)).powi(2))
                            .sqrt()
                            .atan()
                            .to_degrees();
                        let k = [10.0, 20.0, 30.0].iter().filter(|&&b| sl >= b).count();
                        by_slope[k][0] += d - td;
                        by_slope[k][1] += 1.0;
                    }
                }
                let e = &mut err[class][place];
                e[0] += d - td;
                e[1] += 1.0;
                e[2] += d * a;
                e[3] += td * a;
            }
            if class == 0 && d.abs() > l {
                let (st, n) = g.locate(x, y);
                let h = f - g.bed_z(st);
                let key = if h < 0.3 {
                    "bed"
                } else if h < 3.0 {
                    "wall 0-3 m"
                } else if h < 10.0 {
                    "wall 3-10 m"
                } else {
                    "wall >10 m"
                };
                let notch =
                    g.notch_at(st, n.signum(), Epoch::To).0 > 0.0 || g.notch_at(st, n.signum(), Epoch::From).0 > 0.0;
                let key = format!("{key}{}", if notch { " (notch reach)" } else { "" });
                *fp.entry(key).or_insert(0.0) += d.abs() * a;
            }
            if d > l {
                tab[class][1] += d * a;
            } else if d < -l {
                tab[class][0] -= d * a;
            }
        }
    }
    println!("true change over compared cells: erosion {true_ero:.1} m³, deposition {true_dep:.1} m³");
    println!("false positives by place: {fp:?}");
    for (name, row) in ["no true change", "true erosion", "true deposition"].iter().zip(err) {
        for (place, e) in ["bed", "wall 0-3 m", "wall > 3 m"].iter().zip(row) {
            println!(
                "{name:16} {place:11}: {:6} cells, mean error {:+.4} m, raw sum {:+8.1} m³ (true {:+8.1})",
                e[1],
                e[0] / e[1].max(1.0),
                e[2],
                e[3]
            );
        }
    }
    for (name, b) in [("thickness <0.3/<0.8/<1.5/more", by_td), ("slope <10/<20/<30/more", by_slope)] {
        let cells: Vec<String> =
            b.iter().map(|e| format!("{:+.4} m x {} ({:+.1} m3)", e[0] / e[1].max(1.0), e[1], e[0] * a)).collect();
        println!("true deposition on the bed by {name}: {}", cells.join(", "));
    }
    for (st, e) in &by_station {
        println!(
            "true deposition on the bed at {st} m: {:+.4} m x {} ({:+.1} m3), mean thickness {:.2} m",
            e[0] / e[1],
            e[1],
            e[0] * a,
            e[2] / e[1]
        );
    }
    for (st, e) in &still {
        println!(
            "unchanged at {st} m: bed {:+.4} m x {}, walls {:+.4} m x {}",
            e[0] / e[1].max(1.0),
            e[1],
            e[2] / e[3].max(1.0),
            e[3]
        );
    }
    if from_dem.is_some() {
        for (name, row) in ["no true change", "true erosion", "true deposition"].iter().zip(ferr) {
            for (place, e) in ["bed", "wall 0-3 m", "wall > 3 m"].iter().zip(row) {
                println!("{name:16} {place:11}: reference DEM's mean error {:+.4} m", e[0] / e[1].max(1.0));
            }
        }
    }
    for (name, row) in ["no true change", "true erosion", "true deposition"].iter().zip(tab) {
        println!("{name:16}: counted erosion {:8.1} m³, counted deposition {:8.1} m³", row[0], row[1]);
    }
}
