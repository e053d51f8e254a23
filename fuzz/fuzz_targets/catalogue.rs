//! Catalogues of any text, with any parameters, through `check`: a catalogue whose
//! inputs are read, or every problem with its line; never a panic, a hang or an
//! allocation that the parameters ask for and no machine has.
//!
//! The catalogue's relative paths resolve against a small synthetic survey pair
//! written once, so a text that parses goes on to `check`, which reads the inputs,
//! and to the size check of the DEM its parameters would make.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::PathBuf;
use std::sync::OnceLock;

/// (the folder of the survey pair, a cloud the size of its map's bounds)
fn survey() -> &'static (PathBuf, ascdams::PointCloud) {
    static SURVEY: OnceLock<(PathBuf, ascdams::PointCloud)> = OnceLock::new();
    SURVEY.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("ascdams-fuzz-catalogue-{}", std::process::id()));
        let opts = ascdams::synth::SynthOptions::default().with_points(5_000);
        ascdams::synth::generate(&dir, &opts, &|_| {}).expect("the fuzzing survey pair");
        let map = ascdams::io::read_map(&dir.join("2023-02/GlobalMap.laz")).expect("its map");
        let b = map.bounds().expect("points");
        (dir, ascdams::PointCloud::from_xyz(vec![b.min, b.max]))
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let (dir, extent) = survey();
    let Ok(cat) = ascdams::catalogue::Catalogue::parse(&dir.join("catalogue.toml"), text) else { return };
    let report = ascdams::check::check_headers(&cat, &[]);
    let _ = report.to_string();
    for e in &cat.epochs {
        let _ = ascdams::dem::check_size(extent, &ascdams::dem::DemParams::from(&e.params));
    }
});
