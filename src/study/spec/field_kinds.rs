//! Typed specs of the field-scale forward study kinds: `string_frequencies`,
//! `string_depth_sweep`, `stick_slip`. They read `[string]` (a string file) instead of
//! `[bench]`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::common::{KeyError, StudyHeader};
use crate::drillstring::record::BhaConvention;
use crate::drillstring::ModelForm;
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
    /// `[string.model_form]`: the damping forms and the friction regularization over the
    /// file's (the estimator's and, unless `[truth.model_form]` says otherwise, the truth's).
    #[serde(default, skip_serializing_if = "ModelForm::is_empty")]
    pub model_form: ModelForm,
    /// μ_s over the string file's (a regime map sweeps it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_friction_coefficient: Option<f64>,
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
    /// Absolute tolerance (default: the main run's scaled by this rtol over the main's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub atol: Option<f64>,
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

/// `[reference]` of a `stick_slip` study: another implementation's run of the same
/// conventions, its signals and the metrics it reports, and the tolerances they are held to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StickSlipReference {
    /// Its signals (`time_s, setpoint_rad_s, surface_torque_n_m, surface_speed_rad_s` and
    /// optionally `bit_speed_rad_s`), CSV or Parquet, relative to the study file.
    pub file: String,
    /// Who made it and how.
    pub source: String,
    /// The metrics it reports over the same window.
    pub metrics: ReferenceMetrics,
    /// Tolerances of the finest run against them.
    #[serde(default)]
    pub tolerance: ReferenceTolerance,
    /// Windows `[[t0, t1], …]` over which the time series are compared (rms differences).
    #[serde(default = "default_series_windows")]
    pub series_windows_s: Vec<[f64; 2]>,
}

/// The metrics a reference reports.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceMetrics {
    /// Stick-slip period [s].
    pub period_s: f64,
    /// Bit speed maximum [rad/s].
    pub bit_speed_max_rad_s: f64,
    /// Surface torque mean [N·m].
    pub surface_torque_mean_n_m: f64,
    /// Surface torque peak-to-peak [N·m].
    pub surface_torque_peak_to_peak_n_m: f64,
    /// Bit stick fraction.
    pub stick_fraction: f64,
}

/// Relative tolerances (and an absolute one for the stick fraction).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceTolerance {
    /// Period, relative.
    #[serde(default = "tol_2pc")]
    pub period: f64,
    /// Surface torque mean, relative.
    #[serde(default = "tol_2pc")]
    pub surface_torque_mean: f64,
    /// Surface torque peak-to-peak, relative.
    #[serde(default = "tol_5pc")]
    pub surface_torque_peak_to_peak: f64,
    /// Bit speed maximum, relative.
    #[serde(default = "tol_3pc")]
    pub bit_speed_max: f64,
    /// Stick fraction, absolute.
    #[serde(default = "tol_3pc")]
    pub stick_fraction_absolute: f64,
}

fn tol_2pc() -> f64 {
    0.02
}
fn tol_3pc() -> f64 {
    0.03
}
fn tol_5pc() -> f64 {
    0.05
}
fn default_series_windows() -> Vec<[f64; 2]> {
    vec![[0.0, 10.0], [0.0, 15.0], [60.0, 120.0]]
}

impl Default for ReferenceTolerance {
    fn default() -> Self {
        Self {
            period: tol_2pc(),
            surface_torque_mean: tol_2pc(),
            surface_torque_peak_to_peak: tol_5pc(),
            bit_speed_max: tol_3pc(),
            stick_fraction_absolute: tol_3pc(),
        }
    }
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
    /// `[reference]`: another implementation's run to compare with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<StickSlipReference>,
    /// `[sweep]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSection>,
}

impl StickSlipSpec {
    /// The sections besides `[study]`, `[string]`, `[sweep]`.
    pub const SECTIONS: &'static [&'static str] = &["simulation", "reference"];

    /// Checks the values; the reference file must exist.
    pub fn validate(&mut self, study_file: &Path) -> Result<(), KeyError> {
        if let Some(r) = &self.reference {
            let p = crate::input::resolve_relative(study_file, &r.file);
            if !p.is_file() {
                return Err((
                    "reference.file".into(),
                    format!("{} does not exist", p.display()),
                ));
            }
            let m = &r.metrics;
            for (k, v) in [
                ("reference.metrics.period_s", m.period_s),
                (
                    "reference.metrics.bit_speed_max_rad_s",
                    m.bit_speed_max_rad_s,
                ),
                (
                    "reference.metrics.surface_torque_mean_n_m",
                    m.surface_torque_mean_n_m,
                ),
                (
                    "reference.metrics.surface_torque_peak_to_peak_n_m",
                    m.surface_torque_peak_to_peak_n_m,
                ),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return Err((k.into(), format!("{v}: must be finite and > 0")));
                }
            }
            if !(0.0..=1.0).contains(&m.stick_fraction) {
                return Err((
                    "reference.metrics.stick_fraction".into(),
                    format!("{}: must lie in [0, 1]", m.stick_fraction),
                ));
            }
            let t = &r.tolerance;
            for v in [
                t.period,
                t.surface_torque_mean,
                t.surface_torque_peak_to_peak,
                t.bit_speed_max,
                t.stick_fraction_absolute,
            ] {
                if !(v.is_finite() && v > 0.0 && v < 1.0) {
                    return Err((
                        "reference.tolerance".into(),
                        format!("{v}: must lie in (0, 1)"),
                    ));
                }
            }
            if r.series_windows_s
                .iter()
                .any(|w| !(w[0] >= 0.0 && w[1] > w[0]))
            {
                return Err((
                    "reference.series_windows_s".into(),
                    "each window [t0, t1] needs 0 <= t0 < t1".into(),
                ));
            }
        }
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
            if let Some(a) = c.atol.filter(|a| !(*a > 0.0 && a.is_finite())) {
                return Err((
                    "simulation.compare".into(),
                    format!("atol {a}: must be > 0"),
                ));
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
