//! Reproducibility and interruption: the same survey gives byte-identical products
//! with one thread and with two, and a run killed while writing leaves every
//! product complete or absent, after which the next run finishes the work.

mod common;

use ascdams::synth::{SynthOptions, generate};
use common::bin;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Every file under `d` (relative path → bytes).
fn files(d: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(root: &Path, d: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.insert(p.strip_prefix(root).unwrap().to_path_buf(), std::fs::read(&p).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(d, d, &mut out);
    out
}

fn run_cmd(cat: &Path, out: &Path, threads: &str) -> std::process::Command {
    let mut c = bin();
    c.args(["run", "--quiet"]).arg(cat).arg("--out").arg(out).env("RAYON_NUM_THREADS", threads);
    c
}

#[test]
fn one_thread_or_two_the_same_bytes_and_a_killed_run_is_finished_by_the_next() {
    let dir = tempfile::tempdir().unwrap();
    let g = generate(&dir.path().join("in"), &SynthOptions::default().with_points(300_000), &|_| {}).unwrap();
    let outs: Vec<PathBuf> = (1..=3).map(|i| dir.path().join(format!("out{i}"))).collect();
    for (out, threads) in outs[..2].iter().zip(["1", "2"]) {
        let o = run_cmd(&g.catalogue, out, threads).output().unwrap();
        assert!(o.status.success(), "{threads} threads: {}", String::from_utf8_lossy(&o.stderr));
    }
    let (one, two) = (files(&outs[0]), files(&outs[1]));
    assert_eq!(one.keys().collect::<Vec<_>>(), two.keys().collect::<Vec<_>>(), "the same products");
    for (name, bytes) in &one {
        assert!(two[name] == *bytes, "{} differs between one thread and two", name.display());
    }
    eprintln!("{} products byte-identical with one thread and with two", one.len());

    // killed (SIGKILL) as soon as the first epoch has written its corrected map
    let mut child = run_cmd(&g.catalogue, &outs[2], "2").spawn().unwrap();
    let first = outs[2].join("epochs/2023-02");
    let started = std::time::Instant::now();
    while !first.join("map_corrected.laz").exists() {
        assert!(child.try_wait().unwrap().is_none(), "the run ended before it was killed");
        assert!(started.elapsed().as_secs() < 300, "the run never started writing");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let left = files(&outs[2]);
    let visible: Vec<&PathBuf> =
        left.keys().filter(|p| !p.file_name().unwrap().to_string_lossy().starts_with('.')).collect();
    eprintln!(
        "killed while writing: {} products in place, {} hidden partial files",
        visible.len(),
        left.len() - visible.len()
    );
    assert!(!first.join(ascdams::pipeline::reuse::RECORD).exists(), "a killed epoch must not be recorded as done");
    for p in &visible {
        assert!(one[*p] == left[*p], "{} is in place but not complete", p.display());
    }
    // the next run finishes the work: the same products as an uninterrupted run, no leftovers
    let o = run_cmd(&g.catalogue, &outs[2], "2").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(files(&outs[2]), one, "the finished run differs from an uninterrupted one");
}

#[test]
fn an_output_folder_that_cannot_be_written_is_named_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let g = generate(&dir.path().join("in"), &SynthOptions::default().with_points(20_000), &|_| {}).unwrap();
    // a folder under a file: refused even to root
    let blocker = dir.path().join("not-a-folder");
    std::fs::write(&blocker, b"").unwrap();
    let out = blocker.join("out");
    let o = bin().args(["run", "--quiet"]).arg(&g.catalogue).arg("--out").arg(&out).output().unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("not-a-folder"), "{err}");
    assert_eq!(std::fs::read(&blocker).unwrap(), b"", "the blocking file was touched");
}
