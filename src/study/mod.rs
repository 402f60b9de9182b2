//! Study files: schema (serde, unknown keys rejected), validation with file/key/line, and the
//! fully resolved form (every default filled in) that goes into the run manifest.

pub mod bench_study;
pub mod inverse;
pub mod lumped_study;
pub mod runner;
pub mod sweep;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::bench::{Bench, BenchSelection};
use crate::continuous::EndCondition;
use crate::error::InputError;
use crate::input::{resolve_relative, TomlDocument};

/// The kinds of study drillprobe runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StudyKind {
    /// Every natural frequency and mode of the continuous model below λmax (Table 3).
    NaturalFrequencies,
    /// The Ψ2 friction law on a grid of η (Fig. 2).
    FrictionLaw,
    /// Lumped chains fitted to the continuous frequencies (Table 4).
    LumpedFrequencyFit,
    /// Lumped dampers fitted to the continuous impulse response (Table 5).
    DampingFit,
    /// The coupled bench in the clamp test (Fig. 3, Fig. 4), lumped and modal models.
    ClampTest,
    /// Synthetic motor-side measurements from a finer forward model plus seeded noise.
    SyntheticMeasurement,
    /// Bench parameters estimated from a measurement file (inverse problem I).
    Estimate,
    /// Where along the shaft a rubbing contact sits, from motor-side signals (inverse problem II).
    ContactLocalization,
}

impl StudyKind {
    /// The sections this kind reads (besides `[study]`).
    fn sections(self) -> &'static [&'static str] {
        match self {
            StudyKind::NaturalFrequencies => &["bench", "model", "solver", "outputs"],
            StudyKind::FrictionLaw => &["bench", "friction_curve"],
            StudyKind::LumpedFrequencyFit => &["bench", "fit", "outputs"],
            StudyKind::DampingFit => &["bench", "fit", "damping", "outputs"],
            StudyKind::ClampTest => &["bench", "fit", "clamp_test"],
            StudyKind::SyntheticMeasurement => &[
                "bench",
                "experiment",
                "truth_model",
                "noise",
                "truth_contact",
            ],
            StudyKind::ContactLocalization => &[
                "bench",
                "experiment",
                "truth_model",
                "truth_contact",
                "estimator",
                "noise",
                "measurement",
                "unknowns",
                "estimation",
                "localization",
            ],
            StudyKind::Estimate => &[
                "bench",
                "experiment",
                "estimator",
                "noise",
                "measurement",
                "unknowns",
                "estimation",
            ],
        }
    }
}

/// `[study]`: what the study is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyHeader {
    /// Name of the study (default: the file stem); also the run folder name.
    #[serde(default)]
    pub name: Option<String>,
    /// The kind of study.
    pub kind: StudyKind,
    /// What it reproduces or shows.
    #[serde(default)]
    pub description: String,
}

/// `[bench]`: which parameter set, which variant, which overrides.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchRef {
    /// Path of the bench file, relative to the study file.
    pub file: String,
    /// A named variant from the bench file's `[variants]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variant: Option<String>,
    /// dotted path -> SI value, applied after the variant.
    #[serde(default)]
    pub overrides: BTreeMap<String, f64>,
}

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

/// `[fit]` of a lumped frequency-fit study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrequencyFitSection {
    /// The chain sizes N to fit (each ≥ 3).
    #[serde(default = "default_fit_sizes")]
    pub n_dof: Vec<usize>,
    /// `paper` (Eq. 28) or `relative`.
    #[serde(default)]
    pub objective: crate::lumped::fit::FrequencyObjective,
    /// Iteration limit per start.
    #[serde(default = "default_fit_iterations")]
    pub max_iterations: u64,
    /// Seeded perturbed starts besides the paper's initial layout.
    #[serde(default = "default_extra_starts")]
    pub extra_starts: usize,
    /// Seed of the perturbed starts.
    #[serde(default = "default_seed")]
    pub seed: u64,
}

fn default_fit_sizes() -> Vec<usize> {
    (3..=9).collect()
}
fn default_fit_iterations() -> u64 {
    500
}
fn default_extra_starts() -> usize {
    6
}
fn default_seed() -> u64 {
    42
}

impl Default for FrequencyFitSection {
    fn default() -> Self {
        Self {
            n_dof: default_fit_sizes(),
            objective: Default::default(),
            max_iterations: default_fit_iterations(),
            extra_starts: default_extra_starts(),
            seed: default_seed(),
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

/// How the chain of a clamp-test model is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ChainLayout {
    /// Fitted to the continuous frequencies (Table 4).
    #[default]
    Fitted,
    /// Uniform with the half-segment inertia rule.
    Uniform,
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
    pub spectrum: crate::signal::SpectrumSettings,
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

/// How a lumped chain of the clamp test is damped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LumpedDamping {
    /// The lumped form of Eq. 23 (dampers to ground, D l × the node's shaft inertia share):
    /// the same physics as the modal model with `modal_damping = "absolute"`.
    #[default]
    Distributed,
    /// Segment dampers from the convex modal damping fit (the paper's §2.3 approach: relative
    /// dampers c_i fitted so the lumped modal damping matches the continuous one).
    ModalFit,
}

/// Exact lock or penalty brake, as named in a study file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ClampModeName {
    /// b_1·q̇ = 0 (the equation of J1 replaced by the constraint).
    #[default]
    ExactLock,
    /// −g ω_1 with `brake_gain_n_m_s_per_rad`.
    PenaltyBrake,
}

/// A voltage program in a study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum VoltageProgramSpec {
    /// `initial_v` then `[time_s, voltage_v]` steps.
    Steps {
        /// Voltage before the first step [V].
        initial_v: f64,
        /// `[[time_s, voltage_v], …]`.
        steps: Vec<[f64; 2]>,
    },
    /// Ramps: linear between breakpoints (a time given twice is a step).
    PiecewiseLinear {
        /// Breakpoint times [s].
        times_s: Vec<f64>,
        /// Voltages [V].
        values_v: Vec<f64>,
    },
    /// A CSV table `time_s, voltage_v`, relative to the study file.
    Table {
        /// Path of the CSV file.
        file: PathBuf,
    },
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

/// A study file as written (every section optional; the kind says which are used).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyFile {
    /// `[study]`.
    pub study: StudyHeader,
    /// `[bench]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bench: Option<BenchRef>,
    /// `[model]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<ContinuousModelSection>,
    /// `[solver]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver: Option<RootSolverSection>,
    /// `[outputs]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outputs: Option<FrequencyOutputs>,
    /// `[friction_curve]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction_curve: Option<FrictionCurveSection>,
    /// `[fit]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit: Option<FrequencyFitSection>,
    /// `[damping]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping: Option<DampingSection>,
    /// `[clamp_test]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clamp_test: Option<ClampTestSection>,
    /// `[experiment]` (inverse kinds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub experiment: Option<inverse::ExperimentSection>,
    /// `[truth_model]` (synthetic data).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth_model: Option<inverse::ModelChoice>,
    /// `[estimator]` (estimation).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimator: Option<inverse::ModelChoice>,
    /// `[noise]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<inverse::NoiseSection>,
    /// `[measurement]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measurement: Option<inverse::MeasurementSection>,
    /// `[unknowns]`: parameter name → `{ initial, lower, upper }`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unknowns: Option<BTreeMap<String, inverse::UnknownSpec>>,
    /// `[estimation]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimation: Option<inverse::EstimationSection>,
    /// `[[truth_contact]]` (synthetic data with rubbing contacts).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth_contact: Option<Vec<inverse::ContactSpec>>,
    /// `[localization]` (contact localization).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub localization: Option<inverse::LocalizationSection>,
    /// `[sweep]`: expands the study into cases (any kind).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<sweep::SweepSection>,
}

impl StudyFile {
    /// The inverse-problem sections as one view.
    pub fn inverse_sections(&self) -> inverse::InverseSections {
        inverse::InverseSections {
            experiment: self.experiment.clone(),
            truth_model: self.truth_model.clone(),
            estimator: self.estimator.clone(),
            noise: self.noise.clone(),
            measurement: self.measurement.clone(),
            unknowns: self.unknowns.clone(),
            estimation: self.estimation.clone(),
            truth_contact: self.truth_contact.clone(),
            localization: self.localization.clone(),
        }
    }

    fn set_inverse_sections(&mut self, s: inverse::InverseSections) {
        self.experiment = s.experiment;
        self.truth_model = s.truth_model;
        self.estimator = s.estimator;
        self.noise = s.noise;
        self.measurement = s.measurement;
        self.unknowns = s.unknowns;
        self.estimation = s.estimation;
        self.truth_contact = s.truth_contact;
        self.localization = s.localization;
    }
}

/// A validated study: the file, the resolved settings and the loaded bench.
#[derive(Debug, Clone)]
pub struct Study {
    /// Where it came from.
    pub path: PathBuf,
    /// The parsed document (for error positions).
    pub document: TomlDocument,
    /// Study name.
    pub name: String,
    /// Every section with its defaults filled in.
    pub resolved: StudyFile,
    /// The bench, resolved with variant and overrides.
    pub bench: Bench,
    /// Path of the bench file.
    pub bench_path: PathBuf,
    /// Path of the reference tables, if any.
    pub reference_path: Option<PathBuf>,
}

impl Study {
    /// Reads, parses and validates a study file; nothing runs.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        Self::from_document(TomlDocument::read(path)?)
    }

    /// Parses and validates study text that claims to come from `path` (relative references
    /// resolve against it); used for the cases of a sweep.
    pub fn load_text(path: &Path, text: String) -> Result<Self, InputError> {
        Self::from_document(TomlDocument::from_text(path, text)?)
    }

    fn from_document(document: TomlDocument) -> Result<Self, InputError> {
        let path_buf = document.path.clone();
        let path = path_buf.as_path();
        let file: StudyFile = document.deserialize()?;
        let kind = file.study.kind;
        let used = kind.sections();
        for (section, present) in [
            ("model", file.model.is_some()),
            ("solver", file.solver.is_some()),
            ("outputs", file.outputs.is_some()),
            ("friction_curve", file.friction_curve.is_some()),
            ("fit", file.fit.is_some()),
            ("damping", file.damping.is_some()),
            ("clamp_test", file.clamp_test.is_some()),
            ("experiment", file.experiment.is_some()),
            ("truth_model", file.truth_model.is_some()),
            ("estimator", file.estimator.is_some()),
            ("noise", file.noise.is_some()),
            ("measurement", file.measurement.is_some()),
            ("unknowns", file.unknowns.is_some()),
            ("estimation", file.estimation.is_some()),
            ("truth_contact", file.truth_contact.is_some()),
            ("localization", file.localization.is_some()),
        ] {
            if present && !used.contains(&section) {
                return Err(document.error(
                    section,
                    format!(
                        "section [{section}] is not used by kind `{}`; remove it",
                        kind_name(kind)
                    ),
                ));
            }
        }
        let name = match &file.study.name {
            Some(n) if n.trim().is_empty() => {
                return Err(document.error("study.name", "must not be empty"))
            }
            Some(n) if n.contains(['/', '\\']) || n.starts_with('.') => {
                return Err(
                    document.error("study.name", "must be a plain name (no path separators)")
                )
            }
            Some(n) => n.clone(),
            None => path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "study".into()),
        };
        if let Some(sw) = &file.sweep {
            sw.validate()
                .map_err(|(key, reason)| document.error(&key, reason))?;
            // every key must land in the document: try the first case
            sweep::case_document(&document.text, &sw.case(0))
                .map_err(|(key, reason)| document.error(&key, reason))?;
        }
        let bench_ref = file.bench.clone().ok_or_else(|| {
            document.error("bench", "missing section [bench] with `file = \"...\"`")
        })?;
        let bench_path = resolve_relative(path, &bench_ref.file);
        if !bench_path.is_file() {
            return Err(document.error(
                "bench.file",
                format!("bench file {} does not exist", bench_path.display()),
            ));
        }
        if same_file(&bench_path, path) {
            return Err(document.error("bench.file", "the study references itself as its bench"));
        }
        for (key, value) in &bench_ref.overrides {
            if !value.is_finite() {
                return Err(
                    document.error(&format!("bench.overrides.{key}"), "value is not finite")
                );
            }
        }
        let selection = BenchSelection {
            variant: bench_ref.variant.clone(),
            overrides: bench_ref.overrides.clone(),
        };
        let bench = Bench::load(&bench_path, &selection, Some((&document, "bench")))?;

        let mut resolved = file.clone();
        let mut reference_path = None;
        match kind {
            StudyKind::NaturalFrequencies => {
                let solver = resolved.solver.get_or_insert_with(Default::default);
                if !(solver.lambda_max.is_finite() && solver.lambda_max > 0.0) {
                    return Err(document.error(
                        "solver.lambda_max",
                        format!("{} must be finite and > 0", solver.lambda_max),
                    ));
                }
                if solver.lambda_max > 1e4 {
                    return Err(document.error(
                        "solver.lambda_max",
                        "above 1e4: the mode count would be unreasonably large",
                    ));
                }
                if !(solver.relative_tolerance > 0.0 && solver.relative_tolerance < 1e-3) {
                    return Err(document.error(
                        "solver.relative_tolerance",
                        format!("{} must lie in (0, 1e-3)", solver.relative_tolerance),
                    ));
                }
                resolved.model.get_or_insert_with(Default::default);
                reference_path = validate_outputs(&mut resolved, &document, path)?;
            }
            StudyKind::LumpedFrequencyFit => {
                let fit = resolved.fit.get_or_insert_with(Default::default);
                if fit.n_dof.is_empty() {
                    return Err(document.error("fit.n_dof", "list at least one chain size"));
                }
                if let Some(n) = fit.n_dof.iter().find(|&&n| !(3..=200).contains(&n)) {
                    return Err(document.error(
                        "fit.n_dof",
                        format!("N = {n}: chain sizes must lie in 3..=200"),
                    ));
                }
                if fit.max_iterations == 0 {
                    return Err(document.error("fit.max_iterations", "must be > 0"));
                }
                reference_path = validate_outputs(&mut resolved, &document, path)?;
            }
            StudyKind::DampingFit => {
                resolved.fit.get_or_insert_with(Default::default);
                let d = resolved.damping.get_or_insert_with(Default::default);
                if d.n_dof.is_empty() || d.n_dof.iter().any(|n| !(3..=30).contains(n)) {
                    return Err(document.error("damping.n_dof", "list chain sizes in 3..=30"));
                }
                for (key, v) in [
                    ("epsilon_star", d.epsilon_star),
                    ("record_s", d.record_s),
                    ("sample_step_s", d.sample_step_s),
                    ("target_lambda_max", d.target_lambda_max),
                ] {
                    if !(v.is_finite() && v > 0.0) {
                        return Err(document.error(
                            &format!("damping.{key}"),
                            format!("{v} must be finite and > 0"),
                        ));
                    }
                }
                if d.sample_step_s > d.record_s / 10.0 {
                    return Err(document.error(
                        "damping.sample_step_s",
                        "needs at least 10 samples in the record",
                    ));
                }
                if d.record_s / d.sample_step_s > 1e6 {
                    return Err(document.error(
                        "damping.sample_step_s",
                        "more than 1e6 samples: choose a larger step",
                    ));
                }
                reference_path = validate_outputs(&mut resolved, &document, path)?;
            }
            StudyKind::ClampTest => {
                resolved.fit.get_or_insert_with(Default::default);
                let c = resolved.clamp_test.get_or_insert_with(Default::default);
                if c.n_dof.is_empty() || c.n_dof.iter().any(|n| !(3..=200).contains(n)) {
                    return Err(document.error("clamp_test.n_dof", "list chain sizes in 3..=200"));
                }
                inverse::validate_protocol(
                    inverse::ProtocolFields {
                        voltage_v: c.voltage_v,
                        t_end_s: c.t_end_s,
                        sample_s: c.sample_s,
                        clamp_start_s: c.clamp_start_s,
                        clamp_end_s: c.clamp_end_s,
                        brake_gain_n_m_s_per_rad: c.brake_gain_n_m_s_per_rad,
                        voltage_program: &mut c.voltage_program,
                    },
                    "clamp_test",
                    &document,
                    path,
                )?;
                if !(1..=64).contains(&c.spectrum.zero_padding) {
                    return Err(
                        document.error("clamp_test.spectrum.zero_padding", "must lie in 1..=64")
                    );
                }
                if !(c.rtol > 0.0 && c.rtol < 1e-2) {
                    return Err(document.error("clamp_test.rtol", "must lie in (0, 1e-2)"));
                }
                if c.modal_modes.iter().any(|n| !(2..=60).contains(n)) {
                    return Err(document.error(
                        "clamp_test.modal_modes",
                        "list numbers of modes in 2..=60 (the rigid mode counts)",
                    ));
                }
                if let Some(r) = c
                    .resistance_ohm
                    .iter()
                    .find(|r| !(r.is_finite() && **r > 0.0))
                {
                    return Err(document.error(
                        "clamp_test.resistance_ohm",
                        format!("{r}: resistances must be finite and > 0"),
                    ));
                }
                if c.twist_points < 2 || c.twist_points > 200 {
                    return Err(document.error("clamp_test.twist_points", "must lie in 2..=200"));
                }
            }
            StudyKind::SyntheticMeasurement => {
                let mut sections = resolved.inverse_sections();
                inverse::validate_synthetic(&mut sections, &document, path)?;
                inverse::validate_contacts(
                    sections.truth_contact.as_deref().unwrap_or(&[]),
                    bench.shaft_length_m,
                    &document,
                )?;
                resolved.set_inverse_sections(sections);
            }
            StudyKind::ContactLocalization => {
                let mut sections = resolved.inverse_sections();
                if sections.unknowns.is_none() {
                    sections.unknowns = Some(BTreeMap::new());
                }
                inverse::validate_localization(&mut sections, &document, path)?;
                inverse::validate_contacts(
                    sections.truth_contact.as_deref().unwrap_or(&[]),
                    bench.shaft_length_m,
                    &document,
                )?;
                resolved.set_inverse_sections(sections);
            }
            StudyKind::Estimate => {
                let mut sections = resolved.inverse_sections();
                inverse::validate_estimate(&mut sections, &document, path)?;
                resolved.set_inverse_sections(sections);
            }
            StudyKind::FrictionLaw => {
                let curve = resolved.friction_curve.get_or_insert_with(Default::default);
                if !(curve.eta_min.is_finite()
                    && curve.eta_max.is_finite()
                    && curve.eta_min < curve.eta_max)
                {
                    return Err(document.error(
                        "friction_curve.eta_max",
                        format!(
                            "need finite eta_min < eta_max, got {} and {}",
                            curve.eta_min, curve.eta_max
                        ),
                    ));
                }
                if !(2..=1_000_000).contains(&curve.points) {
                    return Err(document.error("friction_curve.points", "must lie in 2..=1000000"));
                }
            }
        }
        resolved.study.name = Some(name.clone());
        Ok(Self {
            path: path.to_path_buf(),
            document,
            name,
            resolved,
            bench,
            bench_path,
            reference_path,
        })
    }

    /// The paper's printed tables, if the study names a reference file.
    pub fn reference_tables(&self) -> Result<Option<crate::reference::PaperTables>, InputError> {
        self.reference_path
            .as_deref()
            .map(crate::reference::PaperTables::load)
            .transpose()
    }

    /// The kind.
    pub fn kind(&self) -> StudyKind {
        self.resolved.study.kind
    }
}

fn validate_outputs(
    resolved: &mut StudyFile,
    document: &TomlDocument,
    path: &Path,
) -> Result<Option<PathBuf>, InputError> {
    let outputs = resolved.outputs.get_or_insert_with(Default::default);
    if !(2..=100_000).contains(&outputs.mode_shape_points) {
        return Err(document.error("outputs.mode_shape_points", "must lie in 2..=100000"));
    }
    match &outputs.reference {
        Some(r) => {
            let p = resolve_relative(path, r);
            if !p.is_file() {
                return Err(document.error(
                    "outputs.reference",
                    format!("reference file {} does not exist", p.display()),
                ));
            }
            Ok(Some(p))
        }
        None => Ok(None),
    }
}

/// snake_case name of a kind.
pub fn kind_name(kind: StudyKind) -> &'static str {
    match kind {
        StudyKind::NaturalFrequencies => "natural_frequencies",
        StudyKind::FrictionLaw => "friction_law",
        StudyKind::LumpedFrequencyFit => "lumped_frequency_fit",
        StudyKind::DampingFit => "damping_fit",
        StudyKind::ClampTest => "clamp_test",
        StudyKind::SyntheticMeasurement => "synthetic_measurement",
        StudyKind::Estimate => "estimate",
        StudyKind::ContactLocalization => "contact_localization",
    }
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// Expands the command-line arguments (files or folders) into study files, sorted.
pub fn collect_study_files(args: &[PathBuf]) -> Result<Vec<PathBuf>, InputError> {
    let mut out = Vec::new();
    for a in args {
        if a.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(a)
                .map_err(|e| InputError::file(a, format!("cannot list folder: {e}")))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(InputError::file(a, "folder holds no study files (*.toml)"));
            }
            out.extend(files);
        } else if a.is_file() {
            out.push(a.clone());
        } else {
            return Err(InputError::file(a, "no such file or folder"));
        }
    }
    Ok(out)
}

impl VoltageProgramSpec {
    /// The program (the table file path already resolved against the study file).
    pub fn build(&self) -> Result<crate::coupled::voltage::VoltageProgram, String> {
        use crate::coupled::voltage::VoltageProgram;
        match self {
            Self::Steps { initial_v, steps } => {
                let pairs: Vec<(f64, f64)> = steps.iter().map(|s| (s[0], s[1])).collect();
                VoltageProgram::steps(*initial_v, &pairs).map_err(|e| e.to_string())
            }
            Self::PiecewiseLinear { times_s, values_v } => {
                VoltageProgram::piecewise_linear(times_s.clone(), values_v.clone())
                    .map_err(|e| e.to_string())
            }
            Self::Table { file } => VoltageProgram::from_csv(file),
        }
    }
}
