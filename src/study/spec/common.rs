//! Sections shared by several study kinds: `[study]`, `[bench]`, the protocol (`[experiment]`
//! and the protocol keys of `[clamp_test]`), `[noise]`, `[measurement]`, `[unknowns]`,
//! `[[truth_contact]]`, and their checks. Every check returns the offending key and the
//! reason; the caller locates it in the file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::bench::Bench;
use crate::coupled::experiment::{Clamp, ClampMode, Experiment, InitialState};
use crate::coupled::parameters::{BenchParameter, MAX_CONTACTS};
use crate::coupled::voltage::VoltageProgram;
use crate::coupled::ContactFriction;
use crate::forward::{Channel, Unknown};
use crate::input::resolve_relative;
use crate::measurement::Measurement;

/// A check that failed: (dotted key, reason).
pub type KeyError = (String, String);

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
    /// The Cramér–Rao bound of the contact position along the shaft.
    InformationLimit,
    /// Exact, FE-chain and closed-loop frequencies of a field string (issue 16).
    StringFrequencies,
    /// The first frequencies of a field string against its measured depth.
    StringDepthSweep,
    /// A field string's start-up with a set-point ramp: stick-slip and its metrics.
    StickSlip,
    /// Wall friction and tight-spot parameters of a field string from surface signals.
    FieldEstimate,
    /// The Cramér–Rao bound of a tight spot's depth along a field string, per protocol.
    FieldInformation,
    /// Where along a field string a tight spot sits, from surface signals.
    FieldLocalize,
}

impl StudyKind {
    /// Whether the kind reads a field string (`[string]`) rather than the bench (`[bench]`).
    pub fn is_field(self) -> bool {
        matches!(
            self,
            Self::StringFrequencies
                | Self::StringDepthSweep
                | Self::StickSlip
                | Self::FieldEstimate
                | Self::FieldInformation
                | Self::FieldLocalize
        )
    }

    /// snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            Self::NaturalFrequencies => "natural_frequencies",
            Self::FrictionLaw => "friction_law",
            Self::LumpedFrequencyFit => "lumped_frequency_fit",
            Self::DampingFit => "damping_fit",
            Self::ClampTest => "clamp_test",
            Self::SyntheticMeasurement => "synthetic_measurement",
            Self::Estimate => "estimate",
            Self::ContactLocalization => "contact_localization",
            Self::InformationLimit => "information_limit",
            Self::StringFrequencies => "string_frequencies",
            Self::StringDepthSweep => "string_depth_sweep",
            Self::StickSlip => "stick_slip",
            Self::FieldEstimate => "field_estimate",
            Self::FieldInformation => "field_information",
            Self::FieldLocalize => "field_localize",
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
    /// A CSV or Parquet table `time_s, voltage_v`, relative to the study file.
    Table {
        /// Path of the table.
        file: PathBuf,
    },
}

impl VoltageProgramSpec {
    /// The program (the table file path already resolved against the study file).
    pub fn build(&self) -> Result<VoltageProgram, String> {
        match self {
            Self::Steps { initial_v, steps } => {
                let pairs: Vec<(f64, f64)> = steps.iter().map(|s| (s[0], s[1])).collect();
                VoltageProgram::steps(*initial_v, &pairs).map_err(|e| e.to_string())
            }
            Self::PiecewiseLinear { times_s, values_v } => {
                VoltageProgram::piecewise_linear(times_s.clone(), values_v.clone())
                    .map_err(|e| e.to_string())
            }
            Self::Table { file } => {
                let (t, v) =
                    crate::measurement::read_voltage_table(file).map_err(|e| e.to_string())?;
                VoltageProgram::piecewise_linear(t, v)
                    .map_err(|e| format!("{}: {e}", file.display()))
            }
        }
    }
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

impl Default for ExperimentSection {
    fn default() -> Self {
        Self {
            voltage_v: default_voltage(),
            voltage_program: None,
            t_end_s: default_t_end(),
            sample_s: default_sample(),
            clamp_start_s: None,
            clamp_end_s: None,
            clamp_mode: ClampModeName::default(),
            brake_gain_n_m_s_per_rad: default_gain(),
        }
    }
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

    /// Checks the protocol (keys relative to the section); a table file is resolved against
    /// the study file in place.
    pub fn validate(&mut self, study_file: &Path) -> Result<(), KeyError> {
        let (t_end_s, sample_s) = (self.t_end_s, self.sample_s);
        for (k, v) in [("t_end_s", t_end_s), ("sample_s", sample_s)] {
            if !(v.is_finite() && v > 0.0) {
                return Err((k.into(), format!("{v} must be finite and > 0")));
            }
        }
        if !self.voltage_v.is_finite() {
            return Err(("voltage_v".into(), "must be finite".into()));
        }
        if t_end_s / sample_s > 1e7 {
            return Err((
                "sample_s".into(),
                "more than 1e7 samples: choose a larger step".into(),
            ));
        }
        if let Some(t) = self.clamp_start_s {
            if !(t.is_finite() && t >= 0.0 && t < t_end_s) {
                return Err((
                    "clamp_start_s".into(),
                    format!("{t} must lie in [0, t_end_s)"),
                ));
            }
        }
        if let Some(t) = self.clamp_end_s {
            let start = self.clamp_start_s.unwrap_or(f64::INFINITY);
            if !(t.is_finite() && t > start) {
                return Err((
                    "clamp_end_s".into(),
                    format!("{t} must be finite and after clamp_start_s ({start})"),
                ));
            }
        }
        let g = self.brake_gain_n_m_s_per_rad;
        if !(g.is_finite() && g > 0.0) {
            return Err((
                "brake_gain_n_m_s_per_rad".into(),
                format!("{g} must be finite and > 0"),
            ));
        }
        if let Some(spec) = &mut self.voltage_program {
            if let VoltageProgramSpec::Table { file } = spec {
                let resolved = study_file.parent().unwrap_or(Path::new(".")).join(&*file);
                if !resolved.is_file() {
                    return Err((
                        "voltage_program.file".into(),
                        format!("{} does not exist", resolved.display()),
                    ));
                }
                *file = resolved;
            }
            spec.build()
                .map_err(|e| ("voltage_program".to_string(), e))?;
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
    /// Channels written (synthetic data).
    #[serde(default = "default_channels")]
    pub channels: Vec<Channel>,
}

fn default_channels() -> Vec<Channel> {
    Channel::ALL.to_vec()
}

impl NoiseSection {
    /// σ of a channel.
    pub fn sigma(&self, c: Channel) -> f64 {
        match c {
            Channel::Current => self.current_sigma_a,
            Channel::DriveSpeed => self.drive_speed_sigma_rad_s,
            // not a bench channel: no σ (MeasuredData::new rejects it)
            Channel::SurfaceTorque | Channel::SurfaceSpeed => f64::NAN,
        }
    }

    /// Checks σ ≥ 0 and the encoder (keys relative to the section).
    pub fn validate(&self) -> Result<(), KeyError> {
        for (key, v) in [
            ("current_sigma_a", self.current_sigma_a),
            ("drive_speed_sigma_rad_s", self.drive_speed_sigma_rad_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err((key.into(), format!("{v} must be finite and >= 0")));
            }
        }
        if self.encoder_counts_per_rev == Some(0) {
            return Err(("encoder_counts_per_rev".into(), "must be > 0".into()));
        }
        if self.channels.is_empty() {
            return Err(("channels".into(), "write at least one channel".into()));
        }
        Ok(())
    }

    /// The sensors of synthetic data.
    pub fn sensors(&self) -> crate::synthetic::SensorModel {
        crate::synthetic::SensorModel {
            current_sigma_a: self.current_sigma_a,
            drive_speed_sigma_rad_s: self.drive_speed_sigma_rad_s,
            seed: self.seed,
            encoder_counts_per_rev: self.encoder_counts_per_rev,
            channels: self.channels.clone(),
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
    pub channels: Option<Vec<Channel>>,
}

impl MeasurementSection {
    /// Resolves the files against the study file and reads the measurement (so that a bad file
    /// is reported before anything runs).
    pub fn validate(&mut self, study_file: &Path) -> Result<(), KeyError> {
        let file = resolve_relative(study_file, &self.file.to_string_lossy());
        if !file.is_file() {
            return Err(("file".into(), format!("{} does not exist", file.display())));
        }
        let m = Measurement::read(&file).map_err(|e| ("file".to_string(), e.to_string()))?;
        self.file = file;
        if let Some(t) = &self.truth {
            let p = resolve_relative(study_file, &t.to_string_lossy());
            if !p.is_file() {
                return Err(("truth".into(), format!("{} does not exist", p.display())));
            }
            self.truth = Some(p);
        }
        if let Some(ch) = &self.channels {
            if !ch.iter().any(|c| m.channel(*c).is_some()) {
                return Err((
                    "channels".into(),
                    "none of these channels is in the measurement file".into(),
                ));
            }
        }
        Ok(())
    }

    /// The measurement with only the requested channels.
    pub fn read(&self) -> Result<Measurement, String> {
        let mut m = Measurement::read(&self.file).map_err(|e| e.to_string())?;
        if let Some(ch) = &self.channels {
            m.retain_channels(ch);
        }
        Ok(m)
    }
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

/// Checks `[unknowns]` (keys relative to the section) and returns them, in key order.
pub fn unknowns_of(
    map: &BTreeMap<String, UnknownSpec>,
) -> Result<Vec<Unknown<BenchParameter>>, KeyError> {
    let mut out = Vec::new();
    for (name, u) in map {
        let Some(parameter) = BenchParameter::from_name(name) else {
            let known: Vec<&str> = BenchParameter::ALL.iter().map(|p| p.name()).collect();
            return Err((
                name.clone(),
                format!("unknown parameter; estimable: {}", known.join(", ")),
            ));
        };
        if !(u.lower.is_finite()
            && u.upper.is_finite()
            && u.initial.is_finite()
            && u.lower > 0.0
            && u.lower <= u.initial
            && u.initial <= u.upper)
        {
            return Err((
                name.clone(),
                format!(
                    "need 0 < lower <= initial <= upper (finite), got {} <= {} <= {}",
                    u.lower, u.initial, u.upper
                ),
            ));
        }
        out.push(Unknown {
            parameter,
            initial: u.initial,
            lower: u.lower,
            upper: u.upper,
        });
    }
    Ok(out)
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
    pub fn contact(&self, bench: &Bench) -> ContactFriction {
        ContactFriction {
            position_m: self.position_m,
            law: bench.bearing_friction(self.level_n_m),
            active_from_s: self.active_from_s,
            active_until_s: self.active_until_s,
        }
    }
}

/// Checks `[[truth_contact]]` against the shaft length.
pub fn validate_contacts(contacts: &[ContactSpec], shaft_length_m: f64) -> Result<(), KeyError> {
    if contacts.len() > MAX_CONTACTS {
        return Err(("truth_contact".into(), "at most 4 contacts".into()));
    }
    for c in contacts {
        if !(c.position_m.is_finite() && c.position_m > 0.0 && c.position_m < shaft_length_m) {
            return Err((
                "truth_contact".into(),
                format!(
                    "position_m = {} must lie inside the shaft (0, {shaft_length_m}) m",
                    c.position_m
                ),
            ));
        }
        if !(c.level_n_m.is_finite() && c.level_n_m >= 0.0) {
            return Err((
                "truth_contact".into(),
                format!("level_n_m = {} must be finite and >= 0", c.level_n_m),
            ));
        }
    }
    Ok(())
}

/// Prefixes a section to a key error.
pub fn in_section(section: &str) -> impl Fn(KeyError) -> KeyError + '_ {
    move |(k, r)| {
        if k.is_empty() {
            (section.to_string(), r)
        } else {
            (format!("{section}.{k}"), r)
        }
    }
}
