//! Sweeps run: the cases of a study with a `[sweep]` in parallel into one sweep folder, the
//! collected tables, the localization error summary, and the merge of shards.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::runner::{
    create_folder, failed_outcome, new_manifest, register_run, run, unregister_run, RunOutcome,
};
use super::sweep_recording::write_sweep_recording;
use super::sweep_summary::{localization_error_summary, summary_note};
use crate::error::Error;
use crate::record::{utc_stamp, ColumnData, RunStatus, Table};
use crate::study::{sweep, Study};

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
        .sweep()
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
    let run_case = |&i: &usize| {
        let case = sweep.case(i);
        let result = sweep::case_document(&study.document.text, &case)
            .map_err(|(k, r)| format!("{k}: {r}"))
            .and_then(|text| Study::load_text(&study.path, text).map_err(|e| e.to_string()))
            .and_then(|mut s| {
                s.name = format!("case_{i:05}");
                s.recording_name = Some(format!("{}/case_{i:05}", study.name));
                run(&s, &cases_root).map_err(|e| e.to_string())
            });
        progress.inc(1);
        (case, result)
    };
    let results: Vec<(sweep::Case, Result<RunOutcome, String>)> = if sweep.parallel_cases {
        selected.par_iter().map(run_case).collect()
    } else {
        selected.iter().map(run_case).collect()
    };
    progress.finish_and_clear();
    crate::progress::set_in_sweep(false);
    let collected = collect_case_tables(&folder.path, &results);
    // a case whose model does not explain its data is a result of the sweep, not a failure
    let inadequate = results
        .iter()
        .filter(|(_, r)| matches!(r, Ok(o) if o.status == RunStatus::ModelInadequate))
        .count() as u64;
    let (ok, failed) = results.iter().fold((0u64, 0u64), |(a, b), (_, r)| match r {
        Ok(o) if o.exit_code == 0 || o.status == RunStatus::ModelInadequate => (a + 1, b),
        _ => (a, b + 1),
    });
    manifest
        .counters
        .insert("cases_succeeded".into(), ok - inadequate);
    manifest
        .counters
        .insert("cases_model_inadequate".into(), inadequate);
    manifest.counters.insert("cases_failed".into(), failed);
    if inadequate > 0 {
        manifest.notes.push(format!(
            "{inadequate} of {} cases model inadequate (their fits' chi2/n above the threshold; see the `cases` table)",
            results.len()
        ));
    }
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
            Ok(o) => o.status.name().to_string(),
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
            let mut joined = front.hstack(df.columns()).map_err(err)?;
            match frames.get_mut(&name) {
                Some(acc) => {
                    // a value written 0 in one case and 0.5 in another: both as Float64
                    let names: Vec<String> = joined
                        .get_column_names()
                        .iter()
                        .map(|c| c.to_string())
                        .collect();
                    for c in names {
                        let (Ok(a), Ok(b)) = (acc.column(&c), joined.column(&c)) else {
                            continue;
                        };
                        if a.dtype() != b.dtype()
                            && a.dtype().is_primitive_numeric()
                            && b.dtype().is_primitive_numeric()
                        {
                            let fa = a.cast(&DataType::Float64).map_err(err)?;
                            let fb = b.cast(&DataType::Float64).map_err(err)?;
                            acc.with_column(fa).map_err(err)?;
                            joined.with_column(fb).map_err(err)?;
                        }
                    }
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
    write_sweep_recording(folder, &notes)?;
    Ok((names, notes))
}

/// Collects the case folders of a sweep run again (`<folder>/cases/case_<k>/<stamp>/`, the
/// newest stamp per case) into its `tables/` and recording, e.g. after the collection of a
/// finished sweep failed. Returns the table names and notes.
pub fn recollect(study: &Study, folder: &Path) -> Result<(Vec<String>, Vec<String>), Error> {
    let sweep = study
        .sweep()
        .ok_or_else(|| Error::Run("the study has no [sweep]".into()))?;
    let mut results = Vec::new();
    for i in 0..sweep.n_cases() {
        let dir = folder.join("cases").join(format!("case_{i:05}"));
        let Some(run) = std::fs::read_dir(&dir)
            .ok()
            .and_then(|d| d.flatten().map(|e| e.path()).max())
        else {
            continue;
        };
        let text = std::fs::read_to_string(run.join("manifest.toml")).unwrap_or_default();
        let doc: toml::Table = text.parse().unwrap_or_default();
        let status = match doc.get("status").and_then(|v| v.as_str()) {
            Some("succeeded") => RunStatus::Succeeded,
            Some("succeeded_with_warnings") => RunStatus::SucceededWithWarnings,
            Some("model_inadequate") => RunStatus::ModelInadequate,
            _ => RunStatus::Failed,
        };
        let failed = status == RunStatus::Failed;
        let error = doc
            .get("message")
            .and_then(|v| v.as_str())
            .filter(|_| failed)
            .map(String::from);
        let exit_code = i32::from(failed);
        results.push((
            sweep.case(i),
            Ok(RunOutcome {
                folder: run,
                status,
                error,
                exit_code,
            }),
        ));
    }
    collect_case_tables(folder, &results)
}

/// The Parquet tables of a `tables/` folder as (name, path), sorted by name.
pub(super) fn parquet_tables(dir: &Path) -> std::io::Result<Vec<(String, PathBuf)>> {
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
