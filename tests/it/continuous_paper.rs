//! Table 3 (paper §2.2.1) for both l1 variants of ERRATA 2, against
//! `data/reference/paper_tables.toml`.

use drillprobe::continuous::ContinuousModel;
use drillprobe::reference::PaperTables;

use crate::common::{paper_bench, repo};

fn tables() -> PaperTables {
    PaperTables::load(&repo().join("data/reference/paper_tables.toml")).unwrap()
}

/// Variant `table3_l1` (l1 = 1.7415 m): the high frequencies reproduce every printed digit
/// (|Δλ| ≤ 5e-5); the low ones agree within the ERRATA-3 tolerance stored with each row.
#[test]
fn table3_reproduced_with_the_l1_variant_of_errata_2() {
    let t = tables();
    let bench = paper_bench(Some(&t.table3.variant_reproducing));
    let model = ContinuousModel::from_bench(&bench).unwrap();
    let s = model.natural_frequencies(25.0, 1e-14).unwrap();
    assert_eq!(
        s.lambdas.len(),
        10,
        "rigid + 9 printed modes below 25: {:?}",
        s.lambdas
    );
    assert_eq!(s.lambdas[0], 0.0);
    for row in &t.table3.rows {
        let lambda = s.lambdas[row.mode - 1];
        assert!(
            (lambda - row.lambda).abs() <= row.lambda_abs_tol,
            "mode {}: lambda {lambda:.6} vs printed {} (tol {})",
            row.mode,
            row.lambda,
            row.lambda_abs_tol
        );
        let f = model.freq_hz(lambda);
        let tol = row
            .freq_hz_abs_tol
            .unwrap_or(0.0)
            .max(row.freq_hz_rel_tol.unwrap_or(0.0) * row.freq_hz);
        assert!(
            (f - row.freq_hz).abs() <= tol,
            "mode {}: {f:.3} Hz vs printed {} (tol {tol})",
            row.mode,
            row.freq_hz
        );
    }
    // ERRATA 3: the correct low frequencies
    assert!((s.lambdas[1] - 0.00316).abs() < 1e-5, "{}", s.lambdas[1]);
    assert!((s.lambdas[2] - 0.00808).abs() < 1e-5, "{}", s.lambdas[2]);
}

/// Variant `printed_l1` (l1 = 1.742 m): the printed high digits are *not* reproduced; the values
/// ERRATA 2 quotes (4.3824, 8.7647, 11.0960) are, and every printed value is within 0.1 %.
#[test]
fn table3_with_the_printed_l1_differs_as_errata_2_says() {
    let t = tables();
    let bench = paper_bench(Some("printed_l1"));
    let model = ContinuousModel::from_bench(&bench).unwrap();
    let s = model.natural_frequencies(25.0, 1e-14).unwrap();
    assert_eq!(s.lambdas.len(), 10);
    for (mode, quoted) in [(4, 4.3824), (5, 8.7647), (6, 11.0960)] {
        assert!(
            (s.lambdas[mode - 1] - quoted).abs() < 5e-5,
            "mode {mode}: {} vs {quoted}",
            s.lambdas[mode - 1]
        );
    }
    let mut any_off = false;
    for row in t.table3.rows.iter().filter(|r| r.mode >= 4) {
        let lambda = s.lambdas[row.mode - 1];
        assert!(
            ((lambda - row.lambda) / row.lambda).abs() < 1e-3,
            "mode {}: {lambda} vs {}",
            row.mode,
            row.lambda
        );
        any_off |= (lambda - row.lambda).abs() > row.lambda_abs_tol;
    }
    assert!(
        any_off,
        "the printed l1 should not reproduce every printed digit"
    );
}

/// ERRATA 4: Eq. 16 has a pole near 0.0044 and sign-change search on it misses 11.088 and
/// 22.176. The counting search has neither problem: nothing between the two low modes and 4.38,
/// and both roots are present.
#[test]
fn no_spurious_root_at_the_pole_of_eq16_and_no_missed_roots() {
    let model = ContinuousModel::from_bench(&paper_bench(Some("table3_l1"))).unwrap();
    assert_eq!(
        model.count_below(0.0044),
        2,
        "rigid + lambda_2 below the pole of Eq. 16"
    );
    assert_eq!(model.count_below(4.0), 3);
    let s = model.natural_frequencies(25.0, 1e-14).unwrap();
    assert!(s.lambdas.iter().any(|l| (l - 11.0880).abs() < 5e-5));
    assert!(s.lambdas.iter().any(|l| (l - 22.1760).abs() < 5e-5));
}

#[test]
fn paper_modes_are_m_orthonormal_to_1e_10() {
    let model = ContinuousModel::from_bench(&paper_bench(Some("table3_l1"))).unwrap();
    let s = model.natural_frequencies(25.0, 1e-15).unwrap();
    let modes = model.modes(&s.lambdas);
    let g = modes.inertia_gram();
    for i in 0..g.nrows() {
        for j in 0..g.ncols() {
            let target = if i == j { 1.0 } else { 0.0 };
            assert!(
                (g[(i, j)] - target).abs() < 1e-10,
                "M({i},{j}) = {:e}",
                g[(i, j)] - target
            );
        }
    }
    // the rigid mode is the constant of Eq. 15
    let gam: f64 = model.node_gammas().iter().sum();
    assert!((modes.value(0, 0.3) - 1.0 / (1.0 + gam).sqrt()).abs() < 1e-14);
}
