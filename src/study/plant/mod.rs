//! The plant seam: what every inverse task needs of a physical system, written once for the
//! bench ([`bench::BenchPlant`]) and the field string ([`string::StringPlant`]).
//!
//! A plant builds its estimator and the finer reference of the model discrepancy for a record
//! ([`Plant::estimators`]), its truth operator for a protocol and a set of contacts
//! ([`Plant::truth_operator`]), synthesizes a record from its truth — a finer model plus
//! sensor noise ([`Plant::synthesize`]) — and reads a record of its channels
//! ([`Plant::read_record`]); it names its truth in typed form ([`Truth`]) and says its
//! coordinate and words ([`PlantWords`]: position along the shaft or measured depth, contact
//! or tight spot, drive or surface). The tasks in [`crate::study::kinds`] (estimate,
//! information limit, localize, and their sweeps) see only this trait.

pub mod bench;
pub mod string;

use crate::error::Error;
use crate::forward::{ContactOperator, ContactPart, ForwardOperator, ModelParameter, Unknown};
use crate::measurement::MeasuredData;
use crate::record::{ColumnData, Table};
use crate::study::output::{RecordItem, StudyOutput, XAxis};
use crate::study::spec::sections::{MeasurementSection, NoiseModel};
use crate::study::spec::PlantSections;
use crate::study::Study;

/// What a user reads about a plant: its words, its coordinate and its goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantWords {
    /// What rubs (`contact`, `tight spot`).
    pub contact: &'static str,
    /// The coordinate's name in tables (`position` → `position_m`; `depth` → `depth_m`).
    pub coordinate: &'static str,
    /// Its symbol in notes (`x_c`, `d`).
    pub coordinate_symbol: &'static str,
    /// The length column (`shaft_length_m`, `measured_depth_m`).
    pub length_column: &'static str,
    /// The length's symbol (`l`, `MD`).
    pub length_symbol: &'static str,
    /// Where the signals are measured (`drive`, `surface`).
    pub drive: &'static str,
    /// The x axis of profiles along the coordinate in recordings.
    pub axis: XAxis,
    /// The position goal as a fraction of the length: a located contact within
    /// max(goal × length, 3 σ_CRB) (the bench: 0.5 % of l; a string: 1 % of MD).
    pub goal_fraction: f64,
}

impl PlantWords {
    /// A coordinate column: `{prefix}{coordinate}{suffix}` (`position_ci95_low_m`,
    /// `truth_depth_m`).
    pub fn column(&self, prefix: &str, suffix: &str) -> String {
        format!("{prefix}{}{suffix}", self.coordinate)
    }

    /// The contact's name in entity paths and column names (`contact`, `tight_spot`).
    pub fn contact_slug(&self) -> String {
        self.contact.replace(' ', "_")
    }

    /// A sentence of the inverse layer (written in the bench's words: contact, x_c, T_c0,
    /// position) in this plant's words.
    pub fn say(&self, sentence: &str) -> String {
        if self.contact == "contact" {
            return sentence.to_string();
        }
        sentence
            .replace("contact-free", "spot-free")
            .replace("contacts", "tight spots")
            .replace("contact", self.contact)
            .replace("x_c", self.coordinate_symbol)
            .replace("T_c0", "T_t")
            .replace("positions", "depths")
            .replace("position", self.coordinate)
    }
}

/// The true values behind a record (synthetic data, or a truth table beside a record), typed:
/// each contact as its coordinate and level parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth<P> {
    /// (parameter, value), contacts included.
    pub values: Vec<(P, f64)>,
}

impl<P: ModelParameter> Truth<P> {
    /// A parameter's true value, if known.
    pub fn value(&self, p: P) -> Option<f64> {
        self.values.iter().find(|(q, _)| *q == p).map(|(_, v)| *v)
    }

    /// Contact k's (coordinate [m], level [N·m]), if the truth has it.
    pub fn contact(&self, k: usize) -> Option<(f64, f64)> {
        let find = |part: ContactPart| {
            self.values
                .iter()
                .find(|(p, _)| p.contact() == Some((k, part)))
                .map(|(_, v)| *v)
        };
        Some((find(ContactPart::Coordinate)?, find(ContactPart::Level)?))
    }

    /// The `truth` table (`parameter, unit, value`).
    pub fn table(&self) -> Table {
        Table::new("truth")
            .with(
                "parameter",
                ColumnData::Str(
                    self.values
                        .iter()
                        .map(|(p, _)| p.name().to_string())
                        .collect(),
                ),
            )
            .with(
                "unit",
                ColumnData::Str(
                    self.values
                        .iter()
                        .map(|(p, _)| p.unit().to_string())
                        .collect(),
                ),
            )
            .with(
                "value",
                ColumnData::F64(self.values.iter().map(|(_, v)| *v).collect()),
            )
    }
}

/// A contact of a truth: where and how strong.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthContact {
    /// Its coordinate [m].
    pub coordinate_m: f64,
    /// Its static level [N·m] (0: none).
    pub level_n_m: f64,
}

/// A record ready to be fitted: the weighted data, the protocol that made it, and, for
/// synthetic data, the truth and the noise-free signals.
#[derive(Debug, Clone)]
pub struct Record<Pr, P> {
    /// The data the misfit compares with.
    pub data: MeasuredData,
    /// What the plant was made to do.
    pub protocol: Pr,
    /// The true values, if known.
    pub truth: Option<Truth<P>>,
    /// The noise-free signals per data channel (synthetic data).
    pub noise_free: Option<Vec<Vec<f64>>>,
    /// The record in the plant's file format (synthetic data: `measurement.csv` of a run
    /// reads back as a `[measurement]`).
    pub table: Option<Table>,
}

/// The estimator and the finer model that gives its model-discrepancy term.
#[derive(Debug, Clone)]
pub struct Estimators<O> {
    /// What the fits run on.
    pub estimator: O,
    /// Finer (or fuller) than the estimator, without contacts.
    pub reference: O,
}

/// The record type of a plant.
pub type PlantRecord<P> =
    Record<<P as Plant>::Protocol, <<P as Plant>::Sections as PlantSections>::Parameter>;

/// A physical system behind the inverse tasks (see the module docs).
pub trait Plant: Sized + Sync {
    /// Its sections of a study file.
    type Sections: PlantSections;
    /// Its forward operator (estimator, reference and truth alike).
    type Operator: ContactOperator<Parameter = <Self::Sections as PlantSections>::Parameter>;
    /// What it is made to do (the bench's experiment, a string's set point and start).
    type Protocol: Clone + Send + Sync;

    /// Its words.
    const WORDS: PlantWords;
    /// The most contacts its estimator carries with their own parameters (sequential
    /// detection needs more than one).
    const MAX_CONTACTS: usize;

    /// The plant of a loaded study.
    fn new(study: &Study, sections: &Self::Sections) -> Result<Self, Error>;
    /// The length of its coordinate [m] (the shaft, the measured depth).
    fn length_m(&self) -> f64;
    /// The protocol of its truth sections, and the named protocols of an information study.
    fn protocols(&self) -> Result<Vec<(String, Self::Protocol)>, Error>;
    /// The contacts of its truth sections.
    fn truth_contacts(&self) -> Vec<TruthContact>;
    /// The truth operator for `protocol` with `contacts`, sampling at the protocol's times.
    fn truth_operator(
        &self,
        protocol: &Self::Protocol,
        contacts: &[TruthContact],
    ) -> Result<Self::Operator, Error>;
    /// A synthetic record: the truth for `protocol` with `contacts`, read by the sensors
    /// `noise` with the noise seed `seed`; what it did goes to `out` (notes, counters,
    /// recording), under `label`.
    fn synthesize(
        &self,
        protocol: &Self::Protocol,
        contacts: &[TruthContact],
        noise: &NoiseModel,
        seed: u64,
        label: &str,
        out: &mut StudyOutput,
    ) -> Result<PlantRecord<Self>, Error>;
    /// A record from a file.
    fn read_record(
        &self,
        m: &MeasurementSection,
        noise: &NoiseModel,
    ) -> Result<PlantRecord<Self>, Error>;
    /// The estimator and its reference for a record, the unknowns at their starts.
    fn estimators(
        &self,
        record: &PlantRecord<Self>,
        unknowns: &[Unknown<<Self::Sections as PlantSections>::Parameter>],
    ) -> Result<Estimators<Self::Operator>, Error>;
    /// The plant drawn to scale along its coordinate (a [`RecordItem::Shapes2D`]; y across).
    fn schematic(&self) -> RecordItem;
    /// The model-form variants the estimator selects among from the record, each as
    /// (name, description, the plant with that form); empty: the plant's one model.
    fn model_variants(&self) -> Result<Vec<(String, String, Self)>, Error> {
        Ok(Vec::new())
    }
}

/// The data of a task: `[measurement]` or synthetic data from the truth, with the noise seed
/// of the study.
pub fn task_record<P: Plant>(
    plant: &P,
    measurement: Option<&MeasurementSection>,
    noise: &NoiseModel,
    out: &mut StudyOutput,
) -> Result<PlantRecord<P>, Error> {
    match measurement {
        Some(m) => plant.read_record(m, noise),
        None => {
            let (_, protocol) = plant
                .protocols()?
                .into_iter()
                .next()
                .ok_or_else(|| Error::Run("no protocol for synthetic data".into()))?;
            plant.synthesize(
                &protocol,
                &plant.truth_contacts(),
                noise,
                noise.seed,
                "data",
                out,
            )
        }
    }
}

/// Reads a truth table (CSV or Parquet with columns `parameter, value`).
pub fn read_truth_table(path: &std::path::Path) -> Result<Vec<(String, f64)>, Error> {
    use polars::prelude::*;
    let frame = if path.extension().is_some_and(|e| e == "parquet") {
        crate::record::table::read_parquet(path)
    } else {
        CsvReadOptions::default()
            .with_has_header(true)
            .try_into_reader_with_file_path(Some(path.to_path_buf()))
            .and_then(|r| r.finish())
    }
    .map_err(|e| Error::Run(format!("{}: {e}", path.display())))?;
    let names = frame
        .column("parameter")
        .and_then(|c| c.str().cloned())
        .map_err(|e| Error::Run(format!("{}: {e}", path.display())))?;
    let values = frame
        .column("value")
        .and_then(|c| c.cast(&DataType::Float64))
        .map_err(|e| Error::Run(format!("{}: {e}", path.display())))?;
    let values = values.f64().map_err(|e| Error::Run(e.to_string()))?.clone();
    Ok((0..frame.height())
        .filter_map(|i| Some((names.get(i)?.to_string(), values.get(i)?)))
        .collect())
}

/// The σ of the record's channels as (channel, σ) pairs (the Fisher information's weights).
pub fn channel_sigmas(data: &MeasuredData) -> Vec<(crate::forward::Channel, f64)> {
    data.channels.iter().map(|c| (c.channel, c.sigma)).collect()
}

/// Whether an operator type's parameter `p` is a contact's.
pub fn is_contact<O: ForwardOperator>(p: O::Parameter) -> bool {
    p.contact().is_some()
}
