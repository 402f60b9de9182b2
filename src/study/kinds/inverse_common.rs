//! Pieces shared by the inverse tasks' outputs: the tables of a fit's trace and residuals, and
//! the solve counters.

use crate::forward::ModelParameter;
use crate::inverse::fit::FitReport;
use crate::measurement::MeasuredData;
use crate::record::{ColumnData, Table};
use crate::study::output::{RecordItem, StudyOutput};

/// The `iterations` table of a fit and its series on the `iteration` timeline.
pub fn iterations_table<P: ModelParameter>(
    fit: &FitReport,
    parameters: &[P],
    prefix: &str,
    out: &mut StudyOutput,
) -> Table {
    let index: Vec<i64> = fit.iterations.iter().map(|i| i.iteration as i64).collect();
    let mut it = Table::new("iterations")
        .with("iteration", ColumnData::I64(index.clone()))
        .with(
            "cost",
            ColumnData::F64(fit.iterations.iter().map(|i| i.cost).collect()),
        )
        .with(
            "gradient_norm",
            ColumnData::F64(fit.iterations.iter().map(|i| i.gradient_norm).collect()),
        );
    for (q, p) in parameters.iter().enumerate() {
        let values: Vec<f64> = fit.iterations.iter().map(|i| i.parameters[q]).collect();
        it = it.with(p.name(), ColumnData::F64(values.clone()));
        out.record.push(RecordItem::SeriesByIndex {
            entity: format!("{prefix}/{}", p.name()),
            timeline: "iteration".into(),
            index: index.clone(),
            values,
        });
    }
    // the cost falls by decades: log10 so that the viewer's linear axis shows it
    out.record.push(RecordItem::SeriesByIndex {
        entity: format!("{prefix}/log10_cost"),
        timeline: "iteration".into(),
        index: index.clone(),
        values: fit
            .iterations
            .iter()
            .map(|i| i.cost.max(1e-300).log10())
            .collect(),
    });
    out.record.push(RecordItem::SeriesByIndex {
        entity: format!("{prefix}/log10_gradient_norm"),
        timeline: "iteration".into(),
        index,
        values: fit
            .iterations
            .iter()
            .map(|i| i.gradient_norm.max(1e-300).log10())
            .collect(),
    });
    it
}

/// The `residuals` table (measured, predicted, residual per channel) and its series.
pub fn residuals_table(
    data: &MeasuredData,
    predicted: &[Vec<f64>],
    out: &mut StudyOutput,
) -> Table {
    let m = data.len();
    let (mut ch, mut tt, mut meas_v, mut pred_v, mut res_v) =
        (vec![], vec![], vec![], vec![], vec![]);
    for (ci, c) in data.channels.iter().enumerate() {
        let pred = &predicted[ci];
        for k in 0..m {
            ch.push(c.channel.name().to_string());
            tt.push(data.time_s[k]);
            meas_v.push(c.values[k]);
            pred_v.push(pred[k]);
            res_v.push(pred[k] - c.values[k]);
        }
        for (what, values) in [("measured", c.values.clone()), ("predicted", pred.clone())] {
            out.record.push(RecordItem::SeriesByTime {
                entity: format!("signals/{}/{what}", c.channel.name()),
                timeline: "time".into(),
                times_s: data.time_s.clone(),
                values,
            });
        }
        out.record.push(RecordItem::SeriesByTime {
            entity: format!("residuals/{}", c.channel.name()),
            timeline: "time".into(),
            times_s: data.time_s.clone(),
            values: (0..m).map(|k| pred[k] - c.values[k]).collect(),
        });
    }
    Table::new("residuals")
        .with("channel", ColumnData::Str(ch))
        .with("time_s", ColumnData::F64(tt))
        .with("measured", ColumnData::F64(meas_v))
        .with("predicted", ColumnData::F64(pred_v))
        .with("residual", ColumnData::F64(res_v))
}

/// Solve counters into the output (`<prefix>plain_solves`, …, seconds per solve as µs).
pub fn solve_counters(counts: &crate::inverse::problem::SolveCounts, out: &mut StudyOutput) {
    out.counters
        .insert("plain_solves".into(), counts.plain_solves);
    out.counters
        .insert("sensitivity_solves".into(), counts.sensitivity_solves);
    out.counters
        .insert("failed_solves".into(), counts.failed_solves);
    if counts.plain_solves > 0 {
        out.counters.insert(
            "microseconds_per_plain_solve".into(),
            (1e6 * counts.seconds_per_plain_solve()).round() as u64,
        );
    }
    if counts.sensitivity_solves > 0 {
        out.counters.insert(
            "microseconds_per_sensitivity_solve".into(),
            (1e6 * counts.seconds_per_sensitivity_solve()).round() as u64,
        );
    }
    if counts.failed_solves > 0 {
        out.notes.push(format!(
            "{} forward solves failed inside the optimizers (each a rejected step)",
            counts.failed_solves
        ));
    }
}
