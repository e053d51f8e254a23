//! RMS distance of LAS/LAZ maps to the synthetic gully's true surface.
//!
//! `cargo run --release --example surface_rms -- SEED FILE...` (the `from` epoch's surface)

use ascdams::synth::gully::{Epoch, Gully, GullySpec};

fn main() {
    let mut args = std::env::args().skip(1);
    let seed: u64 = args.next().expect("usage: surface_rms SEED FILE...").parse().expect("seed");
    let g = Gully::new(GullySpec { seed, ..GullySpec::default() });
    for f in args {
        let c = ascdams::io::las::read_las(std::path::Path::new(&f)).unwrap().cloud;
        let mut d: Vec<f64> = c.xyz.iter().step_by(29).map(|p| g.distance_to_surface(*p, Epoch::From)).collect();
        let rms = (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt();
        d.sort_by(f64::total_cmp);
        println!(
            "{f}: {} points, RMS {rms:.3} m, median {:.3} m, p90 {:.3} m",
            c.len(),
            d[d.len() / 2],
            d[d.len() * 9 / 10]
        );
    }
}
