//! Typed specs of the inverse study kinds: `synthetic_measurement`, `estimate`,
//! `contact_localization`. The algorithm settings are the inverse layer's own structs
//! ([`EstimationSettings`], [`LocalizationSettings`]), so every knob a study can set is the one
//! the library uses, and the manifest records it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::common::{
    in_section, unknowns_of, validate_contacts, BenchRef, ContactSpec, ExperimentSection, KeyError,
    MeasurementSection, NoiseSection, StudyHeader, UnknownSpec,
};
use crate::coupled::parameters::BenchParameter;
use crate::forward::build::OperatorChoice;
use crate::input::resolve_relative;
use crate::inverse::estimation::EstimationSettings;
use crate::inverse::localization::LocalizationSettings;
use crate::measurement::Measurement;
use crate::study::sweep::SweepSection;

/// Study kind `synthetic_measurement`: a finer model plus seeded noise writes a measurement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SyntheticMeasurementSpec {
    /// `[study]`.
    pub study: StudyHeader,
    /// `[bench]`: the true bench.
    pub bench: BenchRef,
    /// `[experiment]`: the protocol.
    #[serde(default)]
    pub experiment: ExperimentSection,
    /// `[truth_model]`: the finer forward model.
    pub truth_model: OperatorChoice,
    /// `[noise]`: the sensors.
    pub noise: NoiseSection,
    /// `[[truth_contact]]`: rubbing contacts of the truth.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub truth_contact: Vec<ContactSpec>,
    /// `[sweep]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSection>,
}

impl SyntheticMeasurementSpec {
    /// The sections besides `[study]`, `[bench]`, `[sweep]`.
    pub const SECTIONS: &'static [&'static str] =
        &["experiment", "truth_model", "noise", "truth_contact"];

    /// Checks the values.
    pub fn validate(&mut self, study_file: &Path, shaft_length_m: f64) -> Result<(), KeyError> {
        self.experiment
            .validate(study_file)
            .map_err(in_section("experiment"))?;
        self.truth_model
            .validate()
            .map_err(in_section("truth_model"))?;
        self.noise.validate().map_err(in_section("noise"))?;
        validate_contacts(&self.truth_contact, shaft_length_m)
    }
}

/// Study kind `estimate` (inverse problem I).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimateSpec {
    /// `[study]`.
    pub study: StudyHeader,
    /// `[bench]`: the bench the unknowns start from.
    pub bench: BenchRef,
    /// `[experiment]`: the protocol the data came from.
    pub experiment: ExperimentSection,
    /// `[measurement]`.
    pub measurement: MeasurementSection,
    /// `[estimator]`: the forward model to estimate with.
    pub estimator: OperatorChoice,
    /// `[noise]`: the misfit weights.
    pub noise: NoiseSection,
    /// `[unknowns]`: parameter name → `{ initial, lower, upper }`.
    pub unknowns: BTreeMap<String, UnknownSpec>,
    /// `[estimation]`: the algorithm.
    #[serde(default)]
    pub estimation: EstimationSettings,
    /// `[sweep]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSection>,
}

fn weights_positive(noise: &NoiseSection) -> Result<(), KeyError> {
    noise.validate().map_err(in_section("noise"))?;
    if noise.current_sigma_a <= 0.0 || noise.drive_speed_sigma_rad_s <= 0.0 {
        return Err((
            "noise".into(),
            "the misfit weights 1/sigma need sigma > 0".into(),
        ));
    }
    Ok(())
}

impl EstimateSpec {
    /// The sections besides `[study]`, `[bench]`, `[sweep]`.
    pub const SECTIONS: &'static [&'static str] = &[
        "experiment",
        "measurement",
        "estimator",
        "noise",
        "unknowns",
        "estimation",
    ];

    /// Checks the values (and reads the measurement file).
    pub fn validate(&mut self, study_file: &Path) -> Result<(), KeyError> {
        self.experiment
            .validate(study_file)
            .map_err(in_section("experiment"))?;
        self.estimator.validate().map_err(in_section("estimator"))?;
        weights_positive(&self.noise)?;
        self.measurement
            .validate(study_file)
            .map_err(in_section("measurement"))?;
        if self.unknowns.is_empty() {
            return Err(("unknowns".into(), "name at least one parameter".into()));
        }
        unknowns_of(&self.unknowns).map_err(in_section("unknowns"))?;
        self.estimation.validate().map_err(in_section("estimation"))
    }
}

/// `[calibration]` of a localization: a contact-free run of the same protocol (the bench before
/// it rubs). Every nuisance unknown is fitted to it first; those in `held` are then fixed for
/// the localization, their calibration uncertainty carried into the contact's intervals as a
/// consider covariance. Between J2 and J1 the contact and the two rotor bearings act alike on
/// what the motor sees, so these are the rotor bearing levels.
///
/// The run comes from `measurement`, or, with generated data (`[truth_model]`), is generated
/// too: the truth model without its contacts, read by the same sensors with `noise_seed`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationSection {
    /// The contact-free measurement, relative to the study file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measurement: Option<PathBuf>,
    /// Noise seed of a generated calibration run (default: the data's seed + 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_seed: Option<u64>,
    /// The nuisance unknowns held at their calibrated values.
    #[serde(default)]
    pub held: Vec<String>,
}

/// Study kind `contact_localization` (inverse problem II). The data come from a file
/// (`[measurement]`) or are generated in the run (`[truth_model]` + `[[truth_contact]]`, with
/// `[noise]` as the sensors).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactLocalizationSpec {
    /// `[study]`.
    pub study: StudyHeader,
    /// `[bench]`.
    pub bench: BenchRef,
    /// `[experiment]`: the protocol.
    pub experiment: ExperimentSection,
    /// `[measurement]` (data from a file).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measurement: Option<MeasurementSection>,
    /// `[truth_model]` (data generated in the run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth_model: Option<OperatorChoice>,
    /// `[[truth_contact]]` of the generated data.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub truth_contact: Vec<ContactSpec>,
    /// `[estimator]`.
    pub estimator: OperatorChoice,
    /// `[noise]`: the misfit weights (and the sensors of generated data).
    pub noise: NoiseSection,
    /// `[unknowns]`: the nuisance parameters (the contact is what is estimated).
    #[serde(default)]
    pub unknowns: BTreeMap<String, UnknownSpec>,
    /// `[calibration]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<CalibrationSection>,
    /// `[localization]`: the algorithm.
    #[serde(default)]
    pub localization: LocalizationSettings,
    /// `[sweep]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSection>,
}

impl ContactLocalizationSpec {
    /// The sections besides `[study]`, `[bench]`, `[sweep]`.
    pub const SECTIONS: &'static [&'static str] = &[
        "experiment",
        "measurement",
        "truth_model",
        "truth_contact",
        "estimator",
        "noise",
        "unknowns",
        "calibration",
        "localization",
    ];

    /// Checks the values (and reads the measurement files).
    pub fn validate(&mut self, study_file: &Path, shaft_length_m: f64) -> Result<(), KeyError> {
        self.experiment
            .validate(study_file)
            .map_err(in_section("experiment"))?;
        self.estimator.validate().map_err(in_section("estimator"))?;
        weights_positive(&self.noise)?;
        match (&mut self.measurement, &self.truth_model) {
            (Some(_), Some(_)) => {
                return Err((
                    "measurement".into(),
                    "give either [measurement] (data from a file) or [truth_model] (data generated in the run), not both".into(),
                ))
            }
            (None, None) => {
                return Err((
                    "measurement".into(),
                    "missing section [measurement] with `file = \"...\"` (or [truth_model] to generate the data)".into(),
                ))
            }
            (Some(m), None) => m.validate(study_file).map_err(in_section("measurement"))?,
            (None, Some(t)) => t.validate().map_err(in_section("truth_model"))?,
        }
        validate_contacts(&self.truth_contact, shaft_length_m)?;
        if !self.truth_contact.is_empty() && self.truth_model.is_none() {
            return Err((
                "truth_contact".into(),
                "contacts of generated data need [truth_model]".into(),
            ));
        }
        let unknowns = unknowns_of(&self.unknowns).map_err(in_section("unknowns"))?;
        if let Some(u) = unknowns.iter().find(|u| {
            matches!(
                u.parameter,
                BenchParameter::ContactPositionM(_) | BenchParameter::ContactLevelNm(_)
            )
        }) {
            return Err((
                format!("unknowns.{}", u.parameter.name()),
                "the contact is what the localization estimates; list only nuisance parameters here".into(),
            ));
        }
        if let Some(c) = &mut self.calibration {
            match (&c.measurement, &self.truth_model) {
                (Some(m), _) => {
                    let file = resolve_relative(study_file, &m.to_string_lossy());
                    if !file.is_file() {
                        return Err((
                            "calibration.measurement".into(),
                            format!("{} does not exist", file.display()),
                        ));
                    }
                    Measurement::read(&file)
                        .map_err(|e| ("calibration.measurement".to_string(), e.to_string()))?;
                    c.measurement = Some(file);
                }
                (None, Some(_)) => {}
                (None, None) => {
                    return Err((
                        "calibration".into(),
                        "missing `measurement` (the contact-free run; it can be generated only with [truth_model])".into(),
                    ))
                }
            }
            if c.measurement.is_some() && c.noise_seed.is_some() {
                return Err((
                    "calibration.noise_seed".into(),
                    "only for a generated calibration run (no `measurement`)".into(),
                ));
            }
            for name in &c.held {
                if !self.unknowns.contains_key(name) {
                    return Err((
                        "calibration.held".into(),
                        format!("`{name}` is not one of the [unknowns]"),
                    ));
                }
            }
        }
        self.localization
            .validate()
            .map_err(in_section("localization"))
    }

    /// The held parameters of the calibration.
    pub fn held(&self) -> Vec<BenchParameter> {
        self.calibration
            .iter()
            .flat_map(|c| &c.held)
            .filter_map(|n| BenchParameter::from_name(n))
            .collect()
    }
}

/// `[information]`: where along the shaft and at which levels the Cramér–Rao bound of the
/// contact position is computed, and which nuisance parameters the data must pay for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InformationSection {
    /// Positions evenly spaced over this range (fractions of l).
    #[serde(default = "default_information_range")]
    pub range: [f64; 2],
    /// Number of positions.
    #[serde(default = "default_information_points")]
    pub points: usize,
    /// Extra positions [m] (e.g. next to J2 and the drive).
    #[serde(default)]
    pub extra_positions_m: Vec<f64>,
    /// Contact levels [N·m].
    #[serde(default = "default_information_levels")]
    pub levels_n_m: Vec<f64>,
    /// Sets of nuisance parameters estimated with the contact (each a list of names; the
    /// others are known). One row per position, level and set.
    #[serde(default = "default_nuisance_sets")]
    pub nuisance_sets: Vec<Vec<String>>,
}

fn default_information_range() -> [f64; 2] {
    [0.03, 0.97]
}
fn default_information_points() -> usize {
    48
}
fn default_information_levels() -> Vec<f64> {
    vec![0.02, 0.05]
}
fn default_nuisance_sets() -> Vec<Vec<String>> {
    vec![vec![
        "armature_resistance_ohm".to_string(),
        "drive_friction_n_m".to_string(),
    ]]
}

impl Default for InformationSection {
    fn default() -> Self {
        Self {
            range: default_information_range(),
            points: default_information_points(),
            extra_positions_m: vec![],
            levels_n_m: default_information_levels(),
            nuisance_sets: default_nuisance_sets(),
        }
    }
}

impl InformationSection {
    /// The positions [m] on a shaft of length `l`, sorted.
    pub fn positions_m(&self, l: f64) -> Vec<f64> {
        let mut x: Vec<f64> = (0..self.points)
            .map(|k| {
                l * (self.range[0]
                    + (self.range[1] - self.range[0]) * k as f64 / (self.points - 1) as f64)
            })
            .collect();
        x.extend(&self.extra_positions_m);
        x.sort_by(f64::total_cmp);
        x
    }
}

/// Study kind `information_limit`: the Cramér–Rao bound of the contact position along the
/// shaft, from the Fisher information of the truth model for the protocol and the noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InformationLimitSpec {
    /// `[study]`.
    pub study: StudyHeader,
    /// `[bench]`: the true bench.
    pub bench: BenchRef,
    /// `[experiment]`: the protocol.
    #[serde(default)]
    pub experiment: ExperimentSection,
    /// `[truth_model]`: the model whose information is computed.
    pub truth_model: OperatorChoice,
    /// `[noise]`: σ per channel (the channels used).
    pub noise: NoiseSection,
    /// `[information]`.
    #[serde(default)]
    pub information: InformationSection,
    /// `[sweep]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepSection>,
}

impl InformationLimitSpec {
    /// The sections besides `[study]`, `[bench]`, `[sweep]`.
    pub const SECTIONS: &'static [&'static str] =
        &["experiment", "truth_model", "noise", "information"];

    /// Checks the values.
    pub fn validate(&mut self, study_file: &Path, shaft_length_m: f64) -> Result<(), KeyError> {
        self.experiment
            .validate(study_file)
            .map_err(in_section("experiment"))?;
        self.truth_model
            .validate()
            .map_err(in_section("truth_model"))?;
        weights_positive(&self.noise)?;
        let i = &self.information;
        if !(i.range[0] > 0.0 && i.range[0] < i.range[1] && i.range[1] < 1.0) {
            return Err((
                "information.range".into(),
                "need 0 < range[0] < range[1] < 1 (fractions of l)".into(),
            ));
        }
        if !(2..=1000).contains(&i.points) {
            return Err(("information.points".into(), "must lie in 2..=1000".into()));
        }
        if let Some(x) = i
            .extra_positions_m
            .iter()
            .find(|x| !(x.is_finite() && **x > 0.0 && **x < shaft_length_m))
        {
            return Err((
                "information.extra_positions_m".into(),
                format!("{x} must lie inside the shaft (0, {shaft_length_m}) m"),
            ));
        }
        if i.levels_n_m.is_empty() || i.levels_n_m.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err((
                "information.levels_n_m".into(),
                "list levels, each finite and > 0".into(),
            ));
        }
        if i.nuisance_sets.is_empty() {
            return Err((
                "information.nuisance_sets".into(),
                "list at least one set (an empty set: every nuisance known)".into(),
            ));
        }
        for set in &i.nuisance_sets {
            for name in set {
                match BenchParameter::from_name(name) {
                    Some(
                        BenchParameter::ContactPositionM(_) | BenchParameter::ContactLevelNm(_),
                    )
                    | None => {
                        return Err((
                            "information.nuisance_sets".into(),
                            format!("`{name}` is not a nuisance parameter of the bench"),
                        ))
                    }
                    Some(_) => {}
                }
            }
        }
        Ok(())
    }
}
