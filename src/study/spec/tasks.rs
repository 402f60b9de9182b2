//! The inverse tasks' specs, one per task whatever the plant: [`EstimateSpec`],
//! [`LocalizeSpec`], [`InformationSpec`] and [`SyntheticSpec`], each generic over the plant's
//! own sections ([`PlantSections`]: `[bench]` with `[experiment]`, `[estimator]`,
//! `[truth_model]`, `[[truth_contact]]`; or `[string]` with `[protocol]`, `[estimator]`,
//! `[truth]`). The task's sections (`[measurement]`, `[noise]`, `[unknowns]`, `[calibration]`,
//! the algorithm's settings) are the same types for every plant.
//!
//! A study file is one flat TOML table, so a spec is read key by key: the task's keys into the
//! task's fields, the others handed to the plant's sections, each value deserialized in place
//! (errors keep the key and line); an unknown key is an error at that key.

use std::fmt::Debug;
use std::marker::PhantomData;
use std::path::Path;

use serde::de::{self, DeserializeSeed, MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::common::{in_section, KeyError, StudyHeader};
use super::sections::{
    CalibrationSection, InformationPlan, InformationSection, MeasurementSection, NoiseModel,
    NoiseSection, UnknownsSection,
};
use crate::forward::ModelParameter;
use crate::inverse::estimation::EstimationSettings;
use crate::inverse::localization::LocalizationSettings;
use crate::study::sweep::SweepSection;

/// Which inverse task a spec is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Task {
    /// Parameters from a record (inverse problem I).
    Estimate,
    /// Where a contact sits (inverse problem II).
    Localize,
    /// The Cramér–Rao bound of a contact's coordinate.
    Information,
    /// A synthetic record written from the truth.
    Synthetic,
}

/// Where a task's data come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataSource {
    /// A record file (`[measurement]`).
    Record,
    /// Generated in the run from the plant's truth (finer model + sensor noise).
    Truth,
}

/// A plant's own sections of a study file.
pub trait PlantSections: Clone + Debug + PartialEq + Send + Sync + Sized + 'static {
    /// The plant's parameters.
    type Parameter: ModelParameter;
    /// The sections while the file is read (every one optional).
    type Builder: Default;
    /// The plant's top-level sections.
    const SECTIONS: &'static [&'static str];
    /// The subject section (`bench`, `string`).
    const SUBJECT: &'static str;

    /// Reads the value of `key` (one of [`Self::SECTIONS`]) from `map`.
    fn accept<'de, A: MapAccess<'de>>(
        builder: &mut Self::Builder,
        key: &str,
        map: &mut A,
    ) -> Result<(), A::Error>;
    /// The sections read (the subject must have been).
    fn finish<E: de::Error>(builder: Self::Builder) -> Result<Self, E>;
    /// Writes the sections given into a map.
    fn serialize_into<M: SerializeMap>(&self, map: &mut M) -> Result<(), M::Error>;
    /// Whether the truth sections are given (the data can be generated).
    fn has_truth(&self) -> bool;
    /// Checks the sections for `task` with data from `source`, on a length of `length_m`;
    /// resolves relative files against `study_file`.
    fn validate(
        &mut self,
        task: Task,
        source: DataSource,
        study_file: &Path,
        length_m: f64,
    ) -> Result<(), KeyError>;
    /// Resolves `[noise]` (`weights`: the σ weight a misfit and must be > 0).
    fn noise(&self, noise: &mut NoiseSection, weights: bool) -> Result<NoiseModel, KeyError>;
    /// Reads `[measurement]`'s record now (a bad record is bad input), its window and start
    /// state checked (keys relative to `[measurement]`).
    fn check_record(&self, m: &MeasurementSection, noise: &NoiseModel) -> Result<(), KeyError>;
    /// The parameters `[unknowns]` may name.
    fn estimable() -> Vec<Self::Parameter>;
    /// The plan of an `[information]` (its defaults written back; keys relative to it).
    fn information_plan(
        info: &mut InformationSection,
        length_m: f64,
    ) -> Result<InformationPlan<Self::Parameter>, KeyError>;
    /// The information spec of this plant in `spec`, if it is one.
    fn information_spec(spec: &super::StudySpec) -> Option<&InformationSpec<Self>>;
}

/// A top-level key, checked while it is read (an unknown one is an error at its position).
struct KeySeed<'a> {
    allowed: &'a [&'a str],
}

impl<'de> DeserializeSeed<'de> for KeySeed<'_> {
    type Value = String;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<String, D::Error> {
        struct V<'a>(&'a [&'a str]);
        impl<'de> Visitor<'de> for V<'_> {
            type Value = String;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a section name")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<String, E> {
                if self.0.contains(&v) {
                    Ok(v.to_string())
                } else {
                    Err(E::custom(format!(
                        "unknown field `{v}`, expected one of {}",
                        self.0
                            .iter()
                            .map(|k| format!("`{k}`"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    )))
                }
            }
        }
        d.deserialize_identifier(V(self.allowed))
    }
}

/// Defines a task spec generic over the plant's sections: the struct, its key-by-key
/// deserialization and its serialization. `$req` fields must be given, `$opt` ones may be
/// left out (default), `$skip` ones are written only when set.
macro_rules! task_spec {
    (
        $(#[$meta:meta])*
        $name:ident {
            $( $(#[$fmeta:meta])* $field:ident : $ty:ty = $key:literal, $mode:ident; )*
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq)]
        pub struct $name<S: PlantSections> {
            /// `[study]`.
            pub study: StudyHeader,
            /// The plant's sections.
            pub plant: S,
            $( $(#[$fmeta])* pub $field: $ty, )*
            /// `[sweep]`.
            pub sweep: Option<SweepSection>,
        }

        impl<S: PlantSections> $name<S> {
            /// The task's own top-level sections.
            pub const TASK_SECTIONS: &'static [&'static str] = &[$($key),*];

            /// Every top-level section this spec reads besides `[study]`, the subject and
            /// `[sweep]`.
            pub fn sections() -> Vec<&'static str> {
                let mut s: Vec<&'static str> =
                    S::SECTIONS.iter().copied().filter(|k| *k != S::SUBJECT).collect();
                s.extend(Self::TASK_SECTIONS);
                s
            }
        }

        impl<'de, S: PlantSections> Deserialize<'de> for $name<S> {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                struct V<S>(PhantomData<S>);
                impl<'de, S: PlantSections> Visitor<'de> for V<S> {
                    type Value = $name<S>;
                    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                        f.write_str("a study file")
                    }
                    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
                        let mut allowed: Vec<&str> = vec!["study", "sweep"];
                        allowed.extend(S::SECTIONS);
                        allowed.extend($name::<S>::TASK_SECTIONS);
                        let mut study: Option<StudyHeader> = None;
                        let mut sweep: Option<SweepSection> = None;
                        let mut plant = S::Builder::default();
                        $( let mut $field: Option<task_spec!(@inner $ty, $mode)> = None; )*
                        while let Some(key) = map.next_key_seed(KeySeed { allowed: &allowed })? {
                            match key.as_str() {
                                "study" => study = Some(map.next_value()?),
                                "sweep" => sweep = Some(map.next_value()?),
                                $( $key => $field = Some(map.next_value()?), )*
                                other => S::accept(&mut plant, other, &mut map)?,
                            }
                        }
                        Ok($name {
                            study: study.ok_or_else(|| de::Error::missing_field("study"))?,
                            plant: S::finish(plant)?,
                            $( $field: task_spec!(@take $field, $key, $mode), )*
                            sweep,
                        })
                    }
                }
                d.deserialize_map(V::<S>(PhantomData))
            }
        }

        impl<S: PlantSections> Serialize for $name<S> {
            fn serialize<Z: Serializer>(&self, z: Z) -> Result<Z::Ok, Z::Error> {
                let mut map = z.serialize_map(None)?;
                map.serialize_entry("study", &self.study)?;
                self.plant.serialize_into(&mut map)?;
                $( task_spec!(@write map, self.$field, $key, $mode); )*
                if let Some(s) = &self.sweep {
                    map.serialize_entry("sweep", s)?;
                }
                map.end()
            }
        }
    };
    (@inner $ty:ty, req) => { $ty };
    (@inner $ty:ty, def) => { $ty };
    (@inner $ty:ty, opt) => { <$ty as OptionInner>::Inner };
    (@take $field:ident, $key:literal, req) => {
        $field.ok_or_else(|| de::Error::missing_field($key))?
    };
    (@take $field:ident, $key:literal, def) => { $field.unwrap_or_default() };
    (@take $field:ident, $key:literal, opt) => { $field };
    (@write $map:ident, $value:expr, $key:literal, req) => { $map.serialize_entry($key, &$value)?; };
    (@write $map:ident, $value:expr, $key:literal, def) => { $map.serialize_entry($key, &$value)?; };
    (@write $map:ident, $value:expr, $key:literal, opt) => {
        if let Some(v) = &$value {
            $map.serialize_entry($key, v)?;
        }
    };
}

/// The type inside an `Option` (for the `opt` fields of [`task_spec!`]).
pub trait OptionInner {
    /// `T` of `Option<T>`.
    type Inner;
}

impl<T> OptionInner for Option<T> {
    type Inner = T;
}

task_spec! {
    /// `estimate` / `field_estimate`: plant parameters from a record, or from synthetic data of
    /// the plant's truth.
    EstimateSpec {
        /// `[measurement]` (or synthetic data from the truth sections).
        measurement: Option<MeasurementSection> = "measurement", opt;
        /// `[noise]`: the sensors and the misfit weights.
        noise: NoiseSection = "noise", def;
        /// `[unknowns]`.
        unknowns: UnknownsSection = "unknowns", req;
        /// `[estimation]`: the algorithm.
        estimation: EstimationSettings = "estimation", def;
    }
}

task_spec! {
    /// `contact_localization` / `field_localize`: where a contact (a tight spot) sits, from a
    /// record or synthetic data, the nuisance estimated with it or calibrated on a contact-free
    /// run.
    LocalizeSpec {
        /// `[measurement]` (or synthetic data from the truth sections).
        measurement: Option<MeasurementSection> = "measurement", opt;
        /// `[noise]`.
        noise: NoiseSection = "noise", def;
        /// `[unknowns]`: the nuisance (the contact is what is estimated).
        unknowns: UnknownsSection = "unknowns", def;
        /// `[calibration]`.
        calibration: Option<CalibrationSection> = "calibration", opt;
        /// `calibrate = true`: calibrate every nuisance unknown on a generated contact-free
        /// run and hold it (shorthand for `[calibration]` with every unknown held).
        calibrate: Option<bool> = "calibrate", opt;
        /// `[localization]`: the algorithm.
        localization: LocalizationSettings = "localization", def;
    }
}

task_spec! {
    /// `information_limit` / `field_information`: the Cramér–Rao bound of a contact's
    /// coordinate from the truth's Fisher information, per protocol, level and nuisance set.
    InformationSpec {
        /// `[noise]`: σ per channel.
        noise: NoiseSection = "noise", def;
        /// `[information]`.
        information: InformationSection = "information", def;
    }
}

task_spec! {
    /// `design` / `field_design`: the protocol of a family (`[design]`) that makes the contact's
    /// coordinate cheapest to find: σ_CRB over the `[information]` prior, per protocol.
    DesignSpec {
        /// `[noise]`: σ per channel.
        noise: NoiseSection = "noise", def;
        /// `[information]`: the prior (coordinates, levels, the nuisance set free).
        information: InformationSection = "information", def;
        /// `[design]`: the family, the criterion, the limits.
        design: super::design::DesignSection = "design", def;
    }
}

task_spec! {
    /// `synthetic_measurement`: a record written from the plant's truth (finer model + seeded
    /// sensor noise).
    SyntheticSpec {
        /// `[noise]`: the sensors.
        noise: NoiseSection = "noise", def;
    }
}

/// Checks the data source: `[measurement]` or the truth sections, not both, not neither.
fn data_source<S: PlantSections>(
    plant: &S,
    measurement: Option<&MeasurementSection>,
) -> Result<DataSource, KeyError> {
    match (measurement.is_some(), plant.has_truth()) {
        (true, true) => Err((
            "measurement".into(),
            "give either [measurement] (a record) or the truth sections (data generated in the run), not both".into(),
        )),
        (false, false) => Err((
            "measurement".into(),
            "no data: give [measurement] with `file = \"...\"` (a record) or the truth sections to generate it".into(),
        )),
        (true, false) => Ok(DataSource::Record),
        (false, true) => Ok(DataSource::Truth),
    }
}

/// The record of `[measurement]`, resolved and read (a bad file is reported before anything
/// runs), or nothing for synthetic data.
fn check_measurement<S: PlantSections>(
    plant: &S,
    measurement: Option<&mut MeasurementSection>,
    noise: &NoiseModel,
    study_file: &Path,
) -> Result<(), KeyError> {
    if let Some(m) = measurement {
        m.resolve_files(study_file)
            .map_err(in_section("measurement"))?;
        plant
            .check_record(m, noise)
            .map_err(in_section("measurement"))?;
    }
    Ok(())
}

impl<S: PlantSections> EstimateSpec<S> {
    /// Checks the values (and reads the record).
    pub fn validate(&mut self, study_file: &Path, length_m: f64) -> Result<(), KeyError> {
        let source = data_source(&self.plant, self.measurement.as_ref())?;
        self.plant
            .validate(Task::Estimate, source, study_file, length_m)?;
        let noise = self
            .plant
            .noise(&mut self.noise, true)
            .map_err(in_section("noise"))?;
        check_measurement(&self.plant, self.measurement.as_mut(), &noise, study_file)?;
        if self.unknowns.is_empty() {
            return Err(("unknowns".into(), "name at least one parameter".into()));
        }
        self.unknowns
            .resolve(&S::estimable())
            .map_err(in_section("unknowns"))?;
        self.estimation.validate().map_err(in_section("estimation"))
    }
}

impl<S: PlantSections> LocalizeSpec<S> {
    /// Checks the values (and reads the records).
    pub fn validate(&mut self, study_file: &Path, length_m: f64) -> Result<(), KeyError> {
        let source = data_source(&self.plant, self.measurement.as_ref())?;
        self.plant
            .validate(Task::Localize, source, study_file, length_m)?;
        let noise = self
            .plant
            .noise(&mut self.noise, true)
            .map_err(in_section("noise"))?;
        check_measurement(&self.plant, self.measurement.as_mut(), &noise, study_file)?;
        let nuisance = self
            .unknowns
            .resolve(&S::estimable())
            .map_err(in_section("unknowns"))?;
        if let Some(u) = nuisance.iter().find(|u| u.parameter.contact().is_some()) {
            return Err((
                format!("unknowns.{}", u.parameter.name()),
                "the contact is what the localization estimates; list only nuisance parameters here".into(),
            ));
        }
        if self.calibrate == Some(true) {
            if self.calibration.is_some() {
                return Err((
                    "calibrate".into(),
                    "give `calibrate = true` or [calibration], not both".into(),
                ));
            }
            self.calibration = Some(CalibrationSection {
                held: nuisance
                    .iter()
                    .map(|u| u.parameter.name().to_string())
                    .collect(),
                ..Default::default()
            });
            self.calibrate = None;
        }
        if let Some(c) = &mut self.calibration {
            match (&c.measurement, source) {
                (Some(m), _) => {
                    let mut section = MeasurementSection {
                        file: m.clone(),
                        truth: None,
                        channels: None,
                        window_s: None,
                        start: None,
                    };
                    section
                        .resolve_files(study_file)
                        .map_err(|(_, r)| ("calibration.measurement".to_string(), r))?;
                    self.plant
                        .check_record(&section, &noise)
                        .map_err(|(_, r)| ("calibration.measurement".to_string(), r))?;
                    c.measurement = Some(section.file);
                }
                (None, DataSource::Truth) => {}
                (None, DataSource::Record) => {
                    return Err((
                        "calibration".into(),
                        "missing `measurement` (the contact-free run; it can be generated only from the truth sections)".into(),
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
                if !nuisance.iter().any(|u| u.parameter.name() == name) {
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

    /// The nuisance unknowns held after the calibration.
    pub fn held(&self) -> Vec<S::Parameter> {
        let estimable = S::estimable();
        self.calibration
            .iter()
            .flat_map(|c| &c.held)
            .filter_map(|n| estimable.iter().copied().find(|p| p.name() == n))
            .collect()
    }
}

/// Checks the sections of a bound (information, design): the plant for the truth, the noise
/// as weights, the `[information]` plan.
fn validate_bound<S: PlantSections>(
    plant: &mut S,
    noise: &mut NoiseSection,
    information: &mut InformationSection,
    study_file: &Path,
    length_m: f64,
) -> Result<(), KeyError> {
    plant.validate(Task::Information, DataSource::Truth, study_file, length_m)?;
    plant.noise(noise, true).map_err(in_section("noise"))?;
    S::information_plan(information, length_m).map_err(in_section("information"))?;
    Ok(())
}

impl<S: PlantSections> InformationSpec<S> {
    /// Checks the values.
    pub fn validate(&mut self, study_file: &Path, length_m: f64) -> Result<(), KeyError> {
        validate_bound(
            &mut self.plant,
            &mut self.noise,
            &mut self.information,
            study_file,
            length_m,
        )
    }
}

impl<S: PlantSections> DesignSpec<S> {
    /// Checks the values.
    pub fn validate(&mut self, study_file: &Path, length_m: f64) -> Result<(), KeyError> {
        validate_bound(
            &mut self.plant,
            &mut self.noise,
            &mut self.information,
            study_file,
            length_m,
        )?;
        self.design.validate().map_err(in_section("design"))?;
        if let Some(f) = self.design.localization_study.as_mut() {
            *f = crate::input::resolve_relative(study_file, &f.to_string_lossy());
            if !f.is_file() {
                return Err((
                    "design.localization_study".into(),
                    format!("{}: no such file", f.display()),
                ));
            }
        }
        Ok(())
    }
}

impl<S: PlantSections> SyntheticSpec<S> {
    /// Checks the values.
    pub fn validate(&mut self, study_file: &Path, length_m: f64) -> Result<(), KeyError> {
        if !self.plant.has_truth() {
            return Err((
                "truth_model".into(),
                "a synthetic record needs the truth sections".into(),
            ));
        }
        self.plant
            .validate(Task::Synthetic, DataSource::Truth, study_file, length_m)?;
        self.plant
            .noise(&mut self.noise, false)
            .map_err(in_section("noise"))?;
        Ok(())
    }
}
