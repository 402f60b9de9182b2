//! Study-file errors: each names the file, the key and the line, before anything runs.

use std::path::{Path, PathBuf};

use drillprobe::study::Study;

use crate::common::repo;

/// Writes `text` as a study next to the shipped ones (so relative bench paths resolve).
fn study_from(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn scratch() -> crate::common::TempDir {
    let d = crate::common::tempdir().unwrap();
    std::fs::create_dir_all(d.path().join("data/bench")).unwrap();
    std::fs::copy(
        repo().join("data/bench/paper_bench.toml"),
        d.path().join("data/bench/paper_bench.toml"),
    )
    .unwrap();
    std::fs::create_dir_all(d.path().join("studies")).unwrap();
    d
}

const GOOD: &str = r#"
[study]
kind = "natural_frequencies"

[bench]
file = "../data/bench/paper_bench.toml"

[solver]
lambda_max = 25.0
"#;

fn load_err(text: &str) -> (drillprobe::InputError, PathBuf) {
    let d = scratch();
    let p = study_from(&d.path().join("studies"), "s.toml", text);
    let e = Study::load(&p).unwrap_err();
    (e, p)
}

#[test]
fn a_good_study_loads_and_fills_defaults() {
    let d = scratch();
    let p = study_from(&d.path().join("studies"), "good.toml", GOOD);
    let s = Study::load(&p).unwrap();
    assert_eq!(s.name, "good");
    let drillprobe::study::StudySpec::NaturalFrequencies(spec) = &s.spec else {
        panic!("a natural_frequencies study: {:?}", s.spec.kind());
    };
    assert_eq!(spec.outputs.mode_shape_points, 243);
    assert_eq!(spec.solver.relative_tolerance, 1e-14);
}

#[test]
fn unknown_key_is_named_with_its_line() {
    let (e, p) = load_err(&GOOD.replace("lambda_max = 25.0", "lambda_max = 25.0\nlamda_max = 3.0"));
    let msg = e.to_string();
    assert_eq!(e.file, p);
    assert_eq!(e.line, Some(10), "{msg}");
    assert!(msg.contains("unknown field `lamda_max`"), "{msg}");
    assert_eq!(e.key.as_deref(), Some("solver.lamda_max"), "{msg}");
}

#[test]
fn wrong_type_is_named_with_key_and_line() {
    let (e, _) = load_err(&GOOD.replace("lambda_max = 25.0", "lambda_max = \"large\""));
    let msg = e.to_string();
    assert_eq!(e.line, Some(9), "{msg}");
    assert_eq!(e.key.as_deref(), Some("solver.lambda_max"), "{msg}");
    assert!(msg.contains("invalid type"), "{msg}");
}

#[test]
fn missing_required_key_is_named() {
    let (e, _) = load_err(&GOOD.replace(
        "kind = \"natural_frequencies\"",
        "description = \"no kind\"",
    ));
    let msg = e.to_string();
    assert!(msg.contains("missing field `kind`"), "{msg}");
    assert_eq!(e.line, Some(2), "{msg}");
}

#[test]
fn unphysical_solver_value_is_rejected_with_reason_key_and_line() {
    let (e, _) = load_err(&GOOD.replace("lambda_max = 25.0", "lambda_max = -1.0"));
    let msg = e.to_string();
    assert_eq!(e.key.as_deref(), Some("solver.lambda_max"));
    assert_eq!(e.line, Some(9));
    assert!(msg.contains("must be finite and > 0"), "{msg}");
}

#[test]
fn unphysical_bench_override_is_rejected_in_the_study() {
    let text = GOOD.replace(
        "[solver]",
        "[bench.overrides]\n\"shaft.diameter_m\" = -0.003\n\n[solver]",
    );
    let (e, p) = load_err(&text);
    let msg = e.to_string();
    assert_eq!(e.file, p, "{msg}");
    assert_eq!(
        e.key.as_deref(),
        Some("bench.overrides.shaft.diameter_m"),
        "{msg}"
    );
    assert_eq!(e.line, Some(9), "{msg}");
    assert!(msg.contains("must be > 0"), "{msg}");
}

#[test]
fn rotor_outside_the_shaft_is_rejected() {
    let text = GOOD.replace(
        "[solver]",
        "[bench.overrides]\n\"rotors.rotor2_position_m\" = 3.0\n\n[solver]",
    );
    let (e, _) = load_err(&text);
    assert!(e.to_string().contains("not inside the shaft"), "{e}");
}

#[test]
fn unknown_override_and_variant_are_named() {
    let (e, _) = load_err(&GOOD.replace(
        "[solver]",
        "[bench.overrides]\n\"shaft.colour\" = 1.0\n\n[solver]",
    ));
    assert!(e.to_string().contains("unknown bench parameter"), "{e}");
    let (e, _) = load_err(
        &GOOD
            .replace("[solver]", "[bench]\n")
            .replace("[bench]\nfile", "[bench]\nvariant = \"nope\"\nfile"),
    );
    let _ = e; // the first replacement makes a duplicate table: a TOML error with its line
    let (e, _) = load_err(&GOOD.replace(
        "file = \"../data/bench/paper_bench.toml\"",
        "file = \"../data/bench/paper_bench.toml\"\nvariant = \"nope\"",
    ));
    let msg = e.to_string();
    assert!(msg.contains("no variant `nope`"), "{msg}");
    assert_eq!(e.line, Some(7), "{msg}");
}

#[test]
fn missing_bench_file_and_duplicate_keys_are_reported() {
    let (e, _) = load_err(&GOOD.replace("paper_bench.toml", "missing.toml"));
    assert!(e.to_string().contains("does not exist"), "{e}");
    assert_eq!(e.key.as_deref(), Some("bench.file"));
    let (e, _) =
        load_err(&GOOD.replace("lambda_max = 25.0", "lambda_max = 25.0\nlambda_max = 20.0"));
    assert_eq!(e.line, Some(10), "{e}");
    assert!(e.to_string().to_lowercase().contains("duplicate"), "{e}");
}

#[test]
fn a_section_the_kind_does_not_use_is_rejected() {
    let (e, _) = load_err(&format!("{GOOD}\n[friction_curve]\npoints = 10\n"));
    assert!(
        e.to_string()
            .contains("not used by kind `natural_frequencies`"),
        "{e}"
    );
    assert_eq!(e.line, Some(11), "{e}");
}

#[test]
fn an_empty_file_is_rejected() {
    let (e, _) = load_err("  \n");
    assert!(e.to_string().contains("empty"), "{e}");
}

#[test]
fn every_shipped_study_validates() {
    let files = drillprobe::study::collect_study_files(&[repo().join("studies")]).unwrap();
    assert!(files.len() >= 3);
    for f in files {
        Study::load(&f).unwrap_or_else(|e| panic!("{e}"));
    }
}

const CLAMP: &str = r#"
[study]
kind = "clamp_test"

[bench]
file = "../data/bench/paper_bench.toml"

[clamp_test]
n_dof = [3]
clamp_start_s = 1.2
"#;

#[test]
fn clamp_test_inputs_are_checked_with_key_and_line() {
    for (edit, key, words) in [
        ("clamp_start_s = 1.2\nclamp_end_s = 1.0", "clamp_test.clamp_end_s", "after clamp_start_s"),
        ("clamp_start_s = 1.2\nclamp_mode = \"vice\"", "clamp_test.clamp_mode", "unknown variant"),
        ("clamp_start_s = 1.2\nbrake_gain_n_m_s_per_rad = -5.0", "clamp_test.brake_gain_n_m_s_per_rad", "> 0"),
        ("clamp_start_s = 1.2\nmodal_modes = [1]", "clamp_test.modal_modes", "2..=60"),
        ("clamp_start_s = 1.2\nresistance_ohm = [1.0, 0.0]", "clamp_test.resistance_ohm", "> 0"),
        (
            "clamp_start_s = 1.2\nvoltage_program = { kind = \"piecewise_linear\", times_s = [0.0, 2.0, 1.0], values_v = [0.0, 4.0, 4.0] }",
            "clamp_test.voltage_program",
            "must not decrease",
        ),
        (
            "clamp_start_s = 1.2\nvoltage_program = { kind = \"table\", file = \"nowhere.csv\" }",
            "clamp_test.voltage_program.file",
            "does not exist",
        ),
    ] {
        let (e, p) = load_err(&CLAMP.replace("clamp_start_s = 1.2", edit));
        let msg = e.to_string();
        assert_eq!(e.file, p, "{msg}");
        assert!(e.line.is_some(), "{msg}");
        assert!(
            e.key.as_deref().is_some_and(|k| k.starts_with(key)),
            "{key}: {msg}"
        );
        assert!(msg.contains(words), "{key}: {msg}");
    }
    // a good program with steps loads
    let d = scratch();
    let p = study_from(
        &d.path().join("studies"),
        "steps.toml",
        &CLAMP.replace(
            "clamp_start_s = 1.2",
            "clamp_start_s = 1.2\nvoltage_program = { kind = \"steps\", initial_v = 0.0, steps = [[0.1, 4.0]] }",
        ),
    );
    Study::load(&p).unwrap();
}
