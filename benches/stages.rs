//! Every stage of `process` and `compare`, and both as wholes, timed by criterion on
//! a generated survey pair:
//!
//!   cargo bench --bench stages                                  # 1 M points
//!   ASCDAMS_BENCH_POINTS=5000000 cargo bench --bench stages     # 5 M
//!   cargo bench --bench stages -- wevg                          # one stage
//!
//! The pair (`ascdams synth --points N`; the later epoch has 60 % as many points) and
//! its processed epochs are made once under `$TMPDIR/ascdams-criterion/N` and reused.
//! Throughput is in map points of the stage's input. Peak memory, and the peer tools
//! on the same data, are in `benches/run.sh`.

use ascdams::catalogue::{Catalogue, Epoch};
use ascdams::chainage::{Chainage, Locator};
use ascdams::change::{self, EpochData, align};
use ascdams::colour::{self, ColourParams};
use ascdams::dem::{self, DemParams};
use ascdams::pipeline::{
    self,
    compare::{CompareOptions, compare_epochs},
};
use ascdams::sections::{self, SectionParams};
use ascdams::smooth::{self, WevgParams};
use ascdams::synth::{self, SynthOptions};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

const FROM: &str = "2023-02";
const TO: &str = "2023-11";

fn points() -> usize {
    std::env::var("ASCDAMS_BENCH_POINTS").ok().map_or(1_000_000, |v| v.parse().expect("ASCDAMS_BENCH_POINTS: a number"))
}

/// The generated pair and its processed epochs, made once.
fn data(n: usize) -> (Catalogue, PathBuf) {
    let dir = std::env::temp_dir().join("ascdams-criterion").join(n.to_string());
    let catalogue = dir.join("catalogue.toml");
    if Catalogue::load(&catalogue).is_err() {
        eprintln!("generating a {n}-point survey pair in {}", dir.display());
        synth::generate(&dir, &SynthOptions::default().with_points(n), &|_| {}).expect("synth");
    }
    let cat = Catalogue::load(&catalogue).expect("catalogue");
    let out = dir.join("out");
    for e in &cat.epochs {
        pipeline::process_epoch(&cat, e, &out, false, &|_| {}).expect("process");
    }
    (cat, out)
}

fn epoch<'a>(cat: &'a Catalogue, id: &str) -> &'a Epoch {
    cat.epoch(id).expect("the synthetic catalogue's epoch")
}

fn config() -> Criterion {
    // a stage takes seconds on a survey: ten samples, each one run
    Criterion::default().sample_size(10).warm_up_time(Duration::from_millis(1)).measurement_time(Duration::from_secs(1))
}

fn process_stages(c: &mut Criterion) {
    let (cat, _) = data(points());
    let e = epoch(&cat, FROM);
    let inputs = pipeline::read_inputs(&cat, e).expect("inputs");
    let corr = inputs.correct(&cat, e).expect("correction").expect("a SLAM epoch's");
    let corrected = corr.correct_map(&inputs.map).expect("corrected map");
    let wp = WevgParams::from(&e.params);
    let smoothed = smooth::wevg(&corrected, &wp);
    let cp = ColourParams::from(&e.params);
    let (stations, _) = pipeline::section_stations(&corr, &e.params);
    let sp = SectionParams::from(&e.params);
    let dp = DemParams::from(&e.params);

    let mut g = c.benchmark_group(format!("process/{} points", inputs.map.len()));
    g.throughput(Throughput::Elements(inputs.map.len() as u64));
    g.bench_function("LAZ read", |b| b.iter(|| ascdams::io::read_map(&e.map).expect("map")));
    g.bench_function("DBADC", |b| {
        b.iter(|| {
            inputs
                .correct(&cat, e)
                .expect("correction")
                .expect("a SLAM epoch's")
                .correct_map(&inputs.map)
                .expect("corrected map")
        })
    });
    g.bench_function("WEVG", |b| b.iter(|| smooth::wevg(black_box(&corrected), &wp)));
    g.bench_function("colouring", |b| b.iter(|| colour::recolour(black_box(smoothed.clone()), &cp)));
    g.bench_function("sections", |b| {
        b.iter(|| sections::cut_epoch(black_box(&corrected.xyz), &corr.smooth_corrected, &stations, &sp))
    });
    g.bench_function("DEM", |b| b.iter(|| dem::grid(black_box(&corrected), &dp)));
    let scratch = tempfile::tempdir().expect("scratch folder");
    g.bench_function("process, whole (reading and writing included)", |b| {
        b.iter(|| pipeline::process_epoch(&cat, e, scratch.path(), true, &|_| {}).expect("process"))
    });
    g.finish();
}

fn compare_stages(c: &mut Criterion) {
    let (cat, out) = data(points());
    let load = |id: &str| {
        let l = pipeline::compare::load(&out, id).expect("processed epoch");
        (l.xyz, l.path)
    };
    let ((a, pa), (b, pb)) = (load(FROM), load(TO));
    let params = &epoch(&cat, FROM).params;
    let from = EpochData { id: FROM, xyz: &a, path: &pa, params };
    let to = EpochData { id: TO, xyz: &b, path: &pb, params: &epoch(&cat, TO).params };
    let chain = Chainage::new(&pa);
    let loc = Locator::new(&chain);
    let station = |p: [f64; 3]| loc.locate(p[0], p[1]).0;
    let whole = change::compare(&from, &to, &|_| {}).expect("comparison");

    let mut g = c.benchmark_group(format!("compare/{} + {} points", a.len(), b.len()));
    g.throughput(Throughput::Elements((a.len() + b.len()) as u64));
    g.bench_function("alignment", |bch| bch.iter(|| align::align(black_box(&a), &b, &station)));
    g.bench_function("M3C2", |bch| {
        let residual = whole.alignment.rms_residual_after_m;
        bch.iter(|| change::wall_cores(&a, &whole.to_aligned, &chain, &loc, whole.station_range_m, params, residual))
    });
    g.bench_function("compare in memory (all stages)", |bch| {
        bch.iter(|| change::compare(black_box(&from), &to, &|_| {}).expect("comparison"))
    });
    g.bench_function("compare, whole (reading and writing included)", |bch| {
        bch.iter(|| {
            compare_epochs(&cat, FROM, TO, &out, &CompareOptions { force: true, full_clouds: true }, &|_| {})
                .expect("comparison")
        })
    });
    g.finish();
}

criterion_group! { name = stages; config = config(); targets = process_stages, compare_stages }
criterion_main!(stages);
