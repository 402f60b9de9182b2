//! The information-limit task of every plant (`information_limit`, `field_information`):
//! σ_CRB of a contact's coordinate along the plant ([`crate::inverse::information`]) from the
//! truth's Fisher information, per protocol, nuisance set, level and coordinate; table
//! `cramer_rao` with the coordinate named for what it is.

use rayon::prelude::*;

use crate::error::Error;
use crate::forward::{Channel, ContactOperator, ForwardOperator, ModelParameter};
use crate::inverse::information::{cramer_rao, CramerRao};
use crate::record::{ColumnData, Table};
use crate::study::output::{RecordItem, StudyOutput};
use crate::study::plant::{Plant, PlantWords, TruthContact};
use crate::study::spec::sections::{NoiseModel, Sigma};
use crate::study::spec::{InformationSpec, PlantSections};
use crate::study::Study;

/// One row of the bound.
struct Row {
    protocol: String,
    set: String,
    level: f64,
    x: f64,
    sigma_x: f64,
    sigma_level: f64,
    correlation_level: f64,
    worst_correlation: f64,
    worst_with: String,
    condition_number: f64,
}

/// The name of a nuisance set in the table: its parameters joined by `+`, or `none`.
fn set_name<P: ModelParameter>(set: &[P]) -> String {
    if set.is_empty() {
        "none".into()
    } else {
        set.iter().map(|p| p.name()).collect::<Vec<_>>().join("+")
    }
}

/// The Fisher weights of `op`'s channels: σ from the sensors, a fraction of the mean signal
/// predicted noise-free where the sensor gives one.
pub(crate) fn weights<O: ForwardOperator>(
    op: &O,
    noise: &NoiseModel,
) -> Result<Vec<(Channel, f64)>, Error> {
    let written = &noise.written;
    let relative = noise
        .channels
        .iter()
        .any(|(c, s)| written.contains(c) && matches!(s, Sigma::FractionOfMeanAbs(_)));
    let clean = if relative {
        Some(
            op.predict(written)
                .map_err(|e| Error::Run(e.to_string()))?
                .signals,
        )
    } else {
        None
    };
    Ok(written
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let values = clean.as_ref().map_or(&[][..], |v| v[k].as_slice());
            (*c, noise.sigma(*c, values).unwrap_or(f64::NAN))
        })
        .collect())
}

/// The truth with one contact at `x` with `level` under `protocol`, its channels with the
/// sensors' weights, and the parameters a bound is of: x_c, T_c0, then the nuisance `set`.
#[allow(clippy::type_complexity)]
fn truth_at<P: Plant>(
    plant: &P,
    protocol: &P::Protocol,
    noise: &NoiseModel,
    set: &[<P::Sections as PlantSections>::Parameter],
    level: f64,
    x: f64,
) -> Result<
    (
        P::Operator,
        Vec<(Channel, f64)>,
        Vec<<P::Sections as PlantSections>::Parameter>,
    ),
    Error,
> {
    let contact = TruthContact {
        coordinate_m: x,
        level_n_m: level,
    };
    let op = plant.truth_operator(protocol, &[contact])?;
    let channels = weights(&op, noise)?;
    let mut wrt = vec![op.contact_position(0), op.contact_level(0)];
    wrt.extend(set.iter().copied());
    Ok((op, channels, wrt))
}

/// The Cramér–Rao bound of one contact at `x` with `level` under `protocol`, its nuisance
/// `set` free (the truth's Fisher information with the sensors' weights), and the parameters
/// it is of: x_c, T_c0, then `set`.
#[allow(clippy::type_complexity)]
pub(crate) fn bound_at<P: Plant>(
    plant: &P,
    protocol: &P::Protocol,
    noise: &NoiseModel,
    set: &[<P::Sections as PlantSections>::Parameter],
    level: f64,
    x: f64,
) -> Result<
    (
        CramerRao<<P::Sections as PlantSections>::Parameter>,
        Vec<<P::Sections as PlantSections>::Parameter>,
    ),
    Error,
> {
    let (op, channels, wrt) = truth_at(plant, protocol, noise, set, level, x)?;
    Ok((cramer_rao(&op, &channels, &wrt)?, wrt))
}

/// The Hammersley–Chapman–Robbins bound of the coordinate of one contact at `x` with `level`
/// under `protocol` over the steps ±`steps`, its level and the nuisance `set` free: as
/// [`bound_at`], without the coordinate's derivative.
pub(crate) fn chapman_robbins_at<P: Plant>(
    plant: &P,
    protocol: &P::Protocol,
    noise: &NoiseModel,
    set: &[<P::Sections as PlantSections>::Parameter],
    level: f64,
    x: f64,
    steps: &[f64],
) -> Result<crate::inverse::information::ChapmanRobbins, Error> {
    let (op, channels, wrt) = truth_at(plant, protocol, noise, set, level, x)?;
    Ok(crate::inverse::information::chapman_robbins(
        &op, &channels, &wrt, steps,
    )?)
}

/// Runs the information-limit task on plant `P`.
pub fn run<P: Plant>(
    study: &Study,
    spec: &InformationSpec<P::Sections>,
) -> Result<StudyOutput, Error> {
    let plant = P::new(study, &spec.plant)?;
    let words = P::WORDS;
    let length = plant.length_m();
    let noise = spec
        .plant
        .noise(&mut spec.noise.clone(), true)
        .map_err(|(k, r)| Error::Run(format!("noise.{k}: {r}")))?;
    let plan = P::Sections::information_plan(&mut spec.information.clone(), length)
        .map_err(|(k, r)| Error::Run(format!("information.{k}: {r}")))?;
    if !spec.information.pair_separations_m.is_empty() && P::MAX_CONTACTS < 2 {
        return Err(Error::Run(format!(
            "information.pair_separations_m: this plant's parameters name one {}",
            words.contact
        )));
    }
    let protocols = plant.protocols()?;
    let mut cases = Vec::new();
    for (name, protocol) in &protocols {
        for set in &plan.nuisance_sets {
            for &level in &plan.levels_n_m {
                for &x in &plan.coordinates_m {
                    cases.push((name.clone(), protocol, set.clone(), level, x));
                }
            }
        }
    }
    let spinner = crate::progress::spinner(&format!("{}: Fisher information", study.name));
    let started = std::time::Instant::now();
    let rows: Vec<Result<Row, Error>> = cases
        .par_iter()
        .map(|(name, protocol, set, level, x)| {
            let (crb, wrt) = bound_at(&plant, protocol, &noise, set, *level, *x)?;
            let (worst_correlation, worst_with) = (2..wrt.len())
                .map(|q| (crb.correlation[0][q], wrt[q].name().to_string()))
                .max_by(|a, b| a.0.abs().total_cmp(&b.0.abs()))
                .unwrap_or((f64::NAN, String::new()));
            Ok(Row {
                protocol: name.clone(),
                set: set_name(set),
                level: *level,
                x: *x,
                sigma_x: crb.std[0],
                sigma_level: crb.std[1],
                correlation_level: crb.correlation[0][1],
                worst_correlation,
                worst_with,
                condition_number: crb.condition_number,
            })
        })
        .collect();
    spinner.finish_and_clear();
    // a coordinate whose truth cannot be integrated (a chattering contact: the step limit) is
    // a row without a bound and a warning; the other rows stand
    let mut out = StudyOutput::default();
    let rows: Vec<Row> = rows
        .into_iter()
        .zip(&cases)
        .map(|(r, (name, _, set, level, x))| {
            r.unwrap_or_else(|e| {
                out.warnings.push(words.say(&format!(
                    "no bound at x_c = {x:.4} m, level {level} N m ({name}): {e}"
                )));
                Row {
                    protocol: name.clone(),
                    set: set_name(set),
                    level: *level,
                    x: *x,
                    sigma_x: f64::NAN,
                    sigma_level: f64::NAN,
                    correlation_level: f64::NAN,
                    worst_correlation: f64::NAN,
                    worst_with: String::new(),
                    condition_number: f64::NAN,
                }
            })
        })
        .collect();
    out.counters
        .insert("sensitivity_solves".into(), rows.len() as u64);
    out.notes.push(format!(
        "{} Fisher informations in {:.1} s over {} protocol(s); channels {:?}",
        rows.len(),
        started.elapsed().as_secs_f64(),
        protocols.len(),
        noise.written
    ));
    summarize(&words, length, protocols.len() > 1, &rows, &mut out);
    out.tables.push(table(&words, length, &rows));
    if !spec.information.pair_separations_m.is_empty() {
        let table = resolution::<P>(&plant, spec, &plan, &protocols, &noise, &mut out)?;
        out.tables.push(table);
    }
    out.record.push(plant.schematic());
    Ok(out)
}

/// Per protocol, set and level: the range of σ_CRB and where 3 σ_CRB exceeds the goal, and
/// the curve along the coordinate.
fn summarize(
    words: &PlantWords,
    length: f64,
    by_protocol: bool,
    rows: &[Row],
    out: &mut StudyOutput,
) {
    let mut groups: Vec<(&str, &str, f64)> = Vec::new();
    for r in rows {
        let key = (r.protocol.as_str(), r.set.as_str(), r.level);
        if !groups.contains(&key) {
            groups.push(key);
        }
    }
    for (protocol, set, level) in groups {
        let sel: Vec<&Row> = rows
            .iter()
            .filter(|r| r.protocol == protocol && r.set == set && r.level == level)
            .collect();
        if let Some(w) = sel.iter().max_by(|a, b| a.sigma_x.total_cmp(&b.sigma_x)) {
            out.notes.push(words.say(&format!(
                "{}level {level} N m, nuisance {set}: sigma_CRB(x_c) from {:.2e} to {:.2e} m (worst at x_c = {:.3} m); 3 sigma_CRB exceeds {} % of {} at {} of {} positions",
                if by_protocol { format!("{protocol}: ") } else { String::new() },
                sel.iter().map(|r| r.sigma_x).fold(f64::INFINITY, f64::min),
                w.sigma_x,
                w.x,
                100.0 * words.goal_fraction,
                words.length_symbol,
                sel.iter().filter(|r| !(3.0 * r.sigma_x <= words.goal_fraction * length)).count(),
                sel.len()
            )));
        }
        let entity = if by_protocol {
            format!("cramer_rao/{protocol}/{set}/level_{level}")
        } else {
            format!("cramer_rao/{set}/level_{level}")
        };
        out.record.push(RecordItem::Curve {
            entity,
            label: words.say(&format!(
                "sigma_CRB(x_c) [m], level {level} N m, nuisance {set}{}",
                if by_protocol {
                    format!(", {protocol}")
                } else {
                    String::new()
                }
            )),
            x_axis: words.axis,
            xs: sel.iter().map(|r| r.x).collect(),
            ys: sel.iter().map(|r| r.sigma_x).collect(),
        });
    }
}

/// The `cramer_rao` table. A coordinate whose σ_CRB exceeds the plant's length is not
/// identifiable: the number is the pseudo-inverse of a near-singular Fisher matrix.
fn table(words: &PlantWords, length: f64, rows: &[Row]) -> Table {
    let f = |g: &dyn Fn(&Row) -> f64| ColumnData::F64(rows.iter().map(g).collect());
    let s = |g: &dyn Fn(&Row) -> String| ColumnData::Str(rows.iter().map(g).collect());
    let c = |prefix: &str, suffix: &str| words.column(prefix, suffix);
    Table::new("cramer_rao")
        .with("protocol", s(&|r| r.protocol.clone()))
        .with("nuisance", s(&|r| r.set.clone()))
        .with("level_n_m", f(&|r| r.level))
        .with(c("", "_m"), f(&|r| r.x))
        .with(c("sigma_", "_m"), f(&|r| r.sigma_x))
        .with("sigma_level_rel", f(&|r| r.sigma_level / r.level))
        .with("sigma_level_n_m", f(&|r| r.sigma_level))
        .with(c("correlation_", "_level"), f(&|r| r.correlation_level))
        .with(c("strongest_", "_correlation"), f(&|r| r.worst_correlation))
        .with("correlated_with", s(&|r| r.worst_with.clone()))
        .with("condition_number", f(&|r| r.condition_number))
        .with(
            c("", "_identifiable"),
            ColumnData::Bool(rows.iter().map(|r| r.sigma_x < length).collect()),
        )
        .with(words.length_column, f(&|_| length))
}

/// The resolution limit of two contacts (issue 33): per protocol, nuisance set, level and
/// separation d, the Cramér–Rao bound of both positions and levels with the pair at c ± d/2,
/// σ_d of the separation (σ₁² + σ₂² − 2ρσ₁σ₂)^½, and whether the two are told apart
/// (d > 3 σ_d). Table `resolution`.
fn resolution<P: Plant>(
    plant: &P,
    spec: &InformationSpec<P::Sections>,
    plan: &crate::study::spec::sections::InformationPlan<<P::Sections as PlantSections>::Parameter>,
    protocols: &[(String, P::Protocol)],
    noise: &NoiseModel,
    out: &mut StudyOutput,
) -> Result<Table, Error> {
    let info = &spec.information;
    let length = plant.length_m();
    let centre = info.pair_center_m.unwrap_or(0.5 * length);
    for &d in &info.pair_separations_m {
        if !(d > 0.0 && centre - 0.5 * d > 0.0 && centre + 0.5 * d < length) {
            return Err(Error::Run(format!(
                "information.pair_separations_m: {d} m about {centre} m leaves the length (0, {length}) m"
            )));
        }
    }
    let mut cases = Vec::new();
    for (name, protocol) in protocols {
        for set in &plan.nuisance_sets {
            for &level in &plan.levels_n_m {
                for &d in &info.pair_separations_m {
                    cases.push((name.clone(), protocol, set.clone(), level, d));
                }
            }
        }
    }
    type PairRow = (String, String, f64, f64, [f64; 5]);
    let rows: Vec<Result<PairRow, Error>> = cases
        .par_iter()
        .map(|(name, protocol, set, level, d)| {
            let contacts = [
                TruthContact {
                    coordinate_m: centre - 0.5 * d,
                    level_n_m: *level,
                },
                TruthContact {
                    coordinate_m: centre + 0.5 * d,
                    level_n_m: *level,
                },
            ];
            let op = plant.truth_operator(protocol, &contacts)?;
            let channels = weights(&op, noise)?;
            let mut wrt = vec![
                op.contact_position(0),
                op.contact_level(0),
                op.contact_position(1),
                op.contact_level(1),
            ];
            wrt.extend(set.iter().copied());
            let crb = cramer_rao(&op, &channels, &wrt)?;
            let (s1, s2, rho) = (crb.std[0], crb.std[2], crb.correlation[0][2]);
            // an unbounded position leaves the separation unbounded (not the 0 that
            // inf - inf would give through max)
            let sd = if s1.is_finite() && s2.is_finite() {
                (s1 * s1 + s2 * s2 - 2.0 * rho * s1 * s2).max(0.0).sqrt()
            } else {
                f64::INFINITY
            };
            Ok((
                name.clone(),
                set_name(set),
                *level,
                *d,
                [s1, s2, rho, sd, crb.std[1].max(crb.std[3]) / level],
            ))
        })
        .collect();
    let mut kept = Vec::new();
    for (r, (name, _, _, level, d)) in rows.into_iter().zip(&cases) {
        match r {
            Ok(row) => kept.push(row),
            Err(e) => out.warnings.push(format!(
                "no resolution bound at separation {d} m, level {level} N m ({name}): {e}"
            )),
        }
    }
    let w = P::WORDS;
    let f = |i: usize| ColumnData::F64(kept.iter().map(|r| r.4[i]).collect());
    let resolved: Vec<bool> = kept.iter().map(|r| r.3 > 3.0 * r.4[3]).collect();
    let mut groups: Vec<(String, String, f64)> = Vec::new();
    for r in &kept {
        if !groups
            .iter()
            .any(|g| g.0 == r.0 && g.1 == r.1 && g.2 == r.2)
        {
            groups.push((r.0.clone(), r.1.clone(), r.2));
        }
    }
    for (name, set, level) in groups {
        let smallest = kept
            .iter()
            .zip(&resolved)
            .filter(|(r, ok)| r.0 == name && r.1 == set && r.2 == level && **ok)
            .map(|(r, _)| r.3)
            .fold(f64::INFINITY, f64::min);
        out.notes.push(w.say(&format!(
            "resolution ({name}, nuisance {set}, both contacts at {level} N m, centred on {centre:.3} m): the smallest separation told apart (d > 3 sigma_d) is {}",
            if smallest.is_finite() {
                format!("{smallest:.3} m")
            } else {
                "none of those given".into()
            }
        )));
    }
    Ok(Table::new("resolution")
        .with(
            "protocol",
            ColumnData::Str(kept.iter().map(|r| r.0.clone()).collect()),
        )
        .with(
            "nuisance",
            ColumnData::Str(kept.iter().map(|r| r.1.clone()).collect()),
        )
        .with(
            "level_n_m",
            ColumnData::F64(kept.iter().map(|r| r.2).collect()),
        )
        .with(
            "separation_m",
            ColumnData::F64(kept.iter().map(|r| r.3).collect()),
        )
        .with(w.column("sigma_", "_1_m"), f(0))
        .with(w.column("sigma_", "_2_m"), f(1))
        .with(w.column("correlation_", "_1_2"), f(2))
        .with("sigma_separation_m", f(3))
        .with("sigma_level_rel_max", f(4))
        .with("resolved", ColumnData::Bool(resolved)))
}
