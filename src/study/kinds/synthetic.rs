//! Study kind `synthetic_measurement`: a finer truth model and seeded sensor noise write a
//! measurement file and its truth ([`crate::synthetic`]).

use super::inverse_common::truth_table;
use crate::bench::Bench;
use crate::error::Error;
use crate::forward::build::OperatorChoice;
use crate::forward::Channel;
use crate::study::output::{RecordItem, StudyOutput};
use crate::study::spec::common::{ContactSpec, ExperimentSection, NoiseSection};
use crate::study::spec::SyntheticMeasurementSpec;
use crate::study::Study;
use crate::synthetic::{generate, SyntheticData};

/// Runs `synthetic_measurement`.
pub fn run(study: &Study, spec: &SyntheticMeasurementSpec) -> Result<StudyOutput, Error> {
    let mut out = StudyOutput::default();
    let data = synthesize(
        study.bench()?,
        &spec.experiment,
        &spec.truth_model,
        &spec.truth_contact,
        &spec.noise,
        &mut out,
    )?;
    out.tables
        .insert(0, data.measurement.to_table("measurement"));
    out.tables.insert(1, truth_table(&data.truth));
    Ok(out)
}

/// The data of `[truth_model]` + `[[truth_contact]]` read by `[noise]`, with the notes,
/// counters and recording of the truth.
pub fn synthesize(
    bench: &Bench,
    experiment: &ExperimentSection,
    truth_model: &OperatorChoice,
    contacts: &[ContactSpec],
    noise: &NoiseSection,
    out: &mut StudyOutput,
) -> Result<SyntheticData, Error> {
    let experiment = experiment.experiment().map_err(Error::Run)?;
    let mut model = truth_model.build(bench)?;
    for (k, c) in contacts.iter().enumerate() {
        model.add_contact(format!("contact{}", k + 1), c.contact(bench));
    }
    let data = generate(
        &model,
        &experiment,
        truth_model.settings(),
        &noise.sensors(),
    )?;
    for (k, v) in data.counters.named() {
        out.counters.insert(format!("truth_{k}"), v);
    }
    out.notes.push(format!(
        "truth model {} ({} states), noise seed {}, sigma_i = {} A, sigma_w = {} rad/s; truth: {}",
        model.label,
        model.n_states(),
        noise.seed,
        noise.current_sigma_a,
        noise.drive_speed_sigma_rad_s,
        data.truth
            .iter()
            .map(|t| format!("{} = {}", t.name, t.value))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    let m = &data.measurement;
    for c in Channel::ALL {
        if let Some(v) = m.channel(c) {
            out.record.push(RecordItem::SeriesByTime {
                entity: format!("measurement/{}", c.name()),
                timeline: "time".into(),
                times_s: m.time_s.clone(),
                values: v.to_vec(),
            });
        }
    }
    out.record.push(RecordItem::SeriesByTime {
        entity: "measurement/voltage_v".into(),
        timeline: "time".into(),
        times_s: m.time_s.clone(),
        values: m.voltage_v.clone(),
    });
    Ok(data)
}
