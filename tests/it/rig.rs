//! The test rig (issue 35): the MAT v5 reader and its units, the top speed's glitch masking,
//! the noise estimate, the rig operator's sensitivities against finite differences, and a
//! synthetic rig record (written here as a MAT file) recovered within its intervals by the
//! `rig_identify` study.

use std::path::Path;
use std::process::Command;
use std::sync::Arc;

use drillprobe::forward::rig::{RigOperator, TorqueSensor};
use drillprobe::forward::{Channel, ForwardOperator};
use drillprobe::mat_record::{read_mat_columns, RecordUnit};
use drillprobe::numerics::ode::IntegratorSettings;
use drillprobe::rig::hygiene::{clean, noise_sigma, GlitchSettings};
use drillprobe::rig::{RigInput, RigModel, RigParameter};

/// Writes an uncompressed MAT v5 file of double column vectors (the format's level-5 layout:
/// a 128-byte header, then one miMATRIX element per variable).
fn write_mat(path: &Path, vars: &[(&str, &[f64])]) {
    let mut b: Vec<u8> = Vec::new();
    let mut text = b"MATLAB 5.0 MAT-file, written by the drillprobe tests".to_vec();
    text.resize(116, b' ');
    b.extend(text);
    b.extend([0u8; 8]);
    b.extend(0x0100u16.to_le_bytes());
    b.extend(b"IM");
    let tag = |out: &mut Vec<u8>, ty: u32, n: u32| {
        out.extend(ty.to_le_bytes());
        out.extend(n.to_le_bytes());
    };
    for (name, values) in vars {
        let mut m: Vec<u8> = Vec::new();
        tag(&mut m, 6, 8); // miUINT32 array flags: class mxDOUBLE_CLASS (6)
        m.extend(6u32.to_le_bytes());
        m.extend(0u32.to_le_bytes());
        tag(&mut m, 5, 8); // miINT32 dimensions: n × 1
        m.extend((values.len() as i32).to_le_bytes());
        m.extend(1i32.to_le_bytes());
        tag(&mut m, 1, name.len() as u32); // miINT8 name, padded to 8
        m.extend(name.as_bytes());
        while !m.len().is_multiple_of(8) {
            m.push(0);
        }
        tag(&mut m, 9, 8 * values.len() as u32); // miDOUBLE real part
        for v in *values {
            m.extend(v.to_le_bytes());
        }
        tag(&mut b, 14, m.len() as u32);
        b.extend(m);
    }
    std::fs::write(path, b).unwrap();
}

#[test]
fn mat_reader_converts_units_and_names_bad_variables() {
    let dir = crate::common::tempdir().unwrap();
    let p = dir.path().join("r.mat");
    let t: Vec<f64> = (0..50).map(|k| k as f64 * 1e-3).collect();
    let rpm: Vec<f64> = (0..50).map(|k| 60.0 + k as f64).collect();
    let kn: Vec<f64> = vec![0.5; 50];
    let short = vec![1.0; 49];
    write_mat(&p, &[("T", &t), ("W", &rpm), ("F", &kn), ("S", &short)]);
    let cols = read_mat_columns(
        &p,
        &[
            ("T".into(), RecordUnit::Second),
            ("W".into(), RecordUnit::Rpm),
            ("F".into(), RecordUnit::Kilonewton),
        ],
    )
    .unwrap();
    assert_eq!(cols[0], t);
    for (k, v) in cols[1].iter().enumerate() {
        // 60 rpm = 2π rad/s
        let want = (60.0 + k as f64) * std::f64::consts::PI / 30.0;
        assert!((v - want).abs() < 1e-12, "{v} vs {want}");
    }
    assert!(cols[1][0] - 2.0 * std::f64::consts::PI < 1e-12);
    assert_eq!(cols[2][0], 500.0);
    let missing = read_mat_columns(&p, &[("Nope".into(), RecordUnit::Second)]).unwrap_err();
    let msg = missing.to_string();
    assert!(
        msg.contains("`Nope`") && msg.contains("T, W, F, S"),
        "{msg}"
    );
    let uneven = read_mat_columns(
        &p,
        &[
            ("T".into(), RecordUnit::Second),
            ("S".into(), RecordUnit::Second),
        ],
    )
    .unwrap_err()
    .to_string();
    assert!(
        uneven.contains("`S`") && uneven.contains("49 samples"),
        "{uneven}"
    );
    std::fs::write(dir.path().join("bad.mat"), b"not a mat file at all").unwrap();
    let bad = read_mat_columns(
        &dir.path().join("bad.mat"),
        &[("T".into(), RecordUnit::Second)],
    )
    .unwrap_err()
    .to_string();
    assert!(bad.contains("not a readable MAT v5 file"), "{bad}");
}

/// A slow top speed with isolated spikes and one toggling stretch.
fn glitched() -> (Vec<f64>, Vec<f64>, Vec<usize>, (usize, usize)) {
    let n = 4000;
    let truth: Vec<f64> = (0..n)
        .map(|k| 8.0 + 3.0 * (2.0 * std::f64::consts::PI * 1.5 * k as f64 * 1e-3).sin())
        .collect();
    let mut x = truth.clone();
    let spikes = vec![300, 900, 1500, 2100, 3700];
    for &i in &spikes {
        x[i] = -20.0;
    }
    // toggling between the reading and −18 rad/s, every 7th sample over 2600..2900
    let stretch = (2600, 2600 + 7 * 42);
    for i in (stretch.0..=stretch.1).step_by(7) {
        x[i] = -18.0;
    }
    (truth, x, spikes, stretch)
}

#[test]
fn glitches_are_found_counted_and_replaced() {
    let (truth, x, spikes, stretch) = glitched();
    let c = clean(&x, &GlitchSettings::default());
    assert_eq!(c.spikes, spikes.len(), "isolated spikes");
    assert_eq!(c.toggling, vec![stretch], "one toggling stretch");
    for &i in &spikes {
        assert!(c.masked[i]);
        assert!(
            (c.values[i] - truth[i]).abs() < 0.02,
            "spike {i}: {} vs {}",
            c.values[i],
            truth[i]
        );
    }
    assert_eq!(c.masked_count(), spikes.len() + (stretch.1 - stretch.0 + 1));
    // outside the glitches nothing changes
    for i in (0..x.len()).filter(|&i| !c.masked[i]) {
        assert_eq!(c.values[i], x[i]);
    }
    // a clean signal has none
    let none = clean(&truth, &GlitchSettings::default());
    assert_eq!(none.masked_count(), 0);
}

#[test]
fn noise_sigma_is_read_off_a_smooth_signal() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let x: Vec<f64> = (0..20000)
        .map(|k| {
            let t = k as f64 * 1e-3;
            let u: f64 = (0..12).map(|_| rng.random::<f64>()).sum::<f64>() - 6.0;
            5.0 * (2.0 * std::f64::consts::PI * 2.0 * t).sin() + 0.01 * u
        })
        .collect();
    let s = noise_sigma(&x);
    assert!((s / 0.01 - 1.0).abs() < 0.05, "sigma {s}");
}

fn truth_model() -> RigModel {
    RigModel {
        shaft_stiffness_n_m_per_rad: 2.5,
        bit_inertia_kg_m2: 0.003,
        shaft_damping_n_m_s_per_rad: 0.05,
        friction_radius_m: 0.005,
        dynamic_ratio: 0.6,
        threshold_speed_rad_s: 1.5,
        regularization_speed_rad_s: 0.05,
        bit_viscous_damping_n_m_s_per_rad: 0.002,
    }
}

fn input(n: usize, dt: f64) -> RigInput {
    let t: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
    let top = t
        .iter()
        .map(|t| 2.5 + 2.2 * (2.0 * std::f64::consts::PI * 1.5 * t).sin())
        .collect();
    let w = t
        .iter()
        .map(|t| 500.0 + 60.0 * (2.0 * std::f64::consts::PI * 0.7 * t).sin())
        .collect();
    RigInput {
        time_s: Arc::new(t),
        top_speed_rad_s: Arc::new(top),
        weight_on_bit_n: Arc::new(w),
    }
}

#[test]
fn rig_sensitivities_match_finite_differences() {
    let settings = IntegratorSettings {
        rtol: 1e-12,
        atol: 1e-14,
        sensitivity_error_control: true,
        ..IntegratorSettings::default()
    };
    for sensor in [TorqueSensor::Shaft, TorqueSensor::BitFriction] {
        let mut op = RigOperator::new(truth_model(), input(800, 1e-3), 4.0, 1.5, settings)
            .with_sensor(sensor);
        op.set_sample_times_s((0..80).map(|k| k as f64 * 1e-2).collect());
        sensitivities_match(&op);
    }
}

fn sensitivities_match(op: &RigOperator) {
    let wrt = RigParameter::ALL;
    let sp = op.predict_with_sensitivities(&Channel::RIG, &wrt).unwrap();
    for (q, &p) in wrt.iter().enumerate() {
        let v = op.value(p);
        let h = 1e-5 * v.abs().max(1e-3);
        let at = |x: f64| {
            let mut o = op.clone();
            o.set_value(p, x);
            o.predict(&Channel::RIG).unwrap().signals
        };
        let (up, dn) = (at(v + h), at(v - h));
        for c in 0..2 {
            let scale = sp.sensitivities[c][q]
                .iter()
                .fold(0.0f64, |m, s| m.max(s.abs()));
            for k in 0..up[c].len() {
                let fd = (up[c][k] - dn[c][k]) / (2.0 * h);
                let a = sp.sensitivities[c][q][k];
                assert!(
                    (fd - a).abs() <= 1e-3 * scale + 1e-9,
                    "{p:?} channel {c} sample {k}: {a} vs fd {fd} (scale {scale})"
                );
            }
        }
    }
}

/// The `[rig.variables]` of the test records (the bit speed under `bit`).
fn variables(bit: &str) -> String {
    format!(
        r#"[rig.variables]
time = {{ variable = "time", unit = "s" }}
top_speed = {{ variable = "top", unit = "rpm" }}
bit_speed = {{ variable = "{bit}", unit = "rpm" }}
bit_torque = {{ variable = "tob", unit = "N m" }}
weight_on_bit = {{ variable = "wob", unit = "N" }}
"#
    )
}

/// A synthetic rig record: the truth on an input sampled at 10 kHz with a tight tolerance,
/// read at 1 kHz with noise, the top speed with spikes (the estimator sees the 1 kHz, masked
/// input: no inverse crime).
fn write_synthetic_record(path: &Path, sigma: [f64; 2]) {
    use rand::{Rng, SeedableRng};
    let fine = input(60001, 1e-4);
    let settings = IntegratorSettings {
        rtol: 1e-10,
        atol: 1e-12,
        ..IntegratorSettings::default()
    };
    let mut op = RigOperator::new(truth_model(), fine.clone(), 2.5, 2.4, settings);
    let t: Vec<f64> = (0..6000).map(|k| k as f64 * 1e-3).collect();
    op.set_sample_times_s(t.clone());
    let p = op.predict(&Channel::RIG).unwrap().signals;
    let mut rng = rand::rngs::StdRng::seed_from_u64(35);
    let mut noise = |s: f64| s * ((0..12).map(|_| rng.random::<f64>()).sum::<f64>() - 6.0);
    let rpm = 30.0 / std::f64::consts::PI;
    let bit: Vec<f64> = p[0].iter().map(|v| (v + noise(sigma[0])) * rpm).collect();
    let tob: Vec<f64> = p[1].iter().map(|v| v + noise(sigma[1])).collect();
    let mut top: Vec<f64> = (0..6000)
        .map(|k| fine.top_speed_rad_s[10 * k] * rpm)
        .collect();
    for i in [700, 1900, 2500, 4100] {
        top[i] = -200.0;
    }
    let wob: Vec<f64> = (0..6000).map(|k| fine.weight_on_bit_n[10 * k]).collect();
    write_mat(
        path,
        &[
            ("time", &t),
            ("top", &top),
            ("bit", &bit),
            ("tob", &tob),
            ("wob", &wob),
        ],
    );
}

#[test]
fn a_synthetic_rig_record_is_recovered_within_its_intervals() {
    let dir = crate::common::tempdir().unwrap();
    let base = dir.path();
    let mat = base.join("rig.mat");
    let sigma = [0.05, 0.01];
    write_synthetic_record(&mat, sigma);
    let study = base.join("rig.toml");
    std::fs::write(
        &study,
        format!(
            r#"[study]
kind = "rig_identify"
[rig]
file = "rig.mat"
{}[rig.model]
shaft_stiffness_n_m_per_rad = 2.3
bit_inertia_kg_m2 = 0.0033
shaft_damping_n_m_s_per_rad = 0.055
friction_radius_m = 0.0052
dynamic_ratio = 0.65
threshold_speed_rad_s = 1.4
regularization_speed_rad_s = 0.05
bit_viscous_damping_n_m_s_per_rad = 0.0022
[windows]
fit = [0.5, 3.5]
predict = [[3.5, 5.9]]
[identify]
laws = ["stribeck_viscous"]
first_window_s = 0.4
sigma = [{}, {}]
[estimation]
equation_error_rounds = 1
max_iterations = 100
"#,
            variables("bit"),
            sigma[0],
            sigma[1]
        ),
    )
    .unwrap();
    let out = base.join("runs");
    let o = Command::new(env!("CARGO_BIN_EXE_drillprobe"))
        .args([
            "run",
            study.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    let run = std::fs::read_dir(out.join("rig"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let manifest = std::fs::read_to_string(run.join("manifest.toml")).unwrap_or_default();
    assert_eq!(o.status.code(), Some(0), "{stderr}\n{manifest}");
    let est = std::fs::read_to_string(run.join("tables/estimates.csv")).unwrap();
    let m = truth_model();
    let truth = [
        ("shaft_stiffness_n_m_per_rad", m.shaft_stiffness_n_m_per_rad),
        ("bit_inertia_kg_m2", m.bit_inertia_kg_m2),
        ("shaft_damping_n_m_s_per_rad", m.shaft_damping_n_m_s_per_rad),
        ("friction_radius_m", m.friction_radius_m),
        ("dynamic_ratio", m.dynamic_ratio),
        ("threshold_speed_rad_s", m.threshold_speed_rad_s),
        (
            "bit_viscous_damping_n_m_s_per_rad",
            m.bit_viscous_damping_n_m_s_per_rad,
        ),
    ];
    let header: Vec<&str> = est.lines().next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    for (name, value) in truth {
        let row: Vec<&str> = est
            .lines()
            .find(|l| l.starts_with(&format!("{name},")))
            .unwrap_or_else(|| panic!("{name} not estimated: {est}"))
            .split(',')
            .collect();
        let (lo, hi): (f64, f64) = (
            row[col("ci95_low")].parse().unwrap(),
            row[col("ci95_high")].parse().unwrap(),
        );
        let e: f64 = row[col("estimate")].parse().unwrap();
        assert!(
            lo <= value && value <= hi,
            "{name}: truth {value} outside [{lo}, {hi}] (estimate {e})"
        );
        assert!(
            hi - lo < 0.5 * value,
            "{name}: interval [{lo}, {hi}] too wide to mean anything"
        );
    }
    let glitches = std::fs::read_to_string(run.join("tables/glitches.csv")).unwrap();
    let row: Vec<&str> = glitches.lines().nth(1).unwrap().split(',').collect();
    assert_eq!(row[1], "4", "four spikes masked: {glitches}");
    let windows = std::fs::read_to_string(run.join("tables/windows.csv")).unwrap();
    assert!(windows.lines().count() == 3, "{windows}");
    assert!(windows.contains("predict"), "{windows}");
}

#[test]
fn a_rig_study_with_a_wrong_variable_or_no_record_is_bad_input() {
    let dir = crate::common::tempdir().unwrap();
    let mat = dir.path().join("r.mat");
    let t: Vec<f64> = (0..200).map(|k| k as f64 * 1e-3).collect();
    let ones = vec![1.0; 200];
    write_mat(
        &mat,
        &[
            ("time", &t),
            ("top", &ones),
            ("bit", &ones),
            ("tob", &ones),
            ("wob", &ones),
        ],
    );
    let study = |file: &str, bit: &str| {
        let variables = variables(bit);
        format!(
            r#"[study]
kind = "rig_identify"
[rig]
file = "{file}"
source = "get it from the rig's repository"
{variables}[rig.model]
shaft_stiffness_n_m_per_rad = 2.0
bit_inertia_kg_m2 = 0.004
shaft_damping_n_m_s_per_rad = 0.04
friction_radius_m = 0.0045
dynamic_ratio = 0.7
threshold_speed_rad_s = 1.2
regularization_speed_rad_s = 0.05
[windows]
fit = [0.0, 0.15]
predict = []
"#
        )
    };
    for (tag, text, needles) in [
        (
            "variable",
            study("r.mat", "Bit_Speed"),
            vec![
                "rig.variables.bit_speed",
                "`Bit_Speed`",
                "time, top, bit, tob, wob",
            ],
        ),
        (
            "record",
            study("missing.mat", "bit"),
            vec![
                "rig.file",
                "missing.mat",
                "does not exist",
                "get it from the rig's repository",
            ],
        ),
    ] {
        let p = dir.path().join(format!("{tag}.toml"));
        std::fs::write(&p, text).unwrap();
        let out = dir.path().join(format!("runs_{tag}"));
        let o = Command::new(env!("CARGO_BIN_EXE_drillprobe"))
            .args(["run", p.to_str().unwrap(), "--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{tag}: {err}");
        for n in needles {
            assert!(err.contains(n), "{tag}: `{n}` not in {err}");
        }
        assert!(
            err.contains(&format!("{tag}.toml")),
            "{tag}: the study file is named: {err}"
        );
    }
}
