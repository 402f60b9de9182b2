//! Study kind `estimate`: spec → [`crate::inverse::estimate`] → tables `estimates`,
//! `iterations`, `residuals`, notes and the recording.

use super::inverse_common::{
    iterations_table, measured_data, operators, read_truth, residuals_table, solve_counters,
};
use crate::error::Error;
use crate::forward::ModelParameter;
use crate::inverse::estimation::{estimate, EstimationReport};
use crate::record::{ColumnData, Table};
use crate::study::output::StudyOutput;
use crate::study::spec::common::unknowns_of;
use crate::study::spec::EstimateSpec;
use crate::study::Study;

/// Runs `estimate`.
pub fn run(study: &Study, spec: &EstimateSpec) -> Result<StudyOutput, Error> {
    let spinner = crate::progress::spinner(&format!("{}: estimation", study.name));
    let measurement = spec.measurement.read().map_err(Error::Run)?;
    let truth = spec
        .measurement
        .truth
        .as_deref()
        .map(read_truth)
        .transpose()?;
    let data = measured_data(&measurement, &spec.noise)?;
    let experiment = spec.experiment.experiment().map_err(Error::Run)?;
    let (operator, reference) = operators(&spec.estimator, study.bench()?, &experiment)?;
    let unknowns =
        unknowns_of(&spec.unknowns).map_err(|(k, r)| Error::Run(format!("unknowns.{k}: {r}")))?;
    let report = estimate(
        &operator,
        Some(&reference),
        data.clone(),
        unknowns,
        &spec.estimation,
    );
    spinner.finish_and_clear();
    let mut out = StudyOutput::default();
    write_report(&report, &data, truth.as_ref(), &mut out);
    Ok(out)
}

pub(crate) fn write_report<P: ModelParameter>(
    report: &EstimationReport<P>,
    data: &crate::measurement::MeasuredData,
    truth: Option<&std::collections::BTreeMap<String, f64>>,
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
    for issue in &report.issues {
        let msg = issue.message(fit);
        if issue.is_failure() {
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
    truth: Option<&std::collections::BTreeMap<String, f64>>,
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
                    .map(|x| truth.and_then(|t| t.get(x.parameter.name()).copied()))
                    .collect(),
            ),
        )
        .with(
            "identifiable",
            ColumnData::Bool(e.iter().map(|x| x.identifiable).collect()),
        )
}
