//! `drillprobe paper`: runs the paper's studies and regenerates its figures (plotters, SVG and
//! PNG with an embedded font) and tables (Markdown, ours beside the printed values) from the run
//! tables — never from a separate simulation. A sink: it reads run folders and writes files.

use std::path::{Path, PathBuf};

use polars::prelude::*;

use crate::error::Error;
use crate::record::table::read_parquet;
use crate::study::{runner, sweep_run, Study};

mod plot;
pub use plot::{line_figure, plot_figure, Curve, Plot};

/// What to regenerate and where.
#[derive(Debug, Clone)]
pub struct PaperOptions {
    /// The repository root (where `studies/` is).
    pub repo_root: PathBuf,
    /// Output folder (`paper/`): `figures/` and `tables/` go below it.
    pub out_dir: PathBuf,
    /// Root of the run folders.
    pub runs_dir: PathBuf,
    /// Only the studies behind the figures and tables, without the slow contact localization
    /// (the full run covers every study in `studies/`).
    pub quick: bool,
}

/// What was written.
#[derive(Debug, Clone, Default)]
pub struct PaperReport {
    /// Figure files (SVG and PNG).
    pub figures: Vec<PathBuf>,
    /// Table files.
    pub tables: Vec<PathBuf>,
    /// The run folder of each study.
    pub runs: Vec<(String, PathBuf)>,
    /// Sweep cases that failed (a sweep's statistics keep them; the paper is still drawn).
    pub failed_cases: Vec<String>,
    /// Studies not run by the paper job, and why.
    pub skipped: Vec<String>,
}

/// Dashed markers at the drive, J2 and J1.
fn rotor_markers(j2_m: Option<f64>, length_m: f64) -> Vec<(f64, String)> {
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
fn misfit_profile_figure(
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
fn newest_run(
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
fn newest_succeeded_run(runs_dir: &Path, name: &str) -> Option<PathBuf> {
    newest_run(runs_dir, name, |_, doc| {
        matches!(
            doc.get("status").and_then(|v| v.as_str()),
            Some("succeeded") | Some("succeeded_with_warnings")
        )
    })
}

/// The newest run of a sweep under `runs_dir/<name>/` that ran every case (a full run or the
/// merge of all shards), if any.
fn newest_complete_sweep(runs_dir: &Path, name: &str) -> Option<PathBuf> {
    newest_run(runs_dir, name, |p, doc| {
        let counter = |k: &str| {
            doc.get("counters")
                .and_then(|c| c.get(k))
                .and_then(|v| v.as_integer())
        };
        p.join("tables/localization_result.parquet").is_file()
            && counter("cases_total").is_some()
            && counter("cases_selected") == counter("cases_total")
    })
}

/// The run a Monte Carlo figure is drawn from, and whether it ran every case: the newest
/// complete sweep under `runs_dir`; without one, `None` where the figure `stem` already exists
/// (a figure from a complete run is not replaced by one of the quick cases: the report says it
/// was kept), else the quick run `quick` of this paper job.
fn monte_carlo_source(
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

fn frame(run: &Path, table: &str) -> Result<DataFrame, Error> {
    read_parquet(&run.join("tables").join(format!("{table}.parquet")))
        .map_err(|e| Error::Run(format!("{}: table {table}: {e}", run.display())))
}

fn f64s(df: &DataFrame, name: &str) -> Result<Vec<f64>, Error> {
    let col = df
        .column(name)
        .and_then(|c| c.cast(&DataType::Float64))
        .map_err(|e| Error::Run(format!("column {name}: {e}")))?;
    let ca = col.f64().map_err(|e| Error::Run(e.to_string()))?.clone();
    Ok((0..ca.len())
        .map(|i| ca.get(i).unwrap_or(f64::NAN))
        .collect())
}

fn strs(df: &DataFrame, name: &str) -> Result<Vec<String>, Error> {
    let ca = df
        .column(name)
        .and_then(|c| c.str().cloned())
        .map_err(|e| Error::Run(format!("column {name}: {e}")))?;
    Ok((0..ca.len())
        .map(|i| ca.get(i).unwrap_or("").to_string())
        .collect())
}

/// Curves of `y` against `x` grouped by the values of `group` (rows filtered by `keep`).
fn grouped(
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

fn fmt(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.6}")
    } else {
        "—".into()
    }
}

/// Runs the paper's studies and regenerates figures and tables.
pub fn regenerate(opts: &PaperOptions) -> Result<PaperReport, Error> {
    let mut studies = vec![
        "table3_natural_frequencies",
        "fig2_friction_law",
        "table4_lumped_frequency_fit",
        "table5_damping_fit",
        "fig3_clamp_test",
        "fig4_spectra",
    ];
    let mut names: Vec<String> = studies.iter().map(|s| s.to_string()).collect();
    if !opts.quick {
        // the full run covers every shipped study (the paper's and what goes beyond it)
        let all = crate::study::collect_study_files(&[opts.repo_root.join("studies")])?;
        for f in all {
            let stem = f
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            if !stem.starts_with('.') && !names.contains(&stem) {
                names.push(stem);
            }
        }
    }
    // the field-scale studies (issue 16; about 2.5 min together, most of it the depth
    // information of the start-up), in the full run only
    if !opts.quick {
        for f in crate::study::collect_study_files(&[opts.repo_root.join("studies").join("field")])?
        {
            if let Some(stem) = f.file_stem() {
                names.push(format!("field/{}", stem.to_string_lossy()));
            }
        }
    }
    studies.clear();
    let figures = opts.out_dir.join("figures");
    let tables = opts.out_dir.join("tables");
    for d in [&figures, &tables] {
        std::fs::create_dir_all(d).map_err(|e| Error::Run(format!("{}: {e}", d.display())))?;
    }
    let mut report = PaperReport::default();
    let mut run_of = std::collections::BTreeMap::new();
    let (mut j2_m, mut shaft_length_m): (Option<f64>, Option<f64>) = (None, None);
    for name in &names {
        let path = opts.repo_root.join("studies").join(format!("{name}.toml"));
        let study = Study::load(&path)?;
        if name == "localization_monte_carlo"
            || name == "information_limit"
            || name == "contact_localization"
        {
            j2_m = Some(study.bench()?.rotor2_position_m);
            shaft_length_m = Some(study.bench()?.shaft_length_m);
        }
        // the information limit (one sensitivity solve of the 80-node truth per position and
        // level; 7 min on 2 cores on 2026-12-19, up to 15 min) is drawn from its newest
        // succeeded run under the runs folder (`drillprobe run studies/information_limit.toml`),
        // never run here
        if name == "information_limit" {
            match newest_succeeded_run(&opts.runs_dir, name) {
                Some(f) => {
                    run_of.insert(name.to_string(), f.clone());
                    report.runs.push((name.to_string(), f));
                }
                None => report.skipped.push(format!(
                    "{name}: no succeeded run under {}; its figure needs `drillprobe run studies/{name}.toml` first (more than 15 min on 2 cores)",
                    opts.runs_dir.display()
                )),
            }
            continue;
        }
        // a sweep runs its quick cases here; the full sweep is `drillprobe run <study>`
        let is_sweep = study.sweep().is_some();
        let outcome = match study.sweep() {
            Some(_) => sweep_run::run_sweep(
                &study,
                &opts.runs_dir,
                sweep_run::SweepOptions {
                    shard: None,
                    quick: true,
                },
            )?,
            None => runner::run(&study, &opts.runs_dir)?,
        };
        if let Some(e) = outcome.error {
            if !is_sweep {
                return Err(Error::Run(format!("{name}: {e}")));
            }
            // a sweep's failed cases are results of the sweep (status and numbers in its
            // `cases` table), not a reason to stop drawing the paper
            report.failed_cases.push(format!("{name}: {e}"));
        }
        run_of.insert(name.to_string(), outcome.folder.clone());
        report.runs.push((name.to_string(), outcome.folder));
    }
    let run = |n: &str| run_of[n].clone();
    // Fig. 2
    let fl = frame(&run("fig2_friction_law"), "friction_law")?;
    report.figures.extend(line_figure(
        &figures,
        "fig2_psi2",
        "Fig. 2: friction law Psi2",
        "eta = omega / omega0",
        "Psi2",
        &[Curve {
            label: "Psi2 (alpha_s = 5, lambda_s = 0.9)".into(),
            xs: f64s(&fl, "eta")?,
            ys: f64s(&fl, "psi2")?,
        }],
    )?);
    // Fig. 3a/3b
    let sig = frame(&run("fig3_clamp_test"), "signals")?;
    for (stem, col, title) in [
        (
            "fig3a_drive_speed",
            "drive_speed_rad_s",
            "Fig. 3a: drive speed, clamp test (4 V, J1 locked at 1.2 s)",
        ),
        (
            "fig3b_rotor1_speed",
            "rotor1_speed_rad_s",
            "Fig. 3b: J1 speed, clamp test",
        ),
    ] {
        let curves = grouped(&sig, "model", "time_s", col, |_| true)?;
        report.figures.extend(line_figure(
            &figures,
            stem,
            title,
            "time [s]",
            if col == "drive_speed_rad_s" {
                "drive speed [rad/s]"
            } else {
                "J1 speed [rad/s]"
            },
            &curves,
        )?);
    }
    // Fig. 4a/4b: spectra after the clamp and before, per model
    let sp = frame(&run("fig4_spectra"), "spectra")?;
    let (signal, segment) = (strs(&sp, "signal")?, strs(&sp, "segment")?);
    let freq = f64s(&sp, "freq_hz")?;
    for (stem, which, title) in [
        (
            "fig4a_drive_spectrum",
            "drive_speed_rad_s",
            "Fig. 4a: spectrum of the drive speed",
        ),
        (
            "fig4b_rotor1_spectrum",
            "rotor1_speed_rad_s",
            "Fig. 4b: spectrum of the J1 speed (before the clamp)",
        ),
    ] {
        let seg = if which == "drive_speed_rad_s" {
            "after_clamp"
        } else {
            "before_clamp"
        };
        let mut curves = grouped(&sp, "model", "freq_hz", "amplitude", |i| {
            signal[i] == which && segment[i] == seg && freq[i] <= 5.0
        })?;
        for c in &mut curves {
            c.label = format!("{} ({seg})", c.label);
        }
        report.figures.extend(line_figure(
            &figures,
            stem,
            title,
            "frequency [Hz]",
            "amplitude [rad/s]",
            &curves,
        )?);
    }
    // mode shapes (what the paper only describes)
    let ms = frame(&run("table3_natural_frequencies"), "mode_shapes")?;
    let mode = f64s(&ms, "mode")?;
    let mut curves = Vec::new();
    for m in 2..=5 {
        let (x, t) = (f64s(&ms, "x_m")?, f64s(&ms, "theta")?);
        let keep: Vec<usize> = (0..mode.len()).filter(|&i| mode[i] == m as f64).collect();
        // each shape scaled to a maximum |θ| of 1 (at the mass normalisation of the table the
        // shaft modes are tiny beside the rotor-dominated ones and draw as flat lines)
        let peak = keep
            .iter()
            .map(|&i| t[i].abs())
            .fold(0.0, f64::max)
            .max(1e-300);
        curves.push(Curve {
            label: format!("mode {m} (scaled to max |theta| = 1)"),
            xs: keep.iter().map(|&i| x[i]).collect(),
            ys: keep.iter().map(|&i| t[i] / peak).collect(),
        });
    }
    report.figures.extend(line_figure(
        &figures,
        "mode_shapes",
        "Continuous mode shapes 2-5, each scaled to a maximum of 1",
        "x [m]",
        "theta / max |theta|",
        &curves,
    )?);
    // Table 4 as a plot: relative frequency error per mode against N
    let lf = frame(&run("table4_lumped_frequency_fit"), "lumped_frequencies")?;
    let (n, modes, err) = (
        f64s(&lf, "n_dof")?,
        f64s(&lf, "mode")?,
        f64s(&lf, "rel_err")?,
    );
    let mut curves = Vec::new();
    for m in 2..=3 {
        let keep: Vec<usize> = (0..n.len()).filter(|&i| modes[i] == m as f64).collect();
        curves.push(Curve {
            label: format!("mode {m}: log10 |rel. error|"),
            xs: keep.iter().map(|&i| n[i]).collect(),
            ys: keep
                .iter()
                .map(|&i| err[i].abs().max(1e-16).log10())
                .collect(),
        });
    }
    report.figures.extend(line_figure(
        &figures,
        "table4_frequency_error_vs_n",
        "Lumped vs continuous frequencies against N (Table 4)",
        "N (chain nodes)",
        "log10 |relative error|",
        &curves,
    )?);
    // impulse responses before (printed dampers) and after the damping fit, against the target
    let t5 = run("table5_damping_fit");
    let target = frame(&t5, "impulse_target")?;
    let resp = frame(&t5, "impulse_responses")?;
    let (rn, rm) = (f64s(&resp, "n_dof")?, strs(&resp, "method")?);
    let mut curves = vec![Curve {
        label: "continuous model (target)".into(),
        xs: f64s(&target, "time_s")?,
        ys: f64s(&target, "rotor1_theta_rad")?,
    }];
    for (method, label) in [
        ("paper_table5", "N = 3, printed dampers"),
        ("convex_modal", "N = 3, convex fit"),
        ("gradient_nonnegative", "N = 3, gradient fit (c >= 0)"),
    ] {
        let mut c = grouped(&resp, "method", "time_s", "rotor1_theta_rad", |i| {
            rn[i] == 3.0 && rm[i] == method
        })?;
        if let Some(mut c) = c.pop() {
            c.label = label.into();
            curves.push(c);
        }
    }
    report.figures.extend(line_figure(
        &figures,
        "impulse_responses_n3",
        "Impulse response at J1 before and after the damping fit (Eq. 29-30)",
        "time [s]",
        "J1 angle [rad]",
        &curves,
    )?);
    if let Some(r) = run_of.get("contact_localization") {
        report.figures.extend(misfit_profile_figure(
            r,
            &figures,
            "contact_misfit_profile",
            "Misfit profile of the contact position (contact_localization.toml)",
            "contact position x_c [m]",
            rotor_markers(j2_m, shaft_length_m.unwrap_or(f64::NAN)),
            shaft_length_m.unwrap_or(2.43),
        )?);
    }
    // the localization Monte Carlo (issue 14): from the newest complete run of the sweep under
    // the runs folder (`drillprobe run studies/localization_monte_carlo.toml`); without one, a
    // figure already there (from a complete run) is kept, else the quick cases just run are drawn
    if let Some((folder, complete)) = monte_carlo_source(
        run_of.get("localization_monte_carlo"),
        &opts.runs_dir,
        "localization_monte_carlo",
        &figures,
        "localization_monte_carlo",
        "studies/localization_monte_carlo.toml",
        &mut report,
    ) {
        let res = frame(&folder, "localization_result")?;
        let (xt, x, l, crb, tt, det) = (
            f64s(&res, "truth_position_m")?,
            f64s(&res, "position_m")?,
            f64s(&res, "shaft_length_m")?,
            f64s(&res, "crb_position_std_m")?,
            f64s(&res, "truth_level_n_m")?,
            res.column("detected")
                .and_then(|c| c.bool().cloned())
                .map_err(|e| Error::Run(format!("localization_result: detected: {e}")))?,
        );
        let located: Vec<usize> = (0..xt.len())
            .filter(|&i| tt[i] > 0.0 && det.get(i) == Some(true))
            .collect();
        let mut order = located.clone();
        order.sort_by(|&a, &b| xt[a].total_cmp(&xt[b]));
        let pct = |i: usize, v: f64| 100.0 * v / l[i];
        let length = l.first().copied().unwrap_or(f64::NAN);
        report.figures.extend(plot_figure(
            &figures,
            "localization_monte_carlo",
            &Plot {
                title: &format!(
                    "Localization Monte Carlo: {} located cases{} (80-node truth, 12-node contact chain)",
                    located.len(),
                    if complete { "" } else { " (quick run only)" }
                ),
                x_label: "true contact position x_c [m]",
                y_label: "|position error| [% of l]",
                lines: &[Curve {
                    label: "0.5 % of l".into(),
                    xs: vec![0.0, length],
                    ys: vec![0.5, 0.5],
                }],
                points: &[
                    Curve {
                        label: "|x_c estimate - x_c|".into(),
                        xs: order.iter().map(|&i| xt[i]).collect(),
                        ys: order.iter().map(|&i| pct(i, (x[i] - xt[i]).abs())).collect(),
                    },
                    Curve {
                        label: "3 sigma_CRB (truth model)".into(),
                        xs: order.iter().map(|&i| xt[i]).collect(),
                        ys: order.iter().map(|&i| pct(i, 3.0 * crb[i])).collect(),
                    },
                ],
                log_y: true,
                vertical: &rotor_markers(j2_m, length),
            },
        )?);
    }
    if let Some(r) = run_of.get("information_limit") {
        let cr = frame(r, "cramer_rao")?;
        let (set, level, x, sx) = (
            strs(&cr, "nuisance")?,
            f64s(&cr, "level_n_m")?,
            f64s(&cr, "position_m")?,
            f64s(&cr, "sigma_position_m")?,
        );
        let mut keys: Vec<(String, f64)> = Vec::new();
        for i in 0..set.len() {
            if !keys.iter().any(|k| k.0 == set[i] && k.1 == level[i]) {
                keys.push((set[i].clone(), level[i]));
            }
        }
        let nuisance_label = |s: &str| {
            if s.contains("rotor1") {
                "R, T_S0,3, T_S0,2, T_S0,1 free".to_string()
            } else if s == "none" {
                "nothing else free".to_string()
            } else if s.contains("drive_friction") {
                "R, T_S0,3 free (rotor bearings calibrated)".to_string()
            } else {
                "R free (all bearings calibrated)".to_string()
            }
        };
        let mut lines: Vec<Curve> = keys
            .iter()
            .map(|(s, lv)| {
                let mut idx: Vec<usize> = (0..x.len())
                    .filter(|&i| &set[i] == s && level[i] == *lv)
                    .collect();
                idx.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
                Curve {
                    label: format!("3 sigma_CRB, {lv} N m, {}", nuisance_label(s)),
                    xs: idx.iter().map(|&i| x[i]).collect(),
                    ys: idx.iter().map(|&i| 3e3 * sx[i]).collect(),
                }
            })
            .collect();
        let length = x.iter().copied().fold(f64::NEG_INFINITY, f64::max) / 0.97;
        let length = if let Some(l) = shaft_length_m {
            l
        } else {
            length
        };
        lines.push(Curve {
            label: "0.5 % of l".into(),
            xs: vec![0.0, length],
            ys: vec![5.0 * length, 5.0 * length],
        });
        report.figures.extend(plot_figure(
            &figures,
            "information_limit",
            &Plot {
                title: "Information limit of the contact position (4 V clamp test, 80-node truth)",
                x_label: "contact position x_c [m]",
                y_label: "3 sigma_CRB(x_c) [mm]",
                lines: &lines,
                points: &[],
                log_y: true,
                vertical: &rotor_markers(j2_m, length),
            },
        )?);
    }
    // Tables
    let nf = frame(&run("table3_natural_frequencies"), "natural_frequencies")?;
    let mut t3 = String::from("# Table 3: natural frequencies of the continuous model\n\nl1 = 1.7415 m variant (ERRATA 2).\n\n| mode | λ (ours) | λ (paper) | f [Hz] (ours) | f [Hz] (paper) | rel. diff |\n|---|---|---|---|---|---|\n");
    let (m3, l3, pl3, f3, pf3, rd3) = (
        f64s(&nf, "mode")?,
        f64s(&nf, "lambda")?,
        f64s(&nf, "paper_lambda")?,
        f64s(&nf, "freq_hz")?,
        f64s(&nf, "paper_freq_hz")?,
        f64s(&nf, "rel_diff")?,
    );
    for i in 0..m3.len() {
        t3.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            m3[i],
            fmt(l3[i]),
            fmt(pl3[i]),
            fmt(f3[i]),
            fmt(pf3[i]),
            fmt(rd3[i])
        ));
    }
    let lfit = frame(&run("table4_lumped_frequency_fit"), "lumped_fit")?;
    let mut t4 = String::from("# Table 4: lumped chains fitted to the continuous frequencies\n\n| N | Ψ_obj (ours) | Ψ_obj (paper) | max rel. freq. error | iterations |\n|---|---|---|---|---|\n");
    let (n4, p4, pp4, e4, it4) = (
        f64s(&lfit, "n_dof")?,
        f64s(&lfit, "psi_obj")?,
        f64s(&lfit, "paper_psi_obj")?,
        f64s(&lfit, "max_rel_freq_err")?,
        f64s(&lfit, "iterations")?,
    );
    for i in 0..n4.len() {
        t4.push_str(&format!(
            "| {} | {:.3e} | {} | {:.2e} | {} |\n",
            n4[i],
            p4[i],
            if pp4[i].is_finite() {
                format!("{:.3e}", pp4[i])
            } else {
                "—".into()
            },
            e4[i],
            it4[i]
        ));
    }
    let df5 = frame(&run("table5_damping_fit"), "damping_fit")?;
    let mut t5 = String::from("# Table 5: lumped dampers\n\nThe printed values (`paper_table5`) give an indefinite damping matrix and an unstable coupled bench (ERRATA 12).\n\n| N | method | index | c [N m s/rad] | Φ_obj [rad] | PSD | stable |\n|---|---|---|---|---|---|---|\n");
    let (n5, meth, idx, c5, phi5) = (
        f64s(&df5, "n_dof")?,
        strs(&df5, "method")?,
        f64s(&df5, "c_index")?,
        f64s(&df5, "c_value")?,
        f64s(&df5, "phi_obj")?,
    );
    let psd = df5.column("psd").ok().and_then(|c| c.bool().ok().cloned());
    let stable = df5
        .column("stable")
        .ok()
        .and_then(|c| c.bool().ok().cloned());
    for i in 0..n5.len() {
        let b = |c: &Option<BooleanChunked>| {
            c.as_ref()
                .and_then(|c| c.get(i))
                .map_or("—".to_string(), |v| v.to_string())
        };
        t5.push_str(&format!(
            "| {} | {} | {} | {:.5} | {:.4e} | {} | {} |\n",
            n5[i],
            meth[i],
            idx[i],
            c5[i],
            phi5[i],
            b(&psd),
            b(&stable)
        ));
    }
    field_figures(&run_of, &opts.runs_dir, &figures, &mut report)?;
    for (name, text) in [("table3.md", t3), ("table4.md", t4), ("table5.md", t5)] {
        let p = tables.join(name);
        std::fs::write(&p, text).map_err(|e| Error::Run(format!("{}: {e}", p.display())))?;
        report.tables.push(p);
    }
    Ok(report)
}

/// The field-scale figures (issue 16): stick-slip time series, frequency against depth, the
/// FE chain's convergence; each from its study's run when the study was run.
fn field_figures(
    run_of: &std::collections::BTreeMap<String, PathBuf>,
    runs_dir: &Path,
    figures: &Path,
    report: &mut PaperReport,
) -> Result<(), Error> {
    // the tight-spot Monte Carlo: the newest complete sweep under the runs folder, else the
    // quick case just run
    if let Some((folder, complete)) = monte_carlo_source(
        run_of.get("field/well_b_tight_spot_monte_carlo"),
        runs_dir,
        "well_b_tight_spot_monte_carlo",
        figures,
        "field_tight_spot_monte_carlo",
        "studies/field/well_b_tight_spot_monte_carlo.toml",
        report,
    ) {
        let res = frame(&folder, "localization_result")?;
        let (dt, d, md, crb, tt) = (
            f64s(&res, "truth_depth_m")?,
            f64s(&res, "depth_m")?,
            f64s(&res, "measured_depth_m")?,
            f64s(&res, "crb_depth_std_m")?,
            f64s(&res, "truth_level_n_m")?,
        );
        let det = res
            .column("detected")
            .and_then(|c| c.bool().cloned())
            .map_err(|e| Error::Run(format!("localization_result: detected: {e}")))?;
        let mut order: Vec<usize> = (0..dt.len())
            .filter(|&i| tt[i] > 0.0 && det.get(i) == Some(true) && d[i].is_finite())
            .collect();
        order.sort_by(|&a, &b| dt[a].total_cmp(&dt[b]));
        let length = md.first().copied().unwrap_or(f64::NAN);
        report.figures.extend(plot_figure(
            figures,
            "field_tight_spot_monte_carlo",
            &Plot {
                title: &format!(
                    "Well B tight-spot Monte Carlo: {} located cases{}",
                    order.len(),
                    if complete { "" } else { " (quick run only)" }
                ),
                x_label: "true tight-spot depth [m]",
                y_label: "|depth error| [m]",
                lines: &[Curve {
                    label: "1 % of the measured depth".into(),
                    xs: vec![0.0, length],
                    ys: vec![0.01 * length, 0.01 * length],
                }],
                points: &[
                    Curve {
                        label: "|depth estimate - depth|".into(),
                        xs: order.iter().map(|&i| dt[i]).collect(),
                        ys: order.iter().map(|&i| (d[i] - dt[i]).abs()).collect(),
                    },
                    Curve {
                        label: "3 sigma_CRB (truth model)".into(),
                        xs: order.iter().map(|&i| dt[i]).collect(),
                        ys: order.iter().map(|&i| 3.0 * crb[i]).collect(),
                    },
                ],
                log_y: true,
                vertical: &[],
            },
        )?);
    }
    if let Some(r) = run_of.get("field/well_b_tight_spot_localization") {
        let depth = f64s(&frame(r, "localization_result")?, "measured_depth_m")?
            .first()
            .copied()
            .unwrap_or(f64::NAN);
        report.figures.extend(misfit_profile_figure(
            r,
            figures,
            "field_tight_spot_misfit_profile",
            "Misfit profile of the tight-spot depth, Well B (well_b_tight_spot_localization.toml)",
            "tight-spot measured depth [m]",
            vec![(0.0, "surface".to_string()), (depth, "bit".to_string())],
            depth,
        )?);
    }
    if let Some(r) = run_of.get("field/well_b_stick_slip") {
        let df = frame(r, "stick_slip_series")?;
        let t = f64s(&df, "time_s")?;
        let every = (t.len() / 3000).max(1);
        let pick = |v: Vec<f64>| v.into_iter().step_by(every).collect::<Vec<f64>>();
        let ts = pick(t.clone());
        let speeds: Vec<Curve> = [
            ("surface_speed_rad_s", "surface (top drive) speed"),
            ("bit_speed_rad_s", "bit speed"),
            ("setpoint_rad_s", "set point"),
        ]
        .iter()
        .map(|(c, label)| {
            Ok(Curve {
                label: label.to_string(),
                xs: ts.clone(),
                ys: pick(f64s(&df, c)?),
            })
        })
        .collect::<Result<_, Error>>()?;
        report.figures.extend(line_figure(
            figures,
            "field_stick_slip_speeds",
            "Well B start-up to 40 rpm: surface and bit speed (160 elements, Tsit45)",
            "time [s]",
            "speed [rad/s]",
            &speeds,
        )?);
        let torque = Curve {
            label: "surface (drive) torque".into(),
            xs: ts.clone(),
            ys: pick(f64s(&df, "surface_torque_n_m")?)
                .iter()
                .map(|v| v / 1e3)
                .collect(),
        };
        report.figures.extend(line_figure(
            figures,
            "field_stick_slip_torque",
            "Well B start-up to 40 rpm: surface torque",
            "time [s]",
            "torque [kN m]",
            &[torque],
        )?);
    }
    if let Some(r) = run_of.get("field/well_b_depth_sweep") {
        let df = frame(r, "frequency_vs_depth")?;
        let (md, case, mode, f) = (
            f64s(&df, "measured_depth_m")?,
            strs(&df, "case")?,
            f64s(&df, "mode")?,
            f64s(&df, "frequency_hz")?,
        );
        let mut curves = Vec::new();
        for (c, label) in [
            ("free_top_drive", "free top (top-drive inertia)"),
            ("clamped", "clamped top"),
            ("closed_loop", "closed loop (PI top drive)"),
        ] {
            for m in [1.0, 2.0] {
                let keep: Vec<usize> = (0..md.len())
                    .filter(|&i| case[i] == c && mode[i] == m)
                    .collect();
                if !keep.is_empty() {
                    curves.push(Curve {
                        label: format!("mode {m}, {label}"),
                        xs: keep.iter().map(|&i| md[i]).collect(),
                        ys: keep.iter().map(|&i| f[i]).collect(),
                    });
                }
            }
        }
        report.figures.extend(line_figure(
            figures,
            "field_frequency_vs_depth",
            "Well B: torsional frequencies against measured depth (BHA sections fixed)",
            "measured depth [m]",
            "frequency [Hz]",
            &curves,
        )?);
    }
    if let Some(r) = run_of.get("field/well_b_tight_spot_information") {
        let df = frame(r, "cramer_rao")?;
        let (proto, depth, nuis, sd) = (
            strs(&df, "protocol")?,
            f64s(&df, "depth_m")?,
            strs(&df, "nuisance")?,
            f64s(&df, "sigma_depth_m")?,
        );
        let mut names: Vec<String> = proto.clone();
        names.dedup();
        // σ_CRB above the measured depth means "not identifiable" (its value is the
        // pseudo-inverse of a near-singular Fisher matrix): drawn at the cap, and said so
        let cap = f64s(&df, "measured_depth_m")?
            .first()
            .copied()
            .unwrap_or(f64::INFINITY);
        let mut curves = Vec::new();
        for name in &names {
            for (n, label) in [
                ("none", "mu_s known"),
                ("wall_friction_coefficient", "mu_s free"),
            ] {
                let keep: Vec<usize> = (0..depth.len())
                    .filter(|&i| &proto[i] == name && nuis[i] == n && !sd[i].is_nan())
                    .collect();
                if !keep.is_empty() {
                    let capped = keep.iter().any(|&i| sd[i] >= cap);
                    curves.push(Curve {
                        label: format!(
                            "{name}, {label}{}",
                            if capped {
                                " (at the cap: not identifiable)"
                            } else {
                                ""
                            }
                        ),
                        xs: keep.iter().map(|&i| depth[i]).collect(),
                        ys: keep.iter().map(|&i| sd[i].min(cap)).collect(),
                    });
                }
            }
        }
        report.figures.extend(plot_figure(
            figures,
            "field_tight_spot_crb",
            &Plot {
                title:
                    "Well B: Cramer-Rao bound of a 2 kN m tight spot's depth from surface signals",
                x_label: "tight-spot depth [m]",
                y_label: "sigma_CRB(depth) [m]",
                lines: &curves,
                points: &[],
                log_y: true,
                vertical: &[],
            },
        )?);
    }
    if let Some(r) = run_of.get("field/well_b_frequencies") {
        let df = frame(r, "chain_convergence")?;
        let (n, top, mode, err) = (
            f64s(&df, "elements")?,
            strs(&df, "top_condition")?,
            f64s(&df, "mode")?,
            f64s(&df, "relative_error")?,
        );
        let mut curves = Vec::new();
        for m in 1..=4 {
            let keep: Vec<usize> = (0..n.len())
                .filter(|&i| top[i] == "free_top_drive" && mode[i] == m as f64)
                .collect();
            curves.push(Curve {
                label: format!("mode {m}"),
                xs: keep.iter().map(|&i| n[i]).collect(),
                ys: keep.iter().map(|&i| err[i].abs()).collect(),
            });
        }
        report.figures.extend(plot_figure(
            figures,
            "field_chain_convergence",
            &Plot {
                title: "Well B: FE chain against the exact frequencies (free top), second order",
                x_label: "elements",
                y_label: "|relative frequency error|",
                lines: &curves,
                points: &[],
                log_y: true,
                vertical: &[],
            },
        )?);
    }
    Ok(())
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
}
