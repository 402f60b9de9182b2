//! Typed study specs: `[study].kind` is read first, then the whole file is deserialized into
//! that kind's struct with unknown keys rejected. A section another kind uses is named as such;
//! every error names the file, the key and the line.

pub mod bench_sections;
pub mod common;
pub mod design;
pub mod field_kinds;
pub mod forward_kinds;
pub mod rig;
pub mod sections;
pub mod string_sections;
pub mod tasks;

use std::path::{Path, PathBuf};

use serde::Deserialize;

pub use bench_sections::BenchSections;
use common::{BenchRef, KeyError};
pub use common::{StudyHeader, StudyKind};
pub use field_kinds::{StickSlipSpec, StringDepthSweepSpec, StringFrequenciesSpec, StringRef};
pub use forward_kinds::{
    ClampTestSpec, DampingFitSpec, FrictionLawSpec, LumpedFrequencyFitSpec, NaturalFrequenciesSpec,
};
pub use rig::{RigIdentifySpec, RigSection};
pub use string_sections::StringSections;
pub use tasks::{
    DesignSpec, EstimateSpec, InformationSpec, LocalizeSpec, PlantSections, SyntheticSpec,
};

use crate::error::InputError;
use crate::input::TomlDocument;
use crate::study::sweep::SweepSection;

/// A study of one kind, every section typed.
#[derive(Debug, Clone, PartialEq)]
pub enum StudySpec {
    /// `natural_frequencies`.
    NaturalFrequencies(NaturalFrequenciesSpec),
    /// `friction_law`.
    FrictionLaw(FrictionLawSpec),
    /// `lumped_frequency_fit`.
    LumpedFrequencyFit(LumpedFrequencyFitSpec),
    /// `damping_fit`.
    DampingFit(DampingFitSpec),
    /// `clamp_test`.
    ClampTest(ClampTestSpec),
    /// `synthetic_measurement`.
    SyntheticMeasurement(SyntheticSpec<BenchSections>),
    /// `estimate`.
    Estimate(EstimateSpec<BenchSections>),
    /// `contact_localization`.
    ContactLocalization(LocalizeSpec<BenchSections>),
    /// `information_limit`.
    InformationLimit(InformationSpec<BenchSections>),
    /// `string_frequencies`.
    StringFrequencies(StringFrequenciesSpec),
    /// `string_depth_sweep`.
    StringDepthSweep(StringDepthSweepSpec),
    /// `stick_slip`.
    StickSlip(StickSlipSpec),
    /// `field_estimate`.
    FieldEstimate(EstimateSpec<StringSections>),
    /// `field_information`.
    FieldInformation(InformationSpec<StringSections>),
    /// `field_localize`.
    FieldLocalize(LocalizeSpec<StringSections>),
    /// `design`.
    Design(DesignSpec<BenchSections>),
    /// `field_design`.
    FieldDesign(DesignSpec<StringSections>),
    /// `rig_identify`.
    RigIdentify(RigIdentifySpec),
}

/// Runs `$body` with `$s` bound to the inner spec, whatever the kind.
macro_rules! each_kind {
    ($spec:expr, $s:ident => $body:expr) => {
        match $spec {
            StudySpec::NaturalFrequencies($s) => $body,
            StudySpec::FrictionLaw($s) => $body,
            StudySpec::LumpedFrequencyFit($s) => $body,
            StudySpec::DampingFit($s) => $body,
            StudySpec::ClampTest($s) => $body,
            StudySpec::SyntheticMeasurement($s) => $body,
            StudySpec::Estimate($s) => $body,
            StudySpec::ContactLocalization($s) => $body,
            StudySpec::InformationLimit($s) => $body,
            StudySpec::StringFrequencies($s) => $body,
            StudySpec::StringDepthSweep($s) => $body,
            StudySpec::StickSlip($s) => $body,
            StudySpec::FieldEstimate($s) => $body,
            StudySpec::FieldInformation($s) => $body,
            StudySpec::FieldLocalize($s) => $body,
            StudySpec::Design($s) => $body,
            StudySpec::FieldDesign($s) => $body,
            StudySpec::RigIdentify($s) => $body,
        }
    };
}

/// Every top-level section some kind reads.
const ALL_SECTIONS: &[&str] = &[
    "study",
    "bench",
    "sweep",
    "model",
    "solver",
    "outputs",
    "friction_curve",
    "fit",
    "damping",
    "clamp_test",
    "experiment",
    "truth_model",
    "estimator",
    "noise",
    "measurement",
    "unknowns",
    "estimation",
    "truth_contact",
    "calibration",
    "localization",
    "information",
    "string",
    "frequencies",
    "depths",
    "simulation",
    "protocol",
    "protocols",
    "calibrate",
    "design",
    "rig",
    "glitches",
    "windows",
    "identify",
];

#[derive(Deserialize)]
struct KindProbe {
    study: HeaderProbe,
}

#[derive(Deserialize)]
struct HeaderProbe {
    kind: StudyKind,
}

impl StudyKind {
    /// The sections this kind reads besides `[study]`, its subject and `[sweep]`.
    pub fn sections(self) -> Vec<&'static str> {
        match self {
            Self::NaturalFrequencies => NaturalFrequenciesSpec::SECTIONS.to_vec(),
            Self::FrictionLaw => FrictionLawSpec::SECTIONS.to_vec(),
            Self::LumpedFrequencyFit => LumpedFrequencyFitSpec::SECTIONS.to_vec(),
            Self::DampingFit => DampingFitSpec::SECTIONS.to_vec(),
            Self::ClampTest => ClampTestSpec::SECTIONS.to_vec(),
            Self::SyntheticMeasurement => SyntheticSpec::<BenchSections>::sections(),
            Self::Estimate => EstimateSpec::<BenchSections>::sections(),
            Self::ContactLocalization => LocalizeSpec::<BenchSections>::sections(),
            Self::InformationLimit => InformationSpec::<BenchSections>::sections(),
            Self::StringFrequencies => StringFrequenciesSpec::SECTIONS.to_vec(),
            Self::StringDepthSweep => StringDepthSweepSpec::SECTIONS.to_vec(),
            Self::StickSlip => StickSlipSpec::SECTIONS.to_vec(),
            Self::FieldEstimate => EstimateSpec::<StringSections>::sections(),
            Self::FieldInformation => InformationSpec::<StringSections>::sections(),
            Self::FieldLocalize => LocalizeSpec::<StringSections>::sections(),
            Self::Design => DesignSpec::<BenchSections>::sections(),
            Self::FieldDesign => DesignSpec::<StringSections>::sections(),
            Self::RigIdentify => RigIdentifySpec::SECTIONS.to_vec(),
        }
    }
}

impl StudySpec {
    /// Reads the kind, rejects sections of other kinds, and deserializes the whole document.
    pub fn parse(doc: &TomlDocument) -> Result<Self, InputError> {
        let kind = doc.deserialize::<KindProbe>()?.study.kind;
        for section in ALL_SECTIONS {
            let subject = kind.subject();
            let own =
                ["study", "sweep", subject].contains(section) || kind.sections().contains(section);
            if !own && doc.has_key(section) {
                return Err(doc.error(
                    section,
                    format!(
                        "section [{section}] is not used by kind `{}`; remove it",
                        kind.name()
                    ),
                ));
            }
        }
        if kind == StudyKind::RigIdentify {
            if !doc.has_key("rig") {
                return Err(doc.error(
                    "rig",
                    "missing section [rig] with `file = \"...\"` (the record) and its variables",
                ));
            }
        } else if kind.is_field() {
            if !doc.has_key("string") {
                return Err(doc.error(
                    "string",
                    "missing section [string] with `file = \"...\"` (a string file, e.g. data/strings/well_b.toml)",
                ));
            }
        } else if !doc.has_key("bench") {
            return Err(doc.error("bench", "missing section [bench] with `file = \"...\"`"));
        }
        Ok(match kind {
            StudyKind::NaturalFrequencies => Self::NaturalFrequencies(doc.deserialize()?),
            StudyKind::FrictionLaw => Self::FrictionLaw(doc.deserialize()?),
            StudyKind::LumpedFrequencyFit => Self::LumpedFrequencyFit(doc.deserialize()?),
            StudyKind::DampingFit => Self::DampingFit(doc.deserialize()?),
            StudyKind::ClampTest => Self::ClampTest(doc.deserialize()?),
            StudyKind::SyntheticMeasurement => Self::SyntheticMeasurement(doc.deserialize()?),
            StudyKind::Estimate => Self::Estimate(doc.deserialize()?),
            StudyKind::ContactLocalization => Self::ContactLocalization(doc.deserialize()?),
            StudyKind::InformationLimit => Self::InformationLimit(doc.deserialize()?),
            StudyKind::StringFrequencies => Self::StringFrequencies(doc.deserialize()?),
            StudyKind::StringDepthSweep => Self::StringDepthSweep(doc.deserialize()?),
            StudyKind::StickSlip => Self::StickSlip(doc.deserialize()?),
            StudyKind::FieldEstimate => Self::FieldEstimate(doc.deserialize()?),
            StudyKind::FieldInformation => Self::FieldInformation(doc.deserialize()?),
            StudyKind::FieldLocalize => Self::FieldLocalize(doc.deserialize()?),
            StudyKind::Design => Self::Design(doc.deserialize()?),
            StudyKind::FieldDesign => Self::FieldDesign(doc.deserialize()?),
            StudyKind::RigIdentify => Self::RigIdentify(doc.deserialize()?),
        })
    }

    /// The kind.
    pub fn kind(&self) -> StudyKind {
        self.header().kind
    }

    /// `[study]`.
    pub fn header(&self) -> &StudyHeader {
        each_kind!(self, s => &s.study)
    }

    /// `[study]`, mutable.
    pub fn header_mut(&mut self) -> &mut StudyHeader {
        each_kind!(self, s => &mut s.study)
    }

    /// `[bench]` (None for the field kinds).
    pub fn bench_ref(&self) -> Option<&BenchRef> {
        Some(match self {
            Self::NaturalFrequencies(s) => &s.bench,
            Self::FrictionLaw(s) => &s.bench,
            Self::LumpedFrequencyFit(s) => &s.bench,
            Self::DampingFit(s) => &s.bench,
            Self::ClampTest(s) => &s.bench,
            Self::SyntheticMeasurement(s) => &s.plant.bench,
            Self::Estimate(s) => &s.plant.bench,
            Self::ContactLocalization(s) => &s.plant.bench,
            Self::InformationLimit(s) => &s.plant.bench,
            Self::Design(s) => &s.plant.bench,
            Self::StringFrequencies(_)
            | Self::StringDepthSweep(_)
            | Self::StickSlip(_)
            | Self::FieldEstimate(_)
            | Self::FieldInformation(_)
            | Self::FieldLocalize(_)
            | Self::FieldDesign(_)
            | Self::RigIdentify(_) => return None,
        })
    }

    /// `[string]` (None for the bench kinds).
    pub fn string_ref(&self) -> Option<&StringRef> {
        match self {
            Self::StringFrequencies(s) => Some(&s.string),
            Self::StringDepthSweep(s) => Some(&s.string),
            Self::StickSlip(s) => Some(&s.string),
            Self::FieldEstimate(s) => Some(&s.plant.string),
            Self::FieldInformation(s) => Some(&s.plant.string),
            Self::FieldLocalize(s) => Some(&s.plant.string),
            Self::FieldDesign(s) => Some(&s.plant.string),
            _ => None,
        }
    }

    /// `[rig]` (None for the other kinds).
    pub fn rig_ref(&self) -> Option<&RigSection> {
        match self {
            Self::RigIdentify(s) => Some(&s.rig),
            _ => None,
        }
    }

    /// `[sweep]`, if any.
    pub fn sweep(&self) -> Option<&SweepSection> {
        each_kind!(self, s => s.sweep.as_ref())
    }

    /// The resolved study as TOML (every default filled in).
    pub fn to_toml(&self) -> Result<toml::Value, toml::ser::Error> {
        each_kind!(self, s => toml::Value::try_from(s))
    }

    /// Checks every value against the loaded bench (or string: `shaft_length_m` is then its
    /// measured depth), resolves relative files in place; returns the path of the reference
    /// tables, if the kind names one.
    pub fn validate(
        &mut self,
        study_file: &Path,
        shaft_length_m: f64,
    ) -> Result<Option<PathBuf>, KeyError> {
        match self {
            Self::NaturalFrequencies(s) => s.validate(study_file),
            Self::FrictionLaw(s) => s.validate().map(|_| None),
            Self::LumpedFrequencyFit(s) => s.validate(study_file),
            Self::DampingFit(s) => s.validate(study_file),
            Self::ClampTest(s) => s.validate(study_file).map(|_| None),
            Self::SyntheticMeasurement(s) => s.validate(study_file, shaft_length_m).map(|_| None),
            Self::Estimate(s) => s.validate(study_file, shaft_length_m).map(|_| None),
            Self::ContactLocalization(s) => s.validate(study_file, shaft_length_m).map(|_| None),
            Self::InformationLimit(s) => s.validate(study_file, shaft_length_m).map(|_| None),
            Self::StringFrequencies(s) => s.validate().map(|_| None),
            Self::StringDepthSweep(s) => s.validate().map(|_| None),
            Self::StickSlip(s) => s.validate(study_file).map(|_| None),
            Self::FieldEstimate(s) => s.validate(study_file, shaft_length_m).map(|_| None),
            Self::FieldInformation(s) => s.validate(study_file, shaft_length_m).map(|_| None),
            Self::FieldLocalize(s) => s.validate(study_file, shaft_length_m).map(|_| None),
            Self::Design(s) => s.validate(study_file, shaft_length_m).map(|_| None),
            Self::FieldDesign(s) => s.validate(study_file, shaft_length_m).map(|_| None),
            Self::RigIdentify(s) => s.validate(study_file).map(|_| None),
        }
    }
}
