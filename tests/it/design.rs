//! Experiment design (`design`): the criterion is the Cramér–Rao bound at the chosen protocol
//! computed the long way (an information study with that protocol written by hand); a family
//! with a known best member is solved; a protocol that breaks a limit is never ranked; the best
//! protocol is written as a study that loads. (Bad design files: `bad_input`.)

use drillprobe::study::output::StudyOutput;
use drillprobe::study::plant::bench::BenchPlant;
use drillprobe::study::spec::StudySpec;
use drillprobe::study::Study;

use crate::common::repo;
use crate::plant_seam::column;

const SHIPPED: &str = "studies/design/bench_first_segment.toml";

/// The shipped bench design on a 16-node truth, with the prior cut to `prior` and the family
/// replaced by `variables` (and `limits`).
fn design_text(prior: &str, variables: &str, limits: &str) -> String {
    let text = std::fs::read_to_string(repo().join(SHIPPED)).unwrap();
    let text = text[..text.find("[design.variables]").unwrap()].to_string();
    let text = text
        .replacen("n_dof = 24", "n_dof = 16", 1)
        .replacen(
            "range = [0.02, 0.124]\npoints = 6\nlevels_n_m = [0.03, 0.05]",
            prior,
            1,
        )
        .replacen("limits = { current_a = 6.0 }", limits, 1);
    assert!(text.contains(prior) && text.contains(limits));
    format!("{text}[design.variables]\n{variables}\n")
}

fn run_design(text: String) -> StudyOutput {
    let s = Study::load_text(&repo().join(SHIPPED), text).unwrap();
    let StudySpec::Design(spec) = &s.spec else {
        panic!("a design study")
    };
    drillprobe::study::kinds::design::run::<BenchPlant>(&s, spec).unwrap()
}

fn strings(out: &StudyOutput, table: &str, name: &str) -> Vec<String> {
    let t = out.tables.iter().find(|t| t.name == table).unwrap();
    match &t.columns.iter().find(|(n, _)| n == name).unwrap().1 {
        drillprobe::record::ColumnData::Str(v) => v.clone(),
        _ => panic!("{table}.{name} is not text"),
    }
}

const PRIOR: &str = "range = [0.03, 0.10]\npoints = 2\nlevels_n_m = [0.04]";

/// Two clamp times: the best one's criterion (the worst σ_CRB over the prior) equals the
/// largest σ of an information-limit study with that clamp time written into `[experiment]`
/// by hand (same truth, noise, prior and nuisance), to 1e-9; its written study loads and holds
/// that clamp time.
#[test]
fn the_criterion_is_the_bound_at_the_chosen_protocol() {
    let text = design_text(
        PRIOR,
        "\"experiment.clamp_start_s\" = [0.8, 2.0]",
        "limits = { current_a = 6.0 }",
    );
    let out = run_design(text.clone());
    let rank = column(&out, "protocols", "rank");
    let criterion = column(&out, "protocols", "criterion_m");
    let clamp = strings(&out, "protocols", "experiment.clamp_start_s");
    let best = rank.iter().position(|&r| r == 1.0).unwrap();
    // by hand: the information study of that protocol
    let value = if clamp[best] == "(study)" {
        "1.2".to_string()
    } else {
        clamp[best].clone()
    };
    let manual = text[..text.find("[design]").unwrap()]
        .replacen("kind = \"design\"", "kind = \"information_limit\"", 1)
        .replacen(
            "clamp_start_s = 1.2",
            &format!("clamp_start_s = {value}"),
            1,
        );
    let s = Study::load_text(&repo().join(SHIPPED), manual).unwrap();
    let StudySpec::InformationLimit(spec) = &s.spec else {
        panic!("an information study")
    };
    let info = drillprobe::study::kinds::information::run::<BenchPlant>(&s, spec).unwrap();
    let sigma = column(&info, "cramer_rao", "sigma_position_m");
    assert_eq!(sigma.len(), 2);
    let worst = sigma.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    assert!(
        (criterion[best] / worst - 1.0).abs() < 1e-9,
        "criterion {} against the bound {worst}",
        criterion[best]
    );
    // the default row is the study's own protocol, the ranks cover every protocol
    assert_eq!(column(&out, "protocols", "default")[0], 1.0);
    let mut ranks = rank.clone();
    ranks.sort_by(f64::total_cmp);
    assert_eq!(ranks, vec![1.0, 2.0, 3.0]);
    // the best protocol as a ready-to-run study
    let (name, body) = &out.files[0];
    assert_eq!(name, "best_protocol.toml");
    let dir = crate::common::tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::write(&path, body).unwrap();
    let written = Study::load(&path).unwrap();
    let StudySpec::ContactLocalization(loc) = &written.spec else {
        panic!("a localization study")
    };
    assert_eq!(
        loc.plant.experiment.clamp_start_s,
        Some(value.parse::<f64>().unwrap())
    );
}

/// The current sensor's σ as the design variable: the Fisher information grows as σ falls, so
/// the ranks follow σ, the smallest best, and the criterion falls strictly with it.
#[test]
fn a_family_with_a_known_best_member_is_solved() {
    let out = run_design(design_text(
        PRIOR,
        "\"noise.current_sigma_a\" = [0.02, 0.0025, 0.01]",
        "limits = { current_a = 6.0 }",
    ));
    let sigma = strings(&out, "protocols", "noise.current_sigma_a");
    let rank = column(&out, "protocols", "rank");
    let criterion = column(&out, "protocols", "criterion_m");
    let of = |s: &str| sigma.iter().position(|v| v == s).unwrap();
    assert_eq!(rank[of("0.0025")], 1.0, "{sigma:?} {rank:?}");
    assert!(criterion[of("0.0025")] < criterion[of("0.01")]);
    assert!(criterion[of("0.01")] < criterion[of("0.02")]);
    // the default (0.005) sits between 0.0025 and 0.01
    assert!(criterion[of("0.0025")] < criterion[0] && criterion[0] < criterion[of("0.01")]);
}

/// A current limit of 4 A: the 8 V protocol (stall current 6.7 A) is not ranked, says which
/// limit it broke, and is not the best.
#[test]
fn a_protocol_that_breaks_a_limit_is_never_ranked() {
    let out = run_design(design_text(
        PRIOR,
        "\"experiment.voltage_v\" = [4.0, 8.0]",
        "limits = { current_a = 4.0 }",
    ));
    let v = strings(&out, "protocols", "experiment.voltage_v");
    let rank = column(&out, "protocols", "rank");
    let within = column(&out, "protocols", "within_limits");
    let broken = strings(&out, "protocols", "limits_broken");
    let eight = v.iter().position(|s| s == "8.0").unwrap();
    assert_eq!(rank[eight], 0.0);
    assert_eq!(within[eight], 0.0);
    assert!(broken[eight].contains("current_a"), "{}", broken[eight]);
    for (i, r) in rank.iter().enumerate() {
        assert_eq!(*r > 0.0, i != eight, "protocol {i}: rank {r}");
    }
}

/// Ranked by the Chapman–Robbins bound with a step far below σ, the criterion is σ_CRB's
/// (the bound tends to the CRB as the step shrinks); with steps near σ it is within it.
#[test]
fn the_chapman_robbins_criterion_tends_to_the_crb() {
    let variables = "\"experiment.clamp_start_s\" = [2.0]";
    let limits = "limits = { current_a = 6.0 }";
    let crb = column(
        &run_design(design_text(PRIOR, variables, limits)),
        "protocols",
        "criterion_m",
    );
    let with_steps = |steps: &str| {
        column(
            &run_design(design_text(
                &format!("{PRIOR}\nchapman_robbins_steps_m = {steps}"),
                variables,
                limits,
            )),
            "protocols",
            "criterion_m",
        )
    };
    let small = with_steps("[1e-4]");
    let wide = with_steps("[1e-4, 2e-3, 1e-2]");
    for k in 0..crb.len() {
        assert!(
            (small[k] / crb[k] - 1.0).abs() < 0.05,
            "protocol {k}: Chapman-Robbins {} against the CRB {}",
            small[k],
            crb[k]
        );
        // the largest over the steps, at least the smallest step's
        assert!(wide[k] >= small[k] * (1.0 - 1e-12), "protocol {k}");
    }
}
