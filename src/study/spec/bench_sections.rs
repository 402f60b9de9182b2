//! The bench's own sections of a study file: `[bench]`, `[experiment]`, `[estimator]`,
//! `[truth_model]` and `[[truth_contact]]`, and how a bench record is read and checked.

use std::path::Path;

use serde::de::{self, MapAccess};
use serde::ser::SerializeMap;

use super::common::{in_section, BenchRef, ExperimentSection, KeyError};
use super::sections::{
    ContactSpec, InformationDefaults, InformationPlan, InformationSection, MeasurementSection,
    NoiseKey, NoiseModel, NoiseSection,
};
use super::tasks::{DataSource, PlantSections, Task};
use crate::coupled::parameters::{BenchParameter, MAX_CONTACTS};
use crate::forward::build::OperatorChoice;
use crate::forward::Channel;
use crate::measurement::{MeasuredData, Measurement};

/// The bench's sections of a study file.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchSections {
    /// `[bench]`.
    pub bench: BenchRef,
    /// `[experiment]`: the protocol (default: 4 V, 3 s, 1 ms samples, no clamp).
    pub experiment: ExperimentSection,
    /// `[estimator]`.
    pub estimator: Option<OperatorChoice>,
    /// `[truth_model]`: the finer model of synthetic data.
    pub truth_model: Option<OperatorChoice>,
    /// `[[truth_contact]]`: rubbing contacts of the truth.
    pub truth_contact: Vec<ContactSpec>,
}

/// [`BenchSections`] while a file is read.
#[derive(Debug, Default)]
pub struct BenchSectionsBuilder {
    bench: Option<BenchRef>,
    experiment: Option<ExperimentSection>,
    estimator: Option<OperatorChoice>,
    truth_model: Option<OperatorChoice>,
    truth_contact: Option<Vec<ContactSpec>>,
}

/// The bench's sensors: σ_i [A], σ_ω [rad/s] (both to be given), the drive encoder.
const BENCH_NOISE: [NoiseKey; 2] = [
    NoiseKey {
        key: "current_sigma_a",
        channel: Channel::Current,
        fraction: false,
        default: None,
    },
    NoiseKey {
        key: "drive_speed_sigma_rad_s",
        channel: Channel::DriveSpeed,
        fraction: false,
        default: None,
    },
];

impl PlantSections for BenchSections {
    fn information_spec(spec: &crate::study::StudySpec) -> Option<&super::InformationSpec<Self>> {
        match spec {
            crate::study::StudySpec::InformationLimit(s) => Some(s),
            _ => None,
        }
    }

    type Parameter = BenchParameter;
    type Builder = BenchSectionsBuilder;
    const SECTIONS: &'static [&'static str] = &[
        "bench",
        "experiment",
        "estimator",
        "truth_model",
        "truth_contact",
    ];
    const SUBJECT: &'static str = "bench";

    fn accept<'de, A: MapAccess<'de>>(
        b: &mut Self::Builder,
        key: &str,
        map: &mut A,
    ) -> Result<(), A::Error> {
        match key {
            "bench" => b.bench = Some(map.next_value()?),
            "experiment" => b.experiment = Some(map.next_value()?),
            "estimator" => b.estimator = Some(map.next_value()?),
            "truth_model" => b.truth_model = Some(map.next_value()?),
            "truth_contact" => b.truth_contact = Some(map.next_value()?),
            other => return Err(de::Error::unknown_field(other, Self::SECTIONS)),
        }
        Ok(())
    }

    fn finish<E: de::Error>(b: Self::Builder) -> Result<Self, E> {
        Ok(Self {
            bench: b.bench.ok_or_else(|| E::missing_field("bench"))?,
            experiment: b.experiment.unwrap_or_default(),
            estimator: b.estimator,
            truth_model: b.truth_model,
            truth_contact: b.truth_contact.unwrap_or_default(),
        })
    }

    fn serialize_into<M: SerializeMap>(&self, map: &mut M) -> Result<(), M::Error> {
        map.serialize_entry("bench", &self.bench)?;
        map.serialize_entry("experiment", &self.experiment)?;
        if let Some(e) = &self.estimator {
            map.serialize_entry("estimator", e)?;
        }
        if let Some(t) = &self.truth_model {
            map.serialize_entry("truth_model", t)?;
        }
        if !self.truth_contact.is_empty() {
            map.serialize_entry("truth_contact", &self.truth_contact)?;
        }
        Ok(())
    }

    fn has_truth(&self) -> bool {
        self.truth_model.is_some()
    }

    fn validate(
        &mut self,
        task: Task,
        source: DataSource,
        study_file: &Path,
        length_m: f64,
    ) -> Result<(), KeyError> {
        self.experiment
            .validate(study_file)
            .map_err(in_section("experiment"))?;
        let uses_estimator = matches!(task, Task::Estimate | Task::Localize);
        match (&self.estimator, uses_estimator) {
            (Some(e), true) => e.validate().map_err(in_section("estimator"))?,
            (None, true) => return Err(("estimator".into(), "missing section [estimator]".into())),
            (Some(_), false) => {
                return Err((
                    "estimator".into(),
                    "not used by this kind; remove it".into(),
                ))
            }
            (None, false) => {}
        }
        match (source, &self.truth_model) {
            (DataSource::Truth, Some(t)) => t.validate().map_err(in_section("truth_model"))?,
            (DataSource::Truth, None) => {
                return Err(("truth_model".into(), "missing section [truth_model]".into()))
            }
            (DataSource::Record, _) => {
                if !self.truth_contact.is_empty() {
                    return Err((
                        "truth_contact".into(),
                        "contacts of generated data need [truth_model]".into(),
                    ));
                }
            }
        }
        if self.truth_contact.len() > MAX_CONTACTS {
            return Err(("truth_contact".into(), "at most 4 contacts".into()));
        }
        for c in &self.truth_contact {
            c.validate("position_m", length_m, true)
                .map_err(|(k, r)| ("truth_contact".to_string(), format!("{k}: {r}")))?;
        }
        Ok(())
    }

    fn noise(&self, noise: &mut NoiseSection, weights: bool) -> Result<NoiseModel, KeyError> {
        noise.resolve(&BENCH_NOISE, 0, true, weights)
    }

    fn check_record(&self, m: &MeasurementSection, noise: &NoiseModel) -> Result<(), KeyError> {
        read_bench_record(m, noise).map(|_| ())
    }

    fn information_plan(
        info: &mut InformationSection,
        length_m: f64,
    ) -> Result<InformationPlan<BenchParameter>, KeyError> {
        info.plan(
            length_m,
            InformationDefaults {
                nuisance: &BenchParameter::ALL,
                nuisance_sets: &[&["armature_resistance_ohm", "drive_friction_n_m"]],
                friction: None,
                levels_n_m: &[0.02, 0.05],
            },
        )
    }

    fn estimable() -> Vec<BenchParameter> {
        let mut all = BenchParameter::ALL.to_vec();
        for k in 0..MAX_CONTACTS {
            all.extend([
                BenchParameter::ContactPositionM(k),
                BenchParameter::ContactLevelNm(k),
            ]);
        }
        all
    }
}

/// Reads a bench record (`time_s, voltage_v` and at least one of `current_a,
/// drive_speed_rad_s`) with the requested channels, keeps `window_s` (the model still runs
/// from t = 0, as the experiment is written in the record's time) and weights it by `noise`
/// (keys relative to `[measurement]`).
pub fn read_bench_record(
    m: &MeasurementSection,
    noise: &NoiseModel,
) -> Result<MeasuredData, KeyError> {
    if m.start.is_some() {
        return Err((
            "start".into(),
            "the bench starts as its [experiment] says (from rest at t = 0); remove `start`".into(),
        ));
    }
    let mut record = Measurement::read(&m.file).map_err(|e| ("file".to_string(), e.to_string()))?;
    if let Some(ch) = &m.channels {
        if !ch.iter().any(|c| record.channel(*c).is_some()) {
            return Err((
                "channels".into(),
                "none of these channels is in the measurement file".into(),
            ));
        }
        record.retain_channels(ch);
    }
    let keep = m.window_indices(&record.time_s)?;
    if keep.len() < record.len() {
        let pick = |v: &[f64]| keep.iter().map(|&k| v[k]).collect::<Vec<f64>>();
        record.time_s = pick(&record.time_s);
        record.voltage_v = pick(&record.voltage_v);
        record.current_a = record.current_a.as_deref().map(pick);
        record.drive_speed_rad_s = record.drive_speed_rad_s.as_deref().map(pick);
    }
    MeasuredData::new(&record, |c| noise.sigma(c, &[]).unwrap_or(f64::NAN))
        .map_err(|e| ("file".to_string(), format!("{}: {e}", m.file.display())))
}
