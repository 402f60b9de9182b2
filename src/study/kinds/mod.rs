//! One module per task: each turns its typed spec into the library's inputs and the library's
//! result into tables, notes and recording items ([`StudyOutput`]). The inverse tasks
//! (`estimate`, `localization`, `information`, `synthetic`) are written once over the plant
//! seam ([`crate::study::plant::Plant`]) and run on the bench and on a string alike. No files
//! here: the runner writes them.

pub mod clamp;
pub mod design;
pub mod estimate;
pub mod field;
pub mod frequencies;
pub mod information;
pub mod inverse_common;
pub mod localization;
pub mod lumped;
pub mod model_selection;
pub mod rig;
pub mod stick_slip;
pub mod stick_slip_reference;
pub mod synthetic;

use crate::error::Error;
use crate::study::output::StudyOutput;
use crate::study::plant::bench::BenchPlant;
use crate::study::plant::string::StringPlant;
use crate::study::{Study, StudySpec};

/// Computes a study's results without touching the file system.
pub fn execute(study: &Study) -> Result<StudyOutput, Error> {
    match &study.spec {
        StudySpec::NaturalFrequencies(s) => frequencies::natural_frequencies(study, s),
        StudySpec::FrictionLaw(s) => frequencies::friction_law(study, s),
        StudySpec::LumpedFrequencyFit(s) => lumped::lumped_frequency_fit(study, s),
        StudySpec::DampingFit(s) => lumped::damping_fit(study, s),
        StudySpec::ClampTest(s) => clamp::clamp_test(study, s),
        StudySpec::SyntheticMeasurement(s) => synthetic::run::<BenchPlant>(study, s),
        StudySpec::Estimate(s) => estimate::run::<BenchPlant>(study, s),
        StudySpec::ContactLocalization(s) => localization::run::<BenchPlant>(study, s),
        StudySpec::InformationLimit(s) => information::run::<BenchPlant>(study, s),
        StudySpec::StringFrequencies(s) => field::string_frequencies(study, s),
        StudySpec::StringDepthSweep(s) => field::string_depth_sweep(study, s),
        StudySpec::StickSlip(s) => stick_slip::stick_slip(study, s),
        StudySpec::FieldEstimate(s) => estimate::run::<StringPlant>(study, s),
        StudySpec::FieldInformation(s) => information::run::<StringPlant>(study, s),
        StudySpec::FieldLocalize(s) => localization::run::<StringPlant>(study, s),
        StudySpec::Design(s) => design::run::<BenchPlant>(study, s),
        StudySpec::FieldDesign(s) => design::run::<StringPlant>(study, s),
        StudySpec::RigIdentify(s) => rig::run(study, s),
    }
}
