//! diffsol's BDF and Tsitouras 4(5) behind drillprobe's types: a plain right-hand side with its
//! Jacobian as J·v ([`integrate_ode`]), and BDF with forward sensitivities
//! ([`integrate_with_sensitivities`]). Small systems use a dense Newton matrix (the banded LU or
//! nalgebra's LU), large ones faer's sparse LU with the sparsity detected from J·v.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use diffsol::{
    FaerSparseLU, FaerSparseMat, NalgebraLU, NalgebraMat, OdeBuilder, OdeSolverMethod,
    OdeSolverStopReason, SensitivitiesOdeSolverMethod, Vector,
};

use super::{IntegratorCounters, IntegratorSettings, OdeFailure, OdeMethod, OdeSolution};
use crate::numerics::banded_lu::BandedLu;

/// Integrates dy/dt = rhs(t, y) from (t0, y0) and returns y at each time of `t_eval` (all
/// > t0, increasing; the last one is the end). On failure the states reached so far and the
/// > reason.
pub fn integrate_ode<R, J>(
    t0: f64,
    y0: &[f64],
    t_eval: &[f64],
    rhs: R,
    jacobian_times: J,
    settings: IntegratorSettings,
) -> OdeSolution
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
pub fn integrate_ode_controlling<R, J>(
    t0: f64,
    y0: &[f64],
    t_eval: &[f64],
    rhs: R,
    jacobian_times: J,
    settings: IntegratorSettings,
    controlled: usize,
) -> OdeSolution
where
    R: Fn(f64, &[f64], &mut [f64]) + 'static,
    J: Fn(f64, &[f64], &[f64], &mut [f64]) + 'static,
{
    let nstates = y0.len();
    let mut counters = IntegratorCounters {
        phases: 1,
        ..Default::default()
    };
    if settings.method.is_imex() {
        return OdeSolution::failed(
            IntegratorCounters::default(),
            OdeFailure::new(
                t0,
                "the IMEX method needs a split system (a string's FE chain), not a plain right-hand side",
            ),
        );
    }
    let controlled = controlled.clamp(1, nstates.max(1)).min(nstates);
    let scale = (controlled as f64 / nstates.max(1) as f64).sqrt();
    let mut atol = vec![settings.atol * scale; nstates];
    atol[controlled..].fill(1e20);
    let rhs_count = Arc::new(AtomicUsize::new(0));
    let jv_count = Arc::new(AtomicUsize::new(0));
    let start = y0.to_vec();
    let rhs = Arc::new(rhs);
    let jacobian_times = Arc::new(jacobian_times);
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
                    return OdeSolution::failed(
                        counters,
                        OdeFailure::new(t0, format!("building the ODE problem: {e}")),
                    )
                }
            };
            problem.ode_options.max_number_timesteps = settings.max_steps;
            macro_rules! run {
                ($solver:expr) => {{
                    let mut solver = match $solver {
                        Ok(s) => s,
                        Err(e) => {
                            return OdeSolution::failed(
                                counters,
                                OdeFailure::new(t0, format!("integrator setup: {e}")),
                            )
                        }
                    };
                    let (states, failure) = step_through(&mut solver, t0, t_eval);
                    let st = solver.get_statistics();
                    counters.steps = st.number_of_steps;
                    counters.rejected_steps = st.number_of_error_test_failures;
                    counters.linear_solver_setups = st.number_of_linear_solver_setups;
                    counters.newton_iterations = st.number_of_nonlinear_solver_iterations;
                    counters.rhs_evaluations = rhs_count.load(Ordering::Relaxed);
                    counters.jacobian_vector_products = jv_count.load(Ordering::Relaxed);
                    counters.jacobian_evaluations =
                        counters.jacobian_vector_products / nstates.max(1);
                    OdeSolution {
                        states,
                        counters,
                        failure,
                    }
                }};
            }
            match settings.method {
                OdeMethod::Bdf => run!(problem.bdf::<$LS>()),
                OdeMethod::Tsit45 => run!(problem.tsit45()),
                OdeMethod::Imex | OdeMethod::ImexWall => unreachable!("refused above"),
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

/// Steps `solver` to the last output time and samples every time of `t_eval` from its dense
/// output (the last one is the state at the stop time itself).
fn step_through<'a, S, Eqn>(
    solver: &mut S,
    t0: f64,
    t_eval: &[f64],
) -> (Vec<Vec<f64>>, Option<OdeFailure>)
where
    Eqn: diffsol::OdeEquations<T = f64> + 'a,
    S: OdeSolverMethod<'a, Eqn>,
    Eqn::V: Vector<T = f64>,
{
    let t_end = *t_eval.last().expect("t_eval is not empty");
    let mut out = Vec::with_capacity(t_eval.len());
    let mut failure = None;
    if let Err(e) = solver.set_stop_time(t_end) {
        failure = Some(OdeFailure::new(t0, format!("setting the stop time: {e}")));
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
                            failure = Some(OdeFailure::new(t_eval[k], e.to_string()));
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
            Err(e) => failure = Some(OdeFailure::new(solver.state().t, e.to_string())),
        }
    }
    (out, failure)
}

/// The states and forward sensitivities of one BDF run: `sensitivities[sample][parameter]`
/// is ∂y/∂p at that sample.
#[derive(Debug, Clone, PartialEq)]
pub struct SensitivitySolution {
    /// y at each output time.
    pub states: Vec<Vec<f64>>,
    /// ∂y/∂p_k at each output time, per parameter.
    pub sensitivities: Vec<Vec<Vec<f64>>>,
    /// Work counters.
    pub counters: IntegratorCounters,
}

/// The start of a sensitivity run: (t0, y0, ∂y0/∂p per parameter) and the parameters' values.
#[derive(Debug, Clone, Copy)]
pub struct SensitivityProblem<'a> {
    /// Start time [s].
    pub t0: f64,
    /// y(t0).
    pub y0: &'a [f64],
    /// ∂y(t0)/∂p_k, one vector per parameter.
    pub s0: &'a [Vec<f64>],
    /// The parameters' values (their number is the number of sensitivities).
    pub parameters: &'a [f64],
}

/// Forward sensitivities ∂y/∂p with diffsol's `bdf_sens`: dy/dt = rhs(t, y), J·v by
/// `jacobian_times`, and ∂f/∂p_k by `parameter_derivative(k, t, y, out)`; y and ∂y/∂p at every
/// time of `t_eval` (> t0, increasing). A failed run is an error with its reason.
pub fn integrate_with_sensitivities<R, J, D>(
    start: SensitivityProblem<'_>,
    t_eval: &[f64],
    rhs: R,
    jacobian_times: J,
    parameter_derivative: D,
    settings: IntegratorSettings,
) -> Result<SensitivitySolution, String>
where
    R: Fn(f64, &[f64], &mut [f64]) + 'static,
    J: Fn(f64, &[f64], &[f64], &mut [f64]) + 'static,
    D: Fn(usize, f64, &[f64], &mut [f64]) + 'static,
{
    let SensitivityProblem { t0, y0, s0, .. } = start;
    let nstates = y0.len();
    let np = start.parameters.len();
    let rhs_count = Arc::new(AtomicUsize::new(0));
    let jv_count = Arc::new(AtomicUsize::new(0));
    macro_rules! integrate {
        ($M:ty, $LS:ty) => {{
            let (rc, jc) = (rhs_count.clone(), jv_count.clone());
            let start_state = y0.to_vec();
            let start_sens = s0.to_vec();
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
                .p(start.parameters.to_vec())
                .rhs_sens_implicit(
                    move |x: &[f64], _p: &[f64], t: f64, y: &mut [f64]| {
                        rc.fetch_add(1, Ordering::Relaxed);
                        rhs(t, x, y)
                    },
                    move |x: &[f64], _p: &[f64], t: f64, v: &[f64], y: &mut [f64]| {
                        jc.fetch_add(1, Ordering::Relaxed);
                        jacobian_times(t, x, v, y)
                    },
                    move |x: &[f64], _p: &[f64], t: f64, v: &[f64], y: &mut [f64]| {
                        y.iter_mut().for_each(|e| *e = 0.0);
                        let mut col = vec![0.0; y.len()];
                        for (k, vk) in v.iter().enumerate().take(np) {
                            if *vk != 0.0 {
                                parameter_derivative(k, t, x, &mut col);
                                for (e, d) in y.iter_mut().zip(&col) {
                                    *e += vk * d;
                                }
                            }
                        }
                    },
                )
                .init_sens(
                    move |_p: &[f64], _t: f64, y: &mut [f64]| y.copy_from_slice(&start_state),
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
            let mut problem =
                problem.map_err(|e| format!("building the sensitivity problem: {e}"))?;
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
            Ok(SensitivitySolution {
                states,
                sensitivities,
                counters,
            })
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
