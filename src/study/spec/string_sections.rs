//! A string's own sections of a study file: `[string]` (in [`super::field_kinds`]),
//! `[protocol]` (or `[[protocols]]`), `[estimator]` and `[truth]`, and how a string record is
//! read and checked (its window, its start state).

use std::path::Path;

use serde::de::{self, MapAccess};
use serde::ser::SerializeMap;
use serde::{Deserialize, Serialize};

use super::common::{in_section, KeyError};
use super::field_kinds::{check_elements, check_tolerance, default_method, StringRef};
use super::sections::{
    ContactSpec, InformationDefaults, InformationPlan, InformationSection, MeasurementSection,
    NoiseKey, NoiseModel, NoiseSection,
};
use super::tasks::{DataSource, PlantSections, Task};
use crate::drillstring::parameters::StringParameter;
use crate::drillstring::ModelForm;
use crate::forward::string::StartState;
use crate::forward::Channel;
use crate::measurement::{FieldMeasurement, MeasurementError};
use crate::numerics::ode::OdeMethod;

/// `[truth]` of a field inverse study: the finer model the synthetic data come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldTruthSection {
    /// Elements of the truth chain (finer than the estimator's: no inverse crime).
    pub elements: usize,
    /// μ_s of the truth (default: the string file's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_friction_coefficient: Option<f64>,
    /// μ_d/μ_s of the truth (default: the string file's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dynamic_ratio: Option<f64>,
    /// A tight spot of the truth (`{ depth_m, level_n_m }`; a level of 0: a negative control).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tight_spot: Option<ContactSpec>,
    /// More tight spots of the truth (`[[truth.tight_spots]]`, after `tight_spot`; at most four
    /// in all).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tight_spots: Vec<ContactSpec>,
    /// Relative tolerance of the truth run.
    #[serde(default = "default_truth_rtol")]
    pub rtol: f64,
    /// Integrator of the truth run: `tsit45` (the default) or `bdf` (stiff friction: a small
    /// regularization speed in `model_form`).
    #[serde(default = "default_method")]
    pub method: OdeMethod,
    /// The truth's damping forms and friction regularization over the estimator's (a record
    /// from another model form: the cross-model studies).
    #[serde(default, skip_serializing_if = "ModelForm::is_empty")]
    pub model_form: ModelForm,
}

fn default_truth_rtol() -> f64 {
    1e-9
}

/// `[protocol]`: the set-point program and the record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldProtocolSection {
    /// Set point `[[time_s, rpm], …]`, piecewise linear (a repeated time is a step).
    pub setpoint_rpm: Vec<[f64; 2]>,
    /// Record length [s].
    pub t_end_s: f64,
    /// Sample step [s].
    pub sample_s: f64,
    /// `rest` or `steady_rotation` (at the first set point).
    #[serde(default)]
    pub start: crate::forward::string::StartState,
}

impl FieldProtocolSection {
    /// The set point in rad/s.
    pub fn program(&self) -> crate::drillstring::setpoint::SetpointProgram {
        crate::drillstring::setpoint::SetpointProgram {
            points: self
                .setpoint_rpm
                .iter()
                .map(|p| (p[0], p[1] * std::f64::consts::PI / 30.0))
                .collect(),
        }
    }
    /// Sample times 0, Δ, …, t_end.
    pub fn times_s(&self) -> Vec<f64> {
        let n = (self.t_end_s / self.sample_s).round() as usize;
        (0..=n).map(|k| k as f64 * self.sample_s).collect()
    }
}

/// `[estimator]` of a field study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldEstimatorSection {
    /// Elements of the estimator's chain (with `modes`: of its friction quadrature chain).
    pub elements: usize,
    /// If set, the estimator is the modal operator on this many exact modes (rigid mode
    /// included; its finer reference has twice as many on the same quadrature); starts from
    /// rest only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub modes: Option<usize>,
    /// Integrator: `tsit45` (the default), `imex` (the tight spots implicit: FE chain only),
    /// `imex_wall` (all friction implicit: FE chain only) or `bdf` (stiff friction: a small
    /// regularization speed).
    #[serde(default = "default_method")]
    pub method: OdeMethod,
    /// Relative tolerance.
    #[serde(default = "default_estimator_rtol")]
    pub rtol: f64,
    /// Absolute tolerance.
    #[serde(default = "default_atol_field")]
    pub atol: f64,
}

fn default_estimator_rtol() -> f64 {
    1e-8
}
fn default_atol_field() -> f64 {
    1e-8
}

/// One named protocol of a field information study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NamedProtocol {
    /// Name in tables and figures.
    pub name: String,
    /// The protocol.
    #[serde(flatten)]
    pub protocol: FieldProtocolSection,
}

/// A string's sections of a study file.
#[derive(Debug, Clone, PartialEq)]
pub struct StringSections {
    /// `[string]`.
    pub string: StringRef,
    /// `[protocol]`: the set point and the record of synthetic data.
    pub protocol: Option<FieldProtocolSection>,
    /// `[[protocols]]`: named protocols (information).
    pub protocols: Vec<NamedProtocol>,
    /// `[estimator]`.
    pub estimator: Option<FieldEstimatorSection>,
    /// `[truth]`: the finer model of synthetic data.
    pub truth: Option<FieldTruthSection>,
    /// `[[model_forms]]`: the estimator's model-form variants to select among from the record.
    pub model_forms: Vec<NamedModelForm>,
}

/// One `[[model_forms]]` entry: a named set of model-form choices over `[string]`'s (the keys
/// of [`ModelForm`], listed here so that an unknown key is rejected with its line).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NamedModelForm {
    /// Name in tables.
    pub name: String,
    /// External viscous damping rate [1/s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub external_damping_rate_per_s: Option<f64>,
    /// Kelvin–Voigt time η [s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kelvin_voigt_s: Option<f64>,
    /// Friction regularization speed [rad/s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub regularization_speed_rad_s: Option<f64>,
    /// The estimator's integrator for this variant (default: `[estimator]`'s): a small
    /// regularization wants `imex_wall` or `bdf` where a smooth one runs faster explicitly.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<OdeMethod>,
}

impl NamedModelForm {
    /// The choices as a [`ModelForm`].
    pub fn form(&self) -> ModelForm {
        ModelForm {
            external_damping_rate_per_s: self.external_damping_rate_per_s,
            kelvin_voigt_s: self.kelvin_voigt_s,
            regularization_speed_rad_s: self.regularization_speed_rad_s,
        }
    }
}

/// [`StringSections`] while a file is read.
#[derive(Debug, Default)]
pub struct StringSectionsBuilder {
    string: Option<StringRef>,
    protocol: Option<FieldProtocolSection>,
    protocols: Option<Vec<NamedProtocol>>,
    estimator: Option<FieldEstimatorSection>,
    truth: Option<FieldTruthSection>,
    model_forms: Option<Vec<NamedModelForm>>,
}

/// The string's sensors: σ_τ = fraction × mean |τ| (default 1 %), σ_ω (default 0.05 rad/s).
const STRING_NOISE: [NoiseKey; 2] = [
    NoiseKey {
        key: "torque_sigma_fraction",
        channel: Channel::SurfaceTorque,
        fraction: true,
        default: Some(0.01),
    },
    NoiseKey {
        key: "speed_sigma_rad_s",
        channel: Channel::SurfaceSpeed,
        fraction: false,
        default: Some(0.05),
    },
];

impl PlantSections for StringSections {
    fn information_spec(spec: &crate::study::StudySpec) -> Option<&super::InformationSpec<Self>> {
        match spec {
            crate::study::StudySpec::FieldInformation(s) => Some(s),
            _ => None,
        }
    }

    type Parameter = StringParameter;
    type Builder = StringSectionsBuilder;
    const SECTIONS: &'static [&'static str] = &[
        "string",
        "protocol",
        "protocols",
        "estimator",
        "truth",
        "model_forms",
    ];
    const SUBJECT: &'static str = "string";

    fn accept<'de, A: MapAccess<'de>>(
        b: &mut Self::Builder,
        key: &str,
        map: &mut A,
    ) -> Result<(), A::Error> {
        match key {
            "string" => b.string = Some(map.next_value()?),
            "protocol" => b.protocol = Some(map.next_value()?),
            "protocols" => b.protocols = Some(map.next_value()?),
            "estimator" => b.estimator = Some(map.next_value()?),
            "truth" => b.truth = Some(map.next_value()?),
            "model_forms" => b.model_forms = Some(map.next_value()?),
            other => return Err(de::Error::unknown_field(other, Self::SECTIONS)),
        }
        Ok(())
    }

    fn finish<E: de::Error>(b: Self::Builder) -> Result<Self, E> {
        Ok(Self {
            string: b.string.ok_or_else(|| E::missing_field("string"))?,
            protocol: b.protocol,
            protocols: b.protocols.unwrap_or_default(),
            estimator: b.estimator,
            truth: b.truth,
            model_forms: b.model_forms.unwrap_or_default(),
        })
    }

    fn serialize_into<M: SerializeMap>(&self, map: &mut M) -> Result<(), M::Error> {
        map.serialize_entry("string", &self.string)?;
        if let Some(p) = &self.protocol {
            map.serialize_entry("protocol", p)?;
        }
        if !self.protocols.is_empty() {
            map.serialize_entry("protocols", &self.protocols)?;
        }
        if let Some(e) = &self.estimator {
            map.serialize_entry("estimator", e)?;
        }
        if let Some(t) = &self.truth {
            map.serialize_entry("truth", t)?;
        }
        if !self.model_forms.is_empty() {
            map.serialize_entry("model_forms", &self.model_forms)?;
        }
        Ok(())
    }

    fn has_truth(&self) -> bool {
        self.truth.is_some()
    }

    fn validate(
        &mut self,
        task: Task,
        source: DataSource,
        _study_file: &Path,
        length_m: f64,
    ) -> Result<(), KeyError> {
        let uses_estimator = matches!(task, Task::Estimate | Task::Localize);
        if !self.model_forms.is_empty() && !matches!(task, Task::Estimate | Task::Localize) {
            return Err((
                "model_forms".into(),
                "model-form selection is implemented for field_estimate and field_localize".into(),
            ));
        }
        let mut names = std::collections::BTreeSet::new();
        for (k, f) in self.model_forms.iter().enumerate() {
            if !names.insert(f.name.as_str()) {
                return Err((
                    format!("model_forms[{k}].name"),
                    format!("`{}` is listed twice", f.name),
                ));
            }
            f.form()
                .check()
                .map_err(|(key, reason)| (format!("model_forms[{k}].{key}"), reason))?;
            let modal = self.estimator.as_ref().is_some_and(|e| e.modes.is_some());
            if modal && f.method.is_some_and(OdeMethod::is_imex) {
                return Err((
                    format!("model_forms[{k}].method"),
                    "the IMEX methods are implemented for the FE chain, not the modal operator (estimator.modes)".into(),
                ));
            }
        }
        match (&self.estimator, uses_estimator) {
            (Some(e), true) => e.validate().map_err(in_section("estimator"))?,
            (None, true) => return Err(("estimator".into(), "missing section [estimator]".into())),
            (Some(_), false) => {
                return Err((
                    "estimator".into(),
                    "not used by this kind; remove it".into(),
                ))
            }
            (None, false) => {}
        }
        if task != Task::Information && !self.protocols.is_empty() {
            return Err((
                "protocols".into(),
                "[[protocols]] is for an information study; give one [protocol]".into(),
            ));
        }
        if task == Task::Information {
            if self.protocol.is_none() && self.protocols.is_empty() {
                return Err((
                    "protocols".into(),
                    "at least one protocol ([[protocols]] or [protocol])".into(),
                ));
            }
            if self.protocol.is_some() && !self.protocols.is_empty() {
                return Err(("protocol".into(), "give [protocol] or [[protocols]]".into()));
            }
            for p in &self.protocols {
                p.protocol
                    .validate()
                    .map_err(|(k, r)| ("protocols".to_string(), format!("{}: {k}: {r}", p.name)))?;
            }
        }
        match source {
            DataSource::Record => {
                if self.protocol.is_some() {
                    return Err((
                        "protocol".into(),
                        "with [measurement] the set point and the times come from the file; remove [protocol]".into(),
                    ));
                }
            }
            DataSource::Truth => {
                let Some(truth) = &self.truth else {
                    return Err(("truth".into(), "missing section [truth]".into()));
                };
                truth.validate(length_m).map_err(in_section("truth"))?;
                if let Some(e) = &self.estimator {
                    if truth.elements <= e.elements {
                        return Err((
                            "truth.elements".into(),
                            format!(
                                "{} must exceed estimator.elements = {}: the data must come from a finer model (no inverse crime)",
                                truth.elements, e.elements
                            ),
                        ));
                    }
                }
                if task != Task::Information {
                    let Some(p) = &self.protocol else {
                        return Err(("protocol".into(), "[truth] needs a [protocol]".into()));
                    };
                    p.validate().map_err(in_section("protocol"))?;
                }
            }
        }
        if let (Some(e), Some(p)) = (&self.estimator, &self.protocol) {
            if e.modes.is_some() && p.start != StartState::Rest {
                return Err((
                    "estimator.modes".into(),
                    "the modal operator starts from rest only (protocol.start = \"rest\")".into(),
                ));
            }
        }
        Ok(())
    }

    fn noise(&self, noise: &mut NoiseSection, weights: bool) -> Result<NoiseModel, KeyError> {
        noise.resolve(&STRING_NOISE, 1, false, weights)
    }

    fn check_record(&self, m: &MeasurementSection, noise: &NoiseModel) -> Result<(), KeyError> {
        let modal = self.estimator.as_ref().is_some_and(|e| e.modes.is_some());
        if modal && m.start.unwrap_or_default() != StartState::Rest {
            return Err((
                "start".into(),
                "the modal operator starts from rest only".into(),
            ));
        }
        read_string_record(m, noise).map(|_| ())
    }

    fn information_plan(
        info: &mut InformationSection,
        length_m: f64,
    ) -> Result<InformationPlan<StringParameter>, KeyError> {
        info.plan(
            length_m,
            InformationDefaults {
                nuisance: &[
                    StringParameter::WallFrictionCoefficient,
                    StringParameter::DynamicRatio,
                ],
                nuisance_sets: &[&[], &["wall_friction_coefficient"]],
                friction: Some(StringParameter::WallFrictionCoefficient),
                levels_n_m: &[],
            },
        )
    }

    fn estimable() -> Vec<StringParameter> {
        StringParameter::estimable()
    }
}

/// A string record read through `[measurement]`: the window's samples, the time shifted so
/// that the window starts at 0 (the model starts there in the stated state).
#[derive(Debug, Clone, PartialEq)]
pub struct StringRecord {
    /// The file as read.
    pub file: FieldMeasurement,
    /// The window's first time in the file [s] (the model's t = 0).
    pub offset_s: f64,
    /// The window's samples, times from its start.
    pub window: FieldMeasurement,
    /// How it starts.
    pub start: StartState,
}

/// A measurement error as a key error of `[measurement]` (`file`), naming the file, row and
/// column.
fn file_error(e: MeasurementError) -> KeyError {
    ("file".into(), e.to_string())
}

/// Reads a string record (`time_s, setpoint_rad_s, surface_torque_n_m, surface_speed_rad_s`),
/// keeps `window_s`, and checks its start against `start` (keys relative to `[measurement]`).
pub fn read_string_record(
    m: &MeasurementSection,
    noise: &NoiseModel,
) -> Result<StringRecord, KeyError> {
    let file = FieldMeasurement::read(&m.file).map_err(file_error)?;
    if let Some(ch) = &m.channels {
        if let Some(c) = ch.iter().find(|c| !Channel::FIELD.contains(c)) {
            return Err((
                "channels".into(),
                format!("`{}` is not a string channel", c.name()),
            ));
        }
    }
    let keep = m.window_indices(&file.time_s)?;
    let offset_s = file.time_s[keep[0]];
    let pick = |v: &[f64]| keep.iter().map(|&k| v[k]).collect::<Vec<f64>>();
    let wanted = |c: Channel| m.channels.as_ref().is_none_or(|ch| ch.contains(&c));
    let window = FieldMeasurement {
        file: file.file.clone(),
        time_s: keep.iter().map(|&k| file.time_s[k] - offset_s).collect(),
        setpoint_rad_s: pick(&file.setpoint_rad_s),
        surface_torque_n_m: file
            .surface_torque_n_m
            .as_deref()
            .filter(|_| wanted(Channel::SurfaceTorque))
            .map(pick),
        surface_speed_rad_s: file
            .surface_speed_rad_s
            .as_deref()
            .filter(|_| wanted(Channel::SurfaceSpeed))
            .map(pick),
        bit_speed_rad_s: file.bit_speed_rad_s.as_deref().map(pick),
    };
    if window.surface_torque_n_m.is_none() && window.surface_speed_rad_s.is_none() {
        return Err((
            "channels".into(),
            "none of these channels is in the record".into(),
        ));
    }
    let start = m.start.unwrap_or_default();
    check_start(&window, start, noise, offset_s)
        .map_err(|r| ("start".to_string(), format!("{}: {r}", m.file.display())))?;
    Ok(StringRecord {
        file,
        offset_s,
        window,
        start,
    })
}

/// Whether a record starts as stated, judged on its leading samples that share the first set
/// point (up to 10): at rest, the set point is zero and the surface speed is too (within four
/// standard errors of the speed noise); in steady rotation, the set point is not zero and the
/// surface speed follows it (within the noise and 5 % of it).
fn check_start(
    w: &FieldMeasurement,
    start: StartState,
    noise: &NoiseModel,
    offset_s: f64,
) -> Result<(), String> {
    let setpoint = w.setpoint_rad_s[0];
    let n = w
        .setpoint_rad_s
        .iter()
        .take(10)
        .take_while(|v| (*v - setpoint).abs() <= 1e-9)
        .count()
        .max(1);
    let speed = w
        .surface_speed_rad_s
        .as_ref()
        .map(|s| s[..n].iter().sum::<f64>() / n as f64);
    let sigma = noise.sigma(Channel::SurfaceSpeed, &[]).unwrap_or(0.05);
    let band = 4.0 * sigma / (n as f64).sqrt() + 1e-6;
    let at = format!("at t = {offset_s} s");
    match start {
        StartState::Rest => {
            if setpoint.abs() > 1e-9 {
                return Err(format!(
                    "the record does not start at rest {at}: the set point is {setpoint:.4} rad/s (say start = \"steady_rotation\", or choose window_s)"
                ));
            }
            if let Some(w0) = speed.filter(|w0| w0.abs() > band) {
                return Err(format!(
                    "the record does not start at rest {at}: the surface speed is {w0:.4} rad/s over its first {n} samples (noise band {band:.4})"
                ));
            }
        }
        StartState::SteadyRotation => {
            if setpoint.abs() <= 1e-9 {
                return Err(format!(
                    "the record does not start in steady rotation {at}: the set point is 0 (say start = \"rest\")"
                ));
            }
            if let Some(w0) =
                speed.filter(|w0| (w0 - setpoint).abs() > band + 0.05 * setpoint.abs())
            {
                return Err(format!(
                    "the record does not start in steady rotation {at}: the surface speed is {w0:.4} rad/s over its first {n} samples against the set point {setpoint:.4} rad/s"
                ));
            }
        }
    }
    Ok(())
}

impl FieldTruthSection {
    /// Checks the values on a string of measured depth `length_m`.
    pub fn validate(&self, length_m: f64) -> Result<(), KeyError> {
        check_elements(self.elements, "elements")?;
        check_tolerance(self.rtol, "rtol")?;
        if let Some(spot) = &self.tight_spot {
            spot.validate("depth_m", length_m, false)
                .map_err(in_section("tight_spot"))?;
        }
        for spot in &self.tight_spots {
            spot.validate("depth_m", length_m, false)
                .map_err(in_section("tight_spots"))?;
        }
        let count = usize::from(self.tight_spot.is_some()) + self.tight_spots.len();
        if count > crate::drillstring::parameters::MAX_TIGHT_SPOTS {
            return Err((
                "tight_spots".into(),
                format!(
                    "{count} tight spots: at most {}",
                    crate::drillstring::parameters::MAX_TIGHT_SPOTS
                ),
            ));
        }
        for (k, v) in [
            ("wall_friction_coefficient", self.wall_friction_coefficient),
            ("dynamic_ratio", self.dynamic_ratio),
        ] {
            if let Some(v) = v.filter(|v| !(v.is_finite() && *v >= 0.0)) {
                return Err((k.into(), format!("{v} must be finite and >= 0")));
            }
        }
        self.model_form
            .check()
            .map_err(|(key, reason)| (format!("model_form.{key}"), reason))?;
        Ok(())
    }
}

impl FieldProtocolSection {
    /// Checks the set point and the record length.
    pub fn validate(&self) -> Result<(), KeyError> {
        if self.setpoint_rpm.is_empty() || self.setpoint_rpm.windows(2).any(|w| w[1][0] < w[0][0]) {
            return Err((
                "setpoint_rpm".into(),
                "needs [time_s, rpm] points with non-decreasing times".into(),
            ));
        }
        if !(self.t_end_s > 0.0 && self.sample_s > 0.0 && self.t_end_s / self.sample_s <= 1e5) {
            return Err((
                "sample_s".into(),
                "t_end_s and sample_s must be > 0, at most 1e5 samples".into(),
            ));
        }
        Ok(())
    }
}

impl FieldEstimatorSection {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), KeyError> {
        check_elements(self.elements, "elements")?;
        check_tolerance(self.rtol, "rtol")?;
        if self.method.is_imex() && self.modes.is_some() {
            return Err((
                "method".into(),
                "imex is implemented for the FE chain, not the modal operator (estimator.modes)"
                    .into(),
            ));
        }
        if let Some(k) = self.modes.filter(|k| !(2..=400).contains(k)) {
            return Err(("modes".into(), format!("{k}: must lie in 2..=400")));
        }
        Ok(())
    }
}
