//! The modal forward operator (Eq. 23–25) in SI units.

use drillprobe::continuous::modal::{FrictionAt, ModalOperator, TimeTorque};
use drillprobe::continuous::{ContinuousModel, EndCondition, UniformShaft};
use drillprobe::friction::{FrictionTorque, Psi2};

use crate::common::{assert_jacobian_matches_fd, paper_bench};

#[test]
fn static_tip_torque_converges_to_the_elastic_twist() {
    // fixed–free shaft, constant torque T at the tip: θ(L) = T L/(GJ); the modal sum converges
    // as 1/n (tip values of Φ_j² /ω_j² decay like 1/j²)
    let shaft = UniformShaft {
        length_m: 2.0,
        polar_moment_m4: 7.95e-12,
        density_kg_m3: 7850.0,
        shear_modulus_pa: 78.9e9,
    };
    let model =
        ContinuousModel::new(shaft, vec![], EndCondition::Fixed, EndCondition::Free).unwrap();
    let torque = 0.01;
    let exact = torque * shaft.length_m / (shaft.shear_modulus_pa * shaft.polar_moment_m4);
    let mut errors = Vec::new();
    for lambda_max in [20.0, 80.0, 320.0] {
        let s = model.natural_frequencies(lambda_max, 1e-14).unwrap();
        let modes = model.modes(&s.lambdas);
        let load = TimeTorque {
            position_m: shaft.length_m,
            law: move |_t| torque,
        };
        let op = ModalOperator::new(&modes, 0.0, vec![Box::new(load)]);
        let xi = op.static_response().unwrap();
        let mut y = xi.clone();
        y.extend(vec![0.0; xi.len()]);
        let (tip, _) = op.angle_and_speed_at(&y, shaft.length_m);
        errors.push(((tip - exact) / exact).abs());
    }
    assert!(errors[2] < 2e-3, "{errors:?}");
    assert!(
        errors[1] / errors[2] > 3.0 && errors[0] / errors[1] > 3.0,
        "not converging like 1/n: {errors:?}"
    );
}

#[test]
fn modal_jacobian_matches_finite_differences() {
    let bench = paper_bench(None);
    let model = ContinuousModel::from_bench(&bench).unwrap();
    let s = model.natural_frequencies(12.0, 1e-14).unwrap();
    let modes = model.modes(&s.lambdas);
    let psi = Psi2::new(5.0, 0.9).unwrap();
    let law = FrictionTorque::new(0.0256, 1e-3, psi).unwrap();
    let op = ModalOperator::new(
        &modes,
        bench.distributed_damping_n_s,
        vec![
            Box::new(FrictionAt {
                position_m: bench.shaft_length_m,
                law,
            }),
            Box::new(TimeTorque {
                position_m: 0.5,
                law: |t: f64| t.sin(),
            }),
        ],
    );
    let n = op.n_states();
    // positions small (the ω² ξ terms are huge), speeds near the friction band 1e-3 rad/s
    let y: Vec<f64> = (0..n)
        .map(|i| {
            if i < n / 2 {
                1e-9 * ((i * 7 % 5) as f64 - 2.0)
            } else {
                1e-4 * ((i * 7 % 5) as f64 - 2.0)
            }
        })
        .collect();
    let jac = op.jacobian(0.3, &y);
    assert_jacobian_matches_fd(|y, dy| op.rhs(0.3, y, dy), &jac, &y, 1e-7);
}

#[test]
fn modal_damping_matrix_is_symmetric_positive_semidefinite() {
    let bench = paper_bench(None);
    let model = ContinuousModel::from_bench(&bench).unwrap();
    let s = model.natural_frequencies(25.0, 1e-14).unwrap();
    let modes = model.modes(&s.lambdas);
    let d = modes.damping_dimensionless(bench.distributed_damping_n_s);
    for i in 0..d.nrows() {
        for j in 0..d.ncols() {
            assert!((d[(i, j)] - d[(j, i)]).abs() <= 1e-12 * (d[(i, i)].abs() + d[(j, j)].abs()));
        }
    }
    let ev = d.self_adjoint_eigenvalues(faer::Side::Lower).unwrap();
    let max = ev.iter().cloned().fold(0.0, f64::max);
    assert!(ev.iter().all(|&e| e >= -1e-12 * max), "{ev:?}");
}
