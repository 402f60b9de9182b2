//! What a sweep of localizations found, over its cases: the error distribution against the
//! goal, the detections and false alarms, the coverage of the intervals, the nuisance estimated
//! with the contact, the time (table `localization_error_summary`).

use std::path::Path;

use crate::error::Error;
use crate::record::{ColumnData, Table};

/// The position goal [m]: max(fraction × l, 3 σ_CRB) (issue 14: 0.5 % of l; issue 16: 1 % of
/// the measured depth), the CRB term dropped where the bound is unknown or infinite.
pub(super) fn position_goal_m(shaft_length_m: f64, crb_std_m: f64, fraction: f64) -> f64 {
    let information = if crb_std_m.is_finite() {
        3.0 * crb_std_m
    } else {
        0.0
    };
    (fraction * shaft_length_m).max(information)
}

/// The coordinate of a localization result table, by the columns it has: (`position`,
/// `shaft_length_m`, `l`) on the bench, (`depth`, `measured_depth_m`, `md`) on a string.
pub(super) fn coordinate_of(
    df: &polars::prelude::DataFrame,
) -> (&'static str, &'static str, &'static str) {
    if df.column("depth_m").is_ok() {
        ("depth", "measured_depth_m", "md")
    } else {
        ("position", "shaft_length_m", "l")
    }
}

/// The `goal_fraction_of_length` column of a result table (0.005, issue 14's, in tables written
/// before it existed).
pub(super) fn goal_fractions(df: &polars::prelude::DataFrame, n: usize) -> Vec<f64> {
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
    let df = read_parquet(&path).map_err(polars_error)?;
    let cases = read_parquet(&dir.join("cases.parquet")).map_err(polars_error)?;
    let status = cases
        .column("status")
        .and_then(|c| c.str().cloned())
        .map_err(polars_error)?;
    let failed = (0..status.len())
        .filter(|&i| status.get(i) == Some("failed"))
        .count();
    let mut rows = vec![
        ("cases".to_string(), cases.height() as f64),
        ("failed_cases".to_string(), failed as f64),
    ];
    rows.extend(contact_rows(&df)?);
    rows.extend(nuisance_rows(&df)?);
    Ok(Some(
        Table::new("localization_error_summary")
            .with(
                "statistic",
                ColumnData::Str(rows.iter().map(|r| r.0.clone()).collect()),
            )
            .with("value", ColumnData::F64(rows.iter().map(|r| r.1).collect())),
    ))
}

/// A table error of the summary.
fn polars_error(e: polars::prelude::PolarsError) -> Error {
    Error::Output(format!("summary: {e}"))
}

/// A column as f64 (a missing value as NaN).
fn column(df: &polars::prelude::DataFrame, name: &str) -> Result<Vec<f64>, Error> {
    let c = df
        .column(name)
        .map_err(polars_error)?
        .cast(&polars::prelude::DataType::Float64)
        .map_err(polars_error)?;
    let ca = c.f64().map_err(polars_error)?.clone();
    Ok((0..ca.len())
        .map(|i| ca.get(i).unwrap_or(f64::NAN))
        .collect())
}

/// The q-quantile of the finite values (linear interpolation; NaN without any).
fn percentile(v: &[f64], q: f64) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    let pos = q * (s.len() - 1) as f64;
    let (i, frac) = (pos.floor() as usize, pos - pos.floor());
    s[i] + frac * (s[(i + 1).min(s.len() - 1)] - s[i])
}

/// k / n (NaN for n = 0).
fn fraction(k: usize, n: usize) -> f64 {
    if n == 0 {
        f64::NAN
    } else {
        k as f64 / n as f64
    }
}

/// The contact's rows: detections and false alarms, the coordinate and level errors, the
/// goal, coverage and widths, the time.
fn contact_rows(df: &polars::prelude::DataFrame) -> Result<Vec<(String, f64)>, Error> {
    let f = |name: &str| column(df, name);
    let detected = f("detected")?;
    let (c, length_column, length) = coordinate_of(df);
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
    let goal = goal_fractions(df, x.len());
    let (wall, ts, tp) = (
        f("localization_s")?,
        f("seconds_per_sensitivity_solve")?,
        f("seconds_per_plain_solve")?,
    );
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
    let pct = percentile;
    let named = |s: &str| s.replace("{c}", c).replace("{l}", length);
    Ok(vec![
        ("positive_cases".into(), positives as f64),
        ("located".into(), located as f64),
        ("negative_controls".into(), negatives as f64),
        ("false_alarms".into(), false_alarms as f64),
        (named("{c}_error_median_pct_{l}"), pct(&dx, 0.5)),
        (named("{c}_error_p95_pct_{l}"), pct(&dx, 0.95)),
        (named("{c}_error_max_pct_{l}"), pct(&dx, 1.0)),
        ("within_goal_fraction".into(), fraction(within, positives)),
        ("level_error_median_pct".into(), pct(&dt, 0.5)),
        ("level_error_p95_pct".into(), pct(&dt, 0.95)),
        (
            named("{c}_interval_covers_fraction"),
            fraction(covers_x, positives),
        ),
        (
            "level_interval_covers_fraction".into(),
            fraction(covers_t, positives),
        ),
        (named("{c}_interval_width_median_m"), pct(&wx, 0.5)),
        ("level_interval_width_median_pct".into(), pct(&wt, 0.5)),
        ("localization_s_median".into(), pct(&wall, 0.5)),
        ("localization_s_p95".into(), pct(&wall, 0.95)),
        ("localization_s_max".into(), pct(&wall, 1.0)),
        ("seconds_per_sensitivity_solve_median".into(), pct(&ts, 0.5)),
        ("seconds_per_plain_solve_median".into(), pct(&tp, 0.5)),
    ])
}

/// The nuisance estimated with the contact (a string's wall friction): its error and coverage
/// over the located cases.
fn nuisance_rows(df: &polars::prelude::DataFrame) -> Result<Vec<(String, f64)>, Error> {
    let f = |name: &str| column(df, name);
    let (detected, tt) = (f("detected")?, f("truth_level_n_m")?);
    let names: Vec<String> = df
        .get_column_names()
        .iter()
        .map(|n| n.to_string())
        .filter(|n| {
            n.starts_with("nuisance_") && !n.ends_with("_ci95_low") && !n.ends_with("_ci95_high")
        })
        .collect();
    let mut rows = Vec::new();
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
        rows.push((format!("{name}_error_median_pct"), percentile(&err, 0.5)));
        rows.push((format!("{name}_error_p95_pct"), percentile(&err, 0.95)));
        rows.push((format!("{name}_error_max_pct"), percentile(&err, 1.0)));
        rows.push((
            format!("{name}_interval_covers_fraction"),
            fraction(covers, located.len()),
        ));
    }
    Ok(rows)
}

pub(super) fn summary_note(t: &Table) -> String {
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
            .map(|(n, v)| {
                // counts (whole numbers) as integers, the rest to four decimals
                if v.fract() == 0.0 && v.abs() < 1e15 {
                    format!("{n} = {}", *v as i64)
                } else {
                    format!("{n} = {v:.4}")
                }
            })
            .collect::<Vec<_>>()
            .join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_are_written_as_integers_and_fractions_to_four_decimals() {
        let t = Table::new("s")
            .with(
                "quantity",
                ColumnData::Str(vec!["cases".into(), "position_error_median_m".into()]),
            )
            .with("value", ColumnData::F64(vec![2.0, 0.00291234]));
        assert_eq!(
            summary_note(&t),
            "localization Monte Carlo: cases = 2, position_error_median_m = 0.0029"
        );
    }
}
