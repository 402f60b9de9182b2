//! The coupled bench on a lumped chain (groundwork of issue 4): equilibrium, Jacobian, stall.

use drillprobe::bench::BenchSelection;
use drillprobe::coupled::CoupledLumpedBench;
use drillprobe::lumped::LumpedChain;

use crate::common::{assert_jacobian_matches_fd, paper_bench, repo};

fn bench_on_chain(n: usize) -> CoupledLumpedBench {
    let bench = paper_bench(Some("table3_l1"));
    let chain = LumpedChain::uniform(&bench, n).unwrap();
    CoupledLumpedBench::new(&bench, &chain, vec![0.002; n - 1])
}

#[test]
fn free_running_steady_state_is_an_equilibrium_of_the_rhs() {
    let model = bench_on_chain(9);
    let (w, i) = model
        .free_running_steady_state(4.0)
        .expect("4 V breaks the static friction with R = 1 ohm");
    assert!(w > 0.0 && i > 0.0);
    let n = model.n_dof();
    let mut y = model.free_running_angles(w);
    y.extend(vec![w; n]);
    y.push(i);
    let mut dy = vec![0.0; model.n_states()];
    model.rhs(&y, 4.0, &mut dy);
    for (k, d) in dy.iter().enumerate().skip(n) {
        let scale = if k < 2 * n {
            2.1678 / model.inertias_kg_m2[k - n]
        } else {
            4.0 / model.armature_inductance_h
        };
        assert!(d.abs() < 1e-9 * scale, "state {k}: {d}");
    }
}

#[test]
fn coupled_jacobian_matches_finite_differences() {
    let model = bench_on_chain(5);
    let n = model.n_dof();
    let mut y: Vec<f64> = (0..n).map(|k| -1e-3 * k as f64).collect();
    y.extend((0..n).map(|k| 2e-4 * (k as f64 - 1.5)));
    y.push(1.7);
    let jac = model.jacobian(&y);
    assert_jacobian_matches_fd(|y, dy| model.rhs(y, 4.0, dy), &jac, &y, 1e-7);
    // the matrix-free product the integrator uses is the same operator
    let m = model.n_states();
    let v: Vec<f64> = (0..m).map(|k| ((k * 5 % 7) as f64 - 3.0) * 0.1).collect();
    let mut jv = vec![0.0; m];
    model.jacobian_times(&y, &v, &mut jv);
    for r in 0..m {
        let dense: f64 = (0..m).map(|c| jac[r * m + c] * v[c]).sum();
        assert!(
            (dense - jv[r]).abs() <= 1e-12 * (1.0 + dense.abs()),
            "row {r}: {dense} vs {}",
            jv[r]
        );
    }
}

#[test]
fn above_about_1_86_ohm_the_bench_never_starts() {
    // ERRATA 7 / issue 4: stall torque n_R k_t 4 V / R below the drive's static friction T_S0,3
    for (r, starts) in [
        (0.5, true),
        (1.0, true),
        (1.8, true),
        (1.9, false),
        (2.0, false),
    ] {
        let mut sel = BenchSelection::default();
        sel.overrides
            .insert("motor.armature_resistance_ohm".into(), r);
        let bench =
            drillprobe::bench::Bench::load(&repo().join("data/bench/paper_bench.toml"), &sel, None)
                .unwrap();
        let chain = LumpedChain::uniform(&bench, 3).unwrap();
        let model = CoupledLumpedBench::new(&bench, &chain, vec![0.0; 2]);
        assert_eq!(
            model.free_running_steady_state(4.0).is_some(),
            starts,
            "R = {r}"
        );
    }
}

#[test]
fn free_running_from_rest_reaches_the_analytic_steady_state() {
    use drillprobe::simulate::{simulate_constant_voltage, IntegratorSettings};
    // dampers 0.05 N m s/rad so that the relative modes have died out (to 1e-6) by 20 s
    let bench = paper_bench(Some("table3_l1"));
    let chain = LumpedChain::uniform(&bench, 3).unwrap();
    let model = CoupledLumpedBench::new(&bench, &chain, vec![0.05; 2]);
    let (w, i) = model.free_running_steady_state(4.0).unwrap();
    let traj =
        simulate_constant_voltage(&model, 4.0, 20.0, 0.01, None, IntegratorSettings::default())
            .unwrap();
    let last = traj.states.last().unwrap();
    let n = model.n_dof();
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
fn exact_lock_holds_j1_at_rest_and_the_current_tends_to_v_over_r() {
    use drillprobe::simulate::{simulate_constant_voltage, Clamp, ClampMode, IntegratorSettings};
    let model = bench_on_chain(3);
    let lock = Some(Clamp {
        start_s: 1.2,
        mode: ClampMode::ExactLock,
    });
    let traj =
        simulate_constant_voltage(&model, 4.0, 30.0, 0.01, lock, IntegratorSettings::default())
            .unwrap();
    let n = model.n_dof();
    let mut before = 0.0f64;
    for (t, y) in traj.times_s.iter().zip(&traj.states) {
        if *t > 1.2 + 1e-9 {
            assert_eq!(y[2 * n - 1], 0.0, "J1 moves at t = {t}");
        } else {
            before = before.max(y[2 * n - 1].abs());
        }
    }
    assert!(before > 1.0, "J1 was running before the clamp");
    // the drive winds the shaft up until it sticks; the smooth Ψ2 lets it creep inside the
    // friction band (|ω| < 3.5e-4 rad/s), so the current sits just below v/R
    let end = traj.states.last().unwrap();
    let i_end = end[2 * n];
    eprintln!(
        "at 30 s with J1 locked: i = {i_end} A, drive {} rad/s; counters {:?}",
        end[n], traj.counters
    );
    assert!(end[n].abs() < 3.5e-4, "drive still running: {}", end[n]);
    let v_over_r = 4.0 / model.armature_resistance_ohm;
    let creep = model.gear_ratio * model.back_emf_constant_v_s_per_rad * end[n]
        / model.armature_resistance_ohm;
    assert!(
        (i_end - (v_over_r - creep)).abs() < 1e-6,
        "{i_end} vs v/R - creep {}",
        v_over_r - creep
    );
    assert!((i_end - v_over_r).abs() < 1e-3, "{i_end}");
}

#[test]
fn penalty_brake_converges_to_the_exact_lock_as_its_gain_grows() {
    use drillprobe::simulate::{simulate_constant_voltage, Clamp, ClampMode, IntegratorSettings};
    let model = bench_on_chain(3);
    let n = model.n_dof();
    let run = |mode| {
        simulate_constant_voltage(
            &model,
            4.0,
            3.0,
            1e-3,
            Some(Clamp { start_s: 1.2, mode }),
            IntegratorSettings::default(),
        )
        .unwrap()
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
            .map(|(a, b)| (a[n] - b[n]).abs())
            .fold(0.0, f64::max);
        let j1_end = brake.states.last().unwrap()[2 * n - 1].abs();
        gaps.push((gain, gap, j1_end));
    }
    eprintln!(
        "penalty brake vs exact lock (gain, max drive-speed gap, |J1 speed| at 3 s): {gaps:?}"
    );
    for w in gaps.windows(2) {
        assert!(
            w[1].1 < w[0].1 / 5.0,
            "gap not shrinking like 1/gain: {gaps:?}"
        );
    }
    assert!(gaps[2].1 < 1e-2, "{gaps:?}");
}
