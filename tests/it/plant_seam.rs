//! The plant seam ([`drillprobe::study::plant::Plant`]) proven on both plants with one generic
//! test body, and records for the string: a synthetic record written to a file localizes as the
//! data themselves, a window is the part of the record it names, and records that are not
//! what their study says are bad input.

use std::path::{Path, PathBuf};

use drillprobe::forward::{ContactOperator, ForwardOperator, ModelParameter};
use drillprobe::record::{ColumnData, Table};
use drillprobe::study::kinds::localization;
use drillprobe::study::output::StudyOutput;
use drillprobe::study::plant::bench::BenchPlant;
use drillprobe::study::plant::string::StringPlant;
use drillprobe::study::plant::Plant;
use drillprobe::study::spec::sections::MeasurementSection;
use drillprobe::study::spec::{LocalizeSpec, PlantSections, StudySpec};
use drillprobe::study::Study;

use crate::common::repo;

/// A study from the text of a shipped one with `edits` applied and its `[sweep]` dropped.
pub(crate) fn study(shipped: &str, edits: &[(&str, &str)]) -> Study {
    let path = repo().join(shipped);
    let mut text = std::fs::read_to_string(&path).unwrap();
    if let Some(i) = text.find("\n[sweep]") {
        text.truncate(i + 1);
    }
    for (from, to) in edits {
        assert!(text.contains(from), "{shipped}: no `{from}`");
        text = text.replacen(from, to, 1);
    }
    Study::load_text(&path, text).unwrap()
}

/// The data of column `name` of output table `table`.
fn column_data<'a>(out: &'a StudyOutput, table: &str, name: &str) -> &'a ColumnData {
    let t = out
        .tables
        .iter()
        .find(|t| t.name == table)
        .unwrap_or_else(|| panic!("no table {table}"));
    let (_, data) = t
        .columns
        .iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("{table}: no column {name}"));
    data
}

/// A column of an output table as f64 (a Bool as 0/1).
pub(crate) fn column(out: &StudyOutput, table: &str, name: &str) -> Vec<f64> {
    match column_data(out, table, name) {
        ColumnData::F64(v) => v.clone(),
        ColumnData::OptF64(v) => v.iter().map(|x| x.unwrap_or(f64::NAN)).collect(),
        ColumnData::I64(v) => v.iter().map(|x| *x as f64).collect(),
        ColumnData::Bool(v) => v.iter().map(|x| f64::from(u8::from(*x))).collect(),
        ColumnData::Str(_) => panic!("{table}.{name} is text"),
    }
}

/// A text column of an output table.
pub(crate) fn text_column(out: &StudyOutput, table: &str, name: &str) -> Vec<String> {
    match column_data(out, table, name) {
        ColumnData::Str(v) => v.clone(),
        _ => panic!("{table}.{name} is not text"),
    }
}

/// The table written as CSV into `dir`, its path.
fn write_csv(table: &Table, dir: &Path) -> PathBuf {
    table.write(dir).unwrap();
    dir.join(format!("{}.csv", table.name))
}

/// What every plant must do, and the one localization pipeline on it: a synthetic record
/// names its truth in typed form; written as a file it reads back as the same data; the
/// estimator carries no contact and samples at the record's times, the truth operator
/// carries the truth's contacts; the pipeline locates the truth's contact within the plant's
/// goal, with intervals that cover the truth, in tables named in the plant's words.
fn the_seam_holds<P: Plant>(study: &Study, spec: &LocalizeSpec<P::Sections>) {
    let plant = P::new(study, &spec.plant).unwrap();
    let words = P::WORDS;
    let noise = spec.plant.noise(&mut spec.noise.clone(), true).unwrap();
    let contacts = plant.truth_contacts();
    assert_eq!(contacts.len(), 1);
    let (_, protocol) = plant.protocols().unwrap().remove(0);
    let mut scratch = StudyOutput::default();
    let record = plant
        .synthesize(
            &protocol,
            &contacts,
            &noise,
            noise.seed,
            "data",
            &mut scratch,
        )
        .unwrap();
    let truth = record
        .truth
        .clone()
        .expect("synthetic data know their truth");
    assert_eq!(
        truth.contact(0),
        Some((contacts[0].coordinate_m, contacts[0].level_n_m))
    );
    for c in &record.data.channels {
        assert_eq!(c.values.len(), record.data.time_s.len());
        assert!(c.sigma > 0.0 && c.values.iter().all(|v| v.is_finite()));
    }
    // the record as a file: the same samples and weights
    let dir = crate::common::tempdir().unwrap();
    let file = write_csv(record.table.as_ref().unwrap(), dir.path());
    let section = MeasurementSection {
        file,
        truth: None,
        channels: None,
        window_s: None,
        start: None,
    };
    let read = plant.read_record(&section, &noise).unwrap();
    assert_eq!(read.data.time_s, record.data.time_s);
    assert_eq!(read.data.channels, record.data.channels);
    // the operators
    let est = plant.estimators(&record, &[]).unwrap();
    assert_eq!(est.estimator.contact_count(), 0);
    assert_eq!(est.reference.contact_count(), 0);
    assert_eq!(est.estimator.length_m(), plant.length_m());
    let op = plant.truth_operator(&protocol, &contacts).unwrap();
    assert_eq!(op.contact_count(), 1);
    assert_eq!(op.value(op.contact_position(0)), contacts[0].coordinate_m);
    // the one pipeline
    let out = localization::run::<P>(study, spec).unwrap();
    assert!(out.failures.is_empty(), "{:?}", out.failures);
    let result = |name: &str| column(&out, "localization_result", name)[0];
    let (x, lo, hi) = (
        result(&words.column("", "_m")),
        result(&words.column("", "_ci95_low_m")),
        result(&words.column("", "_ci95_high_m")),
    );
    let (xt, lt) = (contacts[0].coordinate_m, contacts[0].level_n_m);
    let crb = result(&words.column("crb_", "_std_m"));
    assert_eq!(result("detected"), 1.0);
    assert_eq!(result(words.length_column), plant.length_m());
    let goal = (words.goal_fraction * plant.length_m()).max(3.0 * crb);
    assert!(
        (x - xt).abs() <= goal,
        "{} {x} against {xt} (goal {goal})",
        words.coordinate
    );
    assert!(lo <= xt && xt <= hi, "interval [{lo}, {hi}] misses {xt}");
    let (level, llo, lhi) = (
        result("level_n_m"),
        result("level_ci95_low_n_m"),
        result("level_ci95_high_n_m"),
    );
    assert!(
        ((level - lt) / lt).abs() < 0.1,
        "level {level} against {lt}"
    );
    assert!(
        llo <= lt && lt <= lhi,
        "level interval [{llo}, {lhi}] misses {lt}"
    );
    assert_eq!(result(&words.column("truth_", "_m")), xt);
}

/// The same generic test body on the bench (a contact at 1.0 m, 0.05 N m, 80-node truth,
/// 12-node estimator, the bearings calibrated on a contact-free run) and on Well B (a 2 kN m
/// tight spot at 1200 m, 320-element truth, 120-element estimator, μ_s estimated).
#[test]
fn the_seam_holds_and_one_pipeline_locates_on_both_plants() {
    let bench = study("studies/localization_monte_carlo.toml", &[]);
    let StudySpec::ContactLocalization(spec) = &bench.spec else {
        panic!("a bench localization")
    };
    the_seam_holds::<BenchPlant>(&bench, spec);
    let well = study("studies/field/well_b_tight_spot_localization.toml", &[]);
    let StudySpec::FieldLocalize(spec) = &well.spec else {
        panic!("a string localization")
    };
    assert!(spec
        .unknowns
        .resolve(&<StringPlant as Plant>::Sections::estimable())
        .unwrap()
        .iter()
        .any(|u| u.parameter.name() == "wall_friction_coefficient"));
    the_seam_holds::<StringPlant>(&well, spec);
}

/// The shipped tight-spot localization with a coarser screening (the tests compare two runs of
/// it, not its accuracy).
const QUICK: [(&str, &str); 1] = [("candidates = 20", "candidates = 10")];

/// The study text of the shipped localization with `[truth]` and `[protocol]` replaced by a
/// `[measurement]` of `file` (and `extra` keys in it).
fn record_study(file: &Path, extra: &str) -> Study {
    let path = repo().join("studies/field/well_b_tight_spot_localization.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let (a, b) = (text.find("[truth]").unwrap(), text.find("[noise]").unwrap());
    let mut text = format!(
        "{}[measurement]\nfile = {:?}\n{extra}\n{}",
        &text[..a],
        file.display().to_string(),
        &text[b..]
    );
    for (from, to) in QUICK {
        text = text.replacen(from, to, 1);
    }
    Study::load_text(&path, text).unwrap()
}

/// The localization of a string study (the spec it runs on).
fn localize_string(study: &Study) -> StudyOutput {
    let StudySpec::FieldLocalize(spec) = &study.spec else {
        panic!("a string localization")
    };
    localization::run::<StringPlant>(study, spec).unwrap()
}

/// The answer of a localization: depth, its interval, level, μ_s, the statistic.
fn answer(out: &StudyOutput) -> Vec<f64> {
    [
        "depth_m",
        "depth_ci95_low_m",
        "depth_ci95_high_m",
        "level_n_m",
        "level_ci95_low_n_m",
        "level_ci95_high_n_m",
        "nuisance_wall_friction_coefficient",
        "nuisance_wall_friction_coefficient_ci95_low",
        "statistic",
    ]
    .iter()
    .map(|c| column(out, "localization_result", c)[0])
    .collect()
}

fn assert_close(a: &[f64], b: &[f64], rel: f64, what: &str) {
    for (x, y) in a.iter().zip(b) {
        assert!(
            (x - y).abs() <= rel * x.abs().max(y.abs()),
            "{what}: {a:?} against {b:?}"
        );
    }
}

/// A string record written to a CSV file and localized from `[measurement]` (the set point, the
/// times, the weights and the start from the record) gives the answer of the same data from
/// `[truth]` to 1e-9; the same record behind 2 s of rest, read through `window_s = [2, 12]`,
/// localizes the same spot: its times are shifted back by the window's start, which rounds (55
/// of the 201 times differ in the last bit), and the localization's stopping rules turn that
/// rounding into a move the rules allow: the free refinement stops where a step would gain less
/// than 0.1 in ½χ² (at most 0.45 σ, here 0.6 m of a 5 m σ), and each interval end is a point
/// of the dense profile (5 m apart). So: the depth within 0.45 σ, the interval ends within
/// one profile step, the level, μ_s and χ² within 1 %.
#[test]
fn a_string_record_file_and_its_window_localize_as_the_data_from_the_truth() {
    let from_truth = study("studies/field/well_b_tight_spot_localization.toml", &QUICK);
    let out = localize_string(&from_truth);
    let measurement = out.tables.iter().find(|t| t.name == "measurement").unwrap();
    let dir = crate::common::tempdir().unwrap();
    let file = write_csv(measurement, dir.path());
    let from_file = localize_string(&record_study(&file, ""));
    let expected = answer(&out);
    assert!(expected.iter().all(|v| v.is_finite()), "{expected:?}");
    assert_close(&answer(&from_file), &expected, 1e-9, "record file");
    // behind 2 s of rest
    let get = |name: &str| match &measurement
        .columns
        .iter()
        .find(|(n, _)| n == name)
        .unwrap()
        .1
    {
        ColumnData::F64(v) => v.clone(),
        _ => panic!("{name}"),
    };
    let (t, w, tq, sp) = (
        get("time_s"),
        get("setpoint_rad_s"),
        get("surface_torque_n_m"),
        get("surface_speed_rad_s"),
    );
    let mut csv = String::from("time_s,setpoint_rad_s,surface_torque_n_m,surface_speed_rad_s\n");
    for k in 0..40 {
        csv.push_str(&format!("{},0,0,0\n", 0.05 * k as f64));
    }
    for k in 0..t.len() {
        csv.push_str(&format!("{},{},{},{}\n", t[k] + 2.0, w[k], tq[k], sp[k]));
    }
    let longer = dir.path().join("longer.csv");
    std::fs::write(&longer, csv).unwrap();
    let windowed = localize_string(&record_study(&longer, "window_s = [2.0, 12.0]"));
    let got = answer(&windowed);
    let sigma = (expected[2] - expected[1]) / (2.0 * 1.96);
    assert!(
        (got[0] - expected[0]).abs() <= 0.45 * sigma,
        "window: {got:?} against {expected:?}"
    );
    // zoom_half_width 0.012 of the 2500 m MD, 13 points
    let step = 2.0 * 0.012 * 2500.0 / 12.0;
    for k in [1, 2] {
        assert!(
            (got[k] - expected[k]).abs() <= step,
            "window: {got:?} against {expected:?}"
        );
    }
    assert_close(&got[3..], &expected[3..], 0.01, "window");
}

/// A bench record's window keeps its samples in record time (the experiment runs from 0): the
/// first second of the 4 V clamp test is 1001 samples per channel.
#[test]
fn a_bench_window_keeps_the_samples_inside_it() {
    let s = study(
        "studies/estimate_clamp_4v.toml",
        &[("[measurement]\n", "[measurement]\nwindow_s = [0.0, 1.0]\n")],
    );
    let StudySpec::Estimate(spec) = &s.spec else {
        panic!("an estimate")
    };
    let out = drillprobe::study::kinds::estimate::run::<BenchPlant>(&s, spec).unwrap();
    let times = column(&out, "residuals", "time_s");
    let channels = spec
        .measurement
        .as_ref()
        .and_then(|m| m.channels.clone())
        .map_or(2, |c| c.len());
    assert_eq!(times.len(), 1001 * channels);
    assert!(times.iter().all(|&t| (0.0..=1.0 + 1e-12).contains(&t)));
}
