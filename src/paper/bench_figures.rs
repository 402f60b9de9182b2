//! The bench's figures: the paper's (Fig. 2-4, Tables 4-5 as plots, mode shapes) and the
//! inverse problems' (the misfit profile, the localization Monte Carlo, the information limit),
//! each from its study's run.

use super::common::{
    distinct, f64s, frame, grouped, misfit_profile_figure, monte_carlo_source, rotor_markers,
    run_stamp, sorted_curve, strs,
};
use super::plot::{line_figure, plot_figure, Curve, Plot};
use super::Figures;
use crate::error::Error;

/// Every bench figure whose study ran.
pub(super) fn draw(f: &mut Figures) -> Result<(), Error> {
    fig2(f)?;
    fig3(f)?;
    fig4(f)?;
    mode_shapes(f)?;
    table4_plot(f)?;
    impulse_responses(f)?;
    contact_profile(f)?;
    bench_monte_carlo(f)?;
    information_limit(f)?;
    resolution_limit(f)?;
    Ok(())
}

/// Fig. 2: the friction law Ψ2.
fn fig2(f: &mut Figures) -> Result<(), Error> {
    let fl = frame(&f.run("fig2_friction_law")?, "friction_law")?;
    f.report.figures.extend(line_figure(
        &f.dir,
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
    Ok(())
}

/// Fig. 3a/3b: drive and J1 speed in the clamp test, per model.
fn fig3(f: &mut Figures) -> Result<(), Error> {
    let sig = frame(&f.run("fig3_clamp_test")?, "signals")?;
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
        f.report.figures.extend(line_figure(
            &f.dir,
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
    Ok(())
}

/// Fig. 4a/4b: spectra after the clamp and before, per model.
fn fig4(f: &mut Figures) -> Result<(), Error> {
    let sp = frame(&f.run("fig4_spectra")?, "spectra")?;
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
        f.report.figures.extend(line_figure(
            &f.dir,
            stem,
            title,
            "frequency [Hz]",
            "amplitude [rad/s]",
            &curves,
        )?);
    }
    Ok(())
}

/// Mode shapes 2-5 of the continuous model (what the paper only describes).
fn mode_shapes(f: &mut Figures) -> Result<(), Error> {
    let ms = frame(&f.run("table3_natural_frequencies")?, "mode_shapes")?;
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
    f.report.figures.extend(line_figure(
        &f.dir,
        "mode_shapes",
        "Continuous mode shapes 2-5, each scaled to a maximum of 1",
        "x [m]",
        "theta / max |theta|",
        &curves,
    )?);
    Ok(())
}

/// Table 4 as a plot: relative frequency error per mode against N.
fn table4_plot(f: &mut Figures) -> Result<(), Error> {
    let lf = frame(&f.run("table4_lumped_frequency_fit")?, "lumped_frequencies")?;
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
    f.report.figures.extend(line_figure(
        &f.dir,
        "table4_frequency_error_vs_n",
        "Lumped vs continuous frequencies against N (Table 4)",
        "N (chain nodes)",
        "log10 |relative error|",
        &curves,
    )?);
    Ok(())
}

/// Impulse responses before (printed dampers) and after the damping fit, against the target.
fn impulse_responses(f: &mut Figures) -> Result<(), Error> {
    let t5 = f.run("table5_damping_fit")?;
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
    f.report.figures.extend(line_figure(
        &f.dir,
        "impulse_responses_n3",
        "Impulse response at J1 before and after the damping fit (Eq. 29-30)",
        "time [s]",
        "J1 angle [rad]",
        &curves,
    )?);
    Ok(())
}

/// The misfit profile of the shipped contact localization.
fn contact_profile(f: &mut Figures) -> Result<(), Error> {
    if let Some(r) = f.run_of.get("contact_localization") {
        f.report.figures.extend(misfit_profile_figure(
            r,
            &f.dir,
            "contact_misfit_profile",
            "Misfit profile of the contact position (contact_localization.toml)",
            "contact position x_c [m]",
            rotor_markers(f.j2_m, f.shaft_length_m.unwrap_or(f64::NAN)),
            f.shaft_length_m.unwrap_or(2.43),
        )?);
    }
    Ok(())
}

/// The localization Monte Carlo (issue 14): from the newest complete run of the sweep under
/// the runs folder; without one, a figure already there (from a complete run) is kept, else
/// the quick cases just run are drawn.
fn bench_monte_carlo(f: &mut Figures) -> Result<(), Error> {
    if let Some((folder, complete)) = monte_carlo_source(
        f.run_of.get("localization_monte_carlo"),
        &f.runs_dir,
        "localization_monte_carlo",
        &f.dir,
        "localization_monte_carlo",
        "studies/localization_monte_carlo.toml",
        &mut f.report,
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
        f.report.figures.extend(plot_figure(
            &f.dir,
            "localization_monte_carlo",
            &Plot {
                title: &format!(
                    "Localization Monte Carlo: {} located cases{} (80-node truth, 12-node contact chain)",
                    located.len(),
                    if complete {
                        format!(", run {}", run_stamp(&folder))
                    } else {
                        " (quick run only)".to_string()
                    }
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
                vertical: &rotor_markers(f.j2_m, length),
            },
        )?);
    }
    Ok(())
}

/// The information limit of the contact position along the shaft.
fn information_limit(f: &mut Figures) -> Result<(), Error> {
    if let Some(r) = f.run_of.get("information_limit") {
        let cr = frame(r, "cramer_rao")?;
        let (set, level, x, sx) = (
            strs(&cr, "nuisance")?,
            f64s(&cr, "level_n_m")?,
            f64s(&cr, "position_m")?,
            f64s(&cr, "sigma_position_m")?,
        );
        let keys = distinct(set.iter().cloned().zip(level.iter().copied()));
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
                sorted_curve(
                    format!("3 sigma_CRB, {lv} N m, {}", nuisance_label(s)),
                    &x,
                    &sx,
                    3e3,
                    |i| &set[i] == s && level[i] == *lv,
                )
            })
            .collect();
        let length = x.iter().copied().fold(f64::NEG_INFINITY, f64::max) / 0.97;
        let length = if let Some(l) = f.shaft_length_m {
            l
        } else {
            length
        };
        lines.push(Curve {
            label: "0.5 % of l".into(),
            xs: vec![0.0, length],
            ys: vec![5.0 * length, 5.0 * length],
        });
        let title = format!(
            "Information limit of the contact position (4 V clamp test, 80-node truth; run {})",
            run_stamp(r)
        );
        f.report.figures.extend(plot_figure(
            &f.dir,
            "information_limit",
            &Plot {
                title: &title,
                x_label: "contact position x_c [m]",
                y_label: "3 sigma_CRB(x_c) [mm]",
                lines: &lines,
                points: &[],
                log_y: true,
                vertical: &rotor_markers(f.j2_m, length),
            },
        )?);
    }
    Ok(())
}

/// The resolution limit of two equal contacts: σ_CRB of their separation against the
/// separation, one line per level, beside d/3 (the pair is told apart where σ < d/3).
fn resolution_limit(f: &mut Figures) -> Result<(), Error> {
    let Some(r) = f.run_of.get("several/resolution_limit") else {
        return Ok(());
    };
    let t = frame(r, "resolution")?;
    let (level, d, sd) = (
        f64s(&t, "level_n_m")?,
        f64s(&t, "separation_m")?,
        f64s(&t, "sigma_separation_m")?,
    );
    let mut lines: Vec<Curve> = distinct(level.iter().copied())
        .into_iter()
        .map(|lv| {
            sorted_curve(
                format!("sigma_CRB(separation), two contacts of {lv} N m"),
                &d,
                &sd,
                1e3,
                |i| level[i] == lv,
            )
        })
        .collect();
    let d_max = d.iter().copied().fold(0.0, f64::max);
    let d_min = d.iter().copied().fold(f64::INFINITY, f64::min);
    lines.push(Curve {
        label: "separation / 3 (told apart below this line)".into(),
        xs: vec![d_min, d_max],
        ys: vec![1e3 * d_min / 3.0, 1e3 * d_max / 3.0],
    });
    let title = f.title(
        "several/resolution_limit",
        "Two-contact resolution limit (4 V clamp, 80-node truth, R, T_S0,3 free)",
    );
    f.report.figures.extend(plot_figure(
        &f.dir,
        "resolution_limit",
        &Plot {
            title: &title,
            x_label: "separation of the two contacts [m]",
            y_label: "sigma_CRB of the separation [mm]",
            lines: &lines,
            points: &[],
            log_y: true,
            vertical: &[],
        },
    )?);
    Ok(())
}
