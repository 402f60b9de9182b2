//! ODE integration, written once for every plant: the settings, the work counters, a typed
//! result ([`OdeSolution`]), diffsol's BDF and Tsitouras 4(5) on a plain right-hand side
//! ([`integrate_ode`]), BDF with forward sensitivities ([`integrate_with_sensitivities`]), and
//! the phase driver ([`integrate_in_phases`]) that splits a run at its events (a voltage step, a
//! clamp, a set-point kink) and restarts the integrator at each.
//!
//! Not converging is a result: a failed integration returns the samples it reached and an
//! [`OdeFailure`], never a panic.

mod diffsol_solvers;
mod phases;

pub use diffsol_solvers::{
    integrate_ode, integrate_ode_controlling, integrate_with_sensitivities, SensitivityProblem,
    SensitivitySolution,
};
pub use phases::{integrate_in_phases, phases, Phase, PhaseSolution, PhasedRun};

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
    /// matrix is dense and factored by the banded LU (`banded_lu`) or nalgebra's dense LU (for
    /// the bench's 25-state contact chain much faster per solve than faer's dense LU, whose
    /// per-call overhead dominates at that size). None: always dense. The default, 48, is the
    /// crossover measured against nalgebra's dense LU (docs/benchmarks.md).
    pub sparse_above_states: Option<usize>,
    /// Whether the dense path factors the Newton matrix as a band
    /// ([`crate::numerics::banded_lu::BandedLu`]: the states reordered by reverse
    /// Cuthill–McKee; a lumped chain's matrix then has bandwidths 2 and 2) instead of
    /// nalgebra's dense LU. On by default; off for comparisons.
    pub banded_lu: bool,
    /// The method: diffsol's BDF (stiff; the default), its explicit Tsitouras 4(5) (non-stiff,
    /// no linear solves), or drillprobe's IMEX scheme for split systems.
    pub method: OdeMethod,
}

/// Which integrator a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OdeMethod {
    /// Variable-order BDF with Newton iterations (stiff problems).
    #[default]
    Bdf,
    /// Explicit Tsitouras 4(5) with error control (non-stiff problems; each step is six
    /// right-hand sides and no factorization).
    Tsit45,
    /// drillprobe's additive Runge–Kutta ARK4(3)6L[2]SA ([`crate::numerics::imex`]): the
    /// stiff components of a split system implicit, the rest explicit. Not for a plain
    /// right-hand side ([`integrate_ode`] refuses it). On a string: the tight spots implicit.
    Imex,
    /// The same method with every friction term implicit (a string's wall friction and node
    /// damping too): for long stick-slip runs with a small regularization speed, where sticking
    /// nodes would hold the explicit part far below the chain's wave limit. Costs a scalar
    /// Newton solve per node and stage, so it loses where the nodes mostly slide.
    ImexWall,
}

impl OdeMethod {
    /// Whether it is one of the additive (IMEX) variants.
    pub fn is_imex(self) -> bool {
        matches!(self, Self::Imex | Self::ImexWall)
    }

    /// The name a study file uses.
    pub fn name(self) -> &'static str {
        match self {
            Self::Bdf => "bdf",
            Self::Tsit45 => "tsit45",
            Self::Imex => "imex",
            Self::ImexWall => "imex_wall",
        }
    }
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

/// Whether an integration reached the end.
#[derive(Debug, Clone, PartialEq)]
pub enum IntegrationStatus {
    /// Reached t_end.
    Completed,
    /// Stopped early (step-size collapse, step limit, …); the samples up to there are kept.
    Failed {
        /// Where it stopped [s].
        time_s: f64,
        /// The integrator's reason.
        reason: String,
    },
}

/// Where and why an integration stopped before the end.
#[derive(Debug, Clone, PartialEq)]
pub struct OdeFailure {
    /// Where it stopped [s].
    pub time_s: f64,
    /// The integrator's reason.
    pub reason: String,
}

impl OdeFailure {
    /// A failure at `time_s` for `reason`.
    pub fn new(time_s: f64, reason: impl Into<String>) -> Self {
        Self {
            time_s,
            reason: reason.into(),
        }
    }
}

impl std::fmt::Display for OdeFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "stopped at t = {} s: {}", self.time_s, self.reason)
    }
}

impl From<OdeFailure> for IntegrationStatus {
    fn from(f: OdeFailure) -> Self {
        Self::Failed {
            time_s: f.time_s,
            reason: f.reason,
        }
    }
}

/// One integration from (t0, y0) over output times `t_eval`: y at each output time reached
/// (all of them unless it failed), the work counters, and where it stopped if it did.
#[derive(Debug, Clone, PartialEq)]
pub struct OdeSolution {
    /// y at the output times reached, in order.
    pub states: Vec<Vec<f64>>,
    /// Work counters.
    pub counters: IntegratorCounters,
    /// Where and why it stopped early; None: every output time reached.
    pub failure: Option<OdeFailure>,
}

impl OdeSolution {
    /// A run that failed before its first output (`counters` of what it did).
    pub fn failed(counters: IntegratorCounters, failure: OdeFailure) -> Self {
        Self {
            states: vec![],
            counters,
            failure: Some(failure),
        }
    }
}
