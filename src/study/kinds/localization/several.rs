//! The tables of sequential detection ([`crate::inverse::localization::several`]):
//! `contact_count` (k = 0, 1, … with cost, statistic, threshold, AIC, BIC, the decision) and
//! `contacts` (every reported contact with its joint-fit intervals, and against the truth where
//! it is known: the nearest true contact, the errors and whether the intervals cover it);
//! `contact_profiles` (each contact's misfit profile with every other unknown refitted).

use crate::forward::{ContactPart, ModelParameter};
use crate::inverse::localization::SeveralContacts;
use crate::record::{ColumnData, Table};
use crate::study::output::StudyOutput;
use crate::study::plant::{PlantWords, Truth};

/// The true contacts (coordinate, level) of a truth, by index.
fn true_contacts<P: ModelParameter>(truth: &Truth<P>) -> Vec<(f64, f64)> {
    let mut out: Vec<(usize, f64, f64)> = Vec::new();
    for (p, v) in &truth.values {
        if let Some((k, part)) = p.contact() {
            if out.len() <= k {
                out.resize(k + 1, (0, f64::NAN, f64::NAN));
            }
            out[k].0 = k;
            match part {
                ContactPart::Coordinate => out[k].1 = *v,
                ContactPart::Level => out[k].2 = *v,
            }
        }
    }
    out.into_iter()
        .filter(|c| c.1.is_finite() && c.2 > 0.0)
        .map(|c| (c.1, c.2))
        .collect()
}

/// The count table: k = 0, 1, … with the evidence and the decision.
fn count_table(words: &PlantWords, rows: &[crate::inverse::localization::CountRow]) -> Table {
    Table::new("contact_count")
        .with(
            "contacts",
            ColumnData::I64(rows.iter().map(|r| r.contacts as i64).collect()),
        )
        .with(
            "cost",
            ColumnData::F64(rows.iter().map(|r| r.cost).collect()),
        )
        .with(
            "chi2",
            ColumnData::F64(rows.iter().map(|r| 2.0 * r.cost).collect()),
        )
        .with(
            "statistic",
            ColumnData::F64(rows.iter().map(|r| r.statistic).collect()),
        )
        .with(
            "threshold",
            ColumnData::F64(rows.iter().map(|r| r.threshold).collect()),
        )
        .with("aic", ColumnData::F64(rows.iter().map(|r| r.aic).collect()))
        .with("bic", ColumnData::F64(rows.iter().map(|r| r.bic).collect()))
        .with(
            "accepted",
            ColumnData::Bool(rows.iter().map(|r| r.accepted).collect()),
        )
        .with(
            "decision",
            ColumnData::Str(rows.iter().map(|r| words.say(&r.decision)).collect()),
        )
        .with(
            "seconds",
            ColumnData::F64(rows.iter().map(|r| r.seconds).collect()),
        )
        .with(
            "restarts",
            ColumnData::I64(rows.iter().map(|r| r.restarts as i64).collect()),
        )
}

/// Writes `contact_count` and `contacts`, and a note with the count.
pub fn write_count<P: ModelParameter>(
    words: &PlantWords,
    found: &SeveralContacts<P>,
    truth: Option<&Truth<P>>,
    bounds: Option<&[ContactBound]>,
    out: &mut StudyOutput,
) {
    let rows = &found.rows;
    out.tables.push(count_table(words, rows));
    let truths = truth.map(true_contacts).unwrap_or_default();
    let cs = &found.contacts;
    let mut table = contacts_table(words, cs, truth.is_some(), &truths);
    if truth.is_some() {
        // (the columns are there whether or not the bound was computed: a sweep stacks the
        // cases' tables)
        table = with_bounds(words, table, cs, bounds.unwrap_or(&[]));
    }
    out.tables.push(table);
    if !found.profiles.is_empty() {
        out.tables.push(profiles_table(words, found));
    }
    let positions: Vec<String> = cs
        .iter()
        .map(|c| {
            format!(
                "{:.4} m [{:.4}, {:.4}] at {:.4} N m",
                c.position_m, c.position.low, c.position.high, c.level_n_m
            )
        })
        .collect();
    let mut note = format!(
        "sequential detection: {} contact{} ({})",
        cs.len(),
        if cs.len() == 1 { "" } else { "s" },
        if positions.is_empty() {
            "none".to_string()
        } else {
            positions.join("; ")
        }
    );
    if truth.is_some() {
        note.push_str(&format!("; the truth has {}", truths.len()));
    }
    note.push_str(&format!(
        "; {:.2} s in all",
        rows.iter().map(|r| r.seconds).sum::<f64>()
    ));
    out.notes.push(words.say(&note));
    // the runs for a further contact (the reported run's own notes come with its report)
    for (k, run) in found.runs.iter().enumerate().skip(1) {
        let best = run.best().map_or("no contact refined".to_string(), |c| {
            format!(
                "best further contact {:.4} m at {:.4} N m, cost {:.1}",
                c.position_m, c.level_n_m, c.misfit
            )
        });
        let detection = run.detection.map_or(String::new(), |d| {
            format!(
                ", statistic {:.1} against {:.2} with {} found",
                d.statistic, d.threshold, k
            )
        });
        let issues: Vec<String> = run.issues.iter().map(|i| i.message()).collect();
        out.notes.push(words.say(&format!(
            "search for contact {}: {best}{detection}; {:.2} s{}",
            k + 1,
            run.seconds.total(),
            if issues.is_empty() {
                String::new()
            } else {
                format!("; {}", issues.join("; "))
            }
        )));
    }
}

/// The joint Cramér–Rao bound at one true contact (the truth model with all of them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactBound {
    /// The true contact's coordinate [m].
    pub position_m: f64,
    /// σ_CRB of its coordinate [m].
    pub sigma_position_m: f64,
    /// σ_CRB of its level, relative.
    pub sigma_level_relative: f64,
    /// The position goal there: max(goal fraction × length, 3 σ_CRB) [m].
    pub goal_m: f64,
    /// The model the bound was taken on (the truth's, or the estimator's at the truth).
    pub model: &'static str,
}

/// `table` with, per reported contact, the joint σ_CRB of the nearest true contact and whether
/// the error is within its goal (empty and false where the bound was not computed).
fn with_bounds(
    words: &PlantWords,
    table: Table,
    cs: &[crate::inverse::localization::JointContact],
    bounds: &[ContactBound],
) -> Table {
    let nearest: Vec<Option<ContactBound>> = cs
        .iter()
        .map(|c| {
            bounds.iter().copied().min_by(|a, b| {
                (a.position_m - c.position_m)
                    .abs()
                    .total_cmp(&(b.position_m - c.position_m).abs())
            })
        })
        .collect();
    table
        .with(
            words.column("truth_sigma_crb_", "_m"),
            ColumnData::OptF64(
                nearest
                    .iter()
                    .map(|b| b.map(|b| b.sigma_position_m))
                    .collect(),
            ),
        )
        .with(
            "truth_sigma_crb_level_relative",
            ColumnData::OptF64(
                nearest
                    .iter()
                    .map(|b| b.map(|b| b.sigma_level_relative))
                    .collect(),
            ),
        )
        .with(
            "truth_crb_model",
            ColumnData::Str(
                nearest
                    .iter()
                    .map(|b| b.map_or("", |b| b.model).to_string())
                    .collect(),
            ),
        )
        .with(
            "within_goal",
            ColumnData::Bool(
                cs.iter()
                    .zip(&nearest)
                    .map(|(c, b)| {
                        b.is_some_and(|b| (c.position_m - b.position_m).abs() <= b.goal_m)
                    })
                    .collect(),
            ),
        )
}

/// The contacts with their joint-fit intervals and, with a truth, the nearest true contact,
/// the error and whether the intervals cover it.
fn contacts_table(
    words: &PlantWords,
    cs: &[crate::inverse::localization::JointContact],
    with_truth: bool,
    truths: &[(f64, f64)],
) -> Table {
    let nearest: Vec<Option<(f64, f64)>> = cs
        .iter()
        .map(|c| {
            truths.iter().copied().min_by(|a, b| {
                (a.0 - c.position_m)
                    .abs()
                    .total_cmp(&(b.0 - c.position_m).abs())
            })
        })
        .collect();
    let coord = |s: &str| words.column("", s);
    let mut table = Table::new("contacts")
        .with("contact", ColumnData::I64((1..=cs.len() as i64).collect()))
        .with(
            coord("_m"),
            ColumnData::F64(cs.iter().map(|c| c.position_m).collect()),
        )
        .with(
            coord("_ci95_low_m"),
            ColumnData::F64(cs.iter().map(|c| c.position.low).collect()),
        )
        .with(
            coord("_ci95_high_m"),
            ColumnData::F64(cs.iter().map(|c| c.position.high).collect()),
        )
        .with(
            "level_n_m",
            ColumnData::F64(cs.iter().map(|c| c.level_n_m).collect()),
        )
        .with(
            "level_ci95_low_n_m",
            ColumnData::F64(cs.iter().map(|c| c.level.low).collect()),
        )
        .with(
            "level_ci95_high_n_m",
            ColumnData::F64(cs.iter().map(|c| c.level.high).collect()),
        );
    if with_truth {
        let covers = |lo: f64, hi: f64, v: f64| lo <= v && v <= hi;
        table = table
            .with(
                words.column("truth_", "_m"),
                ColumnData::OptF64(nearest.iter().map(|t| t.map(|t| t.0)).collect()),
            )
            .with(
                "truth_level_n_m",
                ColumnData::OptF64(nearest.iter().map(|t| t.map(|t| t.1)).collect()),
            )
            .with(
                words.column("", "_error_m"),
                ColumnData::OptF64(
                    cs.iter()
                        .zip(&nearest)
                        .map(|(c, t)| t.map(|t| c.position_m - t.0))
                        .collect(),
                ),
            )
            .with(
                words.column("", "_covered"),
                ColumnData::Bool(
                    cs.iter()
                        .zip(&nearest)
                        .map(|(c, t)| {
                            t.is_some_and(|t| covers(c.position.low, c.position.high, t.0))
                        })
                        .collect(),
                ),
            )
            .with(
                "level_covered",
                ColumnData::Bool(
                    cs.iter()
                        .zip(&nearest)
                        .map(|(c, t)| t.is_some_and(|t| covers(c.level.low, c.level.high, t.1)))
                        .collect(),
                ),
            );
    }
    table
}

/// Each contact's misfit profile in the joint fit: the position held, the rest refitted;
/// `delta_chi2` = 2(P − ½χ²_joint)/s², against χ²₁ at the confidence level.
fn profiles_table<P>(words: &PlantWords, found: &SeveralContacts<P>) -> Table {
    let (mut contact, mut estimate, mut x, mut cost, mut delta, mut converged) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for p in &found.profiles {
        // the contacts are reported by position: the profile's contact by its joint estimate
        let x_hat = p.position_m;
        let rank = found
            .contacts
            .iter()
            .position(|c| c.position_m == x_hat)
            .map_or(0, |r| r as i64 + 1);
        for q in &p.points {
            contact.push(rank);
            estimate.push(x_hat);
            x.push(q.position_m);
            cost.push(q.fit.cost);
            delta.push(2.0 * (q.fit.cost - p.joint_cost) / p.residual_variance);
            converged.push(q.fit.status.is_converged());
        }
    }
    Table::new("contact_profiles")
        .with("contact", ColumnData::I64(contact))
        .with(words.column("estimate_", "_m"), ColumnData::F64(estimate))
        .with(words.column("", "_m"), ColumnData::F64(x))
        .with("cost", ColumnData::F64(cost))
        .with("delta_chi2", ColumnData::F64(delta))
        .with("converged", ColumnData::Bool(converged))
}
