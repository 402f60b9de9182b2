//! A joint fit of several contacts that does not explain the data may sit in a local minimum:
//! one contact between two true ones (a compromise), or a weak contact on the wrong side of a
//! strong one. Its contacts' coarse misfit profiles over the whole length find where to start
//! again ([`super::several`] then refits every contact from there):
//! ```text
//! P_i(x) = min over the rest of ½χ²  with x_i = x,   x on the screening's candidates and
//!          at x̂_i ± (2, 4, 8) % of the length (the candidates' spacing is coarser),
//!          none within the contact separation of another contact,
//! restart at argmin_{i,x} P_i(x)  where  P_i(x) < ½χ²_joint − misfit_margin · s²
//! ```
//! The rest (the other contacts' positions and levels, contact i's level, the nuisance) is
//! refitted from the joint estimate with `held_iterations` steps, as a held fit of the
//! single-contact screening; the fits run in parallel.
//!
//! A joint fit that explains the data but stopped short of convergence (a contact that chatters
//! between stick and slip makes the misfit rough) is decided by the finer misfit profiles of its
//! intervals ([`super::joint_intervals`]), as a single localization's dense profile decides a
//! stalled best refinement: refitted from their lowest point where that is lower, else kept,
//! with a warning in place of the failure ([`settle_stalled`]).

use rayon::prelude::*;

use super::fits::residual_variance;
use super::joint_fit::{joint_problem, joint_refit, Context, Param, Refit, Restarted, Searched};
use super::joint_intervals::{held_fit, joint_intervals, JointFit};
use super::settings::LocalizationSettings;
use crate::forward::{ContactOperator, Unknown};
use crate::inverse::estimation::{normal_quantile, EstimationIssue, EstimationReport};
use crate::inverse::fit::fit_output_error;
use crate::inverse::problem::OutputErrorProblem;

/// Whether a joint fit's residuals pass the adequacy test (χ²/n, whiteness).
pub(super) fn adequate<P>(fit: &EstimationReport<P>) -> bool {
    fit.adequacy.as_ref().is_some_and(|a| a.adequate())
}

/// Whether a joint fit converged and explains the data.
pub(super) fn explains<P: crate::forward::ModelParameter>(fit: &EstimationReport<P>) -> bool {
    !fit.failed() && adequate(fit)
}

/// The coarse profile of one contact more, for a k-contact fit that does not explain the data
/// and whose search for the next (its carried contacts' positions held) found none, or none
/// that explains it: a contact added at each candidate (none within the separation of a found
/// one) and held there, every other unknown (the found contacts' positions and levels, its
/// level, the nuisance) refitted from the k-contact fit (`contacts`, `nuisance_values`) with
/// `held_iterations` steps; the joint refit of all k + 1 from the lowest.
pub(super) fn added_contact<O: ContactOperator>(
    cx: &Context<'_, O>,
    contacts: &[(f64, f64)],
    nuisance_values: &[f64],
    k: usize,
) -> Option<Refit<O>> {
    let free = cx.free.len();
    let q = free + 2 * k;
    let separation = cx.several.min_separation_m;
    let level = 0.5 * contacts.iter().map(|c| c.1).sum::<f64>() / contacts.len().max(1) as f64;
    let grid: Vec<f64> = candidate_positions(cx.settings, cx.op.length_m())
        .into_iter()
        .filter(|x| contacts.iter().all(|c| (c.0 - x).abs() >= separation))
        .collect();
    (cx.stage)(&format!("contact {}: coarse profile of one more", k + 1));
    let fits: Vec<(f64, crate::inverse::fit::FitReport)> = grid
        .par_iter()
        .map(|&x| {
            let mut placed = contacts.to_vec();
            placed.push((x, level));
            let (op, _, mut unknowns) = joint_problem(cx, &placed, nuisance_values);
            unknowns.remove(q);
            let start: Vec<f64> = unknowns.iter().map(|u| u.initial).collect();
            let problem = OutputErrorProblem::new(op, cx.data.clone(), unknowns);
            let settings = cx.settings.fit(cx.settings.held_iterations);
            (x, fit_output_error(&problem, &start, &settings))
        })
        .collect();
    let (x, best) = fits
        .into_iter()
        .filter(|(_, f)| f.cost.is_finite() && f.estimate.len() + 1 == q + 2)
        .min_by(|a, b| a.1.cost.total_cmp(&b.1.cost))?;
    let mut start = best.estimate;
    start.insert(q, x);
    let placed: Vec<(f64, f64)> = start[free..].chunks(2).map(|c| (c[0], c[1])).collect();
    Some(joint_refit(cx, &placed, &start[..free], k))
}

/// The moves of a contact about its estimate, as fractions of the length.
const LOCAL_STEPS: [f64; 3] = [0.02, 0.04, 0.08];

/// Where a joint fit's coarse profiles restart it: every unknown's start (the joint fit's
/// order: nuisance, then position and level per contact) and the held fit's ½χ².
#[derive(Debug, Clone, PartialEq)]
struct Restart {
    /// Which contact was moved (0-based, the joint fit's order).
    pub contact: usize,
    /// The start of every unknown.
    pub start: Vec<f64>,
    /// ½χ² of the held fit there.
    pub cost: f64,
}

/// The candidate positions of a length `length_m`: `settings.candidates` evenly over
/// `settings.range`, as the screening's.
fn candidate_positions(settings: &LocalizationSettings, length_m: f64) -> Vec<f64> {
    let [a, b] = settings.range;
    let m = settings.candidates.max(2);
    (0..m)
        .map(|j| length_m * (a + (b - a) * j as f64 / (m - 1) as f64))
        .collect()
}

/// The lowest point of the contacts' coarse profiles (module docs) about the joint fit at
/// `estimate` of cost `cost`, if it lies more than the misfit margin below it.
fn coarse_restart<O: ContactOperator>(
    joint: &JointFit<'_, O>,
    estimate: &[f64],
    cost: f64,
    separation_m: f64,
    settings: &LocalizationSettings,
) -> Option<Restart> {
    let count = (estimate.len() - joint.free) / 2;
    let position = |i: usize| estimate[joint.free + 2 * i];
    let grid = candidate_positions(settings, joint.operator.length_m());
    let l = joint.operator.length_m();
    let points: Vec<(usize, f64)> = (0..count)
        .flat_map(|i| {
            let near = LOCAL_STEPS
                .iter()
                .flat_map(move |f| [position(i) - f * l, position(i) + f * l]);
            grid.iter()
                .copied()
                .filter(move |&x| (position(i) - x).abs() >= separation_m)
                .chain(near.filter(move |&x| x >= 1e-3 * l && x <= l))
                .map(move |x| (i, x))
        })
        .filter(|&(i, x)| {
            (0..count)
                .filter(|&j| j != i)
                .all(|j| (position(j) - x).abs() >= separation_m)
        })
        .collect();
    let problem = joint.problem_at(estimate);
    let held: Vec<(Restart, bool)> = points
        .par_iter()
        .map(|&(i, x)| {
            let fit = held_fit(joint, &problem, i, x, settings.held_iterations, settings);
            let mut start = fit.estimate.clone();
            start.insert(joint.free + 2 * i, x);
            let ok = fit.cost.is_finite() && start.len() == estimate.len();
            (
                Restart {
                    contact: i,
                    start,
                    cost: fit.cost,
                },
                ok,
            )
        })
        .collect();
    let s2 = residual_variance(cost, joint.data.residual_count() as f64);
    held.into_iter()
        .filter(|(_, ok)| *ok)
        .map(|(r, _)| r)
        .filter(|r| r.cost < cost - settings.misfit_margin * s2)
        .min_by(|a, b| a.cost.total_cmp(&b.cost))
}

/// Whether the joint fit `b` is kept over `a`: lower, or converged where `a` failed.
pub(super) fn better<P: crate::forward::ModelParameter>(
    b: &EstimationReport<P>,
    a: &EstimationReport<P>,
) -> bool {
    b.fit.cost < a.fit.cost || a.failed() && !b.failed()
}

/// A (k + 1)-contact fit that does not explain the data restarted from its
/// contacts' coarse misfit profiles ([`coarse_restart`]): up to `joint_restarts` rounds, each
/// a joint refit from the profiles' lowest point, kept where [`better`].
pub(super) fn restarted<O: ContactOperator>(
    cx: &Context<'_, O>,
    mut found: Searched<O>,
    k: usize,
) -> Restarted<O> {
    let free = cx.free.len();
    let mut taken = 0;
    for _ in 0..cx.settings.joint_restarts {
        let (_, fit, (op_j, unknowns)) = &found;
        // (a fit that explains the data but stalled is decided by `settle_stalled`)
        if adequate(fit) {
            break;
        }
        let joint = JointFit {
            operator: op_j,
            data: cx.data,
            unknowns,
            free,
        };
        let estimate: Vec<f64> = fit.estimates.iter().map(|e| e.estimate).collect();
        (cx.stage)(&format!(
            "contact {}: coarse profiles of every contact",
            k + 1
        ));
        let separation = cx.several.min_separation_m;
        let Some(r) = coarse_restart(&joint, &estimate, fit.fit.cost, separation, cx.settings)
        else {
            break;
        };
        let placed: Vec<(f64, f64)> = r.start[free..].chunks(2).map(|c| (c[0], c[1])).collect();
        let (b, pb) = joint_refit(cx, &placed, &r.start[..free], k);
        if !better(&b, fit) {
            break;
        }
        found = (found.0, b, pb);
        taken += 1;
    }
    (found, taken)
}

/// Whether a joint fit's only failure is that it stopped short of convergence, and it explains
/// the data.
fn stalled_but_adequate<P: crate::forward::ModelParameter>(fit: &EstimationReport<P>) -> bool {
    fit.failed()
        && fit
            .issues
            .iter()
            .filter(|i| i.is_failure())
            .all(|i| matches!(i, EstimationIssue::FitNotConverged(_)))
        && adequate(fit)
}

/// A stalled joint fit ([`stalled_but_adequate`]) decided by its contacts' misfit profiles
/// (those of its intervals, [`joint_intervals`]): where no point lies below it by more than a
/// quarter of the interval's ½χ² threshold, its failure is replaced by the warning that it is the profiles' minimum
/// (as a single localization's dense profile decides a stalled best refinement); else every
/// contact is refitted from the lowest point, at most `joint_restarts` times, while that is
/// [`better`]. Returns the fit, its operator and unknowns, and the refits kept.
pub(super) fn settle_stalled<O: ContactOperator>(
    cx: &Context<'_, O>,
    mut fit: EstimationReport<Param<O>>,
    mut placed: (O, Vec<Unknown<Param<O>>>),
    considered: &[(Param<O>, f64)],
    k: usize,
) -> (
    EstimationReport<Param<O>>,
    (O, Vec<Unknown<Param<O>>>),
    usize,
) {
    let free = cx.free.len();
    let mut taken = 0;
    for round in 0..=cx.settings.joint_restarts {
        if !stalled_but_adequate(&fit) {
            break;
        }
        let joint = JointFit {
            operator: &placed.0,
            data: cx.data,
            unknowns: &placed.1,
            free,
        };
        (cx.stage)(&format!(
            "contact {}: misfit profiles of a stalled fit",
            k + 1
        ));
        let Some(start) = lower_profile_point(&joint, &mut fit, considered, cx.settings) else {
            break;
        };
        if round == cx.settings.joint_restarts {
            break;
        }
        let pairs: Vec<(f64, f64)> = start[free..].chunks(2).map(|c| (c[0], c[1])).collect();
        let (b, pb) = joint_refit(cx, &pairs, &start[..free], k);
        if !better(&b, &fit) {
            break;
        }
        (fit, placed) = (b, pb);
        taken += 1;
    }
    (fit, placed, taken)
}

/// The start (every unknown) of the lowest point of a stalled fit's misfit profiles where it
/// lies below the fit by more than a quarter of the interval's ½χ² threshold (at least the
/// noise-floor gain); else None, and the fit's failure
/// replaced by [`EstimationIssue::StalledAtProfileMinimum`].
fn lower_profile_point<O: ContactOperator>(
    joint: &JointFit<'_, O>,
    fit: &mut EstimationReport<Param<O>>,
    considered: &[(Param<O>, f64)],
    settings: &LocalizationSettings,
) -> Option<Vec<f64>> {
    let mut probe = fit.clone();
    let profiles = joint_intervals(joint, &mut probe, considered, settings);
    let points = profiles.iter().map(|p| p.points.len()).sum::<usize>();
    let lowest = profiles
        .iter()
        .flat_map(|p| p.points.iter().map(move |q| (p.contact, q)))
        .filter(|(_, q)| q.fit.cost.is_finite())
        .min_by(|a, b| a.1.fit.cost.total_cmp(&b.1.fit.cost));
    let (contact, point) = lowest?;
    log::debug!(
        "stalled joint fit at cost {:.4}: lowest of {points} profile points {:.4}",
        fit.fit.cost,
        point.fit.cost
    );
    // a point lower by less than a quarter of the interval's ½χ² threshold leaves the estimate
    // inside the interval the profile gives about the lower point
    let z = normal_quantile(settings.confidence_level);
    let s2 = residual_variance(fit.fit.cost, joint.data.residual_count() as f64);
    let margin = (0.125 * z * z * s2).max(settings.noise_floor_gain);
    if point.fit.cost < fit.fit.cost - margin {
        let mut start = point.fit.estimate.clone();
        start.insert(joint.free + 2 * contact, point.position_m);
        return Some(start);
    }
    fit.issues
        .retain(|i| !matches!(i, EstimationIssue::FitNotConverged(_)));
    fit.issues.push(EstimationIssue::StalledAtProfileMinimum {
        status: fit.fit.status.clone(),
        points,
    });
    None
}
