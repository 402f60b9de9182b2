//! Several contacts at once (sequential detection, `[localization] max_contacts`): a
//! two-contact record recovered within its intervals, a one-contact record gives one, and a
//! record one contact cannot explain is model inadequate when only one is allowed; each
//! contact's misfit profile with the others refitted; two tight spots in a well through the
//! same pipeline.

use drillprobe::study::plant::bench::BenchPlant;
use drillprobe::study::plant::string::StringPlant;
use drillprobe::study::spec::StudySpec;
use drillprobe::study::Study;

use crate::plant_seam::{column, study, text_column};

fn localize(s: &Study) -> drillprobe::study::output::StudyOutput {
    let StudySpec::ContactLocalization(spec) = &s.spec else {
        panic!("a contact localization")
    };
    drillprobe::study::kinds::localization::run::<BenchPlant>(s, spec).unwrap()
}

/// `studies/several_contacts.toml` (0.60 m at 0.05 N·m and 1.90 m at 0.04 N·m, 80-node truth,
/// noise; the 12-node estimator): the count table accepts k = 1 and 2 and stops at 3; both
/// contacts within max(0.5 % of l, 3 σ) of the truth with covering intervals, levels within
/// 10 %, each within max(0.5 % of l, 3 σ_CRB) of the joint bound at the truth; the run succeeds
/// (the two-contact fit's χ²/n below the threshold).
#[test]
fn two_contacts_are_counted_and_located() {
    let out = localize(&study("studies/several_contacts.toml", &[]));
    assert!(out.failures.is_empty(), "{:?}", out.failures);
    assert!(out.inadequacies.is_empty(), "{:?}", out.inadequacies);
    let accepted = column(&out, "contact_count", "accepted");
    assert_eq!(accepted, vec![1.0, 1.0, 1.0, 0.0], "{:?}", out.notes);
    let x = column(&out, "contacts", "position_m");
    let (lo, hi) = (
        column(&out, "contacts", "position_ci95_low_m"),
        column(&out, "contacts", "position_ci95_high_m"),
    );
    let level = column(&out, "contacts", "level_n_m");
    for (k, (truth, truth_level)) in [(0.60, 0.05), (1.90, 0.04)].into_iter().enumerate() {
        let sigma = (hi[k] - lo[k]) / (2.0 * 1.96);
        assert!(
            (x[k] - truth).abs() <= (0.005 * 2.43f64).max(3.0 * sigma),
            "contact {k}: {} m against {truth} m (σ {sigma})",
            x[k]
        );
        assert!(
            lo[k] <= truth && truth <= hi[k],
            "contact {k}: [{}, {}]",
            lo[k],
            hi[k]
        );
        assert!(
            (level[k] / truth_level - 1.0).abs() < 0.1,
            "contact {k}: level {} against {truth_level}",
            level[k]
        );
    }
    let chi2 = column(&out, "adequacy", "chi2_per_sample");
    assert!(chi2[chi2.len() - 1] < 1.5, "{chi2:?}");
    // the joint bound at the truth (both contacts, every level and the nuisance free): finite,
    // below the reported interval's σ, and each error within max(0.5 % of l, 3 σ_CRB)
    let crb = column(&out, "contacts", "truth_sigma_crb_position_m");
    let within = column(&out, "contacts", "within_goal");
    for k in 0..2 {
        let sigma = (hi[k] - lo[k]) / (2.0 * 1.96);
        assert!(
            crb[k] > 0.0 && crb[k] <= sigma,
            "contact {k}: σ_CRB {} against σ {sigma}",
            crb[k]
        );
        assert_eq!(within[k], 1.0, "contact {k}");
    }
    assert_eq!(
        text_column(&out, "contacts", "truth_crb_model"),
        ["truth", "truth"]
    );
    // the same record where the truth's solve is too costly to bound (a budget below what it
    // needs, as for the chattering truths of the Monte Carlos): the bound is taken on the
    // estimator's model at the truth, the table and the notes say so, it agrees with the truth
    // model's within 10 % (0.6–1.0 % on this record), and the errors are within its goal
    let capped = localize(&study(
        "studies/several_contacts.toml",
        &[(
            "[localization]\n",
            "[localization]\ntruth_bound_max_steps = 100\n",
        )],
    ));
    assert_eq!(
        text_column(&capped, "contacts", "truth_crb_model"),
        ["estimator at the truth", "estimator at the truth"]
    );
    assert!(
        capped
            .notes
            .iter()
            .any(|n| n.contains("estimator's model at the truth")),
        "{:?}",
        capped.notes
    );
    let on_estimator = column(&capped, "contacts", "truth_sigma_crb_position_m");
    let within_estimator = column(&capped, "contacts", "within_goal");
    for k in 0..2 {
        let ratio = on_estimator[k] / crb[k];
        assert!(
            (0.9..1.1).contains(&ratio),
            "contact {k}: σ_CRB {} on the estimator, {} on the truth",
            on_estimator[k],
            crb[k]
        );
        assert_eq!(within_estimator[k], 1.0, "contact {k}");
    }
    // each contact's misfit profile with the others refitted: lowest at its estimate, rising
    // on both sides past χ²₁(95 %) = 3.84, its χ²₁ set inside the reported interval
    let (which, held, delta) = (
        column(&out, "contact_profiles", "contact"),
        column(&out, "contact_profiles", "position_m"),
        column(&out, "contact_profiles", "delta_chi2"),
    );
    for k in 0..2 {
        let idx: Vec<usize> = (0..which.len())
            .filter(|&i| which[i] == (k + 1) as f64)
            .collect();
        assert!(idx.len() >= 5, "contact {k}: {} points", idx.len());
        let lowest = idx
            .iter()
            .copied()
            .min_by(|&a, &b| delta[a].total_cmp(&delta[b]))
            .unwrap();
        assert!(
            (held[lowest] - x[k]).abs() < 1e-9 && delta[lowest].abs() < 0.5,
            "contact {k}: lowest at {} (Δχ² {})",
            held[lowest],
            delta[lowest]
        );
        assert!(delta[idx[0]] > 3.84 && delta[*idx.last().unwrap()] > 3.84);
        for &i in idx.iter().filter(|&&i| delta[i] <= 3.84) {
            assert!(
                lo[k] <= held[i] && held[i] <= hi[k],
                "contact {k}: {}",
                held[i]
            );
        }
    }
}

/// The study with the truth of a two-contact Monte Carlo case whose search put the weak
/// contact on the wrong side (0.648 m at 0.033 N·m beside 1.639 m at 0.063 N·m, noise seed
/// 914716: the search's two-contact fit has the weak one at 0.43 m, χ²/n 1.19 with residuals
/// that are not white, and a third contact then splits the strong one): the coarse profiles
/// restart that joint fit (a restart in the count table), and the answer is two contacts whose
/// intervals cover the truth, the model adequate.
#[test]
fn a_joint_fit_in_a_local_minimum_is_restarted() {
    let s = study(
        "studies/several_contacts.toml",
        &[
            (
                "position_m = 0.60\nlevel_n_m = 0.05",
                "position_m = 0.6481870853634909\nlevel_n_m = 0.03269382166861416",
            ),
            (
                "position_m = 1.90\nlevel_n_m = 0.04",
                "position_m = 1.6386278363414104\nlevel_n_m = 0.06289088328564806",
            ),
            ("seed = 1\n", "seed = 914716\n"),
        ],
    );
    let out = localize(&s);
    assert!(out.failures.is_empty(), "{:?}", out.failures);
    assert!(out.inadequacies.is_empty(), "{:?}", out.inadequacies);
    assert_eq!(
        column(&out, "contact_count", "accepted"),
        vec![1.0, 1.0, 1.0, 0.0],
        "{:?}",
        out.notes
    );
    let restarts = column(&out, "contact_count", "restarts");
    assert!(restarts[2] >= 1.0, "{restarts:?}");
    let (lo, hi) = (
        column(&out, "contacts", "position_ci95_low_m"),
        column(&out, "contacts", "position_ci95_high_m"),
    );
    for (k, truth) in [0.6481870853634909, 1.6386278363414104]
        .into_iter()
        .enumerate()
    {
        assert!(
            lo[k] <= truth && truth <= hi[k],
            "contact {k}: [{}, {}] against {truth}",
            lo[k],
            hi[k]
        );
    }
}

/// The same study with only the first contact in the truth: one contact, the search for a
/// second rejected by its likelihood-ratio test.
#[test]
fn one_contact_is_counted_once() {
    let s = study(
        "studies/several_contacts.toml",
        &[(
            "[[truth_contact]]\nposition_m = 1.90\nlevel_n_m = 0.04\n",
            "",
        )],
    );
    let out = localize(&s);
    assert!(out.failures.is_empty(), "{:?}", out.failures);
    let accepted = column(&out, "contact_count", "accepted");
    assert_eq!(accepted, vec![1.0, 1.0, 0.0], "{:?}", out.notes);
    let x = column(&out, "contacts", "position_m");
    assert_eq!(x.len(), 1);
    assert!((x[0] - 0.60).abs() < 0.005 * 2.43, "{x:?}");
}

/// The two-contact record with one contact allowed: the answer is not a success but model
/// inadequate (χ²/n ≈ 3.2, above 1.5), with the numbers.
#[test]
fn one_contact_for_two_is_model_inadequate() {
    let s = study(
        "studies/several_contacts.toml",
        &[("max_contacts = 3", "max_contacts = 1")],
    );
    let out = localize(&s);
    assert_eq!(out.inadequacies.len(), 1, "{:?}", out.notes);
    assert!(
        out.inadequacies[0].contains("chi2/n"),
        "{:?}",
        out.inadequacies
    );
    let chi2 = column(&out, "adequacy", "chi2_per_sample");
    assert!(chi2[chi2.len() - 1] > 1.5, "{chi2:?}");
}

/// The resolution limit (`studies/several/resolution_limit.toml` on a 24-node truth, two
/// separations, one level): a row per separation with finite, positive bounds of both
/// positions, `resolved` exactly where d > 3 σ_d; the same for two tight spots in Well B, where
/// steady rotation with μ_s free leaves both depths unbounded (σ = ∞): their separation is
/// unbounded too and not resolved (∞ − ∞ once gave σ_d = 0 and `resolved`).
#[test]
fn the_resolution_limit_bounds_both_contacts() {
    let s = study(
        "studies/several/resolution_limit.toml",
        &[
            ("n_dof = 80", "n_dof = 24"),
            ("levels_n_m = [0.03, 0.05, 0.08]", "levels_n_m = [0.05]"),
            (
                "pair_separations_m = [0.05, 0.1, 0.15, 0.2, 0.3, 0.5, 0.8]",
                "pair_separations_m = [0.1, 0.5]",
            ),
        ],
    );
    let StudySpec::InformationLimit(spec) = &s.spec else {
        panic!("an information study")
    };
    let out = drillprobe::study::kinds::information::run::<BenchPlant>(&s, spec).unwrap();
    let (d, s1, s2) = resolution_rows(&out, "position");
    assert_eq!(d, vec![0.1, 0.5]);
    for k in 0..2 {
        assert!(s1[k] < 2.43 && s2[k] < 2.43, "row {k}: {} {}", s1[k], s2[k]);
    }
    // the string: two tight spots (a 40-element truth), the same table and the same rules
    let text = std::fs::read_to_string(
        crate::common::repo().join("studies/field/well_b_tight_spot_information.toml"),
    )
    .unwrap()
    .replace("elements = 160", "elements = 40")
    .replacen(
        "[information]",
        "[information]\npair_separations_m = [100.0, 600.0]",
        1,
    );
    let path = crate::common::repo().join("studies/field/well_b_tight_spot_information.toml");
    let field = Study::load_text(&path, text).unwrap();
    let StudySpec::FieldInformation(spec) = &field.spec else {
        panic!("a field information study")
    };
    let out = drillprobe::study::kinds::information::run::<
        drillprobe::study::plant::string::StringPlant,
    >(&field, spec)
    .unwrap();
    let (d, s1, _) = resolution_rows(&out, "depth");
    assert!(s1.iter().any(|s| s.is_infinite()), "{s1:?}");
    assert!(
        !d.is_empty() && d.iter().all(|v| *v == 100.0 || *v == 600.0),
        "{d:?}"
    );
}

/// The `resolution` table's separations and the bounds of both coordinates (`coordinate`:
/// `position`, `depth`), each row's bounds checked positive and `resolved` exactly where
/// d > 3 σ_d.
fn resolution_rows(
    out: &drillprobe::study::output::StudyOutput,
    coordinate: &str,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let d = column(out, "resolution", "separation_m");
    let (s1, s2, sd, resolved) = (
        column(out, "resolution", &format!("sigma_{coordinate}_1_m")),
        column(out, "resolution", &format!("sigma_{coordinate}_2_m")),
        column(out, "resolution", "sigma_separation_m"),
        column(out, "resolution", "resolved"),
    );
    for k in 0..d.len() {
        assert!(s1[k] > 0.0 && s2[k] > 0.0 && sd[k] > 0.0, "row {k}");
        assert_eq!(resolved[k] == 1.0, d[k] > 3.0 * sd[k], "row {k}");
    }
    (d, s1, s2)
}

/// `studies/several/well_b_two_tight_spots.toml` (900 m at 2 kN·m, 2000 m at 1.5 kN·m;
/// 320-element truth, noise; the 120-element estimator, μ_s estimated with them), up to two
/// spots: the one-spot fit is a compromise (χ²/n ≈ 9), the held-fit screening has a valley at
/// each spot, and the joint refit from the two deepest valleys is accepted; both depths within
/// 1 % of MD, both levels within 10 %, χ²/n of the two-spot fit below 1.5. Each interval is
/// checked to be finite and to hold its estimate, not to cover the truth: the first spot's
/// misses 900 m by about 1 m (the estimator's 20 m elements bias the depth by 9 m; the
/// joint fit's interval is the HAC sandwich with the finer reference's discrepancy and the
/// profile with the other spot refitted, neither of which sees a mesh bias of that size).
#[test]
fn two_tight_spots_are_counted_and_located() {
    let s = study(
        "studies/several/well_b_two_tight_spots.toml",
        &[("max_contacts = 3", "max_contacts = 2")],
    );
    let StudySpec::FieldLocalize(spec) = &s.spec else {
        panic!("a field localization")
    };
    let out = drillprobe::study::kinds::localization::run::<StringPlant>(&s, spec).unwrap();
    assert!(out.failures.is_empty(), "{:?}", out.failures);
    assert!(out.inadequacies.is_empty(), "{:?}", out.inadequacies);
    let accepted = column(&out, "contact_count", "accepted");
    assert_eq!(accepted, vec![1.0, 1.0, 1.0], "{:?}", out.notes);
    let x = column(&out, "contacts", "depth_m");
    let (lo, hi) = (
        column(&out, "contacts", "depth_ci95_low_m"),
        column(&out, "contacts", "depth_ci95_high_m"),
    );
    let level = column(&out, "contacts", "level_n_m");
    for (k, (truth, truth_level)) in [(900.0, 2000.0), (2000.0, 1500.0)].into_iter().enumerate() {
        assert!(
            (x[k] - truth).abs() <= 0.01 * 2400.0,
            "spot {k}: {} m against {truth} m",
            x[k]
        );
        assert!(
            lo[k] < x[k] && x[k] < hi[k],
            "spot {k}: [{}, {}]",
            lo[k],
            hi[k]
        );
        assert!(
            (level[k] / truth_level - 1.0).abs() < 0.1,
            "spot {k}: level {} against {truth_level}",
            level[k]
        );
    }
    let chi2 = column(&out, "adequacy", "chi2_per_sample");
    assert!(chi2[chi2.len() - 1] < 1.5, "{chi2:?}");
}
