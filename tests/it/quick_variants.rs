//! A study's `[quick]` variant: its keys set, the study as written untouched, errors at the
//! line of the override, `drillprobe run --quick` marking the run so that nothing takes it for
//! the full study.

use std::process::Command;

use drillprobe::study::{Study, StudySpec};

use crate::common::{repo, tempdir};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_drillprobe"));
    c.current_dir(repo());
    c
}

/// The friction-law study with `extra` appended, written beside the shipped one (its bench
/// path resolves the same way) under a name of its own.
fn friction_study(dir: &std::path::Path, name: &str, extra: &str) -> std::path::PathBuf {
    let text = std::fs::read_to_string(repo().join("studies/fig2_friction_law.toml"))
        .unwrap()
        .replace("../data/", &format!("{}/data/", repo().display()));
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, format!("{text}\n{extra}")).unwrap();
    path
}

#[test]
fn the_quick_variant_sets_its_keys_and_leaves_the_study_as_written() {
    let study = Study::load(&repo().join("studies/field/well_b_stick_slip.toml")).unwrap();
    let StudySpec::StickSlip(full) = &study.spec else {
        panic!("not a stick-slip study")
    };
    assert_eq!(full.simulation.convergence_elements, Some(640));
    assert_eq!(full.simulation.compare.len(), 3);
    assert!(!study.is_quick_variant);
    let quick = study
        .quick_variant()
        .unwrap()
        .expect("the study has [quick]");
    let StudySpec::StickSlip(q) = &quick.spec else {
        panic!("not a stick-slip study")
    };
    assert_eq!(q.simulation.convergence_elements, Some(0));
    assert!(q.simulation.compare.is_empty());
    assert_eq!(q.simulation.elements, full.simulation.elements);
    assert!(quick.is_quick_variant);
    assert_eq!(quick.name, study.name);
    // a study without [quick] has no variant
    let plain = Study::load(&repo().join("studies/fig2_friction_law.toml")).unwrap();
    assert!(plain.quick_variant().unwrap().is_none());
}

#[test]
fn a_bad_quick_section_is_bad_input_at_its_line() {
    let dir = tempdir().unwrap();
    let cases = [
        (
            "unknown_parent",
            "[quick]\n\"nosuch.points\" = 3\n",
            "quick.nosuch.points",
            "no `nosuch`",
        ),
        (
            "unknown_key",
            "[quick]\n\"friction_curve.pointz\" = 3\n",
            "quick.friction_curve.pointz",
            "unknown field",
        ),
        (
            "bad_value",
            "[quick]\n\"friction_curve.points\" = -3\n",
            "quick.friction_curve.points",
            "quick variant",
        ),
        ("empty", "[quick]\n", "quick", "empty"),
    ];
    let lines = std::fs::read_to_string(repo().join("studies/fig2_friction_law.toml"))
        .unwrap()
        .lines()
        .count();
    for (name, extra, key, reason) in cases {
        let path = friction_study(dir.path(), name, extra);
        let o = bin().arg("check").arg(&path).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{name}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(&format!("key `{key}`")), "{name}: {err}");
        assert!(err.contains(reason), "{name}: {err}");
        // the line of the override (or of [quick]), below the shipped study's lines
        let line: usize = err
            .split(&format!("{}:", path.display()))
            .nth(1)
            .and_then(|r| r.split(':').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("{name}: no line in {err}"));
        assert!(line > lines, "{name}: line {line} in {err}");
    }
}

#[test]
fn errors_below_a_quick_section_keep_their_lines() {
    let dir = tempdir().unwrap();
    // [quick] before the study's own [friction_curve], which holds a bad key
    let text = std::fs::read_to_string(repo().join("studies/fig2_friction_law.toml"))
        .unwrap()
        .replace("../data/", &format!("{}/data/", repo().display()))
        .replace(
            "[friction_curve]\n",
            "[quick]\n\"friction_curve.points\" = 11\n\n[friction_curve]\npointz = 3\n",
        );
    let path = dir.path().join("middle.toml");
    std::fs::write(&path, &text).unwrap();
    let o = bin().arg("check").arg(&path).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    let want = text.lines().position(|l| l.starts_with("pointz")).unwrap() + 1;
    assert!(
        err.contains(&format!("{}:{want}:", path.display())) && err.contains("pointz"),
        "line {want} expected: {err}"
    );
}

#[test]
fn a_quick_run_is_marked_in_its_manifest() {
    let dir = tempdir().unwrap();
    let path = friction_study(
        dir.path(),
        "quick_law",
        "[quick]\n\"friction_curve.points\" = 11\n",
    );
    let out = dir.path().join("runs");
    for quick in [false, true] {
        let mut c = bin();
        c.args(["run", "--quiet"]).arg(&path).arg("--out").arg(&out);
        if quick {
            c.arg("--quick");
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let mut runs: Vec<_> = std::fs::read_dir(out.join("quick_law"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    runs.sort();
    assert_eq!(runs.len(), 2, "a run never overwrites another");
    let rows = |run: &std::path::Path| {
        std::fs::read_to_string(run.join("tables/friction_law.csv"))
            .unwrap()
            .lines()
            .count()
            - 1
    };
    let manifests: Vec<toml::Table> = runs
        .iter()
        .map(|r| {
            std::fs::read_to_string(r.join("manifest.toml"))
                .unwrap()
                .parse()
                .unwrap()
        })
        .collect();
    let (full, quick) = if manifests[0].contains_key("quick_variant") {
        (1, 0)
    } else {
        (0, 1)
    };
    assert_eq!(rows(&runs[full]), 1001);
    assert_eq!(rows(&runs[quick]), 11);
    assert!(!manifests[full].contains_key("quick_variant"));
    assert_eq!(
        manifests[quick]["quick_variant"].as_str(),
        Some("friction_curve.points = 11")
    );
    let notes = manifests[quick]["notes"].as_array().unwrap();
    assert!(
        notes
            .iter()
            .any(|n| n.as_str().unwrap().starts_with("quick variant")),
        "{notes:?}"
    );
}
