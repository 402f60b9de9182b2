//! Typed specs of the field-scale study kinds (issue 16): `string_frequencies`,
//! `string_depth_sweep`, `stick_slip`. They read `[string]` (a string file) instead of
//! `[bench]`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::common::{KeyError, StudyHeader};
use crate::drillstring::record::BhaConvention;
use crate::numerics::ode::OdeMethod;
use crate::study::sweep::SweepSection;

/// `[string]`: which string file, which BHA convention, which measured depth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StringRef {
    /// Path of the string file, relative to the study file.
    pub file: String,
    /// `sections` (every BHA section at its length) or `uniform_collar` (the published code's).
    #[serde(default)]
    pub bha: BhaConvention,
    /// Measured depth of the bit [m] (default: the file's); the drill pipe takes the change.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_depth_m: Option<f64>,
}

/// `[frequencies]` of a `string_frequencies` study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StringFrequencySection {
    /// Elastic modes reported per boundary condition.
    #[serde(default = "default_mode_count")]
    pub modes: usize,
    /// Relative bracket width of the root search.
    #[serde(default = "default_root_tolerance")]
    pub relative_tolerance: f64,
    /// Element counts of the FE-chain convergence table.
    #[serde(default = "default_chain_elements")]
    pub chain_elements: Vec<usize>,
    /// Elements of the chain the closed loop is linearized on.
    #[serde(default = "default_loop_elements")]
    pub closed_loop_elements: usize,
}

fn default_mode_count() -> usize {
    4
}
fn default_root_tolerance() -> f64 {
    1e-12
}
fn default_chain_elements() -> Vec<usize> {
    vec![20, 40, 80, 160, 320]
}
fn default_loop_elements() -> usize {
    160
}

impl Default for StringFrequencySection {
    fn default() -> Self {
        Self {
            modes: default_mode_count(),
            relative_tolerance: default_root_tolerance(),
            chain_elements: default_chain_elements(),
            closed_loop_elements: default_loop_elements(),
        }
    }
}

fn check_modes(modes: usize, key: &str) -> Result<(), KeyError> {
    if modes == 0 || modes > 50 {
        return Err((key.into(), format!("{modes}: must lie in 1..=50")));
    }
    Ok(())
}

fn check_tolerance(t: f64, key: &str) -> Result<(), KeyError> {
    if !(t > 0.0 && t < 1e-3) {
        return Err((key.into(), format!("{t}: must lie in (0, 1e-3)")));
    }
    Ok(())
}

fn check_elements(n: usize, key: &str) -> Result<(), KeyError> {
    if !(2..=5000).contains(&n) {
        return Err((key.into(), format!("{n}: must lie in 2..=5000")));
    }
    Ok(())
}

/// `string_frequencies`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StringFrequenciesSpec {
    /// `[study]`.
    pub study: StudyHeader,
    /// `[string]`.
    pub string: StringRef,
    /// `[frequencies]`.
    #[serde(default)]
    pub frequencies: StringFrequencySection,
    /// `[sweep]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSection>,
}

impl StringFrequenciesSpec {
    /// The sections besides `[study]`, `[string]`, `[sweep]`.
    pub const SECTIONS: &'static [&'static str] = &["frequencies"];

    /// Checks the values.
    pub fn validate(&mut self) -> Result<(), KeyError> {
        let f = &self.frequencies;
        check_modes(f.modes, "frequencies.modes")?;
        check_tolerance(f.relative_tolerance, "frequencies.relative_tolerance")?;
        if f.chain_elements.is_empty() {
            return Err((
                "frequencies.chain_elements".into(),
                "must not be empty".into(),
            ));
        }
        for &n in &f.chain_elements {
            check_elements(n, "frequencies.chain_elements")?;
        }
        check_elements(f.closed_loop_elements, "frequencies.closed_loop_elements")
    }
}

/// `[depths]` of a depth sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthSection {
    /// First measured depth [m].
    pub from_m: f64,
    /// Last measured depth [m].
    pub to_m: f64,
    /// Step [m].
    pub step_m: f64,
    /// Elastic modes per depth.
    #[serde(default = "default_sweep_modes")]
    pub modes: usize,
    /// Elements of the chain the closed loop is linearized on (0: skip the closed loop).
    #[serde(default = "default_sweep_loop_elements")]
    pub closed_loop_elements: usize,
}

fn default_sweep_modes() -> usize {
    3
}
fn default_sweep_loop_elements() -> usize {
    80
}

impl DepthSection {
    /// The depths from `from_m` to `to_m` (inclusive) every `step_m`.
    pub fn depths_m(&self) -> Vec<f64> {
        let n = ((self.to_m - self.from_m) / self.step_m + 1e-9).floor() as usize;
        (0..=n)
            .map(|k| self.from_m + k as f64 * self.step_m)
            .collect()
    }
}

/// `string_depth_sweep`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StringDepthSweepSpec {
    /// `[study]`.
    pub study: StudyHeader,
    /// `[string]`.
    pub string: StringRef,
    /// `[depths]`.
    pub depths: DepthSection,
    /// `[sweep]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSection>,
}

impl StringDepthSweepSpec {
    /// The sections besides `[study]`, `[string]`, `[sweep]`.
    pub const SECTIONS: &'static [&'static str] = &["depths"];

    /// Checks the values.
    pub fn validate(&mut self) -> Result<(), KeyError> {
        let d = &self.depths;
        for (k, v) in [
            ("depths.from_m", d.from_m),
            ("depths.to_m", d.to_m),
            ("depths.step_m", d.step_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((k.into(), format!("{v}: must be finite and > 0")));
            }
        }
        if d.to_m < d.from_m {
            return Err((
                "depths.to_m".into(),
                format!("{} is above from_m = {}", d.to_m, d.from_m),
            ));
        }
        if (d.to_m - d.from_m) / d.step_m > 1000.0 {
            return Err(("depths.step_m".into(), "more than 1000 depths".into()));
        }
        check_modes(d.modes, "depths.modes")?;
        if d.closed_loop_elements != 0 {
            check_elements(d.closed_loop_elements, "depths.closed_loop_elements")?;
        }
        Ok(())
    }
}

/// `[simulation]` of a stick-slip study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StickSlipSection {
    /// Elements of the chain.
    #[serde(default = "default_stick_elements")]
    pub elements: usize,
    /// Element count of the convergence check (0: none; default twice `elements`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub convergence_elements: Option<usize>,
    /// Simulated time [s].
    #[serde(default = "default_t_end")]
    pub t_end_s: f64,
    /// Output sample step [s].
    #[serde(default = "default_sample")]
    pub sample_s: f64,
    /// Set point at the end of the ramp [rpm] (default: the string file's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub setpoint_rpm: Option<f64>,
    /// Ramp time from rest to the set point [s].
    #[serde(default = "default_ramp")]
    pub ramp_s: f64,
    /// Start of the analysis window (after the start-up) [s].
    #[serde(default = "default_window")]
    pub window_start_s: f64,
    /// Bit speed below which the bit counts as stuck [rad/s].
    #[serde(default = "default_stick_speed")]
    pub stick_speed_rad_s: f64,
    /// Integrator.
    #[serde(default = "default_method")]
    pub method: OdeMethod,
    /// Relative tolerance.
    #[serde(default = "default_rtol")]
    pub rtol: f64,
    /// Absolute tolerance.
    #[serde(default = "default_atol")]
    pub atol: f64,
    /// Integrators compared with the main run (same elements), each with `method` and `rtol`.
    #[serde(default)]
    pub compare: Vec<IntegratorChoice>,
}

/// One run of the comparison: an integrator and, optionally, another element count.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntegratorChoice {
    /// Method.
    pub method: OdeMethod,
    /// Relative tolerance.
    pub rtol: f64,
    /// Elements (default: the main run's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elements: Option<usize>,
}

fn default_stick_elements() -> usize {
    80
}
fn default_t_end() -> f64 {
    120.0
}
fn default_sample() -> f64 {
    0.01
}
fn default_ramp() -> f64 {
    10.0
}
fn default_window() -> f64 {
    60.0
}
fn default_stick_speed() -> f64 {
    0.1
}
fn default_method() -> OdeMethod {
    OdeMethod::Tsit45
}
fn default_rtol() -> f64 {
    1e-7
}
fn default_atol() -> f64 {
    1e-6
}

/// `stick_slip`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StickSlipSpec {
    /// `[study]`.
    pub study: StudyHeader,
    /// `[string]`.
    pub string: StringRef,
    /// `[simulation]`.
    pub simulation: StickSlipSection,
    /// `[sweep]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSection>,
}

impl StickSlipSpec {
    /// The sections besides `[study]`, `[string]`, `[sweep]`.
    pub const SECTIONS: &'static [&'static str] = &["simulation"];

    /// Checks the values.
    pub fn validate(&mut self) -> Result<(), KeyError> {
        let s = &mut self.simulation;
        check_elements(s.elements, "simulation.elements")?;
        if s.convergence_elements.is_none() {
            s.convergence_elements = Some(2 * s.elements);
        }
        if let Some(n) = s.convergence_elements.filter(|&n| n != 0) {
            check_elements(n, "simulation.convergence_elements")?;
        }
        for (k, v) in [
            ("simulation.t_end_s", s.t_end_s),
            ("simulation.sample_s", s.sample_s),
            ("simulation.stick_speed_rad_s", s.stick_speed_rad_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((k.into(), format!("{v}: must be finite and > 0")));
            }
        }
        if !(s.ramp_s.is_finite() && s.ramp_s >= 0.0) {
            return Err((
                "simulation.ramp_s".into(),
                format!("{}: must be >= 0", s.ramp_s),
            ));
        }
        if s.t_end_s / s.sample_s > 2e6 {
            return Err(("simulation.sample_s".into(), "more than 2e6 samples".into()));
        }
        if !(s.window_start_s >= 0.0 && s.window_start_s < s.t_end_s - 10.0 * s.sample_s) {
            return Err((
                "simulation.window_start_s".into(),
                format!(
                    "{}: must lie in [0, t_end_s) with samples after it",
                    s.window_start_s
                ),
            ));
        }
        if let Some(rpm) = s.setpoint_rpm {
            if !(rpm.is_finite() && rpm > 0.0 && rpm < 1000.0) {
                return Err((
                    "simulation.setpoint_rpm".into(),
                    format!("{rpm}: must lie in (0, 1000)"),
                ));
            }
        }
        for (k, t) in [("simulation.rtol", s.rtol)]
            .into_iter()
            .chain(s.compare.iter().map(|c| ("simulation.compare", c.rtol)))
        {
            if !(t > 0.0 && t < 1e-2) {
                return Err((k.into(), format!("{t}: must lie in (0, 1e-2)")));
            }
        }
        for c in &s.compare {
            if let Some(n) = c.elements {
                check_elements(n, "simulation.compare")?;
            }
        }
        if !(s.atol > 0.0 && s.atol.is_finite()) {
            return Err(("simulation.atol".into(), format!("{}: must be > 0", s.atol)));
        }
        Ok(())
    }
}

/// Resolves a string reference against the study file.
pub fn string_path(study_file: &Path, r: &StringRef) -> std::path::PathBuf {
    crate::input::resolve_relative(study_file, &r.file)
}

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
    /// A tight spot of the truth.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tight_spot: Option<TightSpotSpec>,
    /// Relative tolerance of the truth run.
    #[serde(default = "default_truth_rtol")]
    pub rtol: f64,
}

/// A tight spot in a study file: `{ depth_m = …, level_n_m = … }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TightSpotSpec {
    /// Measured depth [m].
    pub depth_m: f64,
    /// Static level [N·m] (0: a negative control).
    pub level_n_m: f64,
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

/// `[noise]` of a field study: the sensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldNoiseSection {
    /// σ of the surface torque as a fraction of its mean over the record.
    #[serde(default = "default_torque_fraction")]
    pub torque_sigma_fraction: f64,
    /// σ of the surface speed [rad/s].
    #[serde(default = "default_speed_sigma")]
    pub speed_sigma_rad_s: f64,
    /// Seed.
    #[serde(default = "default_seed")]
    pub seed: u64,
}

fn default_torque_fraction() -> f64 {
    0.01
}
fn default_speed_sigma() -> f64 {
    0.05
}
fn default_seed() -> u64 {
    1
}

impl Default for FieldNoiseSection {
    fn default() -> Self {
        Self {
            torque_sigma_fraction: default_torque_fraction(),
            speed_sigma_rad_s: default_speed_sigma(),
            seed: default_seed(),
        }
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
    /// Integrator: `tsit45` (the default) or `imex` (the tight spots implicit: FE chain only).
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

/// One `[[unknowns]]` of a field estimation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldUnknown {
    /// `wall_friction_coefficient`, `dynamic_ratio`, `tight_spot_depth_m`, `tight_spot_level_n_m`.
    pub parameter: crate::drillstring::parameters::StringParameter,
    /// Start.
    pub initial: f64,
    /// Lower bound (> 0).
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
}

/// `[measurement]` of a field study: a file of surface signals (`time_s, setpoint_rad_s,
/// surface_torque_n_m, surface_speed_rad_s`), relative to the study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldMeasurementRef {
    /// The file (CSV or Parquet).
    pub file: std::path::PathBuf,
}

impl FieldUnknown {
    /// The estimators' unknown.
    pub fn unknown(
        &self,
    ) -> crate::forward::Unknown<crate::drillstring::parameters::StringParameter> {
        crate::forward::Unknown {
            parameter: self.parameter,
            initial: self.initial,
            lower: self.lower,
            upper: self.upper,
        }
    }
}

/// `field_estimate`: wall friction (and tight-spot) parameters from surface torque and speed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldEstimateSpec {
    /// `[study]`.
    pub study: StudyHeader,
    /// `[string]`.
    pub string: StringRef,
    /// `[truth]`: synthetic data from this finer model (or `[measurement]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<FieldTruthSection>,
    /// `[measurement]`: measured data (or `[truth]`); the set point and times come from it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measurement: Option<FieldMeasurementRef>,
    /// `[protocol]` (with `[truth]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub protocol: Option<FieldProtocolSection>,
    /// `[noise]`.
    #[serde(default)]
    pub noise: FieldNoiseSection,
    /// `[estimator]`.
    pub estimator: FieldEstimatorSection,
    /// `[[unknowns]]`.
    pub unknowns: Vec<FieldUnknown>,
    /// `[estimation]`.
    #[serde(default)]
    pub estimation: crate::inverse::estimation::EstimationSettings,
    /// `[sweep]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSection>,
}

impl FieldEstimateSpec {
    /// The sections besides `[study]`, `[string]`, `[sweep]`.
    pub const SECTIONS: &'static [&'static str] = &[
        "truth",
        "measurement",
        "protocol",
        "noise",
        "estimator",
        "unknowns",
        "estimation",
    ];

    /// Checks the values against the string's measured depth; resolves the measurement file
    /// against the study file.
    pub fn validate(&mut self, study_file: &Path, measured_depth_m: f64) -> Result<(), KeyError> {
        check_elements(self.estimator.elements, "estimator.elements")?;
        match (&self.truth, &mut self.measurement, &self.protocol) {
            (Some(_), None, Some(_)) => {}
            (None, Some(m), None) => {
                m.file = crate::input::resolve_relative(study_file, &m.file.to_string_lossy());
                if !m.file.is_file() {
                    return Err((
                        "measurement.file".into(),
                        format!("{} does not exist", m.file.display()),
                    ));
                }
                // read now, so that a bad file is reported before anything runs
                crate::measurement::FieldMeasurement::read(&m.file)
                    .map_err(|e| ("measurement.file".to_string(), e.to_string()))?;
                return self.validate_common();
            }
            (None, Some(_), Some(_)) => {
                return Err((
                    "protocol".into(),
                    "with [measurement] the set point and the times come from the file; remove [protocol]".into(),
                ))
            }
            (Some(_), Some(_), _) => {
                return Err((
                    "measurement".into(),
                    "give either [truth] (synthetic data) or [measurement], not both".into(),
                ))
            }
            (Some(_), None, None) => {
                return Err(("protocol".into(), "[truth] needs a [protocol]".into()))
            }
            (None, None, _) => {
                return Err((
                    "truth".into(),
                    "no data: give [truth] + [protocol] (synthetic) or [measurement]".into(),
                ))
            }
        }
        let truth = self.truth.as_ref().expect("matched");
        check_elements(truth.elements, "truth.elements")?;
        if truth.elements <= self.estimator.elements {
            return Err((
                "truth.elements".into(),
                format!(
                    "{} must exceed estimator.elements = {}: the data must come from a finer model (no inverse crime)",
                    truth.elements, self.estimator.elements
                ),
            ));
        }
        if let Some(TightSpotSpec {
            depth_m: d,
            level_n_m: level,
        }) = truth.tight_spot
        {
            if !(d > 0.0 && d < measured_depth_m) {
                return Err((
                    "truth.tight_spot".into(),
                    format!("depth {d} m outside (0, {measured_depth_m}) m"),
                ));
            }
            if !(level.is_finite() && level >= 0.0) {
                return Err((
                    "truth.tight_spot".into(),
                    format!("level {level} N m must be >= 0"),
                ));
            }
        }
        check_tolerance(truth.rtol, "truth.rtol")?;
        let p = self.protocol.as_ref().expect("matched");
        if p.setpoint_rpm.is_empty() || p.setpoint_rpm.windows(2).any(|w| w[1][0] < w[0][0]) {
            return Err((
                "protocol.setpoint_rpm".into(),
                "needs [time_s, rpm] points with non-decreasing times".into(),
            ));
        }
        if !(p.t_end_s > 0.0 && p.sample_s > 0.0 && p.t_end_s / p.sample_s <= 1e5) {
            return Err((
                "protocol.sample_s".into(),
                "t_end_s and sample_s must be > 0, at most 1e5 samples".into(),
            ));
        }
        self.validate_common()
    }

    fn validate_common(&self) -> Result<(), KeyError> {
        if !(self.noise.torque_sigma_fraction > 0.0 && self.noise.speed_sigma_rad_s > 0.0) {
            return Err((
                "noise".into(),
                "both noise levels must be > 0 (they weight the misfit)".into(),
            ));
        }
        if self.unknowns.is_empty() {
            return Err(("unknowns".into(), "at least one unknown".into()));
        }
        for u in &self.unknowns {
            if !(u.lower > 0.0 && u.lower <= u.initial && u.initial <= u.upper) {
                return Err((
                    "unknowns".into(),
                    format!("{:?}: need 0 < lower <= initial <= upper", u.parameter),
                ));
            }
        }
        check_tolerance(self.estimator.rtol, "estimator.rtol")?;
        if !matches!(self.estimator.method, OdeMethod::Tsit45 | OdeMethod::Imex) {
            return Err((
                "estimator.method".into(),
                format!(
                    "{:?}: the field estimators integrate with tsit45 or imex",
                    self.estimator.method
                ),
            ));
        }
        if self.estimator.method == OdeMethod::Imex && self.estimator.modes.is_some() {
            return Err((
                "estimator.method".into(),
                "imex is implemented for the FE chain, not the modal operator (estimator.modes)"
                    .into(),
            ));
        }
        if let Some(k) = self.estimator.modes {
            if !(2..=400).contains(&k) {
                return Err((
                    "estimator.modes".into(),
                    format!("{k}: must lie in 2..=400"),
                ));
            }
            let start = self.protocol.as_ref().map(|p| p.start);
            if start.is_some_and(|s| s != crate::forward::string::StartState::Rest) {
                return Err((
                    "estimator.modes".into(),
                    "the modal operator starts from rest only (protocol.start = \"rest\")".into(),
                ));
            }
        }
        Ok(())
    }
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

/// `[information]` of a field information study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldInformationSection {
    /// Tight-spot depths [m].
    pub depths_m: Vec<f64>,
    /// Tight-spot static level [N·m].
    pub level_n_m: f64,
    /// Also bound with the wall-friction coefficient free (a nuisance the data must pay for).
    #[serde(default = "yes")]
    pub with_friction_free: bool,
}

fn yes() -> bool {
    true
}

/// `field_information`: the Cramér–Rao bound of a tight spot's depth along the string, per
/// protocol.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldInformationSpec {
    /// `[study]`.
    pub study: StudyHeader,
    /// `[string]`.
    pub string: StringRef,
    /// `[truth]`: the model the bound is evaluated on.
    pub truth: FieldTruthSection,
    /// `[[protocols]]`.
    pub protocols: Vec<NamedProtocol>,
    /// `[noise]`.
    #[serde(default)]
    pub noise: FieldNoiseSection,
    /// `[information]`.
    pub information: FieldInformationSection,
    /// `[sweep]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSection>,
}

impl FieldInformationSpec {
    /// The sections besides `[study]`, `[string]`, `[sweep]`.
    pub const SECTIONS: &'static [&'static str] = &["truth", "protocols", "noise", "information"];

    /// Checks the values against the string's measured depth.
    pub fn validate(&mut self, measured_depth_m: f64) -> Result<(), KeyError> {
        check_elements(self.truth.elements, "truth.elements")?;
        if self.protocols.is_empty() {
            return Err(("protocols".into(), "at least one protocol".into()));
        }
        for p in &self.protocols {
            let q = &p.protocol;
            if q.setpoint_rpm.is_empty()
                || !(q.t_end_s > 0.0 && q.sample_s > 0.0 && q.t_end_s / q.sample_s <= 1e5)
            {
                return Err((
                    "protocols".into(),
                    format!(
                        "{}: needs set-point points, t_end_s and sample_s > 0",
                        p.name
                    ),
                ));
            }
        }
        let i = &self.information;
        if i.depths_m.is_empty()
            || i.depths_m
                .iter()
                .any(|&d| !(d > 0.0 && d < measured_depth_m))
        {
            return Err((
                "information.depths_m".into(),
                format!("depths must lie in (0, {measured_depth_m}) m"),
            ));
        }
        if !(i.level_n_m > 0.0 && i.level_n_m.is_finite()) {
            return Err(("information.level_n_m".into(), "must be > 0".into()));
        }
        Ok(())
    }
}

/// `field_localize`: a tight spot's depth and level from surface torque and speed, with the
/// localization pipeline of the bench ([`crate::inverse::localize`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldLocalizeSpec {
    /// `[study]`.
    pub study: StudyHeader,
    /// `[string]`.
    pub string: StringRef,
    /// `[truth]` (its `tight_spot` is the answer).
    pub truth: FieldTruthSection,
    /// `[protocol]`.
    pub protocol: FieldProtocolSection,
    /// `[noise]`.
    #[serde(default)]
    pub noise: FieldNoiseSection,
    /// `[estimator]`.
    pub estimator: FieldEstimatorSection,
    /// `[[unknowns]]`: the nuisance (e.g. the wall-friction coefficient).
    #[serde(default)]
    pub unknowns: Vec<FieldUnknown>,
    /// Calibrate the nuisance on a tight-spot-free run of the same protocol (noise seed + 1)
    /// and hold it in the localization.
    #[serde(default)]
    pub calibrate: bool,
    /// `[localization]`.
    #[serde(default)]
    pub localization: crate::inverse::localization::LocalizationSettings,
    /// `[sweep]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSection>,
}

impl FieldLocalizeSpec {
    /// The sections besides `[study]`, `[string]`, `[sweep]`.
    pub const SECTIONS: &'static [&'static str] = &[
        "truth",
        "protocol",
        "noise",
        "estimator",
        "unknowns",
        "calibrate",
        "localization",
    ];

    /// Checks the values.
    pub fn validate(&mut self, measured_depth_m: f64) -> Result<(), KeyError> {
        if self.truth.tight_spot.is_none() {
            return Err(("truth.tight_spot".into(), "a localization needs the truth's tight spot { depth_m, level_n_m } (a level of 0 is a negative control)".into()));
        }
        let mut as_estimate = FieldEstimateSpec {
            study: self.study.clone(),
            string: self.string.clone(),
            truth: Some(self.truth.clone()),
            measurement: None,
            protocol: Some(self.protocol.clone()),
            noise: self.noise.clone(),
            estimator: self.estimator.clone(),
            unknowns: if self.unknowns.is_empty() {
                vec![FieldUnknown {
                    parameter: crate::drillstring::parameters::StringParameter::TightSpotLevel,
                    initial: 1.0,
                    lower: 0.5,
                    upper: 2.0,
                }]
            } else {
                self.unknowns.clone()
            },
            estimation: Default::default(),
            sweep: None,
        };
        as_estimate.validate(Path::new("."), measured_depth_m)?;
        self.localization
            .validate()
            .map_err(|(k, r)| (format!("localization.{k}"), r))
    }
}
