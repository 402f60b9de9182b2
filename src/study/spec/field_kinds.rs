//! Typed specs of the field-scale forward study kinds: `string_frequencies`,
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

pub(crate) fn check_modes(modes: usize, key: &str) -> Result<(), KeyError> {
    if modes == 0 || modes > 50 {
        return Err((key.into(), format!("{modes}: must lie in 1..=50")));
    }
    Ok(())
}

pub(crate) fn check_tolerance(t: f64, key: &str) -> Result<(), KeyError> {
    if !(t > 0.0 && t < 1e-3) {
        return Err((key.into(), format!("{t}: must lie in (0, 1e-3)")));
    }
    Ok(())
}

pub(crate) fn check_elements(n: usize, key: &str) -> Result<(), KeyError> {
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
pub(crate) fn default_method() -> OdeMethod {
    OdeMethod::Tsit45
}
fn default_rtol() -> f64 {
    1e-7
}
pub(crate) fn default_atol() -> f64 {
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
