//! Convex equation-error start for the output-error fit (clarabel): given a state trajectory,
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
//! current error of σ_i makes.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT};

use super::{OutputErrorProblem, Unknown};
use crate::coupled::parameters::BenchParameter;
use crate::simulate::simulate;

/// The equation-error estimate at the trajectory of `p_current`; returns the new values (SI)
/// and clarabel's status. Unknowns that no equation sees keep their current value.
pub fn equation_error_estimate(
    problem: &OutputErrorProblem,
    p_current: &[f64],
) -> (Vec<f64>, String) {
    let model = problem.model_at(p_current);
    let traj = simulate(&model, &problem.experiment, problem.settings);
    let meas = &problem.measurement;
    let m = meas.len().min(traj.states.len());
    let n = model.n_coordinates();
    let ic = model.current_index();
    let t = &meas.time_s;
    let i_of = |k: usize| {
        meas.current_a
            .as_ref()
            .map(|c| c[k])
            .unwrap_or(traj.states[k][ic])
    };
    let wd_of = |k: usize| {
        meas.drive_speed_rad_s
            .as_ref()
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
    let clamp_start = problem
        .experiment
        .clamp
        .map(|c| c.start_s)
        .unwrap_or(f64::INFINITY);
    let unknowns: &[Unknown] = &problem.unknowns;
    let index = |p: BenchParameter| unknowns.iter().position(|u| u.parameter == p);
    let value = |p: BenchParameter| match index(p) {
        Some(q) => p_current[q],
        None => p.get(&model),
    };
    let np = unknowns.len();
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut rhs: Vec<f64> = Vec::new();
    let sigma_i = problem.noise.current_a.max(1e-12);
    // armature rows
    if index(BenchParameter::ArmatureResistanceOhm).is_some()
        || index(BenchParameter::BackEmfConstantVsPerRad).is_some()
    {
        let w = 1.0 / (value(BenchParameter::ArmatureResistanceOhm) * sigma_i);
        for k in 1..m.saturating_sub(1) {
            let didt = (i_of(k + 1) - i_of(k - 1)) / (t[k + 1] - t[k - 1]);
            let mut row = vec![0.0; np];
            let mut b = meas.voltage_v[k] - model.armature_inductance_h * didt;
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
    unknowns: &[Unknown],
    p_current: &[f64],
) -> (Vec<f64>, String) {
    let np = unknowns.len();
    let scale: Vec<f64> = p_current.iter().map(|v| v.abs().max(1e-12)).collect();
    let seen: Vec<bool> = (0..np).map(|q| rows.iter().any(|r| r[q] != 0.0)).collect();
    if rows.is_empty() || !seen.iter().any(|s| *s) {
        return (p_current.to_vec(), "no equation sees the unknowns".into());
    }
    let ata =
        |a: usize, b: usize| rows.iter().map(|r| r[a] * r[b]).sum::<f64>() * scale[a] * scale[b];
    // a small ridge towards the current values holds the combinations the equations cannot
    // separate (e.g. the bearing levels while every rotor slides at one speed) where they are
    let mean_diag = (0..np).filter(|&a| seen[a]).map(|a| ata(a, a)).sum::<f64>()
        / seen.iter().filter(|s| **s).count().max(1) as f64;
    let ridge = 1e-3 * mean_diag;
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], vec![], vec![]);
    for b in 0..np {
        for a in 0..=b {
            let mut v = ata(a, b);
            if a == b {
                v += ridge;
            }
            if a == b && !seen[a] {
                v = 1.0; // pins an unseen unknown at its current value (q below)
            }
            rowval.push(a);
            nzval.push(v);
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(np, np, colptr, rowval, nzval);
    let q: Vec<f64> = (0..np)
        .map(|a| {
            if seen[a] {
                -rows.iter().zip(rhs).map(|(r, y)| r[a] * y).sum::<f64>() * scale[a] - ridge
            } else {
                -1.0
            }
        })
        .collect();
    // constraints on z = x/scale: −z ≤ −lower/scale, z ≤ upper/scale
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], vec![], vec![]);
    for a in 0..np {
        rowval.push(a);
        nzval.push(-1.0);
        rowval.push(np + a);
        nzval.push(1.0);
        colptr.push(rowval.len());
    }
    let amat = CscMatrix::new(2 * np, np, colptr, rowval, nzval);
    let mut bvec = vec![0.0; 2 * np];
    for a in 0..np {
        bvec[a] = -unknowns[a].lower / scale[a];
        bvec[np + a] = unknowns[a].upper / scale[a];
    }
    let cones = [NonnegativeConeT(2 * np)];
    let settings = match DefaultSettingsBuilder::default().verbose(false).build() {
        Ok(s) => s,
        Err(e) => return (p_current.to_vec(), format!("clarabel settings: {e:?}")),
    };
    let mut solver = match DefaultSolver::new(&p, &q, &amat, &bvec, &cones, settings) {
        Ok(s) => s,
        Err(e) => return (p_current.to_vec(), format!("clarabel: {e:?}")),
    };
    solver.solve();
    let status = format!("{:?}", solver.solution.status);
    let x: Vec<f64> = (0..np)
        .map(|a| {
            let v = solver.solution.x[a] * scale[a];
            if v.is_finite() {
                v.clamp(unknowns[a].lower, unknowns[a].upper)
            } else {
                p_current[a]
            }
        })
        .collect();
    (x, status)
}
