//! Reads a map (LAS, LAZ or PCD) and prints the read speed.
//!
//! `cargo run --release --example read_map -- FILE [REPEATS]`
//! (compare with `python3 benches/laspy_read.py FILE`).

use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let path = std::path::PathBuf::from(args.next().expect("usage: read_map FILE [REPEATS]"));
    let repeats: usize = args.next().map_or(3, |r| r.parse().expect("REPEATS is a number"));
    let mut best = f64::INFINITY;
    let mut n = 0;
    for _ in 0..repeats {
        let t = Instant::now();
        let cloud = ascdams::io::read_map(&path).unwrap_or_else(|e| panic!("{e}"));
        best = best.min(t.elapsed().as_secs_f64());
        n = cloud.len();
    }
    println!("ascdams: {n} points in {best:.3} s (best of {repeats}): {:.2} M points/s", n as f64 / best / 1e6);
}
