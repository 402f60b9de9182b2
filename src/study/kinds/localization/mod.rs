//! The localization task of every plant (`contact_localization`, `field_localize`): a record
//! (a file or synthetic data from the plant's truth) → [`crate::inverse::localize`] on the
//! plant's estimator, the nuisance estimated with the contact or calibrated on a contact-free
//! run → tables `contact_estimate`, `contact_screening`, `misfit_profile`, `calibration`,
//! `localization_result`, notes and the recording, in the plant's words
//! ([`crate::study::plant::PlantWords`]).

mod answer;
mod report;
mod selection;
mod several;

pub use report::{result_table, write_report};

use crate::error::Error;
use crate::forward::{ContactOperator, ForwardOperator};
use crate::inverse::information::cramer_rao;
use crate::inverse::localization::{localize, Calibration};
use crate::study::output::StudyOutput;
use crate::study::plant::{
    channel_sigmas, task_record, Estimators, Plant, PlantRecord, TruthContact,
};
use crate::study::spec::sections::NoiseModel;
use crate::study::spec::{LocalizeSpec, PlantSections};
use crate::study::Study;

/// σ_CRB of the coordinate [m] and of the level (relative) at the truth's first contact.
pub type CrbAtTruth = (f64, f64);

/// Runs the localization task on plant `P`.
pub fn run<P: Plant>(
    study: &Study,
    spec: &LocalizeSpec<P::Sections>,
) -> Result<StudyOutput, Error> {
    let plant = P::new(study, &spec.plant)?;
    let words = P::WORDS;
    let mut out = StudyOutput::default();
    let noise = spec
        .plant
        .noise(&mut spec.noise.clone(), true)
        .map_err(|(k, r)| Error::Run(format!("noise.{k}: {r}")))?;
    let record = task_record(&plant, spec.measurement.as_ref(), &noise, &mut out)?;
    if spec.measurement.is_none() {
        out.tables.extend(record.table.clone());
        out.tables.extend(record.truth.as_ref().map(|t| t.table()));
    }
    let nuisance = spec
        .unknowns
        .resolve(&P::Sections::estimable())
        .map_err(|(k, r)| Error::Run(format!("unknowns.{k}: {r}")))?;
    let calibration = calibration(&plant, spec, &record, &noise, &mut out)?;
    let variants = plant.model_variants()?;
    let spinner = crate::progress::spinner(&format!("{}: localization", study.name));
    let stage = |s: &str| crate::progress::stage(&spinner, &format!("{}: {s}", study.name));
    let max_contacts = spec.localization.max_contacts;
    if max_contacts > P::MAX_CONTACTS {
        return Err(Error::Run(format!(
            "localization.max_contacts = {max_contacts}: this plant's estimator carries at most {} {}{} with its own parameters",
            P::MAX_CONTACTS,
            words.contact,
            if P::MAX_CONTACTS == 1 { "" } else { "s" }
        )));
    }
    if max_contacts > 1 && !variants.is_empty() {
        return Err(Error::Run(
            "localization.max_contacts > 1 with [[model_forms]]: model selection runs one contact"
                .into(),
        ));
    }
    let report = if variants.is_empty() {
        let Estimators {
            estimator,
            reference,
        } = plant.estimators(&record, &nuisance)?;
        if max_contacts > 1 {
            let found = crate::inverse::localization::localize_several(
                &estimator,
                Some(&reference),
                record.data.clone(),
                nuisance,
                calibration,
                &spec.localization,
                &crate::inverse::localization::SeveralSettings::new(
                    &spec.localization,
                    plant.length_m(),
                ),
                &stage,
            );
            let free: Vec<_> = found.runs[0].nuisance.iter().map(|u| u.parameter).collect();
            let goal_m = words.goal_fraction * plant.length_m();
            let bounds =
                joint_truth_information(&plant, &estimator, spec, &record, &free, goal_m, &mut out);
            several::write_count(
                &words,
                &found,
                record.truth.as_ref(),
                bounds.as_deref(),
                &mut out,
            );
            found.into_reported()
        } else {
            localize(
                &estimator,
                Some(&reference),
                record.data.clone(),
                nuisance,
                calibration,
                &spec.localization,
                &stage,
            )
        }
    } else {
        selection::select(
            &variants,
            spec,
            &record,
            &nuisance,
            calibration,
            &stage,
            &mut out,
        )?
    };
    spinner.finish_and_clear();
    write_report(
        &words,
        &report,
        &record.data,
        record.truth.as_ref(),
        &mut out,
    );
    let crb = truth_information(&plant, spec, &record, &report, &mut out);
    if let Some((sx, st)) = crb {
        out.notes.push(words.say(&format!(
            "information limit at the true contact (truth model): sigma_CRB(x_c) = {sx:.3e} m, sigma_CRB(T_c0) = {:.2} %",
            100.0 * st
        )));
    }
    out.tables.push(result_table(
        &words,
        &report,
        record.truth.as_ref(),
        crb,
        words.goal_fraction,
    ));
    answer::record_answer(&plant, &report, record.truth.as_ref(), crb, &mut out);
    Ok(out)
}

/// The calibration of the nuisance on a contact-free run: `[calibration]`'s record, or one
/// generated from the truth without its contacts (noise seed: `noise_seed`, else the data's
/// + 1); None without `[calibration]`.
fn calibration<P: Plant>(
    plant: &P,
    spec: &LocalizeSpec<P::Sections>,
    record: &PlantRecord<P>,
    noise: &NoiseModel,
    out: &mut StudyOutput,
) -> Result<Option<Calibration<<P::Sections as PlantSections>::Parameter>>, Error> {
    let Some(c) = &spec.calibration else {
        return Ok(None);
    };
    let data = match &c.measurement {
        Some(file) => {
            out.notes
                .push(format!("calibration data: {}", file.display()));
            let section = crate::study::spec::sections::MeasurementSection {
                file: file.clone(),
                truth: None,
                channels: None,
                window_s: None,
                start: spec.measurement.as_ref().and_then(|m| m.start),
            };
            plant.read_record(&section, noise)?.data
        }
        None => {
            let seed = c.noise_seed.unwrap_or(noise.seed.wrapping_add(1));
            let mut scratch = StudyOutput::default();
            let cal = plant.synthesize(
                &record.protocol,
                &[],
                noise,
                seed,
                "calibration",
                &mut scratch,
            )?;
            out.notes.push(P::WORDS.say(&format!(
                "calibration data generated by the truth model without contacts, noise seed {seed}"
            )));
            if let Some(mut t) = cal.table {
                t.name = "calibration_measurement".into();
                out.tables.push(t);
            }
            cal.data
        }
    };
    Ok(Some(Calibration {
        data,
        held: spec.held(),
    }))
}

/// The joint Cramér–Rao bound at the truth of a record with several contacts (every position
/// and level and the nuisance `free` estimated): per true contact (position, σ_CRB of the
/// position [m], σ_CRB of the level relative, the model it was taken on). Taken on the truth
/// model with all of them; where that solve fails (a truth that chatters past the settings'
/// `truth_bound_max_steps`), on the estimator's model at the truth (its contacts at the true
/// positions and levels, its nuisance at the truth's values), and a note says so. None without
/// a generated truth, or where both fail (a warning says why). `goal_m`: the position goal as
/// a length (goal fraction × length), each contact's max(goal_m, 3 σ_CRB).
fn joint_truth_information<P: Plant>(
    plant: &P,
    estimator: &P::Operator,
    spec: &LocalizeSpec<P::Sections>,
    record: &PlantRecord<P>,
    free: &[<P::Sections as PlantSections>::Parameter],
    goal_m: f64,
    out: &mut StudyOutput,
) -> Option<Vec<several::ContactBound>> {
    if spec.measurement.is_some() {
        return None;
    }
    let truths: Vec<TruthContact> = plant
        .truth_contacts()
        .iter()
        .copied()
        .filter(|c| c.level_n_m > 0.0)
        .collect();
    if truths.is_empty() {
        return None;
    }
    let mut truth = match plant.truth_operator(&record.protocol, &truths) {
        Ok(op) => op,
        Err(e) => {
            out.warnings.push(format!(
                "the joint Cramér–Rao bound of the truth's contacts failed: {e}"
            ));
            return None;
        }
    };
    let sigmas = channel_sigmas(&record.data);
    let cap = spec.localization.truth_bound_max_steps;
    truth.limit_steps(cap);
    let on_truth = joint_bound(&truth, truths.len(), free, &sigmas, goal_m, BOUND_ON_TRUTH);
    let truth_failure = match on_truth {
        Ok(b) => return Some(b),
        Err(e) => e,
    };
    let mut at_truth = estimator.clone();
    for &p in free {
        at_truth.set_value(p, truth.value(p));
    }
    for t in &truths {
        at_truth.add_contact(t.coordinate_m, t.level_n_m);
    }
    match joint_bound(
        &at_truth,
        truths.len(),
        free,
        &sigmas,
        goal_m,
        BOUND_ON_ESTIMATOR,
    ) {
        Ok(b) => {
            out.notes.push(format!(
                "the joint Cramér–Rao bound is taken on the estimator's model at the truth: the truth model's failed ({truth_failure}; its solve is capped at {cap} steps)"
            ));
            Some(b)
        }
        Err(e) => {
            out.warnings.push(format!(
                "the joint Cramér–Rao bound of the truth's contacts failed: on the truth model {truth_failure} (its solve is capped at {cap} steps), on the estimator's model at the truth {e}"
            ));
            None
        }
    }
}

/// The model a joint bound was taken on: the truth's.
const BOUND_ON_TRUTH: &str = "truth";
/// The model a joint bound was taken on: the estimator's, at the truth.
const BOUND_ON_ESTIMATOR: &str = "estimator at the truth";

/// The joint bound of `op`'s last `count` contacts (the ones added for the truth; position
/// and level each) and `free`, per contact, taken on `model`.
fn joint_bound<O: ContactOperator>(
    op: &O,
    count: usize,
    free: &[O::Parameter],
    sigmas: &[(crate::forward::Channel, f64)],
    goal_m: f64,
    model: &'static str,
) -> Result<Vec<several::ContactBound>, String> {
    let first = op.contact_count() - count;
    let mut wrt = Vec::new();
    for i in first..first + count {
        wrt.push(op.contact_position(i));
        wrt.push(op.contact_level(i));
    }
    wrt.extend_from_slice(free);
    let c = cramer_rao(op, sigmas, &wrt).map_err(|e| e.to_string())?;
    Ok((0..count)
        .map(|k| several::ContactBound {
            position_m: op.value(op.contact_position(first + k)),
            sigma_position_m: c.std[2 * k],
            sigma_level_relative: c.std[2 * k + 1] / op.value(op.contact_level(first + k)),
            goal_m: goal_m.max(3.0 * c.std[2 * k]),
            model,
        })
        .collect())
}

/// The information limit of this case: the Cramér–Rao bound of the truth at its first contact,
/// paying for the nuisance the localization estimated (synthetic data with a contact only).
fn truth_information<P: Plant>(
    plant: &P,
    spec: &LocalizeSpec<P::Sections>,
    record: &PlantRecord<P>,
    report: &crate::inverse::localization::LocalizationReport<
        <P::Sections as PlantSections>::Parameter,
    >,
    out: &mut StudyOutput,
) -> Option<CrbAtTruth> {
    if spec.measurement.is_some() {
        return None;
    }
    let first: TruthContact = *plant.truth_contacts().first()?;
    if first.level_n_m <= 0.0 {
        return None;
    }
    let op = match plant.truth_operator(&record.protocol, &[first]) {
        Ok(op) => op,
        Err(e) => {
            out.warnings
                .push(format!("the Cramér–Rao bound of the truth failed: {e}"));
            return None;
        }
    };
    let mut wrt = vec![op.contact_position(0), op.contact_level(0)];
    wrt.extend(report.nuisance.iter().map(|u| u.parameter));
    let level = op.value(op.contact_level(0));
    match cramer_rao(&op, &channel_sigmas(&record.data), &wrt) {
        Ok(c) => Some((c.std[0], c.std[1] / level)),
        Err(e) => {
            out.warnings
                .push(format!("the Cramér–Rao bound of the truth failed: {e}"));
            None
        }
    }
}
