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
use crate::forward::rig::RigOperator;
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
    /// The estimation.
    pub report: EstimationReport<RigParameter>,
    /// The model at the estimate.
    pub model: RigModel,
    /// Residuals n.
    pub residuals: usize,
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

/// Fits `form` on window `w` from `start`.
pub fn fit_law(
    record: &RigRecord,
    w: &Range<usize>,
    form: BitLawForm,
    start: &RigModel,
    sigma: [f64; 2],
    settings: &EstimationSettings,
    factor: f64,
) -> LawFit {
    let op = record.operator(w, form_model(form, start), rig_integrator());
    let unknowns = unknowns(form, &op, factor);
    let data = record.data(w, sigma);
    let residuals = data.residual_count();
    let report = estimate(&op, None, data, unknowns, settings);
    let mut fitted = op.clone();
    for e in &report.estimates {
        fitted.set_value(e.parameter, e.estimate);
    }
    LawFit {
        form,
        report,
        model: fitted.model,
        residuals,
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

/// Predicts window `range` with `model` from its own measured inputs and initial state.
pub fn predict_window(
    record: &RigRecord,
    range: [f64; 2],
    model: &RigModel,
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
    let op = record.operator(&w, *model, rig_integrator());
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
