//! Study kind `contact_localization`: spec → [`crate::inverse::localize`] → tables
//! `contact_estimate`, `contact_screening`, `misfit_profile`, `calibration`, notes and the
//! recording.

use std::collections::BTreeMap;

use super::inverse_common::{measured_data, operators, read_truth, solve_counters, truth_table};
use crate::error::Error;
use crate::forward::ModelParameter;
use crate::inverse::localization::{localize, Calibration, LocalizationReport};
use crate::measurement::Measurement;
use crate::record::{ColumnData, Table};
use crate::study::output::{RecordItem, StudyOutput};
use crate::study::spec::common::unknowns_of;
use crate::study::spec::ContactLocalizationSpec;
use crate::study::Study;

/// Runs `contact_localization`.
pub fn run(study: &Study, spec: &ContactLocalizationSpec) -> Result<StudyOutput, Error> {
    let mut out = StudyOutput::default();
    let (measurement, truth) = match (&spec.measurement, &spec.truth_model) {
        (Some(m), _) => (
            m.read().map_err(Error::Run)?,
            m.truth.as_deref().map(read_truth).transpose()?,
        ),
        (None, Some(truth_model)) => {
            let data = super::synthetic::synthesize(
                &study.bench,
                &spec.experiment,
                truth_model,
                &spec.truth_contact,
                &spec.noise,
                &mut out,
            )?;
            out.tables.push(data.measurement.to_table("measurement"));
            out.tables.push(truth_table(&data.truth));
            let map: BTreeMap<String, f64> =
                data.truth.iter().map(|t| (t.name.clone(), t.value)).collect();
            (data.measurement, Some(map))
        }
        (None, None) => {
            return Err(Error::Run(
                "no data: the study names neither [measurement] nor [truth_model]".into(),
            ))
        }
    };
    let data = measured_data(&measurement, &spec.noise)?;
    let experiment = spec.experiment.experiment().map_err(Error::Run)?;
    let (operator, reference) = operators(&spec.estimator, &study.bench, &experiment)?;
    let nuisance = unknowns_of(&spec.unknowns)
        .map_err(|(k, r)| Error::Run(format!("unknowns.{k}: {r}")))?;
    let calibration = match &spec.calibration {
        Some(c) => {
            let m = Measurement::read(&c.measurement).map_err(|e| Error::Run(e.to_string()))?;
            Some(Calibration {
                data: measured_data(&m, &spec.noise)?,
                held: spec.held(),
            })
        }
        None => None,
    };
    let spinner = crate::progress::spinner(&format!("{}: localization", study.name));
    let stage = |s: &str| crate::progress::stage(&spinner, &format!("{}: {s}", study.name));
    let report = localize(
        &operator,
        Some(&reference),
        data.clone(),
        nuisance,
        calibration,
        &spec.localization,
        &stage,
    );
    spinner.finish_and_clear();
    if let Some(c) = &spec.calibration {
        out.notes.push(format!("calibration data: {}", c.measurement.display()));
    }
    write_report(&report, &data, truth.as_ref(), &mut out);
    Ok(out)
}

fn write_report<P: ModelParameter>(
    report: &LocalizationReport<P>,
    data: &crate::measurement::MeasuredData,
    truth: Option<&BTreeMap<String, f64>>,
    out: &mut StudyOutput,
) {
    if let Some(cal) = &report.calibration {
        out.notes.push(format!(
            "calibration ({}; {} iterations): {}",
            cal.fit.status,
            cal.fit.iteration_count(),
            cal.values
                .iter()
                .map(|v| format!("{} = {:.5} ± {:.5}", v.parameter.name(), v.value, v.std))
                .collect::<Vec<_>>()
                .join(", ")
        ));
        out.tables.push(
            Table::new("calibration")
                .with(
                    "parameter",
                    ColumnData::Str(cal.values.iter().map(|v| v.parameter.name().to_string()).collect()),
                )
                .with("value", ColumnData::F64(cal.values.iter().map(|v| v.value).collect()))
                .with("std", ColumnData::F64(cal.values.iter().map(|v| v.std).collect()))
                .with(
                    "held_in_localization",
                    ColumnData::Bool(cal.values.iter().map(|v| v.held).collect()),
                ),
        );
    }
    if let Some(s) = &report.screening {
        out.notes.push(format!(
            "screening ({} candidates, {}): linearized contact-free cost {:.1}, shortlist {:?} m",
            s.positions_m.len(),
            match &s.convex {
                Ok(it) => format!("convex program solved in {it} iterations"),
                Err(e) => format!("convex program failed: {e}"),
            },
            s.no_contact_cost,
            report
                .shortlist
                .iter()
                .map(|&j| (s.positions_m[j] * 1e3).round() / 1e3)
                .collect::<Vec<_>>()
        ));
    }
    for h in &report.held {
        out.notes.push(format!(
            "x_c held at {:.3} m: T_c0 = {:.4} N m, cost {:.1}{}",
            h.position_m,
            h.fit.estimate[0],
            h.fit.cost,
            if h.refined { "" } else { " (not refined further)" }
        ));
    }
    if !report.restarts_m.is_empty() {
        out.notes.push(format!(
            "the misfit profile is below the best refinement at x_c = {:?} m: refined from there too",
            report
                .restarts_m
                .iter()
                .map(|x| (x * 1e3).round() / 1e3)
                .collect::<Vec<_>>()
        ));
    }
    for r in &report.refinements {
        out.notes.push(format!(
            "refinement from x_c = {:.3} m, T_c0 = {:.4} N m: x_c = {:.4} m, T_c0 = {:.4} N m, cost {:.1} after {} iterations ({})",
            r.start_position_m,
            r.start_level_n_m,
            r.fit.estimate[0],
            r.fit.estimate[1],
            r.fit.cost,
            r.fit.iteration_count(),
            r.fit.status
        ));
    }
    match &report.detection {
        Some(d) => out.notes.push(format!(
            "contact-free cost {:.1}, best with a contact {:.1}: likelihood-ratio statistic {:.1} (residual variance {:.2}); {}",
            d.no_contact_cost,
            d.best_cost,
            d.statistic,
            d.residual_variance,
            if d.detected {
                "a contact is detected".to_string()
            } else {
                format!(
                    "no contact detected (statistic below the chi2(2) quantile {:.2} of the false-alarm probability)",
                    d.threshold
                )
            }
        )),
        None => out.notes.push("no contact detected (no refinement gained over the contact-free fit)".into()),
    }
    out.notes.extend(report.interval_notes.iter().cloned());
    for issue in &report.issues {
        if issue.is_failure() {
            out.failures.push(issue.message());
        } else {
            out.warnings.push(issue.message());
        }
    }
    // tables
    let truth_x = truth.and_then(|t| t.get("contact1_position_m").copied());
    let truth_t = truth.and_then(|t| t.get("contact1_level_n_m").copied());
    let c = &report.contacts;
    let f = |g: &dyn Fn(&crate::inverse::localization::ContactEstimate) -> f64| {
        ColumnData::F64(c.iter().map(g).collect())
    };
    out.tables.push(
        Table::new("contact_estimate")
            .with("contact", ColumnData::I64(c.iter().map(|e| e.rank as i64).collect()))
            .with("position_m", f(&|e| e.position_m))
            .with("position_std_m", f(&|e| e.position.std))
            .with("ci95_low_m", f(&|e| e.position.low))
            .with("ci95_high_m", f(&|e| e.position.high))
            .with("torque_nm", f(&|e| e.level_n_m))
            .with("torque_std_nm", f(&|e| e.level.std))
            .with("torque_ci95_low_nm", f(&|e| e.level.low))
            .with("torque_ci95_high_nm", f(&|e| e.level.high))
            .with("misfit", f(&|e| e.misfit))
            .with("truth_position_m", ColumnData::OptF64(vec![truth_x; c.len()]))
            .with("truth_torque_nm", ColumnData::OptF64(vec![truth_t; c.len()])),
    );
    if let Some(s) = &report.screening {
        let mut order: Vec<usize> = (0..s.positions_m.len()).collect();
        order.sort_by(|a, b| s.linear_profile[*a].total_cmp(&s.linear_profile[*b]));
        let mut rank = vec![0i64; s.positions_m.len()];
        for (r, j) in order.into_iter().enumerate() {
            rank[j] = r as i64 + 1;
        }
        out.tables.push(
            Table::new("contact_screening")
                .with("position_m", ColumnData::F64(s.positions_m.clone()))
                .with("level_nm", ColumnData::F64(s.levels_n_m.clone()))
                .with("linearized_misfit", ColumnData::F64(s.linear_profile.clone()))
                .with("rank", ColumnData::I64(rank)),
        );
        out.record.push(RecordItem::Curve {
            entity: "contact/screening_levels".into(),
            label: "convex screening level per candidate [N m]".into(),
            xs: s.positions_m.clone(),
            ys: s.levels_n_m.clone(),
        });
    }
    let px: Vec<f64> = report.profile.iter().map(|p| p.position_m).collect();
    let pm: Vec<f64> = report.profile.iter().map(|p| p.fit.cost).collect();
    out.record.push(RecordItem::Curve {
        entity: "contact/misfit_profile".into(),
        label: "best misfit at fixed x_c".into(),
        xs: px.clone(),
        ys: pm.clone(),
    });
    out.tables.push(
        Table::new("misfit_profile")
            .with("position_m", ColumnData::F64(px))
            .with("misfit", ColumnData::F64(pm)),
    );
    if let Some(pred) = &report.best_prediction {
        for (ci, ch) in data.channels.iter().enumerate() {
            out.record.push(RecordItem::SeriesByTime {
                entity: format!("signals/{}/predicted", ch.channel.name()),
                timeline: "time".into(),
                times_s: data.time_s.clone(),
                values: pred[ci].clone(),
            });
        }
    }
    solve_counters(&report.counts, out);
    out.counters
        .insert("forward_solves".into(), report.counts.total_solves());
    let s = &report.seconds;
    out.notes.push(format!(
        "localization in {:.2} s with {} forward solves ({} with sensitivities, {:.3} s each; {} plain, {:.3} s each): contact-free fit {:.2} s, screening {:.2} s, refinement {:.2} s, profile {:.2} s, uncertainty {:.2} s",
        s.null + s.screening + s.refinement + s.profile + s.uncertainty,
        report.counts.total_solves(),
        report.counts.sensitivity_solves,
        report.counts.seconds_per_sensitivity_solve(),
        report.counts.plain_solves,
        report.counts.seconds_per_plain_solve(),
        s.null,
        s.screening,
        s.refinement,
        s.profile,
        s.uncertainty
    ));
}
