//! Study kind `information_limit`: σ_CRB(x_c) along the shaft ([`crate::inverse::information`])
//! from the truth model's Fisher information, per contact level and nuisance set.

use rayon::prelude::*;

use crate::coupled::parameters::BenchParameter;
use crate::error::Error;
use crate::forward::bench::BenchOperator;
use crate::forward::{Channel, ContactOperator};
use crate::inverse::information::cramer_rao;
use crate::record::{ColumnData, Table};
use crate::study::output::{RecordItem, StudyOutput, XAxis};
use crate::study::spec::InformationLimitSpec;
use crate::study::Study;

/// One row of the bound.
struct Row {
    set: String,
    level: f64,
    x: f64,
    sigma_x: f64,
    sigma_level_rel: f64,
    worst_correlation: f64,
    worst_with: String,
}

/// The name of a nuisance set in the table: its parameters joined by `+`, or `none`.
fn set_name(set: &[String]) -> String {
    if set.is_empty() {
        "none".into()
    } else {
        set.join("+")
    }
}

/// Runs `information_limit`.
pub fn run(study: &Study, spec: &InformationLimitSpec) -> Result<StudyOutput, Error> {
    let experiment = spec.experiment.experiment().map_err(Error::Run)?;
    let truth = BenchOperator::new(
        spec.truth_model.build(study.bench()?)?,
        experiment,
        spec.truth_model.settings(),
    );
    let l = study.bench()?.shaft_length_m;
    let positions = spec.information.positions_m(l);
    let channels: Vec<(Channel, f64)> = spec
        .noise
        .channels
        .iter()
        .map(|&c| (c, spec.noise.sigma(c)))
        .collect();
    let mut cases = Vec::new();
    for set in &spec.information.nuisance_sets {
        for &level in &spec.information.levels_n_m {
            for &x in &positions {
                cases.push((set.clone(), level, x));
            }
        }
    }
    let spinner = crate::progress::spinner(&format!("{}: Fisher information", study.name));
    let started = std::time::Instant::now();
    let rows: Vec<Result<Row, Error>> = cases
        .par_iter()
        .map(|(set, level, x)| {
            let mut op = truth.clone();
            op.add_contact(*x, *level);
            let mut wrt = vec![op.contact_position(0), op.contact_level(0)];
            wrt.extend(set.iter().filter_map(|n| BenchParameter::from_name(n)));
            let crb = cramer_rao(&op, &channels, &wrt)?;
            let (worst_correlation, worst_with) = (2..wrt.len())
                .map(|q| (crb.correlation[0][q], wrt[q].name().to_string()))
                .max_by(|a, b| a.0.abs().total_cmp(&b.0.abs()))
                .unwrap_or((f64::NAN, String::new()));
            Ok(Row {
                set: set_name(set),
                level: *level,
                x: *x,
                sigma_x: crb.std[0],
                sigma_level_rel: crb.std[1] / level,
                worst_correlation,
                worst_with,
            })
        })
        .collect();
    spinner.finish_and_clear();
    // a position whose truth cannot be integrated (a chattering contact: the step limit) is a
    // row without a bound and a warning; the other rows stand
    let mut out = StudyOutput::default();
    let rows: Vec<Row> = rows
        .into_iter()
        .zip(&cases)
        .map(|(r, (set, level, x))| {
            r.unwrap_or_else(|e| {
                out.warnings.push(format!(
                    "no bound at x_c = {x:.4} m, level {level} N m: {e}"
                ));
                Row {
                    set: set_name(set),
                    level: *level,
                    x: *x,
                    sigma_x: f64::NAN,
                    sigma_level_rel: f64::NAN,
                    worst_correlation: f64::NAN,
                    worst_with: String::new(),
                }
            })
        })
        .collect();
    out.counters
        .insert("sensitivity_solves".into(), rows.len() as u64);
    out.notes.push(format!(
        "{} Fisher informations of {} ({} states) in {:.1} s; channels {:?}",
        rows.len(),
        truth.model.label,
        truth.model.n_states(),
        started.elapsed().as_secs_f64(),
        channels
    ));
    for set in &spec.information.nuisance_sets {
        let name = set_name(set);
        for &level in &spec.information.levels_n_m {
            let sel: Vec<&Row> = rows
                .iter()
                .filter(|r| r.set == name && r.level == level)
                .collect();
            let worst = sel.iter().max_by(|a, b| a.sigma_x.total_cmp(&b.sigma_x));
            if let Some(w) = worst {
                out.notes.push(format!(
                    "level {level} N m, nuisance {name}: sigma_CRB(x_c) from {:.2e} to {:.2e} m (worst at x_c = {:.3} m); 3 sigma_CRB exceeds 0.5 % of l at {} of {} positions",
                    sel.iter().map(|r| r.sigma_x).fold(f64::INFINITY, f64::min),
                    w.sigma_x,
                    w.x,
                    sel.iter().filter(|r| 3.0 * r.sigma_x > 0.005 * l).count(),
                    sel.len()
                ));
            }
            out.record.push(RecordItem::Curve {
                entity: format!("cramer_rao/{name}/level_{level}"),
                label: format!("sigma_CRB(x_c) [m], level {level} N m, nuisance {name}"),
                x_axis: XAxis::POSITION_MM,
                xs: sel.iter().map(|r| r.x).collect(),
                ys: sel.iter().map(|r| r.sigma_x).collect(),
            });
        }
    }
    out.tables.push(
        Table::new("cramer_rao")
            .with(
                "nuisance",
                ColumnData::Str(rows.iter().map(|r| r.set.clone()).collect()),
            )
            .with(
                "level_n_m",
                ColumnData::F64(rows.iter().map(|r| r.level).collect()),
            )
            .with(
                "position_m",
                ColumnData::F64(rows.iter().map(|r| r.x).collect()),
            )
            .with(
                "sigma_position_m",
                ColumnData::F64(rows.iter().map(|r| r.sigma_x).collect()),
            )
            .with(
                "sigma_level_rel",
                ColumnData::F64(rows.iter().map(|r| r.sigma_level_rel).collect()),
            )
            .with(
                "strongest_position_correlation",
                ColumnData::F64(rows.iter().map(|r| r.worst_correlation).collect()),
            )
            .with(
                "correlated_with",
                ColumnData::Str(rows.iter().map(|r| r.worst_with.clone()).collect()),
            ),
    );
    Ok(out)
}
