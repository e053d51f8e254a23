//! Compares a comparison's deposit thickness grids (written with ASCDAMS_DEBUG=1)
//! with the synthetic truth, deposit by deposit:
//! `cargo run --release --example deposit_truth -- SYNTH_DIR CMP_DIR`.
use ascdams::io::raster::read_grid;
use ascdams::synth::gully::Shape;
use ascdams::synth::read_truth;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let truth = read_truth(std::path::Path::new(&args[1]).join("truth.json").as_path()).unwrap();
    let g = truth.options.gully_model();
    let dir = std::path::Path::new(&args[2]);
    for (file, from) in [("thickness_from.tif", true), ("thickness_to.tif", false)] {
        let (t, _) = read_grid(&dir.join(file)).unwrap();
        let a = t.cell_m * t.cell_m;
        for d in &g.deposits {
            let Some(shape): Option<Shape> = (if from { d.from } else { d.to }) else { continue };
            let b = shape.bbox();
            // cells inside the shape's box (grown by 2 m): found vs true thickness
            let (mut found, mut truev, mut missed, mut extra) = (0.0, 0.0, 0.0, 0.0);
            // true volume whose mid-thickness lies above the wall band's foot (7 m over
            // the bed), where deposits are not sought
            let mut high = 0.0;
            let epoch = if from { ascdams::synth::gully::Epoch::From } else { ascdams::synth::gully::Epoch::To };
            for r in 0..t.height {
                for c in 0..t.width {
                    let (x, y) = t.centre(c, r);
                    if x < b[0] - 2.0 || x > b[2] + 2.0 || y < b[1] - 2.0 || y > b[3] + 2.0 {
                        continue;
                    }
                    let v = t.get(c, r);
                    let mine = if t.is_nodata(v) { 0.0 } else { v as f64 };
                    let tt = shape.thickness(x, y);
                    found += mine * a;
                    truev += tt * a;
                    if tt > 0.0 {
                        let (sg, _) = g.locate(x, y);
                        let top = g.floor_z(x, y, epoch).unwrap_or(f64::NAN);
                        if top - tt / 2.0 - g.bed_z(sg) > 7.0 {
                            high += tt * a;
                        }
                    }
                    if mine == 0.0 {
                        missed += tt * a;
                    }
                    if tt == 0.0 {
                        extra += mine * a;
                    }
                }
            }
            println!(
                "{file} {:10}: found {found:7.1} m³ over its box, true {truev:7.1} ({high:.1} of it over 7 m); missed where none found {missed:6.1}, extra where none is {extra:6.1}",
                d.name
            );
        }
    }
}
