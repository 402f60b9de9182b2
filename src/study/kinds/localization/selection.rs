//! Model selection in the localization (`[[model_forms]]`): the localization run once per
//! model-form variant of the plant, the reported models (the best contact, else the
//! contact-free fit) compared by AIC = χ² + 2k (k: the nuisance, plus coordinate and level of a
//! reported contact), the least one's report returned; table `model_selection`.

use crate::error::Error;
use crate::forward::Unknown;
use crate::inverse::localization::{localize, Calibration, LocalizationReport};
use crate::record::ColumnData;
use crate::study::output::StudyOutput;
use crate::study::plant::{Estimators, Plant, PlantRecord};
use crate::study::spec::{LocalizeSpec, PlantSections};

type Param<P> = <<P as Plant>::Sections as PlantSections>::Parameter;

/// ½χ² and k of a report's reported model.
fn reported_model<P>(r: &LocalizationReport<P>, nuisance: usize) -> (f64, usize) {
    match r.contacts.first() {
        Some(c) => (c.misfit, nuisance + 2),
        None => (r.no_contact_cost, nuisance),
    }
}

/// Runs the localization for every variant and returns the selected one's report.
pub fn select<P: Plant>(
    variants: &[(String, String, P)],
    spec: &LocalizeSpec<P::Sections>,
    record: &PlantRecord<P>,
    nuisance: &[Unknown<Param<P>>],
    calibration: Option<Calibration<Param<P>>>,
    stage: &(dyn Fn(&str) + Sync),
    out: &mut StudyOutput,
) -> Result<LocalizationReport<Param<P>>, Error> {
    let mut reports = Vec::with_capacity(variants.len());
    for (name, _, plant) in variants {
        let Estimators {
            estimator,
            reference,
        } = plant.estimators(record, nuisance)?;
        let named = |s: &str| stage(&format!("model form {name}: {s}"));
        reports.push(localize(
            &estimator,
            Some(&reference),
            record.data.clone(),
            nuisance.to_vec(),
            calibration.clone(),
            &spec.localization,
            &named,
        ));
    }
    let n = record.data.residual_count() as f64;
    let models: Vec<(f64, usize)> = reports
        .iter()
        .map(|r| reported_model(r, nuisance.len()))
        .collect();
    let aic: Vec<f64> = models
        .iter()
        .map(|(c, k)| 2.0 * c + 2.0 * *k as f64)
        .collect();
    let usable: Vec<bool> = aic.iter().map(|a| a.is_finite()).collect();
    let ranking = crate::study::kinds::model_selection::akaike(&aic, &usable).ok_or_else(|| {
        Error::Run("no model-form variant's localization has a finite cost".into())
    })?;
    let best = ranking.best;
    let words = P::WORDS;
    let status = |r: &LocalizationReport<Param<P>>| {
        if r.failed() {
            "failed"
        } else if r.adequacy.as_ref().is_some_and(|a| !a.adequate()) {
            "model_inadequate"
        } else {
            "adequate"
        }
    };
    let coord = |r: &LocalizationReport<Param<P>>| r.contacts.first().map(|c| c.position_m);
    let level = |r: &LocalizationReport<Param<P>>| r.contacts.first().map(|c| c.level_n_m);
    out.tables.push(
        crate::study::kinds::model_selection::selection_table(variants)
            .with(
                "chi2",
                ColumnData::F64(models.iter().map(|m| 2.0 * m.0).collect()),
            )
            .with(
                "chi2_per_residual",
                ColumnData::F64(models.iter().map(|m| 2.0 * m.0 / n).collect()),
            )
            .with(
                "unknowns",
                ColumnData::I64(models.iter().map(|m| m.1 as i64).collect()),
            )
            .with("aic", ColumnData::F64(aic.clone()))
            .with("delta_aic", ColumnData::F64(ranking.delta.clone()))
            .with("akaike_weight", ColumnData::F64(ranking.weight.clone()))
            .with(
                "detected",
                ColumnData::Bool(reports.iter().map(|r| !r.contacts.is_empty()).collect()),
            )
            .with(
                words.column("", "_m"),
                ColumnData::OptF64(reports.iter().map(coord).collect()),
            )
            .with(
                "level_n_m",
                ColumnData::OptF64(reports.iter().map(level).collect()),
            )
            .with(
                "status",
                ColumnData::Str(reports.iter().map(|r| status(r).to_string()).collect()),
            )
            .with(
                "selected",
                ColumnData::Bool((0..reports.len()).map(|i| i == best).collect()),
            ),
    );
    let runner_up = ranking.runner_up;
    let selected = reports.swap_remove(best);
    out.notes.push(format!(
        "model selection over {} model forms: `{}` selected (chi2/n {:.3}, {}); the next best is {:.4e} higher in AIC",
        variants.len(),
        variants[best].0,
        2.0 * models[best].0 / n,
        status(&selected),
        runner_up
    ));
    Ok(selected)
}
