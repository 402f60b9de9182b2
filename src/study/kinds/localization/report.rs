//! A localization's report as notes, tables and recording items, in the plant's words: the
//! coordinate columns are named for what they are (`position_m` on the bench, `depth_m` on a
//! string), levels are `level_n_m`.

use crate::forward::ModelParameter;
use crate::inverse::localization::{ContactEstimate, LocalizationReport, ProfilePoint};
use crate::measurement::MeasuredData;
use crate::record::{ColumnData, Table};
use crate::study::kinds::inverse_common::solve_counters;
use crate::study::output::{RecordItem, StudyOutput};
use crate::study::plant::{PlantWords, Truth};

use super::CrbAtTruth;

/// One row: what this localization found, its truth, its information limit and its position
/// goal's length fraction, collected over the cases of a Monte Carlo into the error summary.
pub fn result_table<P: ModelParameter>(
    words: &PlantWords,
    report: &LocalizationReport<P>,
    truth: Option<&Truth<P>>,
    crb: Option<CrbAtTruth>,
    goal_fraction_of_length: f64,
) -> Table {
    let best = report.best();
    let nan = f64::NAN;
    let get = |f: &dyn Fn(&ContactEstimate) -> f64| ColumnData::F64(vec![best.map_or(nan, f)]);
    let contact = truth.and_then(|t| t.contact(0));
    let best_fit = best.map(|b| &report.refinements[b.refinement].fit);
    let s = &report.seconds;
    let c = |prefix: &str, suffix: &str| words.column(prefix, suffix);
    let table = Table::new("localization_result")
        .with(words.length_column, ColumnData::F64(vec![report.length_m]))
        .with(
            "goal_fraction_of_length",
            ColumnData::F64(vec![goal_fraction_of_length]),
        )
        .with(
            "detected",
            ColumnData::Bool(vec![report.detection.is_some_and(|d| d.detected)]),
        )
        .with(
            "reported_minima",
            ColumnData::I64(vec![report.contacts.len() as i64]),
        )
        .with(
            "statistic",
            ColumnData::F64(vec![report.detection.map_or(nan, |d| d.statistic)]),
        )
        .with(
            "threshold",
            ColumnData::F64(vec![report.detection.map_or(nan, |d| d.threshold)]),
        )
        .with(c("", "_m"), get(&|b| b.position_m))
        .with(c("", "_ci95_low_m"), get(&|b| b.position.low))
        .with(c("", "_ci95_high_m"), get(&|b| b.position.high))
        .with("level_n_m", get(&|b| b.level_n_m))
        .with("level_ci95_low_n_m", get(&|b| b.level.low))
        .with("level_ci95_high_n_m", get(&|b| b.level.high))
        .with(
            "fit_status",
            ColumnData::Str(vec![
                best_fit.map_or("none".to_string(), |f| f.status.to_string())
            ]),
        )
        .with(
            "fit_converged",
            ColumnData::Bool(vec![best_fit.is_some_and(|f| f.status.is_converged())]),
        )
        .with(
            "localization_s",
            ColumnData::F64(vec![
                s.null + s.screening + s.refinement + s.profile + s.uncertainty,
            ]),
        )
        .with("null_fit_s", ColumnData::F64(vec![s.null]))
        .with("screening_s", ColumnData::F64(vec![s.screening]))
        .with("refinement_s", ColumnData::F64(vec![s.refinement]))
        .with("profile_s", ColumnData::F64(vec![s.profile]))
        .with(
            "retry_beside_profile_s",
            ColumnData::F64(vec![s.retry_beside_profile]),
        )
        .with("uncertainty_s", ColumnData::F64(vec![s.uncertainty]))
        .with(
            "sensitivity_solves",
            ColumnData::I64(vec![report.counts.sensitivity_solves as i64]),
        )
        .with(
            "plain_solves",
            ColumnData::I64(vec![report.counts.plain_solves as i64]),
        )
        .with(
            "seconds_per_sensitivity_solve",
            ColumnData::F64(vec![report.counts.seconds_per_sensitivity_solve()]),
        )
        .with(
            "seconds_per_plain_solve",
            ColumnData::F64(vec![report.counts.seconds_per_plain_solve()]),
        )
        .with(
            c("truth_", "_m"),
            ColumnData::F64(vec![contact.map_or(nan, |t| t.0)]),
        )
        .with(
            "truth_level_n_m",
            ColumnData::F64(vec![contact.map_or(nan, |t| t.1)]),
        )
        .with(
            c("crb_", "_std_m"),
            ColumnData::F64(vec![crb.map_or(nan, |c| c.0)]),
        )
        .with(
            "crb_level_std_rel",
            ColumnData::F64(vec![crb.map_or(nan, |c| c.1)]),
        );
    with_nuisance_columns(table, report, truth)
}

/// Per nuisance unknown: `nuisance_<name>` (the best contact's estimate), its 95 % interval
/// and the truth (`truth_<name>`; NaN where unknown).
fn with_nuisance_columns<P: ModelParameter>(
    mut table: Table,
    report: &LocalizationReport<P>,
    truth: Option<&Truth<P>>,
) -> Table {
    let best = report.best();
    for (k, u) in report.nuisance.iter().enumerate() {
        let name = u.parameter.name();
        let est = best.and_then(|b| b.nuisance.get(k));
        let value = |f: &dyn Fn(&crate::inverse::localization::NuisanceEstimate) -> f64| {
            ColumnData::F64(vec![est.map_or(f64::NAN, f)])
        };
        table = table
            .with(format!("nuisance_{name}"), value(&|e| e.value))
            .with(
                format!("nuisance_{name}_ci95_low"),
                value(&|e| e.interval.low),
            )
            .with(
                format!("nuisance_{name}_ci95_high"),
                value(&|e| e.interval.high),
            )
            .with(
                format!("truth_{name}"),
                ColumnData::F64(vec![truth
                    .and_then(|t| t.value(u.parameter))
                    .unwrap_or(f64::NAN)]),
            );
    }
    table
}

/// The report's notes, warnings and failures, tables and recording items.
pub fn write_report<P: ModelParameter>(
    words: &PlantWords,
    report: &LocalizationReport<P>,
    data: &MeasuredData,
    truth: Option<&Truth<P>>,
    out: &mut StudyOutput,
) {
    let mut notes = Vec::new();
    calibration_output(report, &mut notes, out);
    stage_notes(report, &mut notes);
    notes.extend(report.interval_notes.iter().cloned());
    out.notes.extend(notes.iter().map(|n| words.say(n)));
    for issue in &report.issues {
        let message = words.say(&issue.message());
        if matches!(
            issue,
            crate::inverse::localization::LocalizationIssue::ModelInadequate(_)
                | crate::inverse::localization::LocalizationIssue::CountUndecided { .. }
        ) {
            out.inadequacies.push(message);
        } else if issue.is_failure() {
            out.failures.push(message);
        } else {
            out.warnings.push(message);
        }
    }
    if let Some(a) = &report.adequacy {
        crate::study::kinds::estimate::adequacy_output(a, data, out);
    }
    out.tables.push(estimate_table(words, report, truth));
    if !report.nuisance.is_empty() {
        out.tables.push(nuisance_table(report, truth));
    }
    screening_output(words, report, out);
    profile_output(words, report, out);
    signal_series(words, report, data, out);
    solve_counters(&report.counts, out);
    out.counters
        .insert("forward_solves".into(), report.counts.total_solves());
    out.notes.push(words.say(&timing_note(report)));
}

/// The calibration's note and table.
fn calibration_output<P: ModelParameter>(
    report: &LocalizationReport<P>,
    notes: &mut Vec<String>,
    out: &mut StudyOutput,
) {
    let Some(cal) = &report.calibration else {
        return;
    };
    notes.push(format!(
        "calibration ({}; {} iterations): {}",
        cal.fit.status,
        cal.fit.iteration_count(),
        cal.values
            .iter()
            .map(|v| format!("{} = {:.5} ± {:.5}", v.parameter.name(), v.value, v.std))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    let v = &cal.values;
    out.tables.push(
        Table::new("calibration")
            .with(
                "parameter",
                ColumnData::Str(v.iter().map(|v| v.parameter.name().to_string()).collect()),
            )
            .with(
                "value",
                ColumnData::F64(v.iter().map(|v| v.value).collect()),
            )
            .with("std", ColumnData::F64(v.iter().map(|v| v.std).collect()))
            .with(
                "held_in_localization",
                ColumnData::Bool(v.iter().map(|v| v.held).collect()),
            ),
    );
}

/// What each stage did, in words (the bench's: the caller translates).
fn stage_notes<P: ModelParameter>(report: &LocalizationReport<P>, notes: &mut Vec<String>) {
    if let Some(s) = &report.screening {
        notes.push(format!(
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
    if report.screening.is_none() && !report.held.is_empty() {
        notes.push(format!(
            "screening by held fits (localization.screening = \"held_fits\"): x_c held at each of {} candidates, level and nuisance fitted; these are the coarse misfit profile",
            report.held.len()
        ));
    }
    for h in &report.held {
        notes.push(format!(
            "x_c held at {:.3} m: T_c0 = {:.4} N m, cost {:.1}{}",
            h.position_m,
            h.fit.estimate[0],
            h.fit.cost,
            if h.refined {
                ""
            } else {
                " (not refined further)"
            }
        ));
    }
    if let Some(v) = report.widened_at_variance {
        notes.push(format!(
            "lack of fit after the shortlist (residual variance {v:.2} times the noise, above localization.lack_of_fit_ratio): held fits at every screening candidate"
        ));
    }
    if !report.restarts_m.is_empty() {
        notes.push(format!(
            "the misfit profile is below the best refinement at x_c = {:?} m: refined from there too",
            report
                .restarts_m
                .iter()
                .map(|x| (x * 1e3).round() / 1e3)
                .collect::<Vec<_>>()
        ));
    }
    for r in &report.refinements {
        notes.push(format!(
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
    if let Some(t) = &report.tolerance_retry {
        notes.push(format!(
            "the best refinement stopped short of convergence at rtol {:.0e} (x_c = {:.4} m, cost {:.1}: {}); refined once more from there at rtol {:.0e} (localization.stalled_rtol_factor): {}",
            t.rtol[0],
            t.stalled_position_m,
            t.stalled_cost,
            t.stalled_status,
            t.rtol[1],
            if t.accepted {
                "taken; the dense profile and the intervals use the tighter tolerances (its refinement is listed above)"
            } else {
                "not taken (it neither converged nor ended lower)"
            }
        ));
    }
    notes.push(match &report.detection {
        Some(d) => format!(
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
        ),
        None => "no contact detected (no refinement gained over the contact-free fit)".into(),
    });
}

/// The `contact_estimate` table: every reported minimum with its intervals and the truth.
fn estimate_table<P: ModelParameter>(
    words: &PlantWords,
    report: &LocalizationReport<P>,
    truth: Option<&Truth<P>>,
) -> Table {
    let contact = truth.and_then(|t| t.contact(0));
    let c = &report.contacts;
    let f = |g: &dyn Fn(&ContactEstimate) -> f64| ColumnData::F64(c.iter().map(g).collect());
    let col = |prefix: &str, suffix: &str| words.column(prefix, suffix);
    Table::new("contact_estimate")
        .with(
            "contact",
            ColumnData::I64(c.iter().map(|e| e.rank as i64).collect()),
        )
        .with(col("", "_m"), f(&|e| e.position_m))
        .with(col("", "_std_m"), f(&|e| e.position.std))
        .with(col("", "_ci95_low_m"), f(&|e| e.position.low))
        .with(col("", "_ci95_high_m"), f(&|e| e.position.high))
        .with("level_n_m", f(&|e| e.level_n_m))
        .with("level_std_n_m", f(&|e| e.level.std))
        .with("level_ci95_low_n_m", f(&|e| e.level.low))
        .with("level_ci95_high_n_m", f(&|e| e.level.high))
        .with("misfit", f(&|e| e.misfit))
        .with(
            col("truth_", "_m"),
            ColumnData::OptF64(vec![contact.map(|t| t.0); c.len()]),
        )
        .with(
            "truth_level_n_m",
            ColumnData::OptF64(vec![contact.map(|t| t.1); c.len()]),
        )
}

/// The `nuisance_estimate` table: each nuisance unknown without a contact (the contact-free
/// fit) and with the best contact, its interval there, and the truth.
fn nuisance_table<P: ModelParameter>(
    report: &LocalizationReport<P>,
    truth: Option<&Truth<P>>,
) -> Table {
    let best = report.best();
    let n = &report.nuisance;
    let with = |f: &dyn Fn(&crate::inverse::localization::NuisanceEstimate) -> f64| {
        ColumnData::F64(
            (0..n.len())
                .map(|k| best.and_then(|b| b.nuisance.get(k)).map_or(f64::NAN, f))
                .collect(),
        )
    };
    Table::new("nuisance_estimate")
        .with(
            "parameter",
            ColumnData::Str(n.iter().map(|u| u.parameter.name().to_string()).collect()),
        )
        .with(
            "unit",
            ColumnData::Str(n.iter().map(|u| u.parameter.unit().to_string()).collect()),
        )
        .with(
            "contact_free_fit",
            ColumnData::F64(n.iter().map(|u| u.initial).collect()),
        )
        .with("estimate", with(&|e| e.value))
        .with("std", with(&|e| e.interval.std))
        .with("ci95_low", with(&|e| e.interval.low))
        .with("ci95_high", with(&|e| e.interval.high))
        .with(
            "truth",
            ColumnData::OptF64(
                n.iter()
                    .map(|u| truth.and_then(|t| t.value(u.parameter)))
                    .collect(),
            ),
        )
}

/// The `contact_screening` table and its levels along the coordinate.
fn screening_output<P: ModelParameter>(
    words: &PlantWords,
    report: &LocalizationReport<P>,
    out: &mut StudyOutput,
) {
    let Some(s) = &report.screening else {
        return;
    };
    let mut order: Vec<usize> = (0..s.positions_m.len()).collect();
    order.sort_by(|a, b| s.linear_profile[*a].total_cmp(&s.linear_profile[*b]));
    let mut rank = vec![0i64; s.positions_m.len()];
    for (r, j) in order.into_iter().enumerate() {
        rank[j] = r as i64 + 1;
    }
    out.tables.push(
        Table::new("contact_screening")
            .with(
                words.column("", "_m"),
                ColumnData::F64(s.positions_m.clone()),
            )
            .with("level_n_m", ColumnData::F64(s.levels_n_m.clone()))
            .with(
                "linearized_misfit",
                ColumnData::F64(s.linear_profile.clone()),
            )
            .with("rank", ColumnData::I64(rank)),
    );
    out.record.push(RecordItem::Curve {
        entity: format!("{}/screening_levels", words.contact_slug()),
        label: words.say("convex screening level per candidate [N m]"),
        x_axis: words.axis,
        xs: s.positions_m.clone(),
        ys: s.levels_n_m.clone(),
    });
}

/// The coarse misfit profile and the dense one about the best, by coordinate: a table and a
/// curve.
fn profile_output<P: ModelParameter>(
    words: &PlantWords,
    report: &LocalizationReport<P>,
    out: &mut StudyOutput,
) {
    let mut points: Vec<(&ProfilePoint, bool)> = report
        .profile
        .iter()
        .map(|p| (p, false))
        .chain(report.zoom.iter().map(|p| (p, true)))
        .collect();
    points.sort_by(|a, b| a.0.position_m.total_cmp(&b.0.position_m));
    let px: Vec<f64> = points.iter().map(|p| p.0.position_m).collect();
    let pm: Vec<f64> = points.iter().map(|p| p.0.fit.cost).collect();
    out.record.push(RecordItem::Curve {
        entity: format!("{}/misfit_profile", words.contact_slug()),
        label: words.say("best misfit at fixed x_c"),
        x_axis: words.axis,
        xs: px.clone(),
        ys: pm.clone(),
    });
    out.tables.push(
        Table::new("misfit_profile")
            .with(words.column("", "_m"), ColumnData::F64(px))
            .with("misfit", ColumnData::F64(pm))
            .with(
                "converged",
                ColumnData::Bool(
                    points
                        .iter()
                        .map(|p| p.0.fit.status.is_converged())
                        .collect(),
                ),
            )
            .with(
                "iterations",
                ColumnData::I64(
                    points
                        .iter()
                        .map(|p| p.0.fit.iteration_count() as i64)
                        .collect(),
                ),
            )
            .with(
                "dense",
                ColumnData::Bool(points.iter().map(|p| p.1).collect()),
            ),
    );
}

/// Per channel: measured, the contact-free fit and the best contact overlaid, the residuals of
/// both below (units in the channel name).
fn signal_series<P: ModelParameter>(
    words: &PlantWords,
    report: &LocalizationReport<P>,
    data: &MeasuredData,
    out: &mut StudyOutput,
) {
    let slug = words.contact_slug();
    for (ci, ch) in data.channels.iter().enumerate() {
        let name = ch.channel.name();
        let mut series = vec![("measured".to_string(), ch.values.clone())];
        if let Some(p) = &report.null_prediction {
            series.push((format!("predicted_{slug}_free"), p[ci].clone()));
        }
        if let Some(p) = &report.best_prediction {
            series.push((format!("predicted_best_{slug}"), p[ci].clone()));
        }
        for (what, values) in series {
            if what != "measured" {
                out.record.push(RecordItem::SeriesByTime {
                    entity: format!("residuals/{name}/{}", what.trim_start_matches("predicted_")),
                    timeline: "time".into(),
                    times_s: data.time_s.clone(),
                    values: values.iter().zip(&ch.values).map(|(p, m)| p - m).collect(),
                });
            }
            out.record.push(RecordItem::SeriesByTime {
                entity: format!("signals/{name}/{what}"),
                timeline: "time".into(),
                times_s: data.time_s.clone(),
                values,
            });
        }
    }
}

/// The run's time per stage and its forward solves.
fn timing_note<P: ModelParameter>(report: &LocalizationReport<P>) -> String {
    let s = &report.seconds;
    format!(
        "localization in {:.2} s with {} forward solves ({} with sensitivities, {:.3} s each; {} plain, {:.3} s each): contact-free fit {:.2} s, screening {:.2} s, refinement {:.2} s, profile {:.2} s{}, uncertainty {:.2} s",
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
        if s.retry_beside_profile > 0.0 {
            format!(
                " (beside it, {:.2} s of the retry at tighter tolerances and its interval's solves)",
                s.retry_beside_profile
            )
        } else {
            String::new()
        },
        s.uncertainty
    )
}
