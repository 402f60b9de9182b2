//! Study kinds of inverse problem I: `synthetic_measurement` (a finer forward model plus seeded
//! noise writes a measurement file and its truth) and `estimate` (bench parameters from a
//! measurement file, with intervals).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::bench::Bench;
use crate::coupled::parameters::BenchParameter;
use crate::coupled::voltage::VoltageProgram;
use crate::coupled::{CoupledBench, ModalDamping};
use crate::error::{Error, InputError};
use crate::estimate::equation_error::equation_error_estimate;
use crate::estimate::uncertainty::{discrepancy_shift, gauss_newton_uncertainty};
use crate::estimate::{fit_output_error, NoiseLevels, OutputErrorProblem, Unknown};
use crate::input::{resolve_relative, TomlDocument};
use crate::measurement::Measurement;
use crate::record::{ColumnData, Table};
use crate::simulate::{
    simulate, Clamp, ClampMode, Experiment, InitialState, IntegrationStatus, IntegratorSettings,
};
use crate::study::bench_study::lumped_bench;
use crate::study::runner::{RecordItem, StudyOutput};
use crate::study::{ChainLayout, ClampModeName, LumpedDamping, Study, VoltageProgramSpec};

/// `[experiment]`: the protocol (what the bench was made to do).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSection {
    /// Constant armature voltage [V] (unless `voltage_program` is given).
    #[serde(default = "default_voltage")]
    pub voltage_v: f64,
    /// A voltage program instead.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub voltage_program: Option<VoltageProgramSpec>,
    /// Record length [s].
    #[serde(default = "default_t_end")]
    pub t_end_s: f64,
    /// Sample step [s] (synthetic data).
    #[serde(default = "default_sample")]
    pub sample_s: f64,
    /// Clamp of J1 [s]; none: free running.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clamp_start_s: Option<f64>,
    /// Clamp release [s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clamp_end_s: Option<f64>,
    /// Exact lock or penalty brake.
    #[serde(default)]
    pub clamp_mode: ClampModeName,
    /// Brake gain [N·m·s/rad].
    #[serde(default = "default_gain")]
    pub brake_gain_n_m_s_per_rad: f64,
}

fn default_voltage() -> f64 {
    4.0
}
fn default_t_end() -> f64 {
    3.0
}
fn default_sample() -> f64 {
    1e-3
}
fn default_gain() -> f64 {
    1000.0
}

impl ExperimentSection {
    /// The experiment.
    pub fn experiment(&self) -> Result<Experiment, String> {
        let voltage = match &self.voltage_program {
            Some(spec) => spec.build()?,
            None => VoltageProgram::constant(self.voltage_v),
        };
        let mode = match self.clamp_mode {
            ClampModeName::ExactLock => ClampMode::ExactLock,
            ClampModeName::PenaltyBrake => ClampMode::PenaltyBrake {
                gain_n_m_s_per_rad: self.brake_gain_n_m_s_per_rad,
            },
        };
        Ok(Experiment {
            voltage,
            t_end_s: self.t_end_s,
            sample_s: self.sample_s,
            clamp: self.clamp_start_s.map(|start_s| Clamp {
                start_s,
                end_s: self.clamp_end_s,
                mode,
            }),
            initial: InitialState::Rest,
            output_times_s: None,
        })
    }
}

/// Which forward operator, and how fine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OperatorKind {
    /// A lumped chain.
    Lumped,
    /// The modal model.
    Modal,
}

/// `[truth_model]` / `[estimator]`: a forward operator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelChoice {
    /// Lumped or modal.
    pub operator: OperatorKind,
    /// Chain size (lumped).
    #[serde(default = "default_n")]
    pub n_dof: usize,
    /// Chain layout (lumped).
    #[serde(default)]
    pub layout: ChainLayout,
    /// Chain damping (lumped).
    #[serde(default)]
    pub lumped_damping: LumpedDamping,
    /// Number of modes (modal).
    #[serde(default = "default_modes")]
    pub modal_modes: usize,
    /// Modal damping.
    #[serde(default)]
    pub modal_damping: ModalDamping,
    /// BDF relative tolerance.
    #[serde(default = "default_rtol")]
    pub rtol: f64,
}

fn default_n() -> usize {
    9
}
fn default_modes() -> usize {
    12
}
fn default_rtol() -> f64 {
    1e-7
}

impl ModelChoice {
    /// The forward model on `bench`.
    pub fn build(&self, bench: &Bench) -> Result<CoupledBench, Error> {
        Ok(match self.operator {
            OperatorKind::Lumped => {
                lumped_bench(
                    bench,
                    self.n_dof,
                    self.layout,
                    self.lumped_damping,
                    &Default::default(),
                )?
                .0
            }
            OperatorKind::Modal => {
                CoupledBench::modal(bench, self.modal_modes, self.modal_damping)?
            }
        })
    }

    /// The converged operator that measures this estimator's model discrepancy: the modal model
    /// with at least 24 modes (twice the estimator's if it is modal, at most 60), with the
    /// estimator's modal damping (absolute for a lumped estimator).
    pub fn discrepancy_reference(&self) -> ModelChoice {
        ModelChoice {
            operator: OperatorKind::Modal,
            modal_modes: match self.operator {
                OperatorKind::Lumped => 24,
                OperatorKind::Modal => (2 * self.modal_modes).clamp(24, 60),
            },
            modal_damping: match self.operator {
                OperatorKind::Lumped => ModalDamping::Absolute,
                OperatorKind::Modal => self.modal_damping,
            },
            ..self.clone()
        }
    }

    /// Integrator settings.
    pub fn settings(&self) -> IntegratorSettings {
        IntegratorSettings {
            rtol: self.rtol,
            atol: self.rtol * 1e-3,
            ..Default::default()
        }
    }

    fn validate(&self, doc: &TomlDocument, section: &str) -> Result<(), InputError> {
        if !(3..=200).contains(&self.n_dof) {
            return Err(doc.error(&format!("{section}.n_dof"), "must lie in 3..=200"));
        }
        if !(2..=60).contains(&self.modal_modes) {
            return Err(doc.error(&format!("{section}.modal_modes"), "must lie in 2..=60"));
        }
        if !(self.rtol > 0.0 && self.rtol < 1e-2) {
            return Err(doc.error(&format!("{section}.rtol"), "must lie in (0, 1e-2)"));
        }
        Ok(())
    }
}

/// `[noise]`: sensor noise (synthetic data) or misfit weights (estimation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSection {
    /// σ of the current [A].
    pub current_sigma_a: f64,
    /// σ of the drive speed [rad/s].
    pub drive_speed_sigma_rad_s: f64,
    /// Seed of the noise generator (synthetic data).
    #[serde(default)]
    pub seed: u64,
    /// Encoder resolution for the drive speed (counts per revolution of the gearbox output,
    /// speed from count differences over one sample); none: no quantization.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoder_counts_per_rev: Option<u32>,
    /// Channels written (synthetic data): any of `current_a`, `drive_speed_rad_s`.
    #[serde(default = "default_channels")]
    pub channels: Vec<String>,
}

fn default_channels() -> Vec<String> {
    vec!["current_a".into(), "drive_speed_rad_s".into()]
}

/// A rubbing contact in a study file (`[[truth_contact]]`): T_c = −T_c0 Ψ2(ω(x_c)/ω0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// x_c [m from the drive end], inside the shaft.
    pub position_m: f64,
    /// T_c0 [N·m].
    pub level_n_m: f64,
    /// Active from [s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub active_from_s: Option<f64>,
    /// Active until [s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub active_until_s: Option<f64>,
}

impl ContactSpec {
    /// The contact with the bench's friction law shape (ω0, α_s, λ_s of the bearings).
    pub fn contact(&self, bench: &Bench) -> crate::coupled::ContactFriction {
        crate::coupled::ContactFriction {
            position_m: self.position_m,
            law: bench.bearing_friction(self.level_n_m),
            active_from_s: self.active_from_s,
            active_until_s: self.active_until_s,
        }
    }
}

/// `[measurement]` of an estimation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasurementSection {
    /// The measurement file (CSV or Parquet), relative to the study file.
    pub file: PathBuf,
    /// Optional truth table (`parameter, value`) of synthetic data, for comparison only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<PathBuf>,
    /// Channels to fit (default: all present).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channels: Option<Vec<String>>,
}

/// One unknown in `[unknowns]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnknownSpec {
    /// Start value (SI).
    pub initial: f64,
    /// Lower bound (> 0).
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
}

/// `[estimation]`: solver settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimationSection {
    /// Levenberg–Marquardt iteration limit.
    #[serde(default = "default_iters")]
    pub max_iterations: u64,
    /// Rounds of the convex equation-error start (estimate, simulate, estimate …); 0: start
    /// from the initial values.
    #[serde(default = "default_rounds")]
    pub equation_error_rounds: usize,
}

fn default_iters() -> u64 {
    30
}
fn default_rounds() -> usize {
    2
}

impl Default for EstimationSection {
    fn default() -> Self {
        Self {
            max_iterations: default_iters(),
            equation_error_rounds: default_rounds(),
        }
    }
}

/// The sections of the inverse kinds, as they appear in a study file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct InverseSections {
    /// `[experiment]`.
    pub experiment: Option<ExperimentSection>,
    /// `[truth_model]`.
    pub truth_model: Option<ModelChoice>,
    /// `[estimator]`.
    pub estimator: Option<ModelChoice>,
    /// `[noise]`.
    pub noise: Option<NoiseSection>,
    /// `[measurement]`.
    pub measurement: Option<MeasurementSection>,
    /// `[unknowns]`.
    pub unknowns: Option<BTreeMap<String, UnknownSpec>>,
    /// `[estimation]`.
    pub estimation: Option<EstimationSection>,
    /// `[[truth_contact]]` (synthetic data).
    pub truth_contact: Option<Vec<ContactSpec>>,
    /// `[localization]`.
    pub localization: Option<LocalizationSection>,
}

/// `[localization]`: the contact search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LocalizationSection {
    /// Candidate positions of the convex screening, evenly spaced over the searched range.
    #[serde(default = "default_candidates")]
    pub candidates: usize,
    /// Searched range as fractions of l.
    #[serde(default = "default_range")]
    pub range: [f64; 2],
    /// Shortlisted starts of the gradient refinement.
    #[serde(default = "default_shortlist")]
    pub shortlist: usize,
    /// Upper bound of the contact level [N·m].
    #[serde(default = "default_level_max")]
    pub level_max_n_m: f64,
    /// Points of the misfit profile over x_c (each a small nonlinear refit).
    #[serde(default = "default_profile_points")]
    pub profile_points: usize,
    /// Local minima within this much of the best (½χ² units, residual variance scaled) are
    /// reported as alternative positions.
    #[serde(default = "default_margin")]
    pub misfit_margin: f64,
    /// Levenberg–Marquardt steps (level and nuisance refitted) at each profile point.
    #[serde(default = "default_profile_iterations")]
    pub profile_iterations: u64,
    /// A contact-free measurement of the same protocol (the bench before it rubs), relative to
    /// the study file: every nuisance unknown is first fitted to it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration_measurement: Option<PathBuf>,
    /// The nuisance unknowns that the calibration fixes for the localization (their calibration
    /// uncertainty is carried into the contact's intervals as a consider covariance). In the
    /// segment between J2 and J1 the contact and the two rotor bearings act alike on what the
    /// motor sees, so these are the rotor bearing levels.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub calibrated: Vec<String>,
    /// Levenberg–Marquardt steps of each refinement with x_c held at its start.
    #[serde(default = "default_held_iterations")]
    pub held_iterations: u64,
    /// Levenberg–Marquardt steps of each refinement with everything free.
    #[serde(default = "default_free_iterations")]
    pub free_iterations: u64,
}

fn default_held_iterations() -> u64 {
    4
}
fn default_free_iterations() -> u64 {
    12
}

fn default_profile_iterations() -> u64 {
    2
}

fn default_candidates() -> usize {
    24
}
fn default_range() -> [f64; 2] {
    [0.03, 0.97]
}
fn default_shortlist() -> usize {
    3
}
fn default_level_max() -> f64 {
    0.5
}
fn default_profile_points() -> usize {
    12
}
fn default_margin() -> f64 {
    10.0
}

impl Default for LocalizationSection {
    fn default() -> Self {
        Self {
            candidates: default_candidates(),
            range: default_range(),
            shortlist: default_shortlist(),
            level_max_n_m: default_level_max(),
            profile_points: default_profile_points(),
            misfit_margin: default_margin(),
            profile_iterations: default_profile_iterations(),
            calibration_measurement: None,
            calibrated: Vec::new(),
            held_iterations: default_held_iterations(),
            free_iterations: default_free_iterations(),
        }
    }
}

/// The protocol fields shared by `[experiment]` and `[clamp_test]`, borrowed for one set of checks.
pub struct ProtocolFields<'a> {
    /// Constant voltage [V] (if no program).
    pub voltage_v: f64,
    /// Record length [s].
    pub t_end_s: f64,
    /// Sample interval [s].
    pub sample_s: f64,
    /// Clamp start [s].
    pub clamp_start_s: Option<f64>,
    /// Clamp release [s].
    pub clamp_end_s: Option<f64>,
    /// Penalty-brake gain [N·m·s/rad].
    pub brake_gain_n_m_s_per_rad: f64,
    /// Voltage program (a table file is resolved against the study file in place).
    pub voltage_program: &'a mut Option<VoltageProgramSpec>,
}

/// Checks the protocol of a section (`experiment` or `clamp_test`); errors name
/// `<section>.<key>`.
pub fn validate_protocol(
    p: ProtocolFields<'_>,
    section: &str,
    doc: &TomlDocument,
    path: &Path,
) -> Result<(), InputError> {
    let key = |k: &str| format!("{section}.{k}");
    for (k, v) in [("t_end_s", p.t_end_s), ("sample_s", p.sample_s)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(doc.error(&key(k), format!("{v} must be finite and > 0")));
        }
    }
    if !p.voltage_v.is_finite() {
        return Err(doc.error(&key("voltage_v"), "must be finite"));
    }
    if p.t_end_s / p.sample_s > 1e7 {
        return Err(doc.error(
            &key("sample_s"),
            "more than 1e7 samples: choose a larger step",
        ));
    }
    if let Some(t) = p.clamp_start_s {
        if !(t.is_finite() && t >= 0.0 && t < p.t_end_s) {
            return Err(doc.error(
                &key("clamp_start_s"),
                format!("{t} must lie in [0, t_end_s)"),
            ));
        }
    }
    if let Some(t) = p.clamp_end_s {
        let start = p.clamp_start_s.unwrap_or(f64::INFINITY);
        if !(t.is_finite() && t > start) {
            return Err(doc.error(
                &key("clamp_end_s"),
                format!("{t} must be finite and after clamp_start_s ({start})"),
            ));
        }
    }
    if !(p.brake_gain_n_m_s_per_rad.is_finite() && p.brake_gain_n_m_s_per_rad > 0.0) {
        return Err(doc.error(
            &key("brake_gain_n_m_s_per_rad"),
            format!("{} must be finite and > 0", p.brake_gain_n_m_s_per_rad),
        ));
    }
    if let Some(spec) = p.voltage_program {
        if let VoltageProgramSpec::Table { file } = spec {
            let resolved = path.parent().unwrap_or(Path::new(".")).join(&*file);
            if !resolved.is_file() {
                return Err(doc.error(
                    &key("voltage_program.file"),
                    format!("{} does not exist", resolved.display()),
                ));
            }
            *file = resolved;
        }
        spec.build()
            .map_err(|e| doc.error(&key("voltage_program"), e.to_string()))?;
    }
    Ok(())
}

/// Validates the experiment section (shared by the inverse-problem kinds).
pub fn validate_experiment(
    e: &mut ExperimentSection,
    doc: &TomlDocument,
    path: &Path,
) -> Result<(), InputError> {
    validate_protocol(
        ProtocolFields {
            voltage_v: e.voltage_v,
            t_end_s: e.t_end_s,
            sample_s: e.sample_s,
            clamp_start_s: e.clamp_start_s,
            clamp_end_s: e.clamp_end_s,
            brake_gain_n_m_s_per_rad: e.brake_gain_n_m_s_per_rad,
            voltage_program: &mut e.voltage_program,
        },
        "experiment",
        doc,
        path,
    )
}

/// Validates the sections of `synthetic_measurement`.
pub fn validate_synthetic(
    s: &mut InverseSections,
    doc: &TomlDocument,
    path: &Path,
) -> Result<(), InputError> {
    let e = s.experiment.get_or_insert_with(|| ExperimentSection {
        voltage_v: default_voltage(),
        voltage_program: None,
        t_end_s: default_t_end(),
        sample_s: default_sample(),
        clamp_start_s: None,
        clamp_end_s: None,
        clamp_mode: ClampModeName::default(),
        brake_gain_n_m_s_per_rad: default_gain(),
    });
    validate_experiment(e, doc, path)?;
    let m = s.truth_model.as_ref().ok_or_else(|| {
        doc.error(
            "truth_model",
            "missing section [truth_model] (the finer forward model)",
        )
    })?;
    m.validate(doc, "truth_model")?;
    let noise = s
        .noise
        .as_ref()
        .ok_or_else(|| doc.error("noise", "missing section [noise]"))?;
    validate_noise(noise, doc)?;
    for c in &noise.channels {
        if c != "current_a" && c != "drive_speed_rad_s" {
            return Err(doc.error(
                "noise.channels",
                format!("unknown channel `{c}`: use current_a, drive_speed_rad_s"),
            ));
        }
    }
    if noise.channels.is_empty() {
        return Err(doc.error("noise.channels", "write at least one channel"));
    }
    Ok(())
}

/// Validates `[[truth_contact]]` against the shaft length.
pub fn validate_contacts(
    contacts: &[ContactSpec],
    shaft_length_m: f64,
    doc: &TomlDocument,
) -> Result<(), InputError> {
    if contacts.len() > crate::coupled::parameters::MAX_CONTACTS {
        return Err(doc.error("truth_contact", "at most 4 contacts"));
    }
    for c in contacts {
        if !(c.position_m.is_finite() && c.position_m > 0.0 && c.position_m < shaft_length_m) {
            return Err(doc.error(
                "truth_contact",
                format!(
                    "position_m = {} must lie inside the shaft (0, {shaft_length_m}) m",
                    c.position_m
                ),
            ));
        }
        if !(c.level_n_m.is_finite() && c.level_n_m >= 0.0) {
            return Err(doc.error(
                "truth_contact",
                format!("level_n_m = {} must be finite and >= 0", c.level_n_m),
            ));
        }
    }
    Ok(())
}

fn validate_noise(noise: &NoiseSection, doc: &TomlDocument) -> Result<(), InputError> {
    for (key, v) in [
        ("current_sigma_a", noise.current_sigma_a),
        ("drive_speed_sigma_rad_s", noise.drive_speed_sigma_rad_s),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(doc.error(
                &format!("noise.{key}"),
                format!("{v} must be finite and >= 0"),
            ));
        }
    }
    if noise.encoder_counts_per_rev == Some(0) {
        return Err(doc.error("noise.encoder_counts_per_rev", "must be > 0"));
    }
    Ok(())
}

/// Validates the sections of `estimate` (and reads the measurement file, so that a bad file is
/// reported before anything runs).
pub fn validate_estimate(
    s: &mut InverseSections,
    doc: &TomlDocument,
    path: &Path,
) -> Result<(), InputError> {
    validate_estimation_sections(s, doc, path, false)
}

/// Validates the sections of `contact_localization` (the unknowns are the nuisance parameters
/// and may be empty).
pub fn validate_localization(
    s: &mut InverseSections,
    doc: &TomlDocument,
    path: &Path,
) -> Result<(), InputError> {
    validate_estimation_sections(s, doc, path, true)?;
    let l = s.localization.get_or_insert_with(Default::default);
    if !(4..=200).contains(&l.candidates) {
        return Err(doc.error("localization.candidates", "must lie in 4..=200"));
    }
    if !(l.range[0] > 0.0 && l.range[0] < l.range[1] && l.range[1] < 1.0) {
        return Err(doc.error(
            "localization.range",
            "need 0 < range[0] < range[1] < 1 (fractions of l)",
        ));
    }
    if !(1..=10).contains(&l.shortlist) {
        return Err(doc.error("localization.shortlist", "must lie in 1..=10"));
    }
    if !(l.level_max_n_m.is_finite() && l.level_max_n_m > 0.0) {
        return Err(doc.error("localization.level_max_n_m", "must be finite and > 0"));
    }
    if !(2..=200).contains(&l.profile_points) {
        return Err(doc.error("localization.profile_points", "must lie in 2..=200"));
    }
    if !(l.misfit_margin.is_finite() && l.misfit_margin >= 0.0) {
        return Err(doc.error("localization.misfit_margin", "must be finite and >= 0"));
    }
    if let Some(c) = &l.calibration_measurement {
        let file = resolve_relative(path, &c.to_string_lossy());
        if !file.is_file() {
            return Err(doc.error(
                "localization.calibration_measurement",
                format!("{} does not exist", file.display()),
            ));
        }
        Measurement::read(&file)
            .map_err(|e| doc.error("localization.calibration_measurement", e.to_string()))?;
        l.calibration_measurement = Some(file);
    }
    if !l.calibrated.is_empty() && l.calibration_measurement.is_none() {
        return Err(doc.error(
            "localization.calibrated",
            "needs `calibration_measurement`, the contact-free run they are fitted to",
        ));
    }
    for name in &l.calibrated {
        if !s.unknowns.as_ref().is_some_and(|u| u.contains_key(name)) {
            return Err(doc.error(
                "localization.calibrated",
                format!("`{name}` is not one of the [unknowns]"),
            ));
        }
    }
    if let Some(u) = &s.unknowns {
        if let Some(name) = u.keys().find(|n| n.starts_with("contact")) {
            return Err(doc.error(
                &format!("unknowns.{name}"),
                "the contact is what the localization estimates; list only nuisance parameters here",
            ));
        }
    }
    Ok(())
}

fn validate_estimation_sections(
    s: &mut InverseSections,
    doc: &TomlDocument,
    path: &Path,
    allow_no_unknowns: bool,
) -> Result<(), InputError> {
    let e = s.experiment.as_mut().ok_or_else(|| {
        doc.error(
            "experiment",
            "missing section [experiment] (the protocol the data came from)",
        )
    })?;
    validate_experiment(e, doc, path)?;
    let m = s.estimator.as_ref().ok_or_else(|| {
        doc.error(
            "estimator",
            "missing section [estimator] (the forward model to estimate with)",
        )
    })?;
    m.validate(doc, "estimator")?;
    let noise = s
        .noise
        .as_ref()
        .ok_or_else(|| doc.error("noise", "missing section [noise] (the misfit weights)"))?;
    validate_noise(noise, doc)?;
    if noise.current_sigma_a <= 0.0 || noise.drive_speed_sigma_rad_s <= 0.0 {
        return Err(doc.error("noise", "the misfit weights 1/sigma need sigma > 0"));
    }
    if let Some(truth) = &s.truth_model {
        // the data are generated in the run (a sweep over truths and noise seeds)
        truth.validate(doc, "truth_model")?;
        if s.measurement.is_some() {
            return Err(doc.error(
                "measurement",
                "give either [measurement] (data from a file) or [truth_model] (data generated in the run), not both",
            ));
        }
    } else {
        let meas = s.measurement.as_mut().ok_or_else(|| {
            doc.error(
                "measurement",
                "missing section [measurement] with `file = \"...\"`",
            )
        })?;
        let file = resolve_relative(path, &meas.file.to_string_lossy());
        if !file.is_file() {
            return Err(doc.error(
                "measurement.file",
                format!("{} does not exist", file.display()),
            ));
        }
        Measurement::read(&file).map_err(|e| doc.error("measurement.file", e.to_string()))?;
        meas.file = file;
        if let Some(t) = &meas.truth {
            let p = resolve_relative(path, &t.to_string_lossy());
            if !p.is_file() {
                return Err(doc.error(
                    "measurement.truth",
                    format!("{} does not exist", p.display()),
                ));
            }
            meas.truth = Some(p);
        }
        if let Some(ch) = &meas.channels {
            for c in ch {
                if c != "current_a" && c != "drive_speed_rad_s" {
                    return Err(doc.error("measurement.channels", format!("unknown channel `{c}`")));
                }
            }
        }
    }
    let unknowns = s.unknowns.as_ref().ok_or_else(|| {
        doc.error(
            "unknowns",
            "missing section [unknowns]: name at least one parameter",
        )
    })?;
    if unknowns.is_empty() && !allow_no_unknowns {
        return Err(doc.error("unknowns", "name at least one parameter"));
    }
    for (name, u) in unknowns {
        let key = format!("unknowns.{name}");
        if BenchParameter::from_name(name).is_none() {
            let known: Vec<&str> = BenchParameter::ALL.iter().map(|p| p.name()).collect();
            return Err(doc.error(
                &key,
                format!("unknown parameter; estimable: {}", known.join(", ")),
            ));
        }
        if !(u.lower.is_finite()
            && u.upper.is_finite()
            && u.initial.is_finite()
            && u.lower > 0.0
            && u.lower <= u.initial
            && u.initial <= u.upper)
        {
            return Err(doc.error(
                &key,
                format!(
                    "need 0 < lower <= initial <= upper (finite), got {} <= {} <= {}",
                    u.lower, u.initial, u.upper
                ),
            ));
        }
    }
    s.estimation.get_or_insert_with(Default::default);
    Ok(())
}

/// Runs `synthetic_measurement`.
pub fn synthetic_measurement(study: &Study, s: &InverseSections) -> Result<StudyOutput, Error> {
    let (measurement, truth, mut out) = synthesize(study, s)?;
    out.tables.insert(0, measurement.to_table("measurement"));
    out.tables.insert(1, truth_table(&truth));
    Ok(out)
}

/// The truth table (`parameter, unit, value`).
fn truth_table(truth: &[(String, String, f64)]) -> Table {
    Table::new("truth")
        .with(
            "parameter",
            ColumnData::Str(truth.iter().map(|t| t.0.clone()).collect()),
        )
        .with(
            "unit",
            ColumnData::Str(truth.iter().map(|t| t.1.clone()).collect()),
        )
        .with(
            "value",
            ColumnData::F64(truth.iter().map(|t| t.2).collect()),
        )
}

/// Synthetic data from `[truth_model]`, `[[truth_contact]]` and `[noise]` (with its seed): the
/// measurement, the truth (parameter, unit, value) and the notes, counters and recording.
fn synthesize(
    study: &Study,
    s: &InverseSections,
) -> Result<(Measurement, Vec<(String, String, f64)>, StudyOutput), Error> {
    let exp_section = s.experiment.as_ref().expect("validated");
    let choice = s.truth_model.as_ref().expect("validated");
    let noise = s.noise.as_ref().expect("validated");
    let experiment = exp_section.experiment().map_err(Error::Run)?;
    let mut model = choice.build(&study.bench)?;
    for (k, c) in s.truth_contact.iter().flatten().enumerate() {
        model.add_contact(format!("contact{}", k + 1), c.contact(&study.bench));
    }
    let traj = simulate(&model, &experiment, choice.settings());
    let mut out = StudyOutput::default();
    for (k, v) in traj.counters.named() {
        out.counters.insert(format!("truth_{k}"), v);
    }
    if let IntegrationStatus::Failed { time_s, reason } = &traj.status {
        return Err(Error::Run(format!(
            "the truth model failed at t = {time_s} s: {reason}"
        )));
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(noise.seed);
    let n = model.n_coordinates();
    let ic = model.current_index();
    let normal =
        |s: f64| Normal::new(0.0, s.max(0.0)).map_err(|e| Error::Run(format!("noise: {e}")));
    let (ni, nw) = (
        normal(noise.current_sigma_a)?,
        normal(noise.drive_speed_sigma_rad_s)?,
    );
    let current: Vec<f64> = traj
        .states
        .iter()
        .map(|y| y[ic] + ni.sample(&mut rng))
        .collect();
    let speed_true: Vec<f64> = traj
        .states
        .iter()
        .map(|y| model.drive.dot(&y[n..2 * n]))
        .collect();
    let speed: Vec<f64> = match noise.encoder_counts_per_rev {
        // an encoder counts the drive angle; speed = Δcounts / Δt, then the sensor noise
        Some(cpr) => {
            let q = 2.0 * std::f64::consts::PI / cpr as f64;
            let angle: Vec<f64> = traj
                .states
                .iter()
                .map(|y| model.drive.dot(&y[..n]))
                .collect();
            (0..angle.len())
                .map(|k| {
                    let k0 = k.saturating_sub(1);
                    let dt = (traj.times_s[k] - traj.times_s[k0]).max(1e-300);
                    let counts = (angle[k] / q).floor() - (angle[k0] / q).floor();
                    let w = if k == 0 { 0.0 } else { counts * q / dt };
                    w + nw.sample(&mut rng)
                })
                .collect()
        }
        None => speed_true.iter().map(|w| w + nw.sample(&mut rng)).collect(),
    };
    let want = |c: &str| noise.channels.iter().any(|x| x == c);
    let measurement = Measurement {
        file: PathBuf::from("measurement.csv"),
        time_s: traj.times_s.clone(),
        voltage_v: traj.voltages_v.clone(),
        current_a: want("current_a").then_some(current.clone()),
        drive_speed_rad_s: want("drive_speed_rad_s").then_some(speed.clone()),
    };
    let mut truth: Vec<(String, String, f64)> = BenchParameter::ALL
        .iter()
        .map(|p| (p.name().to_string(), p.unit().to_string(), p.get(&model)))
        .collect();
    for k in 0..model.contacts().len() {
        for p in [
            BenchParameter::ContactPositionM(k),
            BenchParameter::ContactLevelNm(k),
        ] {
            truth.push((p.name().to_string(), p.unit().to_string(), p.get(&model)));
        }
    }
    out.notes.push(format!(
        "truth model {} ({} states), noise seed {}, sigma_i = {} A, sigma_w = {} rad/s; truth: {}",
        model.label,
        model.n_states(),
        noise.seed,
        noise.current_sigma_a,
        noise.drive_speed_sigma_rad_s,
        truth
            .iter()
            .map(|t| format!("{} = {}", t.0, t.2))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    for (entity, values) in [
        ("current_a", &current),
        ("drive_speed_rad_s", &speed),
        ("voltage_v", &traj.voltages_v),
    ] {
        out.record.push(RecordItem::SeriesByTime {
            entity: format!("measurement/{entity}"),
            timeline: "time".into(),
            times_s: traj.times_s.clone(),
            values: values.clone(),
        });
    }
    Ok((measurement, truth, out))
}

/// Reads a `truth` table (CSV or Parquet with columns `parameter, value`).
fn read_truth(path: &Path) -> Result<BTreeMap<String, f64>, Error> {
    use polars::prelude::*;
    let frame = if path.extension().is_some_and(|e| e == "parquet") {
        crate::record::table::read_parquet(path)
    } else {
        CsvReadOptions::default()
            .with_has_header(true)
            .try_into_reader_with_file_path(Some(path.to_path_buf()))
            .and_then(|r| r.finish())
    }
    .map_err(|e| Error::Run(format!("{}: {e}", path.display())))?;
    let names = frame
        .column("parameter")
        .and_then(|c| c.str().cloned())
        .map_err(|e| Error::Run(format!("{}: {e}", path.display())))?;
    let values = frame
        .column("value")
        .and_then(|c| c.cast(&DataType::Float64))
        .map_err(|e| Error::Run(format!("{}: {e}", path.display())))?;
    let values = values.f64().map_err(|e| Error::Run(e.to_string()))?.clone();
    Ok((0..frame.height())
        .filter_map(|i| Some((names.get(i)?.to_string(), values.get(i)?)))
        .collect())
}

/// Runs `estimate`.
pub fn estimate(study: &Study, s: &InverseSections) -> Result<StudyOutput, Error> {
    let started = std::time::Instant::now();
    let spinner = crate::progress::spinner(&format!("{}: estimation", study.name));
    let exp_section = s.experiment.as_ref().expect("validated");
    let choice = s.estimator.as_ref().expect("validated");
    let noise = s.noise.as_ref().expect("validated");
    let meas_section = s.measurement.as_ref().expect("validated");
    let estimation = s.estimation.clone().unwrap_or_default();
    let mut measurement =
        Measurement::read(&meas_section.file).map_err(|e| Error::Run(e.to_string()))?;
    if let Some(ch) = &meas_section.channels {
        if !ch.iter().any(|c| c == "current_a") {
            measurement.current_a = None;
        }
        if !ch.iter().any(|c| c == "drive_speed_rad_s") {
            measurement.drive_speed_rad_s = None;
        }
        if measurement.current_a.is_none() && measurement.drive_speed_rad_s.is_none() {
            return Err(Error::Run("no channel left to fit".into()));
        }
    }
    let truth = match &meas_section.truth {
        Some(p) => Some(read_truth(p)?),
        None => None,
    };
    let experiment = exp_section.experiment().map_err(Error::Run)?;
    let model = choice.build(&study.bench)?;
    let unknowns: Vec<Unknown> = s
        .unknowns
        .as_ref()
        .expect("validated")
        .iter()
        .map(|(name, u)| Unknown {
            parameter: BenchParameter::from_name(name).expect("validated"),
            initial: u.initial,
            lower: u.lower,
            upper: u.upper,
        })
        .collect();
    let problem = OutputErrorProblem::new(
        model.clone(),
        experiment,
        measurement,
        unknowns.clone(),
        NoiseLevels {
            current_a: noise.current_sigma_a,
            drive_speed_rad_s: noise.drive_speed_sigma_rad_s,
        },
        choice.settings(),
    );
    let mut out = StudyOutput::default();
    // convex start, alternating with simulations at the current estimate
    let mut start: Vec<f64> = unknowns.iter().map(|u| u.initial).collect();
    for round in 0..estimation.equation_error_rounds {
        let (p, status) = equation_error_estimate(&problem, &start);
        out.notes.push(format!(
            "equation-error round {}: {} ({status})",
            round + 1,
            unknowns
                .iter()
                .zip(&p)
                .map(|(u, v)| format!("{} = {v:.6}", u.parameter.name()))
                .collect::<Vec<_>>()
                .join(", ")
        ));
        start = p;
    }
    let convex_start = start.clone();
    let result = fit_output_error(&problem, &start, estimation.max_iterations);
    let theta = problem.encode(&result.estimate);
    let (r, jac) = problem.residuals_and_jacobian(&theta);
    let lengths: Vec<usize> = problem
        .channels
        .iter()
        .map(|_| problem.measurement.len())
        .collect();
    let unc = gauss_newton_uncertainty(&r, &jac, &lengths);
    // model discrepancy: the same parameters on a converged reference operator (the modal model
    // with 24 modes, or twice the estimator's modes), whose prediction difference is mapped to
    // the parameter shift it would cause
    let reference_choice = choice.discrepancy_reference();
    let reference = reference_choice.build(&study.bench)?;
    let reference_problem = problem.with_model(reference);
    let r_ref = reference_problem.residuals(&theta);
    let delta: Vec<f64> = r_ref.iter().zip(&r).map(|(a, b)| a - b).collect();
    let shift = discrepancy_shift(&jac, &delta);
    let elapsed = started.elapsed().as_secs_f64();
    out.counters.insert(
        "forward_solves_with_sensitivities".into(),
        result.forward_solves as u64 + 1,
    );
    out.counters.insert(
        "equation_error_simulations".into(),
        estimation.equation_error_rounds as u64,
    );
    out.counters.insert(
        "lm_iterations".into(),
        result.iterations.len().saturating_sub(1) as u64,
    );
    out.notes.push(format!(
        "output-error fit: {} ({} iterations, {} forward solves with sensitivities, {} without) in {elapsed:.2} s; residual RMS {:.2} (whitened: 1 = sensor noise only), HAC bandwidths {:?} samples, condition number of JᵀJ {:.2e}",
        result.termination,
        result.iterations.len().saturating_sub(1),
        result.forward_solves,
        result.plain_solves,
        unc.residual_rms,
        unc.bandwidths,
        unc.condition_number
    ));
    if !result.converged {
        out.failures.push(format!(
            "the output-error fit did not converge: {} after {} iterations (cost {:.6e}, gradient norm {:.3e})",
            result.termination,
            result.iterations.len().saturating_sub(1),
            result.cost,
            result.iterations.last().map_or(f64::NAN, |i| i.gradient_norm)
        ));
    }
    for dir in &unc.unidentifiable_directions {
        let combo: Vec<String> = unknowns
            .iter()
            .zip(dir)
            .filter(|(_, w)| w.abs() > 0.05)
            .map(|(u, w)| format!("{w:+.3} ln {}", u.parameter.symbol()))
            .collect();
        out.failures.push(format!(
            "not identifiable from these signals: the Fisher information is singular along {} (condition number {:.3e}; the data fix only the combinations orthogonal to it; the reported values along it are the start's)",
            combo.join(" "),
            unc.condition_number
        ));
    }
    let p = unknowns.len();
    // |correlation| > 0.999: only a combination of the two is determined, so neither is
    // reported as identified on its own
    let mut confounded = vec![false; p];
    for a in 0..p {
        for b in a + 1..p {
            let c = unc.correlation[a][b];
            let (na, nb) = (unknowns[a].parameter.name(), unknowns[b].parameter.name());
            if c.abs() > 0.999 {
                confounded[a] = true;
                confounded[b] = true;
                out.warnings.push(format!(
                    "not identifiable from these signals: {na} and {nb} are correlated at {c:+.5}; only a combination of them is determined"
                ));
            } else if c.abs() > 0.99 {
                out.warnings.push(format!(
                    "{na} and {nb} are correlated at {c:+.4}: nearly not separable from these signals"
                ));
            }
        }
    }
    // tables
    let est = &result.estimate;
    let z = 1.959_963_984_540_054;
    let mut rows = EstimateRows::default();
    for (q, u) in unknowns.iter().enumerate() {
        // reported: HAC (noise and correlated misfit) and the model discrepancy in quadrature
        let s_theta = unc.honest_std[q].hypot(shift[q]);
        let singular = unc
            .unidentifiable_directions
            .iter()
            .any(|d| d[q].abs() > 0.05);
        let unidentifiable = singular || confounded[q];
        let (lo, hi, std) = if singular {
            (f64::NAN, f64::NAN, f64::NAN)
        } else {
            (
                est[q] * (-z * s_theta).exp(),
                est[q] * (z * s_theta).exp(),
                est[q] * s_theta,
            )
        };
        rows.parameter.push(u.parameter.name().to_string());
        rows.symbol.push(u.parameter.symbol().to_string());
        rows.unit.push(u.parameter.unit().to_string());
        rows.estimate.push(est[q]);
        rows.std.push(std);
        rows.lo.push(lo);
        rows.hi.push(hi);
        rows.nominal_std.push(est[q] * unc.nominal_std[q]);
        rows.residual_std.push(est[q] * unc.residual_std[q]);
        rows.hac_std.push(est[q] * unc.honest_std[q]);
        rows.discrepancy.push(est[q] * shift[q]);
        rows.initial.push(u.initial);
        rows.convex.push(convex_start[q]);
        rows.truth.push(
            truth
                .as_ref()
                .and_then(|t| t.get(u.parameter.name()).copied()),
        );
        rows.identifiable.push(!unidentifiable);
    }
    out.tables.push(rows.table());
    // iterations
    let mut it = Table::new("iterations")
        .with(
            "iteration",
            ColumnData::I64(
                result
                    .iterations
                    .iter()
                    .map(|i| i.iteration as i64)
                    .collect(),
            ),
        )
        .with(
            "cost",
            ColumnData::F64(result.iterations.iter().map(|i| i.cost).collect()),
        )
        .with(
            "gradient_norm",
            ColumnData::F64(result.iterations.iter().map(|i| i.gradient_norm).collect()),
        );
    for (q, u) in unknowns.iter().enumerate() {
        it = it.with(
            u.parameter.name(),
            ColumnData::F64(result.iterations.iter().map(|i| i.parameters[q]).collect()),
        );
        out.record.push(RecordItem::SeriesByIndex {
            entity: format!("iterates/{}", u.parameter.name()),
            timeline: "iteration".into(),
            index: result
                .iterations
                .iter()
                .map(|i| i.iteration as i64)
                .collect(),
            values: result.iterations.iter().map(|i| i.parameters[q]).collect(),
        });
    }
    out.record.push(RecordItem::SeriesByIndex {
        entity: "iterates/cost".into(),
        timeline: "iteration".into(),
        index: result
            .iterations
            .iter()
            .map(|i| i.iteration as i64)
            .collect(),
        values: result.iterations.iter().map(|i| i.cost).collect(),
    });
    out.tables.push(it);
    // residuals and predictions
    let pred = problem.predict(est);
    let m = problem.measurement.len();
    let (mut ch, mut tt, mut meas_v, mut pred_v, mut res_v) =
        (vec![], vec![], vec![], vec![], vec![]);
    for (ci, c) in problem.channels.iter().enumerate() {
        let measured = problem.measured(*c).to_vec();
        for k in 0..m {
            ch.push(c.name().to_string());
            tt.push(problem.measurement.time_s[k]);
            meas_v.push(measured[k]);
            pred_v.push(pred.signals[ci][k]);
            res_v.push(pred.signals[ci][k] - measured[k]);
        }
        for (what, values) in [
            ("measured", measured.clone()),
            ("predicted", pred.signals[ci].clone()),
        ] {
            out.record.push(RecordItem::SeriesByTime {
                entity: format!("signals/{}/{what}", c.name()),
                timeline: "time".into(),
                times_s: problem.measurement.time_s.clone(),
                values,
            });
        }
        out.record.push(RecordItem::SeriesByTime {
            entity: format!("residuals/{}", c.name()),
            timeline: "time".into(),
            times_s: problem.measurement.time_s.clone(),
            values: (0..m).map(|k| pred.signals[ci][k] - measured[k]).collect(),
        });
    }
    out.tables.push(
        Table::new("residuals")
            .with("channel", ColumnData::Str(ch))
            .with("time_s", ColumnData::F64(tt))
            .with("measured", ColumnData::F64(meas_v))
            .with("predicted", ColumnData::F64(pred_v))
            .with("residual", ColumnData::F64(res_v)),
    );
    spinner.finish_and_clear();
    Ok(out)
}

#[derive(Default)]
struct EstimateRows {
    parameter: Vec<String>,
    symbol: Vec<String>,
    unit: Vec<String>,
    estimate: Vec<f64>,
    std: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    nominal_std: Vec<f64>,
    residual_std: Vec<f64>,
    hac_std: Vec<f64>,
    discrepancy: Vec<f64>,
    initial: Vec<f64>,
    convex: Vec<f64>,
    truth: Vec<Option<f64>>,
    identifiable: Vec<bool>,
}

impl EstimateRows {
    fn table(self) -> Table {
        Table::new("estimates")
            .with("parameter", ColumnData::Str(self.parameter))
            .with("symbol", ColumnData::Str(self.symbol))
            .with("unit", ColumnData::Str(self.unit))
            .with("estimate", ColumnData::F64(self.estimate))
            .with("std", ColumnData::F64(self.std))
            .with("ci95_low", ColumnData::F64(self.lo))
            .with("ci95_high", ColumnData::F64(self.hi))
            .with("std_nominal_noise", ColumnData::F64(self.nominal_std))
            .with("std_residual_white", ColumnData::F64(self.residual_std))
            .with("std_hac", ColumnData::F64(self.hac_std))
            .with("model_discrepancy_shift", ColumnData::F64(self.discrepancy))
            .with("initial", ColumnData::F64(self.initial))
            .with("convex_start", ColumnData::F64(self.convex))
            .with("truth", ColumnData::OptF64(self.truth))
            .with("identifiable", ColumnData::Bool(self.identifiable))
    }
}

/// Runs `contact_localization`: screening, refinement from the shortlist, profile, intervals.
pub fn contact_localization(study: &Study, s: &InverseSections) -> Result<StudyOutput, Error> {
    use crate::estimate::contact::{
        contact_at, fit_at_position, local_minima, refine_contact, screen, Refinement,
    };
    use crate::estimate::OutputErrorResult;
    use rayon::prelude::*;
    let started = std::time::Instant::now();
    let exp_section = s.experiment.as_ref().expect("validated");
    let choice = s.estimator.as_ref().expect("validated");
    let noise = s.noise.as_ref().expect("validated");
    let loc = s.localization.clone().unwrap_or_default();
    let (measurement, truth, synthetic) = match &s.measurement {
        Some(meas_section) => (
            Measurement::read(&meas_section.file).map_err(|e| Error::Run(e.to_string()))?,
            match &meas_section.truth {
                Some(p) => Some(read_truth(p)?),
                None => None,
            },
            None,
        ),
        None => {
            let (m, truth, synthetic) = synthesize(study, s)?;
            let map: BTreeMap<String, f64> = truth.iter().map(|t| (t.0.clone(), t.2)).collect();
            (m, Some(map), Some((truth, synthetic)))
        }
    };
    let experiment = exp_section.experiment().map_err(Error::Run)?;
    let model = choice.build(&study.bench)?;
    let l = model.shaft_length_m;
    let template = study.bench.bearing_friction(0.0);
    let nuisance: Vec<Unknown> = s
        .unknowns
        .as_ref()
        .map(|u| {
            u.iter()
                .map(|(name, u)| Unknown {
                    parameter: BenchParameter::from_name(name).expect("validated"),
                    initial: u.initial,
                    lower: u.lower,
                    upper: u.upper,
                })
                .collect()
        })
        .unwrap_or_default();
    let noise_levels = NoiseLevels {
        current_a: noise.current_sigma_a,
        drive_speed_rad_s: noise.drive_speed_sigma_rad_s,
    };
    let spinner = crate::progress::spinner(&format!("{}: localization", study.name));
    let mut out = StudyOutput::default();
    if let Some((truth, synthetic)) = synthetic {
        out.tables.push(measurement.to_table("measurement"));
        out.tables.push(truth_table(&truth));
        out.notes.extend(synthetic.notes);
        out.counters.extend(synthetic.counters);
    }
    let mut solves = 0usize;
    crate::progress::stage(
        &spinner,
        &format!("{}: calibration on the contact-free run", study.name),
    );
    // 0. calibration on the contact-free run: the calibrated unknowns are then held, their
    // relative standard deviations kept for the consider covariance
    let mut model = model;
    let mut nuisance = nuisance;
    let mut considered: Vec<(BenchParameter, f64)> = Vec::new();
    if let Some(file) = &loc.calibration_measurement {
        let cal_meas = Measurement::read(file).map_err(|e| Error::Run(e.to_string()))?;
        let cal = OutputErrorProblem::new(
            model.clone(),
            experiment.clone(),
            cal_meas,
            nuisance.clone(),
            noise_levels,
            choice.settings(),
        );
        let start: Vec<f64> = nuisance.iter().map(|u| u.initial).collect();
        let fit = fit_output_error(&cal, &start, 30);
        solves += fit.forward_solves + fit.plain_solves;
        let theta = cal.encode(&fit.estimate);
        let (r, jac) = cal.residuals_and_jacobian(&theta);
        let lengths: Vec<usize> = cal.channels.iter().map(|_| cal.measurement.len()).collect();
        let unc = gauss_newton_uncertainty(&r, &jac, &lengths);
        // the model discrepancy against the converged modal reference, as in `estimate`
        let reference = choice.discrepancy_reference().build(&study.bench)?;
        let r_ref = cal.with_model(reference).residuals(&theta);
        solves += 2;
        let delta: Vec<f64> = r_ref.iter().zip(&r).map(|(a, b)| a - b).collect();
        let shift = discrepancy_shift(&jac, &delta);
        let mut cal_rows = (vec![], vec![], vec![], vec![]);
        for (k, u) in nuisance.iter().enumerate() {
            let rel = unc.honest_std[k].hypot(shift[k]);
            let held = loc.calibrated.iter().any(|n| n == u.parameter.name());
            cal_rows.0.push(u.parameter.name().to_string());
            cal_rows.1.push(fit.estimate[k]);
            cal_rows.2.push(fit.estimate[k] * rel);
            cal_rows.3.push(held);
            if held {
                u.parameter.set(&mut model, fit.estimate[k]);
                considered.push((u.parameter, rel));
            }
        }
        out.notes.push(format!(
            "calibration on {} ({}; {} iterations): {}",
            file.display(),
            fit.termination,
            fit.iterations.len().saturating_sub(1),
            cal_rows
                .0
                .iter()
                .zip(&cal_rows.1)
                .zip(&cal_rows.2)
                .map(|((n, v), sd)| format!("{n} = {v:.5} ± {sd:.5}"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
        out.tables.push(
            Table::new("calibration")
                .with("parameter", ColumnData::Str(cal_rows.0))
                .with("value", ColumnData::F64(cal_rows.1.clone()))
                .with("std", ColumnData::F64(cal_rows.2))
                .with("held_in_localization", ColumnData::Bool(cal_rows.3)),
        );
        nuisance = nuisance
            .iter()
            .zip(&fit.estimate)
            .filter(|(u, _)| !loc.calibrated.iter().any(|n| n == u.parameter.name()))
            .map(|(u, v)| Unknown { initial: *v, ..*u })
            .collect();
    }
    let base = OutputErrorProblem::new(
        model.clone(),
        experiment,
        measurement,
        nuisance.clone(),
        noise_levels,
        choice.settings(),
    );
    crate::progress::stage(&spinner, &format!("{}: contact-free fit", study.name));
    // 1. the contact-free fit of the nuisance parameters (the null hypothesis)
    let nuisance0: Vec<f64> = nuisance.iter().map(|u| u.initial).collect();
    let (nuisance_fit, no_contact_cost) = if nuisance.is_empty() {
        let r = base.residuals(&[]);
        solves += 1;
        (vec![], 0.5 * r.iter().map(|v| v * v).sum::<f64>())
    } else {
        let fit = fit_output_error(&base, &nuisance0, 15);
        solves += fit.forward_solves + fit.plain_solves;
        (fit.estimate.clone(), fit.cost)
    };
    crate::progress::stage(&spinner, &format!("{}: convex screening", study.name));
    // 2. convex screening about the contact-free trajectory
    let positions: Vec<f64> = (0..loc.candidates)
        .map(|j| {
            l * (loc.range[0]
                + (loc.range[1] - loc.range[0]) * j as f64 / (loc.candidates - 1) as f64)
        })
        .collect();
    let t_null = started.elapsed().as_secs_f64();
    let screening = screen(
        &base,
        &nuisance_fit,
        &positions,
        loc.level_max_n_m,
        &template,
        None,
    );
    solves += 1;
    let t_screen = started.elapsed().as_secs_f64();
    let mut shortlist: Vec<usize> = local_minima(&screening.linear_profile)
        .into_iter()
        .filter(|&j| screening.linear_profile[j] < screening.no_contact_cost)
        .take(loc.shortlist)
        .collect();
    // the local speed has a kink at J2 (the twist shape changes slope there), and so has the
    // misfit: a fit started on one side rarely crosses it. The best candidate of each shaft
    // segment is therefore always a start too.
    let l1 = study.bench.rotor2_position_m;
    for in_segment in [|x: f64, l1: f64| x < l1, |x: f64, l1: f64| x > l1] {
        let best = (0..positions.len())
            .filter(|&j| in_segment(positions[j], l1))
            .filter(|&j| screening.linear_profile[j] < screening.no_contact_cost)
            .min_by(|&a, &b| screening.linear_profile[a].total_cmp(&screening.linear_profile[b]));
        if let Some(j) = best {
            if !shortlist.contains(&j) {
                shortlist.push(j);
            }
        }
    }
    out.notes.push(format!(
        "screening ({} candidates, {}): linearized contact-free cost {:.1}, shortlist {:?} m",
        loc.candidates,
        screening.status,
        screening.no_contact_cost,
        shortlist
            .iter()
            .map(|&j| (positions[j] * 1e3).round() / 1e3)
            .collect::<Vec<_>>()
    ));
    crate::progress::stage(&spinner, &format!("{}: refinement", study.name));
    // 3. refinement from each shortlisted position (in parallel), then the misfit profile
    let mut contact_model = model.clone();
    contact_model.add_contact("contact", contact_at(positions[0], 0.01, &template));
    let mut unknowns = vec![
        Unknown {
            parameter: BenchParameter::ContactPositionM(0),
            initial: positions[0],
            lower: l * loc.range[0].min(0.01),
            upper: l * loc.range[1].max(0.99),
        },
        Unknown {
            parameter: BenchParameter::ContactLevelNm(0),
            initial: 0.01,
            lower: 1e-5,
            upper: loc.level_max_n_m,
        },
    ];
    for (u, v) in nuisance.iter().zip(&nuisance_fit) {
        unknowns.push(Unknown { initial: *v, ..*u });
    }
    // the linearized level of each candidate alone; the linearization about the contact-free
    // run overstates it where the contact makes the rotors stick, so it is capped at a fifth of
    // the admissible range
    let start_level =
        |j: usize| screening.single_levels_n_m[j].clamp(2e-3, loc.level_max_n_m * 0.2);
    // (a) level and nuisance with x_c held at each shortlisted candidate
    let held: Vec<(usize, OutputErrorResult, usize)> = shortlist
        .par_iter()
        .map(|&j| {
            let mut u = unknowns.clone();
            u[1].initial = start_level(j);
            let (fit, n) =
                fit_at_position(&base, &contact_model, &u, positions[j], loc.held_iterations);
            (j, fit, n)
        })
        .collect();
    solves += held.iter().map(|h| h.2).sum::<usize>();
    // (b) everything free from the held fits that come near the best one: within a tenth of
    // its gain over the contact-free fit (a start that gains far less sits in another valley,
    // which the misfit profile still examines)
    let best_held = held.iter().map(|h| h.1.cost).fold(f64::INFINITY, f64::min);
    let keep = best_held + 0.1 * (no_contact_cost - best_held).max(0.0);
    for (j, fit, _) in &held {
        out.notes.push(format!(
            "x_c held at {:.3} m: T_c0 = {:.4} N m, cost {:.1}{}",
            positions[*j],
            fit.estimate[0],
            fit.cost,
            if fit.cost <= keep {
                ""
            } else {
                " (not refined further)"
            }
        ));
    }
    let mut refined: Vec<Refinement> = held
        .par_iter()
        .filter(|h| h.1.cost <= keep)
        .map(|(j, fit, _)| {
            refine_contact(
                &base,
                &contact_model,
                &unknowns,
                positions[*j],
                &fit.estimate,
                loc.free_iterations,
            )
        })
        .collect();
    let t_refine = started.elapsed().as_secs_f64();
    refined.sort_by(|a, b| a.fit.cost.total_cmp(&b.fit.cost));
    // the misfit profile: the best misfit with the contact held at each x_c, the level and the
    // nuisance refitted from the best solution by a few Levenberg–Marquardt steps (nonlinear:
    // the stick–slip response makes a linearized profile misleading far from the optimum)
    let (mut px, mut pm) = (vec![], vec![]);
    if let Some((best_unknowns, best_estimate, best_cost)) = refined.first().map(|b| {
        (
            b.problem.unknowns.clone(),
            b.fit.estimate.clone(),
            b.fit.cost,
        )
    }) {
        px = (0..loc.profile_points)
            .map(|k| {
                l * (loc.range[0]
                    + (loc.range[1] - loc.range[0]) * k as f64 / (loc.profile_points - 1) as f64)
            })
            .collect();
        let u: Vec<Unknown> = best_unknowns
            .iter()
            .zip(&best_estimate)
            .map(|(u, v)| Unknown { initial: *v, ..*u })
            .collect();
        let results: Vec<(OutputErrorResult, usize)> = px
            .par_iter()
            .map(|&x| fit_at_position(&base, &contact_model, &u, x, loc.profile_iterations))
            .collect();
        pm = results.iter().map(|(f, _)| f.cost).collect();
        solves += results.iter().map(|(_, n)| n).sum::<usize>();
        // a profile point clearly below the best refinement is a minimum the shortlist missed:
        // refine from it too
        let s2 = (2.0 * best_cost / (base.channels.len() * base.measurement.len()) as f64).max(1.0);
        let mut restarts: Vec<(f64, Vec<f64>)> = Vec::new();
        for k in local_minima(&pm) {
            if pm[k] < best_cost - loc.misfit_margin * s2 && restarts.len() < loc.shortlist {
                restarts.push((px[k], results[k].0.estimate.clone()));
            }
        }
        if !restarts.is_empty() {
            out.notes.push(format!(
                "the misfit profile is below the best refinement at x_c = {:?} m: refined from there too",
                restarts.iter().map(|r| (r.0 * 1e3).round() / 1e3).collect::<Vec<_>>()
            ));
            let more: Vec<Refinement> = restarts
                .par_iter()
                .map(|(x, held)| {
                    refine_contact(
                        &base,
                        &contact_model,
                        &unknowns,
                        *x,
                        held,
                        loc.free_iterations,
                    )
                })
                .collect();
            refined.extend(more);
            refined.sort_by(|a, b| a.fit.cost.total_cmp(&b.fit.cost));
        }
    }
    for r in &refined {
        solves += r.solves;
        out.notes.push(format!(
            "refinement from x_c = {:.3} m, T_c0 = {:.4} N m: x_c = {:.4} m, T_c0 = {:.4} N m, cost {:.1} after {} iterations ({})",
            r.start_position_m,
            r.start_level_n_m,
            r.fit.estimate[0],
            r.fit.estimate[1],
            r.fit.cost,
            r.fit.iterations.len().saturating_sub(1),
            r.fit.termination
        ));
    }
    let t_profile = started.elapsed().as_secs_f64();
    // distinct minima (positions more than 2 % of l apart)
    let mut minima: Vec<usize> = Vec::new();
    for (i, fit) in refined.iter().map(|r| &r.fit).enumerate() {
        if minima
            .iter()
            .all(|&m| (refined[m].fit.estimate[0] - fit.estimate[0]).abs() > 0.02 * l)
        {
            minima.push(i);
        }
    }
    crate::progress::stage(&spinner, &format!("{}: detection test", study.name));
    // 4. significance against the contact-free fit (residual variance scaled)
    let m_total = (base.channels.len() * base.measurement.len()) as f64;
    let best_cost = refined
        .first()
        .map(|r| r.fit.cost)
        .unwrap_or(no_contact_cost);
    let s2 = (2.0 * best_cost / m_total).max(1.0);
    let statistic = 2.0 * (no_contact_cost - best_cost) / s2;
    // χ²(2) at 99.9 %: 13.8
    let detected = !refined.is_empty() && statistic > 13.8;
    if let Some(best) = refined.first().filter(|_| detected) {
        if !best.fit.converged {
            out.failures.push(format!(
                "the refinement of the best contact did not converge: {} after {} iterations (x_c = {:.4} m, T_c0 = {:.4} N m, cost {:.1})",
                best.fit.termination,
                best.fit.iterations.len().saturating_sub(1),
                best.fit.estimate[0],
                best.fit.estimate[1],
                best.fit.cost
            ));
        }
    }
    out.notes.push(format!(
        "contact-free cost {no_contact_cost:.1}, best with a contact {best_cost:.1}: likelihood-ratio statistic {statistic:.1} (residual variance {s2:.2}); {}",
        if detected { "a contact is detected" } else { "no contact detected (statistic below the chi2(2) 99.9 % level 13.8)" }
    ));
    crate::progress::stage(&spinner, &format!("{}: uncertainty", study.name));
    // 5. uncertainty of every reported minimum, and the misfit profile
    let truth_x = truth
        .as_ref()
        .and_then(|t| t.get("contact1_position_m").copied());
    let truth_t = truth
        .as_ref()
        .and_then(|t| t.get("contact1_level_n_m").copied());
    let z = 1.959_963_984_540_054;
    let mut rows = ContactRows::default();
    if detected {
        // the converged reference with the calibrated values, once for every minimum
        let mut reference_without_contact = choice.discrepancy_reference().build(&study.bench)?;
        for (param, _) in &considered {
            param.set(&mut reference_without_contact, param.get(&model));
        }
        for (rank, &i) in minima.iter().enumerate() {
            let (problem, fit) = (&refined[i].problem, &refined[i].fit);
            if fit.cost > best_cost + loc.misfit_margin * s2 {
                continue;
            }
            let theta = problem.encode(&fit.estimate);
            let (r, jac) = problem.residuals_and_jacobian(&theta);
            let lengths: Vec<usize> = problem
                .channels
                .iter()
                .map(|_| problem.measurement.len())
                .collect();
            let unc = gauss_newton_uncertainty(&r, &jac, &lengths);
            // model discrepancy as for inverse problem I: the converged modal reference
            let mut reference = reference_without_contact.clone();
            reference.add_contact(
                "contact",
                contact_at(fit.estimate[0], fit.estimate[1], &template),
            );
            let r_ref = problem.with_model(reference).residuals(&theta);
            solves += 2;
            let delta: Vec<f64> = r_ref.iter().zip(&r).map(|(a, b)| a - b).collect();
            let shift = discrepancy_shift(&jac, &delta);
            let mut sx = unc.honest_std[0].hypot(shift[0]);
            let mut st = unc.honest_std[1].hypot(shift[1]);
            let mut parts = format!(
                "relative std of x_c / T_c0: sandwich {:.2e} / {:.2e}, model discrepancy {:.2e} / {:.2e}",
                unc.honest_std[0], unc.honest_std[1], shift[0].abs(), shift[1].abs()
            );
            // consider covariance: each calibrated value off by its standard deviation moves
            // the estimate by the Gauss–Newton response to that residual change
            if !considered.is_empty() {
                let mut u = problem.unknowns.clone();
                let mut p = fit.estimate.clone();
                for (param, _) in &considered {
                    let v = param.get(&problem.model);
                    u.push(Unknown {
                        parameter: *param,
                        initial: v,
                        lower: v * 1e-3,
                        upper: v * 1e3,
                    });
                    p.push(v);
                }
                let ext = problem.with_unknowns(u);
                let (_, jac_ext) = ext.residuals_and_jacobian(&ext.encode(&p));
                solves += 1;
                let na = fit.estimate.len();
                for (k, (_, rel)) in considered.iter().enumerate() {
                    let delta: Vec<f64> = jac_ext.iter().map(|row| row[na + k] * rel).collect();
                    let c = discrepancy_shift(&jac, &delta);
                    sx = sx.hypot(c[0]);
                    st = st.hypot(c[1]);
                    parts += &format!(
                        ", calibrated {} {:.2e} / {:.2e}",
                        considered[k].0.name(),
                        c[0].abs(),
                        c[1].abs()
                    );
                }
            }
            out.notes.push(parts);
            let (x, t) = (fit.estimate[0], fit.estimate[1]);
            rows.contact.push(rank as i64 + 1);
            rows.position.push(x);
            rows.position_std.push(x * sx);
            rows.lo.push(x * (-z * sx).exp());
            rows.hi.push(x * (z * sx).exp());
            rows.torque.push(t);
            rows.torque_std.push(t * st);
            rows.torque_lo.push(t * (-z * st).exp());
            rows.torque_hi.push(t * (z * st).exp());
            rows.misfit.push(fit.cost);
            rows.truth_x.push(truth_x);
            rows.truth_t.push(truth_t);
            if rank > 0 {
                out.warnings.push(format!(
                    "ambiguous: a second position x_c = {x:.3} m explains the data within the misfit margin (cost {:.1} vs best {best_cost:.1})",
                    fit.cost
                ));
            }
        }
    }
    out.tables.push(rows.table());
    out.tables.push(
        Table::new("contact_screening")
            .with("position_m", ColumnData::F64(positions.clone()))
            .with("level_nm", ColumnData::F64(screening.levels_n_m.clone()))
            .with(
                "linearized_misfit",
                ColumnData::F64(screening.linear_profile.clone()),
            )
            .with(
                "rank",
                ColumnData::I64({
                    let mut order: Vec<usize> = (0..positions.len()).collect();
                    order.sort_by(|a, b| {
                        screening.linear_profile[*a].total_cmp(&screening.linear_profile[*b])
                    });
                    let mut rank = vec![0i64; positions.len()];
                    for (r, j) in order.into_iter().enumerate() {
                        rank[j] = r as i64 + 1;
                    }
                    rank
                }),
            ),
    );
    out.record.push(RecordItem::Curve {
        entity: "contact/misfit_profile".into(),
        label: "best misfit at fixed x_c".into(),
        xs: px.clone(),
        ys: pm.clone(),
    });
    out.record.push(RecordItem::Curve {
        entity: "contact/screening_levels".into(),
        label: "convex screening level per candidate [N m]".into(),
        xs: positions.clone(),
        ys: screening.levels_n_m.clone(),
    });
    out.tables.push(
        Table::new("misfit_profile")
            .with("position_m", ColumnData::F64(px))
            .with("misfit", ColumnData::F64(pm)),
    );
    if let Some(Refinement { problem, fit, .. }) = refined.first() {
        let pred = problem.predict(&fit.estimate);
        solves += 1;
        for (ci, c) in problem.channels.iter().enumerate() {
            out.record.push(RecordItem::SeriesByTime {
                entity: format!("signals/{}/predicted", c.name()),
                timeline: "time".into(),
                times_s: problem.measurement.time_s.clone(),
                values: pred.signals[ci].clone(),
            });
        }
    }
    let elapsed = started.elapsed().as_secs_f64();
    spinner.finish_and_clear();
    out.counters.insert("forward_solves".into(), solves as u64);
    out.notes.push(format!(
        "localization in {elapsed:.2} s with {solves} forward solves (contact-free fit {t_null:.2} s, screening {:.2} s, refinement {:.2} s, profile {:.2} s, uncertainty {:.2} s)",
        t_screen - t_null,
        t_refine - t_screen,
        t_profile - t_refine,
        elapsed - t_profile
    ));
    Ok(out)
}

#[derive(Default)]
struct ContactRows {
    contact: Vec<i64>,
    position: Vec<f64>,
    position_std: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    torque: Vec<f64>,
    torque_std: Vec<f64>,
    torque_lo: Vec<f64>,
    torque_hi: Vec<f64>,
    misfit: Vec<f64>,
    truth_x: Vec<Option<f64>>,
    truth_t: Vec<Option<f64>>,
}

impl ContactRows {
    fn table(self) -> Table {
        Table::new("contact_estimate")
            .with("contact", ColumnData::I64(self.contact))
            .with("position_m", ColumnData::F64(self.position))
            .with("position_std_m", ColumnData::F64(self.position_std))
            .with("ci95_low_m", ColumnData::F64(self.lo))
            .with("ci95_high_m", ColumnData::F64(self.hi))
            .with("torque_nm", ColumnData::F64(self.torque))
            .with("torque_std_nm", ColumnData::F64(self.torque_std))
            .with("torque_ci95_low_nm", ColumnData::F64(self.torque_lo))
            .with("torque_ci95_high_nm", ColumnData::F64(self.torque_hi))
            .with("misfit", ColumnData::F64(self.misfit))
            .with("truth_position_m", ColumnData::OptF64(self.truth_x))
            .with("truth_torque_nm", ColumnData::OptF64(self.truth_t))
    }
}
