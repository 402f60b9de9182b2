//! Model selection from the record: the estimation run once per model-form variant of the
//! plant (`[[model_forms]]`), compared by likelihood and information criteria, the selected
//! one reported, its intervals carrying the spread of the variants' estimates.
//!
//! With Gaussian noise of the stated σ, −2 ln L = χ² + const, so AIC = χ² + 2k and
//! BIC = χ² + k ln n (k unknowns, n residuals). The Akaike weights w_i ∝ exp(−ΔAIC_i/2) give
//! the model-averaged variance of an estimate (Burnham & Anderson 2002, Eq. 4.9):
//! σ² = Σ w_i (σ_i² + (θ_i − θ̄)²); the selected interval gets the spread term Σ w_i (θ_i − θ_sel)²
//! in quadrature.

use rayon::prelude::*;

use crate::error::Error;
use crate::forward::{ModelParameter, Unknown};
use crate::inverse::estimation::{estimate, EstimationReport, EstimationSettings};
use crate::record::{ColumnData, Table};
use crate::study::output::StudyOutput;
use crate::study::plant::{Estimators, Plant, PlantRecord};
use crate::study::spec::PlantSections;

type Param<P> = <<P as Plant>::Sections as PlantSections>::Parameter;

/// Runs the estimation for every variant, writes the `model_selection` table and a note, and
/// returns the selected variant's report (intervals widened by the model-averaging spread).
pub fn select<P: Plant + Send>(
    variants: &[(String, String, P)],
    record: &PlantRecord<P>,
    unknowns: &[Unknown<Param<P>>],
    settings: &EstimationSettings,
    out: &mut StudyOutput,
) -> Result<EstimationReport<Param<P>>, Error> {
    let reports: Vec<Result<EstimationReport<Param<P>>, Error>> = variants
        .par_iter()
        .map(|(_, _, plant)| {
            let Estimators {
                estimator,
                reference,
            } = plant.estimators(record, unknowns)?;
            Ok(estimate(
                &estimator,
                Some(&reference),
                record.data.clone(),
                unknowns.to_vec(),
                settings,
            ))
        })
        .collect();
    let mut done = Vec::with_capacity(reports.len());
    for (r, (name, ..)) in reports.into_iter().zip(variants) {
        done.push(r.map_err(|e| Error::Run(format!("model form `{name}`: {e}")))?);
    }
    let n = record.data.residual_count() as f64;
    let k = unknowns.len() as f64;
    let chi2: Vec<f64> = done.iter().map(|r| 2.0 * r.fit.cost).collect();
    let aic: Vec<f64> = chi2.iter().map(|c| c + 2.0 * k).collect();
    let bic: Vec<f64> = chi2.iter().map(|c| c + k * n.ln()).collect();
    // every fit with a finite cost takes part: a fit stopped short of convergence at the
    // likelihood of another form's still ranks by it (its status stays its own)
    let usable: Vec<bool> = done.iter().map(|r| r.fit.cost.is_finite()).collect();
    let ranking = akaike(&aic, &usable)
        .ok_or_else(|| Error::Run("no model-form variant's fit has a finite cost".into()))?;
    let (best, delta, weight) = (ranking.best, ranking.delta, ranking.weight);
    let runner_up = ranking.runner_up;
    let status = |r: &EstimationReport<Param<P>>| {
        if r.failed() {
            "failed"
        } else if r.issues.iter().any(|i| i.is_inadequacy()) {
            "model_inadequate"
        } else {
            "adequate"
        }
    };
    let mut table = selection_table(variants)
        .with("chi2", ColumnData::F64(chi2.clone()))
        .with(
            "chi2_per_residual",
            ColumnData::F64(chi2.iter().map(|c| c / n).collect()),
        )
        .with("unknowns", ColumnData::I64(vec![k as i64; done.len()]))
        .with("aic", ColumnData::F64(aic.clone()))
        .with("bic", ColumnData::F64(bic))
        .with("delta_aic", ColumnData::F64(delta.clone()))
        .with("akaike_weight", ColumnData::F64(weight.clone()))
        .with(
            "status",
            ColumnData::Str(done.iter().map(|r| status(r).to_string()).collect()),
        );
    for (q, u) in unknowns.iter().enumerate() {
        table = table
            .with(
                u.parameter.name(),
                ColumnData::F64(done.iter().map(|r| r.estimates[q].estimate).collect()),
            )
            .with(
                format!("{}_ci95_low", u.parameter.name()),
                ColumnData::F64(done.iter().map(|r| r.estimates[q].interval.low).collect()),
            )
            .with(
                format!("{}_ci95_high", u.parameter.name()),
                ColumnData::F64(done.iter().map(|r| r.estimates[q].interval.high).collect()),
            );
    }
    table = table.with(
        "selected",
        ColumnData::Bool((0..done.len()).map(|i| i == best).collect()),
    );
    out.tables.push(table);
    let mut selected = done.swap_remove(best);
    let others = done;
    let other_weights: Vec<f64> = (0..weight.len())
        .filter(|&i| i != best)
        .map(|i| weight[i])
        .collect();
    widen_by_spread(&mut selected, &others, &other_weights, settings);
    out.notes.push(format!(
        "model selection over {} model forms: `{}` selected (chi2/n {:.3}, {}); the next best is {} in AIC{}",
        variants.len(),
        variants[best].0,
        chi2[best] / n,
        status(&selected),
        if runner_up.is_finite() {
            format!("{runner_up:.4e} higher")
        } else {
            "none".to_string()
        },
        if runner_up.is_finite() && runner_up < 2.0 {
            " (less than 2: the record does not tell them apart; the intervals carry the spread)"
        } else {
            ""
        }
    ));
    Ok(selected)
}

/// The selected report's intervals widened in quadrature by the Akaike-weighted spread of the
/// other forms' estimates about its own (a `consider` part named `model_form`).
fn widen_by_spread<P: ModelParameter>(
    selected: &mut EstimationReport<P>,
    others: &[EstimationReport<P>],
    other_weights: &[f64],
    settings: &EstimationSettings,
) {
    let z = crate::inverse::estimation::normal_quantile(settings.confidence_level);
    for (q, e) in selected.estimates.iter_mut().enumerate() {
        let spread2: f64 = others
            .iter()
            .zip(other_weights)
            .map(|(r, w)| w * (r.estimates[q].estimate - e.estimate).powi(2))
            .sum();
        let spread = spread2.sqrt();
        if spread > 0.0 && e.interval.std.is_finite() {
            let rel = (e.interval.std / e.estimate).hypot(spread / e.estimate);
            e.interval
                .parts
                .consider
                .push(("model_form".into(), spread));
            e.interval.std = e.estimate * rel;
            e.interval.low = e.estimate * (-z * rel).exp();
            e.interval.high = e.estimate * (z * rel).exp();
        }
    }
}

/// The ranking of model forms by AIC: the least among the usable ones, every ΔAIC to it, the
/// Akaike weights w_i ∝ exp(−ΔAIC_i/2) (0 for an unusable form), and the runner-up's ΔAIC.
pub(crate) struct AkaikeRanking {
    /// Index of the least AIC.
    pub best: usize,
    /// AIC_i − AIC_best.
    pub delta: Vec<f64>,
    /// Normalised weights.
    pub weight: Vec<f64>,
    /// The least ΔAIC of the others (∞ without one).
    pub runner_up: f64,
}

/// The `model_selection` table's first columns: each variant's name and description.
pub(crate) fn selection_table<P>(variants: &[(String, String, P)]) -> Table {
    Table::new("model_selection")
        .with(
            "model_form",
            ColumnData::Str(variants.iter().map(|v| v.0.clone()).collect()),
        )
        .with(
            "description",
            ColumnData::Str(variants.iter().map(|v| v.1.clone()).collect()),
        )
}

/// Ranks `aic` among the entries marked `usable`; None if none is.
pub(crate) fn akaike(aic: &[f64], usable: &[bool]) -> Option<AkaikeRanking> {
    let best = (0..aic.len())
        .filter(|&i| usable[i])
        .min_by(|&a, &b| aic[a].total_cmp(&aic[b]))?;
    let delta: Vec<f64> = aic.iter().map(|a| a - aic[best]).collect();
    let raw: Vec<f64> = (0..aic.len())
        .map(|i| {
            if usable[i] {
                (-0.5 * delta[i]).exp()
            } else {
                0.0
            }
        })
        .collect();
    let total: f64 = raw.iter().sum();
    let runner_up = (0..aic.len())
        .filter(|&i| i != best && usable[i])
        .map(|i| delta[i])
        .fold(f64::INFINITY, f64::min);
    Some(AkaikeRanking {
        best,
        weight: raw.iter().map(|w| w / total).collect(),
        delta,
        runner_up,
    })
}
