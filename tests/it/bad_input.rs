//! Bad input through the command line: every failure mode of the brief gets a message naming
//! the file and the key (or row and column) with the reason, exit code 2, no panic and no run
//! folder; a numerical failure is exit code 1 with its manifest kept.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::repo;

fn drillprobe(args: &[&str], out: &Path) -> (i32, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_drillprobe"))
        .args(args)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .current_dir(repo())
        .output()
        .expect("the binary runs");
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn study_text(name: &str) -> String {
    std::fs::read_to_string(repo().join("studies").join(name)).unwrap()
}

/// Writes `text` as a study next to the shipped ones (relative paths resolve the same way).
fn scratch_study(tag: &str, text: &str) -> PathBuf {
    let p = repo().join("studies").join(format!(".test_bad_{tag}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

fn scratch_measurement(tag: &str, text: &str) -> PathBuf {
    let p = repo()
        .join("data/measurements")
        .join(format!(".test_bad_{tag}.csv"));
    std::fs::write(&p, text).unwrap();
    p
}

fn assert_rejected(tag: &str, study: &Path, needles: &[&str]) {
    let out = crate::common::tempdir().unwrap();
    let (code, err) = drillprobe(&["run", study.to_str().unwrap()], out.path());
    assert_eq!(code, 2, "{tag}: exit code {code}, stderr: {err}");
    assert!(!err.contains("panicked"), "{tag}: {err}");
    for n in needles {
        assert!(err.contains(n), "{tag}: `{n}` not in: {err}");
    }
    let left: Vec<_> = std::fs::read_dir(out.path()).unwrap().collect();
    assert!(left.is_empty(), "{tag}: a run folder was created");
}

#[test]
fn every_bad_study_input_is_exit_code_2_naming_file_key_and_reason() {
    let t3 = study_text("table3_natural_frequencies.toml");
    let t4 = study_text("table4_lumped_frequency_fit.toml");
    let fig2 = study_text("fig2_friction_law.toml");
    let fig3 = study_text("fig3_clamp_test.toml");
    let loc = study_text("contact_localization.toml");
    let est = study_text("estimate_clamp_4v.toml");
    let over = |kv: &str| {
        t3.replacen(
            "[bench]\n",
            &format!("[bench]\noverrides = {{ {kv} }}\n"),
            1,
        )
    };
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        ("unknown_key", t3.replace("[solver]", "[solver]\nfoo = 1"), vec!["solver.foo"]),
        ("wrong_type", t3.replace("lambda_max = ", "lambda_max = \"x\" #"), vec!["solver.lambda_max"]),
        ("missing_kind", t3.replacen("kind = ", "# kind = ", 1), vec!["kind"]),
        ("duplicate_key", t3.replace("[solver]", "[solver]\nlambda_max = 1.0\nlambda_max = 2.0"), vec!["duplicate"]),
        ("negative_length", over("\"shaft.length_m\" = -1.0"), vec!["shaft.length_m", "> 0"]),
        ("zero_diameter", over("\"shaft.diameter_m\" = 0.0"), vec!["shaft.diameter_m", "> 0"]),
        ("negative_inertia", over("\"rotors.rotor1_inertia_kg_m2\" = -0.01"), vec!["rotors.rotor1_inertia_kg_m2"]),
        ("zero_stiffness", over("\"shaft.shear_modulus_pa\" = 0.0"), vec!["shaft.shear_modulus_pa"]),
        ("rotor_outside", over("\"rotors.rotor2_position_m\" = 3.0"), vec!["rotors.rotor2_position_m", "not inside"]),
        ("two_rotors_one_position", over("\"rotors.rotor2_position_m\" = 2.43"), vec!["two rotors at one position"]),
        ("nan_override", over("\"shaft.length_m\" = nan"), vec!["not finite"]),
        ("lambda_max_negative", t3.replace("lambda_max = ", "lambda_max = -1.0 #"), vec!["solver.lambda_max", "> 0"]),
        ("n_below_3", t4.replace("n_dof = [", "n_dof = [2, "), vec!["fit.n_dof", "3..=200"]),
        ("inf_anywhere", fig2.replace("eta_max = 5.0", "eta_max = inf"), vec!["friction_curve"]),
        (
            "voltage_times_not_increasing",
            fig3.replace(
                "[clamp_test]",
                "[clamp_test]\nvoltage_program = { kind = \"piecewise_linear\", times_s = [0.0, 2.0, 1.0], values_v = [4.0, 4.0, 0.0] }",
            ),
            vec!["clamp_test.voltage_program"],
        ),
        ("missing_bench", t3.replace("paper_bench.toml", "no_such_bench.toml"), vec!["bench.file", "does not exist"]),
        ("self_reference", t3.replace("../data/bench/paper_bench.toml", ".test_bad_self_reference.toml"), vec!["bench.file", "itself"]),
        ("empty_study", String::new(), vec!["empty"]),
        (
            "retry_factor_zero",
            loc.replace("[localization]\n", "[localization]\nstalled_rtol_factor = 0.0\n"),
            vec!["localization.stalled_rtol_factor", "[1e-4, 1]"],
        ),
        (
            "too_many_joint_restarts",
            loc.replace("[localization]\n", "[localization]\njoint_restarts = 9\n"),
            vec!["localization.joint_restarts", "0..=5"],
        ),
        (
            "convex_start_damping_zero",
            est.replace("[estimation]\n", "[estimation]\nconvex_start_damping = 0.0\n"),
            vec!["estimation.convex_start_damping", "(0, 1]"],
        ),
        (
            "truth_bound_budget_too_small",
            loc.replace("[localization]\n", "[localization]\ntruth_bound_max_steps = 10\n"),
            vec!["localization.truth_bound_max_steps", "100..=100000000"],
        ),
    ];
    for (tag, text, needles) in cases {
        let p = scratch_study(tag, &text);
        let mut n = needles.clone();
        n.push(".test_bad_");
        assert_rejected(tag, &p, &n);
        std::fs::remove_file(&p).unwrap();
    }
}

/// Runs field cases: each study text (with a string file of its own, if any) is rejected with
/// exit code 2 naming the key and the reason.
fn assert_field_cases_rejected(cases: Vec<(&str, (String, Option<PathBuf>), Vec<&str>)>) {
    for (tag, (text, string_file), needles) in cases {
        let p = repo()
            .join("studies/field")
            .join(format!(".test_bad_{tag}.toml"));
        std::fs::write(&p, &text).unwrap();
        let mut n = needles.clone();
        n.push(".test_bad_");
        assert_rejected(tag, &p, &n);
        std::fs::remove_file(&p).unwrap();
        if let Some(f) = string_file {
            std::fs::remove_file(f).unwrap();
        }
    }
}

/// The texts of the field cases: the frequency study, the Well B string file, the friction
/// estimate.
fn field_texts() -> (String, String, String) {
    let freq =
        std::fs::read_to_string(repo().join("studies/field/well_b_frequencies.toml")).unwrap();
    let well = std::fs::read_to_string(repo().join("data/strings/well_b.toml")).unwrap();
    let est = std::fs::read_to_string(repo().join("studies/field/well_b_friction_estimate.toml"))
        .unwrap();
    (freq, well, est)
}

/// Field studies: an unknown key, a [bench] in a field study, a missing [string], a missing
/// string file, a modal estimator on a protocol from steady rotation, an IMEX modal estimator,
/// a field measurement file that is missing or has no set point: exit code 2 naming the file,
/// the key and the reason.
#[test]
fn every_bad_field_study_is_exit_code_2_naming_file_key_and_reason() {
    let (freq, _, est) = field_texts();
    let est_from_file = |file: &str| {
        let (a, b) = (est.find("[truth]").unwrap(), est.find("[noise]").unwrap());
        format!(
            "{}[measurement]\nfile = \"{file}\"\n\n{}",
            &est[..a],
            &est[b..]
        )
    };
    // a field measurement file without its set point (written beside the study)
    let no_setpoint = repo().join("studies/field/.test_bad_field_no_setpoint.csv");
    std::fs::write(
        &no_setpoint,
        "time_s,surface_torque_n_m,surface_speed_rad_s\n0.0,0.0,0.0\n0.05,10.0,0.1\n",
    )
    .unwrap();
    let cases: Vec<(&str, (String, Option<PathBuf>), Vec<&str>)> = vec![
        (
            "field_modal_from_steady_rotation",
            (
                est.replace("[estimator]\n", "[estimator]\nmodes = 12\n"),
                None,
            ),
            vec!["estimator.modes", "from rest"],
        ),
        (
            "field_imex_modal",
            (
                est.replace(
                    "[estimator]\n",
                    "[estimator]\nmodes = 12\nmethod = \"imex\"\n",
                ),
                None,
            ),
            vec!["estimator.method", "modal operator"],
        ),
        (
            "field_measurement_missing",
            (est_from_file("no_such_record.csv"), None),
            vec!["measurement.file", "does not exist"],
        ),
        (
            "field_measurement_no_setpoint",
            (est_from_file(".test_bad_field_no_setpoint.csv"), None),
            vec!["setpoint_rad_s", "missing"],
        ),
        (
            "field_unknown_key",
            (
                freq.replace("[frequencies]", "[frequencies]\nfoo = 1"),
                None,
            ),
            vec!["frequencies.foo"],
        ),
        (
            "field_with_bench",
            (
                format!("{freq}\n[bench]\nfile = \"../../data/bench/paper_bench.toml\"\n"),
                None,
            ),
            vec!["bench", "not used by kind `string_frequencies`"],
        ),
        (
            "field_missing_string",
            (freq.replace("[string]", "[strung]"), None),
            vec!["string"],
        ),
        (
            "field_missing_file",
            (freq.replace("well_b.toml", "no_such_well.toml"), None),
            vec!["string.file", "does not exist"],
        ),
        (
            "field_zero_modes",
            (freq.replace("modes = 4", "modes = 0"), None),
            vec!["frequencies.modes"],
        ),
        (
            "field_shallow",
            (
                freq.replace(
                    "bha = \"sections\"",
                    "bha = \"sections\"\nmeasured_depth_m = 100.0",
                ),
                None,
            ),
            vec!["string.measured_depth_m", "BHA"],
        ),
        (
            "field_negative_kelvin_voigt",
            (
                freq.replace(
                    "bha = \"sections\"",
                    "bha = \"sections\"\nmodel_form = { kelvin_voigt_s = -0.002 }",
                ),
                None,
            ),
            vec!["string.model_form.kelvin_voigt_s", "-0.002", ">= 0"],
        ),
        (
            "field_model_form_unknown_key",
            (
                freq.replace(
                    "bha = \"sections\"",
                    "bha = \"sections\"\nmodel_form = { kelvin_voigt = 0.002 }",
                ),
                None,
            ),
            vec!["kelvin_voigt"],
        ),
        (
            "field_reference_missing",
            (
                std::fs::read_to_string(
                    repo().join("studies/field/well_b_stick_slip_reference.toml"),
                )
                .unwrap()
                .replace("well_b_stick_slip_reference.csv", "no_such_reference.csv"),
                None,
            ),
            vec!["reference.file", "does not exist"],
        ),
        (
            "field_model_forms_twice",
            (
                format!("{est}\n[[model_forms]]\nname = \"a\"\n\n[[model_forms]]\nname = \"a\"\n"),
                None,
            ),
            vec!["model_forms[1].name", "twice"],
        ),
        (
            "field_model_forms_unknown_key",
            (
                format!("{est}\n[[model_forms]]\nname = \"a\"\nkelvin_voight_s = 0.002\n"),
                None,
            ),
            vec!["model_forms[0].kelvin_voight_s", "unknown field"],
        ),
    ];
    assert_field_cases_rejected(cases);
    std::fs::remove_file(&no_setpoint).unwrap();
}

/// Unphysical string files: ID above OD, mud denser than steel, a dynamic ratio above one, a
/// survey with one inclination too few, an unknown key: exit code 2 naming the file, the key
/// and the reason.
#[test]
fn every_bad_string_file_is_exit_code_2_naming_file_key_and_reason() {
    let (freq, well, _) = field_texts();
    let with_string = |tag: &str, text: String| {
        let p = repo()
            .join("data/strings")
            .join(format!(".test_bad_{tag}.toml"));
        std::fs::write(&p, text).unwrap();
        (
            freq.replace("well_b.toml", &format!(".test_bad_{tag}.toml")),
            Some(p),
        )
    };
    let cases: Vec<(&str, (String, Option<PathBuf>), Vec<&str>)> = vec![
        (
            "string_id_above_od",
            with_string(
                "string_id_above_od",
                well.replace(
                    "inner_diameter_m = { value = 0.123024",
                    "inner_diameter_m = { value = 0.2",
                ),
            ),
            vec!["pipe.inner_diameter_m", "no area"],
        ),
        (
            "string_mud_denser",
            with_string(
                "string_mud_denser",
                well.replace(
                    "density_kg_m3 = { value = 1200.0",
                    "density_kg_m3 = { value = 9000.0",
                ),
            ),
            vec!["mud.density_kg_m3", "float"],
        ),
        (
            "string_ratio_above_one",
            with_string(
                "string_ratio_above_one",
                well.replace(
                    "dynamic_ratio = { value = 0.65",
                    "dynamic_ratio = { value = 1.3",
                ),
            ),
            vec!["wall_friction.dynamic_ratio", "(0, 1]"],
        ),
        (
            "string_survey_short",
            with_string(
                "string_survey_short",
                well.replace("values = [0.0, 0.0, 60.0]", "values = [0.0, 60.0]"),
            ),
            vec!["survey.inclination_deg"],
        ),
        (
            "string_unknown_key",
            with_string(
                "string_unknown_key",
                well.replace(
                    "[mud]",
                    "[mud]\nviscosity_pa_s = { value = 0.03, source = \"x\" }",
                ),
            ),
            vec!["viscosity_pa_s"],
        ),
    ];
    assert_field_cases_rejected(cases);
}

#[test]
fn every_bad_measurement_file_is_exit_code_2_naming_file_row_and_column() {
    let est = study_text("estimate_clamp_4v.toml");
    let good =
        std::fs::read_to_string(repo().join("data/measurements/clamp_4v_n40_seed1.csv")).unwrap();
    let mut lines: Vec<String> = good.lines().take(50).map(String::from).collect();
    let header = lines[0].clone();
    let swapped = {
        let mut l = lines.clone();
        l.swap(10, 11);
        l.join("\n")
    };
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "missing_time",
            {
                let cols: Vec<&str> = header.split(',').collect();
                let keep: Vec<usize> = (0..cols.len()).filter(|&i| cols[i] != "time_s").collect();
                good.lines()
                    .take(50)
                    .map(|l| {
                        let f: Vec<&str> = l.split(',').collect();
                        keep.iter().map(|&i| f[i]).collect::<Vec<_>>().join(",")
                    })
                    .collect::<Vec<_>>()
                    .join("\n")
            },
            vec!["time_s", "missing"],
        ),
        (
            "wrong_unit",
            {
                let mut l = lines.clone();
                l[0] = l[0].replace("current_a", "current_ma");
                l.join("\n")
            },
            vec!["current_ma", "unit"],
        ),
        ("time_not_increasing", swapped, vec!["row", "time_s"]),
        (
            "nan_value",
            {
                let f: Vec<String> = lines[5].split(',').map(String::from).collect();
                lines[5] = std::iter::once("NaN".to_string())
                    .chain(f[1..].iter().cloned())
                    .collect::<Vec<_>>()
                    .join(",");
                lines.join("\n")
            },
            vec!["row", "non-finite"],
        ),
        ("empty_file", String::new(), vec!["empty"]),
        ("header_only", header.clone(), vec!["no rows"]),
    ];
    for (tag, csv, needles) in cases {
        let m = scratch_measurement(tag, &csv);
        let name = m.file_name().unwrap().to_string_lossy().into_owned();
        let text = est.replace("clamp_4v_n40_seed1.csv", &name);
        let p = scratch_study(&format!("meas_{tag}"), &text);
        let mut n = needles.clone();
        n.push(&name);
        n.push("measurement.file");
        assert_rejected(tag, &p, &n);
        std::fs::remove_file(&p).unwrap();
        std::fs::remove_file(&m).unwrap();
    }
    // a referenced file that does not exist
    let p = scratch_study(
        "meas_missing",
        &est.replace("clamp_4v_n40_seed1.csv", "no_such.csv"),
    );
    assert_rejected("missing_file", &p, &["measurement.file", "does not exist"]);
    std::fs::remove_file(&p).unwrap();
}

#[test]
fn a_numerical_failure_is_exit_code_1_with_the_manifest_kept() {
    // 2 ohm: the 4 V supply cannot break the drive's static friction, and the clamp-test study
    // asks for the drive to start (r_sensitivity records it as a failure of that case)
    let text =
        study_text("estimate_clamp_4v.toml").replace("max_iterations = 30", "max_iterations = 1");
    let p = scratch_study("numerical", &text);
    let out = crate::common::tempdir().unwrap();
    let (code, err) = drillprobe(&["run", p.to_str().unwrap()], out.path());
    std::fs::remove_file(&p).unwrap();
    assert!(!err.contains("panicked"), "{err}");
    let runs: Vec<PathBuf> = std::fs::read_dir(out.path().join(".test_bad_numerical"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    assert_eq!(runs.len(), 1);
    let manifest = std::fs::read_to_string(runs[0].join("manifest.toml")).unwrap();
    assert_eq!(code, 1, "{err}\n{manifest}");
    assert!(manifest.contains("status = \"failed\""), "{manifest}");
    assert!(manifest.contains("not converge"), "{manifest}");
    // the partial results are kept
    assert!(runs[0].join("tables/estimates.parquet").is_file());
}

/// A string record that is not what its study says: time not increasing, neither surface
/// channel, a record said to start at rest that rotates, one said to rotate steadily that is at
/// rest, a window outside the record: exit code 2 naming the record (and its row or column) and
/// the key.
#[test]
fn every_bad_string_record_is_exit_code_2_naming_file_row_and_key() {
    let loc =
        std::fs::read_to_string(repo().join("studies/field/well_b_tight_spot_localization.toml"))
            .unwrap();
    let from_record = |file: &str, extra: &str| {
        let (a, b) = (loc.find("[truth]").unwrap(), loc.find("[noise]").unwrap());
        format!(
            "{}[measurement]\nfile = \"{file}\"\n{extra}\n\n{}",
            &loc[..a],
            &loc[b..]
        )
    };
    // a start-up: 20 samples at rest then a ramp; and a steady rotation at 100 rpm
    let header = "time_s,setpoint_rad_s,surface_torque_n_m,surface_speed_rad_s";
    let rows = |rotating: bool| -> Vec<String> {
        (0..40)
            .map(|k| {
                let t = 0.05 * k as f64;
                let w = if rotating {
                    10.472
                } else {
                    (t - 1.0).max(0.0) * 5.0
                };
                format!("{t},{w},{},{w}", 1000.0 + 10.0 * k as f64)
            })
            .collect()
    };
    let write = |tag: &str, lines: &[String]| {
        let p = repo()
            .join("studies/field")
            .join(format!(".test_bad_{tag}.csv"));
        std::fs::write(&p, format!("{header}\n{}\n", lines.join("\n"))).unwrap();
        p
    };
    let mut swapped = rows(false);
    swapped.swap(5, 6);
    let no_channels: Vec<String> = rows(false)
        .iter()
        .map(|r| r.splitn(3, ',').take(2).collect::<Vec<_>>().join(","))
        .collect();
    let cases = [
        (
            "record_time_swapped",
            swapped,
            "",
            vec!["row 7", "time_s", "increase"],
        ),
        (
            "record_no_channels",
            no_channels,
            "",
            vec!["surface_torque_n_m", "neither"],
        ),
        (
            "record_not_at_rest",
            rows(true),
            "",
            vec!["measurement.start", "does not start at rest"],
        ),
        (
            "record_not_rotating",
            rows(false),
            "start = \"steady_rotation\"",
            vec!["measurement.start", "does not start in steady rotation"],
        ),
        (
            "record_window_outside",
            rows(false),
            "window_s = [50.0, 60.0]",
            vec!["measurement.window_s", "0 samples"],
        ),
    ];
    for (tag, lines, extra, needles) in cases {
        let record = if tag == "record_no_channels" {
            let p = repo()
                .join("studies/field")
                .join(format!(".test_bad_{tag}.csv"));
            std::fs::write(&p, format!("time_s,setpoint_rad_s\n{}\n", lines.join("\n"))).unwrap();
            p
        } else {
            write(tag, &lines)
        };
        let name = record.file_name().unwrap().to_string_lossy().into_owned();
        let study = repo()
            .join("studies/field")
            .join(format!(".test_bad_{tag}.toml"));
        std::fs::write(&study, from_record(&name, extra)).unwrap();
        let mut n = needles.clone();
        n.push(&name);
        assert_rejected(tag, &study, &n);
        std::fs::remove_file(&study).unwrap();
        std::fs::remove_file(&record).unwrap();
    }
}

/// A bad design study (`studies/design/bench_first_segment.toml` edited): a design key whose
/// parent the study lacks, a protocol value its section rejects, an unknown limit channel, an
/// empty family; each exit code 2 naming the key, no run folder.
#[test]
fn every_bad_design_study_is_exit_code_2_naming_the_key() {
    let base =
        std::fs::read_to_string(repo().join("studies/design/bench_first_segment.toml")).unwrap();
    let head = base[..base.find("[design.variables]").unwrap()].to_string();
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "no_parent",
            format!("{head}[design.variables]\n\"nosuch.clamp_s\" = [1.0]\n"),
            vec!["design.variables", "nosuch"],
        ),
        (
            "bad_value",
            format!("{head}[design.variables]\n\"experiment.clamp_start_s\" = [1.0, -2.0]\n"),
            vec!["design.variables", "experiment.clamp_start_s = -2.0"],
        ),
        (
            "unknown_channel",
            format!("{head}[design.variables]\n\"experiment.clamp_start_s\" = [1.0]\n")
                .replace("limits = { current_a = 6.0 }", "limits = { torque = 6.0 }"),
            vec!["design.limits.torque", "not a channel"],
        ),
        (
            "empty_family",
            format!("{head}[design.variables]\n"),
            vec!["design.variables", "at least one"],
        ),
        (
            "negative_chapman_robbins_step",
            format!("{head}[design.variables]\n\"experiment.clamp_start_s\" = [1.0]\n").replacen(
                "levels_n_m = [0.03, 0.05]",
                "levels_n_m = [0.03, 0.05]\nchapman_robbins_steps_m = [0.01, -0.02]",
                1,
            ),
            vec!["information.chapman_robbins_steps_m", "> 0"],
        ),
    ];
    for (tag, text, needles) in cases {
        let p = repo()
            .join("studies/design")
            .join(format!(".test_bad_design_{tag}.toml"));
        std::fs::write(&p, &text).unwrap();
        assert_rejected(tag, &p, &needles);
        std::fs::remove_file(&p).unwrap();
    }
}
