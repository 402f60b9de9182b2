//! Inverse problem I: measurement files, synthetic data, estimation targets on shipped data.

use std::path::{Path, PathBuf};

use drillprobe::measurement::Measurement;
use drillprobe::record::table::read_parquet;
use drillprobe::study::{runner, Study};
use polars::prelude::*;

use crate::common::repo;

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn measurement_files_are_validated_with_file_row_and_column() {
    let d = crate::common::tempdir().unwrap();
    let good = "time_s,voltage_v,current_a,drive_speed_rad_s\n0,4,0,0\n0.001,4,2.5,0.01\n0.003,4,2.4,0.05\n";
    let m = Measurement::read(&write(d.path(), "good.csv", good)).unwrap();
    assert_eq!(m.len(), 3);
    assert_eq!(m.time_s[2], 0.003, "non-uniform sampling is allowed");
    // current alone is enough
    let m = Measurement::read(&write(
        d.path(),
        "i.csv",
        "time_s,voltage_v,current_a\n0,4,0\n0.001,4,1\n",
    ))
    .unwrap();
    assert!(m.drive_speed_rad_s.is_none());
    for (name, text, row, column, words) in [
        (
            "no_time.csv",
            "voltage_v,current_a\n4,0\n",
            None,
            Some("time_s"),
            "missing",
        ),
        (
            "no_volt.csv",
            "time_s,current_a\n0,0\n",
            None,
            Some("voltage_v"),
            "missing",
        ),
        (
            "back.csv",
            "time_s,voltage_v,current_a\n0,4,0\n0.002,4,1\n0.001,4,1\n",
            Some(3),
            Some("time_s"),
            "increase",
        ),
        (
            "nan.csv",
            "time_s,voltage_v,current_a\n0,4,0\n0.001,4,NaN\n",
            Some(2),
            Some("current_a"),
            "non-finite",
        ),
        (
            "text.csv",
            "time_s,voltage_v,current_a\n0,4,0\n0.001,4,abc\n",
            Some(2),
            Some("current_a"),
            "non-numeric",
        ),
        (
            "units.csv",
            "time_ms,voltage_v,current_a\n0,4,0\n",
            None,
            Some("time_ms"),
            "unknown unit",
        ),
        (
            "rpm.csv",
            "time_s,voltage_v,drive_speed_rpm\n0,4,0\n",
            None,
            Some("drive_speed_rpm"),
            "unknown unit",
        ),
        (
            "none.csv",
            "time_s,voltage_v\n0,4\n",
            None,
            None,
            "nothing to estimate",
        ),
        (
            "header_only.csv",
            "time_s,voltage_v,current_a\n",
            None,
            None,
            "no rows",
        ),
        ("empty.csv", "", None, None, "empty"),
    ] {
        let p = write(d.path(), name, text);
        let e = Measurement::read(&p).unwrap_err();
        let msg = e.to_string();
        assert_eq!(e.file, p, "{msg}");
        assert_eq!(e.row, row, "{name}: {msg}");
        assert_eq!(e.column.as_deref(), column, "{name}: {msg}");
        assert!(msg.contains(words), "{name}: {msg}");
    }
    let e = Measurement::read(&d.path().join("absent.csv")).unwrap_err();
    assert!(e.to_string().contains("does not exist"));
    // Parquet round trip through the sink
    let table = m.to_table("round_trip");
    table.write(d.path()).unwrap();
    let back = Measurement::read(&d.path().join("round_trip.parquet")).unwrap();
    assert_eq!(back.current_a, m.current_a);
}

fn run(path: &Path, out: &Path) -> PathBuf {
    let study = Study::load(path).unwrap();
    let outcome = runner::run(&study, out).unwrap();
    assert!(outcome.exit_code == 0, "{:?}", outcome.error);
    outcome.folder
}

fn f64_col(df: &DataFrame, name: &str) -> Vec<f64> {
    let ca = df.column(name).unwrap().f64().unwrap().clone();
    (0..ca.len())
        .map(|i| ca.get(i).unwrap_or(f64::NAN))
        .collect()
}

#[test]
fn shipped_synthetic_data_regenerates_from_its_study() {
    // the study in studies/synthetic/ reproduces the shipped file (same seed, same model)
    let out = crate::common::tempdir().unwrap();
    let folder = run(
        &repo().join("studies/synthetic/clamp_4v_n40_seed1.toml"),
        out.path(),
    );
    let made = read_parquet(&folder.join("tables/measurement.parquet")).unwrap();
    let shipped =
        Measurement::read(&repo().join("data/measurements/clamp_4v_n40_seed1.csv")).unwrap();
    let current = f64_col(&made, "current_a");
    assert_eq!(current.len(), shipped.len());
    let worst = current
        .iter()
        .zip(shipped.current_a.as_ref().unwrap())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    // the same seed and model give the same noise (a changed seed moves a sample by ~σ = 5 mA);
    // the trajectory itself is reproduced to the truth's integration tolerance (rtol 1e-9), not
    // bit for bit: the dense LU's pivoting order enters it (7.5e-9 A when the dense backend
    // moved from faer's full-pivoting LU to nalgebra's partial-pivoting one)
    assert!(worst < 1e-7, "regenerated data differ by {worst}");
    let truth = read_parquet(&folder.join("tables/truth.parquet")).unwrap();
    assert_eq!(
        truth.height(),
        drillprobe::coupled::parameters::BenchParameter::ALL.len()
    );
    let manifest = std::fs::read_to_string(folder.join("manifest.toml")).unwrap();
    assert!(
        manifest.contains("seed = 1") && manifest.contains("lumped_n40"),
        "seed and truth model recorded"
    );
    assert!(
        std::fs::metadata(repo().join("data/measurements/clamp_4v_n40_seed1.csv"))
            .unwrap()
            .len()
            < 1_000_000
    );
}

/// Estimates on the shipped data set `seed`: (parameter, estimate, low, high, truth).
fn estimate_on_seed(seed: u32, out: &Path) -> Vec<(String, f64, f64, f64, f64)> {
    let text = std::fs::read_to_string(repo().join("studies/estimate_clamp_4v.toml"))
        .unwrap()
        .replace("seed1", &format!("seed{seed}"));
    let path = repo()
        .join("studies")
        .join(format!(".test_estimate_seed{seed}.toml"));
    std::fs::write(&path, text).unwrap();
    let study = Study::load(&path);
    std::fs::remove_file(&path).unwrap();
    let outcome = runner::run(&study.unwrap(), out).unwrap();
    assert_eq!(outcome.exit_code, 0, "{:?}", outcome.error);
    let df = read_parquet(&outcome.folder.join("tables/estimates.parquet")).unwrap();
    let names = df.column("parameter").unwrap().str().unwrap().clone();
    let (e, lo, hi, t) = (
        f64_col(&df, "estimate"),
        f64_col(&df, "ci95_low"),
        f64_col(&df, "ci95_high"),
        f64_col(&df, "truth"),
    );
    (0..df.height())
        .map(|i| (names.get(i).unwrap().to_string(), e[i], lo[i], hi[i], t[i]))
        .collect()
}

#[test]
fn estimation_targets_on_shipped_data_and_honest_intervals_over_seeds() {
    let out = crate::common::tempdir().unwrap();
    let (mut covered, mut total) = (0, 0);
    for seed in 1..=5 {
        for (name, e, lo, hi, t) in estimate_on_seed(seed, out.path()) {
            let rel = (e - t) / t;
            eprintln!(
                "seed {seed}: {name} = {e:.6} (truth {t}, {:+.3}%), 95% [{lo:.6}, {hi:.6}]",
                100.0 * rel
            );
            if name == "armature_resistance_ohm" || name == "drive_friction_n_m" {
                assert!(rel.abs() < 0.01, "seed {seed}: {name} off by {rel}");
            }
            total += 1;
            if lo <= t && t <= hi {
                covered += 1;
            }
        }
    }
    eprintln!("95% intervals covering the truth: {covered}/{total}");
    // 20 intervals: with honest 95% intervals P(≤ 16 cover) < 2%
    assert!(covered >= 17, "{covered}/{total}");
}

#[test]
fn a_non_identifiable_request_is_reported_as_such() {
    // k_t, k_e and R from the drive speed alone: the speed sees only k_t/R and k_t k_e/R
    let text = std::fs::read_to_string(repo().join("studies/estimate_clamp_4v.toml")).unwrap();
    let start = text.find("[unknowns]").unwrap();
    let text = format!(
        "{}[unknowns]\narmature_resistance_ohm = {{ initial = 1.0, lower = 0.1, upper = 10.0 }}\ntorque_constant_n_m_per_a = {{ initial = 0.12, lower = 0.01, upper = 1.0 }}\nback_emf_constant_v_s_per_rad = {{ initial = 0.06, lower = 0.01, upper = 1.0 }}\n",
        &text[..start]
    )
    .replace("truth = ", "channels = [\"drive_speed_rad_s\"]\ntruth = ");
    let path = repo().join("studies/.test_nonidentifiable.toml");
    std::fs::write(&path, text).unwrap();
    let study = Study::load(&path);
    std::fs::remove_file(&path).unwrap();
    let out = crate::common::tempdir().unwrap();
    let outcome = runner::run(&study.unwrap(), out.path()).unwrap();
    let manifest = std::fs::read_to_string(outcome.folder.join("manifest.toml")).unwrap();
    // not a failure; with the bearing levels held, the speed alone leaves χ²/n ≈ 1.5, at the
    // adequacy threshold: either status is a truthful report
    assert!(
        manifest.contains("status = \"succeeded_with_warnings\"")
            || manifest.contains("status = \"model_inadequate\""),
        "{manifest}"
    );
    assert!(manifest.contains("not identifiable"), "{manifest}");
    let df = read_parquet(&outcome.folder.join("tables/estimates.parquet")).unwrap();
    let ident = df.column("identifiable").unwrap().bool().unwrap().clone();
    assert!(
        (0..ident.len()).any(|i| ident.get(i) == Some(false)),
        "some parameter must be flagged"
    );
}

#[test]
fn estimate_studies_reject_bad_input_before_running() {
    let base = std::fs::read_to_string(repo().join("studies/estimate_clamp_4v.toml")).unwrap();
    for (edit_from, edit_to, key, words) in [
        (
            "armature_resistance_ohm = {",
            "armature_resistence_ohm = {",
            "unknowns.armature_resistence_ohm",
            "unknown parameter",
        ),
        (
            "initial = 1.0, lower = 0.1",
            "initial = 0.05, lower = 0.1",
            "unknowns.armature_resistance_ohm",
            "lower <= initial",
        ),
        (
            "clamp_4v_n40_seed1.csv",
            "nowhere.csv",
            "measurement.file",
            "does not exist",
        ),
        (
            "current_sigma_a = 0.005",
            "current_sigma_a = 0.0",
            "noise",
            "sigma > 0",
        ),
        ("n_dof = 9", "n_dof = 2", "estimator.n_dof", "3..=200"),
    ] {
        let path = repo().join("studies/.test_bad_estimate.toml");
        std::fs::write(&path, base.replace(edit_from, edit_to)).unwrap();
        let e = Study::load(&path).unwrap_err();
        std::fs::remove_file(&path).unwrap();
        let msg = e.to_string();
        assert!(
            e.key.as_deref().is_some_and(|k| k.starts_with(key)),
            "{key}: {msg}"
        );
        assert!(msg.contains(words), "{key}: {msg}");
        assert!(e.line.is_some(), "{msg}");
    }
}

#[test]
fn an_encoder_quantizes_the_drive_speed_to_whole_counts_per_sample() {
    // the synthetic generator with a 2000-count encoder and no other speed noise: every speed
    // sample is a whole number of counts per sample interval, and its running sum follows the
    // unquantized speed's to within one count plus the rectangle rule's error
    let base = std::fs::read_to_string(repo().join("studies/synthetic/clamp_4v_n40_seed1.toml"))
        .unwrap()
        .replace(
            "drive_speed_sigma_rad_s = 0.01",
            "drive_speed_sigma_rad_s = 0.0",
        );
    assert!(base.contains("drive_speed_sigma_rad_s = 0.0"));
    let counts = 2000u32;
    let quantized = base.replace(
        "drive_speed_sigma_rad_s = 0.0",
        &format!("drive_speed_sigma_rad_s = 0.0\nencoder_counts_per_rev = {counts}"),
    );
    let out = crate::common::tempdir().unwrap();
    let speeds: Vec<Vec<f64>> = [("plain", base), ("encoder", quantized)]
        .iter()
        .map(|(tag, text)| {
            let path = repo().join(format!("studies/synthetic/.test_encoder_{tag}.toml"));
            std::fs::write(&path, text).unwrap();
            let study = Study::load(&path);
            std::fs::remove_file(&path).unwrap();
            let outcome = runner::run(&study.unwrap(), out.path()).unwrap();
            assert_eq!(outcome.exit_code, 0, "{:?}", outcome.error);
            let m = read_parquet(&outcome.folder.join("tables/measurement.parquet")).unwrap();
            f64_col(&m, "drive_speed_rad_s")
        })
        .collect();
    let (true_speed, encoder) = (&speeds[0], &speeds[1]);
    let q = 2.0 * std::f64::consts::PI / counts as f64;
    let dt = 1e-3;
    let mut sum_true = 0.0;
    let mut sum_enc = 0.0;
    let mut worst: f64 = 0.0;
    let mut differs = 0;
    for (k, (w, e)) in true_speed.iter().zip(encoder).enumerate().skip(1) {
        let n = e * dt / q;
        assert!((n - n.round()).abs() < 1e-6, "sample {k}: {n} counts");
        sum_true += w * dt;
        sum_enc += e * dt;
        worst = worst.max((sum_true - sum_enc).abs());
        if (w - e).abs() > 1e-9 {
            differs += 1;
        }
    }
    assert!(
        worst <= q + 0.01,
        "running sums differ by {worst} rad (one count {q})"
    );
    assert!(
        differs > true_speed.len() / 2,
        "quantization must change the samples"
    );
}
