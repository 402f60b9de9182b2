//! A tight spot on the FE chain: the mesh gives it a node of its own, its depth moves the nodes
//! of its section (the mesh derivative against the analytic one), and its depth's
//! Cramér–Rao bound converges as the mesh is refined.

use drillprobe::drillstring::chain::StringChain;
use drillprobe::drillstring::parameters::StringParameter as P;
use drillprobe::drillstring::record::BhaConvention;
use drillprobe::drillstring::setpoint::SetpointProgram;
use drillprobe::drillstring::{DrillString, TightSpot};
use drillprobe::forward::string::StringOperator;
use drillprobe::forward::{Channel, ForwardOperator};
use drillprobe::numerics::ode::{IntegratorSettings, OdeMethod};

use crate::field_string::well_b;

/// Well B (every BHA section) with 2 kN·m tight spots at `depths_m`.
fn well_b_with_spots(depths_m: &[f64]) -> DrillString {
    let mut s = well_b(BhaConvention::Sections);
    s.tight_spots = depths_m
        .iter()
        .map(|&d| TightSpot {
            measured_depth_m: d,
            level_n_m: 2000.0,
        })
        .collect();
    s
}

/// Spots at 1206 m (drill pipe) and 2300 m (inside the second BHA section) are nodes of the
/// 120-element chain, each element within [0.1, 2] of D/N long; a spot 0.08 m below the
/// pipe/BHA boundary (2240.92 m), closer than a tenth of D/N, stays inside its element with its
/// share of the two nodes and no mesh derivative.
#[test]
fn every_tight_spot_is_a_node_of_its_own() {
    let s = well_b_with_spots(&[1206.0, 2300.0, 2241.0]);
    let chain = StringChain::new(&s, 120).unwrap();
    let target = s.measured_depth_m() / 120.0;
    for w in chain.node_depth_m.windows(2) {
        let h = w[1] - w[0];
        assert!(
            (0.1 * target..=2.0 * target).contains(&h),
            "element of {h} m at {} m",
            w[0]
        );
    }
    for (k, depth) in [(0, 1206.0), (1, 2300.0)] {
        let spot = &chain.tight_spots[k];
        let node = if spot.weight == 1.0 {
            spot.element + 1
        } else {
            spot.element
        };
        assert!(spot.weight == 0.0 || spot.weight == 1.0, "{spot:?}");
        assert_eq!(chain.node_depth_m[node], depth, "spot {k}");
        assert!(spot.mesh_derivative.is_some(), "spot {k}");
        assert_eq!(spot.loaded_nodes().collect::<Vec<_>>(), vec![node]);
    }
    let near = &chain.tight_spots[2];
    assert!(near.mesh_derivative.is_none());
    assert!(near.weight > 0.0 && near.weight < 0.1, "{near:?}");
    assert_eq!(chain.node_depth_m[near.element], 2240.92);
    assert_eq!(near.loaded_nodes().count(), 2);
}

/// A spot at d = 1206 m cuts the drill pipe [0, b] into n1 elements of d/n1 and n2 of
/// (b − d)/n2: ∂k/∂d = −k/d above it and k/(b − d) below, ∂M/∂d = ρJ/n1 and −ρJ/n2 at the
/// interior nodes and ρJ(1/n1 − 1/n2)/2 at the spot's node, nothing outside the pipe; the
/// string's total inertia does not move (Σ ∂M_i/∂d = 0). The chain's central differences
/// against these within 1e-7 relative.
#[test]
fn a_spots_mesh_derivative_is_the_analytic_one() {
    let depth = 1206.0;
    let s = well_b_with_spots(&[depth]);
    let chain = StringChain::new(&s, 120).unwrap();
    let m = chain.tight_spots[0].mesh_derivative.clone().unwrap();
    let pipe = &s.sections[0];
    let b = pipe.length_m;
    let node = chain.node_depth_m.iter().position(|&x| x == depth).unwrap();
    let n1 = node;
    let n2 = chain.elements_per_section[0] - n1;
    let close = |a: f64, e: f64| (a - e).abs() <= 1e-7 * e.abs().max(1e-300);
    for (e, (k, dk)) in chain
        .element_stiffness_n_m
        .iter()
        .zip(&m.stiffness)
        .enumerate()
    {
        let expected = if e < n1 {
            -k / depth
        } else if e < n1 + n2 {
            k / (b - depth)
        } else {
            0.0
        };
        assert!(
            close(*dk, expected) || (expected == 0.0 && *dk == 0.0),
            "element {e}: {dk} vs {expected}"
        );
    }
    let rho_j = pipe.inertia_per_length_kg_m();
    for (i, dm) in m.inertia.iter().enumerate() {
        let expected = match i {
            0 => rho_j / (2.0 * n1 as f64),
            i if i < n1 => rho_j / n1 as f64,
            i if i == n1 => 0.5 * rho_j * (1.0 / n1 as f64 - 1.0 / n2 as f64),
            i if i < n1 + n2 => -rho_j / n2 as f64,
            i if i == n1 + n2 => -rho_j / (2.0 * n2 as f64),
            _ => 0.0,
        };
        assert!(
            close(*dm, expected) || (expected == 0.0 && *dm == 0.0),
            "node {i}: {dm} vs {expected}"
        );
    }
    let total: f64 = m.inertia.iter().sum();
    let scale: f64 = m.inertia.iter().map(|x| x.abs()).sum();
    assert!(total.abs() <= 1e-9 * scale, "Σ ∂M/∂d = {total}");
}

/// σ_CRB of a 2 kN·m tight spot's depth (the wall-friction coefficient and the spot's level
/// free) under today's Well B start-up (2 s ramp to 100 rpm, 10 s at 20 Hz, σ 1 % of the mean
/// torque and 0.05 rad/s), on the 240- and 480-element chains (IMEX at 1e-7): within 3 % of
/// each other at 1206 m and 2000 m. (With the spot inside its element by the shape functions
/// they were 11 % and 12 % apart, and 1.3 against 3.6 m at 120 and 240 elements.)
#[test]
fn a_tight_spots_depth_bound_converges_with_the_mesh() {
    for depth in [1206.0, 2000.0] {
        let bounds: Vec<f64> = [240, 480]
            .iter()
            .map(|&n| depth_bound_m(&well_b_with_spots(&[depth]), n))
            .collect();
        let rel = (bounds[0] - bounds[1]).abs() / bounds[1];
        assert!(
            rel <= 0.03,
            "{depth} m: sigma_CRB {:.3} m (240) vs {:.3} m (480)",
            bounds[0],
            bounds[1]
        );
        assert!(bounds[1] > 0.1 && bounds[1] < 100.0, "{bounds:?}");
    }
}

/// √[(JᵀWJ)⁻¹]_dd for (μ_s, d, T) on `elements` elements.
fn depth_bound_m(string: &DrillString, elements: usize) -> f64 {
    let pi = std::f64::consts::PI;
    let program = SetpointProgram {
        points: vec![(0.0, 0.0), (2.0, 100.0 * pi / 30.0)],
    };
    let times: Vec<f64> = (0..=200).map(|k| k as f64 * 0.05).collect();
    let settings = IntegratorSettings {
        method: OdeMethod::Imex,
        rtol: 1e-7,
        atol: 1e-7,
        ..Default::default()
    };
    let op = StringOperator::new(string.clone(), elements, program, settings, times);
    let params = [
        P::WallFrictionCoefficient,
        P::TightSpotDepth(0),
        P::TightSpotLevel(0),
    ];
    let p = op
        .predict_with_sensitivities(&Channel::FIELD, &params)
        .unwrap();
    let torque = &p.signals[0];
    let sigma = [
        0.01 * torque.iter().map(|v| v.abs()).sum::<f64>() / torque.len() as f64,
        0.05,
    ];
    let fisher = faer::Mat::<f64>::from_fn(3, 3, |a, b| {
        (0..2)
            .map(|c| {
                let (sa, sb) = (&p.sensitivities[c][a], &p.sensitivities[c][b]);
                sa.iter().zip(sb).map(|(x, y)| x * y).sum::<f64>() / sigma[c].powi(2)
            })
            .sum()
    });
    use faer::linalg::solvers::DenseSolveCore;
    fisher.partial_piv_lu().inverse()[(1, 1)].sqrt()
}

/// The truth's sensitivities are those of the continuous sensitivity equations: the shipped
/// Well B design on a 160-element truth, today's start-up, a tight spot at 2400 m that the
/// 10 s record never breaks loose. Riding on the state's steps, Tsit45's sensitivities grew
/// without bound there (a Fisher information of condition ~1e18: σ_CRB = ∞); under error
/// control they give the bound of the IMEX truth (whose sensitivities stay bounded) to 1 %.
#[test]
fn the_truths_bound_holds_where_a_stuck_spot_rides_on_the_steps() {
    use drillprobe::study::plant::string::StringPlant;
    use drillprobe::study::spec::StudySpec;
    let bound = |method: &str| {
        let path = crate::common::repo().join("studies/design/well_b_start_up.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let text = text[..text.find("[design.variables]").unwrap()]
            .replacen(
                "elements = 320\nrtol = 1e-9",
                &format!("elements = 160\nrtol = 1e-9\n{method}"),
                1,
            )
            .replacen(
                "depths_m = [300.0, 600.0, 900.0, 1200.0, 1500.0, 1800.0, 2100.0, 2400.0]",
                "depths_m = [2400.0]",
                1,
            );
        let text = format!(
            "{text}[design.variables]\n\"protocol.setpoint_rpm\" = [[[0.0, 0.0], [2.0, 100.0]]]\n"
        );
        assert!(text.contains("elements = 160") && text.contains("[2400.0]"));
        let s = drillprobe::study::Study::load_text(&path, text).unwrap();
        let StudySpec::FieldDesign(spec) = &s.spec else {
            panic!("a field design study")
        };
        let out = drillprobe::study::kinds::design::run::<StringPlant>(&s, spec).unwrap();
        crate::plant_seam::column(&out, "prior_sigma", "sigma_depth_m")[0]
    };
    let (tsit, imex) = (bound(""), bound("method = \"imex\""));
    assert!(tsit.is_finite() && imex.is_finite(), "{tsit} vs {imex}");
    assert!((tsit - imex).abs() <= 0.01 * imex, "{tsit} vs {imex}");
}
