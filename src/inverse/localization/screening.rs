//! Convex screening of candidate contact positions (clarabel), linearized about the
//! contact-free trajectory at the current nuisance values: K candidate contacts at x_j with
//! levels c_j ≥ 0 (Σ c_j ≤ c_max, a simplex that favours few active candidates), nuisance
//! parameters d free:
//!
//! ```text
//! min ½ ‖r0 + G_c c + G_d d‖²,   G_c[:, j] = ∂ŷ/∂T_c0,j / σ at T_c0,j = 0 (−b_j Ψ2(b_j·q̇/ω0) drives it)
//! ```
//! The same linear model gives a cheap profile: the best misfit with the contact at x_j alone
//! (unconstrained least squares on the subset {c_j, d}), and that candidate's own level.

use faer::Mat;

use crate::error::NumericalError;
use crate::forward::ContactOperator;
use crate::inverse::problem::OutputErrorProblem;
use crate::numerics::qp::{solve_qp, Constraint, QpFailure, QpTolerances};

/// The screening result.
#[derive(Debug, Clone)]
pub struct Screening {
    /// Candidate positions [m].
    pub positions_m: Vec<f64>,
    /// Levels of the convex program [N·m] (NaN if it failed: see `convex`).
    pub levels_n_m: Vec<f64>,
    /// Linearized best ½χ² with the contact at each candidate alone.
    pub linear_profile: Vec<f64>,
    /// The best non-negative level with the contact at each candidate alone [N·m] (linearized).
    pub single_levels_n_m: Vec<f64>,
    /// ½χ² of the contact-free linear model (nuisance refitted).
    pub no_contact_cost: f64,
    /// The convex program's outcome (clarabel iterations, or why it failed).
    pub convex: Result<u32, QpFailure>,
}

/// Runs the screening on `problem` (its operator without contacts, its unknowns the nuisance
/// parameters at `nuisance`).
pub fn screen<O: ContactOperator>(
    problem: &OutputErrorProblem<O>,
    nuisance: &[f64],
    positions_m: &[f64],
    level_max_n_m: f64,
) -> Result<Screening, NumericalError> {
    let k = positions_m.len();
    let mut op = problem.operator_at(nuisance);
    let first = op.contact_count();
    for &x in positions_m {
        op.add_contact(x, 0.0);
    }
    let mut wrt: Vec<O::Parameter> = (0..k).map(|j| op.contact_level(first + j)).collect();
    wrt.extend(problem.unknowns.iter().map(|u| u.parameter));
    let screening_problem = problem.with_operator(op);
    let pred = screening_problem
        .predict_wrt(&wrt)
        .map_err(|e| NumericalError::new("contact screening", e.to_string()))?;
    // rows: channels × samples; columns: K levels (in units of c_max) then nuisance (relative)
    let np = k + nuisance.len();
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut r0 = Vec::new();
    for (ci, ch) in problem.data.channels.iter().enumerate() {
        for (t, y) in ch.values.iter().enumerate() {
            r0.push((pred.signals[ci][t] - y) / ch.sigma);
            rows.push(
                (0..np)
                    .map(|q| {
                        let scale = if q < k {
                            level_max_n_m
                        } else {
                            nuisance[q - k]
                        };
                        pred.sensitivities[ci][q][t] * scale / ch.sigma
                    })
                    .collect(),
            );
        }
    }
    let h = Mat::from_fn(np, np, |a, b| rows.iter().map(|r| r[a] * r[b]).sum::<f64>());
    let g: Vec<f64> = (0..np)
        .map(|a| rows.iter().zip(&r0).map(|(r, v)| r[a] * v).sum())
        .collect();
    let c0 = 0.5 * r0.iter().map(|v| v * v).sum::<f64>();
    // best cost with a subset of columns free (least squares): c0 − ½ gᵀH⁺g on the subset
    let subset_cost = |cols: &[usize]| -> Result<(f64, Vec<f64>), NumericalError> {
        let m = cols.len();
        if m == 0 {
            return Ok((c0, vec![]));
        }
        use faer::linalg::solvers::Solve;
        let hs = Mat::from_fn(m, m, |a, b| h[(cols[a], cols[b])]);
        let gs = Mat::from_fn(m, 1, |a, _| g[cols[a]]);
        let z = hs.full_piv_lu().solve(&gs);
        let zs: Vec<f64> = (0..m).map(|a| -z[(a, 0)]).collect();
        let dec: f64 = (0..m).map(|a| g[cols[a]] * z[(a, 0)]).sum();
        if !(dec.is_finite() && zs.iter().all(|v| v.is_finite())) {
            return Err(NumericalError::new(
                "contact screening",
                "a singular candidate subset (the linear profile is not defined)",
            ));
        }
        Ok((c0 - 0.5 * dec, zs))
    };
    let nuisance_cols: Vec<usize> = (k..np).collect();
    let (no_contact_cost, _) = subset_cost(&nuisance_cols)?;
    let mut linear_profile = Vec::with_capacity(k);
    let mut single_levels_n_m = Vec::with_capacity(k);
    for j in 0..k {
        let mut cols = vec![j];
        cols.extend(&nuisance_cols);
        let (cost, z) = subset_cost(&cols)?;
        if z[0] >= 0.0 {
            linear_profile.push(cost);
            single_levels_n_m.push(z[0] * level_max_n_m);
        } else {
            // the best non-negative level is 0
            linear_profile.push(no_contact_cost);
            single_levels_n_m.push(0.0);
        }
    }
    // the convex program: z = (c/c_max, d); 0 ≤ c, Σ c ≤ 1
    let p = Mat::from_fn(np, np, |a, b| {
        h[(a, b)]
            + if a == b {
                1e-9 * (1.0 + h[(a, a)])
            } else {
                0.0
            }
    });
    let mut constraints: Vec<Constraint> = (0..k)
        .map(|j| Constraint {
            coefficients: vec![(j, -1.0)],
            bound: 0.0,
        })
        .collect();
    constraints.push(Constraint {
        coefficients: (0..k).map(|j| (j, 1.0)).collect(),
        bound: 1.0,
    });
    let (levels_n_m, convex) = match solve_qp(&p, &g, &constraints, QpTolerances::default()) {
        Ok(s) => (
            (0..k).map(|j| (s.x[j] * level_max_n_m).max(0.0)).collect(),
            Ok(s.iterations),
        ),
        Err(e) => (vec![f64::NAN; k], Err(e)),
    };
    Ok(Screening {
        positions_m: positions_m.to_vec(),
        levels_n_m,
        linear_profile,
        single_levels_n_m,
        no_contact_cost,
        convex,
    })
}

/// Indices of the local minima of `profile`, best first.
pub fn local_minima(profile: &[f64]) -> Vec<usize> {
    let n = profile.len();
    let mut idx: Vec<usize> = (0..n)
        .filter(|&j| {
            (j == 0 || profile[j] <= profile[j - 1]) && (j + 1 == n || profile[j] <= profile[j + 1])
        })
        .collect();
    idx.sort_by(|a, b| profile[*a].total_cmp(&profile[*b]));
    idx
}
