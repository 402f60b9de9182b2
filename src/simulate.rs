//! Time integration of the coupled lumped bench with diffsol's BDF (stiff, adaptive,
//! error-controlled), the analytic Jacobian supplied as J·v. Groundwork of issue 4: constant
//! voltage and a clamp of J1 from a given time, as an exact lock (the equations of θ_N, ω_N
//! replaced by θ̇_N = ω_N = 0) or as a penalty brake, with a restart at the clamp time rather
//! than hoping the step size adapts. Not yet here: voltage programs, the modal model,
//! sensitivities.

use diffsol::{FaerLU, FaerMat, OdeBuilder, OdeSolverMethod};

use crate::coupled::CoupledLumpedBench;

/// How J1 is clamped (ERRATA 10: K_clamp is never defined in the paper).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ClampMode {
    /// θ̇_N = ω_N = 0 from the clamp time: the equations of J1 are replaced by the constraint.
    ExactLock,
    /// A velocity brake −g ω_N on J1 from the clamp time [g in N·m·s/rad]; it tends to the
    /// exact lock as g grows.
    PenaltyBrake {
        /// Brake gain g [N·m·s/rad].
        gain_n_m_s_per_rad: f64,
    },
}

/// The clamp of J1 from `start_s` to the end of the record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clamp {
    /// Start [s].
    pub start_s: f64,
    /// Lock or brake.
    pub mode: ClampMode,
}

/// Integrator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntegratorSettings {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance (every state).
    pub atol: f64,
    /// Step limit per phase.
    pub max_steps: usize,
}

impl Default for IntegratorSettings {
    fn default() -> Self {
        Self {
            rtol: 1e-8,
            atol: 1e-10,
            max_steps: 2_000_000,
        }
    }
}

/// Work counters of an integration (summed over phases).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IntegratorCounters {
    /// Steps taken.
    pub steps: usize,
    /// Local error test failures (rejected steps).
    pub rejected_steps: usize,
    /// Jacobian / LU setups.
    pub linear_solver_setups: usize,
    /// Newton iterations.
    pub newton_iterations: usize,
}

/// A sampled trajectory.
#[derive(Debug, Clone)]
pub struct Trajectory {
    /// Sample times [s].
    pub times_s: Vec<f64>,
    /// States at each sample (θ, ω, i).
    pub states: Vec<Vec<f64>>,
    /// Work counters.
    pub counters: IntegratorCounters,
}

/// Integrates from rest at constant `voltage_v` to `t_end_s`, sampled every `sample_s`, with J1
/// (the last node) clamped from `clamp.start_s` if given. The integration restarts at the clamp
/// time (the equations change there).
pub fn simulate_constant_voltage(
    model: &CoupledLumpedBench,
    voltage_v: f64,
    t_end_s: f64,
    sample_s: f64,
    clamp: Option<Clamp>,
    settings: IntegratorSettings,
) -> Result<Trajectory, String> {
    let clamp_start_s = clamp.map(|c| c.start_s);
    let brake = match clamp.map(|c| c.mode) {
        Some(ClampMode::PenaltyBrake { gain_n_m_s_per_rad }) => gain_n_m_s_per_rad,
        _ => 0.0,
    };
    let exact = matches!(clamp.map(|c| c.mode), Some(ClampMode::ExactLock));
    let n_samples = (t_end_s / sample_s).round() as usize + 1;
    let all_times: Vec<f64> = (0..n_samples).map(|k| k as f64 * sample_s).collect();
    let nstates = model.n_states();
    let mut counters = IntegratorCounters::default();
    let mut times = Vec::new();
    let mut states = Vec::new();
    let switch = clamp_start_s.filter(|&t| t > 0.0 && t < t_end_s);
    let phases: Vec<(f64, f64, bool)> = match switch {
        Some(tc) => vec![(0.0, tc, false), (tc, t_end_s, true)],
        None => vec![(0.0, t_end_s, clamp_start_s.is_some_and(|t| t <= 0.0))],
    };
    let mut y0 = vec![0.0; nstates];
    for (t0, t1, clamped) in phases {
        let last = model.n_dof() - 1;
        let locked = clamped && exact;
        let gain = if clamped {
            brake / model.inertias_kg_m2[last]
        } else {
            0.0
        };
        if locked {
            y0[model.n_dof() + last] = 0.0;
        }
        let mut t_eval: Vec<f64> = all_times
            .iter()
            .copied()
            .filter(|&t| t > t0 + 1e-12 && t < t1 - 1e-12)
            .collect();
        t_eval.push(t1);
        let start = y0.clone();
        let m = model.clone();
        let m2 = model.clone();
        let rhs = move |x: &[f64], _p: &[f64], _t: f64, y: &mut [f64]| {
            m.rhs(x, voltage_v, y);
            y[m.n_dof() + last] -= gain * x[m.n_dof() + last];
            if locked {
                y[last] = 0.0;
                y[m.n_dof() + last] = 0.0;
            }
        };
        let jac = move |x: &[f64], _p: &[f64], _t: f64, v: &[f64], y: &mut [f64]| {
            m2.jacobian_times(x, v, y);
            y[m2.n_dof() + last] -= gain * v[m2.n_dof() + last];
            if locked {
                y[last] = 0.0;
                y[m2.n_dof() + last] = 0.0;
            }
        };
        let mut problem = OdeBuilder::<FaerMat<f64>>::new()
            .t0(t0)
            .rtol(settings.rtol)
            .atol(vec![settings.atol; nstates])
            .rhs_implicit(rhs, jac)
            .init(
                move |_p: &[f64], _t: f64, y: &mut [f64]| y.copy_from_slice(&start),
                nstates,
            )
            .build()
            .map_err(|e| format!("building the ODE problem: {e}"))?;
        problem.ode_options.max_number_timesteps = settings.max_steps;
        let mut solver = problem
            .bdf::<FaerLU<f64>>()
            .map_err(|e| format!("BDF setup: {e}"))?;
        let (ys, _stop) = solver
            .solve_dense(&t_eval)
            .map_err(|e| format!("integration failed in [{t0}, {t1}] s: {e}"))?;
        let st = solver.get_statistics();
        counters.steps += st.number_of_steps;
        counters.rejected_steps += st.number_of_error_test_failures;
        counters.linear_solver_setups += st.number_of_linear_solver_setups;
        counters.newton_iterations += st.number_of_nonlinear_solver_iterations;
        for (k, &t) in t_eval.iter().enumerate() {
            let y: Vec<f64> = (0..nstates).map(|s| ys[(s, k)]).collect();
            let is_sample = all_times.iter().any(|&a| (a - t).abs() < 1e-12);
            if is_sample && times.last().is_none_or(|&l: &f64| t > l + 1e-12) {
                times.push(t);
                states.push(y.clone());
            }
            if k == t_eval.len() - 1 {
                y0 = y;
            }
        }
    }
    if times.first().is_none_or(|&t| t > 0.0) {
        times.insert(0, 0.0);
        states.insert(0, vec![0.0; nstates]);
    }
    Ok(Trajectory {
        times_s: times,
        states,
        counters,
    })
}
