//! `rig_identify`: a real test-rig record (MAT v5) → glitch masking → the rig model fitted on
//! one window for each friction-law form → the forms compared → every window predicted.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::common::{KeyError, StudyHeader};
use crate::forward::rig::TorqueSensor;
use crate::inverse::estimation::EstimationSettings;
use crate::mat_record::RecordUnit;
use crate::rig::hygiene::GlitchSettings;
use crate::rig::{BitLawForm, RigModel};
use crate::study::sweep::SweepSection;

/// A variable of the record and its unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordVariable {
    /// Its name in the file.
    pub variable: String,
    /// Its unit (`s`, `rpm`, `rad/s`, `N m`, `N`, `kN`).
    pub unit: RecordUnit,
}

/// `[rig.variables]`: which variable is which channel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigVariables {
    /// Time.
    pub time: RecordVariable,
    /// Top (motor-side) speed: the input.
    pub top_speed: RecordVariable,
    /// Bit speed: an output.
    pub bit_speed: RecordVariable,
    /// Torque on bit: an output.
    pub bit_torque: RecordVariable,
    /// Weight on bit: an input.
    pub weight_on_bit: RecordVariable,
}

/// `[rig]`: the record and the model's start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigSection {
    /// The MAT v5 record, relative to the study file.
    pub file: String,
    /// Where to get the record if it is missing (said in the error).
    #[serde(default)]
    pub source: String,
    /// The variables.
    pub variables: RigVariables,
    /// The model's start values (and the held regularization speed).
    pub model: RigModel,
}

/// `[windows]`: the fit window and the windows predicted, [start, end] in record time [s].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindowsSection {
    /// The window fitted.
    pub fit: [f64; 2],
    /// The windows predicted (not used by the fit).
    pub predict: Vec<[f64; 2]>,
    /// Below this |ω_b| the bit counts as stuck [rad/s].
    #[serde(default = "default_stick_speed")]
    pub stick_speed_rad_s: f64,
}

fn default_stick_speed() -> f64 {
    // 5 rpm: above the bit-speed sensor's scatter at rest (±4 rpm on the UFRJ record)
    5.0 * std::f64::consts::PI / 30.0
}

/// `[identify]`: the friction-law forms compared and the unknowns' bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IdentifySection {
    /// The forms fitted (the best by BIC predicts).
    #[serde(default = "default_laws")]
    pub laws: Vec<BitLawForm>,
    /// What the torque channel may read (each fitted with every form; the best by BIC
    /// predicts).
    #[serde(default = "default_sensors")]
    pub torque_sensors: Vec<TorqueSensor>,
    /// Each unknown's bounds: start ÷ and × this factor (r: (0.05, 1.5)).
    #[serde(default = "default_bounds_factor")]
    pub bounds_factor: f64,
    /// The first window's length [s]; the fit window then doubles up to the whole one, each
    /// fit from the last (absent: the whole window at once).
    #[serde(default)]
    pub first_window_s: Option<f64>,
    /// The sensors' σ [SI] (bit speed, torque); absent: estimated from the record.
    #[serde(default)]
    pub sigma: Option<[f64; 2]>,
}

fn default_laws() -> Vec<BitLawForm> {
    BitLawForm::ALL.to_vec()
}
fn default_sensors() -> Vec<TorqueSensor> {
    vec![TorqueSensor::Shaft]
}
fn default_bounds_factor() -> f64 {
    20.0
}

impl Default for IdentifySection {
    fn default() -> Self {
        Self {
            laws: default_laws(),
            torque_sensors: default_sensors(),
            bounds_factor: default_bounds_factor(),
            first_window_s: None,
            sigma: None,
        }
    }
}

/// `rig_identify`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigIdentifySpec {
    /// `[study]`.
    pub study: StudyHeader,
    /// `[rig]`.
    pub rig: RigSection,
    /// `[glitches]`.
    #[serde(default)]
    pub glitches: GlitchSettings,
    /// `[windows]`.
    pub windows: WindowsSection,
    /// `[identify]`.
    #[serde(default)]
    pub identify: IdentifySection,
    /// `[estimation]`.
    #[serde(default)]
    pub estimation: EstimationSettings,
    /// `[sweep]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSection>,
}

impl RigIdentifySpec {
    /// The sections besides `[study]`, `[rig]`, `[sweep]`.
    pub const SECTIONS: &'static [&'static str] =
        &["glitches", "windows", "identify", "estimation"];

    /// Checks the values; resolves the record's path against the study file.
    pub fn validate(&mut self, study_file: &Path) -> Result<(), KeyError> {
        self.rig.file = crate::input::resolve_relative(study_file, &self.rig.file)
            .display()
            .to_string();
        self.rig
            .model
            .validate()
            .map_err(|e| (format!("rig.model.{}", e.parameter), e.to_string()))?;
        self.glitches
            .validate()
            .map_err(|(k, r)| (format!("glitches.{k}"), r))?;
        let w = &self.windows;
        for (k, win) in std::iter::once(("windows.fit".to_string(), w.fit)).chain(
            w.predict
                .iter()
                .enumerate()
                .map(|(i, p)| (format!("windows.predict[{i}]"), *p)),
        ) {
            if !(win[0].is_finite() && win[1].is_finite() && win[0] >= 0.0 && win[1] > win[0] + 0.1)
            {
                return Err((
                    k,
                    format!("{win:?}: need 0 <= start and end > start + 0.1 s"),
                ));
            }
        }
        if !(w.stick_speed_rad_s.is_finite() && w.stick_speed_rad_s > 0.0) {
            return Err(("windows.stick_speed_rad_s".into(), "must be > 0".into()));
        }
        let id = &self.identify;
        if id.torque_sensors.is_empty() {
            return Err(("identify.torque_sensors".into(), "name at least one".into()));
        }
        if id.laws.is_empty() {
            return Err(("identify.laws".into(), "name at least one form".into()));
        }
        if !(id.bounds_factor.is_finite() && id.bounds_factor > 1.0) {
            return Err(("identify.bounds_factor".into(), "must be > 1".into()));
        }
        if let Some(f) = id.first_window_s {
            if !(f.is_finite() && f >= 0.05) {
                return Err(("identify.first_window_s".into(), "must be >= 0.05 s".into()));
            }
        }
        if let Some(s) = id.sigma {
            if !s.iter().all(|v| v.is_finite() && *v > 0.0) {
                return Err(("identify.sigma".into(), "both must be > 0".into()));
            }
        }
        Ok(())
    }
}
