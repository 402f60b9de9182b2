//! What every figure of the paper job reads: the run folders it draws from (the newest
//! succeeded run, the newest complete sweep, the Monte Carlo's source), the run tables as
//! columns, and the misfit-profile figure both plants share.

use std::path::{Path, PathBuf};

use polars::prelude::*;

use super::plot::{plot_figure, Curve, Plot};
use super::PaperReport;
use crate::error::Error;
use crate::record::table::read_parquet;

/// Dashed markers at the drive, J2 and J1.
pub(super) fn rotor_markers(j2_m: Option<f64>, length_m: f64) -> Vec<(f64, String)> {
    let mut v = vec![(0.0, "drive".to_string())];
    if let Some(x) = j2_m {
        v.push((x, "J2".into()));
    }
    if length_m.is_finite() {
        v.push((length_m, "J1".into()));
    }
    v
}

/// The profile likelihood of a contact's position from a localization run: the misfit above
/// the best against the χ²(1) 95 % line that bounds the profile interval, the estimate with
/// its reported interval, the `markers` and the truth (if the run knows it).
pub(super) fn misfit_profile_figure(
    run: &Path,
    figures: &Path,
    stem: &str,
    title: &str,
    x_label: &str,
    mut vertical: Vec<(f64, String)>,
    length_m: f64,
) -> Result<Vec<PathBuf>, Error> {
    let mp = frame(run, "misfit_profile")?;
    let est = frame(run, "contact_estimate")?;
    // the coordinate the plant's tables are written in
    let c = if mp.column("depth_m").is_ok() {
        "depth"
    } else {
        "position"
    };
    let (px, pm) = (f64s(&mp, &format!("{c}_m"))?, f64s(&mp, "misfit")?);
    let (ex, lo, hi, emis) = (
        f64s(&est, &format!("{c}_m"))?,
        f64s(&est, &format!("{c}_ci95_low_m"))?,
        f64s(&est, &format!("{c}_ci95_high_m"))?,
        f64s(&est, "misfit")?,
    );
    let truth = est
        .column(&format!("truth_{c}_m"))
        .ok()
        .and_then(|c| c.f64().ok().and_then(|c| c.get(0)));
    let best = emis
        .first()
        .copied()
        .unwrap_or_else(|| pm.iter().copied().fold(f64::INFINITY, f64::min));
    let excess: Vec<f64> = pm.iter().map(|m| (m - best).max(0.0) + 0.1).collect();
    if let Some(t) = truth {
        vertical.push((t, "truth".into()));
    }
    let mut points = vec![Curve {
        label: "profile points (level and nuisance refitted at fixed position)".into(),
        xs: px,
        ys: excess,
    }];
    let mut lines = vec![Curve {
        label: "chi2(1) 95 %: 1/2 x 3.84 above the best".into(),
        xs: vec![0.0, length_m],
        ys: vec![0.5 * 3.84 + 0.1, 0.5 * 3.84 + 0.1],
    }];
    if let (Some(x), Some(a), Some(b)) = (ex.first(), lo.first(), hi.first()) {
        lines.push(Curve {
            label: format!("estimate {x:.4} m, 95 % interval [{a:.4}, {b:.4}] m"),
            xs: vec![*a, *b],
            ys: vec![0.1, 0.1],
        });
        points.push(Curve {
            label: "estimate".into(),
            xs: vec![*x],
            ys: vec![0.1],
        });
    }
    plot_figure(
        figures,
        stem,
        &Plot {
            title,
            x_label,
            y_label: "1/2 chi2 above the best fit (+0.1)",
            lines: &lines,
            points: &points,
            log_y: true,
            vertical: &vertical,
        },
    )
}

/// The newest run folder under `runs_dir/<name>/` whose parsed manifest passes `keep`.
pub(super) fn newest_run(
    runs_dir: &Path,
    name: &str,
    keep: impl Fn(&Path, &toml::Table) -> bool,
) -> Option<PathBuf> {
    let mut folders: Vec<PathBuf> = std::fs::read_dir(runs_dir.join(name))
        .ok()?
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            std::fs::read_to_string(p.join("manifest.toml"))
                .ok()
                .and_then(|t| t.parse::<toml::Table>().ok())
                .is_some_and(|doc| keep(p, &doc))
        })
        .collect();
    folders.sort();
    folders.pop()
}

/// The newest run under `runs_dir/<name>/` that succeeded (with or without warnings), if any.
pub(super) fn newest_succeeded_run(runs_dir: &Path, name: &str) -> Option<PathBuf> {
    newest_run(runs_dir, name, |_, doc| {
        !doc.contains_key("quick_variant")
            && matches!(
                doc.get("status").and_then(|v| v.as_str()),
                Some("succeeded") | Some("succeeded_with_warnings")
            )
    })
}

/// The newest run of a sweep under `runs_dir/<name>/` that ran every case (a full run or the
/// merge of all shards), if any.
pub(super) fn newest_complete_sweep(runs_dir: &Path, name: &str) -> Option<PathBuf> {
    newest_complete_sweep_of(runs_dir, name, "localization_result")
}

/// The newest run of sweep `name` that ran every case and wrote `table`.
pub(super) fn newest_complete_sweep_of(
    runs_dir: &Path,
    name: &str,
    table: &str,
) -> Option<PathBuf> {
    newest_run(runs_dir, name, |p, doc| {
        let counter = |k: &str| {
            doc.get("counters")
                .and_then(|c| c.get(k))
                .and_then(|v| v.as_integer())
        };
        p.join(format!("tables/{table}.parquet")).is_file()
            && !doc.contains_key("quick_variant")
            && counter("cases_total").is_some()
            && counter("cases_selected") == counter("cases_total")
    })
}

/// The run a Monte Carlo figure is drawn from, and whether it ran every case: the newest
/// complete sweep under `runs_dir`; without one, `None` where the figure `stem` already exists
/// (a figure from a complete run is not replaced by one of the quick cases: the report says it
/// was kept), else the quick run `quick` of this paper job.
pub(super) fn monte_carlo_source(
    quick: Option<&PathBuf>,
    runs_dir: &Path,
    sweep: &str,
    figures: &Path,
    stem: &str,
    study: &str,
    report: &mut PaperReport,
) -> Option<(PathBuf, bool)> {
    let quick = quick?;
    if let Some(full) = newest_complete_sweep(runs_dir, sweep) {
        report.reused.push(format!(
            "{stem}: drawn from the complete run {} (a fresh one: `drillprobe run {study}`)",
            full.display()
        ));
        return Some((full, true));
    }
    if figures.join(format!("{stem}.png")).is_file() {
        report.skipped.push(format!(
            "{stem}: no complete run of the sweep under {}; the figure there is kept (redraw it \
             after `drillprobe run {study}`)",
            runs_dir.display()
        ));
        return None;
    }
    Some((quick.clone(), false))
}

/// A run folder's time stamp (its name without the id), for a caption naming the run.
pub(super) fn run_stamp(run: &Path) -> String {
    run.file_name()
        .map(|s| {
            s.to_string_lossy()
                .split('-')
                .next()
                .unwrap_or("")
                .to_string()
        })
        .unwrap_or_default()
}

pub(super) fn frame(run: &Path, table: &str) -> Result<DataFrame, Error> {
    read_parquet(&run.join("tables").join(format!("{table}.parquet")))
        .map_err(|e| Error::Run(format!("{}: table {table}: {e}", run.display())))
}

pub(super) fn f64s(df: &DataFrame, name: &str) -> Result<Vec<f64>, Error> {
    let col = df
        .column(name)
        .and_then(|c| c.cast(&DataType::Float64))
        .map_err(|e| Error::Run(format!("column {name}: {e}")))?;
    let ca = col.f64().map_err(|e| Error::Run(e.to_string()))?.clone();
    Ok((0..ca.len())
        .map(|i| ca.get(i).unwrap_or(f64::NAN))
        .collect())
}

pub(super) fn strs(df: &DataFrame, name: &str) -> Result<Vec<String>, Error> {
    let ca = df
        .column(name)
        .and_then(|c| c.str().cloned())
        .map_err(|e| Error::Run(format!("column {name}: {e}")))?;
    Ok((0..ca.len())
        .map(|i| ca.get(i).unwrap_or("").to_string())
        .collect())
}

/// Curves of `y` against `x` grouped by the values of `group` (rows filtered by `keep`).
pub(super) fn grouped(
    df: &DataFrame,
    group: &str,
    x: &str,
    y: &str,
    keep: impl Fn(usize) -> bool,
) -> Result<Vec<Curve>, Error> {
    let g = strs(df, group)?;
    let (xs, ys) = (f64s(df, x)?, f64s(df, y)?);
    let mut curves: Vec<Curve> = Vec::new();
    for i in 0..g.len() {
        if !keep(i) {
            continue;
        }
        match curves.iter_mut().find(|c| c.label == g[i]) {
            Some(c) => {
                c.xs.push(xs[i]);
                c.ys.push(ys[i]);
            }
            None => curves.push(Curve {
                label: g[i].clone(),
                xs: vec![xs[i]],
                ys: vec![ys[i]],
            }),
        }
    }
    Ok(curves)
}

/// The distinct values of `keys`, in the order they first appear.
pub(super) fn distinct<T: PartialEq>(keys: impl IntoIterator<Item = T>) -> Vec<T> {
    let mut out: Vec<T> = Vec::new();
    for k in keys {
        if !out.contains(&k) {
            out.push(k);
        }
    }
    out
}

/// The curve `label` of `scale`·y against x over the rows `keep` selects, sorted by x.
pub(super) fn sorted_curve(
    label: String,
    x: &[f64],
    y: &[f64],
    scale: f64,
    keep: impl Fn(usize) -> bool,
) -> Curve {
    let mut idx: Vec<usize> = (0..x.len()).filter(|&i| keep(i)).collect();
    idx.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    Curve {
        label,
        xs: idx.iter().map(|&i| x[i]).collect(),
        ys: idx.iter().map(|&i| scale * y[i]).collect(),
    }
}

pub(super) fn fmt(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.6}")
    } else {
        "—".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Without a complete sweep, a figure already drawn is kept (and the report says so); with
    /// no figure the quick run is drawn, marked as not complete.
    #[test]
    fn a_monte_carlo_figure_is_not_replaced_by_its_quick_cases() {
        let root =
            std::env::temp_dir().join(format!("drillprobe-mc-source-{}", std::process::id()));
        let (runs, figures) = (root.join("runs"), root.join("figures"));
        std::fs::create_dir_all(&figures).unwrap();
        let quick = runs.join("mc/20261216T000000Z-quick");
        let mut report = PaperReport::default();
        let source = |report: &mut PaperReport| {
            monte_carlo_source(
                Some(&quick),
                &runs,
                "mc",
                &figures,
                "mc_fig",
                "s.toml",
                report,
            )
        };
        assert_eq!(source(&mut report), Some((quick.clone(), false)));
        assert!(report.skipped.is_empty());
        std::fs::write(figures.join("mc_fig.png"), b"png").unwrap();
        assert_eq!(source(&mut report), None);
        assert!(report.skipped[0].contains("kept"), "{:?}", report.skipped);
        // no quick run in this job: nothing to draw
        assert_eq!(
            monte_carlo_source(None, &runs, "mc", &figures, "mc_fig", "s.toml", &mut report),
            None
        );
        std::fs::remove_dir_all(&root).unwrap();
    }

    /// A quick variant's run is never taken for the study's full run: neither as its newest
    /// succeeded run nor as a complete sweep.
    #[test]
    fn a_quick_variant_run_is_not_reused_as_the_full_run() {
        let root =
            std::env::temp_dir().join(format!("drillprobe-quick-reuse-{}", std::process::id()));
        let write = |folder: &str, quick: bool| {
            let dir = root.join("s").join(folder);
            std::fs::create_dir_all(dir.join("tables")).unwrap();
            std::fs::write(dir.join("tables/localization_result.parquet"), b"x").unwrap();
            let mut text = String::from("status = \"succeeded\"\n");
            if quick {
                text.push_str("quick_variant = \"a = 1\"\n");
            }
            text.push_str("[counters]\ncases_total = 2\ncases_selected = 2\n");
            std::fs::write(dir.join("manifest.toml"), text).unwrap();
            dir
        };
        let full = write("20261201T000000Z-full", false);
        write("20261202T000000Z-quick", true);
        assert_eq!(newest_succeeded_run(&root, "s"), Some(full.clone()));
        assert_eq!(newest_complete_sweep(&root, "s"), Some(full));
        std::fs::remove_dir_all(&root).unwrap();
    }
}
