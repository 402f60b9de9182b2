//! The string as a forward operator: its sensitivities against finite differences (FE chain,
//! modal, IMEX), the modal operator's convergence to the fine chain, the fused augmented
//! right-hand side, sensitivities on the steps of the plain run, the IMEX split.

use drillprobe::drillstring::dynamics::StringDynamics;
use drillprobe::drillstring::record::BhaConvention;
use drillprobe::drillstring::setpoint::SetpointProgram;
use drillprobe::drillstring::DrillString;
use drillprobe::numerics::ode::IntegratorSettings;

use crate::field_string::*;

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
    assert_sensitivities_match(op, &ALL_STRING_PARAMETERS);
}

/// [`assert_string_sensitivities_match_finite_differences`] for the parameters `params`.
fn assert_sensitivities_match(
    op: &drillprobe::forward::string::StringOperator,
    params: &[drillprobe::drillstring::parameters::StringParameter],
) {
    use drillprobe::forward::{Channel, ForwardOperator};
    let channels = [Channel::SurfaceTorque, Channel::SurfaceSpeed];
    let sp = op.predict_with_sensitivities(&channels, params).unwrap();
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

/// Two tight spots (2 kN·m at 1234 m, 1.5 kN·m at 2100 m): each spot's depth and level are
/// parameters of their own, each checked against central differences on the chain (30
/// elements) and the modal operator (12 modes); the second spot's sensitivities are not the
/// first's (a parameter bound to the wrong spot would pass the checks of one spot).
#[test]
fn two_tight_spots_have_sensitivities_of_their_own() {
    use drillprobe::drillstring::parameters::StringParameter as P;
    use drillprobe::forward::string::StringBasis;
    use drillprobe::forward::{Channel, ContactOperator, ForwardOperator};
    let mut op = spotted_startup(30);
    op.add_contact(2100.0, 1500.0);
    assert_eq!(op.contact_count(), 2);
    assert_eq!(op.value(P::TightSpotDepth(1)), 2100.0);
    assert_eq!(op.value(P::TightSpotLevel(1)), 1500.0);
    let params = [
        P::TightSpotDepth(0),
        P::TightSpotLevel(0),
        P::TightSpotDepth(1),
        P::TightSpotLevel(1),
    ];
    assert_sensitivities_match(&op, &params);
    let sp = op
        .predict_with_sensitivities(&[Channel::SurfaceTorque], &params)
        .unwrap();
    let s = &sp.sensitivities[0];
    let distance = |a: &[f64], b: &[f64]| {
        let n = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        a.iter()
            .zip(b)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
            / n
    };
    assert!(
        distance(&s[0], &s[2]) > 0.1,
        "the depths' sensitivities coincide"
    );
    assert!(
        distance(&s[1], &s[3]) > 0.1,
        "the levels' sensitivities coincide"
    );
    let mut modal = spotted_startup(60);
    modal.add_contact(2100.0, 1500.0);
    modal.basis = StringBasis::Modal { modes: 12 };
    assert_sensitivities_match(&modal, &params);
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
        P::TightSpotDepth(0),
        P::TightSpotLevel(0),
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
            dynamics.parameter_derivative(*p, 3.0, &y, &mut col);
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
/// sensitivities (only the state is error-tested; the same number to one or two, the step
/// sizes to rounding) and the states to the tolerance, 1e-6 (the right-hand side of the state
/// is the plain run's bit for bit, but the error norm over the augmented system rounds
/// differently; through the stick-slip those rounding differences grow until an accept/reject
/// decision flips, and from there the two runs differ by their local errors); with it, the
/// sensitivities take part in the step-size control and the steps differ by more than ten.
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
    let params = [P::TightSpotDepth(0), P::TightSpotLevel(0)];
    let plain = dynamics
        .simulate_with_sensitivities(&[], &times, settings, None)
        .unwrap();
    let with_sens = dynamics
        .simulate_with_sensitivities(&params, &times, settings, None)
        .unwrap();
    let (c_plain, c_sens) = (plain.counters, with_sens.counters);
    let (states, plain) = (with_sens.states, plain.states);
    // the sensitivities' blocks enter the error norm at atol 1e20: the step sizes agree to
    // rounding, which over ~2500 steps can move the count by one
    assert!(
        c_sens.steps.abs_diff(c_plain.steps) <= 2,
        "{c_sens:?} vs {c_plain:?}"
    );
    assert!(
        c_sens.rejected_steps.abs_diff(c_plain.rejected_steps) <= 4,
        "{c_sens:?} vs {c_plain:?}"
    );
    for (a, b) in states.iter().zip(&plain) {
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() <= 1e-6 * (1.0 + y.abs()), "{x} vs {y}");
        }
    }
    settings.sensitivity_error_control = true;
    let c_controlled = dynamics
        .simulate_with_sensitivities(&params, &times, settings, None)
        .unwrap()
        .counters;
    assert!(
        c_controlled.steps.abs_diff(c_plain.steps) > 10,
        "{c_controlled:?} vs {c_plain:?}"
    );
}

/// The IMEX splits of the chain (the tight spots implicit; all friction implicit): their
/// explicit and implicit parts (the latter at g = 0, i.e. f_I(y)) add up to the full right-hand
/// side, for the state and for the sensitivity blocks of all four parameters (the generic
/// augmented rhs), at a state with sticking and sliding nodes; and an implicit stage solves
/// Y = Z + g f_I(Y), its sensitivity blocks σ = σ_Z + g(J_I σ + ∂f_I/∂p).
#[test]
fn the_imex_split_adds_up_to_the_full_rhs() {
    use drillprobe::drillstring::parameters::StringParameter as P;
    use drillprobe::numerics::imex::SplitSystem;
    let s = well_b_with_spot(1234.0);
    let dynamics = loop_of(&s, 24, SetpointProgram::ramp(4.0, 10.0));
    let n = dynamics.n_nodes();
    let params = ALL_STRING_PARAMETERS;
    let (y, sens, dy, ds) = augmented_at_mixed_state(&dynamics);
    let expected: Vec<f64> = dy.iter().chain(&ds).copied().collect();
    for wall in [false, true] {
        for with_params in [false, true] {
            let p: &[P] = if with_params { &params } else { &[] };
            let split = dynamics.friction_split(p, wall).unwrap();
            let full: Vec<f64> = y
                .iter()
                .chain(if with_params { &sens[..] } else { &[] })
                .copied()
                .collect();
            let len = full.len();
            let (mut fe, mut fi) = (vec![0.0; len], vec![0.0; len]);
            split.explicit_rhs(3.0, &full, &mut fe);
            let mut z = full.clone();
            split.solve_implicit(3.0, 0.0, &mut z, &mut fi).unwrap();
            assert_eq!(z, full, "g = 0 leaves the stage");
            let scale = expected.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            for (k, (a, b)) in fe.iter().zip(&fi).enumerate() {
                let diff = (a + b - expected[k]).abs();
                assert!(
                    diff <= 1e-12 * scale,
                    "wall implicit {wall}, component {k}: {} vs {}",
                    a + b,
                    expected[k]
                );
            }
            let implicit_nodes = (0..n).filter(|&i| fi[n + i] != 0.0).count();
            if wall {
                assert!(
                    implicit_nodes > 2,
                    "the wall friction is in the implicit part"
                );
            } else {
                assert_eq!(implicit_nodes, 1, "only the spot's own node is implicit");
            }
            // an implicit stage solves Y = Z + g f_I(Y), its sensitivities the linear stage
            let g = 2e-3;
            let (mut stage, mut fi_stage) = (full.clone(), vec![0.0; len]);
            split
                .solve_implicit(3.0, g, &mut stage, &mut fi_stage)
                .unwrap();
            let (mut same, mut fi_at) = (stage.clone(), vec![0.0; len]);
            split
                .solve_implicit(3.0, 0.0, &mut same, &mut fi_at)
                .unwrap();
            // the spot's own node (and its rows in every sensitivity block), or the wall's nodes
            let moved = (0..len).filter(|&k| stage[k] != full[k]).count();
            let least = if wall { 3 } else { 1 + p.len() };
            assert!(moved >= least, "the stage moved {moved} components");
            for k in 0..len {
                assert!(
                    (stage[k] - (full[k] + g * fi_at[k])).abs() <= 1e-11 * (1.0 + full[k].abs()),
                    "wall implicit {wall}, component {k}: {} vs {}",
                    stage[k],
                    full[k] + g * fi_at[k]
                );
                assert!(
                    (fi_stage[k] - fi_at[k]).abs() <= 1e-9 * (1.0 + fi_at[k].abs()),
                    "wall implicit {wall}, component {k}"
                );
            }
        }
    }
}

/// Start-up of Well B (40 elements) against a 3.5 kN·m tight spot that sticks for the first
/// seconds: the IMEX integrator at (1e-6, 1e-6) matches a tight Tsit45 run within 3 % of the
/// torque noise of the localization studies (1 % of ~15 kN·m; 3.6 N·m with the spot on a node
/// of its own, 2.5 N·m inside its element), its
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
    let params = [P::TightSpotDepth(0), P::TightSpotLevel(0)];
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
    assert!(err < 0.03 * 150.0, "IMEX surface torque off by {err} N m");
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

/// The string operator's sensitivities with both IMEX splits against central differences (the
/// test of the Tsit45 operator, same tolerances).
#[test]
fn imex_string_operator_sensitivities_match_finite_differences() {
    let mut op = spotted_startup(30);
    op.settings.method = drillprobe::numerics::ode::OdeMethod::Imex;
    assert_string_sensitivities_match_finite_differences(&op);
    op.settings.method = drillprobe::numerics::ode::OdeMethod::ImexWall;
    assert_string_sensitivities_match_finite_differences(&op);
}

/// Well B in the reference's form (Kelvin–Voigt 2 ms, regularization 3 mrad/s; 40 elements), a
/// 10 s ramp to 40 rpm and 25 s (the bit sticks, breaks away at ~11 s and sticks again): with
/// every friction term implicit the IMEX method is not held by the sticking nodes (their slope
/// F_i/ω_ε is a rate of ~1e4 1/s): it takes under a third of Tsit45's steps at the same
/// tolerance (6928 against 56 738 when written), and its surface torque and bit speed stay within 0.5 % of their ranges of a tight
/// BDF run (rtol 1e-9).
#[test]
fn imex_wall_is_not_held_by_the_sticking_nodes() {
    use drillprobe::drillstring::ModelForm;
    use drillprobe::numerics::ode::OdeMethod;
    let s = ModelForm {
        kelvin_voigt_s: Some(0.002),
        external_damping_rate_per_s: Some(0.0),
        regularization_speed_rad_s: Some(0.003),
    }
    .apply(&well_b(BhaConvention::Sections))
    .unwrap();
    let dynamics = loop_of(
        &s,
        40,
        SetpointProgram::ramp(40.0 * std::f64::consts::PI / 30.0, 10.0),
    );
    let run = |method, tol: f64| {
        let r = dynamics.simulate(
            None,
            25.0,
            0.05,
            IntegratorSettings {
                rtol: tol,
                atol: tol,
                method,
                ..Default::default()
            },
        );
        assert!(
            matches!(
                r.status,
                drillprobe::numerics::ode::IntegrationStatus::Completed
            ),
            "{method:?}: {:?}",
            r.status
        );
        r
    };
    let reference = run(OdeMethod::Bdf, 1e-9);
    let imex = run(OdeMethod::ImexWall, 1e-6);
    let tsit = run(OdeMethod::Tsit45, 1e-6);
    let stuck = reference
        .bit_speed_rad_s
        .iter()
        .filter(|w| w.abs() < 0.1)
        .count();
    assert!(stuck > 100, "the bit sticks ({stuck} of 501 samples)");
    let range = |v: &[f64]| {
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - v.iter().copied().fold(f64::INFINITY, f64::min)
    };
    for (name, a, b) in [
        (
            "surface torque",
            &imex.surface_torque_n_m,
            &reference.surface_torque_n_m,
        ),
        (
            "bit speed",
            &imex.bit_speed_rad_s,
            &reference.bit_speed_rad_s,
        ),
    ] {
        let worst = a
            .iter()
            .zip(b.iter())
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 0.005 * range(b),
            "{name}: worst difference {worst} against a range of {}",
            range(b)
        );
    }
    assert!(
        3 * imex.counters.steps < tsit.counters.steps,
        "IMEX (all friction implicit) {} steps, Tsit45 {}",
        imex.counters.steps,
        tsit.counters.steps
    );
}
