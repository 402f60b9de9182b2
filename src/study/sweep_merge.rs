//! Joining the shards of one sweep (`run --shard K/N`) into the tables a single run gives.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::runner::create_folder;
use super::sweep_recording::write_sweep_recording;
use super::sweep_run::parquet_tables;
use super::sweep_summary::{localization_error_summary, summary_note};
use crate::error::Error;
use crate::record::{utc_stamp, Manifest, RunStatus};

/// What the shards hold together: the first manifest, the cases seen, the tables stacked, the
/// sweep's number of cases.
struct Shards {
    first: toml::Table,
    seen: Vec<i64>,
    frames: BTreeMap<String, polars::prelude::DataFrame>,
    total: u64,
}

/// Reads the shards: each a run of the same sweep (study, resolved study, bench, number of
/// cases), its cases and tables.
fn read_shards(shards: &[(PathBuf, toml::Table)]) -> Result<Shards, Error> {
    use crate::record::table::read_parquet;
    use polars::prelude::*;
    let bad = |reason: String| Error::Run(format!("merge: {reason}"));
    let err = |e: PolarsError| Error::Output(format!("merge: {e}"));
    let mut first: Option<toml::Table> = None;
    let mut seen: Vec<i64> = Vec::new();
    let mut frames: BTreeMap<String, DataFrame> = BTreeMap::new();
    let mut total = 0u64;
    for (shard, m) in shards {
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
                for key in ["study", "resolved_study", "bench", "quick_variant"] {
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
    Ok(Shards {
        first,
        seen,
        frames,
        total,
    })
}

/// A run folder's manifest, parsed.
fn read_manifest(folder: &Path) -> Result<toml::Table, Error> {
    let bad = |reason: String| Error::Run(format!("merge: {reason}"));
    let text = std::fs::read_to_string(folder.join("manifest.toml"))
        .map_err(|e| bad(format!("{}: no manifest.toml ({e})", folder.display())))?;
    text.parse()
        .map_err(|e| bad(format!("{}: manifest: {e}", folder.display())))
}

/// A shard folder's place in its sweep from its manifest `m`: its status and `K/N` (None: not
/// a shard run).
fn shard_of(m: &toml::Table) -> (String, Option<(u64, u64)>) {
    let status = m
        .get("status")
        .and_then(|v| v.as_str())
        .unwrap_or("running")
        .to_string();
    let counter = |k: &str| {
        m.get("counters")
            .and_then(|c| c.get(k))
            .and_then(|v| v.as_integer())
            .map(|v| v as u64)
    };
    (status, counter("shard_index").zip(counter("shard_count")))
}

/// The shard folders to merge: a folder whose run did not finish (`running`: the task was
/// killed; `interrupted`) is left out where a finished folder of the same shard is given (a
/// rerun task), with a note; else the merge is refused naming the shard. Two finished folders
/// of one shard, or shards of different counts, are refused; so is a set that misses a shard
/// (named as K/N). The chosen folders come with their manifests.
fn select_shards(folders: &[PathBuf]) -> Result<(Vec<(PathBuf, toml::Table)>, Vec<String>), Error> {
    let bad = |reason: String| Error::Run(format!("merge: {reason}"));
    let finished = |status: &str| status != "running" && status != "interrupted";
    let mut by_shard: BTreeMap<u64, (Vec<(PathBuf, toml::Table)>, Vec<(PathBuf, String)>)> =
        BTreeMap::new();
    let mut plain = Vec::new();
    let mut count: Option<u64> = None;
    for f in folders {
        let m = read_manifest(f)?;
        let (status, shard) = shard_of(&m);
        let Some((k, n)) = shard else {
            if !finished(&status) {
                return Err(bad(format!(
                    "{}: the run did not finish (status {status})",
                    f.display()
                )));
            }
            plain.push((f.clone(), m));
            continue;
        };
        if count.is_some_and(|c| c != n) {
            return Err(bad(format!(
                "{}: shard {k}/{n} of another split than {}",
                f.display(),
                count.unwrap_or(0)
            )));
        }
        count = Some(n);
        let entry = by_shard.entry(k).or_default();
        if finished(&status) {
            entry.0.push((f.clone(), m));
        } else {
            entry.1.push((f.clone(), status));
        }
    }
    let mut chosen = plain;
    let mut notes = Vec::new();
    let mut unfinished = Vec::new();
    for (k, (done, stopped)) in &by_shard {
        let n = count.unwrap_or(0);
        match done.as_slice() {
            [one] => {
                chosen.push(one.clone());
                for (f, status) in stopped {
                    notes.push(format!(
                        "left out {} (shard {k}/{n}, status {status}): {} is its finished rerun",
                        f.display(),
                        one.0.display()
                    ));
                }
            }
            [] => unfinished.extend(stopped.iter().map(|(f, status)| {
                format!(
                    "shard {k}/{n} did not finish ({}: status {status})",
                    f.display()
                )
            })),
            several => {
                return Err(bad(format!(
                    "shard {k}/{n} is given {} times finished ({}): keep one",
                    several.len(),
                    several
                        .iter()
                        .map(|f| f.0.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                )))
            }
        }
    }
    if let Some(n) = count {
        let missing: Vec<String> = (1..=n)
            .filter(|k| by_shard.get(k).is_none_or(|(done, _)| done.is_empty()))
            .map(|k| format!("{k}/{n}"))
            .collect();
        if !missing.is_empty() {
            let mut why = format!(
                "the set is incomplete: shard{} {} missing; rerun {} by its index",
                if missing.len() == 1 { "" } else { "s" },
                missing.join(", "),
                if missing.len() == 1 { "it" } else { "them" }
            );
            if !unfinished.is_empty() {
                why = format!("{why} ({})", unfinished.join("; "));
            }
            return Err(bad(why));
        }
    }
    Ok((chosen, notes))
}

/// Every case exactly once.
fn check_cases(mut seen: Vec<i64>, total: u64) -> Result<(), Error> {
    let bad = |reason: String| Error::Run(format!("merge: {reason}"));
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
    Ok(())
}

/// Joins the shard folders of one sweep (`run --shard K/N`) into a new run folder under
/// `out_root` with the tables a single run would have written (rows in case order). The shards
/// must come from the same study and together hold every case exactly once.
pub fn merge_shards(shards: &[PathBuf], out_root: &Path) -> Result<PathBuf, Error> {
    use crate::record::table::write_frame;
    use polars::prelude::*;
    let err = |e: PolarsError| Error::Output(format!("merge: {e}"));
    let (shards, left_out) = select_shards(shards)?;
    let shards = shards.as_slice();
    let Shards {
        first,
        seen,
        frames,
        total,
    } = read_shards(shards)?;
    check_cases(seen, total)?;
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
            .map(|s| s.0.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    )];
    notes.extend(left_out);
    if let Some(summary) = localization_error_summary(&dir)? {
        summary.write(&dir).map_err(err)?;
        names.push(summary.name.clone());
        notes.push(summary_note(&summary));
    }
    write_sweep_recording(&folder.path, &notes)?;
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
        quick_variant: first
            .get("quick_variant")
            .and_then(|v| v.as_str())
            .map(str::to_string),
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
