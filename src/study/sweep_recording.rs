//! A sweep's own recording: the status of every case and, for a localization, truth and
//! estimate, the error against the goal, coverage and detection on a `case` timeline.

use std::path::Path;

use super::sweep_summary::{coordinate_of, goal_fractions, position_goal_m};
use crate::error::Error;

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
        views.extend(localization_series(&rec, &result)?);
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

/// A localization sweep's series per case (truth and estimate with the 95 % interval, the error
/// against the goal, coverage and detection) and their views.
fn localization_series(
    rec: &crate::record::Recording,
    result: &Path,
) -> Result<Vec<crate::record::layout::ViewSpec>, Error> {
    use crate::record::layout::{ViewKind, ViewSpec};
    use crate::record::table::read_parquet;
    let err = |e: Box<dyn std::error::Error + Send + Sync>| {
        Error::Output(format!("sweep recording: {e}"))
    };
    let perr = |e: polars::prelude::PolarsError| Error::Output(format!("sweep recording: {e}"));
    let mut views = Vec::new();
    let df = read_parquet(result).map_err(perr)?;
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
    Ok(views)
}
