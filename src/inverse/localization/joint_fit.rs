//! The fits of sequential detection ([`super::several`]): what a search for one more contact
//! runs on ([`Context`]), the joint problem of every contact and the nuisance, and its refit
//! (an [`estimate`]: HAC sandwich ⊕ the finer reference's discrepancy).

use super::report::LocalizationReport;
use super::settings::LocalizationSettings;
use crate::forward::{ContactOperator, Unknown};
use crate::inverse::estimation::{estimate, EstimationReport, EstimationSettings};
use crate::measurement::MeasuredData;

/// A parameter of the operator `O`.
pub(super) type Param<O> = <O as crate::forward::ForwardOperator>::Parameter;

/// How sequential detection runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeveralSettings {
    /// The most contacts reported.
    pub max_contacts: usize,
    /// A further contact closer than this to a found one is not a new contact [m].
    pub min_separation_m: f64,
    /// How far a found contact may move in the joint refit [m] (its bounds as nuisance).
    pub refit_window_m: f64,
}

impl SeveralSettings {
    /// From a localization's settings (`max_contacts`, `contact_separation`, `refit_window`)
    /// on a shaft or string of `length_m`.
    pub fn new(settings: &LocalizationSettings, length_m: f64) -> Self {
        Self {
            max_contacts: settings.max_contacts,
            min_separation_m: settings.contact_separation * length_m,
            refit_window_m: settings.refit_window * length_m,
        }
    }
}

/// What a search for one more contact runs on.
pub(super) struct Context<'a, O: ContactOperator> {
    pub(super) op: &'a O,
    pub(super) fine: Option<&'a O>,
    pub(super) data: &'a MeasuredData,
    pub(super) free: &'a [Unknown<Param<O>>],
    pub(super) settings: &'a LocalizationSettings,
    pub(super) several: &'a SeveralSettings,
    pub(super) stage: &'a (dyn Fn(&str) + Sync),
}

/// The joint refit of every contact and the nuisance (B) from the contacts `placed`
/// (position, level) and the nuisance at `values`: the report, and its operator and unknowns.
pub(super) fn joint_refit<O: ContactOperator>(
    cx: &Context<'_, O>,
    placed: &[(f64, f64)],
    values: &[f64],
    k: usize,
) -> Refit<O> {
    let settings = cx.settings;
    let (op_j, fine_j, unknowns) = joint_problem(cx, placed, values);
    (cx.stage)(&format!("contact {}: joint refit of every contact", k + 1));
    let fit = estimate(
        &op_j,
        fine_j.as_ref(),
        cx.data.clone(),
        unknowns.clone(),
        &joint_settings(settings),
    );
    (fit, (op_j, unknowns))
}

/// The operator and its finer reference with the contacts `placed` (position, level), and the
/// unknowns of their joint fit (the nuisance at `values`, then position and level per contact).
pub(super) fn joint_problem<O: ContactOperator>(
    cx: &Context<'_, O>,
    placed: &[(f64, f64)],
    values: &[f64],
) -> (O, Option<O>, Vec<Unknown<Param<O>>>) {
    let (mut op_j, mut fine_j) = (cx.op.clone(), cx.fine.cloned());
    let mut unknowns = with_values(cx.free, values);
    let l = cx.op.length_m();
    for (i, &(x, level)) in placed.iter().enumerate() {
        op_j.add_contact(x, level);
        if let Some(f) = fine_j.as_mut() {
            f.add_contact(x, level);
        }
        unknowns.push(Unknown {
            parameter: op_j.contact_position(i),
            initial: x,
            lower: (x - cx.several.refit_window_m).max(1e-3 * l),
            upper: (x + cx.several.refit_window_m).min(l),
        });
        unknowns.push(level_unknown(op_j.contact_level(i), level, cx.settings));
    }
    (op_j, fine_j, unknowns)
}

/// A joint refit's report, and its operator and unknowns.
pub(super) type Refit<O> = (EstimationReport<Param<O>>, (O, Vec<Unknown<Param<O>>>));

/// A search's report, its joint refit, and the refit's operator and unknowns.
pub(super) type Searched<O> = (
    LocalizationReport<Param<O>>,
    EstimationReport<Param<O>>,
    (O, Vec<Unknown<Param<O>>>),
);

/// The unknowns `free` started at `values` (within their bounds).
pub(super) fn with_values<P: Copy>(free: &[Unknown<P>], values: &[f64]) -> Vec<Unknown<P>> {
    free.iter()
        .zip(values)
        .map(|(u, v)| Unknown {
            initial: v.clamp(u.lower, u.upper),
            ..*u
        })
        .collect()
}

/// A contact level as an unknown within the localization's level bounds.
pub(super) fn level_unknown<P>(
    parameter: P,
    level: f64,
    settings: &LocalizationSettings,
) -> Unknown<P> {
    Unknown {
        parameter,
        initial: level.clamp(settings.level_min_n_m, settings.level_max_n_m),
        lower: settings.level_min_n_m,
        upper: settings.level_max_n_m,
    }
}

/// The joint refit's settings from the localization's: its free-fit iterations, solver,
/// noise floor, confidence and eigenvalue cut; no convex start (it starts from the search).
pub(super) fn joint_settings(settings: &LocalizationSettings) -> EstimationSettings {
    EstimationSettings {
        max_iterations: settings.free_iterations.max(settings.joint_iterations),
        equation_error_rounds: 0,
        lm: settings.lm,
        noise_floor_gain: settings.noise_floor_gain,
        confidence_level: settings.confidence_level,
        eigenvalue_cut: settings.eigenvalue_cut,
        chi2_threshold: settings.chi2_threshold,
        whiteness_p_min: settings.whiteness_p_min,
        ..EstimationSettings::default()
    }
}

/// A fit with one contact more and the refits it was kept from after the first.
pub(super) type Restarted<O> = (Searched<O>, usize);
