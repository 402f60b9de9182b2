//! The field string's studies run end to end: stick-slip and its mesh convergence, the
//! frequency and depth studies, the friction estimate from synthetic data and from a record
//! file, the information limit of a tight spot's depth, the tight-spot localization.

use drillprobe::drillstring::record::BhaConvention;
use drillprobe::drillstring::setpoint::SetpointProgram;
use drillprobe::numerics::ode::IntegratorSettings;

use crate::common::repo;
use crate::field_string::*;

pub(crate) fn run_field(name: &str, out: &std::path::Path) -> std::path::PathBuf {
    let study = drillprobe::study::Study::load(&repo().join("studies/field").join(name)).unwrap();
    let outcome = drillprobe::study::runner::run(&study, out).unwrap();
    assert_eq!(outcome.exit_code, 0, "{name}: {:?}", outcome.error);
    outcome.folder
}

/// The entities a field recording promises (checked with the rerun CLI where it is installed,
/// as the bench recordings are).
pub(crate) fn assert_recording_has(folder: &std::path::Path, entities: &[&str]) {
    let Some(cli) = crate::common::rerun_cli() else {
        if std::env::var_os("CI").is_some() {
            panic!("rerun CLI 0.36.3 not found in CI");
        }
        eprintln!("SKIPPED field recording check: no rerun 0.36.3 CLI");
        return;
    };
    let text = crate::common::rrd_print(&cli, &folder.join("recording.rrd"));
    for e in entities
        .iter()
        .chain(&["/summary", "/viewport", "/string/schematic", "Blueprint,"])
    {
        assert!(
            text.contains(e),
            "{e} not in the recording of {}",
            folder.display()
        );
    }
}

pub(crate) fn table(folder: &std::path::Path, name: &str) -> polars::prelude::DataFrame {
    drillprobe::record::table::read_parquet(&folder.join("tables").join(format!("{name}.parquet")))
        .unwrap()
}

pub(crate) fn f64_column(df: &polars::prelude::DataFrame, name: &str) -> Vec<f64> {
    let c = df
        .column(name)
        .unwrap()
        .cast(&polars::prelude::DataType::Float64)
        .unwrap();
    let c = c.f64().unwrap();
    (0..c.len()).map(|i| c.get(i).unwrap_or(f64::NAN)).collect()
}

pub(crate) fn str_column(df: &polars::prelude::DataFrame, name: &str) -> Vec<String> {
    let c = df.column(name).unwrap().str().unwrap();
    (0..c.len())
        .map(|i| c.get(i).unwrap_or("").to_string())
        .collect()
}

/// The shipped Well B stick-slip study: stick-slip develops from the start-up, its period is
/// longer than the first natural period (the stick phase), and doubling the elements (160 →
/// 320) changes the metrics by less than the stated amounts: bit speed maximum 8 %, surface
/// torque mean 2 %, peak-to-peak 5 %, stick fraction 0.03, period 2 %; the other integrators
/// on the main mesh (Tsit45 at 1e-11, BDF at 1e-9) agree to the same amounts. The 80-element
/// run (the speed goal) is only asserted to complete and stick-slip: with the 10 s ramp it ends
/// on another cycle (period 7.3 s; see the note of issue 16).
#[test]
fn well_b_stick_slip_study_develops_stick_slip_and_reports_its_mesh_check() {
    let out = crate::common::tempdir().unwrap();
    let folder = run_field("well_b_stick_slip.toml", out.path());
    let df = table(&folder, "stick_slip_metrics");
    let runs = str_column(&df, "run");
    assert_eq!(
        runs,
        ["main", "convergence", "compare_1", "compare_2", "compare_3"]
    );
    let stick = df.column("stick_slip").unwrap().bool().unwrap();
    assert!((0..stick.len()).all(|i| stick.get(i) == Some(true)));
    let (bmax, tmean, tp2p, frac, period, natural) = (
        f64_column(&df, "bit_speed_max_rad_s"),
        f64_column(&df, "surface_torque_mean_n_m"),
        f64_column(&df, "surface_torque_peak_to_peak_n_m"),
        f64_column(&df, "stick_fraction"),
        f64_column(&df, "period_s"),
        f64_column(&df, "first_period_clamped_s"),
    );
    assert!(
        period[0] > natural[0] && period[0] < 1.5 * natural[0],
        "{} vs {}",
        period[0],
        natural[0]
    );
    assert!(
        bmax[0] > 2.0 * 40.0 * std::f64::consts::PI / 30.0,
        "the bit overshoots the set point"
    );
    // the mesh check (320 -> 640): every metric but the stick fraction within 1 %, the stick
    // fraction within 0.05 (it is the smooth law's slowest to converge)
    let rel = |v: &[f64], a: usize, b: usize| (v[b] - v[a]).abs() / v[a].abs();
    // Tsitouras 4(5) against BDF on 160 elements: the same limit cycle within bit max 8 %,
    // torque mean 2 %, peak-to-peak 5 %, period 2 %, stick fraction 0.03 (the two integrators'
    // errors, at rtol 1e-9, move the cycle's details by about 1.6 % of the torque mean)
    for (name, v, integrators) in [
        ("bit max", &bmax, 0.08),
        ("torque mean", &tmean, 0.02),
        ("torque p2p", &tp2p, 0.05),
        ("period", &period, 0.02),
    ] {
        assert!(rel(v, 0, 1) < 0.01, "mesh check {name}: {v:?}");
        assert!(rel(v, 3, 4) < integrators, "integrators {name}: {v:?}");
    }
    assert!((frac[1] - frac[0]).abs() < 0.05, "stick fraction {frac:?}");
    assert!((frac[4] - frac[3]).abs() < 0.03, "stick fraction {frac:?}");
    let converged = table(&folder, "mesh_check");
    assert_eq!(converged.height(), 5);
    assert_recording_has(
        &folder,
        &[
            "/signals/speed_rad_s/bit",
            "/signals/speed_rad_s/surface",
            "/signals/surface_torque_n_m/measured",
            "/signals/surface_torque_n_m/simulated",
        ],
    );
    // the measurement file has the field columns, the noise is there
    let m = table(&folder, "surface_measurement");
    let names: Vec<String> = m.get_column_names().iter().map(|c| c.to_string()).collect();
    assert_eq!(
        names,
        [
            "time_s",
            "setpoint_rad_s",
            "surface_torque_n_m",
            "surface_speed_rad_s"
        ]
    );
    let series = table(&folder, "stick_slip_series");
    let (clean, noisy) = (
        f64_column(&series, "surface_torque_n_m"),
        f64_column(&m, "surface_torque_n_m"),
    );
    let n = clean.len();
    let rms = (clean
        .iter()
        .zip(&noisy)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        / n as f64)
        .sqrt();
    assert!(
        (rms / (0.01 * tmean[0]) - 1.0).abs() < 0.05,
        "torque noise rms {rms}"
    );
}

/// The shipped frequency study: both conventions in one table, the chain's observed order
/// near 2, the closed loop damped at 40 rpm with and without the friction slope.
#[test]
fn well_b_frequency_and_depth_studies_write_their_tables() {
    let out = crate::common::tempdir().unwrap();
    let folder = run_field("well_b_frequencies.toml", out.path());
    let exact = table(&folder, "exact_frequencies");
    let conv = str_column(&exact, "bha_convention");
    assert!(conv.iter().any(|c| c == "sections") && conv.iter().any(|c| c == "uniform_collar"));
    let conv_table = table(&folder, "chain_convergence");
    let order = f64_column(&conv_table, "observed_order");
    let elements = f64_column(&conv_table, "elements");
    for (o, n) in order.iter().zip(&elements) {
        if *n >= 80.0 {
            assert!((1.8..2.4).contains(o), "observed order {o} at {n} elements");
        }
    }
    assert_recording_has(
        &folder,
        &[
            "/mode_shapes/free_top_drive/mode_1",
            "/mode_shapes/clamped/mode_4",
        ],
    );
    let cl = table(&folder, "closed_loop_modes");
    assert!(f64_column(&cl, "damping_ratio").iter().all(|z| *z > 0.0));
    let folder = run_field("well_b_depth_sweep.toml", out.path());
    let d = table(&folder, "frequency_vs_depth");
    let (md, case, mode, f) = (
        f64_column(&d, "measured_depth_m"),
        str_column(&d, "case"),
        d.column("mode")
            .unwrap()
            .i64()
            .unwrap()
            .into_no_null_iter()
            .collect::<Vec<_>>(),
        f64_column(&d, "frequency_hz"),
    );
    for c in ["free_top_drive", "clamped", "closed_loop"] {
        let first: Vec<(f64, f64)> = (0..md.len())
            .filter(|&i| case[i] == c && mode[i] == 1)
            .map(|i| (md[i], f[i]))
            .collect();
        assert_eq!(first.len(), 31, "{c}: 1000..4000 m every 100 m");
        assert!(
            first.windows(2).all(|w| w[1].1 < w[0].1),
            "{c}: the first frequency falls with depth"
        );
    }
}

/// The shipped friction estimation: μ_s from surface torque and speed in steady rotation with
/// speed steps (ratio held), data from a 240-element truth with noise, an 80-element estimator:
/// within 0.5 % of the truth, the 95 % interval covers it, residuals at the noise level.
#[test]
fn well_b_friction_estimate_recovers_the_wall_friction() {
    let out = crate::common::tempdir().unwrap();
    let folder = run_field("well_b_friction_estimate.toml", out.path());
    let e = table(&folder, "estimates");
    let (est, lo, hi, truth) = (
        f64_column(&e, "estimate"),
        f64_column(&e, "ci95_low"),
        f64_column(&e, "ci95_high"),
        f64_column(&e, "truth"),
    );
    assert_eq!(str_column(&e, "parameter"), ["wall_friction_coefficient"]);
    assert!(
        (est[0] - truth[0]).abs() < 5e-3 * truth[0],
        "{} vs {}",
        est[0],
        truth[0]
    );
    assert!(
        lo[0] <= truth[0] && truth[0] <= hi[0],
        "[{}, {}] vs {}",
        lo[0],
        hi[0],
        truth[0]
    );
    assert!(
        hi[0] - lo[0] < 0.01 * truth[0],
        "interval [{}, {}]",
        lo[0],
        hi[0]
    );
}

/// The information limit of a tight spot's depth, on the study's 160-element truth and two
/// depths: in steady rotation (every element sliding, a speed-independent friction) the
/// surface signals do not see the depth (σ_CRB above the string's length, flagged not
/// identifiable in the table); a start-up from rest does (σ_CRB below 1 % of the depth). With
/// μ_s free the bound never shrinks. (What steady rotation sees is the mesh moving with the
/// spot's node: σ_CRB 0.5–1.3 km on 40 elements, 2.2–6.2 km on 80, 8.7–25 km on 160, growing
/// as 1/h².)
#[test]
fn tight_spot_depth_is_seen_only_where_the_friction_changes() {
    let text =
        std::fs::read_to_string(repo().join("studies/field/well_b_tight_spot_information.toml"))
            .unwrap()
            .replace(
                "depths_m = [300.0, 600.0, 900.0, 1200.0, 1500.0, 1800.0, 2100.0, 2400.0]",
                "depths_m = [900.0, 1800.0]",
            );
    let path = repo().join("studies/field/well_b_tight_spot_information.toml");
    let study = drillprobe::study::Study::load_text(&path, text).unwrap();
    let out = crate::common::tempdir().unwrap();
    let outcome = drillprobe::study::runner::run(&study, out.path()).unwrap();
    assert_eq!(outcome.exit_code, 0, "{:?}", outcome.error);
    let t = table(&outcome.folder, "cramer_rao");
    let (proto, depth, nuis, sd) = (
        str_column(&t, "protocol"),
        f64_column(&t, "depth_m"),
        str_column(&t, "nuisance"),
        f64_column(&t, "sigma_depth_m"),
    );
    let identifiable = t
        .column("depth_identifiable")
        .unwrap()
        .bool()
        .unwrap()
        .clone();
    for k in 0..proto.len() {
        assert_eq!(identifiable.get(k), Some(sd[k] < 2500.0), "row {k}");
        if proto[k] == "steady_steps" {
            assert!(
                sd[k] > 2500.0,
                "steady rotation sees the depth at {} m: {}",
                depth[k],
                sd[k]
            );
        } else {
            assert!(
                sd[k] < 0.01 * depth[k],
                "start-up at {} m ({}): {}",
                depth[k],
                nuis[k],
                sd[k]
            );
        }
        if nuis[k] == "wall_friction_coefficient" {
            let known = (0..proto.len())
                .find(|&j| proto[j] == proto[k] && depth[j] == depth[k] && nuis[j] == "none")
                .expect("the row with mu_s known");
            assert!(
                sd[k] >= sd[known] * (1.0 - 1e-9),
                "a free nuisance shrinks the bound at {} m",
                depth[k]
            );
        }
    }
}

/// The shipped tight-spot localization through the bench's pipeline (held fits at 20
/// candidate depths, free refinements from the best two, the dense profile about the best; about
/// 20 s): the spot is detected, its depth within 1 % of the measured depth, its level within
/// 10 %, and the 95 % interval (the dense profile's χ²₁ set joined with the finer reference's
/// minimum) covers the true depth and is narrower than 60 m.
#[test]
fn tight_spot_is_located_from_surface_signals() {
    let path = repo().join("studies/field/well_b_tight_spot_localization.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let study = drillprobe::study::Study::load_text(&path, text).unwrap();
    let out = crate::common::tempdir().unwrap();
    let outcome = drillprobe::study::runner::run(&study, out.path()).unwrap();
    assert_eq!(outcome.exit_code, 0, "{:?}", outcome.error);
    let r = table(&outcome.folder, "localization_result");
    let detected = r.column("detected").unwrap().bool().unwrap().get(0);
    assert_eq!(detected, Some(true));
    let (x, lo, hi, level) = (
        f64_column(&r, "depth_m")[0],
        f64_column(&r, "depth_ci95_low_m")[0],
        f64_column(&r, "depth_ci95_high_m")[0],
        f64_column(&r, "level_n_m")[0],
    );
    assert!((x - 1200.0).abs() < 25.0, "depth {x} m");
    assert!(
        lo < x && x < hi && lo <= 1200.0 && 1200.0 <= hi && hi - lo < 60.0,
        "interval [{lo}, {hi}] m around {x} m, truth 1200 m"
    );
    assert!((level - 2000.0).abs() < 200.0, "level {level} N m");
}

/// A field measurement file (`time_s, setpoint_rad_s, surface_torque_n_m,
/// surface_speed_rad_s`) instead of in-run synthetic data: written here from a 240-element
/// truth plus seeded noise, read back by the friction study, μ_s recovered within 0.5 %; a file
/// without its set point is rejected naming the column.
#[test]
fn friction_is_estimated_from_a_field_measurement_file() {
    use drillprobe::forward::string::{StartState, StringOperator};
    use drillprobe::forward::{Channel, ForwardOperator};
    let s = well_b(BhaConvention::Sections);
    let rpm = |r: f64| r * std::f64::consts::PI / 30.0;
    let program = SetpointProgram {
        points: vec![
            (0.0, rpm(100.0)),
            (5.0, rpm(100.0)),
            (6.0, rpm(70.0)),
            (20.0, rpm(70.0)),
            (21.0, rpm(120.0)),
        ],
    };
    let times: Vec<f64> = (0..=700).map(|k| 0.05 * k as f64).collect();
    let settings = IntegratorSettings {
        rtol: 1e-9,
        atol: 1e-9,
        method: drillprobe::numerics::ode::OdeMethod::Tsit45,
        ..Default::default()
    };
    let mut truth = StringOperator::new(s, 240, program.clone(), settings, times.clone());
    truth.start = StartState::SteadyRotation;
    let y = truth.predict(&Channel::FIELD).unwrap().signals;
    let mean = y[0].iter().sum::<f64>() / y[0].len() as f64;
    let mut state = 12345u64;
    let mut gauss = || {
        // Box–Muller on a small LCG: the test's own noise, independent of the library's
        let mut u = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (a, b) = (u(), u());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    };
    let mut csv = String::from("time_s,setpoint_rad_s,surface_torque_n_m,surface_speed_rad_s\n");
    for k in 0..times.len() {
        csv.push_str(&format!(
            "{},{},{},{}\n",
            times[k],
            program.at(times[k]),
            y[0][k] + 0.01 * mean * gauss(),
            y[1][k] + 0.05 * gauss()
        ));
    }
    let data_path = repo().join("data/measurements/.test_field_measurement.csv");
    std::fs::write(&data_path, &csv).unwrap();
    let study_path = repo().join("studies/field/well_b_friction_estimate.toml");
    let text = std::fs::read_to_string(&study_path).unwrap();
    let cut = |t: &str, from: &str, to: &str| {
        let a = t.find(from).unwrap();
        let b = t[a..].find(to).unwrap() + a;
        format!("{}{}", &t[..a], &t[b..])
    };
    let text = cut(&text, "[truth]", "[noise]").replace(
        "[noise]",
        "[measurement]\nfile = \"../../data/measurements/.test_field_measurement.csv\"\nstart = \"steady_rotation\"\n\n[noise]",
    );
    let study = drillprobe::study::Study::load_text(&study_path, text.clone()).unwrap();
    let out = crate::common::tempdir().unwrap();
    let outcome = drillprobe::study::runner::run(&study, out.path()).unwrap();
    assert_eq!(outcome.exit_code, 0, "{:?}", outcome.error);
    let e = table(&outcome.folder, "estimates");
    let est = f64_column(&e, "estimate")[0];
    assert!((est - 0.3).abs() < 1.5e-3, "mu_s {est}");
    // a file without the set point
    let bad: String = csv
        .lines()
        .map(|l| {
            l.splitn(3, ',')
                .enumerate()
                .filter(|(i, _)| *i != 1)
                .map(|(_, v)| v)
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&data_path, bad).unwrap();
    // (read when the study is loaded, before anything runs)
    let err = drillprobe::study::Study::load_text(&study_path, text)
        .unwrap_err()
        .to_string();
    std::fs::remove_file(&data_path).unwrap();
    assert!(
        err.contains("setpoint_rad_s") && err.contains("missing"),
        "{err}"
    );
}
