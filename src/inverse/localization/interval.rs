//! The intervals of a reported contact and of the nuisance estimated with it: the HAC sandwich
//! ⊕ the model discrepancy (a finer reference operator) ⊕ the consider terms of the calibrated
//! values, each a relative standard deviation of the estimate (the estimators work in ln p).

use super::fits::{
    at_estimate_of, interval_solves, refinement_problem, AtEstimate, IntervalSolves,
};
use super::report::Refinement;
use super::settings::LocalizationSettings;
use crate::forward::{ContactOperator, ModelParameter};
use crate::inverse::estimation::{Interval, IntervalParts};
use crate::inverse::problem::OutputErrorProblem;
use crate::inverse::uncertainty::first_order_shift;

/// The intervals at a refinement: x_c, T_c0, each nuisance unknown in order, and the parts in
/// words.
pub(super) struct ContactInterval {
    /// x_c.
    pub(super) position: Interval,
    /// T_c0.
    pub(super) level: Interval,
    /// The nuisance, in the refinement's order.
    pub(super) nuisance: Vec<Interval>,
    /// The parts of x_c's and T_c0's, in words.
    pub(super) note: String,
}

impl ContactInterval {
    /// No interval (a search's contact, whose intervals the joint fit gives, or one whose
    /// interval failed: `note` says which): every bound infinite, every part NaN, for the
    /// contact and `nuisance` nuisance values.
    pub(super) fn not_computed(nuisance: usize, note: String) -> Self {
        let none = || Interval {
            std: f64::NAN,
            low: f64::NEG_INFINITY,
            high: f64::INFINITY,
            parts: IntervalParts {
                nominal: f64::NAN,
                residual_white: f64::NAN,
                sandwich: f64::NAN,
                discrepancy: f64::NAN,
                consider: Vec::new(),
            },
        };
        Self {
            position: none(),
            level: none(),
            nuisance: (0..nuisance).map(|_| none()).collect(),
            note,
        }
    }
}

/// What an interval is computed from besides the refinement.
pub(super) struct IntervalInputs<'a, O: ContactOperator> {
    /// The refinement's sensitivities, if computed already.
    pub(super) kept: Option<AtEstimate>,
    /// Its other solves, if done already (used where their estimate is the refinement's).
    pub(super) solved: Option<IntervalSolves>,
    /// The contact-free problem.
    pub(super) base: &'a OutputErrorProblem<O>,
    /// The operator with the contact.
    pub(super) contact_op: &'a O,
    /// The finer reference without a contact.
    pub(super) reference_without_contact: Option<&'a O>,
    /// The calibrated values held, with their relative σ.
    pub(super) considered: &'a [(O::Parameter, f64)],
    /// The settings.
    pub(super) settings: &'a LocalizationSettings,
    /// The normal quantile of the confidence level.
    pub(super) z: f64,
}

/// The intervals at `refinement`.
pub(super) fn contact_interval<O: ContactOperator>(
    inputs: IntervalInputs<'_, O>,
    refinement: &Refinement<O::Parameter>,
) -> Result<ContactInterval, String> {
    let IntervalInputs {
        kept,
        solved,
        base,
        contact_op,
        reference_without_contact,
        considered,
        settings,
        z,
    } = inputs;
    let fit = &refinement.fit;
    // the estimator's sensitivities at the estimate (unless `kept`, or kept by its fit) beside
    // the other solves of the interval (unless `solved` at this estimate)
    let problem = refinement_problem(base, contact_op, refinement);
    let at = || kept.map_or_else(|| at_estimate_of(&problem, refinement, settings), Ok);
    let solves = || {
        solved
            .filter(|s| s.estimate == fit.estimate)
            .unwrap_or_else(|| {
                interval_solves(
                    &problem,
                    &fit.estimate,
                    reference_without_contact,
                    considered,
                    false,
                )
            })
    };
    let (at, solves) = rayon::join(at, solves);
    let (r_ref, jac_ext) = (solves.reference_residuals, solves.consider_jacobian);
    let AtEstimate { r, jac, unc, .. } = at?;
    let shift = match r_ref {
        Some(r_ref) => {
            let delta: Vec<f64> = r_ref.iter().zip(&r).map(|(a, b)| a - b).collect();
            if !delta.iter().all(|d| d.is_finite()) {
                return Err("the model-discrepancy reference failed to solve".into());
            }
            first_order_shift(&jac, &delta, settings.eigenvalue_cut).map_err(|e| e.to_string())?
        }
        None => vec![0.0; fit.estimate.len()],
    };
    let n = fit.estimate.len();
    // per unknown: the relative parts (sandwich, discrepancy, then each consider term) and the
    // consider terms in SI
    let mut rel: Vec<Vec<f64>> = (0..n).map(|q| vec![unc.honest_std[q], shift[q]]).collect();
    let mut consider: Vec<Vec<(String, f64)>> = vec![Vec::new(); n];
    let mut note = format!(
        "relative std of x_c / T_c0: sandwich {:.2e} / {:.2e}, model discrepancy {:.2e} / {:.2e}",
        unc.honest_std[0],
        unc.honest_std[1],
        shift[0].abs(),
        shift[1].abs()
    );
    // consider covariance: each calibrated value off by its standard deviation moves the
    // estimate by the Gauss–Newton response to that residual change
    if let Some(jac_ext) = jac_ext? {
        let responses = consider_responses(&jac, &jac_ext, considered, settings.eigenvalue_cut)?;
        for ((param, _), c) in considered.iter().zip(responses) {
            for q in 0..n {
                rel[q].push(c[q]);
                consider[q].push((param.name().to_string(), fit.estimate[q] * c[q]));
            }
            note += &format!(
                ", calibrated {} {:.2e} / {:.2e}",
                param.name(),
                c[0].abs(),
                c[1].abs()
            );
        }
    }
    let mut intervals: Vec<Interval> = (0..n)
        .map(|q| {
            let e = fit.estimate[q];
            let parts = IntervalParts {
                nominal: e * unc.nominal_std[q],
                residual_white: e * unc.residual_std[q],
                sandwich: e * unc.honest_std[q],
                discrepancy: e * shift[q],
                consider: std::mem::take(&mut consider[q]),
            };
            Interval::from_relative(e, &rel[q], z, parts)
        })
        .collect();
    let nuisance = intervals.split_off(2);
    let level = intervals.pop().expect("two contact intervals");
    let position = intervals.pop().expect("two contact intervals");
    Ok(ContactInterval {
        position,
        level,
        nuisance,
        note,
    })
}

/// Per calibrated value of `considered` (parameter, relative σ), the relative shift of every
/// estimate when that value is off by its σ: the Gauss–Newton response (Jacobian `jac` of the
/// estimated unknowns) to the residual change it makes (`jac_ext`: the Jacobian of the
/// calibrated values, one column each).
pub(super) fn consider_responses<P>(
    jac: &[Vec<f64>],
    jac_ext: &[Vec<f64>],
    considered: &[(P, f64)],
    eigenvalue_cut: f64,
) -> Result<Vec<Vec<f64>>, String> {
    considered
        .iter()
        .enumerate()
        .map(|(k, (_, rel_k))| {
            let delta: Vec<f64> = jac_ext.iter().map(|row| row[k] * rel_k).collect();
            first_order_shift(jac, &delta, eigenvalue_cut).map_err(|e| e.to_string())
        })
        .collect()
}
