//! The registration check cannot be fooled: two epochs that cannot be brought onto
//! each other (one shifted 30 m, or two different gullies) give `ok: false` and no
//! volumes; a real pair under the walk drift passes in every reach.

mod common;

use ascdams::change::{self, EpochData};
use ascdams::params::Params;
use ascdams::pipeline::compare::load;
use ascdams::products::Summary;
use ascdams::synth::{SynthOptions, generate};
use common::bin;
use std::path::Path;

fn processed(dir: &Path, seed: u64, points: usize) -> std::path::PathBuf {
    let g = generate(&dir.join("in"), &SynthOptions { seed, ..SynthOptions::default() }.with_points(points), &|_| {})
        .unwrap();
    let out = dir.join("out");
    let o = bin().arg("process").arg(&g.catalogue).arg("--out").arg(&out).arg("--quiet").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

fn summary(from: (&[[f64; 3]], &[[f64; 3]]), to: (&[[f64; 3]], &[[f64; 3]])) -> Summary {
    let p = Params::default();
    let a = EpochData { id: "a", xyz: from.0, path: from.1, params: &p };
    let b = EpochData { id: "b", xyz: to.0, path: to.1, params: &p };
    Summary::of(&change::compare(&a, &b, &|_| {}).expect("the trajectories share chainage"))
}

fn refused(s: &Summary, case: &str) {
    let r = &s.registration;
    assert!(!r.ok, "{case}: {r:?}");
    assert!(r.reaches.iter().filter(|x| !x.ok).count() * 2 > r.reaches.len(), "{case}: {r:?}");
    assert!(s.erosion_m3.is_nan() && s.deposition_m3.is_nan() && s.net_m3.is_nan(), "{case}: volumes reported");
    assert!(s.deposits.is_empty() && s.uncertain_bodies.is_empty() && s.dod.is_none(), "{case}: deposits reported");
    let json = serde_json::to_value(s).unwrap();
    assert!(json["erosion_m3"].is_null() && json["net_m3"].is_null(), "{case}: {}", json["net_m3"]);
}

#[test]
fn epochs_that_cannot_be_registered_report_no_volumes() {
    let dir = tempfile::tempdir().unwrap();
    // at survey density: at a tenth of it, the nearest reference point of many a
    // point is farther than the check's metre, and its distance is that gap's
    let out = processed(&dir.path().join("one"), 1, 300_000);
    let (a, b) = (load(&out, "2023-02").unwrap(), load(&out, "2023-11").unwrap());

    // the real pair: every reach passes, with a median well under the tolerance
    let s = summary((&a.xyz, &a.path), (&b.xyz, &b.path));
    let r = &s.registration;
    assert!(r.ok && r.unreliable_ranges_m.is_empty(), "{r:?}");
    let worst = r.reaches.iter().map(|x| x.median_m).fold(0.0, f64::max);
    eprintln!(
        "seed 1: {} reaches, worst median {worst:.3} m, overall {:.3} / p90 {:.3} m",
        r.reaches.len(),
        r.median_m,
        r.p90_m
    );
    assert!(worst < 0.1, "{r:?}");
    assert!(s.erosion_m3.is_finite() && s.erosion_m3 > 100.0, "{}", s.erosion_m3);

    // the later epoch shifted 30 m east, its trajectory with it (beyond any search)
    let shift = |v: &[[f64; 3]]| -> Vec<[f64; 3]> { v.iter().map(|p| [p[0] + 30.0, p[1], p[2]]).collect() };
    let shifted = summary((&a.xyz, &a.path), (&shift(&b.xyz), &shift(&b.path)));
    refused(&shifted, "30 m shift");
    // the fine fit may slide most reaches the whole 30 m back along the walls; those
    // are refused as beyond the search, however well their surfaces then agree
    let r = &shifted.registration.reaches;
    let beyond = r.iter().filter(|x| x.beyond_search && !x.ok).count();
    assert!(beyond * 2 > r.len(), "30 m shift: {beyond} of {} reaches beyond the search", r.len());

    // a survey of another gully laid over this one's trajectory
    let other = processed(&dir.path().join("other"), 3, 80_000);
    let c = load(&other, "2023-11").unwrap();
    refused(&summary((&a.xyz, &a.path), (&c.xyz, &a.path)), "another gully");
}
