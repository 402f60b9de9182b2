//! The continuous model against analytic cases and an independent finite-element chain:
//! values to 1e-10, completeness (no root missed), M-orthonormality, sensitivities.

use drillprobe::continuous::{ContinuousModel, EndCondition, PointInertia, UniformShaft};
use faer::{Mat, Side};
use rand::{Rng, SeedableRng};

use crate::common::bisect;

fn steel_shaft(length_m: f64) -> UniformShaft {
    UniformShaft {
        length_m,
        polar_moment_m4: 7.95e-12,
        density_kg_m3: 7850.0,
        shear_modulus_pa: 78.9e9,
    }
}

fn omegas(model: &ContinuousModel, lambda_max: f64) -> Vec<f64> {
    let s = model.natural_frequencies(lambda_max, 1e-15).unwrap();
    s.lambdas.iter().map(|&l| model.omega_rad_s(l)).collect()
}

#[test]
fn fixed_free_uniform_shaft_has_odd_quarter_wave_frequencies() {
    let shaft = steel_shaft(2.0);
    let model =
        ContinuousModel::new(shaft, vec![], EndCondition::Fixed, EndCondition::Free).unwrap();
    let w = omegas(&model, 60.0);
    let c = shaft.wave_speed_m_s();
    // (2k−1)π/2 < 60 → k ≤ 19
    assert_eq!(w.len(), 19);
    for (k, wk) in w.iter().enumerate() {
        let exact = (2 * k + 1) as f64 * std::f64::consts::PI * c / (2.0 * shaft.length_m);
        assert!(
            ((wk - exact) / exact).abs() < 1e-10,
            "mode {k}: {wk} vs {exact}"
        );
    }
}

#[test]
fn fixed_shaft_with_end_inertia_solves_beta_l_tan_beta_l() {
    // fixed at x = 0, inertia I at the free end x = L: βL·tan βL = ρJL/I
    let shaft = steel_shaft(1.5);
    for inertia in [1e-9, 1e-7, 1e-5, 1e-3] {
        let model = ContinuousModel::new(
            shaft,
            vec![PointInertia {
                label: "tip".into(),
                position_m: shaft.length_m,
                inertia_kg_m2: inertia,
            }],
            EndCondition::Fixed,
            EndCondition::Free,
        )
        .unwrap();
        let mu = shaft.reference_inertia_kg_m2() / inertia;
        let w = omegas(&model, 40.0);
        let c = shaft.wave_speed_m_s();
        for (k, wk) in w.iter().enumerate() {
            let lo = k as f64 * std::f64::consts::PI + 1e-15;
            let hi = k as f64 * std::f64::consts::PI + std::f64::consts::FRAC_PI_2 - 1e-15;
            let z = bisect(|z| z * z.sin() - mu * z.cos(), lo, hi);
            let exact = z * c / shaft.length_m;
            assert!(
                ((wk - exact) / exact).abs() < 1e-10,
                "I = {inertia}, mode {k}: {wk} vs {exact}"
            );
        }
        assert!(!w.is_empty());
    }
}

#[test]
fn free_shaft_with_end_inertia_has_a_rigid_mode_and_tan_roots() {
    // free at both ends, inertia I at x = L: rigid mode, then tan z + ν z = 0, ν = I/(ρJL)
    let shaft = steel_shaft(1.0);
    let inertia = 3e-7;
    let model = ContinuousModel::new(
        shaft,
        vec![PointInertia {
            label: "tip".into(),
            position_m: shaft.length_m,
            inertia_kg_m2: inertia,
        }],
        EndCondition::Free,
        EndCondition::Free,
    )
    .unwrap();
    let nu = inertia / shaft.reference_inertia_kg_m2();
    let w = omegas(&model, 30.0);
    assert_eq!(w[0], 0.0);
    let c = shaft.wave_speed_m_s();
    for (k, wk) in w.iter().enumerate().skip(1) {
        let lo = (k as f64 - 0.5) * std::f64::consts::PI + 1e-12;
        let hi = k as f64 * std::f64::consts::PI - 1e-15;
        let z = bisect(|z| z.sin() + nu * z * z.cos(), lo, hi);
        let exact = z * c / shaft.length_m;
        assert!(
            ((wk - exact) / exact).abs() < 1e-10,
            "mode {k}: {wk} vs {exact}"
        );
    }
}

/// Independent check: a lumped-mass finite-element chain with `elements` elements and the
/// point inertias on its nodes; returns the dimensionless λ (ascending).
fn finite_element_lambdas(model: &ContinuousModel, elements: usize) -> Vec<f64> {
    let h = 1.0 / elements as f64;
    let n = elements + 1;
    let mut mass = vec![h; n];
    mass[0] = h / 2.0;
    mass[n - 1] = h / 2.0;
    for (x, g) in model.node_positions().iter().zip(model.node_gammas()) {
        let i = (x * elements as f64).round() as usize;
        assert!(
            (i as f64 * h - x).abs() < 1e-12,
            "inertia not on an FE node"
        );
        mass[i] += g;
    }
    let first = usize::from(model.left == EndCondition::Fixed);
    let last = if model.right == EndCondition::Fixed {
        n - 1
    } else {
        n
    };
    let m = last - first;
    let stiff = |i: usize, j: usize| -> f64 {
        let (gi, gj) = (i + first, j + first);
        if gi == gj {
            let mut d = 0.0;
            if gi > 0 {
                d += 1.0 / h;
            }
            if gi < n - 1 {
                d += 1.0 / h;
            }
            d
        } else if gi.abs_diff(gj) == 1 {
            -1.0 / h
        } else {
            0.0
        }
    };
    let a = Mat::from_fn(m, m, |i, j| {
        stiff(i, j) / (mass[i + first] * mass[j + first]).sqrt()
    });
    let ev = a.self_adjoint_eigenvalues(Side::Lower).unwrap();
    ev.iter().map(|&v| v.max(0.0).sqrt()).collect()
}

#[test]
fn continuous_model_finds_every_root_below_lambda_max() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(20261213);
    let shaft = steel_shaft(1.0);
    let grid = 40usize;
    for layout in 0..6 {
        let k = rng.random_range(1..=4);
        let mut slots: Vec<usize> = (0..=grid).collect();
        let mut inertias = Vec::new();
        for i in 0..k {
            let idx = rng.random_range(0..slots.len());
            let slot = slots.remove(idx);
            let gamma: f64 = 10f64.powf(rng.random_range(-1.5..0.7));
            inertias.push(PointInertia {
                label: format!("i{i}"),
                position_m: slot as f64 / grid as f64,
                inertia_kg_m2: gamma * shaft.reference_inertia_kg_m2(),
            });
        }
        let ends = [EndCondition::Free, EndCondition::Fixed];
        let (left, right) = (ends[layout % 2], ends[(layout / 2) % 2]);
        let model = ContinuousModel::new(shaft, inertias, left, right).unwrap();
        let spectrum = model.natural_frequencies(25.0, 1e-14).unwrap();
        let exact = &spectrum.lambdas;
        let fe = finite_element_lambdas(&model, 1600);
        // count below a λ well between two roots near the top of the range
        let top = exact.len() - 1;
        let probe = 0.5 * (exact[top] + exact[top - 1]);
        let fe_count = fe.iter().filter(|&&l| l < probe).count();
        assert_eq!(
            fe_count, top,
            "layout {layout}: FE finds {fe_count} roots below {probe}, continuous {top}"
        );
        for (j, (a, b)) in exact.iter().zip(&fe).take(top).enumerate() {
            let err = if *a == 0.0 {
                b.abs()
            } else {
                ((a - b) / a).abs()
            };
            assert!(
                err < 3e-4 + 1e-6 / a.max(1e-3),
                "layout {layout}, root {j}: continuous {a}, FE {b}"
            );
        }
        // and the count function agrees with the list everywhere we look
        for w in exact.windows(2) {
            if w[0] > 0.0 {
                let mid = 0.5 * (w[0] + w[1]);
                let below = exact.iter().filter(|&&l| l < mid).count();
                assert_eq!(model.count_below(mid), below);
            }
        }
    }
}

#[test]
fn nearly_coincident_roots_are_both_found() {
    // two segments whose clamped frequencies nearly coincide: heavy inertias at 0, 0.5+δ, 1
    let shaft = steel_shaft(1.0);
    let big = 1e4 * shaft.reference_inertia_kg_m2();
    let model = ContinuousModel::new(
        shaft,
        vec![
            PointInertia {
                label: "a".into(),
                position_m: 0.0,
                inertia_kg_m2: big,
            },
            PointInertia {
                label: "b".into(),
                position_m: 0.5 + 1e-7,
                inertia_kg_m2: big,
            },
            PointInertia {
                label: "c".into(),
                position_m: 1.0,
                inertia_kg_m2: big,
            },
        ],
        EndCondition::Free,
        EndCondition::Free,
    )
    .unwrap();
    let s = model.natural_frequencies(7.0, 1e-15).unwrap();
    // rigid + 2 low modes + the pair near 2π
    assert_eq!(s.lambdas.len(), 5, "{:?}", s.lambdas);
    let (a, b) = (s.lambdas[3], s.lambdas[4]);
    assert!(
        b > a && (b - a) < 2e-4 && (a - 2.0 * std::f64::consts::PI).abs() < 1e-2,
        "{a} {b}"
    );
    for &l in &s.lambdas[1..] {
        let r = model.boundary_residual(l).abs();
        let scale = model.boundary_residual(l * (1.0 + 1e-6)).abs().max(1e-300);
        assert!(r < 1e-3 * scale, "residual at {l}: {r} (nearby {scale})");
    }
}

#[test]
fn modes_are_m_orthonormal_for_random_layouts() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let shaft = steel_shaft(1.2);
    for _ in 0..8 {
        let k = rng.random_range(1..=5);
        let inertias = (0..k)
            .map(|i| PointInertia {
                label: format!("i{i}"),
                position_m: shaft.length_m * (i as f64 + rng.random_range(0.05..0.95)) / k as f64,
                inertia_kg_m2: 10f64.powf(rng.random_range(-2.0..3.0))
                    * shaft.reference_inertia_kg_m2(),
            })
            .collect();
        let model =
            ContinuousModel::new(shaft, inertias, EndCondition::Free, EndCondition::Free).unwrap();
        let s = model.natural_frequencies(30.0, 1e-15).unwrap();
        let modes = model.modes(&s.lambdas);
        let g = modes.inertia_gram();
        for i in 0..g.nrows() {
            for j in 0..g.ncols() {
                let target = if i == j { 1.0 } else { 0.0 };
                assert!(
                    (g[(i, j)] - target).abs() < 1e-10,
                    "M({i},{j}) = {}",
                    g[(i, j)]
                );
            }
        }
    }
}

#[test]
fn eigenvalue_sensitivities_match_finite_differences() {
    let shaft = steel_shaft(1.0);
    let rho_jl = shaft.reference_inertia_kg_m2();
    let build = |g1: f64, x1: f64| {
        ContinuousModel::new(
            shaft,
            vec![
                PointInertia {
                    label: "a".into(),
                    position_m: 0.0,
                    inertia_kg_m2: 0.8 * rho_jl,
                },
                PointInertia {
                    label: "b".into(),
                    position_m: x1,
                    inertia_kg_m2: g1 * rho_jl,
                },
                PointInertia {
                    label: "c".into(),
                    position_m: 1.0,
                    inertia_kg_m2: 1.3 * rho_jl,
                },
            ],
            EndCondition::Free,
            EndCondition::Free,
        )
        .unwrap()
    };
    let (g1, x1) = (0.6, 0.37);
    let model = build(g1, x1);
    let s = model.natural_frequencies(20.0, 1e-15).unwrap();
    let modes = model.modes(&s.lambdas);
    let (h_g, h_x) = (1e-6, 1e-7);
    for j in 1..s.lambdas.len() {
        let (d_gamma, d_x) = modes.eigenvalue_sensitivities(j);
        let l2 = |m: &ContinuousModel| {
            let sp = m.natural_frequencies(20.0, 1e-15).unwrap();
            sp.lambdas[j].powi(2)
        };
        let fd_g = (l2(&build(g1 + h_g, x1)) - l2(&build(g1 - h_g, x1))) / (2.0 * h_g);
        let fd_x = (l2(&build(g1, x1 + h_x)) - l2(&build(g1, x1 - h_x))) / (2.0 * h_x);
        assert!(
            (fd_g - d_gamma[1]).abs() < 1e-5 * (1.0 + fd_g.abs()),
            "mode {j}: dλ²/dγ {} vs fd {fd_g}",
            d_gamma[1]
        );
        assert!(
            (fd_x - d_x[1]).abs() < 1e-5 * (1.0 + fd_x.abs()),
            "mode {j}: dλ²/dx {} vs fd {fd_x}",
            d_x[1]
        );
    }
}

#[test]
fn invalid_layouts_are_rejected_with_the_reason() {
    let shaft = steel_shaft(1.0);
    let at = |x: f64| PointInertia {
        label: "r".into(),
        position_m: x,
        inertia_kg_m2: 1e-3,
    };
    let e = ContinuousModel::new(shaft, vec![at(1.5)], EndCondition::Free, EndCondition::Free)
        .unwrap_err();
    assert!(e.reason.contains("outside the shaft"), "{e}");
    let e = ContinuousModel::new(
        shaft,
        vec![at(0.5), at(0.5)],
        EndCondition::Free,
        EndCondition::Free,
    )
    .unwrap_err();
    assert!(e.reason.contains("two inertias at one position"), "{e}");
    let bad = UniformShaft {
        length_m: -1.0,
        ..shaft
    };
    assert!(ContinuousModel::new(bad, vec![], EndCondition::Free, EndCondition::Free).is_err());
    let model =
        ContinuousModel::new(shaft, vec![], EndCondition::Free, EndCondition::Free).unwrap();
    assert!(model.natural_frequencies(0.0, 1e-14).is_err());
}
