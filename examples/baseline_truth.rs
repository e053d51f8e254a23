//! One epoch's deposit baseline (fitted alone) against the synthetic truth along a
//! chainage range: `cargo run --release --example baseline_truth -- SYNTH OUT EPOCH S0 S1`.
//! Prints the mean error (true bare surface − baseline) by zone and height, then the
//! wall lines per metre against the gully's (the true toe converted to the path's
//! offset as if path and gully ran parallel). `DUMP_S=S [SIDE=-1]` also lists that
//! metre's cells (offset, DEM height, true surface and bare heights, baseline height).
//! `TO=CMP_DIR` fits the walls on both epochs as `compare` does (the later one from
//! the comparison's `map_to_aligned.laz`); `BEDS=1` then lists both epochs' beds as
//! each is fitted alone (`compare` then moves the later one by its bed cells' change).
use ascdams::chainage::{Chainage, Locator};
use ascdams::change::deposits::{baselines, placed_cells};
use ascdams::cloud::PointCloud;
use ascdams::dem::{DemParams, build};
use ascdams::io::las::read_las;
use ascdams::synth::read_truth;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let truth = read_truth(std::path::Path::new(&a[1]).join("truth.json").as_path()).unwrap();
    let g = truth.options.gully_model();
    let dir = std::path::Path::new(&a[2]).join("epochs").join(&a[3]);
    let (s0, s1): (f64, f64) = (a[4].parse().unwrap(), a[5].parse().unwrap());
    let map = read_las(&dir.join("map_corrected.laz")).unwrap().cloud;
    let path = ascdams::pipeline::tables::read_path(&dir.join("trajectory_smoothed.csv")).unwrap();
    let dem = build(&PointCloud::from_xyz(map.xyz), &DemParams { cell_m: 0.5, fill_m: 1.0 });
    let ch = Chainage::new(&path);
    let loc = Locator::new(&ch);
    let cells = placed_cells(&dem.z, &loc);
    // with TO=DIR (a comparison's folder), the walls are fitted on both epochs, the
    // later one from its aligned map, as `compare` fits them
    let base = match std::env::var("TO") {
        Ok(cmp) => {
            let to = read_las(&std::path::Path::new(&cmp).join("map_to_aligned.laz")).unwrap().cloud;
            let to_dem = build(&PointCloud::from_xyz(to.xyz), &DemParams { cell_m: 0.5, fill_m: 1.0 });
            let to_cells = placed_cells(&to_dem.z, &loc);
            let (base, to_base) = baselines(&cells, Some(&to_cells), ch.length());
            if std::env::var("BEDS").is_ok() {
                for i in (s0 as usize)..=(s1 as usize) {
                    println!(
                        "bed {i}: from {:.2} to {:.2} (tilt {:.3})",
                        base.bed[i], to_base.bed[i], base.cross.tilt[i]
                    );
                }
            }
            if let Ok(d) = std::env::var("DUMP_S") {
                let d: f64 = d.parse().unwrap();
                let bed = base.bed[d as usize];
                let mut v: Vec<(f64, f64)> = to_cells
                    .iter()
                    .filter(|c| c.1 >= d && c.1 < d + 1.0 && c.2 < 0.0 && c.3 - bed > 5.0)
                    .map(|c| (c.2, c.3 - bed))
                    .collect();
                v.sort_by(|a, b| a.0.total_cmp(&b.0));
                println!("later epoch, n<0, over 5 m: {v:.2?}");
            }
            base
        }
        Err(_) => baselines(&cells, None, ch.length()).0,
    };
    let mut bins: std::collections::BTreeMap<(usize, i64), (f64, f64, usize)> = Default::default();
    for &(k, s, n, _z) in &cells {
        if s < s0 || s > s1 {
            continue;
        }
        let (x, y) = dem.z.centre(k % dem.z.width, k / dem.z.width);
        let (sg, _) = g.locate(x, y);
        let Some(fz) = g.floor_z(x, y, ascdams::synth::gully::Epoch::From) else { continue };
        let tb = fz - g.deposit_thickness(x, y, sg, false, ascdams::synth::gully::Epoch::From);
        let h = tb - g.bed_z(sg);
        if h > 8.0 {
            continue;
        }
        let (b, _) = base.at(s, n);
        let side = if n >= 0.0 { 0 } else { 1 };
        let zone = if n.abs() <= base.toe[side][s as usize] { 0 } else { 1 };
        let e = bins.entry((zone, h.floor() as i64)).or_default();
        e.0 += tb - b;
        e.1 += (tb - b).abs();
        e.2 += 1;
    }
    if let Ok(d) = std::env::var("DUMP_S") {
        let d: f64 = d.parse().unwrap();
        let mut v: Vec<(f64, f64, f64, f64)> = cells
            .iter()
            .filter(|c| {
                c.1 >= d && c.1 < d + 1.0 && c.2 * std::env::var("SIDE").map_or(1.0, |v| v.parse().unwrap()) > 0.0
            })
            .map(|&(k, _, n, z)| {
                let (x, y) = dem.z.centre(k % dem.z.width, k / dem.z.width);
                let fz = g.floor_z(x, y, ascdams::synth::gully::Epoch::From).unwrap_or(f64::NAN);
                let tb = fz - g.deposit_thickness(x, y, g.locate(x, y).0, false, ascdams::synth::gully::Epoch::From);
                let bed = base.bed[d as usize];
                (n, z - bed, fz - bed, tb - bed)
            })
            .collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (n, h, surface, tb) in v {
            let (b, _) = base.at(d + 0.5, n);
            println!(
                "n {n:6.2}  dem h {h:6.2}  true surface h {surface:6.2}  true base h {tb:6.2}  baseline h {:6.2}",
                b - base.bed[d as usize]
            );
        }
    }
    println!("zone (0 bed, 1 wall) | true height above bed | cells | mean (true base - baseline) | mean |err|");
    for ((zone, h), (sum, abs, n)) in bins {
        println!("{zone} {h:3} {n:7} {:7.3} {:7.3}", sum / n as f64, abs / n as f64);
    }
    println!("   s   side  toe  slope | true toe slope  (bed: fit / true)");
    for i in (s0 as usize)..=(s1 as usize) {
        // the metre's middle, where its bed is
        let p = ch.at(i as f64 + 0.5);
        let (sg, ng) = g.locate(p[0], p[1]);
        for side in 0..2 {
            let sgn = if side == 0 { 1.0 } else { -1.0 };
            let w = g.half_width_at(sg, sgn);
            let toe_true = w - sgn * ng;
            let slope_true = 1.0 / g.wall_angle_at(sg, sgn).tan();
            println!(
                "{i:5} {:>5} {:6.2} {:5.2} | {:6.2} {:5.2}   {:8.2} {:8.2}",
                if side == 0 { "left" } else { "right" },
                base.toe[side][i],
                base.slope[side][i],
                toe_true,
                slope_true,
                base.bed[i],
                g.bed_z(sg)
            );
        }
    }
}
