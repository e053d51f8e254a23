//! Where a comparison's deposit thickness (written with ASCDAMS_DEBUG=1) disagrees
//! with the synthetic truth, per 5 m of the gully's chainage: found and true volume,
//! volume found where there is no deposit, and true volume where none was found.
//! `cargo run --release --example false_volume -- SYNTH CMP_DIR from|to`.
use ascdams::io::raster::read_grid;
use ascdams::synth::read_truth;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let truth = read_truth(std::path::Path::new(&a[1]).join("truth.json").as_path()).unwrap();
    let g = truth.options.gully_model();
    let from = a[3] == "from";
    let (t, _) =
        read_grid(&std::path::Path::new(&a[2]).join(if from { "thickness_from.tif" } else { "thickness_to.tif" }))
            .unwrap();
    let area = t.cell_m * t.cell_m;
    let mut bins: std::collections::BTreeMap<i64, [f64; 4]> = Default::default();
    for r in 0..t.height {
        for c in 0..t.width {
            let v = t.get(c, r);
            let (x, y) = t.centre(c, r);
            let (sg, _) = g.locate(x, y);
            if sg < 0.0 || sg > g.length() {
                continue;
            }
            let mut tt = 0.0;
            for d in &g.deposits {
                if let Some(sh) = if from { d.from } else { d.to } {
                    tt += sh.thickness(x, y);
                }
            }
            let mine = if t.is_nodata(v) { 0.0 } else { v as f64 };
            if mine == 0.0 && tt == 0.0 {
                continue;
            }
            let e = bins.entry((sg / 5.0).floor() as i64 * 5).or_default();
            e[0] += mine * area;
            e[1] += tt * area;
            if tt == 0.0 {
                e[2] += mine * area;
            }
            if mine == 0.0 {
                e[3] += tt * area;
            }
        }
    }
    println!("gully s   found   true   false(no truth)   missed");
    for (s, e) in bins {
        if e[2] > 3.0 || e[3] > 3.0 || (e[0] - e[1]).abs() > 5.0 {
            println!("{s:6} {:7.1} {:7.1} {:7.1} {:7.1}", e[0], e[1], e[2], e[3]);
        }
    }
}
