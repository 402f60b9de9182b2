//! The synthetic-record task (`synthetic_measurement`): the plant's truth (a finer model) read
//! by its sensors with seeded noise writes a record file and its truth.

use crate::error::Error;
use crate::study::output::StudyOutput;
use crate::study::plant::Plant;
use crate::study::spec::{PlantSections, SyntheticSpec};
use crate::study::Study;

/// Runs the synthetic-record task on plant `P`.
pub fn run<P: Plant>(
    study: &Study,
    spec: &SyntheticSpec<P::Sections>,
) -> Result<StudyOutput, Error> {
    let plant = P::new(study, &spec.plant)?;
    let mut out = StudyOutput::default();
    let noise = spec
        .plant
        .noise(&mut spec.noise.clone(), false)
        .map_err(|(k, r)| Error::Run(format!("noise.{k}: {r}")))?;
    let (_, protocol) = plant
        .protocols()?
        .into_iter()
        .next()
        .ok_or_else(|| Error::Run("no protocol".into()))?;
    let record = plant.synthesize(
        &protocol,
        &plant.truth_contacts(),
        &noise,
        noise.seed,
        "data",
        &mut out,
    )?;
    let mut tables = Vec::new();
    tables.extend(record.table);
    tables.extend(record.truth.map(|t| t.table()));
    out.tables.splice(0..0, tables);
    Ok(out)
}
