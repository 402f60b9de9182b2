//! The bench as a plant: the coupled motor + shaft + rotors under an `[experiment]`, its
//! estimator and finer reference from `[estimator]`, its truth from `[truth_model]` and
//! `[[truth_contact]]`, and its records (`time_s, voltage_v, current_a, drive_speed_rad_s`).

use super::{Estimators, Plant, PlantRecord, PlantWords, Record, Truth, TruthContact};
use crate::bench::Bench;
use crate::coupled::experiment::Experiment;
use crate::coupled::parameters::BenchParameter;
use crate::coupled::ContactFriction;
use crate::error::Error;
use crate::forward::bench::BenchOperator;
use crate::forward::build::OperatorChoice;
use crate::forward::{Channel, Unknown};
use crate::measurement::{MeasuredChannel, MeasuredData};
use crate::study::output::{RecordItem, StudyOutput, XAxis};
use crate::study::spec::bench_sections::read_bench_record;
use crate::study::spec::sections::{MeasurementSection, NoiseModel};
use crate::study::spec::BenchSections;
use crate::study::Study;
use crate::synthetic::{generate, SensorModel};

/// The bench of a study.
#[derive(Debug, Clone)]
pub struct BenchPlant {
    /// The bench's parameters.
    pub bench: Bench,
    /// The protocol.
    pub experiment: Experiment,
    /// The study's bench sections.
    pub sections: BenchSections,
}

impl BenchPlant {
    /// The `[truth_model]` (validated present wherever a truth is asked for).
    fn truth_model(&self) -> Result<&OperatorChoice, Error> {
        self.sections
            .truth_model
            .as_ref()
            .ok_or_else(|| Error::Run("the study has no [truth_model]".into()))
    }

    /// The truth's contacts with their activity windows: those of the sections where
    /// `contacts` are theirs, otherwise always active.
    fn contact_frictions(&self, contacts: &[TruthContact]) -> Vec<ContactFriction> {
        contacts
            .iter()
            .enumerate()
            .map(|(k, c)| {
                let spec =
                    self.sections.truth_contact.get(k).filter(|s| {
                        s.coordinate_m() == c.coordinate_m && s.level_n_m == c.level_n_m
                    });
                ContactFriction {
                    position_m: c.coordinate_m,
                    law: self.bench.bearing_friction(c.level_n_m),
                    active_from_s: spec.and_then(|s| s.active_from_s),
                    active_until_s: spec.and_then(|s| s.active_until_s),
                }
            })
            .collect()
    }
}

impl Plant for BenchPlant {
    type Sections = BenchSections;
    type Operator = BenchOperator;
    type Protocol = Experiment;

    const MAX_CONTACTS: usize = 4;
    const WORDS: PlantWords = PlantWords {
        contact: "contact",
        coordinate: "position",
        coordinate_symbol: "x_c",
        length_column: "shaft_length_m",
        length_symbol: "l",
        drive: "drive",
        axis: XAxis::POSITION_MM,
        goal_fraction: 0.005,
    };

    fn new(study: &Study, sections: &BenchSections) -> Result<Self, Error> {
        Ok(Self {
            bench: study.bench()?.clone(),
            experiment: sections.experiment.experiment().map_err(Error::Run)?,
            sections: sections.clone(),
        })
    }

    fn length_m(&self) -> f64 {
        self.bench.shaft_length_m
    }

    fn protocols(&self) -> Result<Vec<(String, Experiment)>, Error> {
        Ok(vec![("experiment".into(), self.experiment.clone())])
    }

    fn truth_contacts(&self) -> Vec<TruthContact> {
        self.sections
            .truth_contact
            .iter()
            .map(|c| TruthContact {
                coordinate_m: c.coordinate_m(),
                level_n_m: c.level_n_m,
            })
            .collect()
    }

    fn truth_operator(
        &self,
        experiment: &Experiment,
        contacts: &[TruthContact],
    ) -> Result<BenchOperator, Error> {
        let choice = self.truth_model()?;
        let mut model = choice.build(&self.bench)?;
        for (k, c) in self.contact_frictions(contacts).into_iter().enumerate() {
            model.add_contact(format!("contact{}", k + 1), c);
        }
        Ok(BenchOperator::new(
            model,
            experiment.clone(),
            choice.settings(),
        ))
    }

    fn synthesize(
        &self,
        experiment: &Experiment,
        contacts: &[TruthContact],
        noise: &NoiseModel,
        seed: u64,
        label: &str,
        out: &mut StudyOutput,
    ) -> Result<PlantRecord<Self>, Error> {
        let choice = self.truth_model()?;
        let truth = self.truth_operator(experiment, contacts)?;
        let model = &truth.model;
        let sigma = |c: Channel| noise.sigma(c, &[]).unwrap_or(0.0);
        let sensors = SensorModel {
            current_sigma_a: sigma(Channel::Current),
            drive_speed_sigma_rad_s: sigma(Channel::DriveSpeed),
            seed,
            encoder_counts_per_rev: noise.encoder_counts_per_rev,
            channels: noise.written.clone(),
        };
        let data = generate(model, experiment, choice.settings(), &sensors)?;
        for (k, v) in data.counters.named() {
            out.counters.insert(format!("truth_{k}"), v);
        }
        let values: Vec<(BenchParameter, f64)> = data
            .truth
            .iter()
            .filter_map(|t| Some((BenchParameter::from_name(&t.name)?, t.value)))
            .collect();
        out.notes.push(format!(
            "{label}: truth model {} ({} states), noise seed {seed}, sigma_i = {} A, sigma_w = {} rad/s; truth: {}",
            model.label,
            model.n_states(),
            sensors.current_sigma_a,
            sensors.drive_speed_sigma_rad_s,
            data.truth
                .iter()
                .map(|t| format!("{} = {}", t.name, t.value))
                .collect::<Vec<_>>()
                .join(", ")
        ));
        let m = &data.measurement;
        if label == "data" {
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
        }
        // (σ may be 0 for a synthetic record that is only written; the tasks that fit data
        // require σ > 0)
        let channels: Vec<MeasuredChannel> = m
            .channels()
            .into_iter()
            .map(|c| MeasuredChannel {
                channel: c,
                values: m.channel(c).map(<[f64]>::to_vec).unwrap_or_default(),
                sigma: sigma(c),
            })
            .collect();
        let noise_free = channels
            .iter()
            .map(|c| {
                data.noise_free
                    .iter()
                    .find(|(n, _)| *n == c.channel)
                    .map(|(_, v)| v.clone())
                    .unwrap_or_default()
            })
            .collect();
        Ok(Record {
            data: MeasuredData {
                file: m.file.clone(),
                time_s: m.time_s.clone(),
                voltage_v: m.voltage_v.clone(),
                channels,
            },
            protocol: experiment.clone(),
            truth: Some(Truth { values }),
            noise_free: Some(noise_free),
            table: Some(m.to_table("measurement")),
        })
    }

    fn read_record(
        &self,
        m: &MeasurementSection,
        noise: &NoiseModel,
    ) -> Result<PlantRecord<Self>, Error> {
        let data = read_bench_record(m, noise)
            .map_err(|(k, r)| Error::Run(format!("measurement.{k}: {r}")))?;
        let truth = match &m.truth {
            Some(path) => {
                let table = super::read_truth_table(path)?;
                Some(Truth {
                    values: table
                        .into_iter()
                        .filter_map(|(n, v)| Some((BenchParameter::from_name(&n)?, v)))
                        .collect(),
                })
            }
            None => None,
        };
        Ok(Record {
            data,
            protocol: self.experiment.clone(),
            truth,
            noise_free: None,
            table: None,
        })
    }

    fn estimators(
        &self,
        record: &PlantRecord<Self>,
        _unknowns: &[Unknown<BenchParameter>],
    ) -> Result<Estimators<BenchOperator>, Error> {
        let choice = self
            .sections
            .estimator
            .as_ref()
            .ok_or_else(|| Error::Run("the study has no [estimator]".into()))?;
        let estimator = BenchOperator::new(
            choice.build(&self.bench)?,
            record.protocol.clone(),
            choice.settings(),
        );
        let reference_choice = choice.discrepancy_reference();
        let reference = BenchOperator::new(
            reference_choice.build(&self.bench)?,
            record.protocol.clone(),
            reference_choice.settings(),
        );
        Ok(Estimators {
            estimator,
            reference,
        })
    }

    fn schematic(&self) -> RecordItem {
        let l = self.bench.shaft_length_m;
        let j2 = self.bench.rotor2_position_m;
        let dark = [40, 40, 40];
        let strips = vec![(
            vec![[0.0, 0.0], [l, 0.0]],
            format!("shaft, l = {l} m"),
            [120, 120, 120],
        )];
        let points = vec![
            ([0.0, 0.0], "drive".to_string(), dark, 0.025),
            ([j2, 0.0], format!("J2 ({j2} m)"), dark, 0.025),
            ([l, 0.0], "J1".to_string(), dark, 0.025),
        ];
        RecordItem::Shapes2D {
            entity: "shaft".into(),
            strips,
            points,
        }
    }
}
