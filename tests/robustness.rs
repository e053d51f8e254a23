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

#[test]
fn epochs_with_no_common_chainage_are_refused_and_no_comparison_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    let g = generate(&input, &SynthOptions::default().with_points(20_000), &|_| {}).unwrap();
    // the later survey placed in another gully 5 km east: its own orthophoto, start and end
    let east = 5000.0;
    let dom = input.join("dom/orthophoto.tif");
    let moved = input.join("dom/east.tif");
    std::fs::copy(&dom, &moved).unwrap();
    {
        let mut ds = gdal::Dataset::open_ex(
            &moved,
            gdal::DatasetOptions { open_flags: gdal::GdalOpenFlags::GDAL_OF_UPDATE, ..Default::default() },
        )
        .unwrap();
        let mut gt = ds.geo_transform().unwrap();
        gt[0] += east;
        ds.set_geo_transform(&gt).unwrap();
    }
    let text = std::fs::read_to_string(&g.catalogue).unwrap();
    let later = text.find("id         = \"2023-11\"").unwrap();
    let (head, tail) = text.split_at(later);
    let tail = tail.replacen("dom/orthophoto.tif", "dom/east.tif", 1);
    let shift = |tail: String, key: &str| {
        let at = tail.find(key).unwrap() + key.len();
        let end = at + tail[at..].find(',').unwrap();
        let x: f64 = tail[at..end].trim().parse().unwrap();
        format!("{}{:.3}{}", &tail[..at], x + east, &tail[end..])
    };
    let tail = shift(shift(tail, "start      = ["), "end        = [");
    std::fs::write(&g.catalogue, format!("{head}{tail}")).unwrap();

    let out = dir.path().join("out");
    let o = bin().args(["run", "--quiet"]).arg(&g.catalogue).arg("--out").arg(&out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "must fail");
    assert!(err.contains("catalogue.toml") && err.contains("share no chainage"), "{err}");
    // both epochs are processed; of the comparison nothing is left, not even a hidden file
    assert!(out.join("epochs/2023-11/map_corrected.laz").exists());
    let cmp = out.join("comparisons");
    let left: Vec<_> = std::fs::read_dir(&cmp).map(|d| d.flatten().map(|e| e.path()).collect()).unwrap_or_default();
    let nested: Vec<_> = left.iter().filter_map(|d| std::fs::read_dir(d).ok()).flat_map(|d| d.flatten()).collect();
    assert!(nested.is_empty(), "a refused comparison wrote {:?}", nested.iter().map(|e| e.path()).collect::<Vec<_>>());
    assert!(!out.join("report.html").exists());
}

#[test]
fn a_closed_stderr_does_not_stop_a_run() {
    // `ascdams run … 2>&1 | head -1`: stderr's reader is gone before the first
    // stage's line
    let dir = tempfile::tempdir().unwrap();
    let g = generate(&dir.path().join("in"), &SynthOptions::default().with_points(20_000), &|_| {}).unwrap();
    let out = dir.path().join("out");
    let mut child = bin()
        .arg("run")
        .arg(&g.catalogue)
        .arg("--out")
        .arg(&out)
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    drop(child.stderr.take());
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    assert!(out.join("comparisons/2023-02__2023-11/summary.json").is_file());
}
