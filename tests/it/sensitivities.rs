//! Forward sensitivities of the coupled bench against finite differences, across the clamp.

use drillprobe::coupled::experiment::{
    simulate, simulate_with_sensitivities, Clamp, ClampMode, Experiment,
};
use drillprobe::coupled::parameters::BenchParameter;
use drillprobe::coupled::{CoupledBench, ModalDamping, RotorConstraint};
use drillprobe::lumped::LumpedChain;
use drillprobe::numerics::ode::IntegratorSettings;

use crate::common::paper_bench;

#[test]
fn parameter_derivatives_of_the_rhs_match_finite_differences() {
    let bench = paper_bench(Some("table3_l1"));
    let chain = LumpedChain::uniform(&bench, 5).unwrap();
    let models = [
        CoupledBench::lumped_distributed(&bench, &chain).unwrap(),
        CoupledBench::modal(&bench, 5, ModalDamping::Absolute).unwrap(),
    ];
    for model in models {
        let n = model.n_coordinates();
        let mut y: Vec<f64> = (0..n).map(|k| 1e-3 * k as f64).collect();
        y.extend((0..n).map(|k| 0.7 + 0.1 * k as f64));
        y.push(1.3);
        for c in [
            RotorConstraint::default(),
            RotorConstraint {
                lock_rotor1: true,
                brake_gain_n_m_s_per_rad: 0.0,
            },
        ] {
            for p in BenchParameter::ALL {
                let mut d = vec![0.0; y.len()];
                model.parameter_derivative(p, 0.0, &y, c, &mut d);
                let v = p.get(&model);
                let h = 1e-6 * v.abs();
                let f = |value: f64| {
                    let mut m = model.clone();
                    p.set(&mut m, value);
                    let mut dy = vec![0.0; y.len()];
                    m.rhs(0.0, &y, 4.0, c, &mut dy);
                    dy
                };
                let (up, dn) = (f(v + h), f(v - h));
                for r in 0..y.len() {
                    let fd = (up[r] - dn[r]) / (2.0 * h);
                    assert!(
                        (fd - d[r]).abs()
                            <= 1e-6 * (fd.abs() + d[r].abs())
                                + 1e-9 * (up[r].abs() + 1.0) / h * 1e-7,
                        "{} {}: row {r}: {} vs fd {fd}",
                        model.label,
                        p.name(),
                        d[r]
                    );
                }
            }
        }
    }
}

#[test]
fn forward_sensitivities_match_finite_differences_across_the_clamp() {
    let bench = paper_bench(Some("table3_l1"));
    let chain = LumpedChain::uniform(&bench, 4).unwrap();
    let model = CoupledBench::lumped_distributed(&bench, &chain).unwrap();
    let experiment =
        Experiment::clamp_test(4.0, 2.0, 1e-2, Some(Clamp::from(1.2, ClampMode::ExactLock)));
    let params = [
        BenchParameter::ArmatureResistanceOhm,
        BenchParameter::DriveFrictionNm,
        BenchParameter::Rotor1FrictionNm,
        BenchParameter::ShaftDampingNs,
    ];
    let tight = IntegratorSettings {
        rtol: 1e-10,
        atol: 1e-12,
        ..Default::default()
    };
    let st = simulate_with_sensitivities(&model, &experiment, &params, tight);
    assert_eq!(st.trajectory.times_s.len(), 201);
    let ic = model.current_index();
    let n = model.n_coordinates();
    for (q, p) in params.iter().enumerate() {
        let v = p.get(&model);
        let h = 1e-4 * v;
        let run = |value: f64| {
            let mut m = model.clone();
            p.set(&mut m, value);
            simulate(&m, &experiment, tight)
        };
        let (up, dn) = (run(v + h), run(v - h));
        // current and drive speed at samples before and after the clamp
        for k in [50, 110, 125, 150, 200] {
            for (state, what) in [(ic, "current"), (n, "drive speed")] {
                let fd = (up.states[k][state] - dn.states[k][state]) / (2.0 * h);
                let s = st.sensitivities[k][q][state];
                let scale = fd.abs().max(s.abs()).max(1e-6);
                assert!(
                    (fd - s).abs() < 2e-3 * scale + 1e-7,
                    "d {what}/d {} at t = {}: sens {s} vs fd {fd}",
                    p.name(),
                    st.trajectory.times_s[k]
                );
            }
        }
    }
}

/// `model` with a contact of 0.05 N·m at `x_c`.
fn with_contact(
    bench: &drillprobe::bench::Bench,
    mut model: CoupledBench,
    x_c: f64,
) -> CoupledBench {
    model.add_contact(
        "contact",
        drillprobe::coupled::ContactFriction::always_active(x_c, bench.bearing_friction(0.05)),
    );
    model
}

fn contact_chain(bench: &drillprobe::bench::Bench, n_fixed: usize, x_c: f64) -> CoupledBench {
    with_contact(
        bench,
        CoupledBench::contact_chain(bench, n_fixed).unwrap(),
        x_c,
    )
}

#[test]
fn a_contact_chain_moves_its_contact_node_and_its_position_derivative_is_exact() {
    // the contact node moves with x_c (stiffness, inertia and damping shares of the neighbours
    // change): ∂f/∂x_c against central differences of the re-meshed chain, free and locked,
    // for contacts in both segments and next to J2
    let bench = paper_bench(Some("table3_l1"));
    // 1.73 m lies within 1 % of l of J2: interpolated onto an auxiliary node, no moving node
    for x_c in [0.52, 1.70, 1.73, 2.2] {
        let model = contact_chain(&bench, 8, x_c);
        assert_eq!(model.n_coordinates(), 9, "one node added for {x_c}");
        let positions = match &model.structure {
            drillprobe::coupled::Structure::Chain { positions_m, .. } => positions_m.clone(),
            _ => unreachable!(),
        };
        match model.contact_node(0) {
            Some(node) => assert!((positions[node] - x_c).abs() < 1e-12),
            None => assert!((x_c - bench.rotor2_position_m).abs() < 0.01 * bench.shaft_length_m),
        }
        let n = model.n_coordinates();
        let mut y: Vec<f64> = (0..n).map(|k| 1e-3 * k as f64 * (k as f64 - 3.0)).collect();
        y.extend((0..n).map(|k| 0.7 + 0.1 * k as f64));
        y.push(1.3);
        for c in [
            RotorConstraint::default(),
            RotorConstraint {
                lock_rotor1: true,
                brake_gain_n_m_s_per_rad: 0.0,
            },
        ] {
            for p in [
                BenchParameter::ContactPositionM(0),
                BenchParameter::ContactLevelNm(0),
            ] {
                let mut d = vec![0.0; y.len()];
                model.parameter_derivative(p, 0.0, &y, c, &mut d);
                let v = p.get(&model);
                let h = 1e-6 * v.abs();
                let f = |value: f64| {
                    let mut m = model.clone();
                    p.set(&mut m, value);
                    let mut dy = vec![0.0; y.len()];
                    m.rhs(0.0, &y, 4.0, c, &mut dy);
                    dy
                };
                let (up, dn) = (f(v + h), f(v - h));
                for r in 0..y.len() {
                    let fd = (up[r] - dn[r]) / (2.0 * h);
                    assert!(
                        (fd - d[r]).abs()
                            <= 1e-5 * (fd.abs() + d[r].abs())
                                + 1e-9 * (up[r].abs() + 1.0) / h * 1e-7,
                        "x_c = {x_c}, {}: row {r}: {} vs fd {fd}",
                        p.name(),
                        d[r]
                    );
                }
            }
        }
    }
}

#[test]
fn the_contact_chain_is_continuous_where_a_contact_switches_to_interpolation_next_to_j2() {
    let bench = paper_bench(Some("table3_l1"));
    let switch = bench.rotor2_position_m - 0.01 * bench.shaft_length_m;
    let experiment =
        Experiment::clamp_test(4.0, 3.0, 1e-2, Some(Clamp::from(1.2, ClampMode::ExactLock)));
    let tight = IntegratorSettings {
        rtol: 1e-9,
        atol: 1e-12,
        ..Default::default()
    };
    let drive = |x: f64| {
        let m = contact_chain(&bench, 10, x);
        let traj = simulate(&m, &experiment, tight);
        traj.states
            .iter()
            .map(|y| m.speeds(y).0)
            .collect::<Vec<f64>>()
    };
    let (a, b) = (drive(switch - 1e-7), drive(switch + 1e-7));
    let gap = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(gap < 1e-4, "drive speed jumps by {gap} rad/s at the switch");
}

#[test]
fn contact_chain_sensitivities_to_the_contact_match_finite_differences_across_the_clamp() {
    let bench = paper_bench(Some("table3_l1"));
    let model = contact_chain(&bench, 8, 1.55);
    let experiment =
        Experiment::clamp_test(4.0, 2.0, 1e-2, Some(Clamp::from(1.2, ClampMode::ExactLock)));
    let params = [
        BenchParameter::ContactPositionM(0),
        BenchParameter::ContactLevelNm(0),
        BenchParameter::DriveFrictionNm,
    ];
    let tight = IntegratorSettings {
        rtol: 1e-10,
        atol: 1e-12,
        ..Default::default()
    };
    let st = simulate_with_sensitivities(&model, &experiment, &params, tight);
    assert_eq!(st.trajectory.times_s.len(), 201);
    let ic = model.current_index();
    for (q, p) in params.iter().enumerate() {
        let v = p.get(&model);
        let h = 1e-5 * v;
        let run = |value: f64| {
            let mut m = model.clone();
            p.set(&mut m, value);
            simulate(&m, &experiment, tight)
        };
        let (up, dn) = (run(v + h), run(v - h));
        for k in [50, 110, 125, 150, 200] {
            for what in ["current", "drive speed"] {
                let value = |m: &CoupledBench, y: &[f64]| match what {
                    "current" => y[ic],
                    _ => m.speeds(y).0,
                };
                let fd = (value(&model, &up.states[k]) - value(&model, &dn.states[k])) / (2.0 * h);
                let n = model.n_coordinates();
                let s = match what {
                    "current" => st.sensitivities[k][q][ic],
                    _ => model.drive.dot(&st.sensitivities[k][q][n..2 * n]),
                };
                let scale = fd.abs().max(s.abs()).max(1e-6);
                assert!(
                    (fd - s).abs() < 5e-3 * scale + 1e-7,
                    "d {what}/d {} at t = {}: sens {s} vs fd {fd}",
                    p.name(),
                    st.trajectory.times_s[k]
                );
            }
        }
    }
}

/// Predicted current and drive speed of `m` on the 4 V clamp test (3 s, 1 ms samples).
fn clamp_test_signals(m: &CoupledBench, settings: IntegratorSettings) -> Vec<(f64, f64)> {
    let experiment =
        Experiment::clamp_test(4.0, 3.0, 1e-3, Some(Clamp::from(1.2, ClampMode::ExactLock)));
    let traj = simulate(m, &experiment, settings);
    assert_eq!(traj.times_s.len(), 3001, "{}", m.label);
    traj.states
        .iter()
        .map(|y| (y[m.current_index()], m.speeds(y).0))
        .collect()
}

/// ½χ² between two sets of (current, drive speed) in noise units (σ = 5 mA, 0.01 rad/s).
fn half_chi2_between(a: &[(f64, f64)], b: &[(f64, f64)]) -> f64 {
    0.5 * a
        .iter()
        .zip(b)
        .map(|(a, b)| ((a.0 - b.0) / 0.005).powi(2) + ((a.1 - b.1) / 0.01).powi(2))
        .sum::<f64>()
}

#[test]
fn a_node_at_the_contact_converges_faster_than_a_fine_uniform_chain() {
    // predicted current and drive speed (4 V clamp test) of a contact 4 cm left of J2, against
    // a 160-node uniform chain, in noise units (σ = 5 mA, 0.01 rad/s): the contact chain with
    // 12 fixed nodes beats a uniform chain of 40; without contacts it is the uniform chain
    let bench = paper_bench(Some("table3_l1"));
    let settings = IntegratorSettings {
        rtol: 1e-8,
        atol: 1e-11,
        ..Default::default()
    };
    let x_c = 1.70;
    let with_contact = |m: CoupledBench| with_contact(&bench, m, x_c);
    let signals = |m: &CoupledBench| clamp_test_signals(m, settings);
    let uniform = |n| {
        CoupledBench::lumped_distributed(&bench, &LumpedChain::uniform(&bench, n).unwrap()).unwrap()
    };
    let reference = signals(&with_contact(uniform(160)));
    let half_chi2 = |s: &[(f64, f64)]| half_chi2_between(s, &reference);
    let uniform40 = half_chi2(&signals(&with_contact(uniform(40))));
    let contact12 = half_chi2(&signals(&contact_chain(&bench, 12, x_c)));
    let contact24 = half_chi2(&signals(&contact_chain(&bench, 24, x_c)));
    assert!(
        contact12 < uniform40 / 5.0,
        "contact chain 12: {contact12}, uniform 40: {uniform40}"
    );
    assert!(contact24 < contact12, "24: {contact24}, 12: {contact12}");
    // no contact: the contact chain is the uniform chain
    use drillprobe::coupled::Structure;
    let parts = |m: &CoupledBench| match &m.structure {
        Structure::Chain {
            positions_m,
            inertias_kg_m2,
            stiffness_n_m_per_rad,
            ground_dampers_n_m_s,
            ..
        } => [
            positions_m.clone(),
            inertias_kg_m2.clone(),
            stiffness_n_m_per_rad.clone(),
            ground_dampers_n_m_s.clone(),
        ],
        _ => unreachable!(),
    };
    let (plain, u9) = (
        parts(&CoupledBench::contact_chain(&bench, 9).unwrap()),
        parts(&uniform(9)),
    );
    for (a, b) in plain.iter().zip(&u9) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!(
                (x - y).abs() <= 1e-12 * x.abs().max(y.abs()),
                "{a:?} vs {b:?}"
            );
        }
    }
}

#[test]
fn contact_chain_signals_converge_with_the_mesh_away_from_j2() {
    // predicted current and drive speed (4 V clamp test) of a contact chain with n fixed
    // nodes against 160, in noise units (σ = 5 mA, 0.01 rad/s): in the first segment, mid
    // shaft and between J2 and J1 it falls by more than 8 per doubling of n (second order in
    // the signals is 16; measured about 20: 0.52 / 0.026 / 0.0011 at 0.3 m) and is below
    // 0.005 at 80 nodes.
    // (Next to J2 at the higher levels it does not converge: whether the contact node
    // chatters on Ψ2's falling branch depends on the mesh, README, inverse problems: at
    // 1.70 m, 0.078 N·m 20, 40 and 80 nodes agree and 80 against 160 is ½χ² 56.)
    let bench = paper_bench(Some("table3_l1"));
    let settings = IntegratorSettings {
        rtol: 1e-7,
        atol: 1e-10,
        ..Default::default()
    };
    let signals = |n: usize, x_c: f64| clamp_test_signals(&contact_chain(&bench, n, x_c), settings);
    for x_c in [0.3, 1.0, 2.1] {
        let finest = signals(160, x_c);
        let half_chi2: Vec<f64> = [20, 40, 80]
            .iter()
            .map(|&n| half_chi2_between(&signals(n, x_c), &finest))
            .collect();
        assert!(
            half_chi2.windows(2).all(|w| w[1] < w[0] / 8.0) && half_chi2[2] < 0.005,
            "x_c = {x_c} m: ½χ² of 20 / 40 / 80 against 160 nodes {half_chi2:?}"
        );
    }
}

#[test]
fn a_sensitivity_does_not_depend_on_which_others_are_solved_with_it() {
    // the localization's consider covariance solves the sensitivities to the calibrated values
    // alone (the estimated parameters' columns are the fit's): they must be those of the full
    // set, to the integrator's tolerance (contact chain, contact at 1.0 m, 4 V clamp test,
    // rtol 1e-6 as the estimator runs; measured: at most 1.5e-4 of the column's largest value)
    use BenchParameter as P;
    let bench = paper_bench(Some("table3_l1"));
    let model = contact_chain(&bench, 12, 1.0);
    let experiment =
        Experiment::clamp_test(4.0, 3.0, 1e-2, Some(Clamp::from(1.2, ClampMode::ExactLock)));
    let settings = IntegratorSettings {
        rtol: 1e-6,
        atol: 1e-9,
        ..Default::default()
    };
    let considered = [P::DriveFrictionNm, P::Rotor1FrictionNm];
    let mut full = vec![
        P::ContactPositionM(0),
        P::ContactLevelNm(0),
        P::ArmatureResistanceOhm,
    ];
    full.extend(considered);
    let all = simulate_with_sensitivities(&model, &experiment, &full, settings);
    let alone = simulate_with_sensitivities(&model, &experiment, &considered, settings);
    let (ic, n) = (model.current_index(), model.n_coordinates());
    for (q, p) in considered.iter().enumerate() {
        for state in [ic, n] {
            let column = |s: &drillprobe::coupled::experiment::SensitivityTrajectory,
                          q: usize|
             -> Vec<f64> {
                s.sensitivities.iter().map(|at| at[q][state]).collect()
            };
            let (a, b) = (column(&all, 3 + q), column(&alone, q));
            let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let worst = a
                .iter()
                .zip(&b)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            assert!(scale > 0.0);
            assert!(
                worst <= 1e-3 * scale,
                "∂y[{state}]/∂{}: differs by {worst:e} (scale {scale:e})",
                p.name()
            );
        }
    }
}
