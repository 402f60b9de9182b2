//! The coupled bench on both forward operators: equilibria, Jacobians, stall, clamp, energy.

use std::sync::Arc;

use drillprobe::bench::{Bench, BenchSelection};
use drillprobe::continuous::modal::{FrictionAt, TimeTorque};
use drillprobe::coupled::experiment::{simulate, Clamp, ClampMode, Experiment};
use drillprobe::coupled::{CoupledBench, ModalDamping, RotorConstraint};
use drillprobe::lumped::LumpedChain;
use drillprobe::numerics::ode::{IntegrationStatus, IntegratorSettings};

use crate::common::{assert_jacobian_matches_fd, paper_bench, repo};

fn bench_on_chain(n: usize, damper: f64) -> CoupledBench {
    let bench = paper_bench(Some("table3_l1"));
    let chain = LumpedChain::uniform(&bench, n).unwrap();
    CoupledBench::lumped(&bench, &chain, vec![damper; n - 1]).unwrap()
}

fn lock_at(t: f64) -> Option<Clamp> {
    Some(Clamp::from(t, ClampMode::ExactLock))
}

fn bench_with_r(r: f64) -> Bench {
    let mut sel = BenchSelection {
        variant: Some("table3_l1".into()),
        ..Default::default()
    };
    sel.overrides
        .insert("motor.armature_resistance_ohm".into(), r);
    Bench::load(&repo().join("data/bench/paper_bench.toml"), &sel, None).unwrap()
}

#[test]
fn free_running_steady_state_is_an_equilibrium_of_both_operators() {
    let bench = paper_bench(Some("table3_l1"));
    let models = [
        bench_on_chain(9, 0.002),
        CoupledBench::modal(&bench, 8, ModalDamping::ElasticOnly).unwrap(),
        CoupledBench::modal(&bench, 8, ModalDamping::Absolute).unwrap(),
    ];
    for model in models {
        let y = model
            .free_running_state(4.0)
            .expect("4 V breaks the static friction with R = 1 ohm");
        let n = model.n_coordinates();
        let mut dy = vec![0.0; model.n_states()];
        model.rhs(0.0, &y, 4.0, RotorConstraint::default(), &mut dy);
        for (k, d) in dy.iter().enumerate().skip(n) {
            let scale = if k < 2 * n {
                2.1678 / model.structure.mass(k - n).min(1.0)
            } else {
                4.0 / model.armature_inductance_h
            };
            assert!(d.abs() < 1e-9 * scale, "{}: state {k}: {d}", model.label);
        }
    }
    // absolute shaft damping (Eq. 23 as printed) brakes the rigid rotation: slower steady state
    let rel = CoupledBench::modal(&bench, 8, ModalDamping::ElasticOnly).unwrap();
    let abs = CoupledBench::modal(&bench, 8, ModalDamping::Absolute).unwrap();
    let (w_rel, _) = rel.free_running_steady_state(4.0).unwrap();
    let (w_abs, _) = abs.free_running_steady_state(4.0).unwrap();
    let d_l = bench.distributed_damping_n_s * bench.shaft_length_m;
    assert!(
        (abs.structure.rigid_damping_n_m_s() - d_l).abs() < 1e-9 * d_l,
        "rigid damping {} vs D l = {d_l}",
        abs.structure.rigid_damping_n_m_s()
    );
    assert!(w_abs < w_rel, "{w_abs} vs {w_rel}");
}

/// A state with node/modal speeds `speed_scale`·(k − 1.5): 2e-4 puts the chain's nodes inside
/// the friction band, 0.05 puts every site well outside it (Ψ2 is only C¹ at the band edge,
/// where a central difference is not accurate).
fn test_state(model: &CoupledBench, speed_scale: f64) -> Vec<f64> {
    let n = model.n_coordinates();
    let mut y: Vec<f64> = (0..n).map(|k| -1e-3 * k as f64).collect();
    y.extend((0..n).map(|k| speed_scale * (k as f64 - 1.5)));
    y.push(1.7);
    y.resize(model.n_states(), 0.3);
    y
}

#[test]
fn coupled_jacobian_matches_finite_differences_on_both_operators() {
    let bench = paper_bench(Some("table3_l1"));
    let mut chain = bench_on_chain(5, 0.002);
    let mut modal = CoupledBench::modal(&bench, 6, ModalDamping::Absolute).unwrap();
    for model in [&mut chain, &mut modal] {
        model.energy_accounting = true;
        // a rubbing contact between nodes and a time-dependent torque: the site-torque hook
        model.add_site_torque(
            "contact",
            Arc::new(FrictionAt {
                position_m: 0.9,
                law: bench.bearing_friction(0.05),
            }),
        );
        model.add_site_torque(
            "pulse",
            Arc::new(TimeTorque {
                position_m: 2.0,
                law: |t: f64| 0.1 * t.sin(),
            }),
        );
    }
    for (model, speed_scale) in [(&chain, 2e-4), (&chain, 0.05), (&modal, 0.05)] {
        for c in [
            RotorConstraint::default(),
            RotorConstraint {
                lock_rotor1: true,
                brake_gain_n_m_s_per_rad: 0.0,
            },
            RotorConstraint {
                lock_rotor1: false,
                brake_gain_n_m_s_per_rad: 50.0,
            },
        ] {
            let y = test_state(model, speed_scale);
            let jac = model.jacobian(0.4, &y, 4.0, c);
            assert_jacobian_matches_fd(|y, dy| model.rhs(0.4, y, 4.0, c, dy), &jac, &y, 1e-7);
        }
    }
}

#[test]
fn a_torque_between_nodes_is_shared_by_virtual_work() {
    // T δθ(x) = Σ_k F_k δq_k for any δq: the chain's linear interpolation weights
    let model = bench_on_chain(7, 0.0);
    let x = 1.0;
    let shape = model.structure.shape_at(x);
    assert_eq!(shape.0.len(), 2);
    let w: f64 = shape.0.iter().map(|p| p.1).sum();
    assert!((w - 1.0).abs() < 1e-15, "weights sum to {w}");
    // a rigid rotation moves every point by the same angle, on both operators
    let bench = paper_bench(Some("table3_l1"));
    let modal = CoupledBench::modal(&bench, 7, ModalDamping::ElasticOnly).unwrap();
    for m in [&model, &modal] {
        let r = m.structure.rigid_rotation();
        for x in [0.0, 0.37, 1.0, 1.7415, 2.43] {
            let a = m.structure.shape_at(x).dot(&r);
            assert!((a - 1.0).abs() < 1e-12, "{}: θ({x}) = {a}", m.label);
        }
    }
    // and a torque law sees the interpolated local speed
    let y = test_state(&model, 2e-4);
    let n = model.n_coordinates();
    let local = shape.dot(&y[n..2 * n]);
    let (lo, hi) = (y[n + shape.0[0].0], y[n + shape.0[1].0]);
    assert!(local >= lo.min(hi) && local <= lo.max(hi));
}

#[test]
fn above_about_1_83_ohm_the_bench_never_starts() {
    // ERRATA 7 / issue 4: the stall torque n_R k_t 4 V / R must beat the breakaway levels
    for (r, starts) in [
        (0.5, true),
        (1.0, true),
        (1.8, true),
        (1.9, false),
        (2.0, false),
    ] {
        let bench = bench_with_r(r);
        let chain = LumpedChain::uniform(&bench, 3).unwrap();
        let model = CoupledBench::lumped(&bench, &chain, vec![0.0; 2]).unwrap();
        assert_eq!(
            model.free_running_steady_state(4.0).is_some(),
            starts,
            "R = {r}"
        );
    }
    // and the simulation agrees: at 2 ohm the drive never leaves the friction band
    let bench = bench_with_r(2.0);
    let chain = LumpedChain::uniform(&bench, 3).unwrap();
    let model = CoupledBench::lumped(&bench, &chain, vec![0.002; 2]).unwrap();
    let traj = simulate(
        &model,
        &Experiment::clamp_test(4.0, 3.0, 1e-3, lock_at(1.2)),
        IntegratorSettings::default(),
    );
    let fastest = traj
        .states
        .iter()
        .map(|y| model.speeds(y).0.abs())
        .fold(0.0, f64::max);
    assert!(
        fastest < model.drive_friction.speed_scale_rad_s,
        "drive reached {fastest} rad/s"
    );
    // the smooth Ψ2 lets the drive creep inside the band: i = (v − n_R k_e ω_d)/R, close to v/R
    let end = traj.states.last().unwrap();
    let i_end = end[model.current_index()];
    let creep = model.gear_ratio * model.back_emf_constant_v_s_per_rad * model.speeds(end).0 / 2.0;
    assert!(
        (i_end - (2.0 - creep)).abs() < 1e-6,
        "stalled current {i_end} vs v/R − creep"
    );
    assert!(
        (i_end - 2.0).abs() < 1e-3,
        "stalled current {i_end} vs v/R = 2 A"
    );
}

#[test]
fn free_running_from_rest_reaches_the_analytic_steady_state() {
    // dampers 0.05 N m s/rad so that the relative modes have died out (to 1e-6) by 20 s
    let model = bench_on_chain(3, 0.05);
    let (w, i) = model.free_running_steady_state(4.0).unwrap();
    let traj = simulate(
        &model,
        &Experiment::clamp_test(4.0, 20.0, 0.01, None),
        IntegratorSettings::default(),
    );
    let last = traj.states.last().unwrap();
    let n = model.n_coordinates();
    eprintln!(
        "steady state w = {w} rad/s, i = {i} A; end {:?}; counters {:?}",
        &last[n..],
        traj.counters
    );
    for k in 0..n {
        assert!(
            ((last[n + k] - w) / w).abs() < 1e-6,
            "node {k}: {} vs {w}",
            last[n + k]
        );
    }
    assert!(
        ((last[2 * n] - i) / i).abs() < 1e-6,
        "current {} vs {i}",
        last[2 * n]
    );
}

#[test]
fn modal_free_running_reaches_the_analytic_steady_state() {
    // ten times the paper's D so that the pendulum modes have died out (to 1e-6) by 40 s
    let mut bench = paper_bench(Some("table3_l1"));
    bench.distributed_damping_n_s *= 10.0;
    for damping in [ModalDamping::ElasticOnly, ModalDamping::Absolute] {
        let model = CoupledBench::modal(&bench, 6, damping).unwrap();
        let (w, i) = model.free_running_steady_state(4.0).unwrap();
        let traj = simulate(
            &model,
            &Experiment::clamp_test(4.0, 40.0, 0.05, None),
            IntegratorSettings::default(),
        );
        let last = traj.states.last().unwrap();
        let (wd, w2, w1) = model.speeds(last);
        eprintln!("{damping:?}: steady {w} rad/s, {i} A; end {wd} {w2} {w1}");
        for s in [wd, w2, w1] {
            assert!(((s - w) / w).abs() < 1e-6, "{damping:?}: {s} vs {w}");
        }
        let ie = last[model.current_index()];
        assert!(((ie - i) / i).abs() < 1e-6, "{damping:?}: {ie} vs {i}");
    }
}

#[test]
fn exact_lock_holds_j1_at_rest_and_the_current_tends_to_v_over_r() {
    let model = bench_on_chain(3, 0.002);
    let traj = simulate(
        &model,
        &Experiment::clamp_test(4.0, 30.0, 0.01, lock_at(1.2)),
        IntegratorSettings::default(),
    );
    let mut before = 0.0f64;
    for (t, y) in traj.times_s.iter().zip(&traj.states) {
        let (_, _, w1) = model.speeds(y);
        if *t > 1.2 + 1e-9 {
            assert!(w1.abs() < 1e-12, "J1 moves at t = {t}: {w1}");
        } else {
            before = before.max(w1.abs());
        }
    }
    assert!(before > 1.0, "J1 was running before the clamp");
    // the drive winds the shaft up until it sticks; the smooth Ψ2 lets it creep inside the
    // friction band (|ω| < 3.5e-4 rad/s), so the current sits just below v/R
    let end = traj.states.last().unwrap();
    let (wd, _, _) = model.speeds(end);
    let i_end = end[model.current_index()];
    assert!(wd.abs() < 3.5e-4, "drive still running: {wd}");
    let r = model.armature_resistance_ohm;
    let creep = model.gear_ratio * model.back_emf_constant_v_s_per_rad * wd / r;
    assert!((i_end - (4.0 / r - creep)).abs() < 1e-6, "{i_end}");
    // the clamp torque carries the wound-up shaft once everything sticks
    let tc = *traj.clamp_torque_n_m.last().unwrap();
    assert!(tc.abs() > 0.1, "clamp torque {tc}");
}

#[test]
fn modal_exact_lock_holds_j1_at_rest() {
    let bench = paper_bench(Some("table3_l1"));
    let model = CoupledBench::modal(&bench, 8, ModalDamping::ElasticOnly).unwrap();
    let traj = simulate(
        &model,
        &Experiment::clamp_test(4.0, 3.0, 1e-3, lock_at(1.2)),
        IntegratorSettings::default(),
    );
    assert_eq!(traj.times_s.len(), 3001);
    for (t, y) in traj.times_s.iter().zip(&traj.states) {
        if *t > 1.2 + 1e-9 {
            let (_, _, w1) = model.speeds(y);
            assert!(w1.abs() < 1e-9, "J1 moves at t = {t}: {w1}");
        }
    }
    assert!(traj.clamp_impact_loss_j > 0.0);
}

#[test]
fn penalty_brake_converges_to_the_exact_lock_as_its_gain_grows() {
    let bench = paper_bench(Some("table3_l1"));
    for model in [
        bench_on_chain(3, 0.002),
        CoupledBench::modal(&bench, 5, ModalDamping::ElasticOnly).unwrap(),
    ] {
        let run = |mode| {
            simulate(
                &model,
                &Experiment::clamp_test(4.0, 3.0, 1e-3, Some(Clamp::from(1.2, mode))),
                IntegratorSettings::default(),
            )
        };
        let exact = run(ClampMode::ExactLock);
        let mut gaps = Vec::new();
        for gain in [10.0, 100.0, 1000.0] {
            let brake = run(ClampMode::PenaltyBrake {
                gain_n_m_s_per_rad: gain,
            });
            assert_eq!(brake.times_s.len(), exact.times_s.len());
            // largest difference of the drive speed over the record
            let gap = exact
                .states
                .iter()
                .zip(&brake.states)
                .map(|(a, b)| (model.speeds(a).0 - model.speeds(b).0).abs())
                .fold(0.0, f64::max);
            gaps.push((gain, gap));
        }
        eprintln!(
            "{}: penalty brake vs exact lock (gain, max drive-speed gap): {gaps:?}",
            model.label
        );
        for w in gaps.windows(2) {
            assert!(
                w[1].1 < w[0].1 / 5.0,
                "gap not shrinking like 1/gain: {gaps:?}"
            );
        }
        assert!(gaps[2].1 < 1e-2, "{gaps:?}");
    }
}

/// Electrical and mechanical energy balances of one run (ERRATA 8: separately, since k_t ≠ k_e).
fn balances(model: &CoupledBench, experiment: &Experiment) -> (f64, f64, f64, f64) {
    let traj = simulate(model, experiment, IntegratorSettings::default());
    let (y0, y1) = (&traj.states[0], traj.states.last().unwrap());
    let (e0, e1) = (model.energy(y0), model.energy(y1));
    let electrical = e1.electrical_input_j
        - e1.resistive_loss_j
        - (e1.magnetic_j - e0.magnetic_j)
        - e1.back_emf_work_j;
    let mechanical = e1.motor_mechanical_work_j + e1.site_torque_work_j
        - e1.viscous_loss_j
        - e1.friction_loss_j
        - e1.brake_loss_j
        - traj.clamp_impact_loss_j
        - (e1.kinetic_j - e0.kinetic_j)
        - (e1.elastic_j - e0.elastic_j);
    eprintln!(
        "{}: E_in {:.6} J, motor work {:.6} J, friction {:.6} J, impact {:.3e} J; residuals {electrical:.2e} / {mechanical:.2e}",
        model.label, e1.electrical_input_j, e1.motor_mechanical_work_j, e1.friction_loss_j, traj.clamp_impact_loss_j
    );
    // friction never injects energy: its running integral never decreases
    let k = 2 * model.n_coordinates() + 1 + 5;
    for w in traj.states.windows(2) {
        assert!(w[1][k] >= w[0][k] - 1e-12, "friction work decreased");
    }
    (
        electrical,
        e1.electrical_input_j,
        mechanical,
        e1.motor_mechanical_work_j,
    )
}

#[test]
fn energy_balances_close_per_side_on_both_operators() {
    let bench = paper_bench(Some("table3_l1"));
    let chain = LumpedChain::uniform(&bench, 9).unwrap();
    let mut models = vec![
        CoupledBench::lumped(&bench, &chain, vec![0.004; 8]).unwrap(),
        CoupledBench::modal(&bench, 6, ModalDamping::Absolute).unwrap(),
    ];
    models[0].add_site_torque(
        "contact",
        Arc::new(FrictionAt {
            position_m: 1.1,
            law: bench.bearing_friction(0.05),
        }),
    );
    for model in &mut models {
        model.energy_accounting = true;
        for clamp in [
            lock_at(1.2),
            Some(Clamp::from(
                1.2,
                ClampMode::PenaltyBrake {
                    gain_n_m_s_per_rad: 200.0,
                },
            )),
        ] {
            let (el, e_in, mech, w_motor) =
                balances(model, &Experiment::clamp_test(4.0, 3.0, 1e-3, clamp));
            assert!(
                el.abs() < 1e-6 * e_in,
                "{}: electrical residual {el} of {e_in}",
                model.label
            );
            assert!(
                mech.abs() < 1e-6 * w_motor,
                "{}: mechanical residual {mech} of {w_motor}",
                model.label
            );
        }
    }
}

#[test]
fn with_k_t_equal_k_e_the_two_balances_close_into_one() {
    let mut bench = paper_bench(Some("table3_l1"));
    bench.torque_constant_n_m_per_a = bench.back_emf_constant_v_s_per_rad;
    // with the smaller k_t the 4 V stall torque is 1.88 N m: use 9 V to break 2.2 N m
    let chain = LumpedChain::uniform(&bench, 4).unwrap();
    let mut model = CoupledBench::lumped(&bench, &chain, vec![0.004; 3]).unwrap();
    model.energy_accounting = true;
    let traj = simulate(
        &model,
        &Experiment::clamp_test(9.0, 3.0, 1e-3, lock_at(1.2)),
        IntegratorSettings::default(),
    );
    let (e0, e1) = (
        model.energy(&traj.states[0]),
        model.energy(traj.states.last().unwrap()),
    );
    assert!(e1.kinetic_j - e0.kinetic_j > 0.0 || traj.clamp_impact_loss_j > 0.0);
    let total = e1.electrical_input_j
        - e1.resistive_loss_j
        - e1.viscous_loss_j
        - e1.friction_loss_j
        - traj.clamp_impact_loss_j
        - (e1.magnetic_j - e0.magnetic_j)
        - (e1.kinetic_j - e0.kinetic_j)
        - (e1.elastic_j - e0.elastic_j);
    assert!(
        total.abs() < 1e-6 * e1.electrical_input_j,
        "single balance residual {total} of {}",
        e1.electrical_input_j
    );
    assert!((e1.back_emf_work_j - e1.motor_mechanical_work_j).abs() < 1e-9 * e1.back_emf_work_j);
}

#[test]
fn friction_power_is_never_negative() {
    let bench = paper_bench(None);
    let law = bench.bearing_friction(2.1678);
    for k in -4000..=4000 {
        let w = k as f64 * 1e-6 * (1.0 + (k as f64).abs());
        assert!(law.torque(w) * w >= 0.0, "T(ω) ω < 0 at ω = {w}");
    }
}

#[test]
fn dimensionless_form_gives_the_same_trajectory_as_the_si_model() {
    use drillprobe::coupled::dimensionless::DimensionlessLumpedBench;
    use drillprobe::numerics::ode::integrate_ode;
    let bench = paper_bench(Some("table3_l1"));
    let chain = LumpedChain::uniform(&bench, 4).unwrap();
    let dampers = vec![0.003; 3];
    let si = CoupledBench::lumped(&bench, &chain, dampers.clone()).unwrap();
    let star = DimensionlessLumpedBench::new(&bench, &chain, &dampers).unwrap();
    let t = star.time_scale_s;
    let traj = simulate(
        &si,
        &Experiment::clamp_test(4.0, 1.0, 1e-2, None),
        IntegratorSettings::default(),
    );
    let v_star = 4.0 / star.voltage_scale;
    let t_eval: Vec<f64> = traj.times_s[1..].iter().map(|s| s / t).collect();
    let (s1, s2) = (star.clone(), star.clone());
    let z0 = vec![0.0; 2 * 4 + 1];
    let solution = integrate_ode(
        0.0,
        &z0,
        &t_eval,
        move |_t, z, dz| s1.rhs(z, v_star, dz),
        move |_t, z, v, out| s2.jacobian_times(z, v, out),
        IntegratorSettings {
            rtol: 1e-10,
            atol: 1e-12,
            ..Default::default()
        },
    );
    assert!(solution.failure.is_none(), "{:?}", solution.failure);
    let mut worst = 0.0f64;
    for (z, y) in solution.states.iter().zip(&traj.states[1..]) {
        let back = star.to_si(z);
        for k in 4..9 {
            let scale = if k == 8 { 4.0 } else { 5.0 };
            worst = worst.max((back[k] - y[k]).abs() / scale);
        }
    }
    eprintln!("dimensionless vs SI: worst relative difference {worst:e}");
    assert!(worst < 1e-5, "{worst}");
    // and the printed α* (ERRATA 6) is not the one that matches
    let printed = -bench.gear_ratio * bench.torque_constant_n_m_per_a * t
        / (chain.shaft.reference_inertia_kg_m2() * chain.gamma[0]);
    assert!((printed / star.alpha_1 - 1.0).abs() > 0.5);
}

#[test]
fn voltage_programs_steps_ramps_and_tables() {
    use drillprobe::coupled::voltage::VoltageProgram;
    let steps = VoltageProgram::steps(0.0, &[(0.5, 4.0), (2.0, 2.0)]).unwrap();
    assert_eq!(steps.at(0.2), 0.0);
    assert_eq!(steps.at(0.5), 4.0);
    assert_eq!(steps.left_limit(0.5), 0.0);
    assert_eq!(steps.at(1.0), 4.0);
    assert_eq!(steps.at(5.0), 2.0);
    assert_eq!(steps.discontinuities(), vec![0.5, 2.0]);
    let ramp = VoltageProgram::piecewise_linear(vec![0.0, 1.0, 2.0], vec![0.0, 4.0, 4.0]).unwrap();
    assert!((ramp.at(0.25) - 1.0).abs() < 1e-15);
    assert!(ramp.discontinuities().is_empty());
    assert!(VoltageProgram::piecewise_linear(vec![0.0, 1.0, 0.5], vec![0.0; 3]).is_err());
    assert!(VoltageProgram::piecewise_linear(vec![0.0, f64::NAN], vec![0.0; 2]).is_err());
    let dir = crate::common::tempdir().unwrap();
    let file = dir.path().join("v.csv");
    std::fs::write(&file, "time_s,voltage_v\n0,0\n0.1,4\n3,4\n").unwrap();
    // a table read with polars (CSV here), rejected with the file, the data row and the column
    use drillprobe::measurement::read_voltage_table;
    let (t, v) = read_voltage_table(&file).unwrap();
    let table = VoltageProgram::piecewise_linear(t, v).unwrap();
    assert!((table.at(0.05) - 2.0).abs() < 1e-12);
    std::fs::write(&file, "t,volts\n0,0\n").unwrap();
    let err = read_voltage_table(&file).unwrap_err().to_string();
    assert!(err.contains("time_s") && err.contains("v.csv"), "{err}");
    std::fs::write(&file, "time_s,voltage_v\n0,0\n0.1,abc\n").unwrap();
    let err = read_voltage_table(&file).unwrap_err().to_string();
    assert!(err.contains("row 2") && err.contains("voltage_v"), "{err}");
    // a step program: the integrator restarts at the steps, the trajectory is continuous
    let model = bench_on_chain(3, 0.01);
    let experiment = Experiment {
        voltage: steps,
        t_end_s: 3.0,
        sample_s: 1e-3,
        clamp: None,
        initial: Default::default(),
        output_times_s: None,
    };
    let traj = simulate(&model, &experiment, IntegratorSettings::default());
    assert_eq!(traj.counters.phases, 3);
    assert_eq!(traj.times_s.len(), 3001);
    assert_eq!(traj.voltages_v[400], 0.0);
    assert_eq!(traj.voltages_v[600], 4.0);
    let (w_before, _, _) = model.speeds(&traj.states[499]);
    assert!(w_before.abs() < 1e-9, "the bench moved at 0 V: {w_before}");
}

#[test]
fn the_clamp_can_be_released() {
    let model = bench_on_chain(3, 0.002);
    let experiment = Experiment::clamp_test(
        4.0,
        3.0,
        1e-3,
        Some(Clamp {
            start_s: 1.2,
            end_s: Some(2.0),
            mode: ClampMode::ExactLock,
        }),
    );
    let traj = simulate(&model, &experiment, IntegratorSettings::default());
    assert_eq!(traj.counters.phases, 3);
    let w1 = |k: usize| model.speeds(&traj.states[k]).2;
    assert!(w1(1500).abs() < 1e-12);
    assert!(
        w1(2900).abs() > 0.1,
        "J1 did not restart after the release: {}",
        w1(2900)
    );
    assert_eq!(traj.clamp_torque_n_m[2900], 0.0);
}

#[test]
fn a_failed_integration_is_a_status_with_the_samples_kept() {
    let model = bench_on_chain(3, 0.002);
    let traj = simulate(
        &model,
        &Experiment::clamp_test(4.0, 3.0, 1e-3, lock_at(1.2)),
        IntegratorSettings {
            max_steps: 200,
            ..Default::default()
        },
    );
    match &traj.status {
        drillprobe::numerics::ode::IntegrationStatus::Failed { time_s, reason } => {
            assert!(*time_s < 3.0 && !reason.is_empty());
        }
        other => panic!("expected a failure, got {other:?}"),
    }
    assert!(!traj.times_s.is_empty() && traj.times_s.len() < 3001);
}

#[test]
fn lumped_and_modal_models_converge_on_the_clamp_test() {
    // the same physics on both operators: Eq. 23's distributed damping D (absolute), on the
    // chains in lumped form (dampers to ground). The reference is the modal model with 24 modes.
    use drillprobe::forward::build::{lumped_bench, ChainLayout, LumpedDamping};
    use drillprobe::lumped::fit::FrequencyFitSettings;
    let bench = paper_bench(Some("table3_l1"));
    let experiment = Experiment::clamp_test(4.0, 3.0, 1e-3, lock_at(1.2));
    let fit = FrequencyFitSettings::default();
    let run = |model: &CoupledBench| -> Vec<(f64, f64)> {
        let traj = simulate(model, &experiment, IntegratorSettings::default());
        assert_eq!(traj.times_s.len(), 3001, "{}", model.label);
        traj.states
            .iter()
            .map(|y| {
                let (wd, _, w1) = model.speeds(y);
                (wd, w1)
            })
            .collect()
    };
    let reference = run(&CoupledBench::modal(&bench, 24, ModalDamping::Absolute).unwrap());
    let gap = |w: &[(f64, f64)]| {
        w.iter()
            .zip(&reference)
            .map(|(a, b)| (a.0 - b.0).abs().max((a.1 - b.1).abs()))
            .fold(0.0, f64::max)
    };
    let lumped = |n, layout| {
        lumped_bench(&bench, n, layout, LumpedDamping::Distributed, &fit)
            .unwrap()
            .model
    };
    let modal = |m| CoupledBench::modal(&bench, m, ModalDamping::Absolute).unwrap();
    let rows: Vec<(&str, f64)> = vec![
        (
            "lumped N=3 fitted",
            gap(&run(&lumped(3, ChainLayout::Fitted))),
        ),
        (
            "lumped N=9 fitted",
            gap(&run(&lumped(9, ChainLayout::Fitted))),
        ),
        (
            "lumped N=10 uniform",
            gap(&run(&lumped(10, ChainLayout::Uniform))),
        ),
        (
            "lumped N=40 uniform",
            gap(&run(&lumped(40, ChainLayout::Uniform))),
        ),
        ("modal 3", gap(&run(&modal(3)))),
        ("modal 6", gap(&run(&modal(6)))),
        ("modal 12", gap(&run(&modal(12)))),
    ];
    eprintln!("max |Δω| of drive and J1 against modal 24 [rad/s]: {rows:?}");
    // every family converges towards the reference; measured (rad/s, speeds ~4 rad/s):
    // N=3 fitted 0.071, N=9 fitted 0.0041, N=10 uniform 0.0029, N=40 uniform 1.6e-4,
    // modal 3 / 6 / 12: 1.3e-3 / 2.5e-5 / 2.4e-6
    let g = |k: usize| rows[k].1;
    assert!(g(1) < g(0) / 5.0, "fitted N=9 vs N=3: {rows:?}");
    assert!(
        g(3) < g(2) / 8.0,
        "uniform N=40 vs N=10 (second order): {rows:?}"
    );
    assert!(g(3) < 5e-4, "{rows:?}");
    assert!(g(5) < g(4) / 10.0 && g(6) < g(5) / 5.0, "modal: {rows:?}");
    assert!(g(6) < 1e-5, "{rows:?}");
}

#[test]
fn starting_free_running_stays_at_the_steady_state() {
    use drillprobe::coupled::experiment::InitialState;
    let bench = paper_bench(Some("table3_l1"));
    for model in [
        bench_on_chain(5, 0.002),
        CoupledBench::modal(&bench, 6, ModalDamping::Absolute).unwrap(),
    ] {
        let y0 = model.free_running_state(4.0).unwrap();
        let (w, _) = model.free_running_steady_state(4.0).unwrap();
        let mut experiment = Experiment::clamp_test(4.0, 1.0, 1e-2, None);
        experiment.initial = InitialState::Given(y0);
        let traj = simulate(&model, &experiment, IntegratorSettings::default());
        for y in &traj.states {
            let (wd, _, w1) = model.speeds(y);
            assert!(
                ((wd - w) / w).abs() < 1e-6 && ((w1 - w) / w).abs() < 1e-6,
                "{}: {wd} {w1} vs {w}",
                model.label
            );
        }
    }
}

/// The banded LU (the default) and nalgebra's dense LU factor the same Newton matrices, so the
/// clamp test and its sensitivities agree to the integrator's tolerance on the contact chain
/// (banded, bandwidths ≈ 2) and on the modal operator (dense coupling: the band is the whole
/// matrix), and the BDF takes about the same steps. The sensitivities are the derivatives of
/// the steps taken (no error control of their own), and rounding changes the steps: they agree
/// to 1e-4 of their largest value (measured: 1.2e-5 on the modal operator's ∂ω/∂R).
#[test]
fn the_banded_and_the_dense_lu_give_the_same_clamp_test() {
    use drillprobe::coupled::experiment::simulate_with_sensitivities;
    use drillprobe::coupled::parameters::BenchParameter as P;
    use drillprobe::coupled::ContactFriction;
    let bench = paper_bench(Some("table3_l1"));
    let mut chain = CoupledBench::contact_chain(&bench, 20).unwrap();
    chain.add_contact(
        "contact",
        ContactFriction::always_active(1.0, bench.bearing_friction(0.05)),
    );
    let modal = CoupledBench::modal(&bench, 8, ModalDamping::Absolute).unwrap();
    let experiment = Experiment::clamp_test(4.0, 3.0, 1e-3, lock_at(1.2));
    let settings = |banded_lu| IntegratorSettings {
        rtol: 1e-9,
        atol: 1e-12,
        banded_lu,
        ..Default::default()
    };
    for (model, params) in [
        (
            &chain,
            vec![P::ContactPositionM(0), P::ArmatureResistanceOhm],
        ),
        (&modal, vec![P::DriveFrictionNm, P::ArmatureResistanceOhm]),
    ] {
        let banded = simulate_with_sensitivities(model, &experiment, &params, settings(true));
        let dense = simulate_with_sensitivities(model, &experiment, &params, settings(false));
        let (b, d) = (&banded.trajectory, &dense.trajectory);
        assert!(
            matches!(b.status, IntegrationStatus::Completed)
                && matches!(d.status, IntegrationStatus::Completed),
            "{}",
            model.label
        );
        assert_eq!(b.states.len(), d.states.len());
        let steps = (b.counters.steps as f64, d.counters.steps as f64);
        assert!(
            (steps.0 / steps.1 - 1.0).abs() < 0.1,
            "{}: steps {steps:?}",
            model.label
        );
        let drive = |y: &[f64]| model.speeds(y).0;
        let speed_scale = b.states.iter().map(|y| drive(y).abs()).fold(0.0, f64::max);
        let current = model.current_index();
        for (yb, yd) in b.states.iter().zip(&d.states) {
            assert!(
                (drive(yb) - drive(yd)).abs() < 1e-6 * speed_scale,
                "{}",
                model.label
            );
            assert!((yb[current] - yd[current]).abs() < 1e-6, "{}", model.label);
        }
        for k in 0..params.len() {
            let column = |s: &drillprobe::coupled::experiment::SensitivityTrajectory, i: usize| {
                model
                    .drive
                    .dot(&s.sensitivities[i][k][model.n_coordinates()..2 * model.n_coordinates()])
            };
            let scale = (0..b.states.len())
                .map(|i| column(&banded, i).abs())
                .fold(0.0, f64::max);
            assert!(scale > 0.0, "{}: parameter {k} has no effect", model.label);
            for i in 0..b.states.len() {
                let (u, v) = (column(&banded, i), column(&dense, i));
                assert!(
                    (u - v).abs() < 1e-4 * scale,
                    "{}: ∂ω_drive/∂p{k} at sample {i}: {u} vs {v}",
                    model.label
                );
            }
        }
    }
}
