//! One module per study kind: each turns its typed spec into the library's inputs and the
//! library's result into tables, notes and recording items ([`StudyOutput`]). No files here:
//! the runner writes them.

pub mod clamp;
pub mod estimate;
pub mod field;
pub mod frequencies;
pub mod information;
pub mod inverse_common;
pub mod localization;
pub mod lumped;
pub mod synthetic;

use crate::error::Error;
use crate::study::output::StudyOutput;
use crate::study::{Study, StudySpec};

/// Computes a study's results without touching the file system.
pub fn execute(study: &Study) -> Result<StudyOutput, Error> {
    match &study.spec {
        StudySpec::NaturalFrequencies(s) => frequencies::natural_frequencies(study, s),
        StudySpec::FrictionLaw(s) => frequencies::friction_law(study, s),
        StudySpec::LumpedFrequencyFit(s) => lumped::lumped_frequency_fit(study, s),
        StudySpec::DampingFit(s) => lumped::damping_fit(study, s),
        StudySpec::ClampTest(s) => clamp::clamp_test(study, s),
        StudySpec::SyntheticMeasurement(s) => synthetic::run(study, s),
        StudySpec::Estimate(s) => estimate::run(study, s),
        StudySpec::ContactLocalization(s) => localization::run(study, s),
        StudySpec::InformationLimit(s) => information::run(study, s),
        StudySpec::StringFrequencies(s) => field::string_frequencies(study, s),
        StudySpec::StringDepthSweep(s) => field::string_depth_sweep(study, s),
        StudySpec::StickSlip(s) => field::stick_slip(study, s),
        StudySpec::FieldEstimate(s) => field::field_estimate(study, s),
        StudySpec::FieldInformation(s) => field::field_information(study, s),
        StudySpec::FieldLocalize(s) => field::field_localize(study, s),
    }
}
