//! Reads a map (LAS, LAZ or PCD) and prints the read speed.
//!
//! `cargo run --release --example read_map -- FILE [REPEATS] [--xyz]`
//! (compare with `python3 benches/laspy_read.py FILE`). With `--xyz`, a LAS/LAZ
//! file's coordinates alone, as `compare` reads the epochs' maps.

use ascdams::io::las::{Fields, read_las_fields};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let xyz = args.iter().any(|a| a == "--xyz");
    let mut args = args.into_iter().filter(|a| a != "--xyz");
    let path = std::path::PathBuf::from(args.next().expect("usage: read_map FILE [REPEATS] [--xyz]"));
    let repeats: usize = args.next().map_or(3, |r| r.parse().expect("REPEATS is a number"));
    let mut best = f64::INFINITY;
    let mut n = 0;
    for _ in 0..repeats {
        let t = Instant::now();
        let cloud =
            if xyz { read_las_fields(&path, Fields::XYZ).map(|f| f.cloud) } else { ascdams::io::read_map(&path) };
        let cloud = cloud.unwrap_or_else(|e| panic!("{e}"));
        best = best.min(t.elapsed().as_secs_f64());
        n = cloud.len();
    }
    println!("ascdams: {n} points in {best:.3} s (best of {repeats}): {:.2} M points/s", n as f64 / best / 1e6);
}
