//! Levenberg–Marquardt with minimum-norm steps, as an argmin [`Solver`] for any
//! `Operator<Output = residuals> + Jacobian` problem. Cost = ½‖r‖².
//!
//! ```text
//! δ = −(JᵀJ + μI)⁺ Jᵀr       (truncated SVD of [J; √μ I], from one SVD of J per Jacobian,
//!                              faer; steps capped at 2 per component)
//! ```
//! Two damping strategies: `Nielsen` (the estimators' default; μ₀ = τ max diag(JᵀJ), and with
//! the gain ratio ρ = actual / predicted decrease, an accepted step sets
//! μ ← μ max(1/3, 1 − (2ρ − 1)³), a rejected one μ ← νμ, ν ← 2ν; H. B. Nielsen 1999), and
//! `Fixed` (the frequency fit's: μ₀ = τ absolute, accepted μ ← μ/3, rejected μ ← 4μ). A
//! non-finite trial cost (a forward solve that failed) is a rejected step. The solver stops with
//! a typed [`LmExit`] that the callers match on:
//! - `CostTolerance`: ½‖r‖² ≤ the absolute tolerance (a zero-residual fit);
//! - `Stalled`: three accepted steps in a row reduced the cost by less than the relative stall
//!   tolerance;
//! - `NoDecrease`: no damped step decreases the cost (with a gain tolerance: none does before
//!   the damped step's predicted decrease falls below it); `optimality` = ‖Jᵀr‖/(‖J‖_F‖r‖)
//!   says whether that point is a (possibly non-zero) minimum (≤ `optimality_tolerance`) or
//!   stuck.
//!
//! The Levenberg damping is μI, not Marquardt's diag(JᵀJ): the callers' parameters are all
//! logarithms, so one unit means the same everywhere, and Marquardt's scaling makes a parameter
//! that barely moves the residuals as cheap to move as any other (observed on the frequency
//! fit: steps of 1e5 along a node at a symmetric point).

use argmin::core::{
    Error as ArgminError, IterState, Jacobian, Operator, Problem, Solver, State, TerminationReason,
    KV,
};
use serde::{Deserialize, Serialize};

use super::linalg::DampedLeastSquares;

/// How the damping μ adapts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DampingStrategy {
    /// Gain-ratio updates from μ₀ = τ max diag(JᵀJ) (few rejected trial steps on nonlinear
    /// misfits, each of which costs a forward solve).
    #[default]
    Nielsen,
    /// μ₀ = τ; accepted: μ/3, rejected: 4μ.
    Fixed,
}

/// Settings of the Levenberg–Marquardt solver (every one recorded in run manifests by the
/// callers that expose it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LmSettings {
    /// Initial damping τ: relative to max diag(JᵀJ) (`Nielsen`) or absolute (`Fixed`).
    #[serde(default = "default_damping")]
    pub initial_damping: f64,
    /// How the damping adapts.
    #[serde(default)]
    pub strategy: DampingStrategy,
    /// Absolute cost ½‖r‖² at which the fit counts as converged.
    #[serde(default = "default_cost_tolerance")]
    pub cost_tolerance: f64,
    /// Relative cost reduction below which an accepted step counts as a stall (three in a row:
    /// converged).
    #[serde(default = "default_stall")]
    pub stall_tolerance: f64,
    /// Singular values at or below `svd_cut · σ_max` are dropped from the step.
    #[serde(default = "default_svd_cut")]
    pub svd_cut: f64,
    /// First-order optimality ‖Jᵀr‖/(‖J‖_F‖r‖) at or below which a point without a decreasing
    /// step is a minimum.
    #[serde(default = "default_optimality")]
    pub optimality_tolerance: f64,
    /// Stop as converged when the full Gauss–Newton step would decrease ½‖r‖² by less than this
    /// (noisy data: the rest is below what the data tell apart). None: no such test (a
    /// zero-residual fit). The callers with noisy data set it to their noise-floor gain.
    #[serde(skip)]
    pub gain_tolerance: Option<f64>,
    /// Evaluate an iteration's first trial step with its Jacobian (the problem's `jacobian`,
    /// which must leave the residuals where `apply` finds them:
    /// [`crate::inverse::problem::OutputErrorProblem`] caches both). An accepted first step then
    /// needs no second solve; a rejected one cost a sensitivity solve instead of a plain one,
    /// and the iteration's further trials are plain. Worth it where most first steps are
    /// accepted: a sensitivity solve costs less than a plain one plus the acceptance rate's
    /// share of a sensitivity solve (on the bench's contact chain one with 2–3 sensitivities
    /// costs ~3 plain ones).
    #[serde(default = "default_sensitive_trials")]
    pub sensitive_trials: bool,
}

fn default_sensitive_trials() -> bool {
    true
}

fn default_damping() -> f64 {
    1e-3
}
fn default_cost_tolerance() -> f64 {
    1e-30
}
fn default_stall() -> f64 {
    1e-6
}
fn default_svd_cut() -> f64 {
    1e-10
}
fn default_optimality() -> f64 {
    1e-4
}

impl Default for LmSettings {
    /// The estimators' settings: Nielsen damping from τ = 1e-3, stall 1e-6, SVD cut 1e-10,
    /// optimality 1e-4.
    fn default() -> Self {
        Self {
            initial_damping: default_damping(),
            strategy: DampingStrategy::default(),
            cost_tolerance: default_cost_tolerance(),
            stall_tolerance: default_stall(),
            svd_cut: default_svd_cut(),
            optimality_tolerance: default_optimality(),
            gain_tolerance: None,
            sensitive_trials: default_sensitive_trials(),
        }
    }
}

impl LmSettings {
    /// Checks the values; the reason names the field.
    pub fn validate(&self) -> Result<(), (String, String)> {
        for (name, v) in [
            ("initial_damping", self.initial_damping),
            ("stall_tolerance", self.stall_tolerance),
            ("svd_cut", self.svd_cut),
            ("optimality_tolerance", self.optimality_tolerance),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((name.into(), format!("{v} must be finite and > 0")));
            }
        }
        if !(self.cost_tolerance.is_finite() && self.cost_tolerance >= 0.0) {
            return Err((
                "cost_tolerance".into(),
                format!("{} must be finite and >= 0", self.cost_tolerance),
            ));
        }
        if self.svd_cut >= 1.0 {
            return Err(("svd_cut".into(), "must be < 1".into()));
        }
        Ok(())
    }
}

/// Why the solver stopped (when it stopped on its own; an iteration limit is argmin's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LmExit {
    /// ½‖r‖² reached the absolute cost tolerance.
    CostTolerance,
    /// Three accepted steps in a row with a relative decrease below the stall tolerance.
    Stalled,
    /// The full Gauss–Newton step would gain less than the gain tolerance.
    GainBelowTolerance {
        /// ½ gᵀ(JᵀJ)⁺g at the point.
        predicted_gain: f64,
    },
    /// No damped step decreases the cost.
    NoDecrease {
        /// ‖Jᵀr‖/(‖J‖_F‖r‖) at the point.
        optimality: f64,
        /// Whether `optimality` is at or below the tolerance (a minimum).
        at_minimum: bool,
    },
}

impl LmExit {
    /// Whether the exit is a converged fit by the solver's own tests.
    pub fn is_converged(&self) -> bool {
        match self {
            Self::CostTolerance | Self::Stalled | Self::GainBelowTolerance { .. } => true,
            Self::NoDecrease { at_minimum, .. } => *at_minimum,
        }
    }
}

impl std::fmt::Display for LmExit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::CostTolerance => write!(f, "cost below the absolute tolerance"),
            Self::Stalled => write!(f, "relative cost decrease stalled"),
            Self::GainBelowTolerance { predicted_gain } => write!(
                f,
                "the Gauss-Newton step would gain {predicted_gain:.1e} in 1/2 chi2 (noise floor)"
            ),
            Self::NoDecrease {
                optimality,
                at_minimum,
            } => write!(
                f,
                "no decrease along the damped step; first-order optimality {optimality:.2e}{}",
                if *at_minimum { " (a minimum)" } else { "" }
            ),
        }
    }
}

/// The solver (see the module docs).
#[derive(Debug, Clone)]
pub struct MinNormLevenbergMarquardt {
    settings: LmSettings,
    damping: f64,
    nu: f64,
    scaled: bool,
    stalls: u32,
    current: Option<(Vec<f64>, Vec<Vec<f64>>, f64)>,
    /// How it stopped (None while running, or when argmin's iteration limit stopped it).
    pub exit: Option<LmExit>,
}

impl MinNormLevenbergMarquardt {
    /// A solver with these settings.
    pub fn new(settings: LmSettings) -> Self {
        Self {
            settings,
            damping: settings.initial_damping,
            nu: 2.0,
            scaled: false,
            stalls: 0,
            current: None,
            exit: None,
        }
    }
}

/// The first-order optimality ‖Jᵀr‖ / (‖J‖ ‖r‖) at a point of cost ½‖r‖² = `cost`.
fn first_order_optimality(jac: &[Vec<f64>], r: &[f64], cost: f64, n: usize) -> f64 {
    let m = r.len();
    let g: Vec<f64> = (0..n)
        .map(|q| (0..m).map(|i| jac[i][q] * r[i]).sum())
        .collect();
    let g_norm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
    let j_norm = jac.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
    let r_norm = (2.0 * cost).sqrt();
    g_norm / (j_norm * r_norm).max(1e-300)
}

impl MinNormLevenbergMarquardt {
    /// The minimum-norm step of the damped least squares [J; √μ I] h = [−r; 0] (`system`: J's
    /// SVD), kept inside the trust region (at most a factor e² per parameter: the parameters
    /// are logarithms), and its predicted decrease of the linear model ½‖r‖² − ½‖r + J h‖².
    fn damped_step(
        &self,
        system: &DampedLeastSquares,
        jac: &[Vec<f64>],
        r: &[f64],
        cost: f64,
        mu: f64,
    ) -> (Vec<f64>, f64) {
        let mut step = system.step(mu, self.settings.svd_cut);
        let largest = step.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if largest > 2.0 {
            step.iter_mut().for_each(|v| *v *= 2.0 / largest);
        }
        let linear: f64 = jac
            .iter()
            .zip(r)
            .map(|(row, ri)| {
                let v = ri + row.iter().zip(&step).map(|(j, h)| j * h).sum::<f64>();
                v * v
            })
            .sum();
        (step, cost - 0.5 * linear)
    }
}

fn half_norm2(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}

type LmState = IterState<Vec<f64>, (), (), (), (), f64>;

impl<O> Solver<O, LmState> for MinNormLevenbergMarquardt
where
    O: Operator<Param = Vec<f64>, Output = Vec<f64>>
        + Jacobian<Param = Vec<f64>, Jacobian = Vec<Vec<f64>>>,
{
    fn name(&self) -> &str {
        "MinNormLevenbergMarquardt"
    }

    fn init(
        &mut self,
        problem: &mut Problem<O>,
        state: LmState,
    ) -> Result<(LmState, Option<KV>), ArgminError> {
        let p = state
            .get_param()
            .cloned()
            .ok_or_else(|| ArgminError::msg("initial parameter vector required"))?;
        // the Jacobian first: a problem that caches its residuals with it (one sensitivity
        // solve) then answers `apply` without a second, plain, solve
        let j = problem.jacobian(&p);
        let r = problem.apply(&p)?;
        let c = half_norm2(&r);
        if !c.is_finite() {
            return Err(ArgminError::msg(
                "the residuals at the start are not finite (the forward solve failed)",
            ));
        }
        let j = j?;
        self.current = Some((r, j, c));
        Ok((state.cost(c), None))
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<O>,
        mut state: LmState,
    ) -> Result<(LmState, Option<KV>), ArgminError> {
        let p = state
            .take_param()
            .ok_or_else(|| ArgminError::msg("parameter vector lost"))?;
        let (r, jac, cost) = self
            .current
            .take()
            .ok_or_else(|| ArgminError::msg("solver not initialised"))?;
        let (m, n) = (r.len(), p.len());
        if let Some(tolerance) = self.settings.gain_tolerance {
            let gain =
                super::linalg::SymmetricPseudoInverse::new(&super::linalg::gram(&jac), 1e-12)
                    .map(|h| 0.5 * h.quadratic_form(&super::linalg::gradient(&jac, &r)))
                    .unwrap_or(f64::INFINITY);
            if gain < tolerance {
                self.exit = Some(LmExit::GainBelowTolerance {
                    predicted_gain: gain,
                });
                self.current = Some((r, jac, cost));
                return Ok((
                    state
                        .param(p)
                        .cost(cost)
                        .terminate_with(TerminationReason::SolverConverged),
                    None,
                ));
            }
        }
        let nielsen = self.settings.strategy == DampingStrategy::Nielsen;
        if nielsen && !self.scaled {
            let max_diag = (0..n)
                .map(|q| jac.iter().map(|row| row[q] * row[q]).sum::<f64>())
                .fold(0.0, f64::max);
            self.damping = self.settings.initial_damping * max_diag.max(1e-300);
            self.scaled = true;
        }
        let mut accepted = None;
        let system =
            DampedLeastSquares::new(&jac, &r).map_err(|e| ArgminError::msg(e.to_string()))?;
        for attempt in 0..60 {
            let mu = self.damping;
            let (step, predicted) = self.damped_step(&system, &jac, &r, cost, mu);
            // after a rejection, a damped step that would gain less than the noise floor even
            // if the model were exact is not worth a solve: no step decreases the cost by what
            // the data can tell (on a misfit made rough by the solver's tolerance, ever smaller
            // steps were rejected until the damping overflowed: up to about 45 trials, each a
            // forward solve)
            if attempt > 0
                && self
                    .settings
                    .gain_tolerance
                    .is_some_and(|tolerance| predicted < tolerance)
            {
                break;
            }
            let trial: Vec<f64> = p.iter().zip(&step).map(|(a, b)| a + b).collect();
            // with sensitive trials `apply` finds the residuals the Jacobian's solve left, and
            // a failed solve is a rejected step (as NaN residuals are); only the first trial
            // of an iteration: after a rejection the next, more damped, ones are often
            // rejected too, and those are plain solves
            let sensitive = self.settings.sensitive_trials && attempt == 0;
            let r_new = if sensitive && problem.jacobian(&trial).is_err() {
                vec![f64::NAN; m]
            } else {
                problem.apply(&trial)?
            };
            let c_new = half_norm2(&r_new);
            if nielsen {
                let actual = cost - c_new;
                if c_new.is_finite() && actual > 0.0 {
                    let rho = if predicted > 0.0 {
                        actual / predicted
                    } else {
                        1.0
                    };
                    self.damping =
                        (mu * (1.0 / 3.0f64).max(1.0 - (2.0 * rho - 1.0).powi(3))).max(1e-300);
                    self.nu = 2.0;
                    accepted = Some((trial, r_new, c_new));
                    break;
                }
                self.damping = mu * self.nu;
                self.nu *= 2.0;
                if !self.damping.is_finite() || self.damping > 1e300 {
                    break;
                }
            } else {
                if c_new.is_finite() && c_new < cost {
                    self.damping = (mu / 3.0).max(1e-15);
                    accepted = Some((trial, r_new, c_new));
                    break;
                }
                self.damping = mu * 4.0;
                if self.damping > 1e30 {
                    break;
                }
            }
        }
        match accepted {
            Some((trial, r_new, c_new)) => {
                let rel = (cost - c_new) / cost.max(1e-300);
                self.stalls = if rel < self.settings.stall_tolerance {
                    self.stalls + 1
                } else {
                    0
                };
                let j_new = problem.jacobian(&trial)?;
                self.current = Some((r_new, j_new, c_new));
                let mut st = state.param(trial).cost(c_new);
                if c_new <= self.settings.cost_tolerance {
                    self.exit = Some(LmExit::CostTolerance);
                    st = st.terminate_with(TerminationReason::SolverConverged);
                } else if self.stalls >= 3 {
                    self.exit = Some(LmExit::Stalled);
                    st = st.terminate_with(TerminationReason::SolverConverged);
                }
                Ok((st, None))
            }
            None => {
                let optimality = first_order_optimality(&jac, &r, cost, n);
                self.current = Some((r, jac, cost));
                let at_minimum = optimality <= self.settings.optimality_tolerance;
                let exit = LmExit::NoDecrease {
                    optimality,
                    at_minimum,
                };
                self.exit = Some(exit);
                let reason = if at_minimum {
                    TerminationReason::SolverConverged
                } else {
                    TerminationReason::SolverExit(exit.to_string())
                };
                Ok((state.param(p).cost(cost).terminate_with(reason), None))
            }
        }
    }
}
