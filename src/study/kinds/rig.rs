//! `rig_identify`: a real rig record (MAT v5) → the top speed's glitches masked and counted →
//! the sensors' noise read off the record → the rig model fitted on the fit window once per
//! friction-law form → the forms compared (BIC) → every window predicted by the best form
//! from its own inputs: tables `glitches`, `noise`, `law_selection`, `estimates` (the best
//! form's, with the estimate task's `iterates` and `residuals`), `windows` (measured against
//! predicted stick-slip metrics with the goals), `hysteresis` (torque against bit speed,
//! measured and predicted, in the fit window and the first predicted one).

use super::estimate::write_report;
use crate::drillstring::stick_slip::StickSlipMetrics;
use crate::error::Error;
use crate::forward::ModelParameter;
use crate::mat_record::read_mat_columns;
use crate::record::{ColumnData, Table};
use crate::rig::hygiene::{clean, noise_sigma};
use crate::rig::identify::{
    fit_law, predict_window, torque_diagnostics, FitPlan, LawFit, RigRecord, WindowPrediction,
};
use crate::study::output::{RecordItem, StudyOutput};
use crate::study::spec::RigIdentifySpec;
use crate::study::Study;

/// The goals on windows not used by the fit: period within 5 %, bit-speed maximum within
/// 10 %, stick fraction within ±0.05.
const GOALS: (f64, f64, f64) = (0.05, 0.10, 0.05);

/// Runs the study.
pub fn run(study: &Study, spec: &RigIdentifySpec) -> Result<StudyOutput, Error> {
    let mut out = StudyOutput::default();
    let record = read_record(spec)?;
    glitch_output(&record, &mut out);
    let sigma = match spec.identify.sigma {
        Some(s) => s,
        None => [
            noise_sigma(&record.bit_speed_rad_s),
            noise_sigma(&record.bit_torque_n_m),
        ],
    };
    out.tables.push(
        Table::new("noise")
            .with(
                "channel",
                ColumnData::Str(vec!["bit_speed_rad_s".into(), "bit_torque_n_m".into()]),
            )
            .with("sigma", ColumnData::F64(sigma.to_vec()))
            .with(
                "source",
                ColumnData::Str(vec![
                    if spec.identify.sigma.is_some() {
                        "study file"
                    } else {
                        "record: third differences, MAD"
                    }
                    .into();
                    2
                ]),
            ),
    );
    out.notes.push(format!(
        "noise {}: sigma(bit speed) = {:.3e} rad/s, sigma(torque) = {:.3e} N m",
        if spec.identify.sigma.is_some() {
            "stated"
        } else {
            "read off the record (third differences, MAD)"
        },
        sigma[0],
        sigma[1]
    ));
    let fit_window = record
        .window(spec.windows.fit)
        .map_err(|e| Error::Run(format!("windows.fit: {e}")))?;
    let plan = FitPlan {
        sigma,
        settings: spec.estimation,
        bounds_factor: spec.identify.bounds_factor,
        first_window_s: spec.identify.first_window_s,
    };
    let spinner = crate::progress::spinner(&format!("{}: fitting the friction laws", study.name));
    let fits: Vec<LawFit> = {
        use rayon::prelude::*;
        let combos: Vec<_> = spec
            .identify
            .torque_sensors
            .iter()
            .flat_map(|&s| spec.identify.laws.iter().map(move |&f| (f, s)))
            .collect();
        combos
            .par_iter()
            .map(|&(form, sensor)| {
                fit_law(&record, &fit_window, form, sensor, &spec.rig.model, &plan)
            })
            .collect()
    };
    spinner.finish_and_clear();
    let best = selection_output(&fits, &mut out);
    let chosen = &fits[best];
    let data = record.data(&fit_window, sigma);
    write_report(&chosen.report, &data, None, &mut out);
    let mut windows = vec![(spec.windows.fit, true)];
    windows.extend(spec.windows.predict.iter().map(|w| (*w, false)));
    let predictions: Vec<(WindowPrediction, bool)> = windows
        .iter()
        .map(|(w, fitted)| {
            predict_window(
                &record,
                *w,
                &chosen.model,
                chosen.sensor,
                spec.windows.stick_speed_rad_s,
            )
            .map(|p| (p, *fitted))
            .map_err(|e| Error::Run(format!("windows: {e}")))
        })
        .collect::<Result<_, _>>()?;
    windows_output(&predictions, chosen, &mut out);
    diagnostics_output(&record, &windows, spec.windows.stick_speed_rad_s, &mut out)?;
    hysteresis_output(&record, &predictions, &mut out);
    window_series(&record, &predictions, &mut out);
    Ok(out)
}

/// Reads the record named by `[rig]` and cleans its top speed.
fn read_record(spec: &RigIdentifySpec) -> Result<RigRecord, Error> {
    let v = &spec.rig.variables;
    let vars = [
        &v.time,
        &v.top_speed,
        &v.bit_speed,
        &v.bit_torque,
        &v.weight_on_bit,
    ]
    .map(|r| (r.variable.clone(), r.unit));
    let path = std::path::PathBuf::from(&spec.rig.file);
    let mut cols = read_mat_columns(&path, &vars).map_err(|e| Error::Run(e.to_string()))?;
    let t = &cols[0];
    if t.len() < 100 {
        return Err(Error::Run(format!(
            "{}: {} samples, too short",
            path.display(),
            t.len()
        )));
    }
    let dt = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
    if let Some(k) = (1..t.len()).find(|&k| ((t[k] - t[k - 1]) - dt).abs() > 0.01 * dt) {
        return Err(Error::Run(format!(
            "{}: variable `{}` row {}: the sampling is not uniform (step {} s where the mean is {dt} s)",
            path.display(),
            v.time.variable,
            k + 1,
            t[k] - t[k - 1]
        )));
    }
    let weight = cols.pop().expect("five columns");
    let torque = cols.pop().expect("five columns");
    let bit = cols.pop().expect("five columns");
    let top = cols.pop().expect("five columns");
    let time = cols.pop().expect("five columns");
    Ok(RigRecord {
        file: path,
        time_s: time,
        top_speed: clean(&top, &spec.glitches),
        top_speed_raw_rad_s: top,
        bit_speed_rad_s: bit,
        bit_torque_n_m: torque,
        weight_on_bit_n: weight,
    })
}

/// The `glitches` table and note, and the raw and cleaned top speed in the recording.
fn glitch_output(record: &RigRecord, out: &mut StudyOutput) {
    let c = &record.top_speed;
    let n = record.time_s.len();
    out.tables.push(
        Table::new("glitches")
            .with("samples", ColumnData::I64(vec![n as i64]))
            .with("spikes", ColumnData::I64(vec![c.spikes as i64]))
            .with(
                "toggling_stretches",
                ColumnData::I64(vec![c.toggling.len() as i64]),
            )
            .with(
                "toggling_samples",
                ColumnData::I64(vec![c.toggling_samples() as i64]),
            )
            .with(
                "masked_samples",
                ColumnData::I64(vec![c.masked_count() as i64]),
            )
            .with(
                "masked_fraction",
                ColumnData::F64(vec![c.masked_count() as f64 / n as f64]),
            ),
    );
    out.notes.push(format!(
        "top speed: {} of {n} samples masked ({:.2} %): {} isolated spikes (interpolated), {} toggling stretches of {} samples (running mean)",
        c.masked_count(),
        100.0 * c.masked_count() as f64 / n as f64,
        c.spikes,
        c.toggling.len(),
        c.toggling_samples()
    ));
    out.counters
        .insert("top_speed_masked_samples".into(), c.masked_count() as u64);
    for (name, values) in [("raw", &record.top_speed_raw_rad_s), ("cleaned", &c.values)] {
        out.record.push(RecordItem::SeriesByTime {
            entity: format!("record/top_speed_rad_s/{name}"),
            timeline: "time".into(),
            times_s: record.time_s.clone(),
            values: values.clone(),
        });
    }
}

/// The `law_selection` table; returns the index of the best form (least BIC among the fits
/// that did not fail, else least BIC).
fn selection_output(fits: &[LawFit], out: &mut StudyOutput) -> usize {
    let ok: Vec<bool> = fits.iter().map(|f| !f.report.failed()).collect();
    let best = (0..fits.len())
        .filter(|&i| ok[i])
        .min_by(|&a, &b| fits[a].bic().total_cmp(&fits[b].bic()))
        .or_else(|| (0..fits.len()).min_by(|&a, &b| fits[a].bic().total_cmp(&fits[b].bic())))
        .unwrap_or(0);
    let col = |f: &dyn Fn(&LawFit) -> f64| ColumnData::F64(fits.iter().map(f).collect());
    out.tables.push(
        Table::new("law_selection")
            .with(
                "law",
                ColumnData::Str(fits.iter().map(|f| f.form.name().into()).collect()),
            )
            .with(
                "unknowns",
                ColumnData::I64(fits.iter().map(|f| f.unknowns() as i64).collect()),
            )
            .with("cost", col(&|f| f.report.fit.cost))
            .with("chi2_per_residual", col(&|f| f.chi2_per_residual()))
            .with("aic", col(&|f| f.aic()))
            .with("bic", col(&|f| f.bic()))
            .with(
                "fit_status",
                ColumnData::Str(
                    fits.iter()
                        .map(|f| f.report.fit.status.to_string())
                        .collect(),
                ),
            )
            .with("failed", ColumnData::Bool(ok.iter().map(|o| !o).collect()))
            .with(
                "selected",
                ColumnData::Bool((0..fits.len()).map(|i| i == best).collect()),
            ),
    );
    for f in fits {
        out.notes.push(format!(
            "law {} (torque read as {}; chi2/n on the way {}): chi2/n {:.2}, BIC {:.1}, {} ({}): {}",
            f.form.name(),
            f.sensor.name(),
            f.stages
                .iter()
                .map(|(end, c)| format!("to {end:.2} s {c:.3e}"))
                .collect::<Vec<_>>()
                .join(", "),
            f.chi2_per_residual(),
            f.bic(),
            f.report.fit.status,
            if f.report.failed() {
                "failed"
            } else {
                "no failure"
            },
            f.report
                .estimates
                .iter()
                .map(|e| format!("{} = {:.5}", e.parameter.name(), e.estimate))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    out.notes
        .push(format!("selected by BIC: {}", fits[best].form.name()));
    best
}

/// The `windows` table: measured against predicted metrics with the goals.
fn windows_output(preds: &[(WindowPrediction, bool)], chosen: &LawFit, out: &mut StudyOutput) {
    let m = |p: &WindowPrediction, f: fn(&StickSlipMetrics) -> f64, measured: bool| {
        let s = if measured { &p.measured } else { &p.predicted };
        s.as_ref().map_or(f64::NAN, f)
    };
    let period = |x: &StickSlipMetrics| x.period_s;
    let bit_max = |x: &StickSlipMetrics| x.bit_speed_max_rad_s;
    let stick = |x: &StickSlipMetrics| x.stick_fraction;
    let tob_mean = |x: &StickSlipMetrics| x.surface_torque_mean_n_m;
    let tob_range = |x: &StickSlipMetrics| x.surface_torque_peak_to_peak_n_m;
    let mut t = Table::new("windows")
        .with(
            "start_s",
            ColumnData::F64(preds.iter().map(|p| p.0.range[0]).collect()),
        )
        .with(
            "end_s",
            ColumnData::F64(preds.iter().map(|p| p.0.range[1]).collect()),
        )
        .with(
            "role",
            ColumnData::Str(
                preds
                    .iter()
                    .map(|p| if p.1 { "fit" } else { "predict" }.into())
                    .collect(),
            ),
        )
        .with(
            "law",
            ColumnData::Str(vec![chosen.form.name().into(); preds.len()]),
        )
        .with(
            "masked_top_samples",
            ColumnData::I64(preds.iter().map(|p| p.0.masked as i64).collect()),
        );
    for (name, f) in [
        ("period_s", period as fn(&StickSlipMetrics) -> f64),
        ("bit_speed_max_rad_s", bit_max),
        ("stick_fraction", stick),
        ("bit_torque_mean_n_m", tob_mean),
        ("bit_torque_range_n_m", tob_range),
    ] {
        t = t
            .with(
                format!("measured_{name}"),
                ColumnData::F64(preds.iter().map(|p| m(&p.0, f, true)).collect()),
            )
            .with(
                format!("predicted_{name}"),
                ColumnData::F64(preds.iter().map(|p| m(&p.0, f, false)).collect()),
            );
    }
    let rel = |p: &WindowPrediction, f: fn(&StickSlipMetrics) -> f64| {
        (m(p, f, false) / m(p, f, true) - 1.0).abs()
    };
    let ok: Vec<[bool; 3]> = preds
        .iter()
        .map(|(p, _)| {
            [
                rel(p, period) <= GOALS.0,
                rel(p, bit_max) <= GOALS.1,
                (m(p, stick, false) - m(p, stick, true)).abs() <= GOALS.2,
            ]
        })
        .collect();
    t = t
        .with(
            "period_within_5_percent",
            ColumnData::Bool(ok.iter().map(|o| o[0]).collect()),
        )
        .with(
            "bit_speed_max_within_10_percent",
            ColumnData::Bool(ok.iter().map(|o| o[1]).collect()),
        )
        .with(
            "stick_fraction_within_0_05",
            ColumnData::Bool(ok.iter().map(|o| o[2]).collect()),
        )
        .with(
            "failure",
            ColumnData::Str(
                preds
                    .iter()
                    .map(|p| p.0.failure.clone().unwrap_or_default())
                    .collect(),
            ),
        );
    out.tables.push(t);
    let held: Vec<usize> = (0..preds.len()).filter(|&i| !preds[i].1).collect();
    let met = |k: usize| held.iter().filter(|&&i| ok[i][k]).count();
    out.notes.push(format!(
        "prediction goals on {} windows not fitted: period within 5 % in {}, bit-speed maximum within 10 % in {}, stick fraction within ±0.05 in {}",
        held.len(),
        met(0),
        met(1),
        met(2)
    ));
}

/// The `hysteresis` table: torque against bit speed, measured and predicted, in the fit window
/// and the first predicted window.
fn hysteresis_output(
    record: &RigRecord,
    preds: &[(WindowPrediction, bool)],
    out: &mut StudyOutput,
) {
    let mut window = Vec::new();
    let mut role = Vec::new();
    let (mut t, mut wm, mut qm, mut wp, mut qp) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (p, fitted) in preds.iter().take(2) {
        let Ok(w) = record.window(p.range) else {
            continue;
        };
        if p.signals[0].is_empty() {
            continue;
        }
        for (k, i) in w.enumerate() {
            window.push(format!("{:.1}-{:.1} s", p.range[0], p.range[1]));
            role.push(if *fitted { "fit" } else { "predict" }.to_string());
            t.push(record.time_s[i]);
            wm.push(record.bit_speed_rad_s[i]);
            qm.push(record.bit_torque_n_m[i]);
            wp.push(p.signals[0][k]);
            qp.push(p.signals[1][k]);
        }
    }
    out.tables.push(
        Table::new("hysteresis")
            .with("window", ColumnData::Str(window))
            .with("role", ColumnData::Str(role))
            .with("time_s", ColumnData::F64(t))
            .with("measured_bit_speed_rad_s", ColumnData::F64(wm))
            .with("measured_bit_torque_n_m", ColumnData::F64(qm))
            .with("predicted_bit_speed_rad_s", ColumnData::F64(wp))
            .with("predicted_bit_torque_n_m", ColumnData::F64(qp)),
    );
}

/// The `torque_diagnostics` table: what the torque channel follows in each window, from the
/// record alone.
fn diagnostics_output(
    record: &RigRecord,
    windows: &[([f64; 2], bool)],
    stick_speed_rad_s: f64,
    out: &mut StudyOutput,
) -> Result<(), Error> {
    let mut rows = Vec::new();
    for (range, _) in windows {
        let w = record
            .window(*range)
            .map_err(|e| Error::Run(format!("windows: {e}")))?;
        rows.push((*range, torque_diagnostics(record, &w, stick_speed_rad_s)));
    }
    let col = |f: &dyn Fn(&crate::rig::identify::TorqueDiagnostics) -> f64| {
        ColumnData::F64(rows.iter().map(|(_, d)| f(d)).collect())
    };
    out.tables.push(
        Table::new("torque_diagnostics")
            .with(
                "start_s",
                ColumnData::F64(rows.iter().map(|r| r.0[0]).collect()),
            )
            .with(
                "end_s",
                ColumnData::F64(rows.iter().map(|r| r.0[1]).collect()),
            )
            .with(
                "stick_samples",
                ColumnData::I64(rows.iter().map(|r| r.1.stick_samples as i64).collect()),
            )
            .with(
                "stick_torque_twist_correlation",
                col(&|d| d.stick_torque_twist_correlation),
            )
            .with(
                "slip_samples",
                ColumnData::I64(rows.iter().map(|r| r.1.slip_samples as i64).collect()),
            )
            .with(
                "slip_torque_weight_correlation",
                col(&|d| d.slip_torque_weight_correlation),
            )
            .with(
                "slip_torque_speed_slope_n_m_s_per_rad",
                col(&|d| d.slip_torque_speed_slope),
            ),
    );
    if let Some((r, d)) = rows.first() {
        out.notes.push(format!(
            "torque channel, {}-{} s, from the record alone: while the bit sticks ({} samples) corr(torque, twist from the speeds) = {:+.2} (a sensor of the shaft's torque gives ≈ +1); while it slides ({} samples) corr(torque, WOB) = {:+.2} and the torque falls with speed at {:.3} N m s/rad",
            r[0], r[1], d.stick_samples, d.stick_torque_twist_correlation, d.slip_samples, d.slip_torque_weight_correlation, d.slip_torque_speed_slope
        ));
    }
    Ok(())
}

/// Each window's bit speed and torque, measured and predicted, in one view per channel.
fn window_series(record: &RigRecord, preds: &[(WindowPrediction, bool)], out: &mut StudyOutput) {
    for (p, _) in preds {
        let Ok(w) = record.window(p.range) else {
            continue;
        };
        let times = record.time_s[w.clone()].to_vec();
        let measured = [
            &record.bit_speed_rad_s[w.clone()],
            &record.bit_torque_n_m[w.clone()],
        ];
        for (k, channel) in ["bit_speed_rad_s", "bit_torque_n_m"].iter().enumerate() {
            let base = format!("windows/{:.0}_{:.0}_s/{channel}", p.range[0], p.range[1]);
            let mut series = vec![("measured", measured[k].to_vec())];
            if !p.signals[k].is_empty() {
                series.push(("predicted", p.signals[k].clone()));
            }
            for (which, values) in series {
                out.record.push(RecordItem::SeriesByTime {
                    entity: format!("{base}/{which}"),
                    timeline: "time".into(),
                    times_s: times.clone(),
                    values,
                });
            }
        }
    }
}
