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
}

/// Validates the experiment section (shared by both kinds).
pub fn validate_experiment(
    e: &mut ExperimentSection,
    doc: &TomlDocument,
    path: &Path,
) -> Result<(), InputError> {
    for (key, v) in [("t_end_s", e.t_end_s), ("sample_s", e.sample_s)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(doc.error(
                &format!("experiment.{key}"),
                format!("{v} must be finite and > 0"),
            ));
        }
    }
    if !e.voltage_v.is_finite() {
        return Err(doc.error("experiment.voltage_v", "must be finite"));
    }
    if e.t_end_s / e.sample_s > 1e7 {
        return Err(doc.error("experiment.sample_s", "more than 1e7 samples"));
    }
    if let Some(t) = e.clamp_start_s {
        if !(t.is_finite() && t >= 0.0 && t < e.t_end_s) {
            return Err(doc.error(
                "experiment.clamp_start_s",
                format!("{t} must lie in [0, t_end_s)"),
            ));
        }
    }
    if let Some(t) = e.clamp_end_s {
        let s = e.clamp_start_s.unwrap_or(f64::INFINITY);
        if !(t.is_finite() && t > s) {
            return Err(doc.error(
                "experiment.clamp_end_s",
                format!("{t} must be after clamp_start_s"),
            ));
        }
    }
    if !(e.brake_gain_n_m_s_per_rad.is_finite() && e.brake_gain_n_m_s_per_rad > 0.0) {
        return Err(doc.error(
            "experiment.brake_gain_n_m_s_per_rad",
            "must be finite and > 0",
        ));
    }
    if let Some(spec) = &mut e.voltage_program {
        if let VoltageProgramSpec::Table { file } = spec {
            let p = path.parent().unwrap_or(Path::new(".")).join(&*file);
            if !p.is_file() {
                return Err(doc.error(
                    "experiment.voltage_program.file",
                    format!("{} does not exist", p.display()),
                ));
            }
            *file = p;
        }
        spec.build()
            .map_err(|e| doc.error("experiment.voltage_program", e))?;
    }
    Ok(())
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
    let unknowns = s.unknowns.as_ref().ok_or_else(|| {
        doc.error(
            "unknowns",
            "missing section [unknowns]: name at least one parameter",
        )
    })?;
    if unknowns.is_empty() {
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
    let exp_section = s.experiment.as_ref().expect("validated");
    let choice = s.truth_model.as_ref().expect("validated");
    let noise = s.noise.as_ref().expect("validated");
    let experiment = exp_section.experiment().map_err(Error::Run)?;
    let model = choice.build(&study.bench)?;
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
    out.tables.push(measurement.to_table("measurement"));
    let truth: Vec<(String, String, f64)> = BenchParameter::ALL
        .iter()
        .map(|p| (p.name().to_string(), p.unit().to_string(), p.get(&model)))
        .collect();
    out.tables.push(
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
            ),
    );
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
    Ok(out)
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
    let reference_choice = ModelChoice {
        operator: OperatorKind::Modal,
        modal_modes: match choice.operator {
            OperatorKind::Lumped => 24,
            OperatorKind::Modal => (2 * choice.modal_modes).min(60),
        },
        modal_damping: match choice.operator {
            OperatorKind::Lumped => ModalDamping::Absolute,
            OperatorKind::Modal => choice.modal_damping,
        },
        ..choice.clone()
    };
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
        out.warnings.push(format!(
            "the output-error fit did not converge: {}",
            result.termination
        ));
    }
    for dir in &unc.unidentifiable_directions {
        let combo: Vec<String> = unknowns
            .iter()
            .zip(dir)
            .filter(|(_, w)| w.abs() > 0.05)
            .map(|(u, w)| format!("{w:+.3} ln {}", u.parameter.symbol()))
            .collect();
        out.warnings.push(format!(
            "not identifiable from these signals: the Fisher information is singular along {} (the data fix only the combinations orthogonal to it; the reported values along it are the start's)",
            combo.join(" ")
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
        let measured = match c {
            crate::estimate::Channel::Current => problem.measurement.current_a.as_ref(),
            crate::estimate::Channel::DriveSpeed => problem.measurement.drive_speed_rad_s.as_ref(),
        }
        .expect("channel present");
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
