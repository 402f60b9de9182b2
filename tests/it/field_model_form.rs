//! The string's model-form choices (issue 32): Kelvin–Voigt internal damping in the chain
//! (its modal damping, energy balance and Jacobian), the cross-check against an independent
//! implementation of Well B (`studies/field/well_b_stick_slip_reference.toml`), model adequacy
//! on a record the estimator's model cannot explain, and model selection from that record.

use drillprobe::drillstring::record::BhaConvention;
use drillprobe::drillstring::setpoint::SetpointProgram;
use drillprobe::drillstring::{DrillString, ModelForm};
use drillprobe::numerics::ode::{IntegrationStatus, IntegratorSettings};
use drillprobe::study::plant::string::StringPlant;
use drillprobe::study::spec::StudySpec;

use crate::common::repo;
use crate::field_string::{loop_of, well_b};
use crate::plant_seam::{column, study};

/// The independent reference's conventions: Kelvin–Voigt 2 ms, no external damping,
/// regularization 3 mrad/s.
fn reference_form(s: &DrillString) -> DrillString {
    ModelForm {
        external_damping_rate_per_s: Some(0.0),
        kelvin_voigt_s: Some(0.002),
        regularization_speed_rad_s: Some(0.003),
    }
    .apply(s)
    .unwrap()
}

/// Kelvin–Voigt damping C = ηK is diagonal in the undamped modes: with friction, external
/// damping and the controller off, every mode of the linearized loop has |λ| = ω_j (the
/// chain's undamped frequency) and damping ratio ζ_j = η ω_j / 2; the rigid rotation is not
/// damped (its eigenvalues stay at zero).
#[test]
fn kelvin_voigt_damps_each_mode_by_half_eta_omega() {
    let mut s = reference_form(&well_b(BhaConvention::Sections));
    s.wall_friction.static_coefficient = 0.0;
    s.top_drive.proportional_gain_n_m_s_per_rad = 0.0;
    s.top_drive.integral_gain_n_m_per_rad = 0.0;
    let dynamics = loop_of(&s, 20, SetpointProgram::constant(4.0));
    let undamped = dynamics
        .chain
        .eigen(drillprobe::drillstring::exact::TopCondition::FreeWithTopDrive)
        .unwrap();
    let eigenvalues = dynamics.linearized_eigenvalues(4.0).unwrap();
    // the rigid rotation's double zero (a Jordan block) splits into ±1e-6: not a mode
    let oscillating: Vec<_> = eigenvalues
        .iter()
        .filter(|z| z.im > 0.0 && z.norm() > 1e-3)
        .collect();
    let eta = s.internal_damping_s;
    for (j, z) in oscillating.iter().take(8).enumerate() {
        let w = undamped.omegas_rad_s[j + 1];
        let zeta = -z.re / z.norm();
        assert!(
            (z.norm() - w).abs() <= 1e-7 * w,
            "mode {j}: |λ| {} vs ω {w}",
            z.norm()
        );
        assert!(
            (zeta - 0.5 * eta * w).abs() <= 1e-7 * (0.5 * eta * w),
            "mode {j}: ζ {zeta} vs ηω/2 {}",
            0.5 * eta * w
        );
    }
}

/// The energy ledger carries the internal damping's power Σ c_e (Δω_e)²: kinetic + elastic +
/// dissipated − drive work stays at 0 along a start-up with the reference's model form.
#[test]
fn energy_balance_holds_with_kelvin_voigt_damping() {
    let s = reference_form(&well_b(BhaConvention::Sections));
    let mut dynamics = loop_of(
        &s,
        30,
        SetpointProgram::ramp(s.top_drive.setpoint_rad_s, 10.0),
    );
    dynamics.track_work = true;
    let settings = IntegratorSettings {
        rtol: 1e-9,
        atol: 1e-9,
        ..Default::default()
    };
    let run = dynamics.simulate(None, 20.0, 0.5, settings);
    assert_eq!(run.status, IntegrationStatus::Completed);
    let last = dynamics.energy(run.states.last().unwrap());
    let scale = last.drive_work_j;
    assert!(scale > 1e5);
    for y in &run.states {
        let e = dynamics.energy(y);
        assert!(
            e.balance_j().abs() <= 1e-6 * scale,
            "balance {} of {scale} J",
            e.balance_j()
        );
    }
    assert!(last.damping_dissipated_j > 0.0, "Kelvin–Voigt dissipates");
}

/// The analytic Jacobian with Kelvin–Voigt damping against central differences.
#[test]
fn jacobian_with_kelvin_voigt_matches_finite_differences() {
    let mut s = reference_form(&well_b(BhaConvention::Sections));
    // a smoother law than the reference's so the differences resolve its slope
    s.wall_friction.regularization_speed_rad_s = 0.05;
    let mut dynamics = loop_of(&s, 12, SetpointProgram::constant(4.0));
    dynamics.track_work = true;
    let m = dynamics.n_states();
    let n = dynamics.n_nodes();
    let y: Vec<f64> = (0..m)
        .map(|k| {
            if k < n {
                0.01 * k as f64
            } else if k < 2 * n {
                1.0 + 0.3 * (k - n) as f64
            } else {
                0.2
            }
        })
        .collect();
    let jac = dynamics.jacobian(1.0, &y);
    let (mut fp, mut fm) = (vec![0.0; m], vec![0.0; m]);
    for k in 0..m {
        let h = 1e-6 * (1.0 + y[k].abs());
        let (mut yp, mut ym) = (y.clone(), y.clone());
        yp[k] += h;
        ym[k] -= h;
        dynamics.rhs(1.0, &yp, &mut fp);
        dynamics.rhs(1.0, &ym, &mut fm);
        for r in 0..m {
            let fd = (fp[r] - fm[r]) / (2.0 * h);
            assert!(
                (jac[r * m + k] - fd).abs() <= 1e-5 * (1.0 + fd.abs()),
                "J[{r},{k}] = {} vs {fd}",
                jac[r * m + k]
            );
        }
    }
}

/// The shipped cross-check study (80 elements, its mesh check on 160): the mesh converged
/// (every metric moves by < 1 %), and the finest run within the stated tolerances of the
/// reference's published 160-element metrics (period 2 %, torque mean 2 %, peak-to-peak 5 %,
/// bit speed max 3 %, stick fraction ±0.03), and the surface torque within 1 % rms of the
/// reference's signal over the start-up (0–10 s).
#[test]
fn well_b_matches_the_independent_reference() {
    let s = study("studies/field/well_b_stick_slip_reference.toml", &[]);
    let StudySpec::StickSlip(spec) = &s.spec else {
        panic!("a stick_slip study")
    };
    let out = drillprobe::study::kinds::stick_slip::stick_slip(&s, spec).unwrap();
    assert!(out.failures.is_empty(), "{:?}", out.failures);
    let converged = column(&out, "mesh_check", "converged");
    assert!(converged.iter().all(|c| *c == 1.0), "{:?}", out.notes);
    let within = column(&out, "reference_comparison", "within");
    let difference = column(&out, "reference_comparison", "difference");
    assert_eq!(within.len(), 5);
    assert!(
        within.iter().all(|w| *w == 1.0),
        "differences {difference:?}"
    );
    // the shipped integrator (all friction implicit, rtol 1e-4) against BDF at 1e-7 on the
    // same mesh (the `compare` row): every metric within 0.2 %
    let metrics = out
        .tables
        .iter()
        .find(|t| t.name == "stick_slip_metrics")
        .unwrap();
    let runs = match &metrics.columns.iter().find(|(n, _)| n == "run").unwrap().1 {
        drillprobe::record::ColumnData::Str(v) => v.clone(),
        _ => panic!("run is text"),
    };
    let (main, bdf) = (
        runs.iter().position(|r| r == "main").unwrap(),
        runs.iter().position(|r| r == "compare_1").unwrap(),
    );
    for name in [
        "period_s",
        "bit_speed_max_rad_s",
        "surface_torque_mean_n_m",
        "surface_torque_peak_to_peak_n_m",
        "stick_fraction",
    ] {
        let v = column(&out, "stick_slip_metrics", name);
        assert!(
            (v[main] - v[bdf]).abs() <= 2e-3 * v[bdf].abs(),
            "{name}: {} (imex_wall) vs {} (bdf)",
            v[main],
            v[bdf]
        );
    }
    let rms = column(&out, "reference_series_difference", "relative_rms");
    // the first row: surface torque over 0–10 s
    assert!(
        rms[0] < 0.01,
        "surface torque rms over 0–10 s: {} of its std",
        rms[0]
    );
}

/// The reference's start-up record (0–12 s) with the string file's model form (external
/// viscous damping, 0.05 rad/s regularization): χ²/n far above 1.5, so the run is model
/// inadequate, not a success, and its widened interval covers the reference's μ_s = 0.3; with
/// model selection between that form and the reference's, the reference's is selected with an
/// adequate fit and a covering interval.
#[test]
fn a_record_from_another_model_is_inadequate_and_selection_finds_its_form() {
    let window = ("window_s = [0.0, 12.0]", "window_s = [0.0, 12.0]");
    let forms = "# The string file's form";
    let path = repo().join("studies/field/well_b_model_selection.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    // one form: the file's
    let single = text[..text.find(forms).unwrap()].replacen(window.0, window.1, 1);
    let single = drillprobe::study::Study::load_text(&path, single).unwrap();
    let StudySpec::FieldEstimate(spec) = &single.spec else {
        panic!("a field estimate")
    };
    let out = drillprobe::study::kinds::estimate::run::<StringPlant>(&single, spec).unwrap();
    assert!(out.failures.is_empty(), "{:?}", out.failures);
    assert_eq!(out.inadequacies.len(), 1, "{:?}", out.notes);
    let chi2 = column(&out, "adequacy", "chi2_per_sample");
    assert!(chi2[2] > 10.0, "chi2/n {chi2:?}");
    let (lo, hi) = (
        column(&out, "estimates", "ci95_low")[0],
        column(&out, "estimates", "ci95_high")[0],
    );
    assert!(lo <= 0.3 && 0.3 <= hi, "widened interval [{lo}, {hi}]");
    // two forms: the file's and the reference's
    let two = text.replacen(window.0, window.1, 1).replacen(
        "[[model_forms]]\nname = \"viscous_sharp\"\nregularization_speed_rad_s = 0.003\n\n",
        "",
        1,
    );
    let two = two[..two
        .find("[[model_forms]]\nname = \"kelvin_voigt_smooth\"")
        .unwrap()]
        .to_string();
    let two = drillprobe::study::Study::load_text(&path, two).unwrap();
    let StudySpec::FieldEstimate(spec) = &two.spec else {
        panic!("a field estimate")
    };
    assert_eq!(spec.plant.model_forms.len(), 2);
    let out = drillprobe::study::kinds::estimate::run::<StringPlant>(&two, spec).unwrap();
    assert!(
        out.inadequacies.is_empty() && out.failures.is_empty(),
        "{:?}",
        out.notes
    );
    let selected = column(&out, "model_selection", "selected");
    assert_eq!(
        selected,
        vec![0.0, 1.0],
        "the Kelvin–Voigt form is selected"
    );
    let mu = column(&out, "estimates", "estimate")[0];
    let (lo, hi) = (
        column(&out, "estimates", "ci95_low")[0],
        column(&out, "estimates", "ci95_high")[0],
    );
    assert!(
        (mu - 0.3).abs() < 0.003 && lo <= 0.3 && 0.3 <= hi,
        "{mu} [{lo}, {hi}]"
    );
}

/// A global start: from μ_s = 0.9, far above the reference's 0.3 (a start-up's misfit has local
/// minima in μ_s: the breakaway time moves with it), the scan of 10 log-spaced values in
/// [0.1, 1.0] starts the fit in the right valley: μ_s within 0.3 % of 0.3, interval covering.
#[test]
fn a_scan_of_the_box_starts_the_fit_in_the_right_valley() {
    let path = repo().join("studies/field/well_b_model_selection.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let text = text[..text.find("# The string file's form").unwrap()]
        .replacen(
            "bha = \"sections\"",
            "bha = \"sections\"\nmodel_form = { kelvin_voigt_s = 0.002, external_damping_rate_per_s = 0.0, regularization_speed_rad_s = 0.003 }",
            1,
        )
        .replacen("initial = 0.25\nlower = 0.02", "initial = 0.9\nlower = 0.1", 1)
        .replacen("[[unknowns]]", "[estimation]\nscan_points = 10\n\n[[unknowns]]", 1);
    let s = drillprobe::study::Study::load_text(&path, text).unwrap();
    let StudySpec::FieldEstimate(spec) = &s.spec else {
        panic!("a field estimate")
    };
    assert_eq!(spec.estimation.scan_points, 10);
    let out = drillprobe::study::kinds::estimate::run::<StringPlant>(&s, spec).unwrap();
    assert!(
        out.failures.is_empty() && out.inadequacies.is_empty(),
        "{:?}",
        out.notes
    );
    let mu = column(&out, "estimates", "estimate")[0];
    let (lo, hi) = (
        column(&out, "estimates", "ci95_low")[0],
        column(&out, "estimates", "ci95_high")[0],
    );
    assert!(
        (mu - 0.3).abs() < 0.001 && lo <= 0.3 && 0.3 <= hi,
        "{mu} [{lo}, {hi}]"
    );
}

/// The tight-spot localization on a record from the reference's model form (a 320-element
/// Kelvin–Voigt truth, 2 kN·m at 1200 m) with the string file's form: the run is model
/// inadequate, not a success; χ²/n in the `adequacy` table above the threshold; the depth
/// interval widened by √(χ²/n) about the estimate.
#[test]
fn a_tight_spot_record_from_another_model_is_model_inadequate() {
    let s = study(
        "studies/field/cross_model/well_b_tight_spot_cross_model.toml",
        &[],
    );
    let StudySpec::FieldLocalize(spec) = &s.spec else {
        panic!("a field localization")
    };
    let out = drillprobe::study::kinds::localization::run::<StringPlant>(&s, spec).unwrap();
    assert_eq!(
        out.inadequacies.len(),
        1,
        "{:?} {:?}",
        out.notes,
        out.failures
    );
    let chi2 = column(&out, "adequacy", "chi2_per_sample");
    assert!(chi2[chi2.len() - 1] > 1.5, "{chi2:?}");
    let d = column(&out, "localization_result", "depth_m")[0];
    let (lo, hi) = (
        column(&out, "localization_result", "depth_ci95_low_m")[0],
        column(&out, "localization_result", "depth_ci95_high_m")[0],
    );
    assert!(
        lo < d && d < hi && (d - 1200.0).abs() < 100.0,
        "{d} [{lo}, {hi}]"
    );
}
