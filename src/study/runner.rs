//! The study runner: validated study in, run folder out (manifest, tables, recording).
//!
//! `execute` computes (no files); `run` owns the run folder and hands results to the sinks.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::continuous::{ContinuousModel, RootStatus};
use crate::error::Error;
use crate::record::{
    git_commit, utc_stamp, ColumnData, Manifest, Recording, RunFolder, RunStatus, Table,
};
use crate::study::{sweep, Study, StudyKind};

/// Something to put into the rerun recording (the physics result, not the file).
#[derive(Debug, Clone, PartialEq)]
pub enum RecordItem {
    /// Markdown text.
    Markdown { entity: String, text: String },
    /// A labelled curve y(x).
    Curve {
        entity: String,
        label: String,
        xs: Vec<f64>,
        ys: Vec<f64>,
    },
    /// A bar chart.
    Bars { entity: String, values: Vec<f64> },
    /// A scalar series against an integer timeline.
    SeriesByIndex {
        entity: String,
        timeline: String,
        index: Vec<i64>,
        values: Vec<f64>,
    },
    /// A scalar series against time [s].
    SeriesByTime {
        entity: String,
        timeline: String,
        times_s: Vec<f64>,
        values: Vec<f64>,
    },
}

/// What a study computed.
#[derive(Debug, Clone, Default)]
pub struct StudyOutput {
    /// Tables to write.
    pub tables: Vec<Table>,
    /// Items to record.
    pub record: Vec<RecordItem>,
    /// Work counters.
    pub counters: BTreeMap<String, u64>,
    /// Warnings (a numerical status short of failure).
    pub warnings: Vec<String>,
    /// Numerical failures (an optimizer that did not converge, a singular Fisher information,
    /// an integration that stopped): the results so far are written, the run is `failed` with
    /// these reasons and exits with code 1.
    pub failures: Vec<String>,
    /// Findings that are not problems.
    pub notes: Vec<String>,
}

/// How a run ended.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The run folder.
    pub folder: PathBuf,
    /// Final status.
    pub status: RunStatus,
    /// The failure, if any.
    pub error: Option<String>,
    /// Exit code contribution: 0 ok, 1 failed.
    pub exit_code: i32,
}

/// Computes a study's results without touching the file system.
pub fn execute(study: &Study) -> Result<StudyOutput, Error> {
    match study.kind() {
        StudyKind::NaturalFrequencies => natural_frequencies(study),
        StudyKind::FrictionLaw => friction_law(study),
        StudyKind::LumpedFrequencyFit => super::lumped_study::lumped_frequency_fit(study),
        StudyKind::DampingFit => super::lumped_study::damping_fit(study),
        StudyKind::ClampTest => super::bench_study::clamp_test(study),
        StudyKind::SyntheticMeasurement => {
            super::inverse::synthetic_measurement(study, &study.resolved.inverse_sections())
        }
        StudyKind::Estimate => super::inverse::estimate(study, &study.resolved.inverse_sections()),
        StudyKind::ContactLocalization => {
            super::inverse::contact_localization(study, &study.resolved.inverse_sections())
        }
    }
}

fn natural_frequencies(study: &Study) -> Result<StudyOutput, Error> {
    let model_section = study.resolved.model.clone().unwrap_or_default();
    let solver = study.resolved.solver.clone().unwrap_or_default();
    let outputs = study.resolved.outputs.clone().unwrap_or_default();
    let mut model = ContinuousModel::from_bench(&study.bench)?;
    if model_section.left_end != model.left || model_section.right_end != model.right {
        model = ContinuousModel::new(
            model.shaft,
            model.inertias.clone(),
            model_section.left_end,
            model_section.right_end,
        )?;
    }
    let spectrum = model.natural_frequencies(solver.lambda_max, solver.relative_tolerance)?;
    let modes = model.modes(&spectrum.lambdas);
    let mut out = StudyOutput::default();
    if let RootStatus::Degraded(msg) = &spectrum.status {
        out.warnings.push(format!("root search degraded: {msg}"));
    }
    let gram = modes.inertia_gram();
    let mut orthonormality_error = 0.0f64;
    for i in 0..gram.nrows() {
        for j in 0..gram.ncols() {
            let target = if i == j { 1.0 } else { 0.0 };
            orthonormality_error = orthonormality_error.max((gram[(i, j)] - target).abs());
        }
    }
    if orthonormality_error > 1e-10 {
        out.warnings.push(format!(
            "modes M-orthonormal only to {orthonormality_error:.3e}"
        ));
    }
    out.counters
        .insert("modes_found".into(), spectrum.lambdas.len() as u64);
    out.counters.insert(
        "count_evaluations".into(),
        spectrum.counters.count_evaluations,
    );
    out.counters.insert(
        "residual_evaluations".into(),
        spectrum.counters.residual_evaluations,
    );
    out.counters
        .insert("brent_roots".into(), spectrum.counters.brent_roots);

    let reference = study.reference_tables()?;
    let n = spectrum.lambdas.len();
    let mode_numbers: Vec<i64> = (1..=n as i64).collect();
    let freq_hz: Vec<f64> = spectrum.lambdas.iter().map(|&l| model.freq_hz(l)).collect();
    let lookup = |mode: i64| {
        reference
            .as_ref()
            .and_then(|r| r.table3.rows.iter().find(|row| row.mode as i64 == mode))
    };
    let paper_lambda: Vec<Option<f64>> = mode_numbers
        .iter()
        .map(|&m| lookup(m).map(|r| r.lambda))
        .collect();
    let paper_freq: Vec<Option<f64>> = mode_numbers
        .iter()
        .map(|&m| lookup(m).map(|r| r.freq_hz))
        .collect();
    let rel_diff: Vec<Option<f64>> = paper_lambda
        .iter()
        .zip(&spectrum.lambdas)
        .map(|(p, l)| p.map(|p| (l - p) / p))
        .collect();
    out.tables.push(
        Table::new("natural_frequencies")
            .with("mode", ColumnData::I64(mode_numbers.clone()))
            .with("lambda", ColumnData::F64(spectrum.lambdas.clone()))
            .with("freq_hz", ColumnData::F64(freq_hz.clone()))
            .with(
                "omega_rad_s",
                ColumnData::F64(
                    spectrum
                        .lambdas
                        .iter()
                        .map(|&l| model.omega_rad_s(l))
                        .collect(),
                ),
            )
            .with("paper_lambda", ColumnData::OptF64(paper_lambda))
            .with("paper_freq_hz", ColumnData::OptF64(paper_freq))
            .with("rel_diff", ColumnData::OptF64(rel_diff))
            .with(
                "bracket_half_width",
                ColumnData::F64(spectrum.bracket_half_widths.clone()),
            ),
    );

    let points = outputs.mode_shape_points;
    let length = model.shaft.length_m;
    let xs: Vec<f64> = (0..points)
        .map(|i| length * i as f64 / (points - 1) as f64)
        .collect();
    let (mut col_mode, mut col_x, mut col_theta) = (Vec::new(), Vec::new(), Vec::new());
    for j in 0..n {
        let ys: Vec<f64> = xs.iter().map(|&x| modes.value(j, x / length)).collect();
        out.record.push(RecordItem::Curve {
            entity: format!("modes/mode_{:02}", j + 1),
            label: format!(
                "mode {} (lambda = {:.6}, {:.2} Hz)",
                j + 1,
                spectrum.lambdas[j],
                freq_hz[j]
            ),
            xs: xs.clone(),
            ys: ys.clone(),
        });
        col_mode.extend(std::iter::repeat_n(j as i64 + 1, points));
        col_x.extend_from_slice(&xs);
        col_theta.extend(ys);
    }
    out.tables.push(
        Table::new("mode_shapes")
            .with("mode", ColumnData::I64(col_mode))
            .with("x_m", ColumnData::F64(col_x))
            .with("theta", ColumnData::F64(col_theta)),
    );
    out.record.push(RecordItem::Bars {
        entity: "frequencies/freq_hz".into(),
        values: freq_hz.clone(),
    });
    out.record.push(RecordItem::SeriesByIndex {
        entity: "frequencies/lambda".into(),
        timeline: "mode".into(),
        index: mode_numbers,
        values: spectrum.lambdas.clone(),
    });
    out.record.push(RecordItem::Markdown {
        entity: "parameters".into(),
        text: parameters_markdown(study, &model),
    });
    Ok(out)
}

fn friction_law(study: &Study) -> Result<StudyOutput, Error> {
    let curve = study.resolved.friction_curve.clone().unwrap_or_default();
    let psi = study.bench.psi2();
    let etas: Vec<f64> = (0..curve.points)
        .map(|i| {
            curve.eta_min + (curve.eta_max - curve.eta_min) * i as f64 / (curve.points - 1) as f64
        })
        .collect();
    let values: Vec<f64> = etas.iter().map(|&e| psi.value(e)).collect();
    let slopes: Vec<f64> = etas.iter().map(|&e| psi.slope(e)).collect();
    let mut out = StudyOutput::default();
    out.counters.insert(
        "newton_iterations_eta1".into(),
        psi.newton_iterations as u64,
    );
    out.tables.push(
        Table::new("friction_law")
            .with("eta", ColumnData::F64(etas.clone()))
            .with("psi2", ColumnData::F64(values.clone()))
            .with("dpsi2_deta", ColumnData::F64(slopes.clone())),
    );
    out.tables.push(
        Table::new("friction_constants")
            .with(
                "name",
                ColumnData::Str(vec![
                    "alpha_s".into(),
                    "lambda_s".into(),
                    "eta1".into(),
                    "b".into(),
                ]),
            )
            .with(
                "value",
                ColumnData::F64(vec![psi.alpha_s, psi.lambda_s, psi.eta1, psi.b]),
            ),
    );
    out.record.push(RecordItem::Curve {
        entity: "friction/psi2".into(),
        label: "Psi2(eta)".into(),
        xs: etas.clone(),
        ys: values,
    });
    out.record.push(RecordItem::Curve {
        entity: "friction/dpsi2_deta".into(),
        label: "dPsi2/deta".into(),
        xs: etas,
        ys: slopes,
    });
    out.record.push(RecordItem::Markdown {
        entity: "parameters".into(),
        text: format!(
            "# Psi2 friction law (Eq. 4-7)\n\n| symbol | value |\n|---|---|\n| alpha_s | {} |\n| lambda_s | {} |\n| eta1 (Eq. 6, {} Newton steps) | {:.12} |\n| B (Eq. 7) | {:.12} |\n| omega0 [rad/s] | {:.6e} |\n",
            psi.alpha_s, psi.lambda_s, psi.newton_iterations, psi.eta1, psi.b, study.bench.friction_speed_scale_rad_s
        ),
    });
    Ok(out)
}

fn parameters_markdown(study: &Study, model: &ContinuousModel) -> String {
    let mut s = format!(
        "# {}\n\n{}\n\n| parameter | value | source |\n|---|---|---|\n",
        study.name, study.resolved.study.description
    );
    for (path, q) in study.bench.record.quantities() {
        s.push_str(&format!("| `{path}` | {} | {} |\n", q.value, q.source));
    }
    s.push_str(&format!(
        "\nDerived: J = pi d^4/32 = {:.6e} m^4 (ERRATA 1), T = l/c = {:.6e} s, rho J l = {:.6e} kg m^2, node gammas = {:?}\n",
        model.shaft.polar_moment_m4,
        model.shaft.time_scale_s(),
        model.shaft.reference_inertia_kg_m2(),
        model.node_gammas()
    ));
    s
}

fn write_record(items: &[RecordItem], path: &Path, study: &str) -> Result<(), Error> {
    let err = |e: Box<dyn std::error::Error + Send + Sync>| {
        Error::Output(format!("recording {}: {e}", path.display()))
    };
    let rec = Recording::create(path, study).map_err(err)?;
    for item in items {
        match item {
            RecordItem::Markdown { entity, text } => rec.markdown(entity, text),
            RecordItem::Curve {
                entity,
                label,
                xs,
                ys,
            } => rec.curve(entity, label, xs, ys),
            RecordItem::Bars { entity, values } => rec.bars(entity, values),
            RecordItem::SeriesByIndex {
                entity,
                timeline,
                index,
                values,
            } => rec.series_by_index(entity, timeline, index, values),
            RecordItem::SeriesByTime {
                entity,
                timeline,
                times_s,
                values,
            } => rec.series_by_time(entity, timeline, times_s, values),
        }
        .map_err(err)?;
    }
    rec.finish().map_err(err)
}

/// Runs a validated study into a fresh folder under `out_root`. A failure is recorded in the
/// manifest (status `failed` with the reason) and reported in the outcome, not lost.
pub fn run(study: &Study, out_root: &Path) -> Result<RunOutcome, Error> {
    let folder = create_folder(out_root, &study.name)?;
    let mut manifest = new_manifest(study, &folder)?;
    manifest
        .write(&folder)
        .map_err(|e| Error::Output(format!("manifest: {e}")))?;
    register_run(&folder.path);
    log::info!("{}: running into {}", study.name, folder.path.display());
    let start = Instant::now();
    let result = execute(study).and_then(|output| {
        for t in &output.tables {
            t.write(&folder.tables_dir())
                .map_err(|e| Error::Output(format!("table {}: {e}", t.name)))?;
            manifest.tables.push(t.name.clone());
        }
        write_record(&output.record, &folder.recording_path(), &study.name)?;
        manifest.recording = Some("recording.rrd".into());
        Ok(output)
    });
    manifest.finished_utc = Some(utc_stamp(std::time::SystemTime::now(), false));
    manifest.wall_time_s = Some(start.elapsed().as_secs_f64());
    let outcome = match result {
        Ok(output) => {
            manifest.counters = output.counters;
            manifest.notes = output.notes;
            if !output.failures.is_empty() {
                let mut reasons = output.failures.clone();
                reasons.extend(output.warnings.iter().cloned());
                manifest.status = RunStatus::Failed;
                manifest.message = Some(format!(
                    "numerical failure (results so far are kept): {}",
                    reasons.join("; ")
                ));
            } else if output.warnings.is_empty() {
                manifest.status = RunStatus::Succeeded;
            } else {
                manifest.status = RunStatus::SucceededWithWarnings;
                manifest.message = Some(output.warnings.join("; "));
            }
            let failed = manifest.status == RunStatus::Failed;
            RunOutcome {
                folder: folder.path.clone(),
                status: manifest.status.clone(),
                error: if failed {
                    manifest.message.clone()
                } else {
                    None
                },
                exit_code: if failed { 1 } else { 0 },
            }
        }
        Err(e) => failed_outcome(&mut manifest, &folder, e.to_string()),
    };
    manifest
        .write(&folder)
        .map_err(|e| Error::Output(format!("manifest: {e}")))?;
    unregister_run(&folder.path);
    log::info!(
        "{}: {:?} in {:.2} s; counters: {}",
        study.name,
        manifest.status,
        manifest.wall_time_s.unwrap_or(0.0),
        manifest
            .counters
            .iter()
            .map(|(k, v)| format!("{k} = {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(outcome)
}

/// A fresh run folder `<out_root>/<name>/<stamp>-<id>/`.
fn create_folder(out_root: &Path, name: &str) -> Result<RunFolder, Error> {
    RunFolder::create(out_root, name).map_err(|e| {
        Error::Output(format!(
            "cannot create a run folder under {}: {e}",
            out_root.display()
        ))
    })
}

/// Marks the manifest failed with `message` and returns the outcome (exit code 1).
fn failed_outcome(manifest: &mut Manifest, folder: &RunFolder, message: String) -> RunOutcome {
    manifest.status = RunStatus::Failed;
    manifest.message = Some(message.clone());
    RunOutcome {
        folder: folder.path.clone(),
        status: RunStatus::Failed,
        error: Some(message),
        exit_code: 1,
    }
}

/// The manifest of a run that is starting (status `running`).
fn new_manifest(study: &Study, folder: &RunFolder) -> Result<Manifest, Error> {
    let resolved_study =
        toml::Value::try_from(&study.resolved).map_err(|e| Error::Output(e.to_string()))?;
    let bench =
        toml::Value::try_from(&study.bench.record).map_err(|e| Error::Output(e.to_string()))?;
    Ok(Manifest {
        run_id: folder.id.clone(),
        study: study.name.clone(),
        study_file: study.path.display().to_string(),
        status: RunStatus::Running,
        message: None,
        crate_version: env!("CARGO_PKG_VERSION").to_string(),
        git_commit: git_commit(study.path.parent().unwrap_or(Path::new("."))),
        started_utc: folder.started_utc.clone(),
        finished_utc: None,
        wall_time_s: None,
        counters: BTreeMap::new(),
        notes: Vec::new(),
        tables: Vec::new(),
        recording: None,
        resolved_study,
        bench,
    })
}

/// Run folders whose manifest still says `running` (for the interrupt handler).
static RUNS_IN_PROGRESS: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

fn register_run(folder: &Path) {
    if let Ok(mut g) = RUNS_IN_PROGRESS.lock() {
        g.push(folder.to_path_buf());
    }
}

fn unregister_run(folder: &Path) {
    if let Ok(mut g) = RUNS_IN_PROGRESS.lock() {
        g.retain(|p| p != folder);
    }
}

/// Marks every run in progress as interrupted (its manifest's status and message), e.g. from a
/// Ctrl-C handler; what they wrote so far stays. Returns the folders marked.
pub fn mark_runs_interrupted() -> Vec<PathBuf> {
    let folders = RUNS_IN_PROGRESS
        .lock()
        .map(|g| g.clone())
        .unwrap_or_default();
    for f in &folders {
        let path = f.join("manifest.toml");
        if let Ok(text) = std::fs::read_to_string(&path) {
            let marked = text.replacen(
                "status = \"running\"",
                &format!(
                    "status = \"interrupted\"\nmessage = \"interrupted by the user at {}; outputs written before are kept\"",
                    utc_stamp(std::time::SystemTime::now(), false)
                ),
                1,
            );
            let _ = std::fs::write(&path, marked);
        }
    }
    folders
}

/// How to run a sweep.
#[derive(Debug, Clone, Copy, Default)]
pub struct SweepOptions {
    /// Only the K-th of N slices (1-based K).
    pub shard: Option<(usize, usize)>,
    /// Only the first `quick_cases` cases.
    pub quick: bool,
}

/// Runs the cases of a study with a `[sweep]` (in parallel on the local cores) into one sweep
/// folder: `cases/<name>/<stamp>/` per case, and `tables/` with one table per kind, the case
/// index and values as leading columns, plus the `cases` table (status of each case).
pub fn run_sweep(
    study: &Study,
    out_root: &Path,
    options: SweepOptions,
) -> Result<RunOutcome, Error> {
    use rayon::prelude::*;
    let sweep = study
        .resolved
        .sweep
        .as_ref()
        .ok_or_else(|| Error::Run("the study has no [sweep]".into()))?;
    let folder = create_folder(out_root, &study.name)?;
    let mut manifest = new_manifest(study, &folder)?;
    let total = sweep.n_cases();
    let mut selected = sweep::shard_cases(total, options.shard);
    if options.quick {
        let q = sweep.quick_cases.unwrap_or(total);
        selected.retain(|&i| i < q);
    }
    manifest.counters.insert("cases_total".into(), total as u64);
    manifest
        .counters
        .insert("cases_selected".into(), selected.len() as u64);
    if let Some((k, n)) = options.shard {
        manifest.counters.insert("shard_index".into(), k as u64);
        manifest.counters.insert("shard_count".into(), n as u64);
    }
    manifest.notes.push(format!(
        "sweep of {total} cases; this run: {} ({}{})",
        selected.len(),
        match options.shard {
            Some((k, n)) => format!("shard {k}/{n}"),
            None => "all shards".into(),
        },
        if options.quick { ", quick" } else { "" }
    ));
    manifest
        .write(&folder)
        .map_err(|e| Error::Output(format!("manifest: {e}")))?;
    register_run(&folder.path);
    let start = Instant::now();
    let cases_root = folder.path.join("cases");
    let progress = crate::progress::bar(selected.len() as u64, &format!("{} cases", study.name));
    crate::progress::set_in_sweep(true);
    let results: Vec<(sweep::Case, Result<RunOutcome, String>)> = selected
        .par_iter()
        .map(|&i| {
            let case = sweep.case(i);
            let result = sweep::case_document(&study.document.text, &case)
                .map_err(|(k, r)| format!("{k}: {r}"))
                .and_then(|text| Study::load_text(&study.path, text).map_err(|e| e.to_string()))
                .and_then(|mut s| {
                    s.name = format!("case_{i:05}");
                    run(&s, &cases_root).map_err(|e| e.to_string())
                });
            progress.inc(1);
            (case, result)
        })
        .collect();
    progress.finish_and_clear();
    crate::progress::set_in_sweep(false);
    let collected = collect_case_tables(&folder.path, &results);
    let (ok, failed) = results.iter().fold((0u64, 0u64), |(a, b), (_, r)| match r {
        Ok(o) if o.exit_code == 0 => (a + 1, b),
        _ => (a, b + 1),
    });
    manifest.counters.insert("cases_succeeded".into(), ok);
    manifest.counters.insert("cases_failed".into(), failed);
    manifest.finished_utc = Some(utc_stamp(std::time::SystemTime::now(), false));
    manifest.wall_time_s = Some(start.elapsed().as_secs_f64());
    let outcome = match collected {
        Ok((tables, notes)) => {
            manifest.tables = tables;
            manifest.notes.extend(notes);
            if failed == 0 {
                manifest.status = RunStatus::Succeeded;
            } else {
                manifest.status = RunStatus::Failed;
                manifest.message = Some(format!(
                    "{failed} of {} cases failed (see the `cases` table)",
                    results.len()
                ));
            }
            RunOutcome {
                folder: folder.path.clone(),
                status: manifest.status.clone(),
                error: manifest.message.clone(),
                exit_code: if failed == 0 { 0 } else { 1 },
            }
        }
        Err(e) => failed_outcome(&mut manifest, &folder, e.to_string()),
    };
    manifest
        .write(&folder)
        .map_err(|e| Error::Output(format!("manifest: {e}")))?;
    unregister_run(&folder.path);
    Ok(outcome)
}

/// Writes the `cases` table and every case table kind, concatenated in case order with the case
/// columns in front, into `<folder>/tables/`. Returns the table names and summary notes.
fn collect_case_tables(
    folder: &Path,
    results: &[(sweep::Case, Result<RunOutcome, String>)],
) -> Result<(Vec<String>, Vec<String>), Error> {
    use polars::prelude::*;
    let err = |e: PolarsError| Error::Output(format!("sweep tables: {e}"));
    let keys: Vec<String> = results
        .first()
        .map(|(c, _)| c.values.iter().map(|(k, _)| k.clone()).collect())
        .unwrap_or_default();
    let case_columns = |cases: &[&sweep::Case]| -> Table {
        let mut t = Table::new("cases").with(
            "case",
            ColumnData::I64(cases.iter().map(|c| c.index as i64).collect()),
        );
        for (j, k) in keys.iter().enumerate() {
            let vals: Vec<&toml::Value> = cases.iter().map(|c| &c.values[j].1).collect();
            t = t.with(sweep::column_name(k), sweep::key_column(&vals));
        }
        t
    };
    let all: Vec<&sweep::Case> = results.iter().map(|(c, _)| c).collect();
    let mut cases = case_columns(&all);
    let status: Vec<String> = results
        .iter()
        .map(|(_, r)| match r {
            Ok(o) => format!("{:?}", o.status).to_lowercase(),
            Err(_) => "invalid".into(),
        })
        .collect();
    let message: Vec<String> = results
        .iter()
        .map(|(_, r)| match r {
            Ok(o) => o.error.clone().unwrap_or_default(),
            Err(e) => e.clone(),
        })
        .collect();
    cases = cases
        .with("status", ColumnData::Str(status))
        .with("message", ColumnData::Str(message));
    let dir = folder.join("tables");
    cases.write(&dir).map_err(err)?;
    let mut names = vec!["cases".to_string()];
    // every table kind of the succeeded cases
    let mut frames: BTreeMap<String, DataFrame> = BTreeMap::new();
    for (case, r) in results {
        let Ok(outcome) = r else { continue };
        let Ok(files) = parquet_tables(&outcome.folder.join("tables")) else {
            continue;
        };
        for (name, f) in files {
            let df = crate::record::table::read_parquet(&f).map_err(err)?;
            let front = case_columns(&vec![case; df.height()])
                .to_frame()
                .map_err(err)?;
            let joined = front.hstack(df.columns()).map_err(err)?;
            match frames.get_mut(&name) {
                Some(acc) => {
                    acc.vstack_mut(&joined).map_err(err)?;
                }
                None => {
                    frames.insert(name, joined);
                }
            }
        }
    }
    let mut notes = Vec::new();
    for (name, mut df) in frames {
        df.align_chunks();
        crate::record::table::write_frame(&mut df, &dir, &name).map_err(err)?;
        names.push(name);
    }
    if let Some(summary) = localization_error_summary(&dir)? {
        summary.write(&dir).map_err(err)?;
        names.push(summary.name.clone());
        notes.push(summary_note(&summary));
    }
    Ok((names, notes))
}

/// The Parquet tables of a `tables/` folder as (name, path), sorted by name.
fn parquet_tables(dir: &Path) -> std::io::Result<Vec<(String, PathBuf)>> {
    let mut files: Vec<(String, PathBuf)> = std::fs::read_dir(dir)?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "parquet"))
        .map(|p| {
            let name = p
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            (name, p)
        })
        .collect();
    files.sort();
    Ok(files)
}

/// The localization error distribution over the cases of a sweep (from the collected
/// `contact_estimate` and `cases` tables), if there is one: median and 95th percentile of
/// |x̂_c − x_c| (also relative to the shaft length) and of |T̂_c0 − T_c0|/T_c0, the best-ranked
/// contact of each case; a case without a reported contact counts as not detected.
pub fn localization_error_summary(dir: &Path) -> Result<Option<Table>, Error> {
    use crate::record::table::read_parquet;
    let path = dir.join("contact_estimate.parquet");
    if !path.is_file() {
        return Ok(None);
    }
    let err = |e: polars::prelude::PolarsError| Error::Output(format!("summary: {e}"));
    let df = read_parquet(&path).map_err(err)?;
    let cases = read_parquet(&dir.join("cases.parquet")).map_err(err)?;
    let f = |name: &str| -> Result<Vec<f64>, Error> {
        let c = df
            .column(name)
            .map_err(err)?
            .cast(&polars::prelude::DataType::Float64)
            .map_err(err)?;
        let ca = c.f64().map_err(err)?.clone();
        Ok((0..ca.len())
            .map(|i| ca.get(i).unwrap_or(f64::NAN))
            .collect())
    };
    let (case, rank) = (f("case")?, f("contact")?);
    let (x, xt, t, tt) = (
        f("position_m")?,
        f("truth_position_m")?,
        f("torque_nm")?,
        f("truth_torque_nm")?,
    );
    let (lo, hi) = (f("ci95_low_m")?, f("ci95_high_m")?);
    let mut dx = Vec::new();
    let mut dt = Vec::new();
    let mut covered = 0usize;
    for i in 0..case.len() {
        if rank[i] == 1.0 && xt[i].is_finite() {
            dx.push((x[i] - xt[i]).abs());
            dt.push(((t[i] - tt[i]) / tt[i]).abs());
            if lo[i] <= xt[i] && xt[i] <= hi[i] {
                covered += 1;
            }
        }
    }
    let n_cases = cases.height();
    let pct = |v: &[f64], q: f64| -> f64 {
        if v.is_empty() {
            return f64::NAN;
        }
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        // linear interpolation between order statistics
        let pos = q * (s.len() - 1) as f64;
        let (i, frac) = (pos.floor() as usize, pos - pos.floor());
        s[i] + frac * (s[(i + 1).min(s.len() - 1)] - s[i])
    };
    Ok(Some(
        Table::new("localization_error_summary")
            .with(
                "statistic",
                ColumnData::Str(
                    [
                        "cases",
                        "located",
                        "position_interval_covers",
                        "position_error_median_m",
                        "position_error_p95_m",
                        "level_error_median_rel",
                        "level_error_p95_rel",
                    ]
                    .map(String::from)
                    .to_vec(),
                ),
            )
            .with(
                "value",
                ColumnData::F64(vec![
                    n_cases as f64,
                    dx.len() as f64,
                    covered as f64,
                    pct(&dx, 0.5),
                    pct(&dx, 0.95),
                    pct(&dt, 0.5),
                    pct(&dt, 0.95),
                ]),
            ),
    ))
}

fn summary_note(t: &Table) -> String {
    let v = match t.columns.get(1).map(|c| &c.1) {
        Some(ColumnData::F64(v)) => v.clone(),
        _ => vec![],
    };
    if v.len() < 7 {
        return String::new();
    }
    format!(
        "localization over {} cases: {} located, position interval covers the truth in {}; |x_c error| median {:.4} m, 95th percentile {:.4} m; |T_c0 error| median {:.2} %, 95th percentile {:.2} %",
        v[0], v[1], v[2], v[3], v[4], 100.0 * v[5], 100.0 * v[6]
    )
}

/// Joins the shard folders of one sweep (`run --shard K/N`) into a new run folder under
/// `out_root` with the tables a single run would have written (rows in case order). The shards
/// must come from the same study and together hold every case exactly once.
pub fn merge_shards(shards: &[PathBuf], out_root: &Path) -> Result<PathBuf, Error> {
    use crate::record::table::{read_parquet, write_frame};
    use polars::prelude::*;
    let bad = |reason: String| Error::Run(format!("merge: {reason}"));
    let err = |e: PolarsError| Error::Output(format!("merge: {e}"));
    let mut first: Option<toml::Table> = None;
    let mut seen: Vec<i64> = Vec::new();
    let mut frames: BTreeMap<String, DataFrame> = BTreeMap::new();
    let mut total = 0u64;
    for shard in shards {
        let text = std::fs::read_to_string(shard.join("manifest.toml"))
            .map_err(|e| bad(format!("{}: no manifest.toml ({e})", shard.display())))?;
        let m: toml::Table = text
            .parse()
            .map_err(|e| bad(format!("{}: manifest: {e}", shard.display())))?;
        let cases_total = m
            .get("counters")
            .and_then(|c| c.get("cases_total"))
            .and_then(|v| v.as_integer())
            .ok_or_else(|| bad(format!("{}: not a sweep run", shard.display())))?;
        match &first {
            None => {
                total = cases_total as u64;
                first = Some(m.clone());
            }
            Some(f) => {
                for key in ["study", "resolved_study", "bench"] {
                    if f.get(key) != m.get(key) {
                        return Err(bad(format!(
                            "{} is from another sweep (its `{key}` differs)",
                            shard.display()
                        )));
                    }
                }
                if cases_total as u64 != total {
                    return Err(bad(format!("{}: another number of cases", shard.display())));
                }
            }
        }
        let dir = shard.join("tables");
        let cases = read_parquet(&dir.join("cases.parquet")).map_err(err)?;
        let idx = cases
            .column("case")
            .map_err(err)?
            .i64()
            .map_err(err)?
            .clone();
        seen.extend((0..idx.len()).filter_map(|i| idx.get(i)));
        let files = parquet_tables(&dir).map_err(|e| bad(format!("{}: {e}", dir.display())))?;
        for (name, f) in files {
            if name == "localization_error_summary" {
                continue; // recomputed from the merged tables
            }
            let df = read_parquet(&f).map_err(err)?;
            match frames.get_mut(&name) {
                Some(acc) => {
                    acc.vstack_mut(&df).map_err(err)?;
                }
                None => {
                    frames.insert(name, df);
                }
            }
        }
    }
    let first = first.ok_or_else(|| bad("no shards given".into()))?;
    seen.sort_unstable();
    let n = seen.len();
    seen.dedup();
    if seen.len() != n {
        return Err(bad("a case appears in more than one shard".into()));
    }
    let missing: Vec<i64> = (0..total as i64)
        .filter(|i| seen.binary_search(i).is_err())
        .collect();
    if !missing.is_empty() {
        return Err(bad(format!(
            "{} of {total} cases are in no shard (first: {:?})",
            missing.len(),
            &missing[..missing.len().min(10)]
        )));
    }
    let study = first
        .get("study")
        .and_then(|v| v.as_str())
        .unwrap_or("sweep")
        .to_string();
    let folder = create_folder(out_root, &study)?;
    let dir = folder.tables_dir();
    let mut names = Vec::new();
    for (name, df) in frames {
        let mut sorted = df
            .sort(
                ["case"],
                SortMultipleOptions::default().with_maintain_order(true),
            )
            .map_err(err)?;
        sorted.align_chunks();
        write_frame(&mut sorted, &dir, &name).map_err(err)?;
        names.push(name);
    }
    let mut notes = vec![format!(
        "merged from {} shards: {}",
        shards.len(),
        shards
            .iter()
            .map(|s| s.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    )];
    if let Some(summary) = localization_error_summary(&dir)? {
        summary.write(&dir).map_err(err)?;
        names.push(summary.name.clone());
        notes.push(summary_note(&summary));
    }
    let manifest = Manifest {
        run_id: folder.id.clone(),
        study,
        study_file: first
            .get("study_file")
            .and_then(|v| v.as_str())
            .unwrap_or_default()
            .to_string(),
        status: RunStatus::Succeeded,
        message: None,
        crate_version: env!("CARGO_PKG_VERSION").to_string(),
        git_commit: first
            .get("git_commit")
            .and_then(|v| v.as_str())
            .unwrap_or_default()
            .to_string(),
        started_utc: folder.started_utc.clone(),
        finished_utc: Some(utc_stamp(std::time::SystemTime::now(), false)),
        wall_time_s: None,
        counters: BTreeMap::from([
            ("cases_total".to_string(), total),
            ("cases_selected".to_string(), total),
            ("shards_merged".to_string(), shards.len() as u64),
        ]),
        notes,
        tables: names,
        recording: None,
        resolved_study: first
            .get("resolved_study")
            .cloned()
            .unwrap_or(toml::Value::Table(Default::default())),
        bench: first
            .get("bench")
            .cloned()
            .unwrap_or(toml::Value::Table(Default::default())),
    };
    manifest
        .write(&folder)
        .map_err(|e| Error::Output(format!("manifest: {e}")))?;
    Ok(folder.path)
}
