//! Time integration of the coupled bench with diffsol's BDF (stiff, adaptive, error-controlled),
//! with the analytic Jacobian supplied as J·v. The experiment is split into phases at every
//! event — a voltage step, the start and end of the clamp — and the integrator restarts at each
//! (the equations change there; no error control is spent on a jump). Entering an exact lock,
//! the speeds are projected M-orthogonally onto b_1·q̇ = 0 (the impulsive constraint: J1 stops,
//! the rest keeps its momentum); the kinetic energy this removes is reported.
//!
//! Not-converged is a result: a failed phase ends the trajectory early with
//! [`IntegrationStatus::Failed`] and the samples computed so far are kept.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use diffsol::{
    FaerSparseLU, FaerSparseMat, NalgebraLU, NalgebraMat, OdeBuilder, OdeSolverMethod,
    OdeSolverStopReason, SensitivitiesOdeSolverMethod, Vector,
};

use crate::coupled::parameters::BenchParameter;
use crate::coupled::voltage::VoltageProgram;
use crate::coupled::{CoupledBench, RotorConstraint};
use crate::numerics::banded_lu::BandedLu;

/// How J1 is clamped (ERRATA 10: K_clamp is never defined in the paper).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum ClampMode {
    /// b_1·q̇ = 0 from the clamp time: the equation of J1 is replaced by the constraint.
    ExactLock,
    /// A velocity brake −g ω_1 on J1 [g in N·m·s/rad]; it tends to the exact lock as g grows.
    PenaltyBrake {
        /// Brake gain g [N·m·s/rad].
        gain_n_m_s_per_rad: f64,
    },
}

/// The clamp of J1 from `start_s` to `end_s` (the end of the record if none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clamp {
    /// Start [s].
    pub start_s: f64,
    /// Release [s], if before the end of the record.
    pub end_s: Option<f64>,
    /// Lock or brake.
    pub mode: ClampMode,
}

impl Clamp {
    /// A clamp from `start_s` to the end of the record.
    pub fn from(start_s: f64, mode: ClampMode) -> Self {
        Self {
            start_s,
            end_s: None,
            mode,
        }
    }
}

/// Where the run starts.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum InitialState {
    /// Everything at rest, no current.
    #[default]
    Rest,
    /// A given state vector (length n_states).
    Given(Vec<f64>),
}

/// One experiment: voltage program, record length and sampling, the clamp, the start.
#[derive(Debug, Clone, PartialEq)]
pub struct Experiment {
    /// v_A(t).
    pub voltage: VoltageProgram,
    /// Record length [s].
    pub t_end_s: f64,
    /// Output sample step [s].
    pub sample_s: f64,
    /// Clamp of J1.
    pub clamp: Option<Clamp>,
    /// Initial state.
    pub initial: InitialState,
    /// Output times [s] instead of the uniform `sample_s` grid (e.g. a measurement's, which may
    /// be non-uniform).
    pub output_times_s: Option<Vec<f64>>,
}

impl Experiment {
    /// The paper's clamp test: constant voltage from rest, J1 clamped from `clamp_start_s`.
    pub fn clamp_test(voltage_v: f64, t_end_s: f64, sample_s: f64, clamp: Option<Clamp>) -> Self {
        Self {
            voltage: VoltageProgram::constant(voltage_v),
            t_end_s,
            sample_s,
            clamp,
            initial: InitialState::Rest,
            output_times_s: None,
        }
    }

    /// The constraint on J1 during (t0, t1).
    fn constraint_in(&self, t0: f64, t1: f64) -> RotorConstraint {
        let Some(c) = self.clamp else {
            return RotorConstraint::default();
        };
        let mid = 0.5 * (t0 + t1);
        let active = mid >= c.start_s && c.end_s.is_none_or(|e| mid < e);
        match (active, c.mode) {
            (false, _) => RotorConstraint::default(),
            (true, ClampMode::ExactLock) => RotorConstraint {
                lock_rotor1: true,
                brake_gain_n_m_s_per_rad: 0.0,
            },
            (true, ClampMode::PenaltyBrake { gain_n_m_s_per_rad }) => RotorConstraint {
                lock_rotor1: false,
                brake_gain_n_m_s_per_rad: gain_n_m_s_per_rad,
            },
        }
    }

    /// Phase boundaries: 0, every event inside the record, t_end.
    pub fn phase_boundaries(&self) -> Vec<f64> {
        let mut b = vec![0.0, self.t_end_s];
        b.extend(self.voltage.discontinuities());
        if let Some(c) = self.clamp {
            b.push(c.start_s);
            b.extend(c.end_s);
        }
        b.retain(|&t| t >= 0.0 && t <= self.t_end_s);
        b.sort_by(f64::total_cmp);
        b.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
        b
    }

    /// The output sample times 0, h, 2h, … ≤ t_end.
    pub fn sample_times(&self) -> Vec<f64> {
        if let Some(times) = &self.output_times_s {
            return times.clone();
        }
        let n = (self.t_end_s / self.sample_s + 1e-9).floor() as usize + 1;
        (0..n).map(|k| k as f64 * self.sample_s).collect()
    }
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
    /// Whether the forward sensitivities take part in the step-size control. Off (the default),
    /// the steps are those of the run without sensitivities and the sensitivities are the exact
    /// derivatives of those steps (to diffsol's derivative-solve tolerance): consistent
    /// gradients for the estimators at about a quarter of the steps. On, the sensitivities are
    /// also accurate as solutions of the continuous sensitivity equations (to rtol/atol).
    pub sensitivity_error_control: bool,
    /// Above this many states the linear solves use a sparse LU (faer, the Jacobian's sparsity
    /// detected from J·v): a long chain's Jacobian is nearly tridiagonal. At or below it, the
    /// matrix is dense and factored by [`BandedLu`] (`banded_lu`) or nalgebra's dense LU (for
    /// the bench's 25-state contact chain 3.6 times faster per solve than faer's dense LU,
    /// whose per-call overhead dominates at that size). None: always dense.
    /// The default, 48, is the measured crossover against nalgebra's dense LU: a 3 s clamp
    /// test at rtol 1e-9 took 24.6 / 41 / 58 / 95 / 254 ms dense against 36 / 46 / 52 / 66 /
    /// 107 ms sparse at 25 / 35 / 43 / 57 / 83 states. With the banded LU the dense path is
    /// 1.2 times faster than the sparse one at 49 and 81 states too (24 / 40 nodes, rtol 1e-8)
    /// and slower at 161 (0.86); the default was not moved.
    pub sparse_above_states: Option<usize>,
    /// Whether the dense path factors the Newton matrix as a band ([`BandedLu`]: the states
    /// reordered by reverse Cuthill–McKee, a lumped chain's matrix then has bandwidths 2 and 2)
    /// instead of nalgebra's dense LU. On by default; off for comparisons.
    pub banded_lu: bool,
    /// The method: diffsol's BDF (stiff; the default) or its explicit Tsitouras 4(5) (non-stiff,
    /// no linear solves; [`integrate_ode`] only, not the sensitivity runs).
    pub method: OdeMethod,
}

/// Which diffsol integrator [`integrate_ode`] uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OdeMethod {
    /// Variable-order BDF with Newton iterations (stiff problems).
    #[default]
    Bdf,
    /// Explicit Tsitouras 4(5) with error control (non-stiff problems; each step is six
    /// right-hand sides and no factorization).
    Tsit45,
    /// drillprobe's additive Runge–Kutta ARK4(3)6L[2]SA ([`crate::numerics::imex`]): a
    /// string's tight spots implicit (one scalar equation per spot and stage), the rest
    /// explicit. FE-chain strings only (not [`integrate_ode`], not the bench).
    Imex,
}

impl Default for IntegratorSettings {
    fn default() -> Self {
        Self {
            rtol: 1e-8,
            atol: 1e-10,
            max_steps: 2_000_000,
            sensitivity_error_control: false,
            sparse_above_states: Some(48),
            banded_lu: true,
            method: OdeMethod::Bdf,
        }
    }
}

/// Work counters of an integration (summed over phases).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IntegratorCounters {
    /// Phases (integrator restarts + 1).
    pub phases: usize,
    /// Steps taken.
    pub steps: usize,
    /// Local error test failures (rejected steps).
    pub rejected_steps: usize,
    /// LU factorizations (linear-solver setups: a new Jacobian or a new step size).
    pub linear_solver_setups: usize,
    /// Dense Jacobian evaluations (each built from n_states J·v products; diffsol reuses a
    /// Jacobian over several factorizations).
    pub jacobian_evaluations: usize,
    /// Newton iterations.
    pub newton_iterations: usize,
    /// Right-hand-side evaluations.
    pub rhs_evaluations: usize,
    /// J·v products (the dense Jacobian is built from n of them).
    pub jacobian_vector_products: usize,
    /// Phases repeated at a tighter tolerance after a failure.
    pub retries: usize,
}

impl IntegratorCounters {
    /// Adds another run's counters.
    pub fn add(&mut self, o: &Self) {
        self.phases += o.phases;
        self.steps += o.steps;
        self.rejected_steps += o.rejected_steps;
        self.linear_solver_setups += o.linear_solver_setups;
        self.jacobian_evaluations += o.jacobian_evaluations;
        self.newton_iterations += o.newton_iterations;
        self.rhs_evaluations += o.rhs_evaluations;
        self.jacobian_vector_products += o.jacobian_vector_products;
        self.retries += o.retries;
    }

    /// (name, value) pairs for manifests.
    pub fn named(&self) -> [(&'static str, u64); 9] {
        [
            ("phases", self.phases as u64),
            ("steps", self.steps as u64),
            ("rejected_steps", self.rejected_steps as u64),
            ("lu_factorizations", self.linear_solver_setups as u64),
            ("jacobian_evaluations", self.jacobian_evaluations as u64),
            ("newton_iterations", self.newton_iterations as u64),
            ("rhs_evaluations", self.rhs_evaluations as u64),
            (
                "jacobian_vector_products",
                self.jacobian_vector_products as u64,
            ),
            ("retries", self.retries as u64),
        ]
    }
}

/// Whether the integration reached the end.
#[derive(Debug, Clone, PartialEq)]
pub enum IntegrationStatus {
    /// Reached t_end.
    Completed,
    /// Stopped early (step-size collapse, step limit, …); the samples up to there are kept.
    Failed {
        /// Where it stopped [s].
        time_s: f64,
        /// diffsol's reason.
        reason: String,
    },
}

/// A sampled trajectory.
#[derive(Debug, Clone)]
pub struct Trajectory {
    /// Sample times [s].
    pub times_s: Vec<f64>,
    /// States at each sample.
    pub states: Vec<Vec<f64>>,
    /// v_A at each sample [V].
    pub voltages_v: Vec<f64>,
    /// Torque of the exact lock on J1 at each sample [N·m] (0 when not locked).
    pub clamp_torque_n_m: Vec<f64>,
    /// Kinetic energy removed by the impulsive lock(s) [J].
    pub clamp_impact_loss_j: f64,
    /// Work counters.
    pub counters: IntegratorCounters,
    /// Completed or failed.
    pub status: IntegrationStatus,
}

/// Integrates dy/dt = rhs(t, y) from (t0, y0) and returns y at each time of `t_eval` (all
/// > t0, increasing; the last one is the end). On failure returns the states reached so far and
/// the reason.
#[allow(clippy::type_complexity)]
pub fn integrate_ode<R, J>(
    t0: f64,
    y0: &[f64],
    t_eval: &[f64],
    rhs: R,
    jacobian_times: J,
    settings: IntegratorSettings,
) -> (Vec<Vec<f64>>, IntegratorCounters, Option<(f64, String)>)
where
    R: Fn(f64, &[f64], &mut [f64]) + 'static,
    J: Fn(f64, &[f64], &[f64], &mut [f64]) + 'static,
{
    integrate_ode_controlling(t0, y0, t_eval, rhs, jacobian_times, settings, y0.len())
}

/// [`integrate_ode`] with the local error test on the first `controlled` components only: the
/// others (an augmented system's sensitivities) get an absolute tolerance of 1e20, and rtol
/// and atol are scaled by √(n/controlled), so diffsol's RMS error norm over all n components
/// equals the norm of the controlled ones alone. An explicit method then takes the steps of the
/// run of the controlled components by themselves, and the rest are the exact derivatives of
/// those steps when they are its variational equations.
#[allow(clippy::type_complexity)]
pub fn integrate_ode_controlling<R, J>(
    t0: f64,
    y0: &[f64],
    t_eval: &[f64],
    rhs: R,
    jacobian_times: J,
    settings: IntegratorSettings,
    controlled: usize,
) -> (Vec<Vec<f64>>, IntegratorCounters, Option<(f64, String)>)
where
    R: Fn(f64, &[f64], &mut [f64]) + 'static,
    J: Fn(f64, &[f64], &[f64], &mut [f64]) + 'static,
{
    let nstates = y0.len();
    if settings.method == OdeMethod::Imex {
        return (
            vec![],
            IntegratorCounters::default(),
            Some((
                t0,
                "the IMEX method needs a split system (a string's FE chain), not a plain right-hand side".into(),
            )),
        );
    }
    let controlled = controlled.clamp(1, nstates.max(1)).min(nstates);
    let scale = (controlled as f64 / nstates.max(1) as f64).sqrt();
    let mut atol = vec![settings.atol * scale; nstates];
    atol[controlled..].fill(1e20);
    let rhs_count = Arc::new(AtomicUsize::new(0));
    let jv_count = Arc::new(AtomicUsize::new(0));
    let start = y0.to_vec();
    let mut counters = IntegratorCounters {
        phases: 1,
        ..Default::default()
    };
    let rhs = Arc::new(rhs);
    let jacobian_times = Arc::new(jacobian_times);
    let fail =
        |t: f64, e: String, out: Vec<Vec<f64>>, c: IntegratorCounters| (out, c, Some((t, e)));
    // dense LU for small systems; sparse LU (faer, sparsity detected by diffsol from J·v) for
    // large chains, where a dense factorization is O(n³) for a tridiagonal-like Jacobian
    macro_rules! integrate {
        ($M:ty, $LS:ty) => {{
    let (rc, jc) = (rhs_count.clone(), jv_count.clone());
    let (f, jv) = (rhs.clone(), jacobian_times.clone());
    let built = OdeBuilder::<$M>::new()
        .t0(t0)
        .rtol(settings.rtol * scale)
        .atol(atol.clone())
        .rhs_implicit(
            move |x: &[f64], _p: &[f64], t: f64, y: &mut [f64]| {
                rc.fetch_add(1, Ordering::Relaxed);
                f(t, x, y)
            },
            move |x: &[f64], _p: &[f64], t: f64, v: &[f64], y: &mut [f64]| {
                jc.fetch_add(1, Ordering::Relaxed);
                jv(t, x, v, y)
            },
        )
        .init(
            {
                let start = start.clone();
                move |_p: &[f64], _t: f64, y: &mut [f64]| y.copy_from_slice(&start)
            },
            nstates,
        )
        .build();
    let mut problem = match built {
        Ok(p) => p,
        Err(e) => {
            return fail(
                t0,
                format!("building the ODE problem: {e}"),
                vec![],
                counters,
            )
        }
    };
    problem.ode_options.max_number_timesteps = settings.max_steps;
    macro_rules! run {
        ($solver:expr) => {{
    let mut solver = match $solver {
        Ok(s) => s,
        Err(e) => return fail(t0, format!("integrator setup: {e}"), vec![], counters),
    };
    let t_end = *t_eval.last().expect("t_eval is not empty");
    let mut out = Vec::with_capacity(t_eval.len());
    let mut failure = None;
    if let Err(e) = solver.set_stop_time(t_end) {
        failure = Some((t0, format!("setting the stop time: {e}")));
    }
    let mut k = 0;
    while failure.is_none() && k < t_eval.len() {
        match solver.step() {
            Ok(reason) => {
                // samples up to the solver's time come from its dense output; at the stop time
                // the last one is the state itself
                let t_now = solver.state().t;
                while k + 1 < t_eval.len() && t_eval[k] <= t_now {
                    match solver.interpolate(t_eval[k]) {
                        Ok(y) => out.push(y.clone_as_vec()),
                        Err(e) => {
                            failure = Some((t_eval[k], e.to_string()));
                            break;
                        }
                    }
                    k += 1;
                }
                if failure.is_none() && matches!(reason, OdeSolverStopReason::TstopReached) {
                    out.push(solver.state().y.clone_as_vec());
                    k += 1;
                }
            }
            Err(e) => failure = Some((solver.state().t, e.to_string())),
        }
    }
    let st = solver.get_statistics();
    counters.steps = st.number_of_steps;
    counters.rejected_steps = st.number_of_error_test_failures;
    counters.linear_solver_setups = st.number_of_linear_solver_setups;
    counters.newton_iterations = st.number_of_nonlinear_solver_iterations;
    counters.rhs_evaluations = rhs_count.load(Ordering::Relaxed);
    counters.jacobian_vector_products = jv_count.load(Ordering::Relaxed);
    counters.jacobian_evaluations = counters.jacobian_vector_products / nstates.max(1);
    (out, counters, failure)
        }};
    }
    match settings.method {
        OdeMethod::Bdf => run!(problem.bdf::<$LS>()),
        OdeMethod::Tsit45 => run!(problem.tsit45()),
        OdeMethod::Imex => unreachable!("refused above"),
    }
        }};
    }
    if settings
        .sparse_above_states
        .is_some_and(|limit| nstates > limit)
    {
        integrate!(FaerSparseMat<f64>, FaerSparseLU<f64>)
    } else if settings.banded_lu {
        integrate!(NalgebraMat<f64>, BandedLu)
    } else {
        integrate!(NalgebraMat<f64>, NalgebraLU<f64>)
    }
}

/// Forward sensitivities ∂y/∂p of one phase with diffsol's `bdf_sens`: returns the states and,
/// per sample, one ∂y/∂p_k vector per parameter.
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
fn integrate_phase_sensitivities(
    model: &CoupledBench,
    params: &[BenchParameter],
    constraint: RotorConstraint,
    voltage: impl Fn(f64) -> f64 + Clone + 'static,
    t0: f64,
    y0: &[f64],
    s0: &[Vec<f64>],
    t_eval: &[f64],
    settings: IntegratorSettings,
) -> Result<(Vec<Vec<f64>>, Vec<Vec<Vec<f64>>>, IntegratorCounters), String> {
    let nstates = y0.len();
    let np = params.len();
    let rhs_count = Arc::new(AtomicUsize::new(0));
    let jv_count = Arc::new(AtomicUsize::new(0));
    macro_rules! integrate {
        ($M:ty, $LS:ty) => {{
    let (rc, jc) = (rhs_count.clone(), jv_count.clone());
    let (m1, m2, m3) = (model.clone(), model.clone(), model.clone());
    let (v1, v2) = (voltage.clone(), voltage.clone());
    let params_owned = params.to_vec();
    let start = y0.to_vec();
    let start_sens = s0.to_vec();
    let c = constraint;
    let p0: Vec<f64> = params.iter().map(|p| p.get(model)).collect();
    let mut builder = OdeBuilder::<$M>::new()
        .t0(t0)
        .rtol(settings.rtol)
        .atol(vec![settings.atol; nstates]);
    if settings.sensitivity_error_control {
        builder = builder
            .sens_rtol(settings.rtol)
            .sens_atol(vec![settings.atol; nstates]);
    }
    let problem = builder
        .p(p0)
        .rhs_sens_implicit(
            move |x: &[f64], _p: &[f64], t: f64, y: &mut [f64]| {
                rc.fetch_add(1, Ordering::Relaxed);
                m1.rhs(t, x, v1(t), c, y)
            },
            move |x: &[f64], _p: &[f64], t: f64, v: &[f64], y: &mut [f64]| {
                jc.fetch_add(1, Ordering::Relaxed);
                m2.jacobian_times_with_voltage(t, x, v2(t), c, v, y)
            },
            move |x: &[f64], _p: &[f64], t: f64, v: &[f64], y: &mut [f64]| {
                y.iter_mut().for_each(|e| *e = 0.0);
                let mut col = vec![0.0; y.len()];
                for (k, p) in params_owned.iter().enumerate() {
                    if v[k] != 0.0 {
                        m3.parameter_derivative(*p, t, x, c, &mut col);
                        for (e, d) in y.iter_mut().zip(&col) {
                            *e += v[k] * d;
                        }
                    }
                }
            },
        )
        .init_sens(
            move |_p: &[f64], _t: f64, y: &mut [f64]| y.copy_from_slice(&start),
            move |_p: &[f64], _t: f64, v: &[f64], y: &mut [f64]| {
                y.iter_mut().for_each(|e| *e = 0.0);
                for (k, s) in start_sens.iter().enumerate() {
                    for (e, d) in y.iter_mut().zip(s) {
                        *e += v[k] * d;
                    }
                }
            },
            nstates,
        )
        .build();
    let mut problem = problem.map_err(|e| format!("building the sensitivity problem: {e}"))?;
    problem.ode_options.max_number_timesteps = settings.max_steps;
    let mut solver = problem
        .bdf_sens::<$LS>()
        .map_err(|e| format!("BDF setup: {e}"))?;
    let (ys, sens, _stop) = solver.solve_dense_sensitivities(t_eval).map_err(|e| {
        format!(
            "integration with sensitivities failed in [{t0}, {}] s: {e}",
            t_eval[t_eval.len() - 1]
        )
    })?;
    let st = solver.get_statistics();
    let jv = jv_count.load(Ordering::Relaxed);
    let counters = IntegratorCounters {
        phases: 1,
        steps: st.number_of_steps,
        rejected_steps: st.number_of_error_test_failures,
        linear_solver_setups: st.number_of_linear_solver_setups,
        jacobian_evaluations: jv / nstates.max(1),
        newton_iterations: st.number_of_nonlinear_solver_iterations,
        rhs_evaluations: rhs_count.load(Ordering::Relaxed),
        jacobian_vector_products: jv,
        retries: 0,
    };
    let states = (0..t_eval.len())
        .map(|k| (0..nstates).map(|r| ys[(r, k)]).collect())
        .collect();
    let sensitivities = (0..t_eval.len())
        .map(|k| {
            (0..np)
                .map(|q| (0..nstates).map(|r| sens[q][(r, k)]).collect())
                .collect()
        })
        .collect();
    Ok((states, sensitivities, counters))
        }};
    }
    if settings
        .sparse_above_states
        .is_some_and(|limit| nstates > limit)
    {
        integrate!(FaerSparseMat<f64>, FaerSparseLU<f64>)
    } else if settings.banded_lu {
        integrate!(NalgebraMat<f64>, BandedLu)
    } else {
        integrate!(NalgebraMat<f64>, NalgebraLU<f64>)
    }
}

/// A trajectory with its forward sensitivities: `sensitivities[sample][parameter][state]`.
#[derive(Debug, Clone)]
pub struct SensitivityTrajectory {
    /// The trajectory.
    pub trajectory: Trajectory,
    /// The parameters, in the order of the sensitivities.
    pub parameters: Vec<BenchParameter>,
    /// ∂y/∂p at each sample.
    pub sensitivities: Vec<Vec<Vec<f64>>>,
}

/// Runs `experiment` on `model`: phases between events, restart at each, samples at the
/// experiment's rate (the event times are integrated exactly but only sample times are kept).
pub fn simulate(
    model: &CoupledBench,
    experiment: &Experiment,
    settings: IntegratorSettings,
) -> Trajectory {
    run_phases(model, experiment, settings, &[]).trajectory
}

/// As [`simulate`], with the forward sensitivities of every state to `params` (exact to the
/// integrator tolerance; through the clamp the velocity part is projected like the state).
pub fn simulate_with_sensitivities(
    model: &CoupledBench,
    experiment: &Experiment,
    params: &[BenchParameter],
    settings: IntegratorSettings,
) -> SensitivityTrajectory {
    run_phases(model, experiment, settings, params)
}

fn run_phases(
    model: &CoupledBench,
    experiment: &Experiment,
    settings: IntegratorSettings,
    params: &[BenchParameter],
) -> SensitivityTrajectory {
    let nstates = model.n_states();
    let n = model.n_coordinates();
    let samples = experiment.sample_times();
    let bounds = experiment.phase_boundaries();
    let mut y = match &experiment.initial {
        InitialState::Rest => vec![0.0; nstates],
        InitialState::Given(y0) => {
            let mut y = y0.clone();
            y.resize(nstates, 0.0);
            y
        }
    };
    let mut sens_now = vec![vec![0.0; nstates]; params.len()];
    let with_sens = !params.is_empty();
    let mut traj = Trajectory {
        times_s: vec![],
        states: vec![],
        voltages_v: vec![],
        clamp_torque_n_m: vec![],
        clamp_impact_loss_j: 0.0,
        counters: IntegratorCounters::default(),
        status: IntegrationStatus::Completed,
    };
    let mut sens_out = Vec::new();
    if samples.first().is_some_and(|&t| t <= 1e-12) {
        traj.times_s.push(0.0);
        traj.states.push(y.clone());
        traj.voltages_v.push(experiment.voltage.at(0.0));
        traj.clamp_torque_n_m.push(0.0);
        sens_out.push(sens_now.clone());
    }
    for w in bounds.windows(2) {
        let (t0, t1) = (w[0], w[1]);
        let c = experiment.constraint_in(t0, t1);
        if c.lock_rotor1 {
            // impulsive lock: q̇⁺ = P q̇⁻ (M-orthogonal projection), energy loss recorded; the
            // projection does not depend on the parameters, so ∂q̇⁺/∂p = P ∂q̇⁻/∂p
            let before = model.structure.kinetic_energy(&y[n..2 * n]);
            model.project_lock(&mut y[n..2 * n]);
            for s in &mut sens_now {
                model.project_lock(&mut s[n..2 * n]);
            }
            traj.clamp_impact_loss_j += before - model.structure.kinetic_energy(&y[n..2 * n]);
        }
        let mut t_eval: Vec<f64> = samples
            .iter()
            .copied()
            .filter(|&t| t > t0 + 1e-12 && t < t1 - 1e-12)
            .collect();
        t_eval.push(t1);
        let program = experiment.voltage.clone();
        let voltage = move |t: f64| {
            if t >= t1 {
                program.left_limit(t1)
            } else if t <= t0 {
                program.at(t0)
            } else {
                program.at(t)
            }
        };
        // Newton can fail in the stick–slip band of a stiff contact (diffsol gives up after
        // repeated convergence failures); the phase is then retried at a 10× and 100× tighter
        // tolerance before the failure is reported
        let mut attempt = 0;
        let (states, phase_sens, failure) = loop {
            let phase_settings = IntegratorSettings {
                rtol: settings.rtol * 0.1f64.powi(attempt),
                atol: settings.atol * 0.1f64.powi(attempt),
                ..settings
            };
            let voltage = voltage.clone();
            let (states, phase_sens, counters, failure) = if with_sens {
                match integrate_phase_sensitivities(
                    model,
                    params,
                    c,
                    voltage,
                    t0,
                    &y,
                    &sens_now,
                    &t_eval,
                    phase_settings,
                ) {
                    Ok((st, se, co)) => (st, se, co, None),
                    Err(e) => (vec![], vec![], IntegratorCounters::default(), Some((t0, e))),
                }
            } else {
                let v2 = voltage.clone();
                let (m1, m2) = (model.clone(), model.clone());
                let (st, co, fa) = integrate_ode(
                    t0,
                    &y,
                    &t_eval,
                    move |t, x, dy| m1.rhs(t, x, voltage(t), c, dy),
                    move |t, x, v, out| m2.jacobian_times_with_voltage(t, x, v2(t), c, v, out),
                    phase_settings,
                );
                (st, vec![], co, fa)
            };
            traj.counters.add(&counters);
            if failure.is_none() || attempt == 2 {
                break (states, phase_sens, failure);
            }
            attempt += 1;
            traj.counters.retries += 1;
        };
        for (k, state) in states.iter().enumerate() {
            let t = t_eval[k];
            let is_sample = k + 1 < t_eval.len() || samples.iter().any(|&s| (s - t).abs() < 1e-12);
            if is_sample && t > traj.times_s.last().copied().unwrap_or(-1.0) + 1e-12 {
                traj.times_s.push(t);
                traj.voltages_v.push(experiment.voltage.left_limit(t));
                traj.clamp_torque_n_m
                    .push(model.clamp_torque_n_m(t, state, c));
                traj.states.push(state.clone());
                if with_sens {
                    sens_out.push(phase_sens[k].clone());
                }
            }
        }
        if let Some((time_s, reason)) = failure {
            traj.status = IntegrationStatus::Failed { time_s, reason };
            break;
        }
        y = states.last().cloned().unwrap_or(y);
        if with_sens {
            sens_now = phase_sens.last().cloned().unwrap_or(sens_now);
        }
    }
    SensitivityTrajectory {
        trajectory: traj,
        parameters: params.to_vec(),
        sensitivities: sens_out,
    }
}
