//! Inverse problem II on shipped synthetic data: a contact in each shaft segment is located
//! within 1 % of l and its level within 5 %, both 95 % intervals covering the truth; data
//! without a contact report none. The studies calibrate the rotor bearings on a contact-free run
//! first (see studies/contact_localization.toml for why).

use std::path::PathBuf;

use drillprobe::record::table::read_parquet;
use drillprobe::study::{runner, Study};

use crate::common::repo;

fn run_variant(name: &str, edits: &[(&str, &str)]) -> (crate::common::TempDir, PathBuf) {
    run_study_variant("contact_localization", name, edits)
}

fn run_study_variant(
    study: &str,
    name: &str,
    edits: &[(&str, &str)],
) -> (crate::common::TempDir, PathBuf) {
    let mut text = std::fs::read_to_string(repo().join(format!("studies/{study}.toml"))).unwrap();
    // a coarser profile keeps the test short; the estimate itself is unchanged
    text = text.replace("profile_points = 10", "profile_points = 3");
    for (a, b) in edits {
        text = text.replace(a, b);
    }
    run_text(name, &text)
}

/// Runs a study file's `text` (written next to the shipped studies, so its relative paths
/// resolve) into a scratch folder; the run must succeed.
fn run_text(name: &str, text: &str) -> (crate::common::TempDir, PathBuf) {
    let path = repo().join("studies").join(format!(".test_{name}.toml"));
    std::fs::write(&path, text).unwrap();
    let study = Study::load(&path);
    std::fs::remove_file(&path).unwrap();
    let out = crate::common::tempdir().unwrap();
    let outcome = runner::run(&study.unwrap(), out.path()).unwrap();
    assert_eq!(outcome.exit_code, 0, "{:?}", outcome.error);
    (out, outcome.folder)
}

fn col(df: &polars::prelude::DataFrame, name: &str) -> Vec<f64> {
    let ca = df.column(name).unwrap().f64().unwrap().clone();
    (0..ca.len())
        .map(|i| ca.get(i).unwrap_or(f64::NAN))
        .collect()
}

#[test]
fn a_contact_in_the_first_segment_is_located_within_1_percent_of_l() {
    let (_dir, folder) = run_variant("loc_seg1", &[]);
    check_located(&folder, 0.80, 0.05, 3);
}

#[test]
fn a_contact_between_j2_and_j1_is_located_within_1_percent_of_l() {
    let (_dir, folder) = run_study_variant("contact_localization_seg2", "loc_seg2", &[]);
    check_located(&folder, 2.05, 0.04, 2);
}

fn check_located(folder: &std::path::Path, x_true: f64, t_true: f64, held_count: usize) {
    let est = read_parquet(&folder.join("tables/contact_estimate.parquet")).unwrap();
    assert!(est.height() >= 1, "a contact must be reported");
    let (x, lo, hi) = (
        col(&est, "position_m"),
        col(&est, "position_ci95_low_m"),
        col(&est, "position_ci95_high_m"),
    );
    let (t, tlo, thi) = (
        col(&est, "level_n_m"),
        col(&est, "level_ci95_low_n_m"),
        col(&est, "level_ci95_high_n_m"),
    );
    let l = 2.43;
    eprintln!(
        "x_c = {} m [{}, {}], T_c0 = {} N m [{}, {}]",
        x[0], lo[0], hi[0], t[0], tlo[0], thi[0]
    );
    assert!((x[0] - x_true).abs() < 0.01 * l, "position {}", x[0]);
    assert!(((t[0] - t_true) / t_true).abs() < 0.05, "level {}", t[0]);
    assert!(
        lo[0] <= x_true && x_true <= hi[0],
        "position interval misses the truth"
    );
    assert!(
        tlo[0] <= t_true && t_true <= thi[0],
        "level interval misses the truth"
    );
    for table in ["contact_screening", "misfit_profile"] {
        assert!(
            read_parquet(&folder.join(format!("tables/{table}.parquet")))
                .unwrap()
                .height()
                >= 3
        );
    }
    let manifest = std::fs::read_to_string(folder.join("manifest.toml")).unwrap();
    assert!(manifest.contains("a contact is detected"));
    // the calibration table: every nuisance unknown, the bearings the study names held
    let cal = read_parquet(&folder.join("tables/calibration.parquet")).unwrap();
    assert_eq!(cal.height(), 4);
    let held = cal
        .column("held_in_localization")
        .unwrap()
        .bool()
        .unwrap()
        .clone();
    assert_eq!(
        (0..held.len())
            .filter(|&i| held.get(i) == Some(true))
            .count(),
        held_count
    );
}

/// The Monte Carlo's study as a single generated case (its `[sweep]` removed): a contact at
/// `x_true` with `t_true`, noise seed `seed`, and the `edits`.
fn run_generated_case(
    name: &str,
    x_true: f64,
    t_true: f64,
    seed: u64,
    edits: &[(&str, &str)],
) -> (crate::common::TempDir, PathBuf) {
    let text =
        std::fs::read_to_string(repo().join("studies/localization_monte_carlo.toml")).unwrap();
    let mut text = text[..text.find("[sweep]").unwrap()].replace(
        "[[truth_contact]]\nposition_m = 1.0\nlevel_n_m = 0.05",
        &format!("[[truth_contact]]\nposition_m = {x_true}\nlevel_n_m = {t_true}"),
    );
    text = text.replacen("seed = 1\n", &format!("seed = {seed}\n"), 1);
    assert!(text.contains(&format!("position_m = {x_true}")));
    for (a, b) in edits {
        assert!(text.contains(a), "{a}");
        text = text.replace(a, b);
    }
    run_text(name, &text)
}

/// Next to the drive a contact trades off against the drive bearing: with all three bearings
/// calibrated on the contact-free run (as the Monte Carlo does) it is located within
/// max(0.5 % of l, 3 σ_CRB) with covering intervals; with the drive bearing free the same data
/// give an estimate several σ_CRB off (measured: 0.1-0.2 m at 0.04-0.10 m) or none.
#[test]
fn a_contact_next_to_the_drive_is_located_with_the_drive_bearing_calibrated() {
    let (x_true, t_true, l): (f64, f64, f64) = (0.06, 0.04, 2.43);
    let result = |folder: &std::path::Path| {
        let r = read_parquet(&folder.join("tables/localization_result.parquet")).unwrap();
        let get = |c: &str| col(&r, c)[0];
        (
            get("position_m"),
            get("position_ci95_low_m"),
            get("position_ci95_high_m"),
            get("level_n_m"),
            get("crb_position_std_m"),
        )
    };
    let (_dir, folder) = run_generated_case("loc_drive", x_true, t_true, 31, &[]);
    let (x, lo, hi, t, crb) = result(&folder);
    eprintln!("calibrated: x_c = {x} [{lo}, {hi}], T_c0 = {t}, sigma_CRB = {crb}");
    let goal = (0.005 * l).max(3.0 * crb);
    assert!((x - x_true).abs() <= goal, "position {x}, goal {goal}");
    assert!(lo <= x_true && x_true <= hi, "interval [{lo}, {hi}]");
    assert!(((t - t_true) / t_true).abs() < 0.05, "level {t}");
    let (_dir, folder) = run_generated_case(
        "loc_drive_free",
        x_true,
        t_true,
        31,
        &[(
            "held = [\"rotor1_friction_n_m\", \"rotor2_friction_n_m\", \"drive_friction_n_m\"]",
            "held = [\"rotor1_friction_n_m\", \"rotor2_friction_n_m\"]",
        )],
    );
    let (x_free, .., crb_free) = result(&folder);
    eprintln!("drive bearing free: x_c = {x_free}, sigma_CRB = {crb_free}");
    assert!(
        !((x_free - x_true).abs() <= (0.005 * l).max(3.0 * crb_free)),
        "with the drive bearing free the estimate {x_free} is expected off"
    );
}

#[test]
fn calibrated_parameters_need_a_calibration_run_and_must_be_unknowns() {
    for (edit, needle, key) in [
        (
            (
                "measurement = \"../data/measurements/clamp_4v_n40_seed1.csv\"\n",
                "",
            ),
            "missing `measurement`",
            "calibration",
        ),
        (
            (
                "held = [\"rotor1_friction_n_m\"",
                "held = [\"shaft_damping\"",
            ),
            "is not one of the [unknowns]",
            "calibration.held",
        ),
        (
            ("clamp_4v_n40_seed1.csv", "no_such_file.csv"),
            "does not exist",
            "calibration.measurement",
        ),
    ] {
        let text = std::fs::read_to_string(repo().join("studies/contact_localization.toml"))
            .unwrap()
            .replace(edit.0, edit.1);
        let path = repo().join("studies/.test_loc_calibration_bad.toml");
        std::fs::write(&path, text).unwrap();
        let err = Study::load(&path);
        std::fs::remove_file(&path).unwrap();
        let err = err.expect_err("must be rejected");
        let msg = err.to_string();
        assert!(msg.contains(needle), "{msg}");
        assert!(
            err.key.as_deref().is_some_and(|k| k.starts_with(key)),
            "{key}: {msg}"
        );
        assert!(err.line.is_some(), "{msg}");
    }
}

#[test]
fn data_without_a_contact_report_none() {
    let (_dir, folder) = run_variant(
        "loc_none",
        &[
            ("contact_seg1_seed11.csv", "clamp_4v_n40_seed2.csv"),
            ("contact_seg1_truth.csv", "clamp_4v_n40_truth.csv"),
        ],
    );
    let est = read_parquet(&folder.join("tables/contact_estimate.parquet")).unwrap();
    assert_eq!(est.height(), 0, "no contact should be reported");
    let manifest = std::fs::read_to_string(folder.join("manifest.toml")).unwrap();
    assert!(manifest.contains("no contact detected"), "{manifest}");
}
