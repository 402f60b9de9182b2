//! The field string's figures (issue 16): the tight-spot Monte Carlo and misfit profile, the
//! stick-slip start-up, frequency against depth, the Cramér–Rao bound of the depth, the FE
//! chain's convergence; each from its study's run when the study was run.

use super::common::{
    f64s, frame, misfit_profile_figure, monte_carlo_source, newest_complete_sweep_of, run_stamp,
    strs,
};
use super::plot::{line_figure, plot_figure, Curve, Plot};
use super::Figures;
use crate::error::Error;

/// Every field figure whose study ran.
pub(super) fn draw(f: &mut Figures) -> Result<(), Error> {
    field_monte_carlo(f)?;
    field_misfit_profile(f)?;
    field_stick_slip(f)?;
    field_regime_map(f)?;
    field_depth_sweep(f)?;
    field_information(f)?;
    field_chain_convergence(f)?;
    Ok(())
}

/// The tight-spot Monte Carlo: the newest complete sweep under the runs folder, else the
/// quick case just run.
fn field_monte_carlo(f: &mut Figures) -> Result<(), Error> {
    if let Some((folder, complete)) = monte_carlo_source(
        f.run_of.get("field/well_b_tight_spot_monte_carlo"),
        &f.runs_dir,
        "well_b_tight_spot_monte_carlo",
        f.dir.as_path(),
        "field_tight_spot_monte_carlo",
        "studies/field/well_b_tight_spot_monte_carlo.toml",
        &mut f.report,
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
        f.report.figures.extend(plot_figure(
            f.dir.as_path(),
            "field_tight_spot_monte_carlo",
            &Plot {
                title: &format!(
                    "Well B tight-spot Monte Carlo: {} located cases{}",
                    order.len(),
                    if complete {
                        format!(", run {}", run_stamp(&folder))
                    } else {
                        " (quick run only)".to_string()
                    }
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
    Ok(())
}

/// The misfit profile of the shipped tight-spot localization.
fn field_misfit_profile(f: &mut Figures) -> Result<(), Error> {
    if let Some(r) = f.run_of.get("field/well_b_tight_spot_localization") {
        let depth = f64s(&frame(r, "localization_result")?, "measured_depth_m")?
            .first()
            .copied()
            .unwrap_or(f64::NAN);
        f.report.figures.extend(misfit_profile_figure(
            r,
            f.dir.as_path(),
            "field_tight_spot_misfit_profile",
            "Misfit profile of the tight-spot depth, Well B (well_b_tight_spot_localization.toml)",
            "tight-spot measured depth [m]",
            vec![(0.0, "surface".to_string()), (depth, "bit".to_string())],
            depth,
        )?);
    }
    Ok(())
}

/// The stick-slip start-up: surface and bit speed, surface torque.
fn field_stick_slip(f: &mut Figures) -> Result<(), Error> {
    if let Some(r) = f.run_of.get("field/well_b_stick_slip") {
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
        let title = f.title(
            "field/well_b_stick_slip",
            "Well B start-up to 40 rpm: surface and bit speed (320 elements, Tsit45)",
        );
        f.report.figures.extend(line_figure(
            f.dir.as_path(),
            "field_stick_slip_speeds",
            &title,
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
        let title = f.title(
            "field/well_b_stick_slip",
            "Well B start-up to 40 rpm: surface torque",
        );
        f.report.figures.extend(line_figure(
            f.dir.as_path(),
            "field_stick_slip_torque",
            &title,
            "time [s]",
            "torque [kN m]",
            &[torque],
        )?);
    }
    Ok(())
}

/// Torsional frequencies against measured depth.
fn field_depth_sweep(f: &mut Figures) -> Result<(), Error> {
    if let Some(r) = f.run_of.get("field/well_b_depth_sweep") {
        let df = frame(r, "frequency_vs_depth")?;
        let (md, case, mode, hz) = (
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
                        ys: keep.iter().map(|&i| hz[i]).collect(),
                    });
                }
            }
        }
        f.report.figures.extend(line_figure(
            f.dir.as_path(),
            "field_frequency_vs_depth",
            "Well B: torsional frequencies against measured depth (BHA sections fixed)",
            "measured depth [m]",
            "frequency [Hz]",
            &curves,
        )?);
    }
    Ok(())
}

/// The Cramér–Rao bound of a tight spot's depth per protocol.
fn field_information(f: &mut Figures) -> Result<(), Error> {
    if let Some(r) = f.run_of.get("field/well_b_tight_spot_information") {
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
        let title = f.title(
            "field/well_b_tight_spot_information",
            "Well B: CRB of a 2 kN m tight spot's depth from surface signals",
        );
        f.report.figures.extend(plot_figure(
            f.dir.as_path(),
            "field_tight_spot_crb",
            &Plot {
                title: &title,
                x_label: "tight-spot depth [m]",
                y_label: "sigma_CRB(depth) [m]",
                lines: &curves,
                points: &[],
                log_y: true,
                vertical: &[],
            },
        )?);
    }
    Ok(())
}

/// The FE chain against the exact frequencies.
fn field_chain_convergence(f: &mut Figures) -> Result<(), Error> {
    if let Some(r) = f.run_of.get("field/well_b_frequencies") {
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
        f.report.figures.extend(plot_figure(
            f.dir.as_path(),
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

/// The stick-slip regime map: period and stick fraction against μ_s, one curve per set point,
/// from the newest complete run of `well_b_stick_slip_regime_map` (the paper job runs only its
/// quick cases; the caption says which run the map comes from).
fn field_regime_map(f: &mut Figures) -> Result<(), Error> {
    let name = "well_b_stick_slip_regime_map";
    let Some(folder) = newest_complete_sweep_of(&f.runs_dir, name, "stick_slip_metrics") else {
        if f.run_of.contains_key(&format!("field/{name}")) {
            f.report.skipped.push(format!(
                "field_regime_map: no complete run of the sweep under {}; draw it after `drillprobe run studies/field/{name}.toml`",
                f.runs_dir.display()
            ));
        }
        return Ok(());
    };
    let df = frame(&folder, "stick_slip_metrics")?;
    let (rpm, mu, period, stick) = (
        f64s(&df, "simulation_setpoint_rpm")?,
        f64s(&df, "string_wall_friction_coefficient")?,
        f64s(&df, "period_s")?,
        f64s(&df, "stick_fraction")?,
    );
    let mut speeds: Vec<f64> = rpm.clone();
    speeds.sort_by(f64::total_cmp);
    speeds.dedup();
    let run_id = folder
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    for (stem, title, y_label, values) in [
        (
            "field_regime_map_period",
            "stick-slip period",
            "period [s]",
            &period,
        ),
        (
            "field_regime_map_stick_fraction",
            "bit stick fraction",
            "stick fraction",
            &stick,
        ),
    ] {
        let curves: Vec<Curve> = speeds
            .iter()
            .map(|&s| {
                let mut pts: Vec<(f64, f64)> = (0..rpm.len())
                    .filter(|&i| rpm[i] == s && values[i].is_finite())
                    .map(|i| (mu[i], values[i]))
                    .collect();
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                Curve {
                    label: format!("{s} rpm"),
                    xs: pts.iter().map(|p| p.0).collect(),
                    ys: pts.iter().map(|p| p.1).collect(),
                }
            })
            .collect();
        f.report.figures.extend(line_figure(
            f.dir.as_path(),
            stem,
            &format!(
                "Well B regime map: {title}, run {}",
                run_id.rsplit('-').next().unwrap_or(&run_id)
            ),
            "static wall-friction coefficient mu_s",
            y_label,
            &curves,
        )?);
    }
    Ok(())
}
