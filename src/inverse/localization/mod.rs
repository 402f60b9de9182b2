//! Inverse problem II as a library function: where along the shaft does a rubbing contact sit,
//! seen from the drive side only.
//!
//! ```text
//! (contact operator, data, nuisance unknowns, calibration, settings) → LocalizationReport
//! ```
//! In this order:
//! 0. optional calibration on a contact-free run of the same protocol: every nuisance unknown
//!    fitted; the `held` ones are then fixed, their σ carried into the intervals as a consider
//!    covariance;
//! 1. the contact-free fit (the null hypothesis);
//! 2. the convex screening ([`screening`]) on a grid of candidate positions; its linear profile
//!    gives the shortlist and a start level per candidate (or, [`ScreeningMode::HeldFits`], a
//!    held fit at every candidate: the misfit profile on the grid);
//! 3. for each shortlisted start, plus the best candidate of each shaft segment (the local
//!    speed, and so the misfit, has a kink at each concentrated inertia, which a fit rarely
//!    crosses), in parallel: a fit with x_c held (level and nuisance), then a free fit for the
//!    starts whose held fit comes within `keep_fraction` of the best one's gain;
//! 4. the misfit profile (x_c held at each point, level and nuisance refitted); a profile point
//!    clearly below the best refinement restarts the refinement from there; where the best
//!    refinement passes the detection test of step 5: optionally a dense profile about the
//!    best (`zoom_points`; always, or `zoom_when` it stalled or its σ(x_c) is resolvable on the
//!    profile; over the window or out to the χ²₁ threshold, `zoom_extent`): its lowest
//!    converged point below the best refinement becomes the estimate, and it gives the
//!    position interval (profile likelihood); then a best refinement still short of
//!    convergence is refined once more at tighter tolerances (`stalled_rtol_factor`), which
//!    the rest of the run keeps (the dense profile is computed again with them). That retry
//!    runs beside the profile, from the best refinement of step 3, and once taken is followed
//!    there by its interval's solves (the finer reference, the consider sensitivities; step 5);
//!    both are used where that refinement is still the best when 4b and step 5 come;
//! 5. a likelihood-ratio test against the contact-free fit (χ²(2) at the false-alarm
//!    probability, residual variance scaled), and intervals = HAC sandwich ⊕ model
//!    discrepancy (a finer reference operator) ⊕ consider terms of the calibrated values.

pub mod report;
pub mod screening;
pub mod settings;

use rayon::prelude::*;

pub use report::*;
pub use screening::{local_minima, screen, Screening};
pub use settings::{LocalizationSettings, ScreeningMode, ZoomExtent, ZoomWhen};

use super::estimation::{normal_quantile, Interval, IntervalParts};
use super::fit::{fit_output_error, FitReport};
use super::problem::{OutputErrorProblem, SolveCounts};
use super::uncertainty::{first_order_shift, gauss_newton_uncertainty};
use crate::forward::{ContactOperator, ModelParameter, Unknown};
use crate::measurement::MeasuredData;

/// A contact-free run of the same protocol and the nuisance parameters it fixes.
#[derive(Debug, Clone)]
pub struct Calibration<P> {
    /// The contact-free data.
    pub data: MeasuredData,
    /// The nuisance unknowns held at their calibrated values in the localization.
    pub held: Vec<P>,
}

/// The operator's convex start of the problem's unknowns (`rounds` rounds, each linearized at
/// the previous), or their initial values where it has none or it fails.
fn convex_start<O: ContactOperator>(problem: &OutputErrorProblem<O>, rounds: usize) -> Vec<f64> {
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

fn fit_at_position<O: ContactOperator>(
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

fn refine<O: ContactOperator>(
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
fn refine_again<O: ContactOperator>(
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
struct Retried<O: ContactOperator> {
    record: ToleranceRetry,
    again: Refinement<O::Parameter>,
    tight: O,
}

/// `best` refined once more from where it stopped, on `contact_op` with its tolerances scaled
/// by `stalled_rtol_factor`; None where there is no such retry (factor 1, or an operator
/// without an adaptive integrator). Taken if it converged or ended lower.
fn retry_at_tighter_tolerances<O: ContactOperator>(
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
struct Speculative<O: ContactOperator> {
    stalled_estimate: Vec<f64>,
    retried: Retried<O>,
    solves: Option<IntervalSolves>,
    /// Its wall time [s].
    seconds: f64,
}

/// The solves of a refinement's interval besides its own sensitivities (which its fit kept):
/// the finer reference's residuals at the estimate (the model discrepancy), the estimator's
/// sensitivities to the calibrated values alone (the consider covariance) and, if asked, the
/// predicted signals (the recording's).
struct IntervalSolves {
    /// The refinement's estimate (SI) they were solved at.
    estimate: Vec<f64>,
    reference_residuals: Option<Vec<f64>>,
    consider_jacobian: Result<Option<Vec<Vec<f64>>>, String>,
    prediction: Option<Vec<Vec<f64>>>,
}

/// [`IntervalSolves`] at `estimate` on `problem` (a refinement's, [`refinement_problem`]): the
/// three solves side by side.
fn interval_solves<O: ContactOperator>(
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
fn residual_variance(cost: f64, residuals: f64) -> f64 {
    (2.0 * cost / residuals).max(1.0)
}

/// s² of a contact fit of cost `cost` and its likelihood-ratio statistic against the
/// contact-free fit, 2 (no_contact − cost) / s² (compared with the χ²(2) detection threshold).
fn detection_statistic(no_contact_cost: f64, cost: f64, residuals: f64) -> (f64, f64) {
    let s2 = residual_variance(cost, residuals);
    (s2, 2.0 * (no_contact_cost - cost) / s2)
}

/// Sets the starts of the unknowns after x_c (`unknowns[1..]`) to a held fit's `estimate`,
/// within their bounds.
fn start_held_fit_from<P>(unknowns: &mut [Unknown<P>], estimate: &[f64]) {
    for (u, v) in unknowns[1..].iter_mut().zip(estimate) {
        u.initial = v.clamp(u.lower, u.upper);
    }
}

/// Replaces the best (first) refinement and keeps them sorted by cost.
fn replace_best<P>(refined: &mut [Refinement<P>], replacement: Refinement<P>) {
    refined[0] = replacement;
    refined.sort_by(|a, b| a.fit.cost.total_cmp(&b.fit.cost));
}

/// Runs the localization (see the module docs). `operator` carries no contact; `reference`
/// (finer, no contact) gives the model-discrepancy term. `stage` is told each stage's name.
pub fn localize<O: ContactOperator>(
    operator: &O,
    reference: Option<&O>,
    data: MeasuredData,
    nuisance: Vec<Unknown<O::Parameter>>,
    calibration: Option<Calibration<O::Parameter>>,
    settings: &LocalizationSettings,
    stage: &(dyn Fn(&str) + Sync),
) -> LocalizationReport<O::Parameter> {
    crate::numerics::sequential_kernels();
    let started = std::time::Instant::now();
    let l = operator.length_m();
    let mut issues = Vec::new();
    let mut op = operator.clone();
    let mut nuisance = nuisance;
    let mut considered: Vec<(O::Parameter, f64)> = Vec::new();
    let root = OutputErrorProblem::new(op.clone(), data.clone(), nuisance.clone());
    // 0. calibration on the contact-free run
    let mut calibration_report = None;
    if let Some(cal) = &calibration {
        stage("calibration on the contact-free run");
        let problem = root.with_data(cal.data.clone());
        let start = convex_start(&problem, settings.convex_rounds);
        let fit = fit_output_error(
            &problem,
            &start,
            &settings.fit(settings.calibration_iterations),
        );
        let theta = problem.encode(&fit.estimate);
        let rel = problem
            .residuals_and_jacobian(&theta)
            .map_err(|e| e.to_string())
            .and_then(|(r, jac)| {
                let lengths = problem.data.channel_lengths();
                let unc = gauss_newton_uncertainty(&r, &jac, &lengths, settings.eigenvalue_cut)
                    .map_err(|e| e.to_string())?;
                let shift = match reference {
                    Some(reference) => {
                        let r_ref = problem.with_operator(reference.clone()).residuals(&theta);
                        let delta: Vec<f64> = r_ref.iter().zip(&r).map(|(a, b)| a - b).collect();
                        first_order_shift(&jac, &delta, settings.eigenvalue_cut)
                            .map_err(|e| e.to_string())?
                    }
                    None => vec![0.0; nuisance.len()],
                };
                Ok((0..nuisance.len())
                    .map(|k| unc.honest_std[k].hypot(shift[k]))
                    .collect::<Vec<f64>>())
            });
        let rel = match rel {
            Ok(v) if v.iter().all(|x| x.is_finite()) => v,
            Ok(_) => {
                issues.push(LocalizationIssue::StageFailed {
                    stage: "calibration",
                    reason: "non-finite calibration uncertainty".into(),
                });
                vec![f64::NAN; nuisance.len()]
            }
            Err(reason) => {
                issues.push(LocalizationIssue::StageFailed {
                    stage: "calibration",
                    reason,
                });
                vec![f64::NAN; nuisance.len()]
            }
        };
        if !fit.status.is_converged() {
            issues.push(LocalizationIssue::StageFailed {
                stage: "calibration",
                reason: format!("the fit did not converge: {}", fit.status),
            });
        }
        let mut values = Vec::new();
        for (k, u) in nuisance.iter().enumerate() {
            let held = cal.held.contains(&u.parameter);
            values.push(CalibratedValue {
                parameter: u.parameter,
                value: fit.estimate[k],
                std: fit.estimate[k] * rel[k],
                held,
            });
            if held {
                op.set_value(u.parameter, fit.estimate[k]);
                considered.push((u.parameter, rel[k]));
            }
        }
        nuisance = nuisance
            .iter()
            .zip(&fit.estimate)
            .filter(|(u, _)| !cal.held.contains(&u.parameter))
            .map(|(u, v)| Unknown { initial: *v, ..*u })
            .collect();
        calibration_report = Some(CalibrationReport { fit, values });
    }
    let base = root
        .with_operator(op.clone())
        .with_unknowns(nuisance.clone());
    // 1. the contact-free fit
    stage("contact-free fit");
    // without a calibration the contact-free fit starts from the convex estimate
    let nuisance0: Vec<f64> = if calibration.is_some() {
        nuisance.iter().map(|u| u.initial).collect()
    } else {
        convex_start(&base, settings.convex_rounds)
    };
    let (null_fit, nuisance_fit, no_contact_cost) = if nuisance.is_empty() {
        let r = base.residuals(&[]);
        (None, vec![], 0.5 * r.iter().map(|v| v * v).sum::<f64>())
    } else {
        let fit = fit_output_error(&base, &nuisance0, &settings.fit(settings.null_iterations));
        let (e, c) = (fit.estimate.clone(), fit.cost);
        (Some(fit), e, c)
    };
    if !no_contact_cost.is_finite() {
        issues.push(LocalizationIssue::StageFailed {
            stage: "contact-free fit",
            reason: null_fit
                .as_ref()
                .map_or("the forward solve failed".to_string(), |f| {
                    f.status.to_string()
                }),
        });
    }
    let null_prediction = base.predict_plain(&nuisance_fit).ok();
    let nuisance_after: Vec<Unknown<O::Parameter>> = nuisance
        .iter()
        .zip(&nuisance_fit)
        .map(|(u, v)| Unknown { initial: *v, ..*u })
        .collect();
    let t_null = started.elapsed().as_secs_f64();
    // 2. convex screening about the contact-free trajectory
    stage("convex screening");
    let positions: Vec<f64> = (0..settings.candidates)
        .map(|j| {
            l * (settings.range[0]
                + (settings.range[1] - settings.range[0]) * j as f64
                    / (settings.candidates - 1) as f64)
        })
        .collect();
    let mut report = LocalizationReport {
        calibration: calibration_report,
        nuisance: nuisance_after,
        null_fit,
        no_contact_cost,
        screening: None,
        shortlist: vec![],
        held: vec![],
        refinements: vec![],
        profile: vec![],
        zoom: vec![],
        restarts_m: vec![],
        widened_at_variance: None,
        tolerance_retry: None,
        detection: None,
        contacts: vec![],
        interval_notes: vec![],
        best_prediction: None,
        null_prediction,
        issues: vec![],
        counts: SolveCounts::default(),
        seconds: StageSeconds {
            null: t_null,
            ..Default::default()
        },
        length_m: l,
    };
    let held_screening = settings.screening == ScreeningMode::HeldFits;
    let screening = if no_contact_cost.is_finite() && !held_screening {
        match screen(&base, &nuisance_fit, &positions, settings.level_max_n_m) {
            Ok(s) => Some(s),
            Err(e) => {
                issues.push(LocalizationIssue::StageFailed {
                    stage: "contact screening",
                    reason: e.to_string(),
                });
                None
            }
        }
    } else {
        None
    };
    let t_screen = started.elapsed().as_secs_f64();
    report.seconds.screening = t_screen - t_null;
    if screening.is_none() && !(held_screening && no_contact_cost.is_finite()) {
        report.issues = issues;
        report.counts = base.pipeline_counts();
        return report;
    }
    if let Some(Err(e)) = screening.as_ref().map(|s| &s.convex) {
        issues.push(LocalizationIssue::ScreeningProgramFailed(e.to_string()));
    }
    let mut shortlist: Vec<usize> = match &screening {
        Some(screening) => local_minima(&screening.linear_profile)
            .into_iter()
            .filter(|&j| screening.linear_profile[j] < screening.no_contact_cost)
            .take(settings.shortlist)
            .collect(),
        None => (0..positions.len()).collect(),
    };
    // the best candidate of each shaft segment is always a start too
    let mut bounds = vec![f64::NEG_INFINITY];
    bounds.extend(op.kinks_m());
    bounds.push(f64::INFINITY);
    for seg in bounds.windows(2) {
        let Some(screening) = &screening else {
            break;
        };
        let best = (0..positions.len())
            .filter(|&j| positions[j] > seg[0] && positions[j] < seg[1])
            .filter(|&j| screening.linear_profile[j] < screening.no_contact_cost)
            .min_by(|&a, &b| screening.linear_profile[a].total_cmp(&screening.linear_profile[b]));
        if let Some(j) = best {
            if !shortlist.contains(&j) {
                shortlist.push(j);
            }
        }
    }
    // 3. refinement from each shortlisted position (in parallel)
    stage("refinement");
    let mut contact_op = op.clone();
    contact_op.add_contact(positions[0], 0.01);
    let k_contact = contact_op.contact_count() - 1;
    let mut unknowns = vec![
        Unknown {
            parameter: contact_op.contact_position(k_contact),
            initial: positions[0],
            lower: l * settings.range[0].min(0.01),
            upper: l * settings.range[1].max(0.99),
        },
        Unknown {
            parameter: contact_op.contact_level(k_contact),
            initial: 0.01,
            lower: settings.level_min_n_m,
            upper: settings.level_max_n_m,
        },
    ];
    unknowns.extend(report.nuisance.iter().copied());
    let start_range = (
        settings.start_level_min_n_m,
        settings.level_max_n_m * settings.start_level_max_fraction,
    );
    let start_level = |j: usize| match &screening {
        Some(s) => s.single_levels_n_m[j].clamp(start_range.0, start_range.1),
        None => (start_range.0 * start_range.1).sqrt(),
    };
    // (a) level and nuisance with x_c held at each shortlisted candidate
    let held_fit = |j: usize| {
        let mut u = unknowns.clone();
        u[1].initial = start_level(j);
        let fit = fit_at_position(
            &base,
            &contact_op,
            &u,
            positions[j],
            settings,
            settings.held_iterations,
        );
        (j, u[1].initial, fit)
    };
    let held: Vec<(usize, f64, FitReport)> = shortlist.par_iter().map(|&j| held_fit(j)).collect();
    // (b) everything free from the held fits within `keep_fraction` of the best one's gain
    let best_held = held.iter().map(|h| h.2.cost).fold(f64::INFINITY, f64::min);
    let keep = best_held + settings.keep_fraction * (no_contact_cost - best_held).max(0.0);
    // with held-fit screening, the best `shortlist` of them (the held fits are the screening)
    let mut kept: Vec<&(usize, f64, FitReport)> =
        held.iter().filter(|h| h.2.cost <= keep).collect();
    if held_screening {
        kept.sort_by(|a, b| a.2.cost.total_cmp(&b.2.cost));
        kept.truncate(settings.shortlist);
    }
    let kept_positions: Vec<usize> = kept.iter().map(|h| h.0).collect();
    let mut refined: Vec<Refinement<O::Parameter>> = kept
        .par_iter()
        .map(|(j, _, fit)| {
            refine(
                &base,
                &contact_op,
                &unknowns,
                positions[*j],
                &fit.estimate,
                settings,
            )
        })
        .collect();
    let mut held = held;
    // lack of fit: the shortlist of the linearized screening can miss a strong contact (its
    // trajectory is far from the contact-free one); then every other candidate gets a held fit.
    // The best fit so far is the contact-free one where nothing was refined (no candidate of
    // the screening gained over it: contact-free data, which the contact-free fit explains)
    let m_residuals = data.residual_count() as f64;
    let best_refined = refined
        .iter()
        .map(|r| r.fit.cost)
        .fold(f64::INFINITY, f64::min);
    let variance_ratio = 2.0 * best_refined.min(no_contact_cost) / m_residuals;
    if let (Some(screening), true) = (&screening, variance_ratio > settings.lack_of_fit_ratio) {
        report.widened_at_variance = Some(variance_ratio);
        let others: Vec<usize> = (0..positions.len())
            .filter(|j| !shortlist.contains(j))
            .filter(|&j| screening.linear_profile[j].is_finite())
            .collect();
        let more: Vec<(usize, f64, FitReport)> = others.par_iter().map(|&j| held_fit(j)).collect();
        let best_more = more.iter().map(|h| h.2.cost).fold(f64::INFINITY, f64::min);
        let keep_more = best_more + settings.keep_fraction * (no_contact_cost - best_more).max(0.0);
        let mut extra: Vec<Refinement<O::Parameter>> = more
            .par_iter()
            .filter(|h| h.2.cost <= keep_more && h.2.cost < best_refined)
            .map(|(j, _, fit)| {
                refine(
                    &base,
                    &contact_op,
                    &unknowns,
                    positions[*j],
                    &fit.estimate,
                    settings,
                )
            })
            .collect();
        refined.append(&mut extra);
        held.extend(more);
    }
    report.held = held
        .into_iter()
        .map(|(j, level, fit)| HeldFit {
            position_m: positions[j],
            start_level_n_m: level,
            refined: kept_positions.contains(&j),
            fit,
        })
        .collect();
    let t_refine = started.elapsed().as_secs_f64();
    report.seconds.refinement = t_refine - t_screen;
    refined.sort_by(|a, b| a.fit.cost.total_cmp(&b.fit.cost));
    // 4. the misfit profile, from the best solution. Beside it, a best refinement that stopped
    // short of convergence gets its retry at tighter tolerances (4b) and, where the retry is
    // taken, the solves of its interval (step 5); 4b and step 5 use them if the best is still
    // that refinement when they come (the profile and the dense profile seldom replace it, and
    // the retry's solves follow one another, so they would otherwise leave a core idle)
    stage("misfit profile");
    let m_total = data.residual_count() as f64;
    // 4a and 4b refine the position of a detected contact: on data the best refinement does not
    // tell from the contact-free fit (the likelihood-ratio test of step 5) they are skipped
    let passes_detection = |r: &Refinement<O::Parameter>| {
        detection_statistic(no_contact_cost, r.fit.cost, m_total).1 > settings.detection_threshold()
    };
    let stalled =
        |r: &Refinement<O::Parameter>| !r.fit.status.is_converged() && passes_detection(r);
    // the finer reference with the calibrated values (the model discrepancy of every interval);
    // it keeps its tolerances when the estimator's are tightened (4b): its residuals at rtol
    // 1e-6 and 1e-8 differ by ½χ² 0.009 where its contact node chatters (contact at 1.758 m,
    // 20 fixed nodes, 4 V clamp test), against 47 between it and the 12-node estimator there
    let reference_without_contact = reference.map(|r| {
        let mut r = r.clone();
        for (param, _) in &considered {
            r.set_value(*param, op.value(*param));
        }
        r
    });
    let profile = || {
        let best = refined.first()?;
        let px: Vec<f64> = if held_screening {
            report.held.iter().map(|h| h.position_m).collect()
        } else {
            (0..settings.profile_points)
                .map(|k| {
                    l * (settings.range[0]
                        + (settings.range[1] - settings.range[0]) * k as f64
                            / (settings.profile_points - 1) as f64)
                })
                .collect()
        };
        let u = best.unknowns_at_estimate();
        let points: Vec<ProfilePoint> = if held_screening {
            report
                .held
                .iter()
                .map(|h| ProfilePoint {
                    position_m: h.position_m,
                    fit: h.fit.clone(),
                })
                .collect()
        } else {
            px.par_iter()
                .map(|&x| ProfilePoint {
                    position_m: x,
                    fit: fit_at_position(
                        &base,
                        &contact_op,
                        &u,
                        x,
                        settings,
                        settings.profile_iterations,
                    ),
                })
                .collect()
        };
        let pm: Vec<f64> = points.iter().map(|p| p.fit.cost).collect();
        // a profile point clearly below the best refinement is a minimum the shortlist missed
        let s2 = residual_variance(best.fit.cost, m_total);
        let mut restarts: Vec<(f64, Vec<f64>)> = Vec::new();
        for k in local_minima(&pm) {
            if pm[k] < best.fit.cost - settings.misfit_margin * s2
                && restarts.len() < settings.shortlist
            {
                restarts.push((px[k], points[k].fit.estimate.clone()));
            }
        }
        let more: Vec<Refinement<O::Parameter>> = restarts
            .par_iter()
            .map(|(x, held)| refine(&base, &contact_op, &unknowns, *x, held, settings))
            .collect();
        Some((
            points,
            restarts.iter().map(|r| r.0).collect::<Vec<f64>>(),
            more,
        ))
    };
    let speculate = || {
        let best = refined.first().filter(|b| stalled(b))?;
        let began = std::time::Instant::now();
        let retried = retry_at_tighter_tolerances(&base, &contact_op, best, settings)?;
        let solves = retried.record.accepted.then(|| {
            interval_solves(
                &refinement_problem(&base, &retried.tight, &retried.again),
                &retried.again.fit.estimate,
                reference_without_contact.as_ref(),
                &considered,
                true,
            )
        });
        Some(Speculative {
            stalled_estimate: best.fit.estimate.clone(),
            retried,
            solves,
            seconds: began.elapsed().as_secs_f64(),
        })
    };
    // (the retry first: its solves follow one another, and the profile's run on the other core)
    let (mut speculative, profiled) = rayon::join(speculate, profile);
    report.seconds.retry_beside_profile = speculative.as_ref().map_or(0.0, |s| s.seconds);
    if let Some((points, restarts_m, more)) = profiled {
        if !more.is_empty() {
            report.restarts_m = restarts_m;
            refined.extend(more);
            refined.sort_by(|a, b| a.fit.cost.total_cmp(&b.fit.cost));
        }
        report.profile = points;
    }
    // 4a. the dense profile about the best refinement, and beside it the finer reference's
    // profile minimum there; a best free refinement still short of convergence (stalled
    // between kinks) gets one more round from where it stopped. The zoom decision's
    // sensitivity solve is kept for the best refinement's interval.
    let mut best_at: Option<AtEstimate> = None;
    let mut reference_minimum_m: Option<f64> = None;
    let spacing = settings.zoom_spacing_m(l);
    let zoom =
        |best: &Refinement<O::Parameter>, contact_op: &O, reference_without_contact: Option<&O>| {
            rayon::join(
                || dense_profile(&base, contact_op, best, settings, l),
                || {
                    reference_without_contact.map(|r| {
                        best.fit.estimate[0]
                            + reference_profile_shift(&base, r, best, spacing, settings)
                    })
                },
            )
        };
    if settings.zoom_points >= 3 {
        if let Some(best) = refined
            .first()
            .filter(|b| passes_detection(b))
            .filter(|b| {
                let std = if settings.zoom_when == ZoomWhen::Resolvable {
                    best_at = at_estimate(&base, &contact_op, b, settings).ok();
                    best_at
                        .as_ref()
                        .map(|at| b.fit.estimate[0] * at.unc.honest_std[0])
                } else {
                    None
                };
                settings.zoom_when.wants_zoom(&b.fit.status, std, spacing)
            })
            .cloned()
        {
            let lower = keep_dense_profile(
                zoom(&best, &contact_op, reference_without_contact.as_ref()),
                &mut refined,
                &mut report.zoom,
                &mut reference_minimum_m,
            );
            if !lower && !best.fit.status.is_converged() {
                let again = refine_again(&base, &contact_op, &best, settings);
                if again.fit.cost.is_finite() && again.fit.cost <= best.fit.cost {
                    replace_best(&mut refined, again);
                }
            }
        }
    }
    // 4b. a best refinement still short of convergence: once more from where it stopped at
    // tighter tolerances, which the rest of the run keeps if it is taken (the dense profile,
    // if there was one, is computed again with them, so that its misfits and the estimate's
    // are alike); the retry beside the profile (step 4) if it was of this refinement
    let mut kept_solves: Option<IntervalSolves> = None;
    if let Some(best) = refined.first().filter(|b| stalled(b)).cloned() {
        let ahead = speculative.take().filter(|s| {
            s.stalled_estimate == best.fit.estimate
                && s.retried.record.stalled_cost == best.fit.cost
        });
        let retried = match ahead {
            Some(s) => {
                kept_solves = s.solves;
                Some(s.retried)
            }
            None => {
                stage("refinement at tighter tolerances");
                retry_at_tighter_tolerances(&base, &contact_op, &best, settings)
            }
        };
        if let Some(Retried {
            record,
            again,
            tight,
        }) = retried
        {
            let accepted = record.accepted;
            report.tolerance_retry = Some(record);
            if accepted {
                replace_best(&mut refined, again);
                contact_op = tight;
                best_at = None;
                if !report.zoom.is_empty() {
                    let best = refined[0].clone();
                    keep_dense_profile(
                        zoom(&best, &contact_op, reference_without_contact.as_ref()),
                        &mut refined,
                        &mut report.zoom,
                        &mut reference_minimum_m,
                    );
                }
            }
        }
    }
    // 4c. a best refinement still not converged (after 4a and 4b): the dense profile about
    // it, drawn here if it was not. Where no point of it is lower on either side, x_c is the
    // profile's minimum at its spacing and the position interval is the profile's (step 5): a
    // warning; otherwise the run fails
    let mut profile_minimum = false;
    if settings.zoom_points >= 3 {
        if let Some(best) = refined
            .first()
            .filter(|b| !b.fit.status.is_converged() && passes_detection(b))
            .cloned()
        {
            if report.zoom.is_empty() {
                stage("dense profile about a refinement that did not converge");
                keep_dense_profile(
                    zoom(&best, &contact_op, reference_without_contact.as_ref()),
                    &mut refined,
                    &mut report.zoom,
                    &mut reference_minimum_m,
                );
                best_at = None;
            }
            profile_minimum = is_dense_profile_minimum(&refined[0], &report.zoom);
        }
    }
    let t_profile = started.elapsed().as_secs_f64();
    report.seconds.profile = t_profile - t_refine;
    // distinct minima (positions more than `minima_separation` l apart)
    let mut minima: Vec<usize> = Vec::new();
    for (i, r) in refined.iter().enumerate() {
        if minima.iter().all(|&m| {
            (refined[m].fit.estimate[0] - r.fit.estimate[0]).abs() > settings.minima_separation * l
        }) {
            minima.push(i);
        }
    }
    // 5. detection against the contact-free fit (residual variance scaled)
    stage("detection test and intervals");
    // the best refinement's predicted signals (for the recording), beside the intervals
    let best_problem = refined.first().map(|best| {
        (
            refinement_problem(&base, &contact_op, best),
            best.fit.estimate.clone(),
        )
    });
    // (the retry's solves beside the profile, if they are at the best's estimate)
    let (mut ahead_solves, ahead_prediction) = match kept_solves {
        Some(mut s)
            if refined
                .first()
                .is_some_and(|b| b.fit.estimate == s.estimate) =>
        {
            let prediction = s.prediction.take();
            (Some(s), prediction)
        }
        _ => (None, None),
    };
    let predict_best = || {
        ahead_prediction.or_else(|| {
            best_problem
                .as_ref()
                .and_then(|(problem, estimate)| problem.predict_plain(estimate).ok())
        })
    };
    let intervals = || {
        if let Some(best) = refined.first() {
            let best_cost = best.fit.cost;
            let (s2, statistic) = detection_statistic(no_contact_cost, best_cost, m_total);
            let threshold = settings.detection_threshold();
            let detected = statistic > threshold;
            report.detection = Some(Detection {
                no_contact_cost,
                best_cost,
                residual_variance: s2,
                statistic,
                threshold,
                detected,
            });
            if detected && !best.fit.status.is_converged() && profile_minimum {
                issues.push(LocalizationIssue::DenseProfileMinimum {
                    status: best.fit.status.clone(),
                    position_m: best.fit.estimate[0],
                    spacing_m: spacing,
                    points: report.zoom.len(),
                });
            } else if detected && !best.fit.status.is_converged() {
                issues.push(LocalizationIssue::BestNotConverged {
                    status: best.fit.status.clone(),
                    position_m: best.fit.estimate[0],
                    level_n_m: best.fit.estimate[1],
                    cost: best.fit.cost,
                    iterations: best.fit.iteration_count(),
                });
            }
            if detected {
                let z = normal_quantile(settings.confidence_level);
                for (rank, &i) in minima.iter().enumerate() {
                    let fit = &refined[i].fit;
                    if fit.cost > best_cost + settings.misfit_margin * s2 {
                        continue;
                    }
                    // the zoom decision's solve, if it was at this refinement's estimate
                    let kept = best_at.take_if(|at| at.estimate == fit.estimate);
                    let solved = ahead_solves.take_if(|s| s.estimate == fit.estimate);
                    match contact_interval(
                        kept,
                        solved,
                        &base,
                        &contact_op,
                        &refined[i],
                        reference_without_contact.as_ref(),
                        &considered,
                        settings,
                        z,
                    ) {
                        Ok((mut position, level, mut note)) => {
                            if rank == 0 && !report.zoom.is_empty() {
                                let p_min = report
                                    .zoom
                                    .iter()
                                    .map(|p| p.fit.cost)
                                    .fold(best_cost, f64::min);
                                let reference_shift =
                                    reference_minimum_m.map(|x| x - refined[i].fit.estimate[0]);
                                let (interval, words) = profile_interval(
                                    &report.zoom,
                                    refined[i].fit.estimate[0],
                                    p_min,
                                    s2,
                                    &position,
                                    reference_shift,
                                    settings,
                                );
                                position = interval;
                                note += &words;
                            }
                            report.interval_notes.push(note);
                            report.contacts.push(ContactEstimate {
                                rank: rank + 1,
                                position_m: fit.estimate[0],
                                position,
                                level_n_m: fit.estimate[1],
                                level,
                                misfit: fit.cost,
                                refinement: i,
                            });
                            if rank > 0 {
                                issues.push(LocalizationIssue::Ambiguous {
                                    position_m: fit.estimate[0],
                                    cost: fit.cost,
                                    best_cost,
                                });
                            }
                        }
                        Err(reason) => issues.push(LocalizationIssue::StageFailed {
                            stage: "contact interval",
                            reason,
                        }),
                    }
                }
            }
        }
    };
    report.best_prediction = rayon::join(intervals, predict_best).1;
    report.seconds.uncertainty = started.elapsed().as_secs_f64() - t_profile;
    report.screening = screening;
    report.shortlist = shortlist;
    report.refinements = refined;
    report.issues = issues;
    report.counts = base.pipeline_counts();
    report
}

/// A dense profile's result kept: its points as the report's, the finer reference's profile
/// minimum, and the refinement from a lower point of it first among the refinements. Whether
/// there was such a refinement.
fn keep_dense_profile<P>(
    ((points, lowest), minimum): DenseProfileResult<P>,
    refined: &mut Vec<Refinement<P>>,
    zoom: &mut Vec<ProfilePoint>,
    reference_minimum_m: &mut Option<f64>,
) -> bool {
    *reference_minimum_m = minimum;
    *zoom = points;
    let lower = lowest.is_some();
    if let Some(r) = lowest {
        refined.insert(0, r);
    }
    lower
}

/// The dense profile with its lower refinement, if any, and the finer reference's minimum.
type DenseProfileResult<P> = ((Vec<ProfilePoint>, Option<Refinement<P>>), Option<f64>);

/// Whether a refinement that did not converge is the minimum of the dense profile about it:
/// a finite point on each side of its x_c, and no point with a lower ½χ².
fn is_dense_profile_minimum<P>(best: &Refinement<P>, zoom: &[ProfilePoint]) -> bool {
    let x = best.fit.estimate[0];
    let finite = |p: &&ProfilePoint| p.fit.cost.is_finite();
    zoom.iter().filter(finite).any(|p| p.position_m < x)
        && zoom.iter().filter(finite).any(|p| p.position_m > x)
        && zoom.iter().all(|p| !(p.fit.cost < best.fit.cost))
}

/// The dense profile about `best` (see `LocalizationSettings::zoom_points`) and, if its lowest
/// converged point lies below `best`, that point as a refinement. With [`ZoomExtent::Window`]
/// every point of the window is fitted; with [`ZoomExtent::Threshold`] the profile walks out
/// from x̂ one spacing per round on both sides (the two fits in parallel), and a side stops at
/// the window's edge or at the first point that is past the χ²₁ threshold above the lowest
/// point so far and not lower than its neighbour towards x̂: there the profile has left the
/// interval and rises, so the rest of the window cannot join it (x̂ itself is `best`).
fn dense_profile<O: ContactOperator>(
    base: &OutputErrorProblem<O>,
    contact_op: &O,
    best: &Refinement<O::Parameter>,
    settings: &LocalizationSettings,
    l: f64,
) -> (Vec<ProfilePoint>, Option<Refinement<O::Parameter>>) {
    let x0 = best.fit.estimate[0];
    let (lo, hi) = (best.unknowns[0].lower, best.unknowns[0].upper);
    let spacing = settings.zoom_spacing_m(l);
    let u = best.unknowns_at_estimate();
    let fit_from = |u: &[Unknown<O::Parameter>], x: f64| ProfilePoint {
        position_m: x,
        fit: fit_at_position(base, contact_op, u, x, settings, settings.zoom_iterations),
    };
    let fit_at = |x: f64| fit_from(&u, x);
    let points: Vec<ProfilePoint> = match settings.zoom_extent {
        ZoomExtent::Window => {
            let xs: Vec<f64> = (0..settings.zoom_points)
                .map(|k| x0 - settings.zoom_half_width * l + spacing * k as f64)
                .filter(|x| (lo..=hi).contains(x))
                .collect();
            xs.par_iter().map(|&x| fit_at(x)).collect()
        }
        ZoomExtent::Threshold => {
            let q = settings.profile_threshold();
            let s2 = residual_variance(best.fit.cost, base.data.residual_count() as f64);
            // x̂ itself: the best refinement, as a held fit there would find it
            let mut centre = best.fit.clone();
            centre.final_point = None;
            centre.estimate.remove(0);
            for it in &mut centre.iterations {
                it.parameters.remove(0);
            }
            let mut p_min = best.fit.cost;
            let steps = (settings.zoom_points - 1) / 2;
            // per side (−1, +1): the cost of its last point, or None once it stopped, and the
            // start of its next fit (continuation: its last finite estimate)
            let mut last = [Some(best.fit.cost), Some(best.fit.cost)];
            let mut starts = [u.clone(), u.clone()];
            let mut found = vec![ProfilePoint {
                position_m: x0,
                fit: centre,
            }];
            for k in 1..=steps {
                let xs: Vec<(usize, f64)> = [0usize, 1]
                    .into_iter()
                    .filter(|&side| last[side].is_some())
                    .map(|side| (side, x0 + (2.0 * side as f64 - 1.0) * spacing * k as f64))
                    .filter(|(_, x)| (lo..=hi).contains(x))
                    .collect();
                if xs.is_empty() {
                    break;
                }
                let batch: Vec<(usize, ProfilePoint)> = xs
                    .par_iter()
                    .map(|&(side, x)| (side, fit_from(&starts[side], x)))
                    .collect();
                for (_, p) in &batch {
                    if p.fit.cost.is_finite() && p.fit.status.is_converged() {
                        p_min = p_min.min(p.fit.cost);
                    }
                }
                let mut open = [false, false];
                for (side, p) in batch {
                    let c = p.fit.cost;
                    if c.is_finite() {
                        start_held_fit_from(&mut starts[side], &p.fit.estimate);
                    }
                    let rising = !(c < last[side].unwrap_or(f64::INFINITY));
                    let past = !(2.0 * (c - p_min) / s2 <= q);
                    open[side] = !(past && rising);
                    last[side] = Some(c);
                    found.push(p);
                }
                for side in 0..2 {
                    if !open[side] {
                        last[side] = None;
                    }
                }
            }
            found.sort_by(|a, b| a.position_m.total_cmp(&b.position_m));
            found
        }
    };
    let lowest = points
        .iter()
        .filter(|p| p.position_m != x0 || settings.zoom_extent == ZoomExtent::Window)
        .filter(|p| p.fit.cost.is_finite() && p.fit.status.is_converged())
        .min_by(|a, b| a.fit.cost.total_cmp(&b.fit.cost))
        .filter(|p| p.fit.cost < best.fit.cost)
        .map(|p| {
            let x = p.position_m;
            let mut unknowns = u.clone();
            unknowns[0].initial = x;
            for (k, v) in p.fit.estimate.iter().enumerate() {
                unknowns[k + 1].initial = *v;
            }
            let mut fit = p.fit.clone();
            // (a held fit's residuals and Jacobian: no column for x_c)
            fit.final_point = None;
            fit.estimate.insert(0, x);
            for it in &mut fit.iterations {
                it.parameters.insert(0, x);
            }
            Refinement {
                start_position_m: x,
                start_level_n_m: p.fit.estimate[0],
                unknowns,
                fit,
            }
        });
    (points, lowest)
}

/// A refinement at its estimate: the whitened residuals, ∂r/∂θ and the HAC
/// sandwich (the start of its interval).
struct AtEstimate {
    /// The refinement's estimate (SI) it was computed at.
    estimate: Vec<f64>,
    r: Vec<f64>,
    jac: Vec<Vec<f64>>,
    unc: super::uncertainty::Uncertainty,
}

/// The problem of `refinement` on `contact_op`: its unknowns, `base`'s data.
fn refinement_problem<O: ContactOperator>(
    base: &OutputErrorProblem<O>,
    contact_op: &O,
    refinement: &Refinement<O::Parameter>,
) -> OutputErrorProblem<O> {
    base.with_operator(contact_op.clone())
        .with_unknowns(refinement.unknowns.clone())
}

/// [`AtEstimate`] of `refinement` (one sensitivity solve), or why it failed.
fn at_estimate<O: ContactOperator>(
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
fn at_estimate_of<O: ContactOperator>(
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

/// The spacing of a dense profile [m].
fn zoom_spacing(points: &[ProfilePoint]) -> f64 {
    if points.len() > 1 {
        (points[points.len() - 1].position_m - points[0].position_m) / (points.len() - 1) as f64
    } else {
        0.0
    }
}

/// The model discrepancy of the position where the misfit is rough: where the finer reference
/// puts the minimum, from its held fits at x̂ + k s, k = −1, 0, 1, extended to k = ±2 on the
/// side where the lowest of them is an end (the lowest moved to the vertex of the parabola
/// through it and its neighbours where that is convex), minus x̂.
fn reference_profile_shift<O: ContactOperator>(
    base: &OutputErrorProblem<O>,
    reference_without_contact: &O,
    best: &Refinement<O::Parameter>,
    spacing: f64,
    settings: &LocalizationSettings,
) -> f64 {
    let (x, level) = (best.fit.estimate[0], best.fit.estimate[1]);
    let mut reference = reference_without_contact.clone();
    reference.add_contact(x, level);
    let u = best.unknowns_at_estimate();
    let held = |k: f64| {
        fit_at_position(
            base,
            &reference,
            &u,
            x + k * spacing,
            settings,
            settings.zoom_iterations,
        )
        .cost
    };
    let mut offsets = vec![-1.0, 0.0, 1.0];
    let mut c: Vec<f64> = offsets.par_iter().map(|&k| held(k)).collect();
    if !c.iter().all(|v| v.is_finite()) {
        return f64::NAN;
    }
    if c[0] < c[1].min(c[2]) {
        offsets.insert(0, -2.0);
        c.insert(0, held(-2.0));
    } else if c[2] < c[0].min(c[1]) {
        offsets.push(2.0);
        c.push(held(2.0));
    }
    if !c.iter().all(|v| v.is_finite()) {
        return f64::NAN;
    }
    let j = (0..c.len())
        .min_by(|&a, &b| c[a].total_cmp(&c[b]))
        .unwrap_or(0);
    let mut offset = offsets[j] * spacing;
    if j > 0 && j < c.len() - 1 {
        let curvature = c[j - 1] - 2.0 * c[j] + c[j + 1];
        if curvature > 0.0 {
            offset += 0.5 * spacing * (c[j - 1] - c[j + 1]) / curvature;
        }
    }
    offset
}

/// The position interval from the dense profile: the hull of {x : 2(P(x) − P_min)/s² ≤
/// χ²₁(confidence)} (non-converged points are upper bounds of P and count as inside when
/// below the threshold) widened by one spacing, joined with the finer reference's profile
/// minimum ± one spacing where it was computed (else moved out by the first-order discrepancy
/// of the Gauss–Newton interval `local`), its ends moved out by the consider parts.
fn profile_interval(
    points: &[ProfilePoint],
    estimate: f64,
    p_min: f64,
    s2: f64,
    local: &Interval,
    reference_shift: Option<f64>,
    settings: &LocalizationSettings,
) -> (Interval, String) {
    let q = settings.profile_threshold();
    let inside: Vec<usize> = (0..points.len())
        .filter(|&k| 2.0 * (points[k].fit.cost - p_min) / s2 <= q)
        .collect();
    let spacing = zoom_spacing(points);
    let (Some(&first), Some(&last)) = (inside.first(), inside.last()) else {
        return (
            local.clone(),
            "; the dense profile has no point within the threshold (its minimum lies between points): the Gauss–Newton interval is kept".into(),
        );
    };
    let open = first == 0 || last == points.len() - 1;
    // the model discrepancy: where the finer reference puts the minimum (the interval also
    // holds it ± one spacing), else the first-order shift; the consider terms on top
    let widen = local
        .parts
        .consider
        .iter()
        .fold(0.0f64, |a, c| a.hypot(c.1))
        .abs();
    let (mut low, mut high) = (
        points[first].position_m - spacing,
        points[last].position_m + spacing,
    );
    match reference_shift {
        Some(d) if d.is_finite() => {
            let x_ref = estimate + d;
            low = low.min(x_ref - spacing);
            high = high.max(x_ref + spacing);
        }
        _ => {
            low -= local.parts.discrepancy.abs();
            high += local.parts.discrepancy.abs();
        }
    }
    low -= widen;
    high += widen;
    let z = crate::inverse::estimation::normal_quantile(settings.confidence_level);
    let words = format!(
        "; position interval from the dense profile ({} points, spacing {spacing:.3} m): the χ²₁ set {:.3}–{:.3} m ± one spacing, joined with the finer reference's profile minimum ({} m from the estimate; first-order discrepancy {:.3} m) ± one spacing, ± {widen:.3} m of consider terms{}",
        points.len(),
        points[first].position_m,
        points[last].position_m,
        reference_shift.map_or("not computed".to_string(), |d| format!("{d:+.3}")),
        local.parts.discrepancy.abs(),
        if open {
            " — the set reaches the window's edge, so the interval may be wider than shown"
        } else {
            ""
        }
    );
    (
        Interval {
            std: (high - low) / (2.0 * z),
            low,
            high,
            parts: local.parts.clone(),
        },
        words,
    )
}

type ContactInterval = (Interval, Interval, String);

/// The intervals of x_c and T_c0 at a refinement: HAC ⊕ model discrepancy ⊕ consider terms.
/// `kept`: its [`AtEstimate`] if one was computed already; `solved`: its other solves, if
/// they were (used where their estimate is the refinement's).
#[allow(clippy::too_many_arguments)]
fn contact_interval<O: ContactOperator>(
    kept: Option<AtEstimate>,
    solved: Option<IntervalSolves>,
    base: &OutputErrorProblem<O>,
    contact_op: &O,
    refinement: &Refinement<O::Parameter>,
    reference_without_contact: Option<&O>,
    considered: &[(O::Parameter, f64)],
    settings: &LocalizationSettings,
    z: f64,
) -> Result<ContactInterval, String> {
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
    let mut rel_x = vec![unc.honest_std[0], shift[0]];
    let mut rel_t = vec![unc.honest_std[1], shift[1]];
    let mut note = format!(
        "relative std of x_c / T_c0: sandwich {:.2e} / {:.2e}, model discrepancy {:.2e} / {:.2e}",
        unc.honest_std[0],
        unc.honest_std[1],
        shift[0].abs(),
        shift[1].abs()
    );
    let mut consider_x = Vec::new();
    let mut consider_t = Vec::new();
    // consider covariance: each calibrated value off by its standard deviation moves the
    // estimate by the Gauss–Newton response to that residual change
    if let Some(jac_ext) = jac_ext? {
        for (k, (param, rel)) in considered.iter().enumerate() {
            let delta: Vec<f64> = jac_ext.iter().map(|row| row[k] * rel).collect();
            let c = first_order_shift(&jac, &delta, settings.eigenvalue_cut)
                .map_err(|e| e.to_string())?;
            rel_x.push(c[0]);
            rel_t.push(c[1]);
            consider_x.push((param.name().to_string(), fit.estimate[0] * c[0]));
            consider_t.push((param.name().to_string(), fit.estimate[1] * c[1]));
            note += &format!(
                ", calibrated {} {:.2e} / {:.2e}",
                param.name(),
                c[0].abs(),
                c[1].abs()
            );
        }
    }
    let (x, t) = (fit.estimate[0], fit.estimate[1]);
    let parts = |e: f64, q: usize, consider: Vec<(String, f64)>| IntervalParts {
        nominal: e * unc.nominal_std[q],
        residual_white: e * unc.residual_std[q],
        sandwich: e * unc.honest_std[q],
        discrepancy: e * shift[q],
        consider,
    };
    Ok((
        Interval::from_relative(x, &rel_x, z, parts(x, 0, consider_x)),
        Interval::from_relative(t, &rel_t, z, parts(t, 1, consider_t)),
        note,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inverse::fit::{FitStatus, StopCause};

    /// Profile points at x = 0, 1, …, 20 m with ½χ² = 100 + a (x − 10)².
    fn parabola(a: f64) -> Vec<ProfilePoint> {
        (0..=20)
            .map(|k| {
                let x = k as f64;
                ProfilePoint {
                    position_m: x,
                    fit: FitReport {
                        estimate: vec![1.0],
                        cost: 100.0 + a * (x - 10.0).powi(2),
                        iterations: vec![],
                        status: FitStatus::NoiseFloor {
                            predicted_gain: 0.0,
                            stopped_by: StopCause::IterationLimit,
                        },
                        counts: SolveCounts::default(),
                        final_point: None,
                    },
                }
            })
            .collect()
    }

    fn local(discrepancy: f64) -> Interval {
        Interval {
            std: 0.1,
            low: 9.8,
            high: 10.2,
            parts: IntervalParts {
                discrepancy,
                ..Default::default()
            },
        }
    }

    /// A refinement is the dense profile's minimum only with a finite point on each side and
    /// none lower; a NaN (failed) point neither counts as a side nor as lower.
    #[test]
    fn a_refinement_is_the_dense_profile_minimum_only_with_both_sides_and_none_lower() {
        let points = parabola(0.25);
        let at = |x: f64, cost: f64| Refinement::<usize> {
            start_position_m: x,
            start_level_n_m: 0.0,
            unknowns: vec![],
            fit: FitReport {
                estimate: vec![x, 1.0],
                cost,
                ..points[0].fit.clone()
            },
        };
        // at the parabola's vertex, from its grid points (all ≥ 100)
        assert!(is_dense_profile_minimum(&at(10.0, 100.0), &points));
        // a grid point 0.25 lower
        assert!(!is_dense_profile_minimum(&at(9.0, 100.25), &points));
        // off the vertex where a neighbour is lower
        assert!(!is_dense_profile_minimum(&at(12.0, 101.0), &points));
        // at the window's end: no point beyond it
        assert!(!is_dense_profile_minimum(&at(20.5, 90.0), &points));
        // one side failed (NaN): no side there, and NaN is not lower
        let mut one_sided = points.clone();
        for p in one_sided.iter_mut().filter(|p| p.position_m < 10.0) {
            p.fit.cost = f64::NAN;
        }
        assert!(!is_dense_profile_minimum(&at(10.0, 100.0), &one_sided));
        one_sided[0].fit.cost = 150.0;
        assert!(is_dense_profile_minimum(&at(10.0, 100.0), &one_sided));
        assert!(!is_dense_profile_minimum(&at(10.0, 100.0), &[]));
    }

    /// The χ²₁ set of a parabola: |x − 10| ≤ √(q s²/(2a)) (q = 3.84), as a hull of grid points
    /// ± one spacing; joined with the reference's minimum ± one spacing; without a reference,
    /// moved out by the first-order discrepancy.
    #[test]
    fn dense_profile_interval_is_the_chi2_set_joined_with_the_reference_minimum() {
        let settings = LocalizationSettings::default();
        // a = 0.25: |x − 10| ≤ 2.77 → grid points 8…12, ± 1 → [7, 13]
        let points = parabola(0.25);
        let (i, _) = profile_interval(&points, 10.0, 100.0, 1.0, &local(0.0), None, &settings);
        assert!(
            (i.low - 7.0).abs() < 1e-12 && (i.high - 13.0).abs() < 1e-12,
            "{i:?}"
        );
        // residual variance 4: the set widens by 2 → |x − 10| ≤ 5.54 → [4, 16]
        let (i, _) = profile_interval(&points, 10.0, 100.0, 4.0, &local(0.0), None, &settings);
        assert!(
            (i.low - 4.0).abs() < 1e-12 && (i.high - 16.0).abs() < 1e-12,
            "{i:?}"
        );
        // the reference puts the minimum 6 m right: [7, 17]
        let (i, words) =
            profile_interval(&points, 10.0, 100.0, 1.0, &local(0.5), Some(6.0), &settings);
        assert!(
            (i.low - 7.0).abs() < 1e-12 && (i.high - 17.0).abs() < 1e-12,
            "{i:?}"
        );
        assert!(words.contains("+6.000"), "{words}");
        // no reference: the first-order discrepancy moves both ends
        let (i, _) = profile_interval(&points, 10.0, 100.0, 1.0, &local(0.5), None, &settings);
        assert!(
            (i.low - 6.5).abs() < 1e-12 && (i.high - 13.5).abs() < 1e-12,
            "{i:?}"
        );
        // a set that reaches the window's edge says so
        let (_, words) = profile_interval(
            &parabola(0.001),
            10.0,
            100.0,
            1.0,
            &local(0.0),
            None,
            &settings,
        );
        assert!(words.contains("window's edge"), "{words}");
    }
}
