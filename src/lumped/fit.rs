//! Frequency fit of the lumped chain to the continuous frequencies (paper §2.2.3, Eq. 28).
//!
//! Variables: the free node positions (kept ordered inside their segment) and the free node
//! inertias (kept positive); the main rotors (nodes 1, N1+1, N) are fixed. The constraints are
//! built into the parametrisation: the gaps of each segment are `segment length × softmax(u)`
//! and γ = exp(v), so every iterate is a valid chain.
//!
//! Objective: Ψ_obj = (Σ_j (λ_j² − λ_pc,j²)²)^{1/4} (Eq. 28, the paper's), or the relative
//! variant Σ_j (λ_pc,j²/λ_j² − 1)² (ERRATA 12). Both are least squares in the residuals
//! r_j, so the solver is a Levenberg–Marquardt Gauss–Newton method with minimum-norm steps
//! (the problem has more unknowns than frequencies for N ≥ 5: plain Gauss–Newton's (JᵀJ)⁻¹ is
//! singular, and a zero-residual least-squares problem is where Gauss–Newton converges
//! quadratically while a quasi-Newton method on Ψ⁴ crawls). It is written as an argmin
//! [`Solver`] so the executor, state, counters and observers are argmin's. The Jacobian is exact:
//! ∂λ²/∂p = φᵀ(∂K̃ − λ²∂Γ)φ through the chain rule of the parametrisation.

use argmin::core::{
    Error as ArgminError, Executor, Jacobian, Operator, State, TerminationReason,
    TerminationStatus, KV,
};
use serde::{Deserialize, Serialize};

use super::{paper_n1, LumpedChain};
use crate::bench::Bench;
use crate::error::{ModelError, NumericalError};
use crate::numerics::lm::{DampingStrategy, LmSettings, MinNormLevenbergMarquardt};

/// The settings of a chain's frequency fit (the `[fit]` section of a study).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrequencyFitSettings {
    /// The chain sizes N to fit (each ≥ 3).
    #[serde(default = "default_fit_sizes")]
    pub n_dof: Vec<usize>,
    /// `paper` (Eq. 28) or `relative`.
    #[serde(default)]
    pub objective: FrequencyObjective,
    /// Iteration limit per start.
    #[serde(default = "default_fit_iterations")]
    pub max_iterations: u64,
    /// Seeded perturbed starts besides the paper's initial layout.
    #[serde(default = "default_extra_starts")]
    pub extra_starts: usize,
    /// Seed of the perturbed starts.
    #[serde(default = "default_seed")]
    pub seed: u64,
}

fn default_fit_sizes() -> Vec<usize> {
    (3..=9).collect()
}
fn default_fit_iterations() -> u64 {
    500
}
fn default_extra_starts() -> usize {
    6
}
fn default_seed() -> u64 {
    42
}

impl Default for FrequencyFitSettings {
    fn default() -> Self {
        Self {
            n_dof: default_fit_sizes(),
            objective: Default::default(),
            max_iterations: default_fit_iterations(),
            extra_starts: default_extra_starts(),
            seed: default_seed(),
        }
    }
}

/// Which residuals the fit drives to zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FrequencyObjective {
    /// r_j = λ_pc,j² − λ_j² (Eq. 28).
    #[default]
    Paper,
    /// r_j = λ_pc,j²/λ_j² − 1 (weights every mode alike).
    Relative,
}

/// The frequency-fit problem: a template chain, which nodes are fixed, and the targets.
#[derive(Debug, Clone)]
pub struct FrequencyFit {
    template: LumpedChain,
    /// 0-based index of the node carrying J2.
    pub n1: usize,
    /// Continuous λ_j, j = 1..N (λ_1 = 0 the rigid mode).
    pub targets: Vec<f64>,
    /// Residual definition.
    pub objective: FrequencyObjective,
}

/// Result of a fit: the layout, the objective and the work done.
#[derive(Debug, Clone)]
pub struct FrequencyFitResult {
    /// The fitted chain.
    pub chain: LumpedChain,
    /// Ψ_obj (Eq. 28) of the fitted chain, whatever objective was minimised.
    pub psi_obj: f64,
    /// Lumped λ_pc,j.
    pub lambdas: Vec<f64>,
    /// max_j |λ_pc,j − λ_j| / λ_j over the elastic modes.
    pub max_rel_freq_err: f64,
    /// Iterations.
    pub iterations: u64,
    /// Residual (frequency) evaluations.
    pub residual_evaluations: u64,
    /// Jacobian evaluations.
    pub jacobian_evaluations: u64,
    /// How the solver stopped.
    pub termination: String,
    /// Whether it stopped because it converged.
    pub converged: bool,
    /// Cost ½‖r‖² of the minimised residuals, initial layout first, then after each iteration.
    pub history: Vec<f64>,
}

impl FrequencyFit {
    /// The fit of an N-node chain of `bench` to the continuous frequencies `targets` (at least N
    /// values, rigid mode first), started from the paper's initial layout.
    pub fn paper(
        bench: &Bench,
        n_dof: usize,
        targets: &[f64],
        objective: FrequencyObjective,
    ) -> Result<Self, ModelError> {
        let template = LumpedChain::paper_initial(bench, n_dof)?;
        if targets.len() < n_dof {
            return Err(ModelError::invalid(
                "targets",
                targets.len() as f64,
                format!("need {n_dof} continuous frequencies"),
            ));
        }
        let n1 = paper_n1(n_dof, bench.rotor2_relative_position());
        Ok(Self {
            template,
            n1,
            targets: targets[..n_dof].to_vec(),
            objective,
        })
    }

    /// The same problem started from another chain (same N, same fixed nodes).
    pub fn with_start(mut self, start: LumpedChain) -> Self {
        self.template = start;
        self
    }

    fn n(&self) -> usize {
        self.template.n_dof()
    }

    /// Nodes whose position and inertia are free (0-based).
    pub fn free_nodes(&self) -> Vec<usize> {
        (1..self.n() - 1).filter(|&i| i != self.n1).collect()
    }

    fn segments(&self) -> [(usize, usize, f64, f64); 2] {
        // (first node, last node, start x*, length) of the two segments
        let xbar = self.template.x_star[self.n1];
        [
            (0, self.n1, 0.0, xbar),
            (self.n1, self.n() - 1, xbar, 1.0 - xbar),
        ]
    }

    /// Parameter vector of a chain: per segment the log-gaps (softmax logits), then log γ of the
    /// free nodes.
    pub fn encode(&self, chain: &LumpedChain) -> Vec<f64> {
        let mut p = Vec::new();
        for (a, b, _, _) in self.segments() {
            for i in a..b {
                p.push((chain.x_star[i + 1] - chain.x_star[i]).ln());
            }
        }
        for i in self.free_nodes() {
            p.push(chain.gamma[i].ln());
        }
        p
    }

    /// The chain of a parameter vector.
    pub fn decode(&self, p: &[f64]) -> LumpedChain {
        let mut chain = self.template.clone();
        let mut k = 0;
        for (a, b, start, length) in self.segments() {
            let logits = &p[k..k + (b - a)];
            let m = logits.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let w: Vec<f64> = logits.iter().map(|u| (u - m).exp()).collect();
            let total: f64 = w.iter().sum();
            let mut x = start;
            for (off, wi) in w.iter().enumerate() {
                chain.x_star[a + off] = x;
                x += length * wi / total;
            }
            chain.x_star[b] = start + length;
            k += b - a;
        }
        chain.x_star[self.n1] = self.template.x_star[self.n1];
        let n = self.n();
        chain.x_star[n - 1] = 1.0;
        for (off, i) in self.free_nodes().into_iter().enumerate() {
            chain.gamma[i] = p[k + off].exp();
        }
        chain
    }

    fn residual_of(&self, j: usize, mu: f64) -> f64 {
        let t2 = self.targets[j].powi(2);
        match self.objective {
            FrequencyObjective::Paper => mu - t2,
            FrequencyObjective::Relative => mu / t2 - 1.0,
        }
    }

    /// Residuals r_j for the elastic modes j = 2..N (1-based); NaN for a parameter vector whose
    /// chain cannot be analysed (the solver rejects such a step).
    pub fn residuals(&self, p: &[f64]) -> Vec<f64> {
        match self.decode(p).eigen() {
            Ok(eig) => (1..self.n())
                .map(|j| self.residual_of(j, eig.lambda_squared[j]))
                .collect(),
            Err(_) => vec![f64::NAN; self.n() - 1],
        }
    }

    /// Exact Jacobian ∂r_j/∂p (rows: elastic modes, columns: parameters).
    pub fn jacobian_of(&self, p: &[f64]) -> Result<Vec<Vec<f64>>, NumericalError> {
        let chain = self.decode(p);
        let eig = chain.eigen()?;
        let n = self.n();
        // ∂x_i/∂p for the position logits
        let n_logits: usize = self.segments().iter().map(|(a, b, _, _)| b - a).sum();
        let mut dx = vec![vec![0.0; p.len()]; n];
        let mut k = 0;
        for (a, b, _, length) in self.segments() {
            let logits = &p[k..k + (b - a)];
            let m = logits.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let w: Vec<f64> = logits.iter().map(|u| (u - m).exp()).collect();
            let total: f64 = w.iter().sum();
            let s: Vec<f64> = w.iter().map(|wi| wi / total).collect();
            // gap g_m = length s_m; x_{a+i} = start + Σ_{m<i} g_m
            for i in 1..(b - a) {
                for q in 0..(b - a) {
                    let mut d = 0.0;
                    for mm in 0..i {
                        let delta = if mm == q { 1.0 } else { 0.0 };
                        d += length * s[mm] * (delta - s[q]);
                    }
                    dx[a + i][k + q] = d;
                }
            }
            k += b - a;
        }
        let free = self.free_nodes();
        Ok((1..n)
            .map(|j| {
                let d_mu_x = eig.d_mu_d_x(&chain, j);
                let d_mu_g = eig.d_mu_d_gamma(j);
                let scale = match self.objective {
                    FrequencyObjective::Paper => 1.0,
                    FrequencyObjective::Relative => 1.0 / self.targets[j].powi(2),
                };
                let mut row = vec![0.0; p.len()];
                for (q, r) in row.iter_mut().enumerate().take(n_logits) {
                    *r = scale * (0..n).map(|i| d_mu_x[i] * dx[i][q]).sum::<f64>();
                }
                for (off, &i) in free.iter().enumerate() {
                    row[n_logits + off] = scale * d_mu_g[i] * chain.gamma[i];
                }
                row
            })
            .collect())
    }

    /// Ψ_obj of Eq. 28 for a chain (over all N modes, rigid included).
    pub fn psi_obj(&self, chain: &LumpedChain) -> f64 {
        let Ok(eig) = chain.eigen() else {
            return f64::NAN;
        };
        (0..self.n())
            .map(|j| (self.targets[j].powi(2) - eig.lambda_squared[j].max(0.0)).powi(2))
            .sum::<f64>()
            .powf(0.25)
    }

    /// Runs the fit from the template layout and from `extra_starts` seeded perturbations of it
    /// (log-gaps and log-inertias jittered by ±0.5); returns every run, best (lowest Ψ_obj) first.
    /// The paper's initial layout puts free nodes at symmetric points where ∂λ²/∂x = 0, so a
    /// second start is what lets a node leave such a point.
    pub fn solve_multistart(
        &self,
        max_iters: u64,
        extra_starts: usize,
        seed: u64,
    ) -> Vec<FrequencyFitResult> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let p0 = self.encode(&self.template);
        let mut runs = vec![self.solve(max_iters)];
        for _ in 0..extra_starts {
            let p: Vec<f64> = p0.iter().map(|v| v + rng.random_range(-0.5..0.5)).collect();
            runs.push(self.clone().with_start(self.decode(&p)).solve(max_iters));
        }
        runs.sort_by(|a, b| a.psi_obj.total_cmp(&b.psi_obj));
        runs
    }

    /// Runs the fit from the template layout.
    pub fn solve(&self, max_iters: u64) -> FrequencyFitResult {
        let p0 = self.encode(&self.template);
        let observed = std::sync::Arc::new(std::sync::Mutex::new(vec![half_norm2(
            &self.residuals(&p0),
        )]));
        // two phases: a coarse truncation (1e-9) that ignores the directions only the two
        // rigid-body-dominated low modes feel, then a polish with the fine one (1e-14)
        let mut param = p0.clone();
        let (mut iterations, mut residual_evaluations, mut jacobian_evaluations) = (0, 0, 0);
        let mut termination = String::new();
        let mut converged = false;
        for (phase, cut) in [(1, 1e-9), (2, 1e-14)] {
            // the fit's own settings: a zero-residual problem (stall 1e-14, cost 1e-30)
            let solver = MinNormLevenbergMarquardt::new(LmSettings {
                initial_damping: 1e-3,
                strategy: DampingStrategy::Fixed,
                cost_tolerance: 1e-30,
                stall_tolerance: 1e-14,
                svd_cut: cut,
                optimality_tolerance: 1e-4,
                gain_tolerance: None,
                // its residuals and Jacobian are computed apart (no cache)
                sensitive_trials: false,
            });
            let res = Executor::new(self.clone(), solver)
                .configure(|s| {
                    s.param(param.clone())
                        .max_iters(max_iters.saturating_sub(iterations).max(1))
                        .counting(true)
                })
                .add_observer(
                    HistoryObserver(observed.clone()),
                    argmin::core::observers::ObserverMode::Always,
                )
                .run();
            match res {
                Ok(res) => {
                    let st = res.state();
                    let counts = st.get_func_counts();
                    let status = st.get_termination_status().clone();
                    converged = matches!(
                        status,
                        TerminationStatus::Terminated(TerminationReason::SolverConverged)
                            | TerminationStatus::Terminated(TerminationReason::TargetCostReached)
                    );
                    if let Some(best) = st.get_best_param() {
                        param = best.clone();
                    }
                    iterations += st.get_iter();
                    residual_evaluations += counts.get("operator_count").copied().unwrap_or(0);
                    jacobian_evaluations += counts.get("jacobian_count").copied().unwrap_or(0);
                    termination = format!("phase {phase}: {status}");
                }
                Err(e) => {
                    termination = format!("phase {phase}: solver error: {e}");
                    converged = false;
                    break;
                }
            }
        }
        let chain = self.decode(&param);
        let lambdas = chain
            .eigen()
            .map(|e| e.lambdas)
            .unwrap_or_else(|_| vec![f64::NAN; self.n()]);
        let max_rel_freq_err = (1..self.n())
            .map(|j| ((lambdas[j] - self.targets[j]) / self.targets[j]).abs())
            .fold(0.0, f64::max);
        let psi = self.psi_obj(&chain);
        let history = observed.lock().map(|h| h.clone()).unwrap_or_default();
        FrequencyFitResult {
            psi_obj: psi,
            lambdas,
            max_rel_freq_err,
            chain,
            iterations,
            residual_evaluations,
            jacobian_evaluations,
            termination,
            converged,
            history,
        }
    }
}

impl Operator for FrequencyFit {
    type Param = Vec<f64>;
    type Output = Vec<f64>;
    fn apply(&self, p: &Vec<f64>) -> Result<Vec<f64>, ArgminError> {
        Ok(self.residuals(p))
    }
}

impl Jacobian for FrequencyFit {
    type Param = Vec<f64>;
    type Jacobian = Vec<Vec<f64>>;
    fn jacobian(&self, p: &Vec<f64>) -> Result<Vec<Vec<f64>>, ArgminError> {
        self.jacobian_of(p)
            .map_err(|e| ArgminError::msg(e.to_string()))
    }
}

#[derive(Clone)]
struct HistoryObserver(std::sync::Arc<std::sync::Mutex<Vec<f64>>>);

impl<I: State<Float = f64>> argmin::core::observers::Observe<I> for HistoryObserver {
    fn observe_iter(&mut self, state: &I, _kv: &KV) -> Result<(), ArgminError> {
        if let Ok(mut h) = self.0.lock() {
            h.push(state.get_cost());
        }
        Ok(())
    }
}

fn half_norm2(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}
