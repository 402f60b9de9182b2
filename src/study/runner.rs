//! The study runner: validated study in, run folder out (manifest, tables, recording).
//!
//! `execute` computes (no files); `run` owns the run folder and hands results to the sinks.
//! Sweeps (many cases into one folder, shards, merge) are in [`super::sweep_run`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::error::Error;
use crate::record::{git_commit, utc_stamp, Manifest, Recording, RunFolder, RunStatus};
use crate::study::output::{RecordItem, StudyOutput};
use crate::study::Study;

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
    super::kinds::execute(study)
}

/// The run summary document: what ran, the findings, the work counters, the study file.
fn summary_text(study: &Study, output: &StudyOutput, commit: &str) -> String {
    let mut t = format!(
        "# {}\n\n{}\n\n`{}` (kind `{}`), commit `{}`\n",
        study.name,
        study.description(),
        study.path.display(),
        study.kind().name(),
        commit
    );
    for (title, list) in [
        ("Failures", &output.failures),
        ("Warnings", &output.warnings),
        ("Findings", &output.notes),
    ] {
        if !list.is_empty() {
            t.push_str(&format!("\n## {title}\n\n"));
            for n in list {
                t.push_str(&format!("- {n}\n"));
            }
        }
    }
    if !output.counters.is_empty() {
        t.push_str("\n## Work\n\n| counter | value |\n|---|---|\n");
        for (k, v) in &output.counters {
            t.push_str(&format!("| {k} | {v} |\n"));
        }
    }
    t.push_str(&format!(
        "\n## Study file\n\n```toml\n{}\n```\n",
        study.document.text.trim_end()
    ));
    t
}

/// The recording of a run; `commit` is the manifest's (git is asked once per run).
fn write_record(
    output: &StudyOutput,
    path: &Path,
    study: &Study,
    commit: &str,
) -> Result<(), Error> {
    let err = |e: Box<dyn std::error::Error + Send + Sync>| {
        Error::Output(format!("recording {}: {e}", path.display()))
    };
    let mut items = vec![RecordItem::Markdown {
        entity: super::layout::SUMMARY_ENTITY.into(),
        text: summary_text(study, output, commit),
    }];
    items.extend(output.record.iter().cloned());
    let layout = output
        .layout
        .clone()
        .unwrap_or_else(|| super::layout::default_layout(&items));
    let name = study.recording_name.as_deref().unwrap_or(&study.name);
    let rec = Recording::create(path, name).map_err(err)?;
    rec.blueprint(&layout).map_err(err)?;
    for item in &items {
        match item {
            RecordItem::Markdown { entity, text } => rec.markdown(entity, text),
            RecordItem::Curve {
                entity,
                label,
                x_axis,
                xs,
                ys,
            } => rec.curve(
                entity,
                label,
                x_axis.timeline,
                x_axis.steps_per_unit,
                xs,
                ys,
            ),
            RecordItem::Bars { entity, values } => rec.bars(entity, values),
            RecordItem::Shapes2D {
                entity,
                strips,
                points,
            } => rec.shapes(entity, strips, points),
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
        for (name, text) in &output.files {
            let path = folder.path.join(name);
            std::fs::write(&path, text)
                .map_err(|e| Error::Output(format!("{}: {e}", path.display())))?;
        }
        write_record(
            &output,
            &folder.recording_path(),
            study,
            &manifest.git_commit,
        )?;
        manifest.recording = Some("recording.rrd".into());
        Ok(output)
    });
    manifest.finished_utc = Some(utc_stamp(std::time::SystemTime::now(), false));
    manifest.wall_time_s = Some(start.elapsed().as_secs_f64());
    let outcome = match result {
        Ok(output) => {
            manifest.counters = output.counters;
            manifest.notes.extend(output.notes);
            if !output.failures.is_empty() {
                let mut reasons = output.failures.clone();
                reasons.extend(output.warnings.iter().cloned());
                manifest.status = RunStatus::Failed;
                manifest.message = Some(format!(
                    "numerical failure (results so far are kept): {}",
                    reasons.join("; ")
                ));
            } else if !output.inadequacies.is_empty() {
                let mut reasons = output.inadequacies.clone();
                reasons.extend(output.warnings.iter().cloned());
                manifest.status = RunStatus::ModelInadequate;
                manifest.message = Some(reasons.join("; "));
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
                exit_code: if failed {
                    1
                } else if manifest.status == RunStatus::ModelInadequate {
                    3
                } else {
                    0
                },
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
pub(crate) fn create_folder(out_root: &Path, name: &str) -> Result<RunFolder, Error> {
    RunFolder::create(out_root, name).map_err(|e| {
        Error::Output(format!(
            "cannot create a run folder under {}: {e}",
            out_root.display()
        ))
    })
}

/// Marks the manifest failed with `message` and returns the outcome (exit code 1).
pub(crate) fn failed_outcome(
    manifest: &mut Manifest,
    folder: &RunFolder,
    message: String,
) -> RunOutcome {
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
pub(crate) fn new_manifest(study: &Study, folder: &RunFolder) -> Result<Manifest, Error> {
    let resolved_study = study
        .spec
        .to_toml()
        .map_err(|e| Error::Output(e.to_string()))?;
    let bench = study
        .subject_record()
        .map_err(|e| Error::Output(e.to_string()))?;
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
        quick_variant: study
            .is_quick_variant
            .then(|| super::quick::describe(&study.quick)),
        counters: BTreeMap::new(),
        notes: if study.is_quick_variant {
            vec![format!(
                "quick variant ([quick] of the study file applied: {}); the study as written: drillprobe run {}",
                super::quick::describe(&study.quick),
                study.path.display()
            )]
        } else {
            Vec::new()
        },
        tables: Vec::new(),
        recording: None,
        resolved_study,
        bench,
    })
}

/// Run folders whose manifest still says `running` (for the interrupt handler).
static RUNS_IN_PROGRESS: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

pub(crate) fn register_run(folder: &Path) {
    if let Ok(mut g) = RUNS_IN_PROGRESS.lock() {
        g.push(folder.to_path_buf());
    }
}

pub(crate) fn unregister_run(folder: &Path) {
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
                    "status = \"interrupted\"\nmessage = \"interrupted (Ctrl-C or a stop signal) at {}; outputs written before are kept\"",
                    utc_stamp(std::time::SystemTime::now(), false)
                ),
                1,
            );
            let _ = std::fs::write(&path, marked);
        }
    }
    folders
}
