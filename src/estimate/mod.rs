//! Inverse problem I: estimate bench parameters (R, k_t, k_e, friction levels, C_m, D) from
//! motor-side signals (armature current, drive speed) by output-error least squares.
//!
//! ```text
//! min_θ ½ Σ_c Σ_t ((ŷ_c(t; p(θ)) − y_c(t)) / σ_c)²,   p_k = p0_k exp(θ_k), clipped to bounds
//! ```
//! ŷ comes from the forward operator (lumped chain or modal) with exact forward sensitivities
//! (diffsol `bdf_sens`), so the Jacobian of the residuals is exact. The solver is the
//! minimum-norm Levenberg–Marquardt already used for the frequency fit (an argmin `Solver`):
//! Gauss–Newton is the natural method for a least-squares misfit with exact sensitivities, the
//! damping handles the strong nonlinearity of the friction law, and the minimum-norm step
//! leaves a direction the data cannot see untouched instead of running off along it. The start
//! comes from a convex equation-error estimate ([`equation_error`], clarabel).
//!
//! Uncertainty ([`uncertainty`]): the Gauss–Newton covariance with the nominal σ, and the honest
//! one that the tables report — a Newey–West (HAC) sandwich on the residuals. When the estimation
//! model is coarser than the truth the residuals are dominated by smooth model error, strongly
//! correlated in time; the sandwich measures their actual size and correlation instead of
//! assuming white noise of the nominal σ.

pub mod contact;
pub mod equation_error;
pub mod uncertainty;

use std::sync::{Arc, Mutex};

use argmin::core::{
    observers::{Observe, ObserverMode},
    Error as ArgminError, Executor, Jacobian, Operator, State, TerminationReason,
    TerminationStatus, KV,
};

use crate::coupled::parameters::BenchParameter;
use crate::coupled::CoupledBench;
use crate::lumped::fit::MinNormLevenbergMarquardt;
use crate::measurement::Measurement;
use crate::simulate::{
    simulate_with_sensitivities, Experiment, IntegrationStatus, IntegratorSettings,
};

/// One unknown with its bounds and start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unknown {
    /// Which parameter.
    pub parameter: BenchParameter,
    /// Start value (SI).
    pub initial: f64,
    /// Lower bound (> 0).
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
}

/// Noise standard deviations per channel (the misfit weights).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseLevels {
    /// σ of the current [A].
    pub current_a: f64,
    /// σ of the drive speed [rad/s].
    pub drive_speed_rad_s: f64,
}

/// Which channels enter the misfit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// Armature current.
    Current,
    /// Drive speed.
    DriveSpeed,
}

impl Channel {
    /// Column name.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Current => "current_a",
            Self::DriveSpeed => "drive_speed_rad_s",
        }
    }
}

/// The output-error problem: model template, experiment on the measurement's time base, data.
#[derive(Clone)]
pub struct OutputErrorProblem {
    /// The forward model at the fixed parameters (the unknowns are overwritten).
    pub model: CoupledBench,
    /// The experiment (its output times are the measurement's).
    pub experiment: Experiment,
    /// The data.
    pub measurement: Arc<Measurement>,
    /// The unknowns.
    pub unknowns: Vec<Unknown>,
    /// Weights.
    pub noise: NoiseLevels,
    /// Integrator settings.
    pub settings: IntegratorSettings,
    /// Channels used (those present in the measurement).
    pub channels: Vec<Channel>,
    cache: Arc<Mutex<Option<(Vec<f64>, Vec<f64>, Vec<Vec<f64>>)>>>,
    forward_solves: Arc<Mutex<usize>>,
    plain_solves: Arc<Mutex<usize>>,
}

/// The predicted channels and their sensitivities at one parameter vector.
pub struct Prediction {
    /// Predicted signals per channel.
    pub signals: Vec<Vec<f64>>,
    /// ∂signal/∂p_k per channel, per unknown (SI parameter units).
    pub sensitivities: Vec<Vec<Vec<f64>>>,
    /// Integration status.
    pub status: IntegrationStatus,
}

impl OutputErrorProblem {
    /// Builds the problem; the experiment's output times become the measurement's times.
    pub fn new(
        model: CoupledBench,
        mut experiment: Experiment,
        measurement: Measurement,
        unknowns: Vec<Unknown>,
        noise: NoiseLevels,
        settings: IntegratorSettings,
    ) -> Self {
        experiment.output_times_s = Some(measurement.time_s.clone());
        let mut channels = Vec::new();
        if measurement.current_a.is_some() {
            channels.push(Channel::Current);
        }
        if measurement.drive_speed_rad_s.is_some() {
            channels.push(Channel::DriveSpeed);
        }
        Self {
            model,
            experiment,
            measurement: Arc::new(measurement),
            unknowns,
            noise,
            settings,
            channels,
            cache: Arc::new(Mutex::new(None)),
            forward_solves: Arc::new(Mutex::new(0)),
            plain_solves: Arc::new(Mutex::new(0)),
        }
    }

    /// The same problem on another forward model, with its own (empty) caches and counters.
    pub fn with_model(&self, model: CoupledBench) -> Self {
        Self {
            model,
            cache: Arc::new(Mutex::new(None)),
            forward_solves: Arc::new(Mutex::new(0)),
            plain_solves: Arc::new(Mutex::new(0)),
            ..self.clone()
        }
    }

    /// The same problem with other unknowns, with its own (empty) caches and counters.
    pub fn with_unknowns(&self, unknowns: Vec<Unknown>) -> Self {
        Self {
            unknowns,
            ..self.with_model(self.model.clone())
        }
    }

    /// Forward solves (with sensitivities) so far.
    pub fn forward_solves(&self) -> usize {
        self.forward_solves.lock().map(|g| *g).unwrap_or(0)
    }

    /// θ → p (clipped to the bounds).
    pub fn decode(&self, theta: &[f64]) -> Vec<f64> {
        self.unknowns
            .iter()
            .zip(theta)
            .map(|(u, t)| (u.initial * t.exp()).clamp(u.lower, u.upper))
            .collect()
    }

    /// p → θ.
    pub fn encode(&self, p: &[f64]) -> Vec<f64> {
        self.unknowns
            .iter()
            .zip(p)
            .map(|(u, v)| (v / u.initial).ln())
            .collect()
    }

    /// The model with parameters p.
    pub fn model_at(&self, p: &[f64]) -> CoupledBench {
        let mut m = self.model.clone();
        for (u, v) in self.unknowns.iter().zip(p) {
            u.parameter.set(&mut m, *v);
        }
        m
    }

    /// The measured values of a channel (empty if it is not in the measurement).
    pub fn measured(&self, c: Channel) -> &[f64] {
        match c {
            Channel::Current => self.measurement.current_a.as_deref().unwrap_or(&[]),
            Channel::DriveSpeed => self.measurement.drive_speed_rad_s.as_deref().unwrap_or(&[]),
        }
    }

    /// σ of a channel.
    pub fn sigma(&self, c: Channel) -> f64 {
        match c {
            Channel::Current => self.noise.current_a,
            Channel::DriveSpeed => self.noise.drive_speed_rad_s,
        }
    }

    /// Predicted channels and sensitivities at p (one forward solve with sensitivities).
    pub fn predict(&self, p: &[f64]) -> Prediction {
        if let Ok(mut g) = self.forward_solves.lock() {
            *g += 1;
        }
        let model = self.model_at(p);
        let params: Vec<BenchParameter> = self.unknowns.iter().map(|u| u.parameter).collect();
        let st = simulate_with_sensitivities(&model, &self.experiment, &params, self.settings);
        let n = model.n_coordinates();
        let ic = model.current_index();
        let m = self.measurement.len();
        let complete = st.trajectory.times_s.len() == m;
        let mut signals = Vec::new();
        let mut sens = Vec::new();
        for c in &self.channels {
            let value = |y: &[f64]| match c {
                Channel::Current => y[ic],
                Channel::DriveSpeed => model.drive.dot(&y[n..2 * n]),
            };
            let mut sig: Vec<f64> = st.trajectory.states.iter().map(|y| value(y)).collect();
            sig.resize(m, f64::NAN);
            signals.push(sig);
            let per_param: Vec<Vec<f64>> = (0..params.len())
                .map(|q| {
                    let mut v: Vec<f64> = st.sensitivities.iter().map(|s| value(&s[q])).collect();
                    v.resize(m, f64::NAN);
                    v
                })
                .collect();
            sens.push(per_param);
        }
        let status = if complete {
            st.trajectory.status
        } else {
            match st.trajectory.status {
                IntegrationStatus::Completed => IntegrationStatus::Failed {
                    time_s: *st.trajectory.times_s.last().unwrap_or(&0.0),
                    reason: "fewer samples than the measurement".into(),
                },
                s => s,
            }
        };
        Prediction {
            signals,
            sensitivities: sens,
            status,
        }
    }

    /// Whitened residuals r = (ŷ − y)/σ at θ from a plain forward solve (no sensitivities).
    pub fn residuals(&self, theta: &[f64]) -> Vec<f64> {
        if let Ok(g) = self.cache.lock() {
            if let Some((t, r, _)) = g.as_ref() {
                if t == theta {
                    return r.clone();
                }
            }
        }
        if let Ok(mut g) = self.plain_solves.lock() {
            *g += 1;
        }
        let model = self.model_at(&self.decode(theta));
        let traj = crate::simulate::simulate(&model, &self.experiment, self.settings);
        let n = model.n_coordinates();
        let ic = model.current_index();
        let mut r = Vec::new();
        for c in &self.channels {
            let s = self.sigma(*c);
            for (k, y) in self.measured(*c).iter().enumerate() {
                let v = traj.states.get(k).map(|st| match c {
                    Channel::Current => st[ic],
                    Channel::DriveSpeed => model.drive.dot(&st[n..2 * n]),
                });
                r.push(match v {
                    Some(v) if v.is_finite() => (v - y) / s,
                    _ => 1e6,
                });
            }
        }
        r
    }

    /// Plain forward solves (trial steps) so far.
    pub fn plain_solves(&self) -> usize {
        self.plain_solves.lock().map(|g| *g).unwrap_or(0)
    }

    /// Whitened residuals r = (ŷ − y)/σ (channels concatenated) and ∂r/∂θ at θ.
    pub fn residuals_and_jacobian(&self, theta: &[f64]) -> (Vec<f64>, Vec<Vec<f64>>) {
        if let Ok(g) = self.cache.lock() {
            if let Some((t, r, j)) = g.as_ref() {
                if t == theta {
                    return (r.clone(), j.clone());
                }
            }
        }
        let p = self.decode(theta);
        let pred = self.predict(&p);
        let mut r = Vec::new();
        let mut jac = Vec::new();
        for (ci, c) in self.channels.iter().enumerate() {
            let s = self.sigma(*c);
            for (k, y) in self.measured(*c).iter().enumerate() {
                let v = pred.signals[ci][k];
                // a failed solve gives a huge, finite misfit so that the step is rejected
                r.push(if v.is_finite() { (v - y) / s } else { 1e6 });
                jac.push(
                    (0..self.unknowns.len())
                        .map(|q| {
                            let d = pred.sensitivities[ci][q][k];
                            // ∂r/∂θ_q = ∂ŷ/∂p_q · p_q / σ (zero when clipped at a bound)
                            let u = &self.unknowns[q];
                            let at_bound = p[q] <= u.lower || p[q] >= u.upper;
                            if d.is_finite() && !at_bound {
                                d * p[q] / s
                            } else {
                                0.0
                            }
                        })
                        .collect(),
                );
            }
        }
        if let Ok(mut g) = self.cache.lock() {
            *g = Some((theta.to_vec(), r.clone(), jac.clone()));
        }
        (r, jac)
    }
}

impl Operator for OutputErrorProblem {
    type Param = Vec<f64>;
    type Output = Vec<f64>;
    /// Residuals only: a trial step needs no sensitivities (one plain forward solve).
    fn apply(&self, theta: &Vec<f64>) -> Result<Vec<f64>, ArgminError> {
        Ok(self.residuals(theta))
    }
}

impl Jacobian for OutputErrorProblem {
    type Param = Vec<f64>;
    type Jacobian = Vec<Vec<f64>>;
    fn jacobian(&self, theta: &Vec<f64>) -> Result<Vec<Vec<f64>>, ArgminError> {
        Ok(self.residuals_and_jacobian(theta).1)
    }
}

/// One iterate of the output-error fit.
#[derive(Debug, Clone, PartialEq)]
pub struct Iterate {
    /// Iteration number (0 = start).
    pub iteration: u64,
    /// ½‖r‖².
    pub cost: f64,
    /// ‖Jᵀr‖ in θ.
    pub gradient_norm: f64,
    /// Parameters (SI).
    pub parameters: Vec<f64>,
}

/// Result of the output-error fit.
#[derive(Debug, Clone)]
pub struct OutputErrorResult {
    /// Estimates (SI), in the order of the unknowns.
    pub estimate: Vec<f64>,
    /// ½‖r‖² at the estimate.
    pub cost: f64,
    /// Iterates.
    pub iterations: Vec<Iterate>,
    /// argmin's termination.
    pub termination: String,
    /// Whether it converged.
    pub converged: bool,
    /// Forward solves with sensitivities (Jacobians).
    pub forward_solves: usize,
    /// Plain forward solves (trial steps).
    pub plain_solves: usize,
}

struct IterateObserver {
    problem: OutputErrorProblem,
    out: Arc<Mutex<Vec<Iterate>>>,
}

impl<I: State<Float = f64, Param = Vec<f64>>> Observe<I> for IterateObserver {
    fn observe_iter(&mut self, state: &I, _kv: &KV) -> Result<(), ArgminError> {
        if let Some(theta) = state.get_param() {
            let (r, j) = self.problem.residuals_and_jacobian(theta);
            let g = gradient_norm(&r, &j);
            if let Ok(mut h) = self.out.lock() {
                h.push(Iterate {
                    iteration: state.get_iter(),
                    cost: state.get_cost(),
                    gradient_norm: g,
                    parameters: self.problem.decode(theta),
                });
            }
        }
        Ok(())
    }
}

fn gradient_norm(r: &[f64], j: &[Vec<f64>]) -> f64 {
    let n = j.first().map(|row| row.len()).unwrap_or(0);
    (0..n)
        .map(|q| {
            j.iter()
                .zip(r)
                .map(|(row, ri)| row[q] * ri)
                .sum::<f64>()
                .powi(2)
        })
        .sum::<f64>()
        .sqrt()
}

/// Runs Levenberg–Marquardt from `start` (SI values) for at most `max_iters` iterations.
pub fn fit_output_error(
    problem: &OutputErrorProblem,
    start: &[f64],
    max_iters: u64,
) -> OutputErrorResult {
    let theta0 = problem.encode(start);
    let (r0, j0) = problem.residuals_and_jacobian(&theta0);
    let history = Arc::new(Mutex::new(vec![Iterate {
        iteration: 0,
        cost: 0.5 * r0.iter().map(|v| v * v).sum::<f64>(),
        gradient_norm: gradient_norm(&r0, &j0),
        parameters: start.to_vec(),
    }]));
    let solver = MinNormLevenbergMarquardt::new(1e-2, 1e-6, 1e-10);
    let observer = IterateObserver {
        problem: problem.clone(),
        out: history.clone(),
    };
    let run = Executor::new(problem.clone(), solver)
        .configure(|s| s.param(theta0.clone()).max_iters(max_iters))
        .add_observer(observer, ObserverMode::Always)
        .run();
    let (theta, termination, converged) = match run {
        Ok(res) => {
            let st = res.state();
            let status = st.get_termination_status().clone();
            let converged = matches!(
                status,
                TerminationStatus::Terminated(TerminationReason::SolverConverged)
            );
            (
                st.get_best_param().cloned().unwrap_or(theta0),
                status.to_string(),
                converged,
            )
        }
        Err(e) => (theta0, format!("solver error: {e}"), false),
    };
    let (r, jac) = problem.residuals_and_jacobian(&theta);
    // with noisy data "no damped step decreases the cost" at a point where even the full
    // Gauss–Newton step would gain less than 0.01 in ½χ² (whitened residuals: noise units) is
    // a converged fit — the rest is below what the data can tell apart
    let (termination, converged) = if !converged && termination.contains("no decrease") {
        let gain = gauss_newton_gain(&r, &jac);
        if gain < 0.01 {
            (
                format!("{termination}; converged: the Gauss-Newton step would gain {gain:.1e} in 1/2 chi2"),
                true,
            )
        } else {
            (termination, false)
        }
    } else {
        (termination, converged)
    };
    let iterations = history.lock().map(|h| h.clone()).unwrap_or_default();
    OutputErrorResult {
        estimate: problem.decode(&theta),
        cost: 0.5 * r.iter().map(|v| v * v).sum::<f64>(),
        iterations,
        termination,
        converged,
        forward_solves: problem.forward_solves(),
        plain_solves: problem.plain_solves(),
    }
}

/// The decrease of ½‖r‖² that the full Gauss–Newton step would give: ½ gᵀ(JᵀJ)⁺g with
/// g = Jᵀr (pseudo-inverse: directions with eigenvalue below 1e-12 λ_max left out).
pub fn gauss_newton_gain(r: &[f64], jac: &[Vec<f64>]) -> f64 {
    let p = jac.first().map_or(0, |row| row.len());
    if p == 0 {
        return 0.0;
    }
    let h = faer::Mat::from_fn(p, p, |a, b| {
        jac.iter().map(|row| row[a] * row[b]).sum::<f64>()
    });
    let g: Vec<f64> = (0..p)
        .map(|a| jac.iter().zip(r).map(|(row, v)| row[a] * v).sum())
        .collect();
    let Ok(eig) = h.self_adjoint_eigen(faer::Side::Lower) else {
        return f64::INFINITY;
    };
    let (vals, vecs) = (eig.S().column_vector(), eig.U());
    let lmax = (0..p).map(|i| vals[i]).fold(0.0, f64::max);
    (0..p)
        .filter(|&i| vals[i] > 1e-12 * lmax)
        .map(|i| {
            let proj: f64 = (0..p).map(|a| vecs[(a, i)] * g[a]).sum();
            0.5 * proj * proj / vals[i]
        })
        .sum()
}
