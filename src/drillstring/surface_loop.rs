//! A string's closed loop seen from the surface ([`SurfaceLoop`]: the FE chain and the modal
//! operator both are one), and its integration with forward sensitivities in phases between
//! the set point's breakpoints.

use super::parameters::StringParameter;
use super::setpoint::SetpointProgram;
use crate::numerics::imex::{integrate_imex, ImexSettings, SplitSystem};
use crate::numerics::ode::{
    integrate_in_phases, integrate_ode_controlling, phases, IntegratorCounters, IntegratorSettings,
    OdeFailure, OdeMethod, Phase, PhaseSolution,
};

/// A closed loop seen from the surface: what [`simulate_loop_with_sensitivities`] and the
/// string operator need of the FE chain ([`super::dynamics::StringDynamics`]) and of the modal operator
/// ([`super::modal::ModalStringDynamics`]).
pub trait SurfaceLoop: Clone + Send + Sync + 'static {
    /// Number of states.
    fn n_states(&self) -> usize;
    /// The set point (its breakpoints split the integration).
    fn setpoint(&self) -> &SetpointProgram;
    /// dy/dt.
    fn rhs(&self, t: f64, y: &[f64], dy: &mut [f64]);
    /// J(t, y)·v.
    fn jacobian_times(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]);
    /// ∂f/∂p at (t, y).
    fn parameter_derivative(&self, p: StringParameter, t: f64, y: &[f64], out: &mut [f64]);
    /// The surface speed ω_0 (linear in y, so also its sensitivity from a state sensitivity).
    fn surface_speed(&self, y: &[f64]) -> f64;
    /// The drive torque [N·m].
    fn surface_torque_n_m(&self, t: f64, y: &[f64]) -> f64;
    /// ∂τ/∂y·s.
    fn surface_torque_sensitivity(&self, t: f64, y: &[f64], s: &[f64]) -> f64;
    /// The augmented system's right-hand side: dy = f(t, y) and, for every parameter q,
    /// ds_q = J(t, y) s_q + ∂f/∂p_q, with `sens` and `dsens` the n_states-long blocks of the
    /// parameters in order. This default calls [`Self::rhs`], [`Self::jacobian_times`] and
    /// [`Self::parameter_derivative`]; a loop can share the work that depends on (t, y) only.
    fn augmented_rhs(
        &self,
        t: f64,
        y: &[f64],
        params: &[StringParameter],
        sens: &[f64],
        dy: &mut [f64],
        dsens: &mut [f64],
    ) {
        generic_augmented_rhs(self, t, y, params, sens, dy, dsens)
    }
    /// The loop split for the IMEX method ([`crate::numerics::imex`]) with sensitivities to
    /// `params`, the wall friction implicit too with `wall_implicit`; a loop without one says
    /// why.
    fn imex_split(
        &self,
        _params: &[StringParameter],
        _wall_implicit: bool,
    ) -> Result<Box<dyn SplitSystem + '_>, String> {
        Err("the IMEX method is implemented for the FE chain only".into())
    }
}

/// [`SurfaceLoop::augmented_rhs`] from the loop's rhs, J·v and ∂f/∂p, one parameter at a time.
pub(crate) fn generic_augmented_rhs<L: SurfaceLoop>(
    model: &L,
    t: f64,
    y: &[f64],
    params: &[StringParameter],
    sens: &[f64],
    dy: &mut [f64],
    dsens: &mut [f64],
) {
    model.rhs(t, y, dy);
    let m = model.n_states();
    let mut col = vec![0.0; m];
    for (q, p) in params.iter().enumerate() {
        let block = &mut dsens[q * m..(q + 1) * m];
        model.jacobian_times(t, y, &sens[q * m..(q + 1) * m], block);
        model.parameter_derivative(*p, t, y, &mut col);
        for (o, c) in block.iter_mut().zip(&col) {
            *o += c;
        }
    }
}

/// A loop's samples with their forward sensitivities: `sensitivities[sample][parameter]` is
/// ∂y/∂p at that sample.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopSensitivities {
    /// y at each sample.
    pub states: Vec<Vec<f64>>,
    /// ∂y/∂p_q at each sample, per parameter.
    pub sensitivities: Vec<Vec<Vec<f64>>>,
    /// Work counters.
    pub counters: IntegratorCounters,
}

/// The phases of a string run to `t_end_s`: split at the set point's breakpoints inside
/// (0, t_end_s).
pub fn setpoint_phases(setpoint: &SetpointProgram, t_end_s: f64, times_s: &[f64]) -> Vec<Phase> {
    let mut bounds: Vec<f64> = setpoint
        .breakpoints()
        .into_iter()
        .filter(|&b| b > 0.0 && b < t_end_s)
        .collect();
    bounds.push(t_end_s);
    bounds.dedup();
    phases(0.0, &bounds, times_s)
}

/// Integrates a loop's state and its forward sensitivities to `params` together (the augmented
/// system s_q' = J s_q + ∂f/∂p_q) from `start` = (y0, ∂y0/∂p) or from rest (s(0) = 0: rest
/// does not depend on p), split at the set point's breakpoints, and samples both at `times_s`
/// (> 0, increasing). Meant for Tsit45 (explicit: the augmented Jacobian is not needed); with
/// BDF the Newton matrix is the block-diagonal approximation. Unless
/// `settings.sensitivity_error_control`, only the state takes part in the error test: Tsit45
/// then takes the steps of the run without sensitivities, and the sensitivities are the exact
/// derivatives of those steps (the same Runge–Kutta scheme on the variational equations).
pub fn simulate_loop_with_sensitivities<L: SurfaceLoop>(
    model: &L,
    params: &[StringParameter],
    times_s: &[f64],
    settings: IntegratorSettings,
    start: Option<(&[f64], &[Vec<f64>])>,
) -> Result<LoopSensitivities, OdeFailure> {
    let m = model.n_states();
    let np = params.len();
    let mut y = vec![0.0; m * (1 + np)];
    if let Some((y0, s0)) = start {
        y[..m].copy_from_slice(y0);
        for (q, s) in s0.iter().enumerate().take(np) {
            y[m * (1 + q)..m * (2 + q)].copy_from_slice(s);
        }
    }
    let split = match settings.method {
        OdeMethod::Imex | OdeMethod::ImexWall => Some(
            model
                .imex_split(params, settings.method == OdeMethod::ImexWall)
                .map_err(|e| OdeFailure::new(0.0, e))?,
        ),
        _ => None,
    };
    let controlled = if settings.sensitivity_error_control {
        y.len()
    } else {
        m
    };
    let phases = setpoint_phases(model.setpoint(), times_s[times_s.len() - 1], times_s);
    let run = integrate_in_phases(&phases, times_s, y, |phase, y| {
        let solution = if let Some(split) = &split {
            integrate_imex(
                split.as_ref(),
                phase.t0,
                y,
                &phase.t_eval,
                imex_settings(&settings, controlled),
            )
        } else {
            let (a, b) = (model.clone(), model.clone());
            let params_a = params.to_vec();
            let rhs = move |t: f64, x: &[f64], d: &mut [f64]| {
                let (state, rest) = x.split_at(m);
                let (d_state, d_rest) = d.split_at_mut(m);
                a.augmented_rhs(t, state, &params_a, rest, d_state, d_rest);
            };
            let jv = move |t: f64, x: &[f64], v: &[f64], out: &mut [f64]| {
                for q in 0..=np {
                    b.jacobian_times(
                        t,
                        &x[..m],
                        &v[q * m..(q + 1) * m],
                        &mut out[q * m..(q + 1) * m],
                    );
                }
            };
            integrate_ode_controlling(phase.t0, y, &phase.t_eval, rhs, jv, settings, controlled)
        };
        PhaseSolution {
            rows: solution.states,
            counters: solution.counters,
            failure: solution.failure,
        }
    });
    if let Some(f) = run.failure {
        return Err(f);
    }
    let mut states = Vec::with_capacity(run.rows.len());
    let mut sensitivities = Vec::with_capacity(run.rows.len());
    for row in run.rows {
        states.push(row[..m].to_vec());
        sensitivities.push(
            (0..np)
                .map(|q| row[m * (1 + q)..m * (2 + q)].to_vec())
                .collect(),
        );
    }
    Ok(LoopSensitivities {
        states,
        sensitivities,
        counters: run.counters,
    })
}

/// The IMEX integrator's step control from the integrator settings.
pub(crate) fn imex_settings(settings: &IntegratorSettings, controlled: usize) -> ImexSettings {
    ImexSettings {
        rtol: settings.rtol,
        atol: settings.atol,
        max_steps: settings.max_steps,
        controlled,
    }
}
