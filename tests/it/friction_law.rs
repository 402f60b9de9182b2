//! Ψ2 (Eq. 4–7): η1, B, C¹ continuity, symmetry, limits, peak (ERRATA 9).

use drillprobe::friction::{FrictionTorque, Psi2};
use proptest::prelude::*;

fn paper() -> Psi2 {
    Psi2::new(5.0, 0.9).unwrap()
}

#[test]
fn eta1_and_b_match_errata_9() {
    let p = paper();
    assert!((p.eta1 - 1.12115).abs() < 5e-6, "eta1 = {}", p.eta1);
    assert!((p.b - 21.87).abs() < 5e-3, "B = {}", p.b);
    // η1 is a root of the Eq. 6 polynomial
    let e = p.eta1;
    let poly = e.powi(3) + 3.0 / 5.0 * e * e - 3.0 * e + (1.8 - 3.0 / 5.0);
    assert!(poly.abs() < 1e-14);
}

#[test]
fn psi2_is_c1_at_the_junctions() {
    let p = paper();
    for sign in [-1.0, 1.0] {
        let e = sign * p.eta1;
        let h = 1e-9;
        let (below, above) = (p.value(e - h), p.value(e + h));
        assert!(
            (below - above).abs() < 1e-8,
            "value jump at {e}: {below} vs {above}"
        );
        let (s_below, s_above) = (p.slope(e - h), p.slope(e + h));
        assert!(
            (s_below - s_above).abs() < 1e-7,
            "slope jump at {e}: {s_below} vs {s_above}"
        );
    }
    // not C²: the second derivative jumps (cubic: −3η; exponential: α²(B−λ)e^{−αη})
    let cubic_curv = -3.0 * p.eta1;
    let exp_curv = 25.0 * (p.b - 0.9) * (-5.0 * p.eta1).exp();
    assert!((cubic_curv - exp_curv).abs() > 1.0);
}

#[test]
fn psi2_peaks_at_one_and_tends_to_lambda_s() {
    let p = paper();
    assert!((p.value(1.0) - 1.0).abs() < 1e-15);
    assert!(p.slope(1.0).abs() < 1e-15);
    for k in 0..2000 {
        let e = k as f64 * 0.01;
        assert!(p.value(e) <= 1.0 + 1e-15, "Psi2({e}) above the peak");
    }
    assert!((p.value(50.0) - 0.9).abs() < 1e-12);
    assert!((p.value(-50.0) + 0.9).abs() < 1e-12);
    assert_eq!(p.value(0.0), 0.0);
}

#[test]
fn the_exponential_branch_is_the_formula_on_both_sides_of_its_underflow() {
    // exp(−αs η) underflows to 0 near αs η = 745: the law is λs + (B − λs) exp(−αs η) up to
    // there and λs exactly (slope 0) beyond, with no jump
    let psi = paper();
    for eta in [
        2.0,
        50.0,
        140.0,
        700.0 / psi.alpha_s,
        745.0 / psi.alpha_s,
        1e4,
        1e8,
    ] {
        let e = (-psi.alpha_s * eta).exp();
        let value = psi.lambda_s + (psi.b - psi.lambda_s) * e;
        let slope = -psi.alpha_s * (psi.b - psi.lambda_s) * e;
        assert_eq!(psi.value(eta), value, "η = {eta}");
        assert_eq!(psi.value(-eta), -value, "η = −{eta}");
        assert_eq!(psi.slope(eta), slope, "η = {eta}");
    }
    assert_eq!(psi.value(1e6), psi.lambda_s);
    assert_eq!(psi.slope(1e6), 0.0);
}

#[test]
fn friction_torque_scales_with_level_and_speed() {
    let law = FrictionTorque::new(2.1678, 1e-4 * std::f64::consts::PI, paper()).unwrap();
    assert!((law.torque(1e-4 * std::f64::consts::PI) - 2.1678).abs() < 1e-12);
    assert!((law.torque(10.0) - 0.9 * 2.1678).abs() < 1e-10);
    assert!(FrictionTorque::new(-1.0, 1.0, paper()).is_err());
    assert!(FrictionTorque::new(1.0, 0.0, paper()).is_err());
}

#[test]
fn unphysical_friction_parameters_are_rejected_with_the_reason() {
    let e = Psi2::new(5.0, 1.2).unwrap_err();
    assert!(e.reason.contains("(0, 1)"), "{e}");
    let e = Psi2::new(-1.0, 0.9).unwrap_err();
    assert!(e.to_string().contains("alpha_s"), "{e}");
}

proptest! {
    #[test]
    fn psi2_is_odd_and_its_slope_matches_finite_differences(eta in -8.0f64..8.0, alpha in 1.0f64..10.0, lambda in 0.3f64..0.95) {
        let p = Psi2::new(alpha, lambda).unwrap();
        prop_assert!((p.value(eta) + p.value(-eta)).abs() < 1e-14);
        let h = 1e-6;
        if (eta.abs() - p.eta1).abs() > 2.0 * h {
            let fd = (p.value(eta + h) - p.value(eta - h)) / (2.0 * h);
            prop_assert!((fd - p.slope(eta)).abs() < 1e-6 * (1.0 + p.slope(eta).abs()), "fd {} vs {}", fd, p.slope(eta));
        }
        // friction never injects energy: T_S(ω)·ω ≥ 0
        prop_assert!(p.value(eta) * eta >= 0.0);
    }
}
