//! The lumped chain (Eq. 11, 12, 26, 27): matrices, eigen-analysis, sensitivities, the frequency
//! fit of Table 4 and convergence with N.

use drillprobe::continuous::ContinuousModel;
use drillprobe::lumped::fit::{FrequencyFit, FrequencyObjective};
use drillprobe::lumped::LumpedChain;
use drillprobe::reference::PaperTables;
use faer::{Mat, Side};
use proptest::prelude::*;

use crate::common::{paper_bench, repo};

fn continuous_lambdas(count: usize) -> Vec<f64> {
    let model = ContinuousModel::from_bench(&paper_bench(Some("table3_l1"))).unwrap();
    let mut lmax = 25.0;
    loop {
        let s = model.natural_frequencies(lmax, 1e-15).unwrap();
        if s.lambdas.len() >= count {
            return s.lambdas[..count].to_vec();
        }
        lmax *= 2.0;
    }
}

fn random_chain(seed: u64, n: usize) -> LumpedChain {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let bench = paper_bench(None);
    let mut gaps: Vec<f64> = (0..n - 1).map(|_| rng.random_range(0.2..1.0)).collect();
    let total: f64 = gaps.iter().sum();
    gaps.iter_mut().for_each(|g| *g /= total);
    let mut x = vec![0.0];
    for g in &gaps {
        x.push(x.last().unwrap() + g);
    }
    x[n - 1] = 1.0;
    let gamma = (0..n)
        .map(|_| 10f64.powf(rng.random_range(-2.0..1.0)))
        .collect();
    LumpedChain::new(LumpedChain::bench_shaft(&bench), x, gamma).unwrap()
}

#[test]
fn chain_matrices_are_symmetric_psd_and_the_si_view_agrees() {
    let bench = paper_bench(None);
    let chain = LumpedChain::paper_initial(&bench, 7).unwrap();
    let k = chain.stiffness_matrix();
    let n = k.nrows();
    for i in 0..n {
        for j in 0..n {
            assert_eq!(k[(i, j)], k[(j, i)]);
        }
    }
    let ev = k.self_adjoint_eigenvalues(Side::Lower).unwrap();
    assert!(ev[0].abs() < 1e-10 * ev[n - 1] && ev.iter().all(|&e| e > -1e-10 * ev[n - 1]));
    // K* = Γ⁻¹K̃ row scaling (Eq. 12)
    let ks = chain.k_star();
    assert!((ks[(1, 2)] - k[(1, 2)] / chain.gamma[1]).abs() < 1e-15 * k[(1, 2)].abs());
    // SI: (K_si, M_si) eigenvalues are (λ/T)²
    let k_si = chain.stiffness_matrix_si();
    let m_si = chain.inertias_si();
    let a = Mat::from_fn(n, n, |i, j| k_si[(i, j)] / (m_si[i] * m_si[j]).sqrt());
    let mut w2 = a.self_adjoint_eigenvalues(Side::Lower).unwrap();
    w2.sort_by(f64::total_cmp);
    let eig = chain.eigen().unwrap();
    let t = chain.shaft.time_scale_s();
    for j in 1..n {
        let w = w2[j].sqrt();
        assert!(
            (w * t - eig.lambdas[j]).abs() < 1e-9 * eig.lambdas[j],
            "mode {j}: {} vs {}",
            w * t,
            eig.lambdas[j]
        );
    }
    // C* with the reflected motor damping on (1,1) only (ERRATA 5)
    let c = chain.damping_matrix_si(&vec![0.01; n - 1], 0.5);
    assert!((c[(0, 0)] - 0.51).abs() < 1e-15 && (c[(n - 1, n - 1)] - 0.01).abs() < 1e-15);
}

#[test]
fn eigenpairs_have_small_residuals_and_are_gamma_orthonormal() {
    for seed in 0..5 {
        let chain = random_chain(seed, 3 + seed as usize * 3);
        let eig = chain.eigen().unwrap();
        let k = chain.stiffness_matrix();
        let n = chain.n_dof();
        for j in 0..n {
            for i in 0..n {
                let kv: f64 = (0..n).map(|q| k[(i, q)] * eig.modes[(q, j)]).sum();
                let r = kv - eig.lambda_squared[j] * chain.gamma[i] * eig.modes[(i, j)];
                assert!(
                    r.abs() < 1e-10 * (1.0 + eig.lambda_squared[n - 1]),
                    "seed {seed} mode {j}: {r}"
                );
            }
            for l in 0..n {
                let m: f64 = (0..n)
                    .map(|i| chain.gamma[i] * eig.modes[(i, j)] * eig.modes[(i, l)])
                    .sum();
                assert!((m - if j == l { 1.0 } else { 0.0 }).abs() < 1e-10);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn eigenvalue_gradients_match_central_differences(seed in 0u64..10_000, n in 3usize..10) {
        let chain = random_chain(seed, n);
        let eig = chain.eigen().unwrap();
        for j in 1..n {
            let dx = eig.d_mu_d_x(&chain, j);
            let dg = eig.d_mu_d_gamma(j);
            for i in 1..n - 1 {
                let h = 1e-6;
                // rounding noise of the quotient: eigenvalues carry eps·μ_max absolute error
                let noise = 20.0 * f64::EPSILON * eig.lambda_squared[n - 1] / h;
                let mut up = chain.clone();
                up.x_star[i] += h;
                let mut dn = chain.clone();
                dn.x_star[i] -= h;
                let fd_h = (up.eigen().unwrap().lambda_squared[j] - dn.eigen().unwrap().lambda_squared[j]) / (2.0 * h);
                // Richardson with h/2: the O(h²) error of a central difference is large where
                // two eigenvalues nearly cross (seed 3484, n = 9, mode 3: 1.8e-4 relative at h = 1e-6, 2e-9 with Richardson)
                let mut up2 = chain.clone();
                up2.x_star[i] += 0.5 * h;
                let mut dn2 = chain.clone();
                dn2.x_star[i] -= 0.5 * h;
                let fd_h2 = (up2.eigen().unwrap().lambda_squared[j] - dn2.eigen().unwrap().lambda_squared[j]) / h;
                let fd = (4.0 * fd_h2 - fd_h) / 3.0;
                let noise = 3.0 * noise;
                prop_assert!((fd - dx[i]).abs() < 1e-5 * (1.0 + fd.abs()) + noise, "dmu/dx node {} mode {}: {} vs fd {} (h: {})", i, j, dx[i], fd, fd_h);
                let hg = 1e-6 * chain.gamma[i];
                let noise_g = 20.0 * f64::EPSILON * eig.lambda_squared[n - 1] / hg;
                let mut up = chain.clone();
                up.gamma[i] += hg;
                let mut dn = chain.clone();
                dn.gamma[i] -= hg;
                let fd = (up.eigen().unwrap().lambda_squared[j] - dn.eigen().unwrap().lambda_squared[j]) / (2.0 * hg);
                prop_assert!((fd - dg[i]).abs() < 1e-5 * (1.0 + fd.abs()) + noise_g, "dmu/dgamma node {} mode {}: {} vs fd {}", i, j, dg[i], fd);
            }
        }
    }
}

#[test]
fn frequency_fit_jacobian_matches_finite_differences() {
    let bench = paper_bench(Some("table3_l1"));
    let targets = continuous_lambdas(9);
    for objective in [FrequencyObjective::Paper, FrequencyObjective::Relative] {
        let fit = FrequencyFit::paper(&bench, 9, &targets, objective).unwrap();
        let p: Vec<f64> = fit
            .encode(&LumpedChain::paper_initial(&bench, 9).unwrap())
            .iter()
            .enumerate()
            .map(|(i, v)| v + 0.05 * ((i % 3) as f64 - 1.0))
            .collect();
        let jac = fit.jacobian_of(&p).unwrap();
        for q in 0..p.len() {
            let h = 1e-6;
            let mut up = p.clone();
            up[q] += h;
            let mut dn = p.clone();
            dn[q] -= h;
            let (ru, rd) = (fit.residuals(&up), fit.residuals(&dn));
            for j in 0..ru.len() {
                let fd = (ru[j] - rd[j]) / (2.0 * h);
                assert!(
                    (fd - jac[j][q]).abs() < 1e-5 * (1.0 + fd.abs()),
                    "{objective:?} r{j}/p{q}: {} vs fd {fd}",
                    jac[j][q]
                );
            }
        }
    }
}

/// Table 4: for N = 3..9 every fitted λ_pc within 1e-4 relative of the continuous λ and Ψ_obj no
/// worse than printed (N = 3 has no free parameter: its Ψ is what the layout gives).
#[test]
fn table4_frequency_fit_reproduced_for_n_3_to_9() {
    let tables = PaperTables::load(&repo().join("data/reference/paper_tables.toml")).unwrap();
    let bench = paper_bench(Some("table3_l1"));
    let targets = continuous_lambdas(9);
    for row in &tables.table4.rows {
        let n = row.n_dof;
        let fit = FrequencyFit::paper(&bench, n, &targets, FrequencyObjective::Paper).unwrap();
        let runs = fit.solve_multistart(500, 6, 42);
        let res = runs[0].clone();
        eprintln!(
            "N = {n}: psi {:e}, max rel err {:e}, iters {}, evals {}/{}, {}",
            res.psi_obj,
            res.max_rel_freq_err,
            res.iterations,
            res.residual_evaluations,
            res.jacobian_evaluations,
            res.termination
        );
        // stopped by the solver itself (converged, or no damped step decreases a cost that sits
        // at the rounding floor of the two low modes), not by the iteration limit or an error
        assert!(
            !res.termination.contains("Maximum number") && !res.termination.contains("error"),
            "N = {n}: {}",
            res.termination
        );
        assert!(
            res.max_rel_freq_err < tables.table4.lambda_rel_tol,
            "N = {n}: max rel err {:e} (lambdas {:?})",
            res.max_rel_freq_err,
            res.lambdas
        );
        assert!(
            res.psi_obj <= row.psi_obj,
            "N = {n}: Psi {:e} worse than printed {:e}",
            res.psi_obj,
            row.psi_obj
        );
        // the layout stays valid: ordered, inside, main rotors fixed
        let c = &res.chain;
        assert!(c.x_star.windows(2).all(|w| w[1] > w[0]));
        assert_eq!(c.x_star[fit.n1], bench.rotor2_relative_position());
        assert!(c.gamma.iter().all(|&g| g > 0.0));
    }
}

#[test]
fn uniform_chain_converges_to_the_continuous_frequencies_at_second_order() {
    // unfitted uniform chains with the half-segment rule: error of the first elastic shaft mode
    // (λ_4 = 4.3836) decays like N⁻²
    let bench = paper_bench(Some("table3_l1"));
    let exact = continuous_lambdas(4)[3];
    let errs: Vec<(usize, f64)> = [13usize, 25, 49, 97]
        .iter()
        .map(|&n| {
            let chain = LumpedChain::uniform(&bench, n).unwrap();
            (
                n,
                ((chain.eigen().unwrap().lambdas[3] - exact) / exact).abs(),
            )
        })
        .collect();
    eprintln!("uniform-chain relative error of lambda_4 against N: {errs:?}");
    for w in errs.windows(2) {
        let order = (w[0].1 / w[1].1).ln() / (((w[1].0 - 1) as f64) / ((w[0].0 - 1) as f64)).ln();
        assert!(
            (1.6..2.4).contains(&order),
            "order {order} between N = {} and {}: {errs:?}",
            w[0].0,
            w[1].0
        );
    }
}
