//! Sections shared by several study kinds: `[study]`, `[bench]`, the bench's protocol
//! (`[experiment]` and the protocol keys of `[clamp_test]`), and their checks. Every check
//! returns the offending key and the reason; the caller locates it in the file. The inverse
//! tasks' own sections are in [`super::sections`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::coupled::experiment::{Clamp, ClampMode, Experiment, InitialState};
use crate::coupled::voltage::VoltageProgram;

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
    /// The bench protocol of a family that makes a contact cheapest to locate.
    Design,
    /// The field protocol of a family that makes a tight spot cheapest to locate.
    FieldDesign,
    /// A test rig's real record: glitches masked, the rig model fitted per friction law,
    /// every window predicted.
    RigIdentify,
}

impl StudyKind {
    /// The section naming what the kind is about: `bench`, `string` or `rig`.
    pub fn subject(self) -> &'static str {
        if self.is_field() {
            "string"
        } else if self == Self::RigIdentify {
            "rig"
        } else {
            "bench"
        }
    }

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
                | Self::FieldDesign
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
            Self::Design => "design",
            Self::FieldDesign => "field_design",
            Self::RigIdentify => "rig_identify",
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
