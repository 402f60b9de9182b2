//! Damping fit (Eq. 29–30, Table 5): exact responses, exact gradient, the convex variant, and
//! the physical checks of ERRATA 12.

use drillprobe::continuous::ContinuousModel;
use drillprobe::coupled::lumped_max_real_part;
use drillprobe::lumped::damping::{
    continuous_system, convex_modal_damping_fit, damping_min_eigenvalue, expm, lumped_system,
    DampingFit, ImpulseExperiment,
};
use drillprobe::lumped::fit::{FrequencyFit, FrequencyObjective};
use faer::Mat;

use crate::common::paper_bench;

fn setup(n: usize, record_s: f64) -> (DampingFit, ContinuousModel) {
    let bench = paper_bench(Some("table3_l1"));
    let continuous = ContinuousModel::from_bench(&bench).unwrap();
    let targets = continuous.first_frequencies(n, 1e-15).unwrap().lambdas;
    let ffit = FrequencyFit::paper(&bench, n, &targets, FrequencyObjective::Paper).unwrap();
    let chain = ffit.solve_multistart(200, 2, 1).remove(0).chain;
    let exp = ImpulseExperiment::paper(
        bench.time_scale_s(),
        bench.rotor2_position_m,
        1e-3,
        record_s,
        1e-3,
    );
    let modes = continuous.modes(&continuous.natural_frequencies(40.0, 1e-15).unwrap().lambdas);
    let motor = bench.reflected_motor_damping_n_m_s_per_rad();
    let target = continuous_system(
        &modes,
        bench.distributed_damping_n_s,
        motor,
        &exp,
        &[0.0, bench.rotor2_position_m, bench.shaft_length_m],
    )
    .impulse_response(&exp);
    (
        DampingFit {
            chain,
            motor_damping_n_m_s: motor,
            n1: ffit.n1,
            experiment: exp,
            target,
        },
        continuous,
    )
}

#[test]
fn matrix_exponential_matches_a_rotation_and_a_decay() {
    let w = 3.0;
    let a = Mat::from_fn(2, 2, |i, j| match (i, j) {
        (0, 1) => w,
        (1, 0) => -w,
        _ => 0.0,
    });
    let e = expm(&a);
    assert!((e[(0, 0)] - w.cos()).abs() < 1e-13 && (e[(0, 1)] - w.sin()).abs() < 1e-13);
    let stiff = Mat::from_fn(1, 1, |_, _| -1e6);
    assert!(expm(&stiff)[(0, 0)].abs() < 1e-300 + 1e-15);
}

#[test]
fn undamped_impulse_conserves_angular_momentum() {
    // no dampers, no motor damping: after the pulse Σ I_i θ̇_i = F ε exactly
    let (fit, _) = setup(4, 0.2);
    let n = fit.chain.n_dof();
    let sys = lumped_system(
        &fit.chain,
        &vec![0.0; n - 1],
        0.0,
        fit.n1,
        &(0..n).collect::<Vec<_>>(),
    );
    let y = sys.impulse_response(&fit.experiment);
    let m = fit.chain.inertias_si();
    let total_inertia: f64 = m.iter().sum();
    let k = y[0].len() - 1;
    let dt = fit.experiment.sample_step_s;
    let t_end = fit.experiment.times_s()[k];
    // mean angle grows like (F ε / ΣI)(t − ε/2) (rigid drift of the pulse's centre)
    let mean: f64 = (0..n).map(|i| m[i] * y[i][k]).sum::<f64>() / total_inertia;
    let expected = fit.experiment.angular_impulse_n_m_s() / total_inertia
        * (t_end - 0.5 * fit.experiment.duration_s);
    assert!(
        ((mean - expected) / expected).abs() < 1e-8,
        "{mean} vs {expected} (dt {dt})"
    );
}

#[test]
fn phi_gradient_matches_central_differences() {
    let (fit, _) = setup(4, 0.5);
    let c = [0.004, 0.002, 0.003];
    let (phi, g) = fit.phi_and_gradient(&c);
    assert!((phi - fit.phi(&c)).abs() < 1e-15);
    for k in 0..c.len() {
        // Φ carries ~3e-10 relative rounding from the stiff matrix exponential (measured: the
        // difference quotient wanders by 1e-2 between h = 1e-7 and 1e-8), so a wide step:
        // h = 1e-4 keeps the noise below 1e-5 relative and the truncation below 1e-5 too
        let h = 1e-4;
        let mut up = c;
        up[k] += h;
        let mut dn = c;
        dn[k] -= h;
        let fd = (fit.phi(&up) - fit.phi(&dn)) / (2.0 * h);
        assert!(
            (fd - g[k]).abs() < 1e-4 * fd.abs().max(1e-6),
            "dPhi/dc{k}: {} vs fd {fd}",
            g[k]
        );
    }
}

#[test]
fn convex_damping_fit_is_nonnegative_psd_and_stable_while_the_paper_values_are_not() {
    let bench = paper_bench(Some("table3_l1"));
    for (n, printed) in [
        (3usize, vec![0.0214, -0.0123]),
        (4, vec![0.0361, 0.0039, -0.0073]),
    ] {
        let (fit, continuous) = setup(n, 0.3);
        let targets = continuous.first_frequencies(n, 1e-15).unwrap().lambdas;
        let modes = continuous.modes(&targets);
        let motor = bench.reflected_motor_damping_n_m_s_per_rad();
        let convex =
            convex_modal_damping_fit(&fit.chain, &modes, bench.distributed_damping_n_s, motor)
                .unwrap();
        assert_eq!(convex.status, clarabel::solver::SolverStatus::Solved);
        let c = convex.dampers_n_m_s;
        assert!(c.iter().all(|&v| v >= 0.0), "{c:?}");
        assert!(c.iter().any(|&v| v > 0.0), "{c:?}");
        assert!(damping_min_eigenvalue(&fit.chain, &c, motor) >= -1e-12);
        assert!(lumped_max_real_part(&fit.chain, &c, &bench) <= 1e-6);
        // ERRATA 12: the printed dampers give an indefinite C and an unstable coupled bench
        assert!(
            damping_min_eigenvalue(&fit.chain, &printed, motor) < 0.0,
            "N = {n}"
        );
        assert!(
            lumped_max_real_part(&fit.chain, &printed, &bench) > 1e-6,
            "N = {n}"
        );
    }
}
