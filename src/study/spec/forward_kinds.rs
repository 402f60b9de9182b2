//! Typed specs of the forward study kinds: `natural_frequencies`, `friction_law`,
//! `lumped_frequency_fit`, `damping_fit`, `clamp_test`. Each kind's struct holds every section
//! it reads (unknown keys rejected), with every default filled in when serialized into the run
//! manifest.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::common::{
    in_section, BenchRef, ClampModeName, ExperimentSection, KeyError, StudyHeader,
    VoltageProgramSpec,
};
use crate::continuous::EndCondition;
use crate::forward::build::{ChainLayout, LumpedDamping};
use crate::input::resolve_relative;
use crate::lumped::fit::FrequencyFitSettings;
use crate::signal::SpectrumSettings;
use crate::study::sweep::SweepSection;

/// `[model]` of a natural-frequency study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContinuousModelSection {
    /// Condition at the drive end x = 0.
    #[serde(default)]
    pub left_end: EndCondition,
    /// Condition at x = l.
    #[serde(default)]
    pub right_end: EndCondition,
}

impl Default for ContinuousModelSection {
    fn default() -> Self {
        Self {
            left_end: EndCondition::Free,
            right_end: EndCondition::Free,
        }
    }
}

/// `[solver]` of a natural-frequency study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RootSolverSection {
    /// Find every λ below this (dimensionless, λ = ωT).
    #[serde(default = "default_lambda_max")]
    pub lambda_max: f64,
    /// Relative bracket width at which a root counts as found.
    #[serde(default = "default_root_tolerance")]
    pub relative_tolerance: f64,
}

fn default_lambda_max() -> f64 {
    25.0
}
fn default_root_tolerance() -> f64 {
    1e-14
}

impl Default for RootSolverSection {
    fn default() -> Self {
        Self {
            lambda_max: default_lambda_max(),
            relative_tolerance: default_root_tolerance(),
        }
    }
}

/// `[outputs]` of a natural-frequency study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrequencyOutputs {
    /// Points along the shaft for each mode shape in `mode_shapes`.
    #[serde(default = "default_mode_points")]
    pub mode_shape_points: usize,
    /// Reference tables to compare with (relative to the study file).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<String>,
}

fn default_mode_points() -> usize {
    243
}

impl Default for FrequencyOutputs {
    fn default() -> Self {
        Self {
            mode_shape_points: default_mode_points(),
            reference: None,
        }
    }
}

/// `[friction_curve]` of a friction-law study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionCurveSection {
    /// Lowest η = ω/ω0.
    #[serde(default = "default_eta_min")]
    pub eta_min: f64,
    /// Highest η.
    #[serde(default = "default_eta_max")]
    pub eta_max: f64,
    /// Grid points (≥ 2).
    #[serde(default = "default_eta_points")]
    pub points: usize,
}

fn default_eta_min() -> f64 {
    -5.0
}
fn default_eta_max() -> f64 {
    5.0
}
fn default_eta_points() -> usize {
    1001
}

impl Default for FrictionCurveSection {
    fn default() -> Self {
        Self {
            eta_min: default_eta_min(),
            eta_max: default_eta_max(),
            points: default_eta_points(),
        }
    }
}

/// `[damping]` of a damping-fit study (Eq. 29–30).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DampingSection {
    /// Chain sizes N to fit (each chain first fitted to the frequencies with `[fit]`).
    #[serde(default = "default_damping_sizes")]
    pub n_dof: Vec<usize>,
    /// Pulse length ε* of Eq. 29 (dimensionless; the pulse torque is 1/ε* N·m).
    #[serde(default = "default_epsilon_star")]
    pub epsilon_star: f64,
    /// Record length P [s].
    #[serde(default = "default_record_s")]
    pub record_s: f64,
    /// Sample step [s].
    #[serde(default = "default_sample_step_s")]
    pub sample_step_s: f64,
    /// Modes of the continuous target: every λ below this.
    #[serde(default = "default_target_lambda_max")]
    pub target_lambda_max: f64,
    /// Iteration limit of the gradient fits.
    #[serde(default = "default_damping_iterations")]
    pub max_iterations: u64,
}

fn default_damping_sizes() -> Vec<usize> {
    vec![3, 4]
}
fn default_epsilon_star() -> f64 {
    0.001
}
fn default_record_s() -> f64 {
    3.0
}
fn default_sample_step_s() -> f64 {
    1e-3
}
fn default_target_lambda_max() -> f64 {
    60.0
}
fn default_damping_iterations() -> u64 {
    100
}

impl Default for DampingSection {
    fn default() -> Self {
        Self {
            n_dof: default_damping_sizes(),
            epsilon_star: default_epsilon_star(),
            record_s: default_record_s(),
            sample_step_s: default_sample_step_s(),
            target_lambda_max: default_target_lambda_max(),
            max_iterations: default_damping_iterations(),
        }
    }
}

/// `[clamp_test]`: constant voltage from rest, J1 locked from `clamp_start_s` (Fig. 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClampTestSection {
    /// Armature voltage [V].
    #[serde(default = "default_voltage")]
    pub voltage_v: f64,
    /// Record length [s].
    #[serde(default = "default_record_s")]
    pub t_end_s: f64,
    /// Output sample step [s] (1 kHz default).
    #[serde(default = "default_sample_step_s")]
    pub sample_s: f64,
    /// Start of the exact lock of J1 [s] (ERRATA 10); none: free running.
    #[serde(default = "default_clamp_start")]
    pub clamp_start_s: Option<f64>,
    /// Lumped chain sizes to simulate.
    #[serde(default = "default_clamp_sizes")]
    pub n_dof: Vec<usize>,
    /// Chain layout.
    #[serde(default)]
    pub layout: ChainLayout,
    /// BDF relative tolerance.
    #[serde(default = "default_rtol")]
    pub rtol: f64,
    /// Spectra of drive and J1 speed (Fig. 4): window, detrending, zero-padding.
    #[serde(default)]
    pub spectrum: SpectrumSettings,
    /// A voltage program instead of the constant `voltage_v`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub voltage_program: Option<VoltageProgramSpec>,
    /// Release of the clamp [s]; none: clamped to the end of the record.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clamp_end_s: Option<f64>,
    /// Exact lock or penalty brake (ERRATA 10).
    #[serde(default)]
    pub clamp_mode: ClampModeName,
    /// Gain of the penalty brake [N·m·s/rad] (used with `clamp_mode = "penalty_brake"`).
    #[serde(default = "default_brake_gain")]
    pub brake_gain_n_m_s_per_rad: f64,
    /// Modal models to simulate: numbers of modes (rigid mode included); empty: none.
    #[serde(default)]
    pub modal_modes: Vec<usize>,
    /// Shaft damping in the modal model (ERRATA 14).
    #[serde(default)]
    pub modal_damping: crate::coupled::ModalDamping,
    /// Damping of the lumped chains.
    #[serde(default)]
    pub lumped_damping: LumpedDamping,
    /// Armature resistances to run [Ω] (R is an assumption, ERRATA 7); empty: the bench's.
    #[serde(default)]
    pub resistance_ohm: Vec<f64>,
    /// Track the electrical and mechanical energy integrals (table `energy_balance`).
    #[serde(default = "default_true")]
    pub energy_accounting: bool,
    /// Points along the shaft at which the twist θ(x) − θ(0) is recorded.
    #[serde(default = "default_twist_points")]
    pub twist_points: usize,
    /// Where the run starts: at rest, or free running at the steady state of the initial voltage.
    #[serde(default)]
    pub initial_state: InitialStateName,
}

/// The initial state of a clamp-test run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum InitialStateName {
    /// Everything at rest, no current.
    #[default]
    Rest,
    /// The analytic free-running steady state at v_A(0) (static twist included).
    FreeRunning,
}

fn default_brake_gain() -> f64 {
    1000.0
}
fn default_true() -> bool {
    true
}
fn default_twist_points() -> usize {
    9
}

fn default_voltage() -> f64 {
    4.0
}
fn default_clamp_start() -> Option<f64> {
    Some(1.2)
}
fn default_clamp_sizes() -> Vec<usize> {
    vec![3, 9]
}
fn default_rtol() -> f64 {
    1e-8
}

impl Default for ClampTestSection {
    fn default() -> Self {
        Self {
            voltage_v: default_voltage(),
            t_end_s: default_record_s(),
            sample_s: default_sample_step_s(),
            clamp_start_s: default_clamp_start(),
            n_dof: default_clamp_sizes(),
            layout: ChainLayout::default(),
            rtol: default_rtol(),
            spectrum: Default::default(),
            voltage_program: None,
            clamp_end_s: None,
            clamp_mode: ClampModeName::default(),
            brake_gain_n_m_s_per_rad: default_brake_gain(),
            modal_modes: Vec::new(),
            modal_damping: Default::default(),
            lumped_damping: Default::default(),
            resistance_ohm: Vec::new(),
            energy_accounting: true,
            twist_points: default_twist_points(),
            initial_state: InitialStateName::default(),
        }
    }
}

impl ClampTestSection {
    /// The protocol keys as an `[experiment]` (one set of checks and one builder for both).
    pub fn protocol(&self) -> ExperimentSection {
        ExperimentSection {
            voltage_v: self.voltage_v,
            voltage_program: self.voltage_program.clone(),
            t_end_s: self.t_end_s,
            sample_s: self.sample_s,
            clamp_start_s: self.clamp_start_s,
            clamp_end_s: self.clamp_end_s,
            clamp_mode: self.clamp_mode,
            brake_gain_n_m_s_per_rad: self.brake_gain_n_m_s_per_rad,
        }
    }

    fn validate(&mut self, study_file: &Path) -> Result<(), KeyError> {
        if self.n_dof.is_empty() || self.n_dof.iter().any(|n| !(3..=200).contains(n)) {
            return Err(("n_dof".into(), "list chain sizes in 3..=200".into()));
        }
        let mut protocol = self.protocol();
        protocol.validate(study_file)?;
        self.voltage_program = protocol.voltage_program;
        if !(1..=64).contains(&self.spectrum.zero_padding) {
            return Err(("spectrum.zero_padding".into(), "must lie in 1..=64".into()));
        }
        if !(self.rtol > 0.0 && self.rtol < 1e-2) {
            return Err(("rtol".into(), "must lie in (0, 1e-2)".into()));
        }
        if self.modal_modes.iter().any(|n| !(2..=60).contains(n)) {
            return Err((
                "modal_modes".into(),
                "list numbers of modes in 2..=60 (the rigid mode counts)".into(),
            ));
        }
        if let Some(r) = self
            .resistance_ohm
            .iter()
            .find(|r| !(r.is_finite() && **r > 0.0))
        {
            return Err((
                "resistance_ohm".into(),
                format!("{r}: resistances must be finite and > 0"),
            ));
        }
        if self.twist_points < 2 || self.twist_points > 200 {
            return Err(("twist_points".into(), "must lie in 2..=200".into()));
        }
        Ok(())
    }
}

impl FrequencyOutputs {
    /// Checks the section and resolves the reference file; returns its path.
    fn validate(&self, study_file: &Path) -> Result<Option<PathBuf>, KeyError> {
        if !(2..=100_000).contains(&self.mode_shape_points) {
            return Err(("mode_shape_points".into(), "must lie in 2..=100000".into()));
        }
        match &self.reference {
            Some(r) => {
                let p = resolve_relative(study_file, r);
                if !p.is_file() {
                    return Err((
                        "reference".into(),
                        format!("reference file {} does not exist", p.display()),
                    ));
                }
                Ok(Some(p))
            }
            None => Ok(None),
        }
    }
}

/// Checks the `[fit]` settings of a chain fit (keys relative to the section).
fn validate_fit(fit: &FrequencyFitSettings) -> Result<(), KeyError> {
    if fit.n_dof.is_empty() {
        return Err(("n_dof".into(), "list at least one chain size".into()));
    }
    if let Some(n) = fit.n_dof.iter().find(|&&n| !(3..=200).contains(&n)) {
        return Err((
            "n_dof".into(),
            format!("N = {n}: chain sizes must lie in 3..=200"),
        ));
    }
    if fit.max_iterations == 0 {
        return Err(("max_iterations".into(), "must be > 0".into()));
    }
    Ok(())
}

/// Study kind `natural_frequencies` (Table 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NaturalFrequenciesSpec {
    /// `[study]`.
    pub study: StudyHeader,
    /// `[bench]`.
    pub bench: BenchRef,
    /// `[model]`: end conditions.
    #[serde(default)]
    pub model: ContinuousModelSection,
    /// `[solver]`: the root search.
    #[serde(default)]
    pub solver: RootSolverSection,
    /// `[outputs]`.
    #[serde(default)]
    pub outputs: FrequencyOutputs,
    /// `[sweep]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSection>,
}

impl NaturalFrequenciesSpec {
    /// The sections besides `[study]`, `[bench]`, `[sweep]`.
    pub const SECTIONS: &'static [&'static str] = &["model", "solver", "outputs"];

    /// Checks the values; returns the reference tables' path.
    pub fn validate(&mut self, study_file: &Path) -> Result<Option<PathBuf>, KeyError> {
        let s = &self.solver;
        if !(s.lambda_max.is_finite() && s.lambda_max > 0.0) {
            return Err((
                "solver.lambda_max".into(),
                format!("{} must be finite and > 0", s.lambda_max),
            ));
        }
        if s.lambda_max > 1e4 {
            return Err((
                "solver.lambda_max".into(),
                "above 1e4: the mode count would be unreasonably large".into(),
            ));
        }
        if !(s.relative_tolerance > 0.0 && s.relative_tolerance < 1e-3) {
            return Err((
                "solver.relative_tolerance".into(),
                format!("{} must lie in (0, 1e-3)", s.relative_tolerance),
            ));
        }
        self.outputs
            .validate(study_file)
            .map_err(in_section("outputs"))
    }
}

/// Study kind `friction_law` (Fig. 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionLawSpec {
    /// `[study]`.
    pub study: StudyHeader,
    /// `[bench]`.
    pub bench: BenchRef,
    /// `[friction_curve]`.
    #[serde(default)]
    pub friction_curve: FrictionCurveSection,
    /// `[sweep]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSection>,
}

impl FrictionLawSpec {
    /// The sections besides `[study]`, `[bench]`, `[sweep]`.
    pub const SECTIONS: &'static [&'static str] = &["friction_curve"];

    /// Checks the values.
    pub fn validate(&mut self) -> Result<(), KeyError> {
        let c = &self.friction_curve;
        if !(c.eta_min.is_finite() && c.eta_max.is_finite() && c.eta_min < c.eta_max) {
            return Err((
                "friction_curve.eta_max".into(),
                format!(
                    "need finite eta_min < eta_max, got {} and {}",
                    c.eta_min, c.eta_max
                ),
            ));
        }
        if !(2..=1_000_000).contains(&c.points) {
            return Err((
                "friction_curve.points".into(),
                "must lie in 2..=1000000".into(),
            ));
        }
        Ok(())
    }
}

/// Study kind `lumped_frequency_fit` (Table 4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LumpedFrequencyFitSpec {
    /// `[study]`.
    pub study: StudyHeader,
    /// `[bench]`.
    pub bench: BenchRef,
    /// `[fit]`.
    #[serde(default)]
    pub fit: FrequencyFitSettings,
    /// `[outputs]`.
    #[serde(default)]
    pub outputs: FrequencyOutputs,
    /// `[sweep]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSection>,
}

impl LumpedFrequencyFitSpec {
    /// The sections besides `[study]`, `[bench]`, `[sweep]`.
    pub const SECTIONS: &'static [&'static str] = &["fit", "outputs"];

    /// Checks the values; returns the reference tables' path.
    pub fn validate(&mut self, study_file: &Path) -> Result<Option<PathBuf>, KeyError> {
        validate_fit(&self.fit).map_err(in_section("fit"))?;
        self.outputs
            .validate(study_file)
            .map_err(in_section("outputs"))
    }
}

/// Study kind `damping_fit` (Table 5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DampingFitSpec {
    /// `[study]`.
    pub study: StudyHeader,
    /// `[bench]`.
    pub bench: BenchRef,
    /// `[fit]`: the frequency fit of each chain.
    #[serde(default)]
    pub fit: FrequencyFitSettings,
    /// `[damping]`.
    #[serde(default)]
    pub damping: DampingSection,
    /// `[outputs]`.
    #[serde(default)]
    pub outputs: FrequencyOutputs,
    /// `[sweep]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSection>,
}

impl DampingFitSpec {
    /// The sections besides `[study]`, `[bench]`, `[sweep]`.
    pub const SECTIONS: &'static [&'static str] = &["fit", "damping", "outputs"];

    /// Checks the values; returns the reference tables' path.
    pub fn validate(&mut self, study_file: &Path) -> Result<Option<PathBuf>, KeyError> {
        validate_fit(&self.fit).map_err(in_section("fit"))?;
        let d = &self.damping;
        if d.n_dof.is_empty() || d.n_dof.iter().any(|n| !(3..=30).contains(n)) {
            return Err(("damping.n_dof".into(), "list chain sizes in 3..=30".into()));
        }
        for (key, v) in [
            ("epsilon_star", d.epsilon_star),
            ("record_s", d.record_s),
            ("sample_step_s", d.sample_step_s),
            ("target_lambda_max", d.target_lambda_max),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((
                    format!("damping.{key}"),
                    format!("{v} must be finite and > 0"),
                ));
            }
        }
        if d.sample_step_s > d.record_s / 10.0 {
            return Err((
                "damping.sample_step_s".into(),
                "needs at least 10 samples in the record".into(),
            ));
        }
        if d.record_s / d.sample_step_s > 1e6 {
            return Err((
                "damping.sample_step_s".into(),
                "more than 1e6 samples: choose a larger step".into(),
            ));
        }
        self.outputs
            .validate(study_file)
            .map_err(in_section("outputs"))
    }
}

/// Study kind `clamp_test` (Fig. 3, Fig. 4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClampTestSpec {
    /// `[study]`.
    pub study: StudyHeader,
    /// `[bench]`.
    pub bench: BenchRef,
    /// `[fit]`: the frequency fit of the fitted chains.
    #[serde(default)]
    pub fit: FrequencyFitSettings,
    /// `[clamp_test]`.
    #[serde(default)]
    pub clamp_test: ClampTestSection,
    /// `[sweep]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSection>,
}

impl ClampTestSpec {
    /// The sections besides `[study]`, `[bench]`, `[sweep]`.
    pub const SECTIONS: &'static [&'static str] = &["fit", "clamp_test"];

    /// Checks the values (the voltage table is resolved against the study file).
    pub fn validate(&mut self, study_file: &Path) -> Result<(), KeyError> {
        self.clamp_test
            .validate(study_file)
            .map_err(in_section("clamp_test"))
    }
}
