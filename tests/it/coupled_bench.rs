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
