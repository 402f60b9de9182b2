//! A sweep's own recording: the status of every case and, for a localization, each case as a
//! point against what it depends on: the estimate with its 95 % interval against the truth, the
//! error against the truth's position with the goal line, coverage, detection and status
//! against the truth's position (a timeline `truth_<coordinate>_mm` whose steps are the true
//! coordinate in mm, so that the viewer's plots have it as their x axis).

use std::path::Path;

use super::sweep_summary::{coordinate_of, goal_fractions, position_goal_m};
use crate::error::Error;

/// The sweep's own recording (`<folder>/recording.rrd`): per case its status (1 = not
/// succeeded) as a point on a `case` timeline and, for a localization, the points against the
/// truth ([`localization_series`]; the recording opens on that timeline); and a document with
/// the summary and the cases not succeeded.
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
    let not_succeeded: Vec<f64> = status
        .iter()
        .map(|s| f64::from(u8::from(s != "succeeded")))
        .collect();
    rec.points_by_index(
        "cases/not_succeeded",
        "not succeeded (1/0)",
        rerun::components::MarkerShape::Cross,
        "case",
        &index,
        &not_succeeded,
    )
    .map_err(err)?;
    let mut views = vec![ViewSpec {
        name: "case status against the case index (1 = not succeeded)".into(),
        kind: ViewKind::TimeSeries,
        contents: vec!["+ /cases/not_succeeded".into()],
    }];
    let mut timeline = "case".to_string();
    let result = dir.join("localization_result.parquet");
    if result.is_file() {
        let by_case: std::collections::BTreeMap<i64, f64> =
            index.iter().copied().zip(not_succeeded).collect();
        let (v, t) = localization_series(&rec, &result, &by_case)?;
        (views, timeline) = (v, t);
    }
    rec.markdown("summary", &doc).map_err(err)?;
    rec.blueprint(&Layout {
        tabs: vec![("cases".into(), views)],
        side: vec![ViewSpec {
            name: "summary".into(),
            kind: ViewKind::Text,
            contents: vec!["+ /summary".into()],
        }],
        timeline: Some(timeline),
    })
    .map_err(err)?;
    rec.finish().map_err(err)
}

/// A localization sweep's cases as points against the true coordinate (timeline
/// `truth_<c>_mm`): the estimate and its 95 % interval's ends with the line estimate = truth;
/// |error| in % of the length with the goal max(f · length, 3 σ_CRB) as a line; interval
/// coverage, detection and status (1/0, `not_succeeded`: the cases' status by case index).
/// Cases without a true contact are left out. Its views, and the timeline.
fn localization_series(
    rec: &crate::record::Recording,
    result: &Path,
    not_succeeded: &std::collections::BTreeMap<i64, f64>,
) -> Result<(Vec<crate::record::layout::ViewSpec>, String), Error> {
    use crate::record::layout::{ViewKind, ViewSpec};
    use crate::record::table::read_parquet;
    use rerun::components::MarkerShape;
    let err = |e: Box<dyn std::error::Error + Send + Sync>| {
        Error::Output(format!("sweep recording: {e}"))
    };
    let perr = |e: polars::prelude::PolarsError| Error::Output(format!("sweep recording: {e}"));
    let df = read_parquet(result).map_err(perr)?;
    let f = |n: &str| -> Result<Vec<f64>, Error> {
        let c = df.column(n).map_err(perr)?;
        let c = c.cast(&polars::prelude::DataType::Float64).map_err(perr)?;
        let c = c.f64().map_err(perr)?;
        Ok((0..c.len()).map(|i| c.get(i).unwrap_or(f64::NAN)).collect())
    };
    let case: Vec<i64> = f("case")?.iter().map(|v| *v as i64).collect();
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
    let goal = goal_fractions(&df, case.len());
    let timeline = format!("truth_{c}_mm");
    // the cases with a true contact, by their true coordinate
    let mut rows: Vec<usize> = (0..case.len()).filter(|&i| xt[i].is_finite()).collect();
    rows.sort_by(|&a, &b| xt[a].total_cmp(&xt[b]));
    let steps: Vec<i64> = rows
        .iter()
        .map(|&i| (1000.0 * xt[i]).round() as i64)
        .collect();
    let pick = |v: &[f64]| -> Vec<f64> { rows.iter().map(|&i| v[i]).collect() };
    let points: Vec<(String, String, MarkerShape, Vec<f64>)> = vec![
        (
            format!("{c}/estimate_m"),
            "estimate [m]".into(),
            MarkerShape::Circle,
            pick(&x),
        ),
        (
            format!("{c}/ci95_low_m"),
            "95 % interval, low end [m]".into(),
            MarkerShape::Up,
            pick(&lo),
        ),
        (
            format!("{c}/ci95_high_m"),
            "95 % interval, high end [m]".into(),
            MarkerShape::Down,
            pick(&hi),
        ),
        (
            format!("error/{c}_pct_{length}"),
            format!("|error| [% of {length}]"),
            MarkerShape::Circle,
            rows.iter()
                .map(|&i| 100.0 * (x[i] - xt[i]).abs() / l[i])
                .collect(),
        ),
        (
            "coverage/interval_covers".into(),
            "95 % interval covers the truth (1/0)".into(),
            MarkerShape::Circle,
            rows.iter()
                .map(|&i| f64::from(u8::from(lo[i] <= xt[i] && xt[i] <= hi[i])))
                .collect(),
        ),
        (
            "coverage/detected".into(),
            "detected (1/0)".into(),
            MarkerShape::Diamond,
            pick(&det),
        ),
        (
            "coverage/not_succeeded".into(),
            "not succeeded (1/0)".into(),
            MarkerShape::Cross,
            rows.iter()
                .map(|&i| not_succeeded.get(&case[i]).copied().unwrap_or(f64::NAN))
                .collect(),
        ),
    ];
    for (entity, label, marker, values) in &points {
        rec.points_by_index(entity, label, *marker, &timeline, &steps, values)
            .map_err(err)?;
    }
    let lines: Vec<(String, String, Vec<f64>)> = vec![
        (
            format!("{c}/truth_m"),
            "estimate = truth [m]".into(),
            pick(&xt),
        ),
        (
            format!("error/goal_pct_{length}"),
            format!("goal max(goal fraction of {length}, 3 sigma_CRB) [% of {length}]"),
            rows.iter()
                .map(|&i| 100.0 * position_goal_m(l[i], crb[i], goal[i]) / l[i])
                .collect(),
        ),
    ];
    for (entity, label, values) in &lines {
        rec.name_series(entity, label).map_err(err)?;
        rec.series_by_index(entity, &timeline, &steps, values)
            .map_err(err)?;
    }
    let views = [
        (
            format!("estimate with its 95 % interval against the true {c} (x: truth [mm])"),
            format!("/{c}/**"),
        ),
        (
            format!("|error| and the goal [% of {length}] against the true {c} (x: truth [mm])"),
            "/error/**".into(),
        ),
        (
            format!("coverage, detection, status (1/0) against the true {c} (x: truth [mm])"),
            "/coverage/**".into(),
        ),
    ]
    .into_iter()
    .map(|(name, q)| ViewSpec {
        name,
        kind: ViewKind::TimeSeries,
        contents: vec![format!("+ {q}")],
    })
    .collect();
    Ok((views, timeline))
}
