//! The convex equation-error start of the bench operator (clarabel): along a state trajectory
//! the armature equation and the rigid-body momentum balance are linear in R, k_t, k_e, the
//! friction levels, C_m and D, so their least-squares fit with bounds is a QP.
//!
//! ```text
//! armature (every sample):        v − L di/dt = R i + k_e n_R ω_d
//! momentum (before the clamp):    dH/dt = k_t n_R i − C_m n_R² ω_d − D (rᵀC₁q̇) − Σ_k T_S0,k Ψ2(ω_k/ω0)
//! ```
//! H = rᵀMq̇ is the angular momentum of the whole shaft (r: rigid rotation), C₁ the shaft damping
//! per unit D. Measured current and drive speed are used where present; H, the rotor speeds and
//! the shaft terms come from the trajectory of the model at the current estimate (so the scheme
//! alternates: estimate, simulate, estimate). Rows are weighted by the torque/voltage error a
//! current error of σ_i makes. A small ridge towards the current values (1e-3 × the mean
//! diagonal of AᵀA) holds the combinations the equations cannot separate.

use faer::Mat;

use super::BenchOperator;
use crate::coupled::parameters::BenchParameter;
use crate::error::NumericalError;
use crate::forward::{Channel, ConvexStart, Unknown};
use crate::measurement::MeasuredData;
use crate::numerics::qp::{solve_qp, Constraint, QpTolerances};

/// The equation-error estimate at the trajectory of `p_current` (SI, in the order of
/// `unknowns`). Unknowns that no equation sees keep their current value.
pub fn equation_error_estimate(
    operator: &BenchOperator,
    data: &MeasuredData,
    unknowns: &[Unknown<BenchParameter>],
    p_current: &[f64],
) -> Result<ConvexStart, NumericalError> {
    let mut model = operator.model.clone();
    for (u, v) in unknowns.iter().zip(p_current) {
        u.parameter.set(&mut model, *v);
    }
    let mut at_current = operator.clone();
    at_current.model = model.clone();
    let traj = at_current
        .trajectory()
        .map_err(|e| NumericalError::new("equation-error start", e.to_string()))?;
    let m = data.len().min(traj.states.len());
    let n = model.n_coordinates();
    let ic = model.current_index();
    let t = &data.time_s;
    let measured_current = data.values(Channel::Current);
    let measured_speed = data.values(Channel::DriveSpeed);
    let i_of = |k: usize| measured_current.map(|c| c[k]).unwrap_or(traj.states[k][ic]);
    let wd_of = |k: usize| {
        measured_speed
            .map(|w| w[k])
            .unwrap_or_else(|| model.drive.dot(&traj.states[k][n..2 * n]))
    };
    let r = model.structure.rigid_rotation();
    let momentum = |k: usize| {
        let y = &traj.states[k];
        (0..n)
            .map(|j| r[j] * model.structure.mass(j) * y[n + j])
            .sum::<f64>()
    };
    let nr = model.gear_ratio;
    let clamp_start = operator
        .experiment
        .clamp
        .map(|c| c.start_s)
        .unwrap_or(f64::INFINITY);
    let index = |p: BenchParameter| unknowns.iter().position(|u| u.parameter == p);
    let value = |p: BenchParameter| match index(p) {
        Some(q) => p_current[q],
        None => p.get(&model),
    };
    let np = unknowns.len();
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut rhs: Vec<f64> = Vec::new();
    let sigma_i = data.sigma(Channel::Current).unwrap_or(0.0).max(1e-12);
    // armature rows
    if index(BenchParameter::ArmatureResistanceOhm).is_some()
        || index(BenchParameter::BackEmfConstantVsPerRad).is_some()
    {
        let w = 1.0 / (value(BenchParameter::ArmatureResistanceOhm) * sigma_i);
        for k in 1..m.saturating_sub(1) {
            let didt = (i_of(k + 1) - i_of(k - 1)) / (t[k + 1] - t[k - 1]);
            let mut row = vec![0.0; np];
            let mut b = data.voltage_v[k] - model.armature_inductance_h * didt;
            let terms = [
                (BenchParameter::ArmatureResistanceOhm, i_of(k)),
                (BenchParameter::BackEmfConstantVsPerRad, nr * wd_of(k)),
            ];
            for (p, coef) in terms {
                match index(p) {
                    Some(q) => row[q] = w * coef,
                    None => b -= value(p) * coef,
                }
            }
            rows.push(row);
            rhs.push(w * b);
        }
    }
    // momentum rows (before the clamp: no reaction torque)
    let mech = [
        BenchParameter::TorqueConstantNmPerA,
        BenchParameter::MotorDampingNmsPerRad,
        BenchParameter::ShaftDampingNs,
        BenchParameter::DriveFrictionNm,
        BenchParameter::Rotor2FrictionNm,
        BenchParameter::Rotor1FrictionNm,
    ];
    if mech.iter().any(|p| index(*p).is_some()) {
        let w = 1.0 / (nr * value(BenchParameter::TorqueConstantNmPerA) * sigma_i);
        for k in 1..m.saturating_sub(1) {
            if t[k + 1] >= clamp_start {
                break;
            }
            let dh = (momentum(k + 1) - momentum(k - 1)) / (t[k + 1] - t[k - 1]);
            let y = &traj.states[k];
            let (_, w2, w1) = model.speeds(y);
            let wd = wd_of(k);
            let zero = vec![0.0; n];
            let mut cq = vec![0.0; n];
            model.structure.internal_force(&zero, &y[n..2 * n], &mut cq);
            let rigid_damping: f64 = -r.iter().zip(&cq).map(|(a, b)| a * b).sum::<f64>()
                / model.shaft_damping_n_s.max(1e-300);
            let psi = |law: &crate::friction::FrictionTorque, w: f64| {
                law.shape.value(w / law.speed_scale_rad_s)
            };
            let terms = [
                (BenchParameter::TorqueConstantNmPerA, nr * i_of(k)),
                (BenchParameter::MotorDampingNmsPerRad, -nr * nr * wd),
                (BenchParameter::ShaftDampingNs, -rigid_damping),
                (
                    BenchParameter::DriveFrictionNm,
                    -psi(&model.drive_friction, wd),
                ),
                (
                    BenchParameter::Rotor2FrictionNm,
                    -psi(&model.rotor2_friction, w2),
                ),
                (
                    BenchParameter::Rotor1FrictionNm,
                    -psi(&model.rotor1_friction, w1),
                ),
            ];
            let mut row = vec![0.0; np];
            let mut b = dh;
            for (p, coef) in terms {
                match index(p) {
                    Some(q) => row[q] = w * coef,
                    None => b -= value(p) * coef,
                }
            }
            rows.push(row);
            rhs.push(w * b);
        }
    }
    bounded_least_squares(&rows, &rhs, unknowns, p_current)
}

/// min ½‖A x − b‖² + ½ρ‖x/x_c − 1‖² with lower ≤ x ≤ upper (columns scaled by the current
/// values x_c, ρ = 1e-3 × the mean diagonal of AᵀA); unknowns with an empty column keep their
/// current value.
fn bounded_least_squares(
    rows: &[Vec<f64>],
    rhs: &[f64],
    unknowns: &[Unknown<BenchParameter>],
    p_current: &[f64],
) -> Result<ConvexStart, NumericalError> {
    let np = unknowns.len();
    let scale: Vec<f64> = p_current.iter().map(|v| v.abs().max(1e-12)).collect();
    let seen: Vec<bool> = (0..np).map(|q| rows.iter().any(|r| r[q] != 0.0)).collect();
    if rows.is_empty() || !seen.iter().any(|s| *s) {
        return Ok(ConvexStart {
            values: p_current.to_vec(),
            equations: 0,
            full_accuracy: true,
        });
    }
    let ata =
        |a: usize, b: usize| rows.iter().map(|r| r[a] * r[b]).sum::<f64>() * scale[a] * scale[b];
    let mean_diag = (0..np).filter(|&a| seen[a]).map(|a| ata(a, a)).sum::<f64>()
        / seen.iter().filter(|s| **s).count().max(1) as f64;
    let ridge = 1e-3 * mean_diag;
    let p = Mat::from_fn(np, np, |a, b| {
        let (a, b) = (a.min(b), a.max(b));
        let mut v = ata(a, b);
        if a == b {
            v += ridge;
        }
        if a == b && !seen[a] {
            v = 1.0; // pins an unseen unknown at its current value (q below)
        }
        v
    });
    let q: Vec<f64> = (0..np)
        .map(|a| {
            if seen[a] {
                -rows.iter().zip(rhs).map(|(r, y)| r[a] * y).sum::<f64>() * scale[a] - ridge
            } else {
                -1.0
            }
        })
        .collect();
    // z = x/scale: −z ≤ −lower/scale, z ≤ upper/scale
    let mut constraints: Vec<Constraint> = (0..np)
        .map(|a| Constraint::lower(a, unknowns[a].lower / scale[a]))
        .collect();
    constraints.extend((0..np).map(|a| Constraint::upper(a, unknowns[a].upper / scale[a])));
    let solution = solve_qp(&p, &q, &constraints, QpTolerances::default())?;
    let values = (0..np)
        .map(|a| {
            let v = solution.x[a] * scale[a];
            if v.is_finite() {
                v.clamp(unknowns[a].lower, unknowns[a].upper)
            } else {
                p_current[a]
            }
        })
        .collect();
    Ok(ConvexStart {
        values,
        equations: rows.len(),
        full_accuracy: solution.is_exact(),
    })
}
