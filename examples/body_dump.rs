//! A comparison's deposit baseline and bodies looked at metre by metre, to see why a
//! body is there: `cargo run --release --example body_dump -- EPOCH_DIR CMP_DIR S0 S1 SIDE`.
//! EPOCH_DIR is the reference epoch's output folder, CMP_DIR the comparison's; the
//! baseline is fitted as `compare` fits it (the reference's `map_corrected.laz` and
//! `trajectory_smoothed.csv`, the later epoch's `map_to_aligned.laz`). Prints, per metre
//! S0..=S1 on SIDE (1 left, -1 right), the bed, the wall line and the wall with its
//! foot (height@offset); `CELLS=1` adds each cell's offset, height above the bed,
//! baseline and thickness (`LATER=1`: the later epoch's cells against the reference's
//! baseline); `BODY=S` instead lists the reference epoch's bodies within
//! 5 m of station S, metre by metre (volume, cells, offsets), `LATER=1` the later's.
use ascdams::chainage::{Chainage, Locator};
use ascdams::change::deposits::{DepositParams, baselines, bodies_of_pair, placed_cells};
use ascdams::cloud::PointCloud;
use ascdams::dem::{DemParams, build};
use ascdams::io::las::read_las;
use ascdams::params::Params;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 6 {
        eprintln!("usage: body_dump EPOCH_DIR CMP_DIR S0 S1 SIDE");
        std::process::exit(2);
    }
    let (dir, cmp) = (std::path::Path::new(&a[1]), std::path::Path::new(&a[2]));
    let (s0, s1): (f64, f64) = (a[3].parse().unwrap(), a[4].parse().unwrap());
    let sign: f64 = a[5].parse().unwrap();
    let p = Params::default();
    let dp = DemParams::from(&p);
    let map = read_las(&dir.join("map_corrected.laz")).unwrap().cloud;
    let path = ascdams::pipeline::tables::read_path(&dir.join("trajectory_smoothed.csv")).unwrap();
    let dem = build(&PointCloud::from_xyz(map.xyz), &dp);
    let ch = Chainage::new(&path);
    let loc = Locator::new(&ch);
    let cells = placed_cells(&dem.z, &loc);
    let to = read_las(&cmp.join("map_to_aligned.laz")).unwrap().cloud;
    let to_dem = build(&PointCloud::from_xyz(to.xyz), &dp);
    if let Ok(st) = std::env::var("BODY") {
        let st: f64 = st.parse().unwrap();
        let dpar = DepositParams::from(&p);
        let [from, to] = bodies_of_pair(&dem.z, Some(&to_dem.z), &loc, ch.length(), &dpar);
        let later = std::env::var("LATER").is_ok();
        let ((bodies, thick, _), grid, layered) =
            if later { (to, &to_dem.z, &to_dem.layered) } else { (from, &dem.z, &dem.layered) };
        let area = grid.cell_m * grid.cell_m;
        for b in bodies.iter().filter(|b| (b.station_m - st).abs() < 5.0) {
            println!("body at {:.1} m: {:.0} m³ in {} cells", b.station_m, b.volume_m3, b.cells.len());
            let mut per: std::collections::BTreeMap<i64, (f64, usize, f64, f64, usize)> = Default::default();
            for &k in &b.cells {
                let (x, y) = grid.centre(k % grid.width, k / grid.width);
                let (s, n) = loc.locate(x, y);
                let e = per.entry(s.floor() as i64).or_insert((0.0, 0, f64::MAX, f64::MIN, 0));
                *e = (e.0 + thick.data[k] as f64 * area, e.1 + 1, e.2.min(n), e.3.max(n), e.4 + layered[k] as usize);
            }
            for (s, (v, c, lo, hi, l)) in per {
                println!("  {s} m: {v:.1} m³ in {c} cells ({l} layered), n {lo:.1}..{hi:.1}");
            }
        }
        return;
    }
    let (base, _) = baselines(&cells, Some(&placed_cells(&to_dem.z, &loc)), ch.length());
    let side = if sign > 0.0 { 0 } else { 1 };
    for i in (s0.max(0.0) as usize)..=(s1 as usize).min(base.bed.len() - 1) {
        let wall: Vec<String> = base.walls.stiff[side][i].iter().map(|p| format!("{:.1}@{:.2}", p.0, p.1)).collect();
        println!(
            "{i} m: bed {:.2}, wall line toe {:.2} spread {:.2}, wall {}",
            base.bed[i],
            base.toe[side][i],
            base.slope[side][i],
            wall.join(" ")
        );
        if std::env::var("CELLS").is_ok() {
            // LATER=1: the later epoch's cells, against the reference's baseline
            let later_cells = std::env::var("LATER").is_ok().then(|| placed_cells(&to_dem.z, &loc));
            let mut v: Vec<(f64, f64, f64)> = later_cells
                .as_ref()
                .unwrap_or(&cells)
                .iter()
                .filter(|c| c.1 >= i as f64 && c.1 < i as f64 + 1.0 && c.2 * sign > 0.0)
                .map(|c| (c.2, c.3 - base.bed[i], base.at(c.1, c.2).0 - base.bed[i]))
                .collect();
            v.sort_by(|a, b| a.0.abs().total_cmp(&b.0.abs()));
            for (n, h, b) in v {
                println!("   n {n:6.2}  h {h:6.2}  baseline {b:6.2}  thickness {:6.2}", h - b);
            }
        }
    }
}
