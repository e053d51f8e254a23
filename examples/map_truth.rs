//! Each epoch's corrected map point by point against its true position: the mean
//! error (corrected − true) of bed and wall points, and of bed points by where they
//! lie from the keyframe that scanned them (ahead or behind along the walk).
//! `cargo run --release --example map_truth -- SYNTH_DIR OUT_DIR` (regenerates the
//! pair from truth.json's options into a temporary folder).
use ascdams::synth::{generate, read_truth};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let truth = read_truth(std::path::Path::new(&a[1]).join("truth.json").as_path()).unwrap();
    let g = truth.options.gully_model();
    let tmp = tempfile::tempdir().unwrap();
    let pair = generate(tmp.path(), &truth.options, &|_| {}).unwrap();
    for (i, s) in pair.surveys.iter().enumerate() {
        let id = &truth.options.epochs[i].id;
        // MAPS=smoothed|aligned: the smoothed maps, the later one as compare aligned it
        let which = std::env::var("MAPS").unwrap_or_default();
        let file = match (which.as_str(), i) {
            ("aligned", 1) => std::fs::read_dir(std::path::Path::new(&a[2]).join("comparisons"))
                .unwrap()
                .next()
                .unwrap()
                .unwrap()
                .path()
                .join("map_to_aligned.laz"),
            ("aligned", _) | ("smoothed", _) => {
                std::path::Path::new(&a[2]).join("epochs").join(id).join("map_smoothed.laz")
            }
            _ => std::path::Path::new(&a[2]).join("epochs").join(id).join("map_corrected.laz"),
        };
        let map = ascdams::io::las::read_las(&file).unwrap().cloud;
        assert_eq!(map.len(), s.true_points.len(), "points in order");
        let kf = s.map.keyframe.as_ref().unwrap();
        // [Σez, n] for bed, wall 0.3-3, wall > 3; bed by along-offset bins of 5 m
        let mut place = [[0.0f64; 2]; 3];
        let mut along: std::collections::BTreeMap<i64, [f64; 2]> = Default::default();
        // by 25 m of chainage: [Σez bed, n, Σez wall>3, n, Σ inward error wall>3, n,
        // Σez 0.3-3 m (a deposit's or the aggradation's top in the later epoch), n]
        let mut reach: std::collections::BTreeMap<i64, [f64; 8]> = Default::default();
        for (j, (p, t)) in map.xyz.iter().zip(&s.true_points).enumerate() {
            let (st, _) = g.locate(t[0], t[1]);
            let h = t[2] - g.bed_z(st);
            let ez = p[2] - t[2];
            if ez.abs() > 1.0 {
                continue;
            }
            let k = place_of(h);
            {
                let (_, n) = g.locate(t[0], t[1]);
                let (_, np) = g.locate(p[0], p[1]);
                let r = reach.entry((st / 25.0).floor() as i64).or_default();
                if k == 0 {
                    r[0] += ez;
                    r[1] += 1.0;
                } else if k == 2 {
                    r[2] += ez;
                    r[3] += 1.0;
                    r[4] += n.abs() - np.abs();
                    r[5] += 1.0;
                } else {
                    r[6] += ez;
                    r[7] += 1.0;
                }
            }
            place[k][0] += ez;
            place[k][1] += 1.0;
            if k == 0 {
                let sensor = s.truth.xyz[kf[j] as usize];
                let (ss, _) = g.locate(sensor[0], sensor[1]);
                let b = along.entry(((st - ss) / 5.0).floor() as i64).or_default();
                b[0] += ez;
                b[1] += 1.0;
            }
        }
        println!("{id}:");
        for (name, v) in ["bed", "wall 0.3-3 m", "wall > 3 m"].iter().zip(place) {
            println!("  {name:12} {:8} points, mean vertical error {:+.4} m", v[1], v[0] / v[1]);
        }
        for (k, r) in &reach {
            println!(
                "  reach {:5} m: bed {:+.4}, 0.3-3 m {:+.4} ({:6}), wall>3 {:+.4}, wall inward {:+.4}",
                k * 25,
                r[0] / r[1].max(1.0),
                r[6] / r[7].max(1.0),
                r[7],
                r[2] / r[3].max(1.0),
                r[4] / r[5].max(1.0)
            );
        }
        for (k, v) in along {
            if v[1] > 2000.0 {
                println!(
                    "  bed {:+4}..{:+4} m from its keyframe: {:7} points, mean {:+.4} m",
                    k * 5,
                    k * 5 + 5,
                    v[1],
                    v[0] / v[1]
                );
            }
        }
    }
}

fn place_of(h: f64) -> usize {
    if h < 0.3 {
        0
    } else if h < 3.0 {
        1
    } else {
        2
    }
}
