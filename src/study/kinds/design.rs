//! The design task of every plant (`design`, `field_design`): which protocol of a family makes
//! the contact's coordinate cheapest to find. Each protocol of the `[design]` grid is the study
//! file with its design keys set; its criterion is a statistic of σ_CRB(coordinate) over the
//! `[information]` prior (coordinates × levels, the first nuisance set free), from the truth's
//! Fisher information ([`crate::inverse::information::cramer_rao`]); a protocol whose truth
//! signals without a contact exceed a `[design.limits]` limit is never ranked. Every Fisher
//! information of every protocol runs in parallel (rayon); the grid is stated, so the search is
//! reproducible.
//!
//! Tables `protocols` (ranked) and `prior_sigma` (σ_CRB over the prior for the default and the
//! best protocol); the best protocol as a ready-to-run study (`best_protocol.toml`: the
//! `localization_study` with the design keys set).

use rayon::prelude::*;

use crate::error::Error;
use crate::forward::{Channel, ForwardOperator, ModelParameter};
use crate::record::{ColumnData, Table};
use crate::study::output::{RecordItem, StudyOutput};
use crate::study::plant::Plant;
use crate::study::spec::design::{median, DesignSection};
use crate::study::spec::{DesignSpec, PlantSections};
use crate::study::Study;

/// One protocol of the grid: its design values (None: the study's own, the default).
struct Candidate<P: Plant> {
    values: Option<Vec<(String, toml::Value)>>,
    plant: P,
    protocol: P::Protocol,
    noise: crate::study::spec::sections::NoiseModel,
}

/// What one protocol achieves.
struct Evaluated {
    sigmas: Vec<f64>,
    criterion: f64,
    violations: Vec<String>,
}

/// The files a study names (the subject, a record), made absolute against `study_file` (the
/// file they are relative to).
fn absolute_files(doc: &mut toml::Table, study_file: &std::path::Path) {
    for section in ["bench", "string", "measurement"] {
        if let Some(toml::Value::Table(t)) = doc.get_mut(section) {
            if let Some(toml::Value::String(f)) = t.get_mut("file") {
                if std::path::Path::new(f.as_str()).is_relative() {
                    let p = crate::input::resolve_relative(study_file, f);
                    *f = p.canonicalize().unwrap_or(p).to_string_lossy().into_owned();
                }
            }
        }
    }
}

/// The values in words (`key = value, …`).
fn describe(values: &[(String, toml::Value)]) -> String {
    values
        .iter()
        .map(|(k, v)| format!("{k} = {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A protocol of the grid as an information study of its own (checked when the design study
/// was loaded).
fn candidate<P: Plant>(
    study: &Study,
    values: Option<Vec<(String, toml::Value)>>,
) -> Result<Candidate<P>, Error> {
    let own = study.design_protocol(values.as_deref())?;
    let spec = P::Sections::information_spec(&own.spec)
        .ok_or_else(|| Error::Run("a design study of another plant".into()))?;
    let plant = P::new(&own, &spec.plant)?;
    let mut protocols = plant.protocols()?;
    if protocols.len() != 1 {
        return Err(Error::Input(study.document.error(
            "design",
            format!(
                "a design needs exactly one protocol in the study, it has {}",
                protocols.len()
            ),
        )));
    }
    let noise = spec
        .plant
        .noise(&mut spec.noise.clone(), true)
        .map_err(|(k, r)| Error::Run(format!("noise.{k}: {r}")))?;
    Ok(Candidate {
        values,
        plant,
        protocol: protocols.remove(0).1,
        noise,
    })
}

/// The `limits` a protocol's contact-free truth breaks, in words.
fn violations<P: Plant>(c: &Candidate<P>, limits: &[(Channel, f64)]) -> Result<Vec<String>, Error> {
    if limits.is_empty() {
        return Ok(Vec::new());
    }
    let op = c.plant.truth_operator(&c.protocol, &[])?;
    let channels: Vec<_> = limits.iter().map(|l| l.0).collect();
    let pred = op
        .predict(&channels)
        .map_err(|e| Error::Run(e.to_string()))?;
    Ok(limits
        .iter()
        .zip(&pred.signals)
        .filter_map(|((ch, limit), s)| {
            let peak = s.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            (!(peak <= *limit)).then(|| format!("{} peaks at {peak:.4} > {limit}", ch.name()))
        })
        .collect())
}

/// Runs the design task on plant `P`.
pub fn run<P: Plant>(study: &Study, spec: &DesignSpec<P::Sections>) -> Result<StudyOutput, Error> {
    let design = &spec.design;
    let words = P::WORDS;
    let started = std::time::Instant::now();
    let limits = design
        .channel_limits()
        .map_err(|(k, r)| Error::Run(format!("design.{k}: {r}")))?;
    let mut candidates: Vec<Candidate<P>> = vec![candidate::<P>(study, None)?];
    for i in 0..design.grid_size() {
        candidates.push(candidate::<P>(study, Some(design.protocol(i)))?);
    }
    let length = candidates[0].plant.length_m();
    let plan = P::Sections::information_plan(&mut spec.information.clone(), length)
        .map_err(|(k, r)| Error::Run(format!("information.{k}: {r}")))?;
    let set = plan.nuisance_sets.first().cloned().unwrap_or_default();
    // the bound each protocol is ranked by: σ_CRB, or the Chapman–Robbins bound where steps
    // are given
    let steps = &spec.information.chapman_robbins_steps_m;
    let prior: Vec<(f64, f64)> = plan
        .levels_n_m
        .iter()
        .flat_map(|&lv| plan.coordinates_m.iter().map(move |&x| (lv, x)))
        .collect();
    let spinner = crate::progress::spinner(&format!(
        "{}: {} protocols × {} prior points",
        study.name,
        candidates.len(),
        prior.len()
    ));
    let tasks: Vec<(usize, usize)> = (0..candidates.len())
        .flat_map(|c| (0..prior.len()).map(move |k| (c, k)))
        .collect();
    let sigmas: Vec<f64> = tasks
        .par_iter()
        .map(|&(c, k)| {
            let (level, x) = prior[k];
            let c = &candidates[c];
            if steps.is_empty() {
                super::information::bound_at(&c.plant, &c.protocol, &c.noise, &set, level, x)
                    .map_or(f64::NAN, |(crb, _)| crb.std[0])
            } else {
                super::information::chapman_robbins_at(
                    &c.plant,
                    &c.protocol,
                    &c.noise,
                    &set,
                    level,
                    x,
                    steps,
                )
                .map_or(f64::NAN, |b| b.std)
            }
        })
        .collect();
    let limits: Vec<Result<Vec<String>, Error>> = candidates
        .par_iter()
        .map(|c| violations(c, &limits))
        .collect();
    spinner.finish_and_clear();
    let mut evaluated = Vec::new();
    for (c, lim) in limits.into_iter().enumerate() {
        let s = sigmas[c * prior.len()..(c + 1) * prior.len()].to_vec();
        evaluated.push(Evaluated {
            criterion: design.criterion.of(&s),
            sigmas: s,
            violations: lim?,
        });
    }
    let ranked = rank(&evaluated);
    let mut out = StudyOutput::default();
    out.tables
        .push(protocols_table(design, &candidates, &evaluated, &ranked));
    let best = ranked.first().copied();
    out.tables
        .push(prior_table(&words, &prior, &evaluated, best));
    let default = &evaluated[0];
    out.notes.push(format!(
        "{} protocols × {} prior points ({} bounds) in {:.1} s; criterion: the {} {} of the {} over the prior, nuisance {} free; {} of {} protocols within the limits, {} ranked (a finite criterion); {} bounds not finite (the {} not identified there, or the bound failed)",
        candidates.len(),
        prior.len(),
        tasks.len(),
        started.elapsed().as_secs_f64(),
        design.criterion.name(),
        if steps.is_empty() {
            "sigma_CRB".to_string()
        } else {
            format!("Chapman-Robbins sigma (steps ± {steps:?} m)")
        },
        words.coordinate,
        if set.is_empty() { "none".to_string() } else { set.iter().map(|p| p.name()).collect::<Vec<_>>().join(", ") },
        evaluated.iter().filter(|e| e.violations.is_empty()).count(),
        candidates.len(),
        ranked.len(),
        sigmas.iter().filter(|s| !s.is_finite()).count(),
        words.coordinate
    ));
    match best {
        Some(b) => {
            let e = &evaluated[b];
            out.notes.push(format!(
                "best protocol: {} — criterion {:.4e} m against the default's {:.4e} m (ratio {:.3}); median sigma {:.4e} against {:.4e} m (ratio {:.3})",
                candidates[b].values.as_deref().map_or("the default".into(), describe),
                e.criterion,
                default.criterion,
                e.criterion / default.criterion,
                median(&e.sigmas),
                median(&default.sigmas),
                median(&e.sigmas) / median(&default.sigmas)
            ));
            out.files.push((
                "best_protocol.toml".into(),
                best_study_file(
                    study,
                    design,
                    candidates[b].values.as_deref().unwrap_or(&[]),
                )?,
            ));
        }
        None => out.failures.push(
            "no protocol of the grid is within the limits with a finite bound at every prior point"
                .into(),
        ),
    }
    // one view per level, the default and the best protocol in it
    for &lv in &plan.levels_n_m {
        let at: Vec<usize> = (0..prior.len()).filter(|&k| prior[k].0 == lv).collect();
        for (name, idx) in [("default", Some(0)), ("best", best)] {
            if let Some(i) = idx {
                out.record.push(RecordItem::Curve {
                    entity: format!("design/level_{lv}/{name}"),
                    label: format!("sigma_CRB [m], {name} protocol, {lv} N m"),
                    x_axis: words.axis,
                    xs: at.iter().map(|&k| prior[k].1).collect(),
                    ys: at.iter().map(|&k| evaluated[i].sigmas[k]).collect(),
                });
            }
        }
    }
    out.counters
        .insert("sensitivity_solves".into(), tasks.len() as u64);
    Ok(out)
}

/// The protocols within the limits with a finite criterion, best first (ties: the grid's
/// order, the default first).
fn rank(evaluated: &[Evaluated]) -> Vec<usize> {
    let mut ranked: Vec<usize> = (0..evaluated.len())
        .filter(|&i| evaluated[i].violations.is_empty() && evaluated[i].criterion.is_finite())
        .collect();
    ranked.sort_by(|&a, &b| evaluated[a].criterion.total_cmp(&evaluated[b].criterion));
    ranked
}

/// The localization study (or the design study) with the best protocol's keys set, headed by
/// where it came from.
fn best_study_file(
    study: &Study,
    design: &DesignSection,
    values: &[(String, toml::Value)],
) -> Result<String, Error> {
    let (path, text) = match &design.localization_study {
        Some(p) => (
            p.clone(),
            std::fs::read_to_string(p).map_err(|e| Error::Run(format!("{}: {e}", p.display())))?,
        ),
        None => (study.path.clone(), study.document.text.clone()),
    };
    let mut doc = crate::study::spec::design::with_values(&text, values)
        .map_err(|e| Error::Run(format!("{}: {e}", path.display())))?;
    doc.remove("design");
    absolute_files(&mut doc, &path);
    let stem = path
        .file_stem()
        .map_or("localization".into(), |s| s.to_string_lossy().into_owned());
    if let Some(toml::Value::Table(header)) = doc.get_mut("study") {
        header.insert("name".into(), format!("{stem}_designed").into());
    }
    let body = toml::to_string(&doc).map_err(|e| Error::Run(e.to_string()))?;
    Ok(format!(
        "# {} with the best protocol of the design study {} ({}):\n# {}\n# (its files made absolute: it runs from any folder)\n{body}",
        path.display(),
        study.name,
        study.path.display(),
        if values.is_empty() { "the default protocol".into() } else { describe(values) },
    ))
}

/// The `protocols` table: every protocol with its design values, criterion, σ statistics,
/// limits and rank (0: not ranked).
fn protocols_table<P: Plant>(
    design: &DesignSection,
    candidates: &[Candidate<P>],
    evaluated: &[Evaluated],
    ranked: &[usize],
) -> Table {
    let rank_of = |i: usize| {
        ranked
            .iter()
            .position(|&r| r == i)
            .map_or(0, |r| r as i64 + 1)
    };
    let mut t = Table::new("protocols")
        .with(
            "protocol",
            ColumnData::I64((0..candidates.len() as i64).collect()),
        )
        .with(
            "default",
            ColumnData::Bool(candidates.iter().map(|c| c.values.is_none()).collect()),
        )
        .with(
            "rank",
            ColumnData::I64((0..candidates.len()).map(rank_of).collect()),
        );
    for key in design.variables.keys() {
        t = t.with(
            key,
            ColumnData::Str(
                candidates
                    .iter()
                    .map(|c| {
                        c.values.as_ref().map_or("(study)".into(), |v| {
                            v.iter()
                                .find(|(k, _)| k == key)
                                .map_or(String::new(), |(_, v)| v.to_string())
                        })
                    })
                    .collect(),
            ),
        );
    }
    let stat = |f: &dyn Fn(&[f64]) -> f64| {
        ColumnData::F64(evaluated.iter().map(|e| f(&e.sigmas)).collect())
    };
    t.with(
        "criterion_m",
        ColumnData::F64(evaluated.iter().map(|e| e.criterion).collect()),
    )
    .with(
        "sigma_worst_m",
        stat(&|s| s.iter().copied().fold(f64::NEG_INFINITY, f64::max)),
    )
    .with("sigma_median_m", stat(&median))
    .with(
        "sigma_mean_m",
        stat(&|s| s.iter().sum::<f64>() / s.len() as f64),
    )
    .with(
        "within_limits",
        ColumnData::Bool(evaluated.iter().map(|e| e.violations.is_empty()).collect()),
    )
    .with(
        "limits_broken",
        ColumnData::Str(evaluated.iter().map(|e| e.violations.join("; ")).collect()),
    )
}

/// σ_CRB over the prior for the default and the best protocol.
fn prior_table(
    words: &crate::study::plant::PlantWords,
    prior: &[(f64, f64)],
    evaluated: &[Evaluated],
    best: Option<usize>,
) -> Table {
    let mut which = vec![("default", 0usize)];
    if let Some(b) = best {
        which.push(("best", b));
    }
    let (mut name, mut index, mut level, mut x, mut sigma) =
        (vec![], vec![], vec![], vec![], vec![]);
    for (n, i) in &which {
        for (k, (lv, xc)) in prior.iter().enumerate() {
            name.push(n.to_string());
            index.push(*i as i64);
            level.push(*lv);
            x.push(*xc);
            sigma.push(evaluated[*i].sigmas[k]);
        }
    }
    Table::new("prior_sigma")
        .with("protocol", ColumnData::Str(name))
        .with("protocol_index", ColumnData::I64(index))
        .with("level_n_m", ColumnData::F64(level))
        .with(words.column("", "_m"), ColumnData::F64(x))
        .with(words.column("sigma_", "_m"), ColumnData::F64(sigma))
}
