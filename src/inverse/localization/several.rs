//! Several contacts at once: sequential detection. After the best k-contact fit, one more
//! contact is looked for in two steps: (A) the localization ([`super::localize`]) runs again
//! with the k found contacts carried, their positions held and their levels and the nuisance
//! refitted (its null fit is that k-contact fit, its screening starts from that fit's residual,
//! its profile is the new contact's misfit with the others' levels refitted); (B) every contact
//! and the nuisance are refitted together from its answer ([`estimate`]: HAC sandwich ⊕ the
//! finer reference's discrepancy). The (k+1)-th contact is accepted when the likelihood-ratio
//! test of (B) against the k-contact fit passes (χ²(2) at the settings' false-alarm
//! probability, residual variance scaled) and no two contacts lie closer than the stated
//! separation; else the count stops at k.
//!
//! Where the found contacts start in the next run: a one-contact fit to two contacts is a
//! compromise between them (the best single position of a two-contact record sits between the
//! two), from which a local fit does not reach the pair. The first run's convex screening
//! ([`super::screening`]) fits non-negative levels at every candidate at once, and on such a
//! record puts them in one cluster per contact; when the k-contact fit does not explain the
//! data (χ²/n above the adequacy threshold) and the screening has more than k clusters, the k
//! carried contacts start at its k strongest (level-weighted position, summed level), else at
//! the previous run's estimates (a fit that explains the data is no compromise). A joint fit
//! that still fails or does not explain the data is restarted from its contacts' coarse misfit
//! profiles over the candidates ([`super::joint_restart`]: one contact moved, the rest
//! refitted), `joint_restarts` rounds at most, while that lowers the cost. A first, one-contact
//! answer that failed (not converged, no interval) does not stop the search: on a record of
//! several contacts it is a compromise, and the joint fit replaces it.
//! ```text
//! k = 0, 1, …, cap:  cost_k (½χ²),  statistic_{k+1} = 2(cost_k − cost_{k+1}) / s²,
//! AIC_k = 2 cost_k + 2 (2k + nuisance),  BIC_k = 2 cost_k + (2k + nuisance) ln n
//! ```

use super::joint_intervals::{joint_intervals, JointFit, JointProfile};
use super::joint_restart::{added_contact, adequate, better, explains, restarted, settle_stalled};
use super::report::{ContactEstimate, LocalizationIssue, LocalizationReport, NuisanceEstimate};
use super::settings::LocalizationSettings;
use super::{localize, Calibration};
use crate::forward::{ContactOperator, Unknown};
use crate::inverse::estimation::{EstimationReport, Interval};
use crate::measurement::MeasuredData;

pub use super::joint_fit::SeveralSettings;
use super::joint_fit::{
    joint_refit, level_unknown, with_values, Context, Param, Restarted, Searched,
};

/// One row of the count table: the fit with `contacts` contacts.
#[derive(Debug, Clone, PartialEq)]
pub struct CountRow {
    /// Number of contacts k.
    pub contacts: usize,
    /// ½χ² of the k-contact fit.
    pub cost: f64,
    /// The test of this row against k − 1 (NaN for k = 0).
    pub statistic: f64,
    /// The threshold it is compared with (NaN for k = 0).
    pub threshold: f64,
    /// AIC = 2 cost + 2 (2k + nuisance).
    pub aic: f64,
    /// BIC = 2 cost + (2k + nuisance) ln n.
    pub bic: f64,
    /// Whether the count reached k (the test passed and the contact is new).
    pub accepted: bool,
    /// Why it was or was not accepted.
    pub decision: String,
    /// Wall time of this row's runs (the localization, or the search and the joint refit) [s].
    pub seconds: f64,
    /// The restarts of this row's joint fit from its contacts' coarse profiles that were kept
    /// ([`super::joint_restart`]).
    pub restarts: usize,
}

/// One contact of the joint fit.
#[derive(Debug, Clone, PartialEq)]
pub struct JointContact {
    /// Position [m].
    pub position_m: f64,
    /// Its interval.
    pub position: Interval,
    /// Level [N·m].
    pub level_n_m: f64,
    /// Its interval.
    pub level: Interval,
}

/// What sequential detection found.
#[derive(Debug, Clone)]
pub struct SeveralContacts<P> {
    /// The count table, k = 0, 1, … up to the first rejected row.
    pub rows: Vec<CountRow>,
    /// The contacts of the accepted joint fit, by position.
    pub contacts: Vec<JointContact>,
    /// The localization runs: the first (one contact), then one search per further contact
    /// tried (the found ones' positions held).
    pub runs: Vec<LocalizationReport<P>>,
    /// The joint refits of every contact, one per further contact tried (the accepted one's
    /// intervals with the consider terms and the profiles: [`super::joint_intervals`]).
    pub joint: Vec<EstimationReport<P>>,
    /// The accepted joint fit's misfit profile per contact (empty below two contacts).
    pub profiles: Vec<JointProfile>,
}

impl<P> SeveralContacts<P> {
    /// The number of contacts reported.
    pub fn count(&self) -> usize {
        self.contacts.len()
    }

    /// The count's doubt: the first rejected row whose test passed (its contact was refused
    /// for another reason).
    pub fn undecided(&self) -> Option<LocalizationIssue> {
        let r = self
            .rows
            .iter()
            .find(|r| !r.accepted && r.statistic > r.threshold)?;
        Some(LocalizationIssue::CountUndecided {
            contacts: r.contacts - 1,
            statistic: r.statistic,
            threshold: r.threshold,
            reason: r.decision.clone(),
        })
    }

    /// The run whose report the accepted fit comes from (None: no contact).
    pub fn accepted_run(&self) -> Option<&LocalizationReport<P>> {
        self.count().checked_sub(1).and_then(|k| self.runs.get(k))
    }

    /// The report to show as the localization's: the first run's stages, with, where more than
    /// one contact is accepted, the joint refit's contacts (by position; its misfit, its
    /// nuisance) and adequacy in place of the one-contact answer.
    pub fn into_reported(mut self) -> LocalizationReport<P> {
        let count = self.count();
        let undecided = self.undecided();
        let mut report = self.runs.swap_remove(0);
        let Some(fit) = self.joint.get(count.wrapping_sub(2)).filter(|_| count >= 2) else {
            report.issues.extend(undecided);
            return report;
        };
        let free = report.nuisance.len();
        let nuisance: Vec<NuisanceEstimate> = fit.estimates[..free]
            .iter()
            .map(|e| NuisanceEstimate {
                value: e.estimate,
                interval: e.interval.clone(),
            })
            .collect();
        report.contacts = self
            .contacts
            .iter()
            .enumerate()
            .map(|(i, c)| ContactEstimate {
                rank: i + 1,
                position_m: c.position_m,
                position: c.position.clone(),
                level_n_m: c.level_n_m,
                level: c.level.clone(),
                misfit: fit.fit.cost,
                refinement: 0,
                nuisance: nuisance.clone(),
            })
            .collect();
        report.issues.retain(|i| !i.is_about_one_contact());
        report.adequacy = fit.adequacy.clone();
        if let Some(a) = fit.adequacy.as_ref().filter(|a| !a.adequate()) {
            report
                .issues
                .push(LocalizationIssue::ModelInadequate(a.clone()));
        }
        report.best_prediction = fit.prediction.clone();
        report.issues.extend(undecided);
        report
    }
}

/// Sequential detection (module docs) on `operator` (no contact), `reference` its finer
/// counterpart. The first run is [`localize`] with the calibration; the later ones hold the
/// calibrated values at their estimates and estimate the rest of the nuisance with the
/// contacts.
#[allow(clippy::too_many_arguments)]
pub fn localize_several<O: ContactOperator>(
    operator: &O,
    reference: Option<&O>,
    data: MeasuredData,
    nuisance: Vec<Unknown<Param<O>>>,
    calibration: Option<Calibration<Param<O>>>,
    settings: &LocalizationSettings,
    several: &SeveralSettings,
    stage: &(dyn Fn(&str) + Sync),
) -> SeveralContacts<Param<O>> {
    let n = data.residual_count() as f64;
    let first = localize(
        operator,
        reference,
        data.clone(),
        nuisance.clone(),
        calibration,
        settings,
        stage,
    );
    let Held {
        op,
        fine,
        free,
        considered,
    } = held_after(operator, reference, &nuisance, &first);
    let threshold = settings.detection_threshold();
    let row = |k: usize, cost: f64, previous: f64| {
        count_row(k, cost, previous, (2 * k + free.len()) as f64, n, threshold)
    };
    let mut rows = vec![CountRow {
        accepted: true,
        decision: "the contact-free fit".into(),
        statistic: f64::NAN,
        threshold: f64::NAN,
        ..row(0, first.no_contact_cost, f64::NAN)
    }];
    let clusters = first
        .screening
        .as_ref()
        .map(|sc| convex_clusters(&sc.positions_m, &sc.levels_n_m))
        .unwrap_or_else(|| held_valleys(&first.held));
    let Some(best) = first.best().cloned() else {
        rows.push(CountRow {
            decision: "no contact was refined".into(),
            ..row(1, f64::NAN, first.no_contact_cost)
        });
        return SeveralContacts {
            rows,
            contacts: Vec::new(),
            runs: vec![first],
            joint: Vec::new(),
            profiles: Vec::new(),
        };
    };
    let mut r = row(1, best.misfit, first.no_contact_cost);
    r.seconds = first.seconds.total();
    (r.accepted, r.decision) = decide_first(&first);
    let accepted = r.accepted;
    rows.push(r);
    let mut contacts = if accepted {
        vec![single_contact(&best)]
    } else {
        Vec::new()
    };
    let mut nuisance_values: Vec<f64> = best.nuisance.iter().map(|v| v.value).collect();
    let mut cost = best.misfit;
    // whether the current fit explains the data (its χ²/n at most the adequacy threshold)
    let mut explained = first.adequacy.as_ref().is_some_and(|a| a.adequate());
    let mut runs = vec![first];
    let mut joint = Vec::new();
    let mut accepted_joint = None;
    let mut k = 1;
    while accepted && k < several.max_contacts {
        let cx = Context {
            op: &op,
            fine: fine.as_ref(),
            data: &data,
            free: &free,
            settings,
            several,
            stage,
        };
        let began = std::time::Instant::now();
        let ((search, fit, placed), restarts) =
            match next_fit(&cx, &clusters, &contacts, &nuisance_values, k, explained) {
                Ok(found) => found,
                Err(search) => {
                    rows.push(CountRow {
                        decision: "no further contact was refined".into(),
                        seconds: search.seconds.total(),
                        ..row(k + 1, f64::NAN, cost)
                    });
                    runs.push(*search);
                    break;
                }
            };
        runs.push(search);
        let (fit, placed, settled) = settle_stalled(&cx, fit, placed, &considered, k);
        let mut r = row(k + 1, fit.fit.cost, cost);
        r.seconds = began.elapsed().as_secs_f64();
        r.restarts = restarts + settled;
        let new = contacts_of_estimate(&fit, free.len(), k + 1);
        (r.accepted, r.decision) = decide_joint(&fit, &new, r.statistic > threshold, several);
        let accepted = r.accepted;
        rows.push(r);
        if !accepted {
            joint.push(fit);
            break;
        }
        contacts = new;
        accepted_joint = Some(placed);
        nuisance_values = fit.estimates[..free.len()]
            .iter()
            .map(|e| e.estimate)
            .collect();
        cost = fit.fit.cost;
        explained = fit.adequacy.as_ref().is_some_and(|a| a.adequate());
        joint.push(fit);
        k += 1;
    }
    let mut profiles = Vec::new();
    if let (Some((op_j, unknowns)), Some(fit)) = (accepted_joint, joint.get_mut(k.wrapping_sub(2)))
    {
        stage("intervals of every contact: consider terms, misfit profiles");
        let fit_of = JointFit {
            operator: &op_j,
            data: &data,
            unknowns: &unknowns,
            free: free.len(),
        };
        (profiles, contacts) = answer_intervals(&fit_of, fit, &considered, settings, &mut rows);
    }
    contacts.sort_by(|a, b| a.position_m.total_cmp(&b.position_m));
    SeveralContacts {
        rows,
        contacts,
        runs,
        joint,
        profiles,
    }
}

/// The accepted joint fit's intervals ([`joint_intervals`]) and its contacts with them; the
/// answer's row of `rows` carries their time.
fn answer_intervals<O: ContactOperator>(
    joint: &JointFit<'_, O>,
    fit: &mut EstimationReport<Param<O>>,
    considered: &[(Param<O>, f64)],
    settings: &LocalizationSettings,
    rows: &mut [CountRow],
) -> (Vec<JointProfile>, Vec<JointContact>) {
    let began = std::time::Instant::now();
    let profiles = joint_intervals(joint, fit, considered, settings);
    let count = (fit.estimates.len() - joint.free) / 2;
    let contacts = contacts_of_estimate(fit, joint.free, count);
    if let Some(r) = rows.iter_mut().rfind(|r| r.accepted) {
        r.seconds += began.elapsed().as_secs_f64();
    }
    (profiles, contacts)
}

/// The operators with the calibrated values held, the nuisance still estimated, and the held
/// values with their relative σ (the consider terms).
struct Held<O: ContactOperator> {
    op: O,
    fine: Option<O>,
    free: Vec<Unknown<Param<O>>>,
    considered: Vec<(Param<O>, f64)>,
}

/// [`Held`] after the first run's calibration.
fn held_after<O: ContactOperator>(
    operator: &O,
    reference: Option<&O>,
    nuisance: &[Unknown<Param<O>>],
    first: &LocalizationReport<Param<O>>,
) -> Held<O> {
    let (mut op, mut fine) = (operator.clone(), reference.cloned());
    let mut free = nuisance.to_vec();
    let mut considered = Vec::new();
    if let Some(cal) = &first.calibration {
        for v in cal.values.iter().filter(|v| v.held) {
            considered.push((v.parameter, v.std / v.value));
            op.set_value(v.parameter, v.value);
            if let Some(f) = fine.as_mut() {
                f.set_value(v.parameter, v.value);
            }
            free.retain(|u| u.parameter != v.parameter);
        }
    }
    Held {
        op,
        fine,
        free,
        considered,
    }
}

/// A count-table row (not yet decided) for k contacts of cost ½χ² after `previous` with
/// `params` unknowns over `n` residuals.
fn count_row(k: usize, cost: f64, previous: f64, params: f64, n: f64, threshold: f64) -> CountRow {
    let s2 = (2.0 * cost / n).max(1.0);
    CountRow {
        contacts: k,
        cost,
        statistic: 2.0 * (previous - cost) / s2,
        threshold,
        aic: 2.0 * cost + 2.0 * params,
        bic: 2.0 * cost + params * n.ln(),
        accepted: false,
        decision: String::new(),
        seconds: 0.0,
        restarts: 0,
    }
}

/// Whether a row's contact is accepted, and why: its test passed, its run did not fail, and
/// (`too_close`: the separation it violated) it is not within the separation of another.
fn decide(detected: bool, failed: bool, too_close: Option<f64>) -> (bool, String) {
    let why = if !detected {
        "not detected: the likelihood-ratio test against one contact fewer does not pass".into()
    } else if failed {
        "the fit failed".into()
    } else if let Some(d) = too_close {
        format!("two contacts within {d:.4} m of each other: not a new one")
    } else {
        "detected".into()
    };
    (detected && !failed && too_close.is_none(), why)
}

/// Whether the first run's contact is accepted, and why: as [`decide`], where a one-contact
/// answer that failed (not converged, its interval) is no failure of the run: on a record of
/// several contacts it is a compromise, and the search for the next goes on from its point
/// estimate.
fn decide_first<P: crate::forward::ModelParameter>(
    first: &LocalizationReport<P>,
) -> (bool, String) {
    let stages_failed = first
        .issues
        .iter()
        .any(|i| i.is_failure() && !i.is_about_one_contact());
    let (accepted, mut why) = decide(
        first.detection.is_some_and(|d| d.detected),
        stages_failed,
        None,
    );
    if accepted && first.failed() {
        why += " (the one-contact answer failed: a further contact is searched)";
    }
    (accepted, why)
}

/// Whether a joint refit's further contact is accepted, and why: its test passed
/// (`detected`), the fit did not fail (else its failures in words), and no two of its
/// contacts `new` lie within the separation.
fn decide_joint<P: crate::forward::ModelParameter>(
    fit: &EstimationReport<P>,
    new: &[JointContact],
    detected: bool,
    several: &SeveralSettings,
) -> (bool, String) {
    let too_close = new.iter().enumerate().any(|(i, a)| {
        new[i + 1..]
            .iter()
            .any(|b| (a.position_m - b.position_m).abs() < several.min_separation_m)
    });
    let (accepted, mut why) = decide(
        detected,
        fit.failed(),
        too_close.then_some(several.min_separation_m),
    );
    if fit.failed() {
        let failures: Vec<String> = fit
            .issues
            .iter()
            .filter(|i| i.is_failure())
            .map(|i| i.message(&fit.fit))
            .collect();
        why = format!("{why}: {}", failures.join("; "));
    }
    for w in fit.issues.iter().filter(|i| {
        matches!(
            i,
            crate::inverse::estimation::EstimationIssue::StalledAtProfileMinimum { .. }
        )
    }) {
        why = format!("{why} ({})", w.message(&fit.fit));
    }
    (accepted, why)
}

/// The fit with one contact more: the search for contact k + 1 and its joint refit
/// ([`search_and_refit`]); where that fit does not explain the data (or failed, or nothing was
/// refined), the k-contact fit is a compromise (not `explained`) and the screening has more than
/// k clusters, also every contact refitted at once from the k + 1 strongest clusters, the lower
/// cost kept. The direct refit is skipped when the search's fit already explains the data: it
/// could only lower a cost that is already at the noise. Err: nothing was refined.
fn next_fit<O: ContactOperator>(
    cx: &Context<'_, O>,
    clusters: &[(f64, f64)],
    contacts: &[JointContact],
    nuisance_values: &[f64],
    k: usize,
    explained: bool,
) -> Result<Restarted<O>, Box<LocalizationReport<Param<O>>>> {
    let searched = search_and_refit(
        cx,
        &starts_for(clusters, contacts, k, explained),
        nuisance_values,
        k,
    );
    let search_explains = matches!(&searched, Ok((_, a, _)) if explains(a));
    let direct = (!explained && !search_explains && clusters.len() > k)
        .then(|| joint_refit(cx, &clusters[..=k], nuisance_values, k));
    let placed: Vec<(f64, f64)> = contacts
        .iter()
        .map(|c| (c.position_m, c.level_n_m))
        .collect();
    let found = match (searched, direct) {
        (Ok((search, a, _)), Some((b, pb))) if better(&b, &a) => (search, b, pb),
        (Ok(found), _) => found,
        (Err(search), Some((b, pb))) => (*search, b, pb),
        (Err(search), None) => {
            let added = (!explained)
                .then(|| added_contact(cx, &placed, nuisance_values, k))
                .flatten();
            let Some((b, pb)) = added else {
                return Err(search);
            };
            let (found, taken) = restarted(cx, (*search, b, pb), k);
            return Ok((found, taken + 1));
        }
    };
    let (mut found, mut taken) = restarted(cx, found, k);
    if !explained && !adequate(&found.1) {
        if let Some((b, pb)) = added_contact(cx, &placed, nuisance_values, k) {
            if better(&b, &found.1) {
                found = (found.0, b, pb);
                taken += 1;
            }
        }
    }
    Ok((found, taken))
}

/// Where the k carried contacts start: where the k-contact fit does not explain the data
/// (`explained` false: a compromise between more contacts) and the convex screening has more
/// than k clusters, at its k strongest; else at the found contacts' estimates.
fn starts_for(
    clusters: &[(f64, f64)],
    contacts: &[JointContact],
    k: usize,
    explained: bool,
) -> Vec<(f64, f64)> {
    if !explained && clusters.len() > k {
        clusters[..k].to_vec()
    } else {
        contacts
            .iter()
            .map(|c| (c.position_m, c.level_n_m))
            .collect()
    }
}

/// The search for contact k + 1 (A: the localization with the k carried contacts' positions
/// held at `starts`, their levels and the nuisance refitted) and the joint refit of all k + 1
/// and the nuisance from its answer (B), with the operator and unknowns of (B). Err: the search
/// refined no contact.
fn search_and_refit<O: ContactOperator>(
    cx: &Context<'_, O>,
    starts: &[(f64, f64)],
    nuisance_values: &[f64],
    k: usize,
) -> Result<Searched<O>, Box<LocalizationReport<Param<O>>>> {
    let (settings, free) = (cx.settings, cx.free);
    let (mut op_k, mut fine_k) = (cx.op.clone(), cx.fine.cloned());
    op_k.limit_steps(settings.further_max_steps);
    if let Some(f) = fine_k.as_mut() {
        f.limit_steps(settings.further_max_steps);
    }
    let mut nuisance_k = with_values(free, nuisance_values);
    for (i, &(x, level)) in starts.iter().enumerate() {
        op_k.add_contact(x, level);
        if let Some(f) = fine_k.as_mut() {
            f.add_contact(x, level);
        }
        nuisance_k.push(level_unknown(op_k.contact_level(i), level, settings));
    }
    let named = |s: &str| (cx.stage)(&format!("contact {}: {s}", k + 1));
    let search_settings = LocalizationSettings {
        profile_floor: settings.further_profile_floor,
        point_estimates_only: true,
        ..settings.clone()
    };
    let search = localize(
        &op_k,
        fine_k.as_ref(),
        cx.data.clone(),
        nuisance_k,
        None,
        &search_settings,
        &named,
    );
    let Some(found) = search.best().cloned() else {
        return Err(Box::new(search));
    };
    let values: Vec<f64> = found.nuisance[..free.len()]
        .iter()
        .map(|v| v.value)
        .collect();
    let mut placed: Vec<(f64, f64)> = starts
        .iter()
        .enumerate()
        .map(|(i, s)| (s.0, found.nuisance[free.len() + i].value))
        .collect();
    placed.push((found.position_m, found.level_n_m));
    let (fit, refit) = joint_refit(cx, &placed, &values, k);
    Ok((search, fit, refit))
}

/// The `count` contacts of a joint refit whose unknowns are `free` nuisance, then position and
/// level per contact.
fn contacts_of_estimate<P>(
    fit: &EstimationReport<P>,
    free: usize,
    count: usize,
) -> Vec<JointContact> {
    (0..count)
        .map(|i| {
            let (p, l) = (
                &fit.estimates[free + 2 * i],
                &fit.estimates[free + 2 * i + 1],
            );
            JointContact {
                position_m: p.estimate,
                position: p.interval.clone(),
                level_n_m: l.estimate,
                level: l.interval.clone(),
            }
        })
        .collect()
}

/// A single localization's contact as a joint-fit contact.
fn single_contact(best: &ContactEstimate) -> JointContact {
    JointContact {
        position_m: best.position_m,
        position: best.position.clone(),
        level_n_m: best.level_n_m,
        level: best.level.clone(),
    }
}

/// The valleys of a held-fit screening (the coarse misfit profile, x_c held at each candidate,
/// level and nuisance fitted): each candidate whose cost is below both neighbours' as
/// (position, its fitted level), lowest cost first. On a record with two contacts a one-contact
/// profile has a valley at each (a compromise fit sits in the deeper one), as the convex
/// screening has a cluster at each ([`convex_clusters`]).
pub fn held_valleys(held: &[super::report::HeldFit]) -> Vec<(f64, f64)> {
    let mut points: Vec<(f64, f64, f64)> = held
        .iter()
        .filter(|h| h.fit.cost.is_finite() && !h.fit.estimate.is_empty())
        .map(|h| (h.position_m, h.fit.cost, h.fit.estimate[0]))
        .collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut valleys: Vec<(f64, f64, f64)> = (0..points.len())
        .filter(|&i| {
            let below = |j: Option<usize>| {
                j.and_then(|j| points.get(j))
                    .is_none_or(|p| points[i].1 < p.1)
            };
            below(i.checked_sub(1)) && below(Some(i + 1))
        })
        .map(|i| points[i])
        .collect();
    valleys.sort_by(|a, b| a.1.total_cmp(&b.1));
    valleys
        .into_iter()
        .map(|(x, _, level)| (x, level))
        .collect()
}

/// The convex screening's clusters: runs of adjacent candidates with a level above 1 % of the
/// largest, each as (level-weighted position, summed level), strongest first.
pub fn convex_clusters(positions_m: &[f64], levels_n_m: &[f64]) -> Vec<(f64, f64)> {
    let top = levels_n_m
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    if top <= 0.0 {
        return Vec::new();
    }
    let mut out = Vec::new();
    let mut current: Option<(f64, f64)> = None;
    for (&x, &v) in positions_m.iter().zip(levels_n_m) {
        if v.is_finite() && v > 0.01 * top {
            let (sx, sv) = current.unwrap_or((0.0, 0.0));
            current = Some((sx + v * x, sv + v));
        } else if let Some((sx, sv)) = current.take() {
            out.push((sx / sv, sv));
        }
    }
    if let Some((sx, sv)) = current {
        out.push((sx / sv, sv));
    }
    out.sort_by(|a, b| b.1.total_cmp(&a.1));
    out
}
