//! The estimation task of every plant (`estimate`, `field_estimate`): a record (a file or
//! synthetic data from the plant's truth) → [`crate::inverse::estimate`] on the plant's
//! estimator → tables `estimates`, `iterations`, `residuals`, notes and the recording.

use super::inverse_common::{iterations_table, residuals_table, solve_counters};
use crate::error::Error;
use crate::forward::ModelParameter;
use crate::inverse::estimation::{estimate, EstimationReport};
use crate::record::{ColumnData, Table};
use crate::study::output::{RecordItem, StudyOutput};
use crate::study::plant::{task_record, Estimators, Plant, Truth};
use crate::study::spec::{EstimateSpec, PlantSections};
use crate::study::Study;

/// Runs the estimation task on plant `P`.
pub fn run<P: Plant + Send>(
    study: &Study,
    spec: &EstimateSpec<P::Sections>,
) -> Result<StudyOutput, Error> {
    let plant = P::new(study, &spec.plant)?;
    let mut out = StudyOutput::default();
    let noise = spec
        .plant
        .noise(&mut spec.noise.clone(), true)
        .map_err(|(k, r)| Error::Run(format!("noise.{k}: {r}")))?;
    let record = task_record(&plant, spec.measurement.as_ref(), &noise, &mut out)?;
    let unknowns = spec
        .unknowns
        .resolve(&P::Sections::estimable())
        .map_err(|(k, r)| Error::Run(format!("unknowns.{k}: {r}")))?;
    let variants = plant.model_variants()?;
    let spinner = crate::progress::spinner(&format!("{}: estimation", study.name));
    let report = if variants.is_empty() {
        let Estimators {
            estimator,
            reference,
        } = plant.estimators(&record, &unknowns)?;
        estimate(
            &estimator,
            Some(&reference),
            record.data.clone(),
            unknowns,
            &spec.estimation,
        )
    } else {
        super::model_selection::select(&variants, &record, &unknowns, &spec.estimation, &mut out)?
    };
    spinner.finish_and_clear();
    write_report(&report, &record.data, record.truth.as_ref(), &mut out);
    if let Some(truth) = &record.truth {
        truth_notes(&report, truth, &mut out);
    }
    if let Some(clean) = &record.noise_free {
        for (c, sig) in record.data.channels.iter().zip(clean) {
            out.record.push(RecordItem::SeriesByTime {
                entity: format!("signals/{}/truth_noise_free", c.channel.name()),
                timeline: "time".into(),
                times_s: record.data.time_s.clone(),
                values: sig.clone(),
            });
        }
    }
    if let (Some(table), true) = (&record.table, spec.measurement.is_none()) {
        out.tables.push(table.clone());
        if let Some(t) = &record.truth {
            out.tables.push(t.table());
        }
    }
    out.record.push(plant.schematic());
    Ok(out)
}

/// One note per estimate with a known truth: the error and whether the interval covers it.
fn truth_notes<P: ModelParameter>(
    report: &EstimationReport<P>,
    truth: &Truth<P>,
    out: &mut StudyOutput,
) {
    for e in &report.estimates {
        if let Some(t) = truth.value(e.parameter) {
            out.notes.push(format!(
                "{} = {:.5} (95 % [{:.5}, {:.5}]), truth {t:.5}: error {:+.3} %, {}",
                e.parameter.name(),
                e.estimate,
                e.interval.low,
                e.interval.high,
                100.0 * (e.estimate - t) / t,
                if e.interval.low <= t && t <= e.interval.high {
                    "covered"
                } else {
                    "NOT covered"
                }
            ));
        }
    }
}

pub(crate) fn write_report<P: ModelParameter>(
    report: &EstimationReport<P>,
    data: &crate::measurement::MeasuredData,
    truth: Option<&Truth<P>>,
    out: &mut StudyOutput,
) {
    let params: Vec<P> = report.estimates.iter().map(|e| e.parameter).collect();
    for (k, round) in report.convex_rounds.iter().enumerate() {
        out.notes.push(format!(
            "equation-error round {}: {} ({})",
            k + 1,
            params
                .iter()
                .zip(&round.values)
                .map(|(p, v)| format!("{} = {v:.6}", p.name()))
                .collect::<Vec<_>>()
                .join(", "),
            match &round.outcome {
                Ok(c) if c.equations == 0 => "no equation sees the unknowns".to_string(),
                Ok(c) => format!(
                    "{} equations, {}",
                    c.equations,
                    if c.full_accuracy {
                        "solved"
                    } else {
                        "solved to reduced accuracy"
                    }
                ),
                Err(e) => format!("failed: {e}"),
            }
        ));
    }
    let fit = &report.fit;
    let unc = report.uncertainty.as_ref();
    out.notes.push(format!(
        "output-error fit: {} ({} iterations, {} forward solves with sensitivities, {} without) in {:.2} s; residual RMS {:.2} (whitened: 1 = sensor noise only), HAC bandwidths {:?} samples, condition number of JᵀJ {:.2e}; model-discrepancy reference {}",
        fit.status,
        fit.iteration_count(),
        fit.counts.sensitivity_solves,
        fit.counts.plain_solves,
        report.wall_seconds,
        unc.map_or(f64::NAN, |u| u.residual_rms),
        unc.map(|u| u.bandwidths.clone()).unwrap_or_default(),
        unc.map_or(f64::NAN, |u| u.condition_number),
        report.discrepancy_reference.as_deref().unwrap_or("none"),
    ));
    // the mesh check of an estimate: its shift against the finer reference (the
    // model-discrepancy part of its interval), relative to the estimate
    if let Some(reference) = &report.discrepancy_reference {
        let shifts: Vec<String> = report
            .estimates
            .iter()
            .map(|e| {
                let rel = (e.interval.parts.discrepancy / e.estimate).abs();
                format!(
                    "{} {:.3} % ({})",
                    e.parameter.name(),
                    100.0 * rel,
                    if rel < 0.01 {
                        "< 1 %: converged"
                    } else {
                        "NOT converged"
                    }
                )
            })
            .collect();
        out.notes.push(format!(
            "mesh check: the estimate's first-order shift on the finer reference {reference}: {}",
            shifts.join(", ")
        ));
    }
    if let Some(a) = &report.adequacy {
        adequacy_output(a, data, out);
    }
    for issue in &report.issues {
        let msg = issue.message(fit);
        if issue.is_inadequacy() {
            out.inadequacies.push(msg);
        } else if issue.is_failure() {
            out.failures.push(msg);
        } else {
            out.warnings.push(msg);
        }
    }
    out.counters
        .insert("lm_iterations".into(), fit.iteration_count() as u64);
    out.counters.insert(
        "equation_error_rounds".into(),
        report.convex_rounds.len() as u64,
    );
    solve_counters(&report.counts, out);
    out.tables.push(estimates_table(report, truth));
    let it = iterations_table(fit, &params, "iterates", out);
    out.tables.push(it);
    if let Some(pred) = &report.prediction {
        let t = residuals_table(data, pred, out);
        out.tables.push(t);
    }
}

/// The `estimates` table.
fn estimates_table<P: ModelParameter>(
    report: &EstimationReport<P>,
    truth: Option<&Truth<P>>,
) -> Table {
    let e = &report.estimates;
    let col = |f: &dyn Fn(&crate::inverse::estimation::ParameterEstimate<P>) -> f64| {
        ColumnData::F64(e.iter().map(f).collect())
    };
    Table::new("estimates")
        .with(
            "parameter",
            ColumnData::Str(e.iter().map(|x| x.parameter.name().to_string()).collect()),
        )
        .with(
            "symbol",
            ColumnData::Str(e.iter().map(|x| x.parameter.symbol().to_string()).collect()),
        )
        .with(
            "unit",
            ColumnData::Str(e.iter().map(|x| x.parameter.unit().to_string()).collect()),
        )
        .with("estimate", col(&|x| x.estimate))
        .with("std", col(&|x| x.interval.std))
        .with("ci95_low", col(&|x| x.interval.low))
        .with("ci95_high", col(&|x| x.interval.high))
        .with("std_nominal_noise", col(&|x| x.interval.parts.nominal))
        .with(
            "std_residual_white",
            col(&|x| x.interval.parts.residual_white),
        )
        .with("std_hac", col(&|x| x.interval.parts.sandwich))
        .with(
            "model_discrepancy_shift",
            col(&|x| x.interval.parts.discrepancy),
        )
        .with("initial", col(&|x| x.initial))
        .with("convex_start", col(&|x| x.convex_start))
        .with(
            "truth",
            ColumnData::OptF64(
                e.iter()
                    .map(|x| truth.and_then(|t| t.value(x.parameter)))
                    .collect(),
            ),
        )
        .with(
            "identifiable",
            ColumnData::Bool(e.iter().map(|x| x.identifiable).collect()),
        )
}

/// A fit's adequacy as a note and the `adequacy` table (the channels named from `data`).
pub(crate) fn adequacy_output(
    a: &crate::inverse::adequacy::Adequacy,
    data: &crate::measurement::MeasuredData,
    out: &mut StudyOutput,
) {
    let names: Vec<&str> = data.channels.iter().map(|c| c.channel.name()).collect();
    out.notes.push(format!("adequacy: {}", a.describe(&names)));
    out.tables.push(adequacy_table(a, &names));
}

/// The `adequacy` table: per channel and over all, χ²/n, ρ_1, Ljung–Box Q, its lags and
/// p-value, the threshold and the verdict.
fn adequacy_table(a: &crate::inverse::adequacy::Adequacy, names: &[&str]) -> Table {
    let mut channel: Vec<String> = names.iter().map(|n| n.to_string()).collect();
    channel.push("all".into());
    let c = &a.channels;
    let with_all = |v: Vec<f64>, all: f64| {
        let mut v = v;
        v.push(all);
        ColumnData::F64(v)
    };
    let n = channel.len();
    Table::new("adequacy")
        .with("channel", ColumnData::Str(channel))
        .with(
            "samples",
            ColumnData::I64(
                c.iter()
                    .map(|x| x.samples as i64)
                    .chain([a.residual_count as i64])
                    .collect(),
            ),
        )
        .with(
            "chi2_per_sample",
            with_all(
                c.iter().map(|x| x.chi2_per_sample).collect(),
                a.chi2_per_residual,
            ),
        )
        .with(
            "lag1_autocorrelation",
            with_all(c.iter().map(|x| x.lag1_autocorrelation).collect(), f64::NAN),
        )
        .with(
            "ljung_box_q",
            with_all(c.iter().map(|x| x.ljung_box_q).collect(), f64::NAN),
        )
        .with(
            "ljung_box_lags",
            ColumnData::I64(c.iter().map(|x| x.lags as i64).chain([0]).collect()),
        )
        .with(
            "ljung_box_p_value",
            with_all(c.iter().map(|x| x.p_value).collect(), f64::NAN),
        )
        .with("chi2_threshold", ColumnData::F64(vec![a.threshold; n]))
        .with("adequate", ColumnData::Bool(vec![a.adequate(); n]))
}
