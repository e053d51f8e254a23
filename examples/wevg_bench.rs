//! Times WEVG on a LAS/LAZ map: `cargo run --release --example wevg_bench -- FILE [K] [N]`
//! (compare with `python3 benches/wevg_scipy.py FILE [K] [N]` on the same file).

use ascdams::smooth::{WevgParams, wevg_points};
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let path = std::path::PathBuf::from(args.next().expect("usage: wevg_bench FILE [K] [N]"));
    let density_k = args.next().map_or(8, |v| v.parse().expect("K"));
    let half_voxel = args.next().map_or(8, |v| v.parse().expect("N"));
    let cloud = ascdams::io::read_map(&path).unwrap_or_else(|e| panic!("{e}"));
    let t = Instant::now();
    let out = wevg_points(&cloud.xyz, &WevgParams { density_k, half_voxel });
    let dt = t.elapsed().as_secs_f64();
    assert_eq!(out.len(), cloud.len());
    println!(
        "ascdams WEVG ({} threads): {} points in {dt:.2} s: {:.2} M points/s",
        rayon::current_num_threads(),
        cloud.len(),
        cloud.len() as f64 / dt / 1e6
    );
}
