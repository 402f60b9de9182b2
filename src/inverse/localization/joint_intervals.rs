//! The intervals of a joint answer of several contacts ([`super::several`]), made as for one
//! contact ([`super::intervals`]):
//! 1. the consider terms of the calibrated values: each held value off by its σ moves every
//!    estimate of the joint fit by the Gauss–Newton response to that residual change; they
//!    join the fit's HAC sandwich ⊕ model discrepancy;
//! 2. per contact i, the misfit profile of its position with every other unknown (the other
//!    contacts' positions and levels, the nuisance) refitted,
//!    ```text
//!    P_i(x) = min over the rest of ½χ²  with x_i = x,   x on x̂_i ± max(3σ_i, ½ % l)
//!    ```
//!    and its position interval the hull of the Gauss–Newton one and the profile's (the χ²₁
//!    set ± one spacing, moved out by the first-order discrepancy and the consider terms:
//!    [`super::dense::profile_interval`]).

use rayon::prelude::*;

use super::dense::profile_interval;
use super::fits::{interval_solves, residual_variance};
use super::interval::consider_responses;
use super::report::ProfilePoint;
use super::settings::LocalizationSettings;
use crate::forward::{ContactOperator, Unknown};
use crate::inverse::estimation::{normal_quantile, EstimationReport, Interval};
use crate::inverse::fit::fit_output_error;
use crate::inverse::problem::OutputErrorProblem;
use crate::measurement::MeasuredData;

/// The misfit profile of one contact's position in the joint fit.
#[derive(Debug, Clone)]
pub struct JointProfile {
    /// Which contact (its index in the joint fit's unknowns, 0-based).
    pub contact: usize,
    /// Its position in the joint fit [m].
    pub position_m: f64,
    /// The points: the position held, every other unknown refitted from the joint estimate.
    pub points: Vec<ProfilePoint>,
    /// ½χ² of the joint fit.
    pub joint_cost: f64,
    /// The residual variance the profile's threshold is scaled by.
    pub residual_variance: f64,
}

/// The joint fit on `operator` (its contacts placed) to `data`, its unknowns: `free` nuisance,
/// then position and level per contact.
pub(super) struct JointFit<'a, O: ContactOperator> {
    pub(super) operator: &'a O,
    pub(super) data: &'a MeasuredData,
    pub(super) unknowns: &'a [Unknown<O::Parameter>],
    pub(super) free: usize,
}

impl<O: ContactOperator> JointFit<'_, O> {
    /// Its problem with every unknown started at `estimate` (within its bounds).
    pub(super) fn problem_at(&self, estimate: &[f64]) -> OutputErrorProblem<O> {
        let unknowns = super::joint_fit::with_values(self.unknowns, estimate);
        OutputErrorProblem::new(self.operator.clone(), self.data.clone(), unknowns)
    }
}

/// The fit of `problem` (the joint fit's, started at its estimate) with contact `i`'s position
/// held at `x` and every other unknown refitted with `iterations` steps; its estimate lacks
/// that position.
pub(super) fn held_fit<O: ContactOperator>(
    joint: &JointFit<'_, O>,
    problem: &OutputErrorProblem<O>,
    i: usize,
    x: f64,
    iterations: u64,
    settings: &LocalizationSettings,
) -> crate::inverse::fit::FitReport {
    let q = joint.free + 2 * i;
    let mut op = joint.operator.clone();
    op.set_value(op.contact_position(i), x);
    let rest: Vec<Unknown<O::Parameter>> = problem
        .unknowns
        .iter()
        .enumerate()
        .filter(|&(j, _)| j != q)
        .map(|(_, u)| *u)
        .collect();
    let start: Vec<f64> = rest.iter().map(|u| u.initial).collect();
    let held = problem.with_operator(op).with_unknowns(rest);
    fit_output_error(&held, &start, &settings.fit(iterations))
}

/// Adds the consider terms to `fit`'s intervals and replaces each contact's position interval
/// by its hull with the profile's (module docs); returns the profiles.
pub(super) fn joint_intervals<O: ContactOperator>(
    joint: &JointFit<'_, O>,
    fit: &mut EstimationReport<O::Parameter>,
    considered: &[(O::Parameter, f64)],
    settings: &LocalizationSettings,
) -> Vec<JointProfile> {
    let estimate: Vec<f64> = fit.estimates.iter().map(|e| e.estimate).collect();
    let problem = joint.problem_at(&estimate);
    let z = normal_quantile(settings.confidence_level);
    let factor = fit.adequacy.as_ref().map_or(1.0, |a| a.interval_factor());
    if let Ok(shifts) = consider_shifts(&problem, &estimate, considered, settings) {
        for (e, rel) in fit.estimates.iter_mut().zip(shifts) {
            add_consider(&mut e.interval, e.estimate, &rel, factor, z, considered);
        }
    }
    let n = joint.data.residual_count() as f64;
    let s2 = residual_variance(fit.fit.cost, n);
    let count = (estimate.len() - joint.free) / 2;
    let l = joint.operator.length_m();
    let m = settings.zoom_points.max(5);
    let grids: Vec<(usize, f64)> = (0..count)
        .flat_map(|i| {
            let e = &fit.estimates[joint.free + 2 * i];
            let sigma = if e.interval.std.is_finite() {
                e.interval.std
            } else {
                0.0
            };
            let half = (3.0 * sigma).max(0.005 * l);
            (0..m).map(move |k| {
                let x = e.estimate - half + 2.0 * half * k as f64 / (m - 1) as f64;
                (i, x.clamp(1e-3 * l, l))
            })
        })
        .collect();
    let fits: Vec<(usize, ProfilePoint)> = grids
        .par_iter()
        .map(|&(i, x)| {
            let report = held_fit(joint, &problem, i, x, settings.profile_iterations, settings);
            (
                i,
                ProfilePoint {
                    position_m: x,
                    fit: report,
                },
            )
        })
        .collect();
    let mut profiles: Vec<JointProfile> = (0..count)
        .map(|i| JointProfile {
            contact: i,
            position_m: estimate[joint.free + 2 * i],
            points: fits
                .iter()
                .filter(|(c, _)| *c == i)
                .map(|(_, p)| p.clone())
                .collect(),
            joint_cost: fit.fit.cost,
            residual_variance: s2,
        })
        .collect();
    for p in &mut profiles {
        let e = &mut fit.estimates[joint.free + 2 * p.contact];
        let p_min = p
            .points
            .iter()
            .map(|q| q.fit.cost)
            .fold(fit.fit.cost, f64::min);
        let (profiled, _) = profile_interval(
            &p.points,
            e.estimate,
            p_min,
            s2,
            &e.interval,
            None,
            settings,
        );
        e.interval = hull(&e.interval, &profiled);
    }
    profiles
}

/// Per unknown, the relative shift of each calibrated value off by its σ (the first-order
/// response of the joint fit to the residual change it makes).
fn consider_shifts<O: ContactOperator>(
    problem: &OutputErrorProblem<O>,
    estimate: &[f64],
    considered: &[(O::Parameter, f64)],
    settings: &LocalizationSettings,
) -> Result<Vec<Vec<f64>>, String> {
    let solves = interval_solves(problem, estimate, None, considered, false);
    let Some(jac_ext) = solves.consider_jacobian? else {
        return Ok(vec![Vec::new(); estimate.len()]);
    };
    let (_, jac) = problem
        .residuals_and_jacobian(&problem.encode(estimate))
        .map_err(|e| e.to_string())?;
    let responses = consider_responses(&jac, &jac_ext, considered, settings.eigenvalue_cut)?;
    Ok((0..estimate.len())
        .map(|q| responses.iter().map(|c| c[q]).collect())
        .collect())
}

/// `interval` (of `estimate`) with the relative consider shifts `rel` (scaled by the adequacy
/// `factor`) added in quadrature, and listed in its parts.
fn add_consider<P: crate::forward::ModelParameter>(
    interval: &mut Interval,
    estimate: f64,
    rel: &[f64],
    factor: f64,
    z: f64,
    considered: &[(P, f64)],
) {
    if !interval.std.is_finite() || rel.is_empty() {
        return;
    }
    let mut parts = interval.parts.clone();
    let mut relative = vec![interval.std / estimate];
    for (c, (param, _)) in rel.iter().zip(considered) {
        relative.push(factor * c);
        parts
            .consider
            .push((param.name().to_string(), estimate * c));
    }
    *interval = Interval::from_relative(estimate, &relative, z, parts);
}

/// The smallest interval holding both (the first's parts, the larger std).
fn hull(a: &Interval, b: &Interval) -> Interval {
    if !a.std.is_finite() {
        return b.clone();
    }
    Interval {
        std: a.std.max(b.std),
        low: a.low.min(b.low),
        high: a.high.max(b.high),
        parts: a.parts.clone(),
    }
}
