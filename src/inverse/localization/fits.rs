//! The fits and solves the localization's stages share: a fit with x_c held, a free
//! refinement and its retries, the solves of an interval, the detection statistic.

use super::report::{Refinement, ToleranceRetry};
use super::settings::LocalizationSettings;
use crate::forward::{ContactOperator, Unknown};
use crate::inverse::fit::{fit_output_error, FitReport};
use crate::inverse::problem::OutputErrorProblem;
use crate::inverse::uncertainty::{gauss_newton_uncertainty, Uncertainty};

/// The operator's convex start of the problem's unknowns (`rounds` rounds, each linearized at
/// the previous), or their initial values where it has none or it fails.
pub(super) fn convex_start<O: ContactOperator>(
    problem: &OutputErrorProblem<O>,
    rounds: usize,
) -> Vec<f64> {
    let mut start: Vec<f64> = problem.unknowns.iter().map(|u| u.initial).collect();
    for _ in 0..rounds {
        match problem
            .operator
            .convex_start(&problem.data, &problem.unknowns, &start)
        {
            Some(Ok(c)) => start = c.values,
            _ => break,
        }
    }
    start
}

pub(super) fn fit_at_position<O: ContactOperator>(
    base: &OutputErrorProblem<O>,
    contact_op: &O,
    unknowns: &[Unknown<O::Parameter>],
    position_m: f64,
    settings: &LocalizationSettings,
    iterations: u64,
) -> FitReport {
    let mut op = contact_op.clone();
    op.set_value(op.contact_position(0), position_m);
    let problem = base.with_operator(op).with_unknowns(unknowns[1..].to_vec());
    let start: Vec<f64> = unknowns[1..].iter().map(|u| u.initial).collect();
    fit_output_error(&problem, &start, &settings.fit(iterations))
}

pub(super) fn refine<O: ContactOperator>(
    base: &OutputErrorProblem<O>,
    contact_op: &O,
    unknowns: &[Unknown<O::Parameter>],
    position_m: f64,
    held: &[f64],
    settings: &LocalizationSettings,
) -> Refinement<O::Parameter> {
    let mut u = unknowns.to_vec();
    u[0].initial = position_m.clamp(u[0].lower, u[0].upper);
    start_held_fit_from(&mut u, held);
    let problem = base
        .with_operator(contact_op.clone())
        .with_unknowns(u.clone());
    let start: Vec<f64> = u.iter().map(|x| x.initial).collect();
    let fit = fit_output_error(&problem, &start, &settings.fit(settings.free_iterations));
    Refinement {
        start_position_m: u[0].initial,
        start_level_n_m: u[1].initial,
        unknowns: u,
        fit,
    }
}

/// `best` refined once more from where it stopped (on `contact_op`), with `best`'s start.
pub(super) fn refine_again<O: ContactOperator>(
    base: &OutputErrorProblem<O>,
    contact_op: &O,
    best: &Refinement<O::Parameter>,
    settings: &LocalizationSettings,
) -> Refinement<O::Parameter> {
    let mut again = refine(
        base,
        contact_op,
        &best.unknowns,
        best.fit.estimate[0],
        &best.fit.estimate[1..],
        settings,
    );
    again.start_position_m = best.start_position_m;
    again.start_level_n_m = best.start_level_n_m;
    again
}

/// A refinement retried at tighter tolerances (4b): the record, the new refinement and the
/// operator at those tolerances.
pub(super) struct Retried<O: ContactOperator> {
    pub(super) record: ToleranceRetry,
    pub(super) again: Refinement<O::Parameter>,
    pub(super) tight: O,
}

/// `best` refined once more from where it stopped, on `contact_op` with its tolerances scaled
/// by `stalled_rtol_factor`; None where there is no such retry (factor 1, or an operator
/// without an adaptive integrator). Taken if it converged or ended lower.
pub(super) fn retry_at_tighter_tolerances<O: ContactOperator>(
    base: &OutputErrorProblem<O>,
    contact_op: &O,
    best: &Refinement<O::Parameter>,
    settings: &LocalizationSettings,
) -> Option<Retried<O>> {
    let factor = settings.stalled_rtol_factor;
    let rtol = contact_op.relative_tolerance().filter(|_| factor < 1.0)?;
    let mut tight = contact_op.clone();
    tight.scale_tolerances(factor);
    let again = refine_again(base, &tight, best, settings);
    let accepted = again.fit.cost.is_finite()
        && (again.fit.status.is_converged() || again.fit.cost <= best.fit.cost);
    Some(Retried {
        record: ToleranceRetry {
            rtol: [rtol, rtol * factor],
            stalled_status: best.fit.status.clone(),
            stalled_position_m: best.fit.estimate[0],
            stalled_cost: best.fit.cost,
            accepted,
        },
        again,
        tight,
    })
}

/// The retry of a stalled best refinement run beside the profile (step 4), with the solves of
/// its interval where it was taken (None otherwise), and the estimate it retried (its cost is
/// the record's).
pub(super) struct Speculative<O: ContactOperator> {
    pub(super) stalled_estimate: Vec<f64>,
    pub(super) retried: Retried<O>,
    pub(super) solves: Option<IntervalSolves>,
    /// Its wall time [s].
    pub(super) seconds: f64,
}

/// The solves of a refinement's interval besides its own sensitivities (which its fit kept):
/// the finer reference's residuals at the estimate (the model discrepancy), the estimator's
/// sensitivities to the calibrated values alone (the consider covariance) and, if asked, the
/// predicted signals (the recording's).
pub(super) struct IntervalSolves {
    /// The refinement's estimate (SI) they were solved at.
    pub(super) estimate: Vec<f64>,
    pub(super) reference_residuals: Option<Vec<f64>>,
    pub(super) consider_jacobian: Result<Option<Vec<Vec<f64>>>, String>,
    pub(super) prediction: Option<Vec<Vec<f64>>>,
}

/// [`IntervalSolves`] at `estimate` on `problem` (a refinement's, [`refinement_problem`]): the
/// three solves side by side.
pub(super) fn interval_solves<O: ContactOperator>(
    problem: &OutputErrorProblem<O>,
    estimate: &[f64],
    reference_without_contact: Option<&O>,
    considered: &[(O::Parameter, f64)],
    with_prediction: bool,
) -> IntervalSolves {
    let theta = problem.encode(estimate);
    // (at the estimate, with only the calibrated values as the unknowns: the estimated ones'
    // columns are the fit's)
    let consider_jacobian = || -> Result<Option<Vec<Vec<f64>>>, String> {
        if considered.is_empty() {
            return Ok(None);
        }
        let at = problem.operator_at(estimate);
        let (u, p): (Vec<Unknown<O::Parameter>>, Vec<f64>) = considered
            .iter()
            .map(|(param, _)| {
                let v = at.value(*param);
                let u = Unknown {
                    parameter: *param,
                    initial: v,
                    lower: v * 1e-3,
                    upper: v * 1e3,
                };
                (u, v)
            })
            .unzip();
        let ext = problem.with_operator(at).with_unknowns(u);
        let (_, jac_ext) = ext
            .residuals_and_jacobian(&ext.encode(&p))
            .map_err(|e| e.to_string())?;
        Ok(Some(jac_ext))
    };
    let reference_residuals = || {
        reference_without_contact.map(|reference| {
            let mut reference = reference.clone();
            reference.add_contact(estimate[0], estimate[1]);
            problem.with_operator(reference).residuals(&theta)
        })
    };
    let prediction = || {
        with_prediction
            .then(|| problem.predict_plain(estimate).ok())
            .flatten()
    };
    let (reference_residuals, (consider_jacobian, prediction)) =
        rayon::join(reference_residuals, || {
            rayon::join(consider_jacobian, prediction)
        });
    IntervalSolves {
        estimate: estimate.to_vec(),
        reference_residuals,
        consider_jacobian,
        prediction,
    }
}

/// The residual variance s² = max(2·½χ²/m, 1) of a fit of cost ½χ² to m residuals (1 at the
/// noise floor; the misfit margins and the test statistics are scaled by it).
pub(super) fn residual_variance(cost: f64, residuals: f64) -> f64 {
    (2.0 * cost / residuals).max(1.0)
}

/// s² of a contact fit of cost `cost` and its likelihood-ratio statistic against the
/// contact-free fit, 2 (no_contact − cost) / s² (compared with the χ²(2) detection threshold).
pub(super) fn detection_statistic(no_contact_cost: f64, cost: f64, residuals: f64) -> (f64, f64) {
    let s2 = residual_variance(cost, residuals);
    (s2, 2.0 * (no_contact_cost - cost) / s2)
}

/// Sets the starts of the unknowns after x_c (`unknowns[1..]`) to a held fit's `estimate`,
/// within their bounds.
pub(super) fn start_held_fit_from<P>(unknowns: &mut [Unknown<P>], estimate: &[f64]) {
    for (u, v) in unknowns[1..].iter_mut().zip(estimate) {
        u.initial = v.clamp(u.lower, u.upper);
    }
}

/// Replaces the best (first) refinement and keeps them sorted by cost.
pub(super) fn replace_best<P>(refined: &mut [Refinement<P>], replacement: Refinement<P>) {
    refined[0] = replacement;
    refined.sort_by(|a, b| a.fit.cost.total_cmp(&b.fit.cost));
}

/// A refinement at its estimate: the whitened residuals, ∂r/∂θ and the HAC
/// sandwich (the start of its interval).
pub(super) struct AtEstimate {
    /// The refinement's estimate (SI) it was computed at.
    pub(super) estimate: Vec<f64>,
    pub(super) r: Vec<f64>,
    pub(super) jac: Vec<Vec<f64>>,
    pub(super) unc: Uncertainty,
}

/// The problem of `refinement` on `contact_op`: its unknowns, `base`'s data.
pub(super) fn refinement_problem<O: ContactOperator>(
    base: &OutputErrorProblem<O>,
    contact_op: &O,
    refinement: &Refinement<O::Parameter>,
) -> OutputErrorProblem<O> {
    base.with_operator(contact_op.clone())
        .with_unknowns(refinement.unknowns.clone())
}

/// [`AtEstimate`] of `refinement` (one sensitivity solve), or why it failed.
pub(super) fn at_estimate<O: ContactOperator>(
    base: &OutputErrorProblem<O>,
    contact_op: &O,
    refinement: &Refinement<O::Parameter>,
    settings: &LocalizationSettings,
) -> Result<AtEstimate, String> {
    at_estimate_of(
        &refinement_problem(base, contact_op, refinement),
        refinement,
        settings,
    )
}

/// [`at_estimate`] on the refinement's problem.
pub(super) fn at_estimate_of<O: ContactOperator>(
    problem: &OutputErrorProblem<O>,
    refinement: &Refinement<O::Parameter>,
    settings: &LocalizationSettings,
) -> Result<AtEstimate, String> {
    let theta = problem.encode(&refinement.fit.estimate);
    // the fit's own residuals and Jacobian where they belong to this problem (its operator at
    // the same tolerance), else one sensitivity solve
    let kept = refinement
        .fit
        .final_point
        .as_ref()
        .and_then(|f| f.on(problem, &refinement.fit.estimate));
    let (r, jac) = match kept {
        Some(x) => x,
        None => problem
            .residuals_and_jacobian(&theta)
            .map_err(|e| e.to_string())?,
    };
    let unc = gauss_newton_uncertainty(
        &r,
        &jac,
        &problem.data.channel_lengths(),
        settings.eigenvalue_cut,
    )
    .map_err(|e| e.to_string())?;
    Ok(AtEstimate {
        estimate: refinement.fit.estimate.clone(),
        r,
        jac,
        unc,
    })
}
