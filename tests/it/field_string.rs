//! Field-scale strings (issue 16): exact frequencies of piecewise-uniform strings against an
//! analytic two-section case, the published uniform-collar numbers of Well B and the bench's
//! continuous model; the FE chain's convergence to them; the closed loop's energy balance and
//! Jacobian; frequency sensitivities against finite differences.

use drillprobe::drillstring::chain::StringChain;
use drillprobe::drillstring::dynamics::StringDynamics;
use drillprobe::drillstring::exact::{ExactString, TopCondition};
use drillprobe::drillstring::record::{BhaConvention, StringRecord};
use drillprobe::drillstring::setpoint::SetpointProgram;
use drillprobe::drillstring::wall_friction::{CoulombStribeck, SpeedFrictionLaw};
use drillprobe::drillstring::{DrillString, Section};
use drillprobe::numerics::ode::IntegratorSettings;

use crate::common::{paper_bench, repo};

fn well_b(convention: BhaConvention) -> DrillString {
    let (record, doc) = StringRecord::load(&repo().join("data/strings/well_b.toml")).unwrap();
    record.build(&doc, convention, None).unwrap()
}

fn two_sections(j1: f64, j2: f64, l: f64) -> DrillString {
    let mut s = well_b(BhaConvention::Sections);
    let od = |j: f64| (32.0 * j / std::f64::consts::PI).powf(0.25);
    s.sections = vec![
        Section {
            label: "upper".into(),
            length_m: l,
            outer_diameter_m: od(j1),
            inner_diameter_m: 0.0,
            shear_modulus_pa: 80e9,
            density_kg_m3: 8000.0,
        },
        Section {
            label: "lower".into(),
            length_m: l,
            outer_diameter_m: od(j2),
            inner_diameter_m: 0.0,
            shear_modulus_pa: 80e9,
            density_kg_m3: 8000.0,
        },
    ];
    s
}

/// Clamped top, free bit, two sections of equal length L and wave speed c: the frequency
/// equation J1 cot(βL) = J2 tan(βL) gives tan²(βL) = J1/J2, so
/// βL = ±atan(√(J1/J2)) + nπ (β = ω/c): every root known in closed form.
#[test]
fn two_section_clamped_string_matches_the_closed_form() {
    let (j1, j2, l) = (2.0e-5, 7.0e-5, 1000.0);
    let s = two_sections(j1, j2, l);
    let c = (80e9f64 / 8000.0).sqrt();
    let exact = ExactString::new(&s, TopCondition::Clamped).unwrap();
    let omega_max = 12.0 * c / l;
    let spectrum = exact.natural_frequencies(omega_max, 1e-13).unwrap();
    let a = (j1 / j2).sqrt().atan();
    let mut expected = Vec::new();
    for n in 0..10 {
        for z in [
            a + n as f64 * std::f64::consts::PI,
            (n + 1) as f64 * std::f64::consts::PI - a,
        ] {
            if z * c / l < omega_max {
                expected.push(z * c / l);
            }
        }
    }
    expected.sort_by(f64::total_cmp);
    assert_eq!(
        spectrum.omegas_rad_s.len(),
        expected.len(),
        "{:?}",
        spectrum.omegas_rad_s
    );
    for (w, e) in spectrum.omegas_rad_s.iter().zip(&expected) {
        assert!((w - e).abs() <= 1e-10 * e, "{w} vs {e}");
    }
    assert!(spectrum.problems.is_empty());
}

/// Issue 16's check: Well B with the published code's uniform 230 m collar has its first
/// frequencies at about 0.210, 0.697, 1.271 Hz (free top with the top-drive inertia) and 0.193,
/// 0.690 Hz (clamped top). "About": the issue prints three digits; we ask 0.5 %.
#[test]
fn well_b_uniform_collar_matches_the_published_frequencies() {
    let s = well_b(BhaConvention::UniformCollar);
    assert!((s.measured_depth_m() - 2500.0).abs() < 1e-9);
    let free = ExactString::new(&s, TopCondition::FreeWithTopDrive)
        .unwrap()
        .first_frequencies(4, 1e-12)
        .unwrap()
        .elastic_frequencies_hz();
    let clamped = ExactString::new(&s, TopCondition::Clamped)
        .unwrap()
        .first_frequencies(2, 1e-12)
        .unwrap()
        .frequencies_hz();
    println!("uniform collar: free {free:?} clamped {clamped:?}");
    for (f, e) in free.iter().zip([0.210, 0.697, 1.271]) {
        assert!((f - e).abs() <= 5e-3 * e, "free {f} vs {e}");
    }
    for (f, e) in clamped.iter().zip([0.193, 0.690]) {
        assert!((f - e).abs() <= 5e-3 * e, "clamped {f} vs {e}");
    }
    let sections = ExactString::new(
        &well_b(BhaConvention::Sections),
        TopCondition::FreeWithTopDrive,
    )
    .unwrap()
    .first_frequencies(4, 1e-12)
    .unwrap()
    .elastic_frequencies_hz();
    println!("four sections: free {sections:?}");
    // the four sections shift them by a few per cent, not more
    for (a, b) in sections.iter().zip(&free) {
        assert!((a - b).abs() / b < 0.06, "{a} vs {b}");
    }
}

/// The bench is a one-section string: its exact frequencies equal the continuous model's.
#[test]
fn bench_as_a_string_has_the_continuous_model_frequencies() {
    let bench = paper_bench(None);
    let s = DrillString::from_bench(&bench).unwrap();
    let exact = ExactString::new(&s, TopCondition::FreeWithTopDrive).unwrap();
    let model = drillprobe::continuous::ContinuousModel::from_bench(&bench).unwrap();
    let spectrum = model.natural_frequencies(60.0, 1e-13).unwrap();
    let omega_max = model.omega_rad_s(60.0);
    let ours = exact.natural_frequencies(omega_max, 1e-13).unwrap();
    assert_eq!(ours.omegas_rad_s.len(), spectrum.lambdas.len());
    for (w, l) in ours.omegas_rad_s.iter().zip(&spectrum.lambdas) {
        let e = model.omega_rad_s(*l);
        assert!((w - e).abs() <= 1e-9 * e.max(1.0), "{w} vs {e}");
    }
}

/// The lumped-mass chain converges to the exact frequencies from below at second order:
/// doubling the elements divides the error by about four.
#[test]
fn chain_frequencies_converge_to_the_exact_ones_at_second_order() {
    let s = well_b(BhaConvention::Sections);
    for top in [TopCondition::FreeWithTopDrive, TopCondition::Clamped] {
        let exact: Vec<f64> = ExactString::new(&s, top)
            .unwrap()
            .first_frequencies(4, 1e-13)
            .unwrap()
            .omegas_rad_s;
        let mut errors = Vec::new();
        for n in [40, 80, 160, 320] {
            let chain = StringChain::new(&s, n).unwrap();
            let eig = chain.eigen(top).unwrap();
            let j = exact.len() - 1; // the highest of the first four: the largest error
            let e = (eig.omegas_rad_s[j] - exact[j]) / exact[j];
            assert!(e < 0.0, "lumped mass converges from below: {e}");
            errors.push(e.abs());
        }
        for w in errors.windows(2) {
            let ratio = w[0] / w[1];
            assert!((3.0..5.0).contains(&ratio), "{top:?}: errors {errors:?}");
        }
        assert!(errors[1] < 2e-3, "80 elements: {errors:?}");
    }
}

/// dω/dG of each section, from the exact modes and from the chain, against central
/// differences of the frequencies.
#[test]
fn frequency_sensitivities_match_finite_differences() {
    let s = well_b(BhaConvention::Sections);
    let shears: Vec<f64> = s.sections.iter().map(|x| x.shear_modulus_pa).collect();
    let exact = ExactString::new(&s, TopCondition::FreeWithTopDrive).unwrap();
    let w = exact.first_frequencies(3, 1e-14).unwrap().omegas_rad_s;
    let chain = StringChain::new(&s, 120).unwrap();
    let eig = chain.eigen(TopCondition::FreeWithTopDrive).unwrap();
    for j in 1..3 {
        let mode = exact.mode(w[j]);
        let (d_exact, d_top) = exact.frequency_sensitivities(&mode, s.sections.len());
        let d_chain = chain.frequency_shear_sensitivities(&eig, j, &shears);
        for sec in [0, 2] {
            let h = 1e-4 * shears[sec];
            let freq = |dg: f64, chain_model: bool| {
                let mut t = s.clone();
                t.sections[sec].shear_modulus_pa += dg;
                if chain_model {
                    StringChain::new(&t, 120)
                        .unwrap()
                        .eigen(TopCondition::FreeWithTopDrive)
                        .unwrap()
                        .omegas_rad_s[j]
                } else {
                    ExactString::new(&t, TopCondition::FreeWithTopDrive)
                        .unwrap()
                        .first_frequencies(3, 1e-14)
                        .unwrap()
                        .omegas_rad_s[j]
                }
            };
            let fd_exact = (freq(h, false) - freq(-h, false)) / (2.0 * h);
            let fd_chain = (freq(h, true) - freq(-h, true)) / (2.0 * h);
            assert!(
                (d_exact[sec] - fd_exact).abs() <= 1e-5 * fd_exact.abs(),
                "exact mode {j} sec {sec}: {} vs {fd_exact}",
                d_exact[sec]
            );
            assert!(
                (d_chain[sec] - fd_chain).abs() <= 1e-5 * fd_chain.abs(),
                "chain mode {j} sec {sec}: {} vs {fd_chain}",
                d_chain[sec]
            );
        }
        let h = 1.0;
        let freq_top = |di: f64| {
            let mut t = s.clone();
            t.top_drive.inertia_kg_m2 += di;
            ExactString::new(&t, TopCondition::FreeWithTopDrive)
                .unwrap()
                .first_frequencies(3, 1e-14)
                .unwrap()
                .omegas_rad_s[j]
        };
        let fd = (freq_top(h) - freq_top(-h)) / (2.0 * h);
        assert!(
            (d_top - fd).abs() <= 1e-5 * fd.abs(),
            "top drive, mode {j}: {d_top} vs {fd}"
        );
    }
}

/// The Coulomb–Stribeck law: odd, static level near 1 just above the regularization, the
/// dynamic ratio far above the threshold, the slope equals the derivative.
#[test]
fn coulomb_stribeck_law_has_its_levels_and_slope() {
    let law = CoulombStribeck {
        static_coefficient: 0.3,
        dynamic_ratio: 0.65,
        threshold_speed_rad_s: 1.5,
        regularization_speed_rad_s: 0.05,
    };
    law.validate().unwrap();
    for w in [-3.0, -0.4, 0.01, 0.2, 1.0, 2.5, 6.0] {
        let (f, df) = law.shape_and_slope(w);
        let (fm, _) = law.shape_and_slope(-w);
        assert!((f + fm).abs() < 1e-15);
        let h = 1e-6;
        let fd = (law.shape_and_slope(w + h).0 - law.shape_and_slope(w - h).0) / (2.0 * h);
        assert!(
            (df - fd).abs() < 1e-6 * (1.0 + fd.abs()),
            "{w}: {df} vs {fd}"
        );
    }
    assert!((law.shape_and_slope(0.25).0 - 1.0).abs() < 0.02);
    assert!((law.shape_and_slope(8.0).0 - 0.65).abs() < 1e-9);
    let bad = CoulombStribeck {
        dynamic_ratio: 1.2,
        ..law
    };
    assert!(bad.validate().unwrap_err().reason.contains("(0, 1]"));
}

fn loop_of(s: &DrillString, elements: usize, setpoint: SetpointProgram) -> StringDynamics {
    StringDynamics::new(
        StringChain::new(s, elements).unwrap(),
        s.top_drive,
        s.wall_friction,
        setpoint,
    )
    .unwrap()
}

/// A state of `dynamics` with every third node near stick (0.02 rad/s) and the others sliding
/// at 1 + 0.3 i rad/s, angles 0.01 k.
fn sticking_and_sliding_state(dynamics: &StringDynamics) -> Vec<f64> {
    let (m, n) = (dynamics.n_states(), dynamics.n_nodes());
    let mut y: Vec<f64> = (0..m).map(|k| 0.01 * k as f64).collect();
    for i in 0..n {
        y[n + i] = if i % 3 == 0 {
            0.02
        } else {
            1.0 + 0.3 * i as f64
        };
    }
    y
}

/// Energy balance of the string with the controller: kinetic + elastic + dissipated − drive
/// work stays at its initial value (0) along a start-up, to the integrator's tolerance.
#[test]
fn closed_loop_energy_balance_holds() {
    let s = well_b(BhaConvention::Sections);
    let mut dynamics = loop_of(
        &s,
        40,
        SetpointProgram::ramp(s.top_drive.setpoint_rad_s, 10.0),
    );
    dynamics.track_work = true;
    let settings = IntegratorSettings {
        rtol: 1e-9,
        atol: 1e-9,
        ..Default::default()
    };
    let run = dynamics.simulate(None, 30.0, 0.5, settings);
    assert_eq!(
        run.status,
        drillprobe::numerics::ode::IntegrationStatus::Completed
    );
    let last = dynamics.energy(run.states.last().unwrap());
    let scale = last.drive_work_j;
    assert!(scale > 1e5, "the drive did work: {scale} J");
    for y in &run.states {
        let e = dynamics.energy(y);
        assert!(
            e.balance_j().abs() <= 1e-6 * scale,
            "balance {} of {scale} J",
            e.balance_j()
        );
    }
    assert!(last.friction_dissipated_j > 0.0 && last.damping_dissipated_j > 0.0);
}

/// The closed loop's analytic Jacobian against central differences of the right-hand side,
/// at a sliding state and near stick.
#[test]
fn closed_loop_jacobian_matches_finite_differences() {
    let s = well_b(BhaConvention::Sections);
    let mut dynamics = loop_of(&s, 12, SetpointProgram::constant(4.0));
    dynamics.track_work = true;
    let m = dynamics.n_states();
    let n = dynamics.n_nodes();
    let mut y = sticking_and_sliding_state(&dynamics);
    y[2 * n] = 0.3;
    let jac = dynamics.jacobian(1.0, &y);
    let mut f_plus = vec![0.0; m];
    let mut f_minus = vec![0.0; m];
    for k in 0..m {
        let h = 1e-6 * (1.0 + y[k].abs());
        let (mut yp, mut ym) = (y.clone(), y.clone());
        yp[k] += h;
        ym[k] -= h;
        dynamics.rhs(1.0, &yp, &mut f_plus);
        dynamics.rhs(1.0, &ym, &mut f_minus);
        for r in 0..m {
            let fd = (f_plus[r] - f_minus[r]) / (2.0 * h);
            let a = jac[r * m + k];
            assert!(
                (a - fd).abs() <= 1e-5 * (1.0 + fd.abs()),
                "J[{r},{k}] = {a} vs {fd}"
            );
        }
    }
}

/// Linearized about the steady rotation with friction and damping left out: with the
/// controller off the loop's frequencies are the chain's free-top ones exactly; with gains a
/// thousand times Well B's they tend to the clamped-top ones; with Well B's gains every mode
/// is stable and the first lies within 2 % of the clamped one (a stiff speed controller).
#[test]
fn closed_loop_modes_go_from_free_to_clamped_with_the_gains() {
    let mut s = well_b(BhaConvention::Sections);
    s.wall_friction.static_coefficient = 0.0;
    s.damping_rate_per_s = 0.0;
    let chain = StringChain::new(&s, 60).unwrap();
    let free = chain
        .eigen(TopCondition::FreeWithTopDrive)
        .unwrap()
        .omegas_rad_s;
    let clamped = chain.eigen(TopCondition::Clamped).unwrap().omegas_rad_s;
    let oscillating = |kp: f64, ki: f64| {
        let mut t = s.clone();
        t.top_drive.proportional_gain_n_m_s_per_rad = kp;
        t.top_drive.integral_gain_n_m_per_rad = ki;
        let d = loop_of(&t, 60, SetpointProgram::constant(4.0));
        let ev = d.linearized_eigenvalues(4.0).unwrap();
        let max_re = ev.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
        let im: Vec<f64> = ev.iter().filter(|z| z.im > 1e-6).map(|z| z.im).collect();
        (im, max_re)
    };
    let (off, re_off) = oscillating(0.0, 0.0);
    for j in 0..5 {
        assert!(
            (off[j] - free[j + 1]).abs() <= 1e-8 * free[j + 1],
            "{} vs {}",
            off[j],
            free[j + 1]
        );
    }
    let top = off.iter().copied().fold(0.0, f64::max);
    assert!(
        re_off.abs() < 1e-7 * top,
        "undamped loop: max Re = {re_off}, max Im = {top}"
    );
    let kp = s.top_drive.proportional_gain_n_m_s_per_rad;
    let ki = s.top_drive.integral_gain_n_m_per_rad;
    let (stiff, _) = oscillating(1e3 * kp, 1e3 * ki);
    for j in 0..4 {
        assert!(
            (stiff[j] - clamped[j]).abs() <= 2e-3 * clamped[j],
            "{} vs {}",
            stiff[j],
            clamped[j]
        );
    }
    let (nominal, re) = oscillating(kp, ki);
    let top = nominal.iter().copied().fold(0.0, f64::max);
    assert!(
        re < 1e-7 * top,
        "Well B's loop without friction does not grow: max Re = {re}"
    );
    assert!(
        (nominal[0] - clamped[0]).abs() <= 0.02 * clamped[0],
        "{} vs {}",
        nominal[0],
        clamped[0]
    );
}

fn run_field(name: &str, out: &std::path::Path) -> std::path::PathBuf {
    let study = drillprobe::study::Study::load(&repo().join("studies/field").join(name)).unwrap();
    let outcome = drillprobe::study::runner::run(&study, out).unwrap();
    assert_eq!(outcome.exit_code, 0, "{name}: {:?}", outcome.error);
    outcome.folder
}

/// The entities a field recording promises (checked with the rerun CLI where it is installed,
/// as the bench recordings are).
fn assert_recording_has(folder: &std::path::Path, entities: &[&str]) {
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

fn table(folder: &std::path::Path, name: &str) -> polars::prelude::DataFrame {
    drillprobe::record::table::read_parquet(&folder.join("tables").join(format!("{name}.parquet")))
        .unwrap()
}

fn f64_column(df: &polars::prelude::DataFrame, name: &str) -> Vec<f64> {
    let c = df
        .column(name)
        .unwrap()
        .cast(&polars::prelude::DataType::Float64)
        .unwrap();
    let c = c.f64().unwrap();
    (0..c.len()).map(|i| c.get(i).unwrap_or(f64::NAN)).collect()
}

fn str_column(df: &polars::prelude::DataFrame, name: &str) -> Vec<String> {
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
fn well_b_stick_slip_study_develops_stick_slip_and_is_mesh_converged() {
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
    for k in [1, 3, 4] {
        let rel = |v: &[f64]| (v[k] - v[0]).abs() / v[0].abs();
        assert!(rel(&bmax) < 0.08, "{}: bit max {:?}", runs[k], bmax);
        assert!(rel(&tmean) < 0.02, "{}: torque mean {:?}", runs[k], tmean);
        assert!(rel(&tp2p) < 0.05, "{}: torque p2p {:?}", runs[k], tp2p);
        assert!(
            (frac[k] - frac[0]).abs() < 0.03,
            "{}: stick fraction {:?}",
            runs[k],
            frac
        );
        assert!(rel(&period) < 0.02, "{}: period {:?}", runs[k], period);
    }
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

/// Well B with a 2 kN·m tight spot at 1234 m on a 10 s ramp to 100 rpm (through the static
/// friction), sampled every 0.5 s for 30 s, Tsit45 at 1e-10: the operator of the sensitivity
/// checks (`elements` of the chain, or of the modal operator's quadrature).
fn spotted_startup(elements: usize) -> drillprobe::forward::string::StringOperator {
    use drillprobe::drillstring::TightSpot;
    let mut s = well_b(BhaConvention::Sections);
    s.tight_spots.push(TightSpot {
        measured_depth_m: 1234.0,
        level_n_m: 2000.0,
    });
    let times: Vec<f64> = (0..=60).map(|k| 0.5 * k as f64).collect();
    let settings = IntegratorSettings {
        rtol: 1e-10,
        atol: 1e-10,
        method: drillprobe::numerics::ode::OdeMethod::Tsit45,
        ..Default::default()
    };
    drillprobe::forward::string::StringOperator::new(
        s,
        elements,
        SetpointProgram::ramp(100.0 * std::f64::consts::PI / 30.0, 10.0),
        settings,
        times,
    )
}

/// The string operator's sensitivities to μ_s, r, a tight spot's depth and level against
/// central differences of its predictions (relative step 1e-5), on both surface channels:
/// within 2e-3 of each channel's largest sensitivity, and each parameter moves each channel.
fn assert_string_sensitivities_match_finite_differences(
    op: &drillprobe::forward::string::StringOperator,
) {
    use drillprobe::drillstring::parameters::StringParameter as P;
    use drillprobe::forward::{Channel, ForwardOperator};
    let params = [
        P::WallFrictionCoefficient,
        P::DynamicRatio,
        P::TightSpotDepth,
        P::TightSpotLevel,
    ];
    let channels = [Channel::SurfaceTorque, Channel::SurfaceSpeed];
    let sp = op.predict_with_sensitivities(&channels, &params).unwrap();
    for (q, p) in params.iter().enumerate() {
        let v = op.value(*p);
        let h = 1e-5 * v.abs();
        let at = |x: f64| {
            let mut o = op.clone();
            o.set_value(*p, x);
            o.predict(&channels).unwrap().signals
        };
        let (up, dn) = (at(v + h), at(v - h));
        for c in 0..channels.len() {
            let scale = sp.sensitivities[c][q]
                .iter()
                .fold(0.0f64, |a, x| a.max(x.abs()));
            assert!(scale > 0.0, "{p:?} moves {:?}", channels[c]);
            for k in 0..up[c].len() {
                let fd = (up[c][k] - dn[c][k]) / (2.0 * h);
                let a = sp.sensitivities[c][q][k];
                assert!(
                    (a - fd).abs() <= 2e-3 * scale,
                    "{p:?} {:?} t = {}: {a} vs {fd} (scale {scale})",
                    channels[c],
                    op.sample_times_s()[k]
                );
            }
        }
    }
}

/// The string operator's forward sensitivities (augmented system, Tsit45 at tight
/// tolerances) against central differences of its predictions, for the wall-friction
/// coefficient, the dynamic ratio and a tight spot's depth and level; on a start-up to
/// 100 rpm (through the static friction) with a tight spot at 1234 m.
#[test]
fn string_operator_sensitivities_match_finite_differences() {
    assert_string_sensitivities_match_finite_differences(&spotted_startup(30));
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

/// The information limit of a tight spot's depth, on a coarse truth and two depths: in steady
/// rotation (every element sliding, a speed-independent friction) the surface signals do not
/// see the depth (σ_CRB above the string's length, flagged not identifiable in the table); a
/// start-up from rest does (σ_CRB below 1 % of the depth). With μ_s free the bound never
/// shrinks.
#[test]
fn tight_spot_depth_is_seen_only_where_the_friction_changes() {
    let text =
        std::fs::read_to_string(repo().join("studies/field/well_b_tight_spot_information.toml"))
            .unwrap()
            .replace("elements = 160", "elements = 40")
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

/// A string file's `[[inertia]]` (a sub) enters the exact model at its depth: a heavy sub
/// lowers every frequency (Rayleigh), and its depth is validated.
#[test]
fn a_concentrated_inertia_from_the_string_file_lowers_the_frequencies() {
    let text = std::fs::read_to_string(repo().join("data/strings/well_b.toml")).unwrap()
        + "\n[[inertia]]\nlabel = \"sub\"\nmeasured_depth_m = { value = 1500.0, source = \"test\" }\ninertia_kg_m2 = { value = 50.0, source = \"test\" }\n";
    let path = repo().join("data/strings/well_b.toml");
    let doc = drillprobe::input::TomlDocument::from_text(&path, text.clone()).unwrap();
    let record: StringRecord = doc.deserialize().unwrap();
    let with_sub = record.build(&doc, BhaConvention::Sections, None).unwrap();
    assert_eq!(with_sub.inertias.len(), 1);
    let plain = well_b(BhaConvention::Sections);
    let f = |s: &DrillString| {
        ExactString::new(s, TopCondition::FreeWithTopDrive)
            .unwrap()
            .first_frequencies(4, 1e-12)
            .unwrap()
            .omegas_rad_s
    };
    let (a, b) = (f(&with_sub), f(&plain));
    for j in 1..4 {
        assert!(a[j] < b[j], "mode {j}: {} vs {}", a[j], b[j]);
    }
    let bad = text.replace(
        "value = 1500.0, source = \"test\"",
        "value = 3000.0, source = \"test\"",
    );
    let doc = drillprobe::input::TomlDocument::from_text(&path, bad).unwrap();
    let record: StringRecord = doc.deserialize().unwrap();
    let err = record
        .build(&doc, BhaConvention::Sections, None)
        .unwrap_err();
    assert!(err.to_string().contains("outside the string"), "{err}");
}

/// Ψ2 and the Coulomb–Stribeck law behind one interface: a `LawTorque` with Ψ2 is the bench's
/// bearing friction (same torque and slope), so either law can act on the bench as a site torque.
#[test]
fn psi2_through_the_law_interface_is_the_bench_friction() {
    use drillprobe::continuous::modal::ConcentratedTorque;
    use drillprobe::drillstring::wall_friction::{LawTorque, Psi2Law};
    let bench = paper_bench(None);
    let bearing = bench.bearing_friction(0.05);
    let torque = LawTorque {
        position_m: 1.0,
        level_n_m: 0.05,
        law: std::sync::Arc::new(Psi2Law(bearing)),
    };
    for w in [-3e-3, -1e-4, 0.0, 2e-4, 5e-4, 1e-2] {
        assert!((torque.torque(0.0, 0.0, w) + bearing.torque(w)).abs() < 1e-15);
        let (_, slope) = torque.partials(0.0, 0.0, w);
        assert!(
            (slope + bearing.torque_slope(w)).abs() < 1e-12 * (1.0 + bearing.torque_slope(w).abs())
        );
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

/// The modal operator (exact modes of the free-top string with the top drive, K of them) on a
/// start-up without friction (a linear loop: only the truncation differs) against a fine FE
/// chain (640 elements, itself within O(h²) of the continuum): the surface torque's RMS error
/// relative to its RMS falls as K grows (measured 3.2e-3 / 2.6e-4 / 2.0e-5 at K = 4 / 8 / 16)
/// and is below 1e-4 at K = 16; with the wall friction on (quadrature on 240 elements),
/// against a 320-element chain through the breakaway of the whole string (10 s start-up to
/// 100 rpm): falling with K (4.6e-3 / 5.5e-4 / 1.3e-4 at K = 12 / 24 / 48), below 2e-3 at 24.
#[test]
fn modal_operator_converges_to_the_fine_chain() {
    use drillprobe::forward::string::{StringBasis, StringOperator};
    use drillprobe::forward::{Channel, ForwardOperator};
    let times: Vec<f64> = (0..=200).map(|k| 0.05 * k as f64).collect();
    let settings = IntegratorSettings {
        rtol: 1e-8,
        atol: 1e-8,
        method: drillprobe::numerics::ode::OdeMethod::Tsit45,
        ..Default::default()
    };
    let program = SetpointProgram {
        points: vec![(0.0, 0.0), (2.0, 100.0 * std::f64::consts::PI / 30.0)],
    };
    let rms_error = |s: DrillString, chain_elements: usize, modes: &[usize]| -> Vec<f64> {
        let chain = StringOperator::new(
            s.clone(),
            chain_elements,
            program.clone(),
            settings,
            times.clone(),
        );
        let reference = chain.predict(&[Channel::SurfaceTorque]).unwrap().signals[0].clone();
        let norm = (reference.iter().map(|v| v * v).sum::<f64>() / reference.len() as f64).sqrt();
        modes
            .iter()
            .map(|&k| {
                let mut op = chain.clone();
                op.elements = 240;
                op.basis = StringBasis::Modal { modes: k };
                let y = op.predict(&[Channel::SurfaceTorque]).unwrap().signals[0].clone();
                let e = y
                    .iter()
                    .zip(&reference)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum::<f64>()
                    / y.len() as f64;
                e.sqrt() / norm
            })
            .collect()
    };
    let mut frictionless = well_b(BhaConvention::Sections);
    frictionless.wall_friction.static_coefficient = 0.0;
    let e = rms_error(frictionless, 640, &[4, 8, 16]);
    eprintln!(
        "modal operator, no friction, K = 4 / 8 / 16: relative RMS torque error {:?}",
        e.iter().map(|v| format!("{v:.2e}")).collect::<Vec<_>>()
    );
    assert!(e[0] > e[1] && e[1] > e[2], "not converging with K: {e:?}");
    assert!(e[2] < 1e-4, "K = 16 off by {:.2e}", e[2]);
    let e = rms_error(well_b(BhaConvention::Sections), 320, &[12, 24, 48]);
    eprintln!(
        "modal operator, wall friction, K = 12 / 24 / 48: relative RMS torque error {:?}",
        e.iter().map(|v| format!("{v:.2e}")).collect::<Vec<_>>()
    );
    assert!(e[0] > e[1] && e[1] > e[2], "not converging with K: {e:?}");
    assert!(e[1] < 2e-3, "with friction, K = 24 off by {:.2e}", e[1]);
}

/// The modal operator's forward sensitivities against central differences, for the
/// wall-friction coefficient, the dynamic ratio and a tight spot's depth and level (start-up
/// to 100 rpm, a tight spot at 1234 m, 12 modes).
#[test]
fn modal_operator_sensitivities_match_finite_differences() {
    use drillprobe::forward::string::StringBasis;
    use drillprobe::forward::{Channel, ForwardOperator};
    let mut op = spotted_startup(60);
    op.basis = StringBasis::Modal { modes: 12 };
    assert_string_sensitivities_match_finite_differences(&op);
    // the modal operator starts from rest only
    let mut steady = op.clone();
    steady.start = drillprobe::forward::string::StartState::SteadyRotation;
    let err = steady.predict(&[Channel::SurfaceTorque]).unwrap_err();
    assert!(err.reason.contains("from rest"), "{err}");
}

/// Well B (four BHA sections) with a 2 kN·m tight spot at `depth_m`.
fn well_b_with_spot(depth_m: f64) -> DrillString {
    let mut s = well_b(BhaConvention::Sections);
    s.tight_spots.push(drillprobe::drillstring::TightSpot {
        measured_depth_m: depth_m,
        level_n_m: 2000.0,
    });
    s
}

/// The four string parameters the sensitivities are taken to.
const ALL_STRING_PARAMETERS: [drillprobe::drillstring::parameters::StringParameter; 4] = {
    use drillprobe::drillstring::parameters::StringParameter as P;
    [
        P::WallFrictionCoefficient,
        P::DynamicRatio,
        P::TightSpotDepth,
        P::TightSpotLevel,
    ]
};

/// At t = 3 s: a state with sticking and sliding nodes, deterministic sensitivity blocks of
/// mixed sign in [−0.5, 0.5) for all four parameters, and the loop's augmented right-hand
/// side there: (y, sens, dy, dsens).
fn augmented_at_mixed_state(dynamics: &StringDynamics) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    use drillprobe::drillstring::surface_loop::SurfaceLoop;
    let m = dynamics.n_states();
    let np = ALL_STRING_PARAMETERS.len();
    let y = sticking_and_sliding_state(dynamics);
    let sens: Vec<f64> = (0..m * np)
        .map(|k| ((k * 7919) % 101) as f64 / 101.0 - 0.5)
        .collect();
    let (mut dy, mut ds) = (vec![0.0; m], vec![0.0; m * np]);
    dynamics.augmented_rhs(3.0, &y, &ALL_STRING_PARAMETERS, &sens, &mut dy, &mut ds);
    (y, sens, dy, ds)
}

/// The chain's fused augmented right-hand side (the friction law evaluated once for the state
/// and every sensitivity) against the generic one (rhs, J·s_q and ∂f/∂p_q separately), for
/// all four string parameters, at a state with sticking and sliding nodes and a tight spot;
/// also with μ_s = 0, where ∂f/∂μ_s still needs the law's shape.
#[test]
fn the_fused_augmented_rhs_is_the_generic_one() {
    let mut s = well_b_with_spot(1234.0);
    for mu in [s.wall_friction.static_coefficient, 0.0] {
        s.wall_friction.static_coefficient = mu;
        let dynamics = loop_of(&s, 24, SetpointProgram::ramp(4.0, 10.0));
        let m = dynamics.n_states();
        let params = ALL_STRING_PARAMETERS;
        let (y, sens, dy, ds) = augmented_at_mixed_state(&dynamics);
        let mut expected = vec![0.0; m];
        dynamics.rhs(3.0, &y, &mut expected);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + b.abs());
        for r in 0..m {
            assert!(
                close(dy[r], expected[r]),
                "f[{r}]: {} vs {}",
                dy[r],
                expected[r]
            );
        }
        let mut col = vec![0.0; m];
        for (q, p) in params.iter().enumerate() {
            dynamics.jacobian_times(3.0, &y, &sens[q * m..(q + 1) * m], &mut expected);
            dynamics.parameter_derivative(*p, &y, &mut col);
            for r in 0..m {
                let e = expected[r] + col[r];
                let a = ds[q * m + r];
                assert!(close(a, e), "μ_s = {mu}, {p:?} row {r}: {a} vs {e}");
            }
        }
        let moved = ds[..m].iter().any(|v| *v != 0.0);
        assert!(moved, "∂f/∂μ_s is not zero at μ_s = {mu}");
    }
}

/// Without sensitivity error control the augmented run takes the steps of the run without
/// sensitivities (only the state is error-tested; the same number, the step sizes to
/// rounding) and gives the same states to 1e-9 (at rtol 1e-6 other steps would differ by
/// ~1e-6); with it,
/// the sensitivities take part in the step-size control and the steps differ.
#[test]
fn sensitivities_ride_on_the_steps_of_the_plain_run() {
    use drillprobe::drillstring::parameters::StringParameter as P;
    let s = well_b_with_spot(1200.0);
    let dynamics = loop_of(
        &s,
        40,
        SetpointProgram::ramp(100.0 * std::f64::consts::PI / 30.0, 2.0),
    );
    let times: Vec<f64> = (1..=100).map(|k| 0.05 * k as f64).collect();
    let mut settings = IntegratorSettings {
        rtol: 1e-6,
        atol: 1e-8,
        method: drillprobe::numerics::ode::OdeMethod::Tsit45,
        ..Default::default()
    };
    let params = [P::TightSpotDepth, P::TightSpotLevel];
    let plain = dynamics
        .simulate_with_sensitivities(&[], &times, settings, None)
        .unwrap();
    let with_sens = dynamics
        .simulate_with_sensitivities(&params, &times, settings, None)
        .unwrap();
    let (c_plain, c_sens) = (plain.counters, with_sens.counters);
    let (states, plain) = (with_sens.states, plain.states);
    assert_eq!(c_sens.steps, c_plain.steps);
    assert_eq!(c_sens.rejected_steps, c_plain.rejected_steps);
    for (a, b) in states.iter().zip(&plain) {
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() <= 1e-9 * (1.0 + y.abs()), "{x} vs {y}");
        }
    }
    settings.sensitivity_error_control = true;
    let c_controlled = dynamics
        .simulate_with_sensitivities(&params, &times, settings, None)
        .unwrap()
        .counters;
    assert_ne!(c_controlled.steps, c_plain.steps);
}

/// The IMEX split of the chain: its explicit and implicit parts (the latter at g = 0, i.e.
/// f_I(y)) add up to the full right-hand side, for the state and for the sensitivity blocks of
/// all four parameters (the generic augmented rhs), at a state with sticking and sliding nodes.
#[test]
fn the_imex_split_adds_up_to_the_full_rhs() {
    use drillprobe::drillstring::parameters::StringParameter as P;
    use drillprobe::numerics::imex::SplitSystem;
    let s = well_b_with_spot(1234.0);
    let dynamics = loop_of(&s, 24, SetpointProgram::ramp(4.0, 10.0));
    let m = dynamics.n_states();
    let params = ALL_STRING_PARAMETERS;
    let (y, sens, dy, ds) = augmented_at_mixed_state(&dynamics);
    let expected: Vec<f64> = dy.iter().chain(&ds).copied().collect();
    for with_params in [false, true] {
        let p: &[P] = if with_params { &params } else { &[] };
        let split = dynamics.spot_split(p).unwrap();
        let full: Vec<f64> = y
            .iter()
            .chain(if with_params { &sens[..] } else { &[] })
            .copied()
            .collect();
        let (mut fe, mut fi) = (vec![0.0; full.len()], vec![0.0; full.len()]);
        split.explicit_rhs(3.0, &full, &mut fe);
        let mut z = full.clone();
        split.solve_implicit(3.0, 0.0, &mut z, &mut fi).unwrap();
        assert_eq!(z, full, "g = 0 leaves the stage");
        let scale = expected.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (k, (a, b)) in fe.iter().zip(&fi).enumerate() {
            let diff = (a + b - expected[k]).abs();
            assert!(
                diff <= 1e-12 * scale,
                "component {k}: {} vs {}",
                a + b,
                expected[k]
            );
        }
        assert!(
            fi.iter().any(|v| *v != 0.0),
            "the spot is in the implicit part"
        );
    }
    // an implicit stage solves Y = Z + g f_I(Y)
    let split = dynamics.spot_split(&[]).unwrap();
    let g = 2e-3;
    let (mut z, mut fi) = (y.clone(), vec![0.0; m]);
    split.solve_implicit(3.0, g, &mut z, &mut fi).unwrap();
    let (mut fe_z, mut fi_z) = (vec![0.0; m], vec![0.0; m]);
    let mut same = z.clone();
    split
        .solve_implicit(3.0, 0.0, &mut same, &mut fi_z)
        .unwrap();
    split.explicit_rhs(3.0, &z, &mut fe_z);
    for k in 0..m {
        assert!(
            (z[k] - (y[k] + g * fi_z[k])).abs() <= 1e-12 * (1.0 + y[k].abs()),
            "component {k}"
        );
        assert!((fi[k] - fi_z[k]).abs() <= 1e-9 * (1.0 + fi_z[k].abs()));
    }
}

/// Start-up of Well B (40 elements) against a 3.5 kN·m tight spot that sticks for the first
/// seconds: the IMEX integrator at (1e-6, 1e-6) matches a tight Tsit45 run within 2 % of the
/// torque noise of the localization studies (1 % of ~15 kN·m; 2.5 N·m when written), its
/// sensitivities stay within 5 % of the continuous ones (Tsit45 with sensitivity error control
/// at 1e-10; 2.0 % and 0.7 %), and it takes fewer steps than Tsit45 at the same tolerances
/// (2171 against 2734).
#[test]
fn imex_follows_a_stuck_tight_spot_with_bounded_sensitivities() {
    use drillprobe::drillstring::parameters::StringParameter as P;
    use drillprobe::numerics::ode::OdeMethod;
    let mut s = well_b_with_spot(1200.0);
    s.tight_spots[0].level_n_m = 3500.0;
    let dynamics = loop_of(
        &s,
        40,
        SetpointProgram::ramp(100.0 * std::f64::consts::PI / 30.0, 2.0),
    );
    let n = dynamics.n_nodes();
    let times: Vec<f64> = (1..=200).map(|k| 0.05 * k as f64).collect();
    let params = [P::TightSpotDepth, P::TightSpotLevel];
    let at = |method, rtol: f64, atol: f64, control: bool| IntegratorSettings {
        rtol,
        atol,
        method,
        sensitivity_error_control: control,
        ..Default::default()
    };
    let run = |settings| {
        let r = dynamics
            .simulate_with_sensitivities(&params, &times, settings, None)
            .unwrap();
        (r.states, r.sensitivities, r.counters)
    };
    let (reference, ref_sens, _) = run(at(OdeMethod::Tsit45, 1e-10, 1e-10, true));
    let torque_error = |states: &Vec<Vec<f64>>| {
        states
            .iter()
            .zip(&reference)
            .zip(&times)
            .map(|((a, b), &t)| {
                (dynamics.surface_torque_n_m(t, a) - dynamics.surface_torque_n_m(t, b)).abs()
            })
            .fold(0.0, f64::max)
    };
    let sens_error = |sens: &Vec<Vec<Vec<f64>>>, q: usize| {
        let (mut e, mut scale) = (0.0f64, 0.0f64);
        for (a, b) in sens.iter().zip(&ref_sens) {
            e = e.max((a[q][n] - b[q][n]).abs());
            scale = scale.max(b[q][n].abs());
        }
        e / scale
    };
    let (imex, imex_sens, c_imex) = run(at(OdeMethod::Imex, 1e-6, 1e-6, false));
    let err = torque_error(&imex);
    assert!(err < 0.02 * 150.0, "IMEX surface torque off by {err} N m");
    for q in 0..2 {
        let e = sens_error(&imex_sens, q);
        assert!(e < 0.05, "IMEX sensitivity {q}: relative error {e}");
    }
    let (_, _, c_tsit) = run(at(OdeMethod::Tsit45, 1e-6, 1e-6, false));
    assert!(
        c_imex.steps < c_tsit.steps,
        "{} vs {} steps",
        c_imex.steps,
        c_tsit.steps
    );
}

/// The string operator's sensitivities with the IMEX integrator against central differences
/// (the test of the Tsit45 operator, same tolerances).
#[test]
fn imex_string_operator_sensitivities_match_finite_differences() {
    let mut op = spotted_startup(30);
    op.settings.method = drillprobe::numerics::ode::OdeMethod::Imex;
    assert_string_sensitivities_match_finite_differences(&op);
}
