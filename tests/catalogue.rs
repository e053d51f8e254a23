//! Contract section 1: the catalogue is validated before any work, and every
//! problem names the catalogue file and the offending key (and line).

mod common;

use ascdams::Catalogue;
use ascdams::params::VerticalMode;
use common::{CATALOGUE, bin, survey};

/// Writes a variant of the valid catalogue and returns (its load error text, its path).
fn error_of(edit: impl Fn(&str) -> String) -> (String, String) {
    let (dir, _cat) = survey();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, edit(CATALOGUE)).unwrap();
    let e = Catalogue::load(&bad).expect_err("the catalogue must be refused").to_string();
    (e, bad.display().to_string())
}

#[test]
fn a_valid_catalogue_resolves_paths_and_parameters() {
    let (dir, path) = survey();
    let cat = Catalogue::load(&path).unwrap();
    assert_eq!(cat.site.name, "Test Gully");
    assert_eq!(cat.epochs.len(), 2);
    let feb = cat.epoch("2023-02").unwrap();
    assert!(feb.map.is_absolute() && feb.map.exists());
    assert_eq!(feb.map, std::path::absolute(dir.path().join("2023-02/map.laz")).unwrap());
    assert_eq!(feb.params.dem_cell_m, 0.25, "[defaults] applies");
    assert_eq!(feb.end.unwrap().z, None);
    let nov = cat.epoch("2023-11").unwrap();
    assert_eq!(nov.params.dem_cell_m, 0.1, "[epoch.params] overrides");
    assert_eq!(nov.params.vertical, VerticalMode::Factor);
    assert_eq!(nov.date.to_string(), "2023-11-08", "a bare TOML date is accepted");
    assert_eq!(cat.comparisons.len(), 1);
    assert_eq!(cat.default_out_dir(), std::path::PathBuf::from("reports/test-gully"));
}

#[test]
fn unknown_keys_are_named_with_their_line() {
    let (e, file) = error_of(|c| {
        c.replace(
            "start      = [452010.0, 3430040.0, 1650.0]\nend        = [452060.0, 3430050.0]\n",
            "start      = [452010.0, 3430040.0, 1650.0]\nend        = [452060.0, 3430050.0]\nstrat = 1\n",
        )
    });
    assert!(e.contains(&file) && e.contains("strat") && e.contains(":17:"), "{e}");
    let (e, _) = error_of(|c| c.replace("[defaults]\ndem_cell_m = 0.25", "[defaults]\ndem_cel_m = 0.25"));
    assert!(e.contains("defaults") && e.contains("dem_cel_m") && e.contains(":5:"), "{e}");
    let (e, _) = error_of(|c| c.replace("[epoch.params]\ndem_cell_m = 0.1", "[epoch.params]\nwevg_k = 3"));
    assert!(e.contains("epoch[1].params") && e.contains("wevg_k"), "{e}");
    let (e, _) = error_of(|c| format!("{c}\n[extra]\na = 1\n"));
    assert!(e.contains("extra"), "{e}");
}

#[test]
fn a_missing_file_is_named() {
    let (e, file) = error_of(|c| c.replace("2023-02/map.laz", "2023-02/GlobalMap.laz"));
    assert!(
        e.contains(&file) && e.contains("epoch[0].map") && e.contains("GlobalMap.laz") && e.contains("not found"),
        "{e}"
    );
    assert!(e.contains(":11:"), "line of the key: {e}");
}

#[test]
fn a_duplicate_epoch_id_is_named() {
    let (e, file) = error_of(|c| c.replace("id         = \"2023-11\"", "id         = \"2023-02\""));
    assert!(e.contains(&file) && e.contains("epoch[1].id") && e.contains("duplicate"), "{e}");
}

#[test]
fn a_comparison_of_an_unknown_epoch_is_named() {
    let (e, file) = error_of(|c| c.replace("to   = \"2023-11\"", "to   = \"2024-06\""));
    assert!(e.contains(&file) && e.contains("comparison[0].to") && e.contains("2024-06"), "{e}");
}

#[test]
fn a_crs_that_is_not_projected_is_named() {
    let (e, file) = error_of(|c| c.replace("EPSG:32648", "EPSG:4326"));
    assert!(
        e.contains(&file) && e.contains("site.crs") && e.contains("not a projected CRS") && e.contains(":3:"),
        "{e}"
    );
}

#[test]
fn other_problems_are_all_reported_at_once() {
    let (e, _) = error_of(|c| {
        c.replace("id         = \"2023-02\"", "id         = \"feb 2023\"")
            .replace("date       = \"2023-02-10\"", "date       = \"2023-02-30\"")
            .replace("barometer  = \"2023-02/pressure.csv\"\n", "")
    });
    assert!(e.contains("4 problems"), "{e}");
    assert!(e.contains("comparison[0].from"), "a comparison of the renamed epoch: {e}");
    assert!(e.contains("'2023-02-30' is not an ISO date"), "{e}");
    assert!(e.contains("epoch[0].id") && e.contains("epoch[0].date") && e.contains("epoch[0].barometer"), "{e}");
    assert!(e.contains("no end elevation"), "{e}");
}

#[test]
fn check_prints_what_it_found() {
    let (_dir, cat) = survey();
    let out = bin().arg("check").arg(&cat).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("2000 points"), "{stdout}");
    assert!(stdout.contains("50 keyframes") && stdout.contains("49.0 s"), "{stdout}");
    assert!(stdout.contains("500 samples") && stdout.contains("10.0 Hz"), "{stdout}");
    assert!(stdout.contains("100 × 80 px") && stdout.contains("UTM zone 48N"), "{stdout}");
}

#[test]
fn check_exits_non_zero_and_names_a_missing_input() {
    let (dir, cat) = survey();
    std::fs::remove_file(dir.path().join("2023-11/trajectory.csv")).unwrap();
    let out = bin().arg("check").arg(&cat).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("2023-11/trajectory.csv") && stderr.contains("epoch[1].trajectory"), "{stderr}");
}

#[test]
fn check_reports_unreadable_and_mismatched_inputs() {
    let (dir, cat) = survey();
    // a barometer on another clock, a trajectory with a bad row, and a start outside the DOM
    std::fs::write(dir.path().join("2023-02/pressure.csv"), "time,pressure_pa\n5,83000\n6,83001\n").unwrap();
    std::fs::write(dir.path().join("2023-11/trajectory.csv"), "time,x,y,z\n1,0,0,0\n2,oops,0,0\n").unwrap();
    let text = std::fs::read_to_string(&cat).unwrap().replacen("start      = [452010.0", "start      = [451010.0", 1);
    std::fs::write(&cat, text).unwrap();
    let out = bin().arg("check").arg(&cat).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("pressure.csv") && stderr.contains("no overlap"), "{stderr}");
    assert!(
        stderr.contains("2023-11/trajectory.csv: line 3") && stderr.contains("x (column 2) is not a number"),
        "{stderr}"
    );
    assert!(stderr.contains("dom.tif") && stderr.contains("does not cover the start point"), "{stderr}");
    assert!(stderr.contains("3 problems"), "{stderr}");
}
