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

pub(crate) fn well_b(convention: BhaConvention) -> DrillString {
    let (record, doc) = StringRecord::load(&repo().join("data/strings/well_b.toml")).unwrap();
    record.build(&doc, convention, None).unwrap()
}

pub(crate) fn two_sections(j1: f64, j2: f64, l: f64) -> DrillString {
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

pub(crate) fn loop_of(
    s: &DrillString,
    elements: usize,
    setpoint: SetpointProgram,
) -> StringDynamics {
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
pub(crate) fn sticking_and_sliding_state(dynamics: &StringDynamics) -> Vec<f64> {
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
