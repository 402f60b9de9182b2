//! Forward sensitivities of the coupled bench against finite differences, across the clamp.

use drillprobe::coupled::parameters::BenchParameter;
use drillprobe::coupled::{CoupledBench, ModalDamping, RotorConstraint};
use drillprobe::lumped::LumpedChain;
use drillprobe::simulate::{
    simulate, simulate_with_sensitivities, Clamp, ClampMode, Experiment, IntegratorSettings,
};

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
