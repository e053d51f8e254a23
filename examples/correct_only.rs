//! The DBADC correction of every epoch of a catalogue alone, without the later
//! stages: prints each epoch's fitted scale, yaw and drift, and writes the corrected
//! keyframes to `OUT/<epoch>.csv` (time,x,y,z), to be held against a truth.
//! `cargo run --release --example correct_only -- CATALOGUE OUT`
use ascdams::catalogue::Catalogue;
use ascdams::pipeline::read_inputs;
use std::io::Write;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let cat = Catalogue::load(std::path::Path::new(&a[1])).expect("a catalogue");
    let out = std::path::Path::new(&a[2]);
    std::fs::create_dir_all(out).expect("the output folder");
    for e in &cat.epochs {
        let inputs = read_inputs(&cat, e).expect("the epoch's inputs");
        let started = std::time::Instant::now();
        let c = inputs.correct(&cat, e).expect("a correction").expect("a trajectory");
        let r = &c.report;
        println!(
            "{}: f_h {:.5} yaw {:.3} drift {:.3} residual {:.2} m offset {:.2} m ({:.2} s)",
            e.id,
            r.f_h,
            r.yaw_deg,
            r.heading_drift_deg,
            r.fit_residual_m,
            r.centreline_offset_m,
            started.elapsed().as_secs_f64()
        );
        let mut f =
            std::io::BufWriter::new(std::fs::File::create(out.join(format!("{}_centreline.csv", e.id))).unwrap());
        writeln!(f, "x,y").unwrap();
        for q in &c.centreline {
            writeln!(f, "{},{}", q[0], q[1]).unwrap();
        }
        if let Some(f) = &r.footprint {
            println!(
                "{}: footprint scale {:.4} ± {:.4} rotation {:.2} deg, information {:.4} -> {:.4} over {} cells{}",
                e.id,
                f.scale,
                f.scale_sigma.unwrap_or(f64::NAN),
                f.rotation_deg,
                f.information_before,
                f.information_after,
                f.cells,
                if f.applied { "" } else { " (not applied)" }
            );
        }
        if let Some(o) = &r.outside_channel {
            println!("{}: {} keyframes outside the DOM's channel, farthest {:.1} m", e.id, o.keyframes, o.farthest_m);
        }
        if let Some(k) = &r.keyframe_horizontal_uncertainty_m {
            println!("{}: sigma at the end {:.2} m", e.id, k[k.len() - 1]);
        }
        let raw = inputs.trajectory.as_ref().expect("a trajectory");
        let t = c.correct_trajectory(raw);
        let mut f = std::io::BufWriter::new(std::fs::File::create(out.join(format!("{}.csv", e.id))).unwrap());
        // each keyframe's stated horizontal uncertainty, where the correction has one
        let sigma = r.keyframe_horizontal_uncertainty_m.as_ref().filter(|s| s.len() == t.xyz.len());
        writeln!(f, "time,x,y,z,sigma").unwrap();
        for (i, q) in t.xyz.iter().enumerate() {
            let time = t.time.as_ref().map_or(i as f64, |v| v[i]);
            let s = sigma.map_or(f64::NAN, |s| s[i]);
            writeln!(f, "{time},{},{},{},{s}", q[0], q[1], q[2]).unwrap();
        }
    }
}
