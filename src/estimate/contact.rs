//! Inverse problem II: where along the shaft is a rubbing contact, seen from the motor side.
//!
//! Convex screening (clarabel), linearized about the contact-free trajectory at the current
//! nuisance values: K candidate contacts at x_j with levels c_j ≥ 0 (Σ c_j ≤ c_max, a simplex
//! that favours few active candidates), nuisance parameters d free:
//!
//! ```text
//! min ½ ‖r0 + G_c c + G_d d‖²,   G_c[:, j] = ∂ŷ/∂T_c0,j / σ at T_c0,j = 0 (−b_j Ψ2(b_j·q̇/ω0) drives it)
//! ```
//! The same linear model gives a cheap profile: the best misfit with the contact at x_j alone.
//! Its local minima are the shortlist that the nonlinear output-error fit (x_c, T_c0, nuisance)
//! refines with exact sensitivities, ∂/∂x_c included.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT};
use faer::linalg::solvers::Solve;
use faer::Mat;

use super::{fit_output_error, Channel, OutputErrorProblem, OutputErrorResult, Unknown};
use crate::coupled::parameters::BenchParameter;
use crate::coupled::{ContactFriction, CoupledBench};
use crate::friction::FrictionTorque;
use crate::simulate::simulate_with_sensitivities;

/// The screening result.
#[derive(Debug, Clone)]
pub struct Screening {
    /// Candidate positions [m].
    pub positions_m: Vec<f64>,
    /// Levels of the convex program [N·m].
    pub levels_n_m: Vec<f64>,
    /// Linearized best ½χ² with the contact at each candidate alone.
    pub linear_profile: Vec<f64>,
    /// The best non-negative level with the contact at each candidate alone [N·m] (linearized).
    pub single_levels_n_m: Vec<f64>,
    /// ½χ² of the contact-free linear model (nuisance refitted).
    pub no_contact_cost: f64,
    /// clarabel's status.
    pub status: String,
}

/// A contact law at `position_m` with level `level_n_m` and the shape of `template`.
pub fn contact_at(position_m: f64, level_n_m: f64, template: &FrictionTorque) -> ContactFriction {
    ContactFriction {
        position_m,
        law: FrictionTorque {
            level_n_m,
            ..*template
        },
        active_from_s: None,
        active_until_s: None,
    }
}

/// Runs the screening on `problem` (its model without contacts, its unknowns the nuisance
/// parameters at `nuisance`).
///
/// With `remove_contact = Some(i)` the model's i-th contact is taken out in the linear model
/// (its level column subtracted from the residual): the linear profile is then the best misfit
/// with the contact moved to each candidate, linearized about the current trajectory.
pub fn screen(
    problem: &OutputErrorProblem,
    nuisance: &[f64],
    positions_m: &[f64],
    level_max_n_m: f64,
    template: &FrictionTorque,
    remove_contact: Option<usize>,
) -> Screening {
    let k = positions_m.len();
    let mut model = problem.model_at(nuisance);
    let first = model.contacts().len();
    let removed_level = remove_contact.map(|i| BenchParameter::ContactLevelNm(i).get(&model));
    for (j, &x) in positions_m.iter().enumerate() {
        model.add_contact(format!("candidate{j}"), contact_at(x, 0.0, template));
    }
    let mut params: Vec<BenchParameter> = (0..k)
        .map(|j| BenchParameter::ContactLevelNm(first + j))
        .collect();
    params.extend(problem.unknowns.iter().map(|u| u.parameter));
    if let Some(i) = remove_contact {
        params.push(BenchParameter::ContactLevelNm(i));
    }
    let st = simulate_with_sensitivities(&model, &problem.experiment, &params, problem.settings);
    let n = model.n_coordinates();
    let ic = model.current_index();
    // rows: channels × samples; columns: K levels (N·m) then nuisance (relative)
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut r0 = Vec::new();
    for c in &problem.channels {
        let sigma = problem.sigma(*c);
        let value = |y: &[f64]| match c {
            Channel::Current => y[ic],
            Channel::DriveSpeed => model.drive.dot(&y[n..2 * n]),
        };
        let measured = problem.measured(*c);
        for (t, y) in measured.iter().enumerate() {
            let (Some(state), Some(sens)) = (st.trajectory.states.get(t), st.sensitivities.get(t))
            else {
                break;
            };
            let n_free = k + nuisance.len();
            let removal = match removed_level {
                Some(level) => value(&sens[n_free]) * level / sigma,
                None => 0.0,
            };
            r0.push((value(state) - y) / sigma - removal);
            rows.push(
                (0..n_free)
                    .map(|q| {
                        let scale = if q < k {
                            level_max_n_m
                        } else {
                            nuisance[q - k]
                        };
                        value(&sens[q]) * scale / sigma
                    })
                    .collect(),
            );
        }
    }
    let np = k + nuisance.len();
    let h = Mat::from_fn(np, np, |a, b| rows.iter().map(|r| r[a] * r[b]).sum::<f64>());
    let g: Vec<f64> = (0..np)
        .map(|a| rows.iter().zip(&r0).map(|(r, v)| r[a] * v).sum())
        .collect();
    let c0 = 0.5 * r0.iter().map(|v| v * v).sum::<f64>();
    // best cost with a subset of columns free (unconstrained LS): c0 − ½ gᵀH⁻¹g on the subset
    let subset_cost = |cols: &[usize]| -> (f64, Vec<f64>) {
        let m = cols.len();
        if m == 0 {
            return (c0, vec![]);
        }
        let hs = Mat::from_fn(m, m, |a, b| h[(cols[a], cols[b])]);
        let gs = Mat::from_fn(m, 1, |a, _| g[cols[a]]);
        let z = hs.full_piv_lu().solve(&gs);
        let zs: Vec<f64> = (0..m).map(|a| -z[(a, 0)]).collect();
        let dec: f64 = (0..m).map(|a| g[cols[a]] * z[(a, 0)]).sum();
        (c0 - 0.5 * dec, zs)
    };
    let nuisance_cols: Vec<usize> = (k..np).collect();
    let (no_contact_cost, _) = subset_cost(&nuisance_cols);
    let (linear_profile, single_levels_n_m): (Vec<f64>, Vec<f64>) = (0..k)
        .map(|j| {
            let mut cols = vec![j];
            cols.extend(&nuisance_cols);
            let (cost, z) = subset_cost(&cols);
            if z[0] >= 0.0 {
                (cost, z[0] * level_max_n_m)
            } else {
                (no_contact_cost, 0.0) // the best non-negative level is 0
            }
        })
        .unzip();
    // the convex program: z = (c/c_max, d); 0 ≤ c, Σ c ≤ 1
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], vec![], vec![]);
    for b in 0..np {
        for a in 0..=b {
            rowval.push(a);
            nzval.push(
                h[(a, b)]
                    + if a == b {
                        1e-9 * (1.0 + h[(a, a)])
                    } else {
                        0.0
                    },
            );
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(np, np, colptr, rowval, nzval);
    // constraints: −c_j + s = 0 (s ≥ 0) for j < K, and Σ c_j + s = 1
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], vec![], vec![]);
    for j in 0..np {
        if j < k {
            rowval.push(j);
            nzval.push(-1.0);
            rowval.push(k);
            nzval.push(1.0);
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(k + 1, np, colptr, rowval, nzval);
    let mut bvec = vec![0.0; k + 1];
    bvec[k] = 1.0;
    let cones = [NonnegativeConeT(k + 1)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .expect("default clarabel settings");
    let (levels, status) = match DefaultSolver::new(&p, &g, &a, &bvec, &cones, settings) {
        Ok(mut solver) => {
            solver.solve();
            (
                (0..k)
                    .map(|j| (solver.solution.x[j] * level_max_n_m).max(0.0))
                    .collect(),
                format!("{:?}", solver.solution.status),
            )
        }
        Err(e) => (vec![0.0; k], format!("clarabel: {e:?}")),
    };
    Screening {
        positions_m: positions_m.to_vec(),
        levels_n_m: levels,
        linear_profile,
        single_levels_n_m,
        no_contact_cost,
        status,
    }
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

/// One refinement of a single contact: the output-error fit of (x_c, T_c0, nuisance).
#[derive(Clone)]
pub struct Refinement {
    /// The problem of the free fit (its unknowns: x_c, T_c0, then the nuisance).
    pub problem: OutputErrorProblem,
    /// The free fit.
    pub fit: OutputErrorResult,
    /// Where it started.
    pub start_position_m: f64,
    /// The level it started from (after the fixed-position stage) [N·m].
    pub start_level_n_m: f64,
    /// Forward solves (with and without sensitivities).
    pub solves: usize,
}

/// The best misfit with the contact held at `position_m`: T_c0 and the nuisance (the
/// `unknowns` after x_c, i.e. `unknowns[1..]`) fitted by at most `iterations` LM steps.
pub fn fit_at_position(
    base: &OutputErrorProblem,
    contact_model: &CoupledBench,
    unknowns: &[Unknown],
    position_m: f64,
    iterations: u64,
) -> (OutputErrorResult, usize) {
    let mut model = contact_model.clone();
    BenchParameter::ContactPositionM(0).set(&mut model, position_m);
    let problem = base.with_model(model).with_unknowns(unknowns[1..].to_vec());
    let start: Vec<f64> = unknowns[1..].iter().map(|u| u.initial).collect();
    let fit = fit_output_error(&problem, &start, iterations);
    let solves = fit.forward_solves + fit.plain_solves;
    (fit, solves)
}

/// The free refinement of a contact from `position_m` with the level and the nuisance at
/// `held` (their values after [`fit_at_position`], in the order of `unknowns[1..]`): x_c, T_c0
/// and the nuisance fitted together. Held first, since a start level far off makes the free fit
/// run to the shaft's ends, where the contact barely acts. `unknowns[0]` is x_c.
pub fn refine_contact(
    base: &OutputErrorProblem,
    contact_model: &CoupledBench,
    unknowns: &[Unknown],
    position_m: f64,
    held: &[f64],
    iterations: u64,
) -> Refinement {
    let mut u = unknowns.to_vec();
    u[0].initial = position_m.clamp(u[0].lower, u[0].upper);
    for (k, v) in held.iter().enumerate() {
        u[k + 1].initial = v.clamp(u[k + 1].lower, u[k + 1].upper);
    }
    let problem = base
        .with_model(contact_model.clone())
        .with_unknowns(u.clone());
    let start: Vec<f64> = u.iter().map(|x| x.initial).collect();
    let fit = fit_output_error(&problem, &start, iterations);
    let solves = fit.forward_solves + fit.plain_solves;
    Refinement {
        problem,
        fit,
        start_position_m: u[0].initial,
        start_level_n_m: u[1].initial,
        solves,
    }
}
