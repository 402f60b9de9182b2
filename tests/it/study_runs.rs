//! Running studies: run folders, manifests, Parquet tables read back, `.rrd` checked with the
//! real rerun tooling of the matching version.

use std::path::{Path, PathBuf};
use std::process::Command;

use drillprobe::record::table::read_parquet;
use drillprobe::study::{runner, Study};
use polars::prelude::*;

use crate::common::{repo, rerun_cli, rrd_print};

fn run_shipped(name: &str, out: &Path) -> PathBuf {
    let study = Study::load(&repo().join("studies").join(name)).unwrap();
    let outcome = runner::run(&study, out).unwrap();
    assert_eq!(outcome.exit_code, 0, "{:?}", outcome.error);
    outcome.folder
}

fn column_f64(df: &DataFrame, name: &str) -> Vec<Option<f64>> {
    let ca = df.column(name).unwrap().f64().unwrap();
    (0..ca.len()).map(|i| ca.get(i)).collect()
}

#[test]
fn table3_study_writes_a_complete_run_folder() {
    let out = crate::common::tempdir().unwrap();
    let folder = run_shipped("table3_natural_frequencies.toml", out.path());
    let manifest: toml::Value =
        toml::from_str(&std::fs::read_to_string(folder.join("manifest.toml")).unwrap()).unwrap();
    assert_eq!(manifest["status"].as_str(), Some("succeeded"));
    assert_eq!(
        manifest["resolved_study"]["solver"]["relative_tolerance"].as_float(),
        Some(1e-14)
    );
    assert_eq!(
        manifest["resolved_study"]["outputs"]["mode_shape_points"].as_integer(),
        Some(244)
    );
    assert!(
        manifest["counters"]["count_evaluations"]
            .as_integer()
            .unwrap()
            > 10
    );
    assert!(manifest["bench"]["rotors"]["rotor2_position_m"]["source"]
        .as_str()
        .unwrap()
        .contains("variant `table3_l1`"));

    let df = read_parquet(&folder.join("tables/natural_frequencies.parquet")).unwrap();
    assert_eq!(df.height(), 10);
    let lambda = column_f64(&df, "lambda");
    let paper = column_f64(&df, "paper_lambda");
    assert_eq!(
        paper[0], None,
        "the paper prints no value for the rigid mode"
    );
    assert_eq!(paper[3], Some(4.3836));
    assert!((lambda[3].unwrap() - 4.3836).abs() < 5e-5);
    let csv = std::fs::read_to_string(folder.join("tables/natural_frequencies.csv")).unwrap();
    assert!(csv.starts_with("mode,lambda,freq_hz,omega_rad_s,paper_lambda,paper_freq_hz,rel_diff"));

    let shapes = read_parquet(&folder.join("tables/mode_shapes.parquet")).unwrap();
    assert_eq!(shapes.height(), 10 * 244);
    let names: Vec<&str> = shapes
        .get_column_names()
        .iter()
        .map(|s| s.as_str())
        .collect();
    assert_eq!(names, vec!["mode", "x_m", "theta"]);
}

#[test]
fn runs_never_overwrite_each_other() {
    let out = crate::common::tempdir().unwrap();
    let a = run_shipped("fig2_friction_law.toml", out.path());
    let b = run_shipped("fig2_friction_law.toml", out.path());
    assert_ne!(a, b);
    assert!(a.join("manifest.toml").is_file() && b.join("manifest.toml").is_file());
    let df = read_parquet(&b.join("tables/friction_law.parquet")).unwrap();
    assert_eq!(df.height(), 1001);
    let psi = column_f64(&df, "psi2");
    assert!(psi.iter().flatten().all(|v| v.abs() <= 1.0 + 1e-15));
}

#[test]
fn a_failing_run_leaves_a_manifest_saying_why() {
    // an output root that is a file: no folder can be made, and the error says where
    let out = crate::common::tempdir().unwrap();
    let blocker = out.path().join("blocked");
    std::fs::write(&blocker, "not a folder").unwrap();
    let study = Study::load(&repo().join("studies/fig2_friction_law.toml")).unwrap();
    let e = runner::run(&study, &blocker).unwrap_err();
    assert!(e.to_string().contains("cannot create a run folder"), "{e}");

    // a reference file that disappears after validation: the run starts, fails, and says why
    let scratch = crate::common::tempdir().unwrap();
    for dir in ["studies", "data/bench", "data/reference"] {
        std::fs::create_dir_all(scratch.path().join(dir)).unwrap();
    }
    for f in [
        "studies/table3_natural_frequencies.toml",
        "data/bench/paper_bench.toml",
        "data/reference/paper_tables.toml",
    ] {
        std::fs::copy(repo().join(f), scratch.path().join(f)).unwrap();
    }
    let study = Study::load(
        &scratch
            .path()
            .join("studies/table3_natural_frequencies.toml"),
    )
    .unwrap();
    std::fs::write(
        scratch.path().join("data/reference/paper_tables.toml"),
        "table3 = 1\n",
    )
    .unwrap();
    let outcome = runner::run(&study, out.path()).unwrap();
    assert_eq!(outcome.exit_code, 1);
    let manifest: toml::Value =
        toml::from_str(&std::fs::read_to_string(outcome.folder.join("manifest.toml")).unwrap())
            .unwrap();
    assert_eq!(manifest["status"].as_str(), Some("failed"));
    assert!(
        manifest["message"]
            .as_str()
            .unwrap()
            .contains("paper_tables.toml"),
        "{manifest}"
    );
    assert!(manifest.get("finished_utc").is_some());
}

#[test]
fn recordings_load_in_the_matching_rerun_tooling() {
    let out = crate::common::tempdir().unwrap();
    let folder = run_shipped("table3_natural_frequencies.toml", out.path());
    let rrd = folder.join("recording.rrd");
    assert!(std::fs::metadata(&rrd).unwrap().len() > 1000);
    let Some(cli) = rerun_cli() else {
        if std::env::var_os("CI").is_some() {
            panic!("rerun CLI 0.36.3 not found in CI: .ci/run installs it into .venv");
        }
        eprintln!("SKIPPED rrd verification: no rerun 0.36.3 CLI (pip install rerun-sdk==0.36.3 into .venv)");
        return;
    };
    let verify = Command::new(&cli)
        .args(["rrd", "verify"])
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(
        verify.status.success(),
        "rrd verify failed: {}",
        String::from_utf8_lossy(&verify.stderr)
    );
    let text = rrd_print(&cli, &rrd);
    for entity in [
        "/modes/mode_01",
        "/modes/mode_10",
        "/frequencies/freq_hz",
        "/frequencies/lambda",
        "/parameters",
        // the run summary document and the blueprint the recording opens on (a blueprint
        // store with a viewport, the time panel on the main timeline, one view per quantity)
        "/summary",
        "/viewport",
        "/time_panel",
        "TimePanelBlueprint:timeline",
        "ViewBlueprint:class_identifier",
        // the time-series views open on their whole timeline
        "TimeAxis:view_range",
    ] {
        assert!(
            text.contains(entity),
            "entity {entity} not in the recording:\n{text}"
        );
    }
    assert!(text.contains("Blueprint,"), "no blueprint store:\n{text}");
}

#[test]
fn table4_study_writes_fit_layout_and_frequency_tables() {
    let out = crate::common::tempdir().unwrap();
    let folder = run_shipped("table4_lumped_frequency_fit.toml", out.path());
    let fit = read_parquet(&folder.join("tables/lumped_fit.parquet")).unwrap();
    assert_eq!(fit.height(), 7);
    let psi = column_f64(&fit, "psi_obj");
    let paper = column_f64(&fit, "paper_psi_obj");
    for (p, q) in psi.iter().zip(&paper) {
        assert!(
            p.unwrap() <= q.unwrap(),
            "Psi {p:?} worse than printed {q:?}"
        );
    }
    let err = column_f64(&fit, "max_rel_freq_err");
    assert!(err.iter().all(|e| e.unwrap() < 1e-4));
    let layout = read_parquet(&folder.join("tables/lumped_layout.parquet")).unwrap();
    assert_eq!(layout.height(), (3..=9).sum::<usize>());
    let freqs = read_parquet(&folder.join("tables/lumped_frequencies.parquet")).unwrap();
    assert_eq!(freqs.height(), (3..=9).sum::<usize>());
    let names: Vec<&str> = freqs
        .get_column_names()
        .iter()
        .map(|s| s.as_str())
        .collect();
    assert_eq!(
        names,
        vec![
            "n_dof",
            "mode",
            "lambda_lumped",
            "lambda_continuous",
            "rel_err"
        ]
    );
}

#[test]
fn table5_study_flags_the_printed_dampers_and_fits_physical_ones() {
    let out = crate::common::tempdir().unwrap();
    let folder = run_shipped("table5_damping_fit.toml", out.path());
    let df = read_parquet(&folder.join("tables/damping_fit.parquet")).unwrap();
    let method = df.column("method").unwrap().str().unwrap().clone();
    let psd = df.column("psd").unwrap().bool().unwrap().clone();
    let stable = df.column("stable").unwrap().bool().unwrap().clone();
    let value = column_f64(&df, "c_value");
    let mut seen = std::collections::BTreeSet::new();
    for i in 0..df.height() {
        let m = method.get(i).unwrap();
        seen.insert(m.to_string());
        match m {
            "paper_table5" => assert!(!psd.get(i).unwrap() && !stable.get(i).unwrap()),
            "convex_modal" | "gradient_nonnegative" => {
                assert!(psd.get(i).unwrap() && stable.get(i).unwrap());
                assert!(value[i].unwrap() >= 0.0);
            }
            _ => {}
        }
    }
    assert_eq!(seen.len(), 4, "{seen:?}");
    let manifest = std::fs::read_to_string(folder.join("manifest.toml")).unwrap();
    assert!(
        manifest.contains("angular impulse"),
        "the impulse used is recorded"
    );
}

#[test]
fn fig3_clamp_study_locks_j1_and_its_three_models_agree() {
    let out = crate::common::tempdir().unwrap();
    let folder = run_shipped("fig3_clamp_test.toml", out.path());
    let sig = read_parquet(&folder.join("tables/signals.parquet")).unwrap();
    // rows 0..3001 are lumped N = 3, then fitted N = 9, then the modal model with 12 modes
    assert_eq!(sig.height(), 3 * 3001);
    let t = column_f64(&sig, "time_s");
    let wn = column_f64(&sig, "rotor1_speed_rad_s");
    let w1 = column_f64(&sig, "drive_speed_rad_s");
    for k in 0..sig.height() {
        if t[k].unwrap() > 1.2 + 1e-9 {
            assert!(wn[k].unwrap().abs() < 1e-9, "J1 moves at {:?}", t[k]);
        }
    }
    // the drive speed at 1.0 s: N = 3 within 2 % of the modal model, N = 9 within 0.2 %
    let (a, b, m) = (
        w1[1000].unwrap(),
        w1[3001 + 1000].unwrap(),
        w1[6002 + 1000].unwrap(),
    );
    assert!(((a - m) / m).abs() < 0.02, "N = 3: {a}, modal: {m}");
    assert!(((b - m) / m).abs() < 0.002, "N = 9: {b}, modal: {m}");
    let summary = read_parquet(&folder.join("tables/summary.parquet")).unwrap();
    assert_eq!(summary.height(), 9);
    // energy balances per side (ERRATA 8) close for every model
    let energy = read_parquet(&folder.join("tables/energy_balance.parquet")).unwrap();
    assert_eq!(energy.height(), 3);
    let (el, e_in) = (
        column_f64(&energy, "electrical_residual_j"),
        column_f64(&energy, "electrical_input_j"),
    );
    let (me, w_m) = (
        column_f64(&energy, "mechanical_residual_j"),
        column_f64(&energy, "motor_mechanical_work_j"),
    );
    for k in 0..3 {
        assert!(el[k].unwrap().abs() < 1e-6 * e_in[k].unwrap(), "row {k}");
        assert!(me[k].unwrap().abs() < 1e-6 * w_m[k].unwrap(), "row {k}");
    }
    let manifest = std::fs::read_to_string(folder.join("manifest.toml")).unwrap();
    for counter in [
        "lumped_n9_fitted_steps",
        "modal_12_rhs_evaluations",
        "lumped_n3_fitted_jacobian_evaluations",
    ] {
        assert!(
            manifest.contains(counter),
            "{counter} missing from the manifest"
        );
    }
}

#[test]
fn r_sensitivity_study_shows_the_bench_never_starts_at_2_ohm() {
    let out = crate::common::tempdir().unwrap();
    let folder = run_shipped("r_sensitivity.toml", out.path());
    let summary = read_parquet(&folder.join("tables/summary.parquet")).unwrap();
    let model = summary.column("model").unwrap().str().unwrap().clone();
    let quantity = summary.column("quantity").unwrap().str().unwrap().clone();
    let before = column_f64(&summary, "mean_before_clamp");
    let mut speeds = std::collections::BTreeMap::new();
    for i in 0..summary.height() {
        if quantity.get(i).unwrap() == "drive_speed_rad_s" {
            speeds.insert(model.get(i).unwrap().to_string(), before[i].unwrap());
        }
    }
    eprintln!("drive speed before the clamp by R: {speeds:?}");
    let w = |r: &str| speeds[&format!("lumped_n9_fitted_r{r}")];
    assert!(w("0.5") > w("1") && w("1") > 1.0, "{speeds:?}");
    assert!(
        w("2").abs() < 1e-3,
        "at 2 ohm the drive should not start: {speeds:?}"
    );
    let manifest = std::fs::read_to_string(folder.join("manifest.toml")).unwrap();
    assert!(
        manifest.contains("still stuck"),
        "the run explains the stall"
    );
}

/// ERRATA 14: once the motor is coupled the low modes sit near 0.4 Hz and 1.65 Hz, and near
/// 1.46 Hz with J1 locked (not the free pendulum's 0.66 / 1.68 Hz).
#[test]
fn coupled_low_modes_match_errata_14_and_the_spectra_are_written() {
    let out = crate::common::tempdir().unwrap();
    let folder = run_shipped("fig3_clamp_test.toml", out.path());
    let lin = read_parquet(&folder.join("tables/linearized_frequencies.parquet")).unwrap();
    let model = lin.column("model").unwrap().str().unwrap().clone();
    let state = lin.column("state").unwrap().str().unwrap().clone();
    let rank = lin.column("rank").unwrap().i64().unwrap().clone();
    let f = column_f64(&lin, "freq_hz");
    let mut checked = 0;
    for i in 0..lin.height() {
        let expected = match (state.get(i).unwrap(), rank.get(i).unwrap()) {
            ("free", 1) => Some((0.43, 0.05)),
            ("free", 2) => Some((1.65, 0.02)),
            ("rotor1_locked", 1) => Some((1.46, 0.02)),
            _ => None,
        };
        if let Some((e, tol)) = expected {
            let v = f[i].unwrap();
            assert!(
                ((v - e) / e).abs() < tol,
                "{} {} rank {}: {v} Hz vs {e}",
                model.get(i).unwrap(),
                state.get(i).unwrap(),
                rank.get(i).unwrap()
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 9);
    let peaks = read_parquet(&folder.join("tables/spectral_peaks.parquet")).unwrap();
    assert!(peaks.height() >= 10);
    let spectra = read_parquet(&folder.join("tables/spectra.parquet")).unwrap();
    assert!(spectra.height() > 100);
}
