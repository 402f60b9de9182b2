//! The modal structure of the continuous shaft (Eq. 23–25) in SI units, as the coupled bench
//! carries it: its static response, its Jacobian with concentrated torques, its damping.

use std::sync::Arc;

use drillprobe::continuous::modal::{FrictionAt, TimeTorque};
use drillprobe::continuous::{ContinuousModel, EndCondition, UniformShaft};
use drillprobe::coupled::{CoupledBench, ModalDamping, RotorConstraint, Structure};
use drillprobe::friction::{FrictionTorque, Psi2};

use crate::common::{assert_jacobian_matches_fd, paper_bench};

#[test]
fn static_tip_torque_converges_to_the_elastic_twist() {
    // fixed–free shaft, constant torque T at the tip: θ(L) = T L/(GJ); the modal sum
    // ξ_j = T Φ_j(L)/ω_j² converges as 1/n (tip values of Φ_j²/ω_j² decay like 1/j²)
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
        let structure = Structure::modal(model.modes(&s.lambdas), 0.0, ModalDamping::Absolute);
        let Structure::Modal { omegas_rad_s, .. } = &structure else {
            panic!("a modal structure");
        };
        let tip = structure.shape_at(shaft.length_m);
        let xi: Vec<f64> = (0..structure.n())
            .map(|j| {
                let w = tip.0.iter().find(|(k, _)| *k == j).map_or(0.0, |(_, w)| *w);
                torque * w / omegas_rad_s[j].powi(2)
            })
            .collect();
        errors.push(((tip.dot(&xi) - exact) / exact).abs());
    }
    assert!(errors[2] < 2e-3, "{errors:?}");
    assert!(
        errors[1] / errors[2] > 3.0 && errors[0] / errors[1] > 3.0,
        "not converging like 1/n: {errors:?}"
    );
}

#[test]
fn modal_jacobian_matches_finite_differences() {
    // the modal bench with friction at the tip and a time-dependent torque inside the shaft
    let bench = paper_bench(None);
    let mut model = CoupledBench::modal(&bench, 8, ModalDamping::Absolute).unwrap();
    // only the loads under test: the bearings' friction is checked with the coupled bench
    for law in [
        &mut model.drive_friction,
        &mut model.rotor2_friction,
        &mut model.rotor1_friction,
    ] {
        law.level_n_m = 0.0;
    }
    let psi = Psi2::new(5.0, 0.9).unwrap();
    let law = FrictionTorque::new(0.0256, 1e-3, psi).unwrap();
    model.add_site_torque(
        "tip friction",
        Arc::new(FrictionAt {
            position_m: bench.shaft_length_m,
            law,
        }),
    );
    model.add_site_torque(
        "disturbance",
        Arc::new(TimeTorque {
            position_m: 0.5,
            law: |t: f64| t.sin(),
        }),
    );
    let n = model.n_coordinates();
    let m = model.n_states();
    // positions small (the ω² ξ terms are huge), speeds near the friction band 1e-3 rad/s
    let y: Vec<f64> = (0..m)
        .map(|i| {
            if i < n {
                1e-9 * ((i * 7 % 5) as f64 - 2.0)
            } else if i < 2 * n {
                1e-4 * ((i * 7 % 5) as f64 - 2.0)
            } else {
                0.3
            }
        })
        .collect();
    let c = RotorConstraint::default();
    let jac = model.jacobian(0.3, &y, 4.0, c);
    assert_jacobian_matches_fd(|y, dy| model.rhs(0.3, y, 4.0, c, dy), &jac, &y, 1e-7);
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
