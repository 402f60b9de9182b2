//! The output-error fit: minimum-norm Levenberg–Marquardt ([`crate::numerics::lm`]) on an
//! [`OutputErrorProblem`], with its iterates and a typed [`FitStatus`].
//!
//! **Noise floor.** With noisy data a fit whose remaining possible gain is below what the data
//! can tell apart has converged: at the point where the optimizer stopped (no damped step
//! decreased the cost, or the iteration limit), the full Gauss–Newton step would decrease ½χ²
//! (whitened residuals, noise units) by
//!
//! ```text
//! ΔG = ½ gᵀ (JᵀJ)⁺ g,    g = Jᵀr       (pseudo-inverse: eigenvalues below 1e-12 λ_max left out)
//! ```
//! and ΔG < `noise_floor_gain` (default 0.01, a hundredth of one unit of ½χ²) is
//! [`FitStatus::NoiseFloor`]: converged. A larger ΔG is a real failure to converge. A stalled
//! cost decrease (three accepted steps in a row below the relative stall tolerance) takes the
//! same test: on a misfit that is rough on the model's element scale a stall can sit on a kink
//! with a large ΔG left.

use std::sync::{Arc, Mutex};

use argmin::core::{
    observers::{Observe, ObserverMode},
    Error as ArgminError, Executor, State, TerminationReason, TerminationStatus, KV,
};
use serde::{Deserialize, Serialize};

use super::problem::{OutputErrorProblem, SolveCounts};
use crate::forward::ForwardOperator;
use crate::numerics::linalg::{gradient, gram, SymmetricPseudoInverse};
use crate::numerics::lm::{LmExit, LmSettings, MinNormLevenbergMarquardt};

/// Settings of one output-error fit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitSettings {
    /// Iteration limit.
    pub max_iterations: u64,
    /// The Levenberg–Marquardt solver.
    #[serde(default)]
    pub lm: LmSettings,
    /// Predicted Gauss–Newton gain in ½χ² below which a stopped fit is at the noise floor.
    #[serde(default = "default_noise_floor_gain")]
    pub noise_floor_gain: f64,
}

/// 0.01: a hundredth of one unit of ½χ².
pub fn default_noise_floor_gain() -> f64 {
    0.01
}

impl FitSettings {
    /// `max_iterations` with the default solver and noise-floor test.
    pub fn iterations(max_iterations: u64) -> Self {
        Self {
            max_iterations,
            lm: LmSettings::default(),
            noise_floor_gain: default_noise_floor_gain(),
        }
    }

    /// The same with another iteration limit.
    pub fn with_iterations(self, max_iterations: u64) -> Self {
        Self {
            max_iterations,
            ..self
        }
    }
}

/// How a fit ended. Callers match on it; [`FitStatus::is_converged`] says whether the estimate
/// is a minimum.
#[derive(Debug, Clone, PartialEq)]
pub enum FitStatus {
    /// The solver's own convergence test (see [`LmExit`]).
    Converged(LmExit),
    /// Stopped with a predicted Gauss–Newton gain below the noise-floor threshold.
    NoiseFloor {
        /// ΔG in ½χ².
        predicted_gain: f64,
        /// Why the optimizer stopped there.
        stopped_by: StopCause,
    },
    /// Stopped above the noise floor.
    NotConverged {
        /// ΔG in ½χ².
        predicted_gain: f64,
        /// Why the optimizer stopped there.
        stopped_by: StopCause,
    },
    /// A forward solve or a factorization failed where the fit could not step around it.
    NumericalFailure {
        /// What failed.
        reason: String,
    },
}

/// What stopped an optimizer short of its own convergence test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopCause {
    /// The predicted Gauss–Newton gain fell below the noise-floor threshold before a step.
    GainTest,
    /// The iteration limit.
    IterationLimit,
    /// No damped step decreased the cost, with this first-order optimality.
    NoDecrease {
        /// ‖Jᵀr‖/(‖J‖_F‖r‖).
        optimality: f64,
    },
    /// Three accepted steps in a row decreased the cost by less than the stall tolerance.
    Stalled,
}

impl FitStatus {
    /// Converged by the solver's test or at the noise floor.
    pub fn is_converged(&self) -> bool {
        matches!(self, Self::Converged(_) | Self::NoiseFloor { .. })
    }
}

impl std::fmt::Display for FitStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let cause = |c: &StopCause| match c {
            StopCause::GainTest => "stopped by the gain test".to_string(),
            StopCause::IterationLimit => "iteration limit".to_string(),
            StopCause::NoDecrease { optimality } => format!(
                "no decrease along the damped step (first-order optimality {optimality:.2e})"
            ),
            StopCause::Stalled => "relative cost decrease stalled".to_string(),
        };
        match self {
            Self::Converged(exit) => write!(f, "converged: {exit}"),
            Self::NoiseFloor {
                predicted_gain,
                stopped_by,
            } => write!(
                f,
                "converged at the noise floor: {}; the Gauss-Newton step would gain {predicted_gain:.1e} in 1/2 chi2",
                cause(stopped_by)
            ),
            Self::NotConverged {
                predicted_gain,
                stopped_by,
            } => write!(
                f,
                "not converged: {}; the Gauss-Newton step would still gain {predicted_gain:.3e} in 1/2 chi2",
                cause(stopped_by)
            ),
            Self::NumericalFailure { reason } => write!(f, "numerical failure: {reason}"),
        }
    }
}

/// One iterate of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct Iterate {
    /// Iteration number (0 = start).
    pub iteration: u64,
    /// ½‖r‖².
    pub cost: f64,
    /// ‖Jᵀr‖ in θ.
    pub gradient_norm: f64,
    /// Parameters (SI, in the order of the unknowns).
    pub parameters: Vec<f64>,
}

/// The result of a fit.
#[derive(Debug, Clone)]
pub struct FitReport {
    /// Estimates (SI), in the order of the unknowns.
    pub estimate: Vec<f64>,
    /// ½‖r‖² at the estimate.
    pub cost: f64,
    /// Start and iterates.
    pub iterations: Vec<Iterate>,
    /// How it ended.
    pub status: FitStatus,
    /// The forward solves of this fit.
    pub counts: SolveCounts,
    /// The residuals and Jacobian at the estimate (None where the fit failed), kept so that
    /// the estimate's interval needs no second sensitivity solve.
    pub final_point: Option<Arc<FinalPoint>>,
}

/// A fit's whitened residuals r and ∂r/∂θ at its estimate, and the integrator tolerance of
/// the operator they were solved with (its interval may be taken on the same problem at other
/// tolerances, whose residuals differ).
#[derive(Debug)]
pub struct FinalPoint {
    /// The estimate (SI; θ's round trip through the parameters is not exact, so the point is
    /// matched by the estimate).
    pub estimate: Vec<f64>,
    /// r(θ).
    pub residuals: Vec<f64>,
    /// ∂r/∂θ (rows: residuals).
    pub jacobian: Vec<Vec<f64>>,
    /// The operator's relative tolerance (None: it has no adaptive integrator).
    pub relative_tolerance: Option<f64>,
}

impl FinalPoint {
    /// r and ∂r/∂θ if they belong to `problem` at `estimate`: the same point, as many unknowns
    /// and the same integrator tolerance (a problem built from the fit's operator and unknowns).
    pub fn on<O: ForwardOperator>(
        &self,
        problem: &OutputErrorProblem<O>,
        estimate: &[f64],
    ) -> Option<(Vec<f64>, Vec<Vec<f64>>)> {
        let columns = self.jacobian.first().map_or(0, |row| row.len());
        (self.estimate == estimate
            && columns == problem.unknowns.len()
            && self.residuals.len() == problem.data.residual_count()
            && self.relative_tolerance == problem.operator.relative_tolerance())
        .then(|| (self.residuals.clone(), self.jacobian.clone()))
    }
}

impl FitReport {
    /// Iterations taken (the start not counted).
    pub fn iteration_count(&self) -> usize {
        self.iterations.len().saturating_sub(1)
    }
}

struct IterateObserver<O: ForwardOperator> {
    problem: OutputErrorProblem<O>,
    out: Arc<Mutex<Vec<Iterate>>>,
}

impl<O: ForwardOperator, I: State<Float = f64, Param = Vec<f64>>> Observe<I>
    for IterateObserver<O>
{
    fn observe_iter(&mut self, state: &I, _kv: &KV) -> Result<(), ArgminError> {
        if let Some(theta) = state.get_param() {
            let (r, j) = self
                .problem
                .residuals_and_jacobian(theta)
                .map_err(|e| ArgminError::msg(e.to_string()))?;
            if let Ok(mut h) = self.out.lock() {
                h.push(Iterate {
                    iteration: state.get_iter(),
                    cost: state.get_cost(),
                    gradient_norm: norm(&gradient(&j, &r)),
                    parameters: self.problem.decode(theta),
                });
            }
        }
        Ok(())
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// The decrease of ½‖r‖² that the full Gauss–Newton step would give: ½ gᵀ(JᵀJ)⁺g, g = Jᵀr
/// (eigenvalues below 1e-12 λ_max left out).
pub fn gauss_newton_gain(r: &[f64], jac: &[Vec<f64>]) -> f64 {
    if jac.first().map_or(0, |row| row.len()) == 0 {
        return 0.0;
    }
    match SymmetricPseudoInverse::new(&gram(jac), 1e-12) {
        Ok(h) => 0.5 * h.quadratic_form(&gradient(jac, r)),
        Err(_) => f64::INFINITY,
    }
}

/// Relative distance (in θ = ln p/p0) within which a parameter counts as sitting on its bound.
const AT_BOUND_THETA: f64 = 1e-3;

/// ΔG of a fit whose parameters may sit on their bounds: a parameter within
/// [`AT_BOUND_THETA`] of a bound that the Gauss–Newton step δ = −(JᵀJ)⁺g would carry past
/// it is held there (its column of J dropped) and ΔG is that of the others (the projected
/// test of a bound-constrained minimum: the gain outside the feasible set is not a gain).
/// Elsewhere it is [`gauss_newton_gain`].
pub fn gain_within_bounds<O: ForwardOperator>(
    problem: &OutputErrorProblem<O>,
    theta: &[f64],
    r: &[f64],
    jac: &[Vec<f64>],
) -> f64 {
    if jac.first().map_or(0, |row| row.len()) == 0 {
        return 0.0;
    }
    // the same pseudo-inverse as gauss_newton_gain, decomposed once for the gain and the step
    let Ok(h) = SymmetricPseudoInverse::new(&gram(jac), 1e-12) else {
        return f64::INFINITY;
    };
    let g = gradient(jac, r);
    let gain = 0.5 * h.quadratic_form(&g);
    let step = h.apply(&g);
    let held: Vec<bool> = problem
        .unknowns
        .iter()
        .zip(theta)
        .zip(&step)
        .map(|((u, &t), &s)| {
            let bound_theta = |b: f64| (b / u.initial).ln();
            let (lo, hi) = (bound_theta(u.lower), bound_theta(u.upper));
            (t - lo < AT_BOUND_THETA && t - s < lo) || (hi - t < AT_BOUND_THETA && t - s > hi)
        })
        .collect();
    if !held.iter().any(|&h| h) {
        return gain;
    }
    let free: Vec<Vec<f64>> = jac
        .iter()
        .map(|row| {
            row.iter()
                .zip(&held)
                .map(|(&v, &h)| if h { 0.0 } else { v })
                .collect()
        })
        .collect();
    gauss_newton_gain(r, &free)
}

fn half_norm2(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}

/// Runs the fit from `start` (SI values, in the order of the unknowns).
pub fn fit_output_error<O: ForwardOperator>(
    problem: &OutputErrorProblem<O>,
    start: &[f64],
    settings: &FitSettings,
) -> FitReport {
    let theta0 = problem.encode(start);
    let failed = |reason: String, iterations: Vec<Iterate>| FitReport {
        estimate: start.to_vec(),
        cost: f64::NAN,
        iterations,
        status: FitStatus::NumericalFailure { reason },
        counts: problem.counts(),
        final_point: None,
    };
    let (r0, j0) = match problem.residuals_and_jacobian(&theta0) {
        Ok(x) => x,
        Err(e) => return failed(format!("at the start: {e}"), vec![]),
    };
    let history = Arc::new(Mutex::new(vec![Iterate {
        iteration: 0,
        cost: half_norm2(&r0),
        gradient_norm: norm(&gradient(&j0, &r0)),
        parameters: start.to_vec(),
    }]));
    let observer = IterateObserver {
        problem: problem.clone(),
        out: history.clone(),
    };
    let lm = LmSettings {
        gain_tolerance: Some(settings.noise_floor_gain),
        ..settings.lm
    };
    let run = Executor::new(problem.clone(), MinNormLevenbergMarquardt::new(lm))
        .configure(|s| s.param(theta0.clone()).max_iters(settings.max_iterations))
        .add_observer(observer, ObserverMode::Always)
        .run();
    let iterations = || history.lock().map(|h| h.clone()).unwrap_or_default();
    let (theta, exit, limit) = match run {
        Ok(res) => {
            let limit = matches!(
                res.state().get_termination_status(),
                TerminationStatus::Terminated(TerminationReason::MaxItersReached)
            );
            let theta = res.state().get_best_param().cloned().unwrap_or(theta0);
            (theta, res.solver.exit, limit)
        }
        Err(e) => return failed(e.to_string(), iterations()),
    };
    // (the problem's cache: the sensitivity solve at the last accepted point)
    let (r, jac) = match problem.residuals_and_jacobian(&theta) {
        Ok(x) => x,
        Err(e) => return failed(format!("at the estimate: {e}"), iterations()),
    };
    let stopped = |stopped_by: StopCause| {
        let predicted_gain = gain_within_bounds(problem, &theta, &r, &jac);
        if predicted_gain < settings.noise_floor_gain {
            FitStatus::NoiseFloor {
                predicted_gain,
                stopped_by,
            }
        } else {
            FitStatus::NotConverged {
                predicted_gain,
                stopped_by,
            }
        }
    };
    let status = match exit {
        Some(LmExit::GainBelowTolerance { predicted_gain }) => FitStatus::NoiseFloor {
            predicted_gain,
            stopped_by: StopCause::GainTest,
        },
        Some(LmExit::Stalled) => stopped(StopCause::Stalled),
        Some(e) if e.is_converged() => FitStatus::Converged(e),
        Some(LmExit::NoDecrease { optimality, .. }) => {
            stopped(StopCause::NoDecrease { optimality })
        }
        Some(e) => FitStatus::Converged(e),
        None if limit => stopped(StopCause::IterationLimit),
        None => FitStatus::NumericalFailure {
            reason: "the optimizer stopped without a reason".into(),
        },
    };
    let estimate = problem.decode(&theta);
    FitReport {
        estimate: estimate.clone(),
        cost: half_norm2(&r),
        iterations: iterations(),
        status,
        counts: problem.counts(),
        final_point: Some(Arc::new(FinalPoint {
            estimate,
            residuals: r,
            jacobian: jac,
            relative_tolerance: problem.operator.relative_tolerance(),
        })),
    }
}
