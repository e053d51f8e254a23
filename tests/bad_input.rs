//! Bad input and faults, as an adversarial user finds them (issue 17): each is
//! refused with a message naming the file and the problem, a non-zero exit, and
//! nothing written (or, for a full disk, nothing half-written), and no input is
//! ever touched.

mod common;

use ascdams::synth::{SynthOptions, generate};
use common::bin;
use std::path::{Path, PathBuf};
use std::process::Output;

/// A 20 k-point synthetic pair under `dir/in`; its catalogue.
fn pair(dir: &Path, points: usize) -> PathBuf {
    generate(&dir.join("in"), &SynthOptions::default().with_points(points), &|_| {}).unwrap().catalogue
}

fn run(cat: &Path, out: &Path) -> Output {
    bin().args(["run", "--quiet"]).arg(cat).arg("--out").arg(out).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Refused: a non-zero exit, each of `words` in the message.
fn refused(o: &Output, words: &[&str]) -> String {
    let err = stderr(o);
    assert!(!o.status.success(), "must fail; stderr: {err}");
    for w in words {
        assert!(err.contains(w), "'{w}' not in: {err}");
    }
    err
}

/// Files (not folders) under `d`, hidden ones included.
fn files_under(d: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(d) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() { out.extend(files_under(&p)) } else { out.push(p) }
        }
    }
    out
}

/// No file written (the output folder itself may have been made, to be locked).
fn nothing_written(out: &Path) {
    let left = files_under(out);
    assert!(left.is_empty(), "written: {left:?}");
}

/// The catalogue with `key = [..]` of epoch `id` replaced by `value`.
fn set_key(cat: &Path, id: &str, key: &str, value: &str) {
    let text = std::fs::read_to_string(cat).unwrap();
    let at = text.find(&format!("id         = \"{id}\"")).unwrap();
    let k = at + text[at..].find(&format!("\n{key} ")).unwrap() + 1;
    let end = k + text[k..].find('\n').unwrap();
    let text = format!("{}{key} = {value}{}", &text[..k], &text[end..]);
    std::fs::write(cat, text).unwrap();
}

fn with_defaults(cat: &Path, lines: &str) {
    let text = std::fs::read_to_string(cat).unwrap().replacen("[defaults]\n", &format!("[defaults]\n{lines}\n"), 1);
    std::fs::write(cat, text).unwrap();
}

#[test]
fn what_check_refuses_run_refuses_before_any_epoch_is_processed() {
    // item 1: an end point outside the orthophoto ran to a fit residual of 235 m
    // and a net of +22,829 m³ with exit 0; `end = [1e308, …]` gave a fit residual
    // of 625 m without a warning. The bad epoch is the second: the first must not
    // be processed either.
    let dir = tempfile::tempdir().unwrap();
    let cat = pair(dir.path(), 20_000);
    for end in ["[453500.0, 3430882.639]", "[1e308, 3430882.639]"] {
        set_key(&cat, "2023-11", "end", end);
        let out = dir.path().join("out");
        let check = bin().arg("check").arg(&cat).output().unwrap();
        refused(&check, &["orthophoto.tif", "end point"]);
        let err = refused(&run(&cat, &out), &["catalogue.toml", "epoch 2023-11", "orthophoto.tif", "end point"]);
        eprintln!("end {end}: {err}");
        nothing_written(&out);
    }
}

#[test]
fn a_fit_far_outside_the_channel_is_an_error_naming_the_epoch_and_the_residual() {
    // item 1: a fit whose residual is many times the channel's width is a failure.
    // An end point 400 m to the side of the gully, on the orthophoto, pulls
    // the walk across the hillside.
    let dir = tempfile::tempdir().unwrap();
    let cat = pair(dir.path(), 20_000);
    set_key(&cat, "2023-02", "end", "[452300.0, 3430900.0]");
    let out = dir.path().join("out");
    let o = bin().args(["process", "--quiet"]).arg(&cat).arg("--out").arg(&out).args(["--epoch", "2023-02"]).output();
    let err = refused(&o.unwrap(), &["epoch 2023-02", "the fit failed", "channel's mean width"]);
    eprintln!("{err}");
    nothing_written(&out);
}

#[test]
fn parameters_out_of_their_range_are_refused_by_check_and_run() {
    // item 5: each of these passed `check`; then a capacity-overflow panic, a 2.4 EB
    // allocation, a 4 GiB abort, a DEM that did not end in 120 s, a misleading
    // "share no chainage", and (item 1) an erosion of 10,159 ± 15,734 m³ at exit 0
    let dir = tempfile::tempdir().unwrap();
    let cat = pair(dir.path(), 20_000);
    let text = std::fs::read_to_string(&cat).unwrap();
    for (setting, key) in [
        ("dem_cell_m = 1e308", "dem_cell_m"),
        ("dem_cell_m = 1e-6", "dem_cell_m"),
        ("section_step_m = 1e-9", "section_step_m"),
        ("dem_fill_m = 100", "dem_fill_m"),
        ("dem_fill_m = 30", "dem_fill_m"),
        ("section_spacing_m = 1e308", "section_spacing_m"),
        ("lowpass_wavelength_m = 1e308", "lowpass_wavelength_m"),
        ("unit_spacing_m = 1e-12", "unit_spacing_m"),
        ("wevg_half_voxel = 100000000", "wevg_half_voxel"),
    ] {
        std::fs::write(&cat, &text).unwrap();
        with_defaults(&cat, setting);
        let check = bin().arg("check").arg(&cat).output().unwrap();
        let err = refused(&check, &["catalogue.toml", key, "must "]);
        assert!(err.len() < 2000, "a number printed in full: {err}");
        let out = dir.path().join("out");
        refused(&run(&cat, &out), &["catalogue.toml", key]);
        nothing_written(&out);
        eprintln!("{setting}: {}", err.lines().last().unwrap_or(""));
    }
}

#[test]
fn a_grid_too_large_for_the_machine_is_refused_before_it_is_allocated() {
    // item 5: a stray point far off makes a DEM of any cell size unbounded
    let mut xyz: Vec<[f64; 3]> = (0..1000).map(|i| [i as f64 * 0.1, (i % 10) as f64, 0.0]).collect();
    xyz.push([5e6, 5e6, 0.0]);
    let cloud = ascdams::PointCloud::from_xyz(xyz);
    let e = ascdams::dem::check_size(&cloud, &ascdams::dem::DemParams { cell_m: 0.05, fill_m: 1.0 }).unwrap_err();
    assert!(e.contains("the DEM") && e.contains("cells"), "{e}");
    let small = ascdams::PointCloud::from_xyz(vec![[0.0, 0.0, 0.0], [100.0, 50.0, 1.0]]);
    ascdams::dem::check_size(&small, &ascdams::dem::DemParams { cell_m: 0.05, fill_m: 1.0 }).unwrap();
}

#[test]
fn no_product_lands_on_an_input() {
    // item 2: a trajectory at IN/epochs/2023-02/trajectory.csv and `--out IN`: the
    // corrected trajectory replaced the input, and the next run failed
    let dir = tempfile::tempdir().unwrap();
    let opts = SynthOptions {
        trajectory_format: ascdams::synth::TrajectoryFormat::Csv,
        ..SynthOptions::default().with_points(20_000)
    };
    let input = dir.path().join("in");
    let cat = generate(&input, &opts, &|_| {}).unwrap().catalogue;
    let text = std::fs::read_to_string(&cat).unwrap();
    let old = input.join("2023-02/trajectory.csv");
    assert!(old.is_file(), "synth --trajectory-format csv writes trajectory.csv");
    let moved = input.join("epochs/2023-02/trajectory.csv");
    std::fs::create_dir_all(moved.parent().unwrap()).unwrap();
    std::fs::rename(&old, &moved).unwrap();
    std::fs::write(&cat, text.replacen("2023-02/trajectory.csv", "epochs/2023-02/trajectory.csv", 1)).unwrap();
    let before = std::fs::read(&moved).unwrap();
    let err = refused(&run(&cat, &input), &["epochs/2023-02/trajectory.csv", "product folder", "another --out"]);
    eprintln!("{err}");
    assert_eq!(std::fs::read(&moved).unwrap(), before, "the input was touched");
    // the same through a symbolic link to the input's folder
    let link = dir.path().join("link");
    std::os::unix::fs::symlink(&input, &link).unwrap();
    refused(&run(&cat, &link), &["product folder"]);
    // and an output folder whose epoch folder is a link to the inputs
    let out = dir.path().join("out");
    std::fs::create_dir_all(out.join("epochs")).unwrap();
    std::os::unix::fs::symlink(input.join("epochs/2023-02"), out.join("epochs/2023-02")).unwrap();
    refused(&run(&cat, &out), &["product folder"]);
    assert_eq!(std::fs::read(&moved).unwrap(), before);
}

#[test]
fn a_full_disk_while_writing_a_laz_is_an_error_naming_the_product() {
    // item 3: "panicked at las-0.11.2/src/writer/mod.rs:445: Error when dropping the
    // writer", exit 101. Files are capped at 256 KiB (`ulimit -f`, SIGXFSZ ignored,
    // so a write past it fails as on a full disk).
    let dir = tempfile::tempdir().unwrap();
    let cat = pair(dir.path(), 100_000);
    let out = dir.path().join("out");
    let script = format!(
        "trap '' XFSZ; ulimit -f 512; exec '{}' run --quiet '{}' --out '{}'",
        env!("CARGO_BIN_EXE_ascdams"),
        cat.display(),
        out.display()
    );
    let o = std::process::Command::new("sh").arg("-c").arg(&script).output().unwrap();
    assert_ne!(o.status.code(), Some(101), "a panic: {}", stderr(&o));
    let err = refused(&o, &["map_", ".laz"]);
    assert!(!err.contains(".partial") && !err.contains("panicked"), "{err}");
    eprintln!("{err}");
    // nothing half-written: every file in place is a whole product or none
    for p in files_under(&out) {
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        assert!(!name.ends_with(".partial"), "left behind: {}", p.display());
        if name.ends_with(".laz") {
            ascdams::io::read_map(&p).unwrap_or_else(|e| panic!("{e}"));
        }
    }
}

#[test]
fn two_comparisons_writing_one_folder_are_refused() {
    // item 6: `a__b → c` and `a → b__c` both wrote comparisons/a__b__c
    let (dir, cat) = common::survey();
    for id in ["a__b", "c", "a", "b__c"] {
        common::write_epoch_files(dir.path(), id);
    }
    let mut text = std::fs::read_to_string(&cat).unwrap();
    for id in ["a__b", "c", "a", "b__c"] {
        text.push_str(&format!(
            "\n[[epoch]]\nid = \"{id}\"\ndate = \"2023-12-01\"\nmap = \"{id}/map.laz\"\ntrajectory = \"{id}/trajectory.csv\"\nbarometer = \"{id}/pressure.csv\"\ndom = \"dom/dom.tif\"\nstart = [452010.0, 3430040.0, 1650.0]\nend = [452060.0, 3430050.0]\n"
        ));
    }
    let two =
        format!("{text}\n[[comparison]]\nfrom = \"a__b\"\nto = \"c\"\n\n[[comparison]]\nfrom = \"a\"\nto = \"b__c\"\n");
    std::fs::write(&cat, &two).unwrap();
    let o = bin().arg("check").arg(&cat).output().unwrap();
    refused(&o, &["catalogue.toml", "comparisons/a__b__c", "comparison[1]"]);
    // one in the catalogue, the other asked for by `compare`
    std::fs::write(&cat, format!("{text}\n[[comparison]]\nfrom = \"a__b\"\nto = \"c\"\n")).unwrap();
    let out = dir.path().join("out");
    let o =
        bin().args(["compare", "--quiet"]).arg(&cat).args(["--from", "a", "--to", "b__c", "--out"]).arg(&out).output();
    let err = refused(&o.unwrap(), &["catalogue.toml", "a__b -> c", "one folder"]);
    eprintln!("{err}");
}

#[test]
fn a_second_command_on_one_output_folder_is_refused_while_the_first_holds_it() {
    // item 8: two runs on one --out failed with "map_corrected.laz: No such file or
    // directory", or both exited 0 over one run's products
    let dir = tempfile::tempdir().unwrap();
    let cat = pair(dir.path(), 20_000);
    let out = dir.path().join("out");
    let lock = ascdams::pipeline::guard::lock_output(&out).unwrap();
    let err = refused(&run(&cat, &out), &["another ascdams command", "lock"]);
    eprintln!("{err}");
    nothing_written(&out);
    drop(lock);
    let o = run(&cat, &out);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn broken_files_are_named_with_what_is_wrong_and_once() {
    // item 9
    let dir = tempfile::tempdir().unwrap();
    let cat = pair(dir.path(), 20_000);
    let input = dir.path().join("in");
    let text = std::fs::read_to_string(&cat).unwrap();
    let out = dir.path().join("out");

    // a truncated LAZ, in the second epoch: "failed to fill whole buffer", after the
    // first epoch was fully processed
    let map = input.join("2023-11/GlobalMap.laz");
    let bytes = std::fs::read(&map).unwrap();
    std::fs::write(&map, &bytes[..bytes.len() / 2]).unwrap();
    let err = refused(&run(&cat, &out), &["2023-11/GlobalMap.laz", "truncated at byte"]);
    assert_eq!(err.matches("GlobalMap.laz").count(), 1, "the error chain is printed once: {err}");
    eprintln!("truncated LAZ: {err}");
    nothing_written(&out);
    std::fs::write(&map, &bytes).unwrap();

    // a zero-byte and a garbage orthophoto: "GDALOpenEx returned a NULL pointer"
    let dom = input.join("dom/bad.tif");
    std::fs::write(&cat, text.replace("dom/orthophoto.tif", "dom/bad.tif")).unwrap();
    for (content, words) in [(&b""[..], "empty file"), (&b"II*\0garbage garbage garbage"[..], "cannot read")] {
        std::fs::write(&dom, content).unwrap();
        let err = refused(&bin().arg("check").arg(&cat).output().unwrap(), &["bad.tif", words]);
        assert!(!err.contains("NULL pointer"), "{err}");
        refused(&run(&cat, &out), &["bad.tif", words]);
    }

    // a file that is no barometer CSV: its first line is not quoted
    let passwd = input.join("passwd");
    std::fs::write(&passwd, "root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1::/usr/sbin:/usr/sbin/nologin\n").unwrap();
    std::fs::write(&cat, text.replacen("2023-02/pressure.csv", &passwd.display().to_string(), 1)).unwrap();
    let err = refused(&bin().arg("check").arg(&cat).output().unwrap(), &["passwd", "pressure_pa"]);
    assert!(!err.contains("root:") && !err.contains("/bin/bash"), "the content is quoted: {err}");
    std::fs::write(&cat, &text).unwrap();

    // --out a regular file, and a dangling symbolic link
    let file = dir.path().join("a-file");
    std::fs::write(&file, "keep").unwrap();
    refused(&run(&cat, &file), &["a-file", "is a file"]);
    assert_eq!(std::fs::read(&file).unwrap(), b"keep");
    let dangling = dir.path().join("dangling");
    std::os::unix::fs::symlink(dir.path().join("nowhere"), &dangling).unwrap();
    refused(&run(&cat, &dangling), &["dangling", "symbolic link", "nowhere"]);
}

#[test]
fn points_dropped_or_bytes_ignored_in_a_pcd_map_are_counted_where_the_user_sees_them() {
    // item 9: a PCD whose POINTS is less than its data read silently, and NaN
    // points were dropped without a count
    use ascdams::io::pcd::{Pcd, PcdEncoding, write_pcd};
    let dir = tempfile::tempdir().unwrap();
    let mut cloud = ascdams::PointCloud::from_xyz((0..100).map(|i| [i as f64, 0.0, 1.0]).collect());
    cloud.xyz[7] = [f64::NAN, 0.0, 0.0];
    cloud.xyz[8][2] = f64::NAN;
    let p = dir.path().join("m.pcd");
    write_pcd(&p, &Pcd::from_cloud(&cloud, PcdEncoding::Binary, false)).unwrap();
    let mut bytes = std::fs::read(&p).unwrap();
    bytes.extend_from_slice(&[0u8; 24]);
    std::fs::write(&p, &bytes).unwrap();
    let (back, notes) = ascdams::io::read_map_noted(&p).unwrap();
    assert_eq!(back.len(), 98);
    assert!(notes.iter().any(|n| n.contains("2 of 100 points have a NaN")), "{notes:?}");
    assert!(notes.iter().any(|n| n.contains("24 bytes past POINTS 100")), "{notes:?}");
    // a binary PCD shorter than its POINTS: refused from its size alone
    std::fs::write(&p, &bytes[..bytes.len() - 700]).unwrap();
    let h = ascdams::io::pcd::read_pcd_header(&p).unwrap();
    let e = ascdams::io::pcd::check_size(&p, &h).unwrap_err().to_string();
    assert!(e.contains("m.pcd") && e.contains("truncated at byte"), "{e}");
}
