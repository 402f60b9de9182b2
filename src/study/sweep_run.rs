//! Sweeps run: the cases of a study with a `[sweep]` in parallel into one sweep folder, the
//! collected tables, the localization error summary, and the merge of shards.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::runner::{
    create_folder, failed_outcome, new_manifest, register_run, run, unregister_run, RunOutcome,
};
use crate::error::Error;
use crate::record::{utc_stamp, ColumnData, Manifest, RunStatus, Table};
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

/// The sweep's own recording (`<folder>/recording.rrd`): per case on a `case` timeline, its
/// status (1 = failed) and, for a localization, truth and estimate with the 95 % interval, the
/// error in % of l with the goal max(f l, 3 σ_CRB) (f: the kind's goal fraction), interval coverage, detection; and
/// a document with the summary and the failed or ambiguous cases.
pub fn write_sweep_recording(folder: &Path, notes: &[String]) -> Result<(), Error> {
    use crate::record::layout::{Layout, ViewKind, ViewSpec};
    use crate::record::table::read_parquet;
    use crate::record::Recording;
    let dir = folder.join("tables");
    let err = |e: Box<dyn std::error::Error + Send + Sync>| {
        Error::Output(format!("sweep recording: {e}"))
    };
    let perr = |e: polars::prelude::PolarsError| Error::Output(format!("sweep recording: {e}"));
    let name = folder
        .parent()
        .and_then(|p| p.file_name())
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "sweep".into());
    let cases = read_parquet(&dir.join("cases.parquet")).map_err(perr)?;
    let ints = cases
        .column("case")
        .and_then(|c| c.i64().cloned())
        .map_err(perr)?;
    let index: Vec<i64> = (0..ints.len()).map(|i| ints.get(i).unwrap_or(-1)).collect();
    let strings = |n: &str| -> Result<Vec<String>, Error> {
        let c = cases
            .column(n)
            .and_then(|c| c.str().cloned())
            .map_err(perr)?;
        Ok((0..c.len())
            .map(|i| c.get(i).unwrap_or("").to_string())
            .collect())
    };
    let (status, message) = (strings("status")?, strings("message")?);
    let rec = Recording::create(&folder.join("recording.rrd"), &name).map_err(err)?;
    let mut doc = format!("# {name}: sweep of {} cases\n\n", index.len());
    for n in notes {
        doc.push_str(&format!("- {n}\n"));
    }
    let flagged: Vec<usize> = (0..index.len())
        .filter(|&i| status[i] != "succeeded")
        .collect();
    if !flagged.is_empty() {
        doc.push_str("\n## Cases not succeeded\n\n| case | status | message |\n|---|---|---|\n");
        for &i in &flagged {
            doc.push_str(&format!(
                "| {} | {} | {} |\n",
                index[i],
                status[i],
                message[i].replace('|', "/")
            ));
        }
    }
    let mut views = vec![ViewSpec {
        name: "case status (1 = not succeeded)".into(),
        kind: ViewKind::TimeSeries,
        contents: vec!["+ /cases/not_succeeded".into()],
    }];
    rec.name_series("cases/not_succeeded", "not succeeded")
        .map_err(err)?;
    rec.series_by_index(
        "cases/not_succeeded",
        "case",
        &index,
        &status
            .iter()
            .map(|s| f64::from(u8::from(s != "succeeded")))
            .collect::<Vec<_>>(),
    )
    .map_err(err)?;
    let result = dir.join("localization_result.parquet");
    if result.is_file() {
        let df = read_parquet(&result).map_err(perr)?;
        let f = |n: &str| -> Result<Vec<f64>, Error> {
            let c = df.column(n).map_err(perr)?;
            let c = c.cast(&polars::prelude::DataType::Float64).map_err(perr)?;
            let c = c.f64().map_err(perr)?;
            Ok((0..c.len()).map(|i| c.get(i).unwrap_or(f64::NAN)).collect())
        };
        let k: Vec<i64> = f("case")?.iter().map(|v| *v as i64).collect();
        let (c, length_column, length) = coordinate_of(&df);
        let (x, lo, hi, xt, l, crb, det) = (
            f(&format!("{c}_m"))?,
            f(&format!("{c}_ci95_low_m"))?,
            f(&format!("{c}_ci95_high_m"))?,
            f(&format!("truth_{c}_m"))?,
            f(length_column)?,
            f(&format!("crb_{c}_std_m"))?,
            f("detected")?,
        );
        let goal = goal_fractions(&df, k.len());
        let n = k.len();
        let series: Vec<(String, String, Vec<f64>)> = vec![
            (format!("{c}/truth_m"), "truth [m]".into(), xt.clone()),
            (format!("{c}/estimate_m"), "estimate [m]".into(), x.clone()),
            (format!("{c}/ci95_low_m"), "95 % low [m]".into(), lo.clone()),
            (
                format!("{c}/ci95_high_m"),
                "95 % high [m]".into(),
                hi.clone(),
            ),
            (
                format!("error/{c}_pct_{length}"),
                format!("|error| [% of {length}]"),
                (0..n)
                    .map(|i| 100.0 * (x[i] - xt[i]).abs() / l[i])
                    .collect(),
            ),
            (
                format!("error/goal_pct_{length}"),
                format!("goal max(goal fraction of {length}, 3 sigma_CRB) [% of {length}]"),
                (0..n)
                    .map(|i| 100.0 * position_goal_m(l[i], crb[i], goal[i]) / l[i])
                    .collect(),
            ),
            (
                "coverage/interval_covers".into(),
                "95 % interval covers the truth (1/0)".into(),
                (0..n)
                    .map(|i| f64::from(u8::from(lo[i] <= xt[i] && xt[i] <= hi[i])))
                    .collect(),
            ),
            (
                "coverage/detected".into(),
                "detected (1/0)".into(),
                det.clone(),
            ),
        ];
        for (entity, label, values) in &series {
            rec.name_series(entity, label).map_err(err)?;
            rec.series_by_index(entity, "case", &k, values)
                .map_err(err)?;
        }
        for (v, q) in [
            (
                "truth vs estimate with the 95 % interval [m]".to_string(),
                format!("/{c}/**"),
            ),
            (
                format!("{c} error and goal [% of {length}]"),
                "/error/**".into(),
            ),
            ("coverage and detection".into(), "/coverage/**".into()),
        ] {
            views.push(ViewSpec {
                name: v.into(),
                kind: ViewKind::TimeSeries,
                contents: vec![format!("+ {q}")],
            });
        }
    }
    rec.markdown("summary", &doc).map_err(err)?;
    rec.blueprint(&Layout {
        tabs: vec![("case".into(), views)],
        side: vec![ViewSpec {
            name: "summary".into(),
            kind: ViewKind::Text,
            contents: vec!["+ /summary".into()],
        }],
        timeline: Some("case".into()),
    })
    .map_err(err)?;
    rec.finish().map_err(err)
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

/// The position goal [m]: max(fraction × l, 3 σ_CRB) (issue 14: 0.5 % of l; issue 16: 1 % of
/// the measured depth), the CRB term dropped where the bound is unknown or infinite.
fn position_goal_m(shaft_length_m: f64, crb_std_m: f64, fraction: f64) -> f64 {
    let information = if crb_std_m.is_finite() {
        3.0 * crb_std_m
    } else {
        0.0
    };
    (fraction * shaft_length_m).max(information)
}

/// The coordinate of a localization result table, by the columns it has: (`position`,
/// `shaft_length_m`, `l`) on the bench, (`depth`, `measured_depth_m`, `md`) on a string.
fn coordinate_of(df: &polars::prelude::DataFrame) -> (&'static str, &'static str, &'static str) {
    if df.column("depth_m").is_ok() {
        ("depth", "measured_depth_m", "md")
    } else {
        ("position", "shaft_length_m", "l")
    }
}

/// The `goal_fraction_of_length` column of a result table (0.005, issue 14's, in tables written
/// before it existed).
fn goal_fractions(df: &polars::prelude::DataFrame, n: usize) -> Vec<f64> {
    df.column("goal_fraction_of_length")
        .ok()
        .and_then(|c| c.cast(&polars::prelude::DataType::Float64).ok())
        .and_then(|c| {
            c.f64()
                .ok()
                .map(|c| (0..c.len()).map(|i| c.get(i).unwrap_or(0.005)).collect())
        })
        .unwrap_or_else(|| vec![0.005; n])
}

/// The localization error distribution over the cases of a sweep, from the collected
/// `localization_result` and `cases` tables, if there are any: detections and false alarms
/// (cases whose true contact has level 0 are the negative controls), failures, the median and
/// 95th percentile of the position error (% of l) and of the level error (%), the coverage and
/// median width of the 95 % intervals, the fraction within the goal max(f l, 3 σ_CRB) (f from
/// the table's `goal_fraction_of_length`),
/// the wall time per localization and per forward solve. A positive case without a detection
/// counts against the goal and the coverage.
pub fn localization_error_summary(dir: &Path) -> Result<Option<Table>, Error> {
    use crate::record::table::read_parquet;
    let path = dir.join("localization_result.parquet");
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
    let detected = f("detected")?;
    let (c, length_column, length) = coordinate_of(&df);
    let (x, lo, hi) = (
        f(&format!("{c}_m"))?,
        f(&format!("{c}_ci95_low_m"))?,
        f(&format!("{c}_ci95_high_m"))?,
    );
    let (t, tlo, thi) = (
        f("level_n_m")?,
        f("level_ci95_low_n_m")?,
        f("level_ci95_high_n_m")?,
    );
    let (xt, tt) = (f(&format!("truth_{c}_m"))?, f("truth_level_n_m")?);
    let (crb, l) = (f(&format!("crb_{c}_std_m"))?, f(length_column)?);
    let goal = goal_fractions(&df, x.len());
    let (wall, ts, tp) = (
        f("localization_s")?,
        f("seconds_per_sensitivity_solve")?,
        f("seconds_per_plain_solve")?,
    );
    let status = cases
        .column("status")
        .and_then(|c| c.str().cloned())
        .map_err(err)?;
    let failed = (0..status.len())
        .filter(|&i| status.get(i) == Some("failed"))
        .count();
    let (mut dx, mut dt, mut wx, mut wt) = (vec![], vec![], vec![], vec![]);
    let (mut positives, mut negatives, mut located, mut false_alarms) = (0, 0, 0, 0);
    let (mut covers_x, mut covers_t, mut within) = (0, 0, 0);
    for i in 0..x.len() {
        if !(tt[i] > 0.0) {
            negatives += 1;
            if detected[i] > 0.5 {
                false_alarms += 1;
            }
            continue;
        }
        positives += 1;
        if detected[i] < 0.5 {
            continue;
        }
        located += 1;
        let e = (x[i] - xt[i]).abs();
        dx.push(100.0 * e / l[i]);
        dt.push(100.0 * ((t[i] - tt[i]) / tt[i]).abs());
        wx.push(hi[i] - lo[i]);
        wt.push(100.0 * (thi[i] - tlo[i]) / tt[i]);
        covers_x += usize::from(lo[i] <= xt[i] && xt[i] <= hi[i]);
        covers_t += usize::from(tlo[i] <= tt[i] && tt[i] <= thi[i]);
        within += usize::from(e <= position_goal_m(l[i], crb[i], goal[i]));
    }
    let pct = |v: &[f64], q: f64| -> f64 {
        let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        if s.is_empty() {
            return f64::NAN;
        }
        s.sort_by(f64::total_cmp);
        let pos = q * (s.len() - 1) as f64;
        let (i, frac) = (pos.floor() as usize, pos - pos.floor());
        s[i] + frac * (s[(i + 1).min(s.len() - 1)] - s[i])
    };
    let frac = |k: usize, n: usize| {
        if n == 0 {
            f64::NAN
        } else {
            k as f64 / n as f64
        }
    };
    let named = |s: &str| s.replace("{c}", c).replace("{l}", length);
    let rows: Vec<(String, f64)> = vec![
        ("cases".into(), cases.height() as f64),
        ("failed_cases".into(), failed as f64),
        ("positive_cases".into(), positives as f64),
        ("located".into(), located as f64),
        ("negative_controls".into(), negatives as f64),
        ("false_alarms".into(), false_alarms as f64),
        (named("{c}_error_median_pct_{l}"), pct(&dx, 0.5)),
        (named("{c}_error_p95_pct_{l}"), pct(&dx, 0.95)),
        (named("{c}_error_max_pct_{l}"), pct(&dx, 1.0)),
        ("within_goal_fraction".into(), frac(within, positives)),
        ("level_error_median_pct".into(), pct(&dt, 0.5)),
        ("level_error_p95_pct".into(), pct(&dt, 0.95)),
        (
            named("{c}_interval_covers_fraction"),
            frac(covers_x, positives),
        ),
        (
            "level_interval_covers_fraction".into(),
            frac(covers_t, positives),
        ),
        (named("{c}_interval_width_median_m"), pct(&wx, 0.5)),
        ("level_interval_width_median_pct".into(), pct(&wt, 0.5)),
        ("localization_s_median".into(), pct(&wall, 0.5)),
        ("localization_s_p95".into(), pct(&wall, 0.95)),
        ("localization_s_max".into(), pct(&wall, 1.0)),
        ("seconds_per_sensitivity_solve_median".into(), pct(&ts, 0.5)),
        ("seconds_per_plain_solve_median".into(), pct(&tp, 0.5)),
    ];
    let mut rows = rows;
    // the nuisance estimated with the contact (a string's wall friction): its error and
    // coverage over the located cases
    let names: Vec<String> = df
        .get_column_names()
        .iter()
        .map(|n| n.to_string())
        .filter(|n| {
            n.starts_with("nuisance_") && !n.ends_with("_ci95_low") && !n.ends_with("_ci95_high")
        })
        .collect();
    for column in names {
        let name = column.trim_start_matches("nuisance_").to_string();
        let (v, vlo, vhi, vt) = (
            f(&column)?,
            f(&format!("{column}_ci95_low"))?,
            f(&format!("{column}_ci95_high"))?,
            f(&format!("truth_{name}"))?,
        );
        let located: Vec<usize> = (0..v.len())
            .filter(|&i| tt[i] > 0.0 && detected[i] > 0.5 && v[i].is_finite() && vt[i].is_finite())
            .collect();
        let err: Vec<f64> = located
            .iter()
            .map(|&i| 100.0 * ((v[i] - vt[i]) / vt[i]).abs())
            .collect();
        let covers = located
            .iter()
            .filter(|&&i| vlo[i] <= vt[i] && vt[i] <= vhi[i])
            .count();
        rows.push((format!("{name}_error_median_pct"), pct(&err, 0.5)));
        rows.push((format!("{name}_error_p95_pct"), pct(&err, 0.95)));
        rows.push((format!("{name}_error_max_pct"), pct(&err, 1.0)));
        rows.push((
            format!("{name}_interval_covers_fraction"),
            frac(covers, located.len()),
        ));
    }
    Ok(Some(
        Table::new("localization_error_summary")
            .with(
                "statistic",
                ColumnData::Str(rows.iter().map(|r| r.0.clone()).collect()),
            )
            .with("value", ColumnData::F64(rows.iter().map(|r| r.1).collect())),
    ))
}

fn summary_note(t: &Table) -> String {
    let (Some((_, ColumnData::Str(names))), Some((_, ColumnData::F64(values)))) =
        (t.columns.first(), t.columns.get(1))
    else {
        return String::new();
    };
    format!(
        "localization Monte Carlo: {}",
        names
            .iter()
            .zip(values)
            .map(|(n, v)| format!("{n} = {v:.4}"))
            .collect::<Vec<_>>()
            .join(", ")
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
