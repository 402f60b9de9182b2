//! A rig record cut into windows, the model fitted on one window per friction-law form
//! ([`crate::inverse::estimate`]: Levenberg–Marquardt with forward sensitivities, HAC intervals,
//! identifiability and adequacy), and any window predicted from its own measured inputs and
//! initial state. No files: the study kind writes the tables.

use std::ops::Range;
use std::path::PathBuf;
use std::sync::Arc;

use super::hygiene::Cleaned;
use super::{BitLawForm, RigInput, RigModel, RigParameter};
use crate::drillstring::stick_slip::{signal_metrics, StickSlipMetrics};
use crate::forward::rig::{RigOperator, TorqueSensor};
use crate::forward::{Channel, ForwardOperator, Unknown};
use crate::inverse::estimation::{estimate, EstimationReport, EstimationSettings};
use crate::measurement::{MeasuredChannel, MeasuredData};
use crate::numerics::ode::IntegratorSettings;

/// A rig record in SI, its top speed cleaned of glitches.
#[derive(Debug, Clone)]
pub struct RigRecord {
    /// Where it came from.
    pub file: PathBuf,
    /// t [s], uniform.
    pub time_s: Vec<f64>,
    /// The top speed as recorded [rad/s].
    pub top_speed_raw_rad_s: Vec<f64>,
    /// The top speed cleaned, with what was masked.
    pub top_speed: Cleaned,
    /// ω_b [rad/s].
    pub bit_speed_rad_s: Vec<f64>,
    /// Torque on bit [N·m].
    pub bit_torque_n_m: Vec<f64>,
    /// W [N].
    pub weight_on_bit_n: Vec<f64>,
}

impl RigRecord {
    /// The sample indices of [start, end) (an error if the record does not cover it).
    pub fn window(&self, range: [f64; 2]) -> Result<Range<usize>, String> {
        let t = &self.time_s;
        let (first, last) = (t[0], t[t.len() - 1]);
        if range[0] < first || range[1] > last {
            return Err(format!(
                "window [{}, {}] s lies outside the record's [{first}, {last}] s",
                range[0], range[1]
            ));
        }
        let a = t.partition_point(|v| *v < range[0]);
        let b = t.partition_point(|v| *v < range[1]);
        Ok(a..b)
    }

    /// The measured inputs of a window.
    pub fn input(&self, w: &Range<usize>) -> RigInput {
        RigInput {
            time_s: Arc::new(self.time_s[w.clone()].to_vec()),
            top_speed_rad_s: Arc::new(self.top_speed.values[w.clone()].to_vec()),
            weight_on_bit_n: Arc::new(self.weight_on_bit_n[w.clone()].to_vec()),
        }
    }

    /// The outputs of a window as data, weighted by `sigma` (bit speed, torque).
    pub fn data(&self, w: &Range<usize>, sigma: [f64; 2]) -> MeasuredData {
        MeasuredData {
            file: self.file.clone(),
            time_s: self.time_s[w.clone()].to_vec(),
            voltage_v: vec![0.0; w.len()],
            channels: vec![
                MeasuredChannel {
                    channel: Channel::BitSpeed,
                    values: self.bit_speed_rad_s[w.clone()].to_vec(),
                    sigma: sigma[0],
                },
                MeasuredChannel {
                    channel: Channel::BitTorque,
                    values: self.bit_torque_n_m[w.clone()].to_vec(),
                    sigma: sigma[1],
                },
            ],
        }
    }

    /// The operator of a window with `model`, started at the window's measured bit speed and
    /// the twist that gives its measured torque.
    pub fn operator(
        &self,
        w: &Range<usize>,
        model: RigModel,
        settings: IntegratorSettings,
    ) -> RigOperator {
        RigOperator::new(
            model,
            self.input(w),
            self.bit_speed_rad_s[w.start],
            self.bit_torque_n_m[w.start],
            settings,
        )
    }

    /// Masked top-speed samples in a window.
    pub fn masked_in(&self, w: &Range<usize>) -> usize {
        self.top_speed.masked[w.clone()]
            .iter()
            .filter(|m| **m)
            .count()
    }
}

/// The rig's integrator: BDF at rtol 1e-6 (the record's own resolution is far coarser).
pub fn rig_integrator() -> IntegratorSettings {
    IntegratorSettings {
        rtol: 1e-8,
        atol: 1e-10,
        max_steps: 500_000,
        ..IntegratorSettings::default()
    }
}

/// `start` under `form`: the Coulomb form has r = 1, neither it nor Stribeck a viscous term.
pub fn form_model(form: BitLawForm, start: &RigModel) -> RigModel {
    let mut m = *start;
    if form == BitLawForm::Coulomb {
        m.dynamic_ratio = 1.0;
    }
    if form != BitLawForm::StribeckViscous {
        m.bit_viscous_damping_n_m_s_per_rad = 0.0;
    } else if m.bit_viscous_damping_n_m_s_per_rad <= 0.0 {
        m.bit_viscous_damping_n_m_s_per_rad = 1e-3;
    }
    m
}

/// The unknowns of a form: k, J, c, φ0 and the law's own, each within start ÷× `factor`
/// (r within (0.05, 1.5)).
pub fn unknowns(form: BitLawForm, op: &RigOperator, factor: f64) -> Vec<Unknown<RigParameter>> {
    use RigParameter::*;
    [ShaftStiffness, BitInertia, ShaftDamping, InitialTwist]
        .iter()
        .chain(form.parameters())
        .map(|&p| {
            let v = op.value(p).abs().max(1e-6);
            let (lower, upper) = match p {
                DynamicRatio => (0.05, 1.5),
                _ => (v / factor, v * factor),
            };
            Unknown {
                parameter: p,
                initial: v.clamp(lower, upper),
                lower,
                upper,
            }
        })
        .collect()
}

/// One form fitted.
#[derive(Debug, Clone)]
pub struct LawFit {
    /// The form.
    pub form: BitLawForm,
    /// What the torque channel was taken to read.
    pub sensor: TorqueSensor,
    /// The estimation.
    pub report: EstimationReport<RigParameter>,
    /// The model at the estimate.
    pub model: RigModel,
    /// Residuals n.
    pub residuals: usize,
    /// Each window fitted on the way: (its end [s], χ²/n).
    pub stages: Vec<(f64, f64)>,
}

impl LawFit {
    /// Unknowns.
    pub fn unknowns(&self) -> usize {
        self.report.estimates.len()
    }
    /// AIC = 2 cost + 2 p (cost = ½χ²).
    pub fn aic(&self) -> f64 {
        2.0 * self.report.fit.cost + 2.0 * self.unknowns() as f64
    }
    /// BIC = 2 cost + p ln n.
    pub fn bic(&self) -> f64 {
        2.0 * self.report.fit.cost + self.unknowns() as f64 * (self.residuals as f64).ln()
    }
    /// χ²/n.
    pub fn chi2_per_residual(&self) -> f64 {
        2.0 * self.report.fit.cost / self.residuals as f64
    }
}

/// How a form is fitted: the sensors' σ, the estimator's settings, the bounds, and the
/// growing windows.
#[derive(Debug, Clone)]
pub struct FitPlan {
    /// σ of the bit speed and the torque.
    pub sigma: [f64; 2],
    /// The estimator (its equation-error rounds run on the first window only).
    pub settings: EstimationSettings,
    /// Each unknown within start ÷× this.
    pub bounds_factor: f64,
    /// The first window's length [s]; the window then doubles, each fit starting from the
    /// last, up to the whole fit window (None: the whole window at once). A stick-slip
    /// output-error misfit is rough: a short window's fit has a wide basin, and each longer
    /// one starts inside its own.
    pub first_window_s: Option<f64>,
}

/// Fits `form` on window `w` from `start`, the torque channel read as `sensor`.
pub fn fit_law(
    record: &RigRecord,
    w: &Range<usize>,
    form: BitLawForm,
    sensor: TorqueSensor,
    start: &RigModel,
    plan: &FitPlan,
) -> LawFit {
    let op = record
        .operator(w, form_model(form, start), rig_integrator())
        .with_sensor(sensor);
    let bounds = unknowns(form, &op, plan.bounds_factor);
    let dt = (record.time_s[w.end - 1] - record.time_s[w.start]) / (w.len() - 1).max(1) as f64;
    let mut ends: Vec<usize> = Vec::new();
    if let Some(first) = plan.first_window_s {
        let mut len = ((first / dt).round() as usize).max(10);
        while len < w.len() {
            ends.push(w.start + len);
            len *= 2;
        }
    }
    ends.push(w.end);
    let mut current: Vec<f64> = bounds.iter().map(|u| u.initial).collect();
    let mut stages = Vec::new();
    let mut last = None;
    // the equation-error rounds run on the first window: the answer reports them
    let mut convex_rounds = Vec::new();
    for (k, &end) in ends.iter().enumerate() {
        let part = w.start..end;
        let mut op_k = record
            .operator(&part, op.model, rig_integrator())
            .with_sensor(sensor);
        let unknowns: Vec<_> = bounds
            .iter()
            .zip(&current)
            .map(|(u, v)| Unknown {
                initial: v.clamp(u.lower, u.upper),
                ..*u
            })
            .collect();
        for u in &unknowns {
            op_k.set_value(u.parameter, u.initial);
        }
        let settings = EstimationSettings {
            equation_error_rounds: if k == 0 {
                plan.settings.equation_error_rounds
            } else {
                0
            },
            ..plan.settings
        };
        let data = record.data(&part, plan.sigma);
        let n = data.residual_count();
        let report = estimate(&op_k, None, data, unknowns, &settings);
        current = report.estimates.iter().map(|e| e.estimate).collect();
        if k == 0 {
            convex_rounds = report.convex_rounds.clone();
        }
        stages.push((record.time_s[end - 1], 2.0 * report.fit.cost / n as f64));
        last = Some((report, n));
    }
    let (mut report, residuals) = last.expect("at least the whole window");
    if report.convex_rounds.is_empty() {
        report.convex_rounds = convex_rounds;
    }
    let mut fitted = op.clone();
    for e in &report.estimates {
        fitted.set_value(e.parameter, e.estimate);
    }
    LawFit {
        form,
        sensor,
        report,
        model: fitted.model,
        residuals,
        stages,
    }
}

/// A window predicted.
#[derive(Debug, Clone)]
pub struct WindowPrediction {
    /// [start, end] [s].
    pub range: [f64; 2],
    /// The measured metrics.
    pub measured: Option<StickSlipMetrics>,
    /// The predicted ones (None: the solve failed, `failure` says why).
    pub predicted: Option<StickSlipMetrics>,
    /// Why the prediction failed.
    pub failure: Option<String>,
    /// Predicted bit speed and torque at the window's samples (empty on failure).
    pub signals: [Vec<f64>; 2],
    /// Masked top-speed samples in the window.
    pub masked: usize,
}

/// Predicts window `range` with `model` (its torque channel read as `sensor`) from its own
/// measured inputs and initial state.
pub fn predict_window(
    record: &RigRecord,
    range: [f64; 2],
    model: &RigModel,
    sensor: TorqueSensor,
    stick_speed_rad_s: f64,
) -> Result<WindowPrediction, String> {
    let w = record.window(range)?;
    let t = &record.time_s[w.clone()];
    let measured = signal_metrics(
        t,
        &record.bit_speed_rad_s[w.clone()],
        &record.bit_torque_n_m[w.clone()],
        stick_speed_rad_s,
    );
    let op = record
        .operator(&w, *model, rig_integrator())
        .with_sensor(sensor);
    let (predicted, failure, signals) = match op.predict(&Channel::RIG) {
        Ok(p) => {
            let [b, q]: [Vec<f64>; 2] = p.signals.try_into().expect("two channels");
            (signal_metrics(t, &b, &q, stick_speed_rad_s), None, [b, q])
        }
        Err(e) => (None, Some(e.to_string()), [Vec::new(), Vec::new()]),
    };
    Ok(WindowPrediction {
        range,
        measured,
        predicted,
        failure,
        signals,
        masked: record.masked_in(&w),
    })
}

/// What the torque channel follows in a window, read off the record alone (no model): its
/// correlation with the twist integrated from the two speed channels while the bit sticks
/// (a sensor that reads the shaft's torque follows the twist there) and with the weight on
/// bit while it slides, and the slope of the torque against the bit speed while it slides
/// (a least-squares fit T = a W + b + s ω_b).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueDiagnostics {
    /// Samples with |ω_b| below the stick speed.
    pub stick_samples: usize,
    /// corr(T, ∫(ω_top − ω_b) dt) over them.
    pub stick_torque_twist_correlation: f64,
    /// Samples with |ω_b| above the stick speed.
    pub slip_samples: usize,
    /// corr(T, W) over them.
    pub slip_torque_weight_correlation: f64,
    /// s [N·m·s/rad]: < 0 is a torque that falls with speed.
    pub slip_torque_speed_slope: f64,
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

/// [`TorqueDiagnostics`] of window `w`.
pub fn torque_diagnostics(
    record: &RigRecord,
    w: &Range<usize>,
    stick_speed_rad_s: f64,
) -> TorqueDiagnostics {
    let (t, q) = (&record.time_s, &record.bit_torque_n_m);
    let (wb, weight) = (&record.bit_speed_rad_s, &record.weight_on_bit_n);
    let mut twist = vec![0.0; w.len()];
    for (j, i) in w.clone().enumerate().skip(1) {
        let u = |k: usize| record.top_speed.values[k] - wb[k];
        twist[j] = twist[j - 1] + 0.5 * (u(i) + u(i - 1)) * (t[i] - t[i - 1]);
    }
    let stuck: Vec<usize> = (0..w.len())
        .filter(|&j| wb[w.start + j].abs() < stick_speed_rad_s)
        .collect();
    let sliding: Vec<usize> = (0..w.len())
        .filter(|&j| wb[w.start + j].abs() >= stick_speed_rad_s)
        .collect();
    let pick =
        |idx: &[usize], v: &dyn Fn(usize) -> f64| idx.iter().map(|&j| v(j)).collect::<Vec<f64>>();
    let qa = |j: usize| q[w.start + j];
    let stick_corr = correlation(&pick(&stuck, &qa), &pick(&stuck, &|j| twist[j]));
    let slip_corr = correlation(
        &pick(&sliding, &qa),
        &pick(&sliding, &|j| weight[w.start + j]),
    );
    // T = a W + b + s ω over the sliding samples: normal equations of three columns
    let cols = [
        pick(&sliding, &|j| weight[w.start + j]),
        vec![1.0; sliding.len()],
        pick(&sliding, &|j| wb[w.start + j]),
    ];
    let rhs = pick(&sliding, &qa);
    let slope = crate::forward::rig::least_squares(&cols, &rhs).map_or(f64::NAN, |x| x[2]);
    TorqueDiagnostics {
        stick_samples: stuck.len(),
        stick_torque_twist_correlation: stick_corr,
        slip_samples: sliding.len(),
        slip_torque_weight_correlation: slip_corr,
        slip_torque_speed_slope: slope,
    }
}
