//! The output-error least-squares problem on any [`ForwardOperator`]:
//!
//! ```text
//! r_{c,k}(θ) = (ŷ_c(t_k; p(θ)) − y_c(t_k)) / σ_c,     p_q = p0_q exp(θ_q), clipped to [lower, upper]
//! ∂r_{c,k}/∂θ_q = ∂ŷ_c(t_k)/∂p_q · p_q / σ_c          (0 where p_q sits at a bound)
//! ```
//! Residuals of a trial step come from a plain forward solve; the Jacobian from a solve with
//! sensitivities (cached with its residuals, so the optimizer and its observer share it). A
//! forward solve that fails is counted ([`SolveCounts::failed_solves`]) and gives non-finite
//! residuals, which the optimizer rejects as a step; it is never a silent constant.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use argmin::core::{Error as ArgminError, Jacobian, Operator};

use crate::forward::{ForwardFailure, ForwardOperator, SensitivePrediction, Unknown};
use crate::measurement::MeasuredData;

/// Work of the forward solves of a problem (or of a whole pipeline).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SolveCounts {
    /// Plain forward solves (trial steps, residuals only).
    pub plain_solves: u64,
    /// Forward solves with sensitivities (Jacobians).
    pub sensitivity_solves: u64,
    /// Solves of either kind that did not reach the end of the record.
    pub failed_solves: u64,
    /// Wall time in plain solves [s] (summed over threads).
    pub plain_seconds: f64,
    /// Wall time in sensitivity solves [s] (summed over threads).
    pub sensitivity_seconds: f64,
}

impl SolveCounts {
    /// Every solve.
    pub fn total_solves(&self) -> u64 {
        self.plain_solves + self.sensitivity_solves
    }

    /// Mean wall time of a plain solve [s] (NaN without any).
    pub fn seconds_per_plain_solve(&self) -> f64 {
        self.plain_seconds / self.plain_solves as f64
    }

    /// Mean wall time of a solve with sensitivities [s] (NaN without any).
    pub fn seconds_per_sensitivity_solve(&self) -> f64 {
        self.sensitivity_seconds / self.sensitivity_solves as f64
    }

    /// Adds another count.
    pub fn add(&mut self, o: &SolveCounts) {
        self.plain_solves += o.plain_solves;
        self.sensitivity_solves += o.sensitivity_solves;
        self.failed_solves += o.failed_solves;
        self.plain_seconds += o.plain_seconds;
        self.sensitivity_seconds += o.sensitivity_seconds;
    }
}

/// Thread-safe counters behind [`SolveCounts`].
#[derive(Debug, Default)]
pub struct SolveCounters {
    plain: AtomicU64,
    sensitivity: AtomicU64,
    failed: AtomicU64,
    plain_ns: AtomicU64,
    sensitivity_ns: AtomicU64,
}

impl SolveCounters {
    fn record(&self, with_sensitivities: bool, started: Instant, failed: bool) {
        let ns = started.elapsed().as_nanos() as u64;
        if with_sensitivities {
            self.sensitivity.fetch_add(1, Ordering::Relaxed);
            self.sensitivity_ns.fetch_add(ns, Ordering::Relaxed);
        } else {
            self.plain.fetch_add(1, Ordering::Relaxed);
            self.plain_ns.fetch_add(ns, Ordering::Relaxed);
        }
        if failed {
            self.failed.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// The counts so far.
    pub fn snapshot(&self) -> SolveCounts {
        SolveCounts {
            plain_solves: self.plain.load(Ordering::Relaxed),
            sensitivity_solves: self.sensitivity.load(Ordering::Relaxed),
            failed_solves: self.failed.load(Ordering::Relaxed),
            plain_seconds: self.plain_ns.load(Ordering::Relaxed) as f64 * 1e-9,
            sensitivity_seconds: self.sensitivity_ns.load(Ordering::Relaxed) as f64 * 1e-9,
        }
    }
}

type Cached = (Vec<f64>, Vec<f64>, Vec<Vec<f64>>);

/// How many sensitivity solves the cache keeps (the most recent first): two, so that an
/// optimizer's accepted point survives the sensitivity solve of a rejected trial step after it
/// (the estimate's residuals and Jacobian are then found, not solved again).
const CACHED_POINTS: usize = 2;

/// The output-error problem (see the module docs).
#[derive(Clone)]
pub struct OutputErrorProblem<O: ForwardOperator> {
    /// The operator at the fixed parameters (the unknowns are overwritten at each θ).
    pub operator: O,
    /// The data, on the operator's sample times.
    pub data: Arc<MeasuredData>,
    /// The unknowns.
    pub unknowns: Vec<Unknown<O::Parameter>>,
    own: Arc<SolveCounters>,
    shared: Arc<SolveCounters>,
    cache: Arc<Mutex<Vec<Cached>>>,
}

impl<O: ForwardOperator> OutputErrorProblem<O> {
    /// The problem; the operator's sample times become the data's.
    pub fn new(mut operator: O, data: MeasuredData, unknowns: Vec<Unknown<O::Parameter>>) -> Self {
        operator.set_sample_times_s(data.time_s.clone());
        Self {
            operator,
            data: Arc::new(data),
            unknowns,
            own: Arc::default(),
            shared: Arc::default(),
            cache: Arc::default(),
        }
    }

    /// The same data and unknowns on another operator (sampled at the data's times): its own
    /// cache and counters; its solves still add to the pipeline counters of this one.
    pub fn with_operator(&self, mut operator: O) -> Self {
        operator.set_sample_times_s(self.data.time_s.clone());
        Self {
            operator,
            data: self.data.clone(),
            unknowns: self.unknowns.clone(),
            own: Arc::default(),
            shared: self.shared.clone(),
            cache: Arc::default(),
        }
    }

    /// The same problem with other unknowns (own cache and counters, shared pipeline counters).
    pub fn with_unknowns(&self, unknowns: Vec<Unknown<O::Parameter>>) -> Self {
        Self {
            unknowns,
            ..self.with_operator(self.operator.clone())
        }
    }

    /// The same problem on other data (own cache and counters, shared pipeline counters).
    pub fn with_data(&self, data: MeasuredData) -> Self {
        let mut p = self.with_operator(self.operator.clone());
        p.operator.set_sample_times_s(data.time_s.clone());
        p.data = Arc::new(data);
        p
    }

    /// This problem's solves so far.
    pub fn counts(&self) -> SolveCounts {
        self.own.snapshot()
    }

    /// The solves of this problem and of every problem derived from it.
    pub fn pipeline_counts(&self) -> SolveCounts {
        self.shared.snapshot()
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

    /// The operator with the unknowns at p.
    pub fn operator_at(&self, p: &[f64]) -> O {
        let mut op = self.operator.clone();
        for (u, v) in self.unknowns.iter().zip(p) {
            op.set_value(u.parameter, *v);
        }
        op
    }

    fn record(&self, with_sensitivities: bool, started: Instant, failed: bool) {
        self.own.record(with_sensitivities, started, failed);
        self.shared.record(with_sensitivities, started, failed);
    }

    /// Predicted channels and their sensitivities to the unknowns at p (SI).
    pub fn predict(&self, p: &[f64]) -> Result<SensitivePrediction, ForwardFailure> {
        let started = Instant::now();
        let op = self.operator_at(p);
        let wrt: Vec<O::Parameter> = self.unknowns.iter().map(|u| u.parameter).collect();
        let out = op.predict_with_sensitivities(&self.data.channel_list(), &wrt);
        self.record(true, started, out.is_err());
        out
    }

    /// Predicted channels and their sensitivities to any parameters `wrt` of the operator as it
    /// is (the unknowns not applied; one counted solve).
    pub fn predict_wrt(&self, wrt: &[O::Parameter]) -> Result<SensitivePrediction, ForwardFailure> {
        let started = Instant::now();
        let out = self
            .operator
            .predict_with_sensitivities(&self.data.channel_list(), wrt);
        self.record(true, started, out.is_err());
        out
    }

    /// Predicted channels at p (one plain solve).
    pub fn predict_plain(&self, p: &[f64]) -> Result<Vec<Vec<f64>>, ForwardFailure> {
        let started = Instant::now();
        let out = self
            .operator_at(p)
            .predict(&self.data.channel_list())
            .map(|pr| pr.signals);
        self.record(false, started, out.is_err());
        out
    }

    /// Whitened residuals from predicted signals.
    /// Whitened residuals (data − signals)/σ, channel after channel.
    pub fn whiten(&self, signals: &[Vec<f64>]) -> Vec<f64> {
        let mut r = Vec::with_capacity(self.data.residual_count());
        for (ch, sig) in self.data.channels.iter().zip(signals) {
            for (y, v) in ch.values.iter().zip(sig) {
                r.push((v - y) / ch.sigma);
            }
        }
        r
    }

    /// Whitened residuals r(θ) (channels concatenated); NaN everywhere if the solve failed.
    pub fn residuals(&self, theta: &[f64]) -> Vec<f64> {
        if let Ok(g) = self.cache.lock() {
            if let Some((_, r, _)) = g.iter().find(|(t, _, _)| t == theta) {
                return r.clone();
            }
        }
        match self.predict_plain(&self.decode(theta)) {
            Ok(signals) => self.whiten(&signals),
            Err(_) => vec![f64::NAN; self.data.residual_count()],
        }
    }

    /// Whitened residuals and ∂r/∂θ (rows: residuals) at θ, or why the solve failed.
    pub fn residuals_and_jacobian(
        &self,
        theta: &[f64],
    ) -> Result<(Vec<f64>, Vec<Vec<f64>>), ForwardFailure> {
        if let Ok(g) = self.cache.lock() {
            if let Some((_, r, j)) = g.iter().find(|(t, _, _)| t == theta) {
                return Ok((r.clone(), j.clone()));
            }
        }
        let p = self.decode(theta);
        let pred = self.predict(&p)?;
        let r = self.whiten(&pred.signals);
        let mut jac = Vec::with_capacity(r.len());
        for (ci, ch) in self.data.channels.iter().enumerate() {
            for k in 0..ch.values.len() {
                jac.push(
                    (0..self.unknowns.len())
                        .map(|q| {
                            let d = pred.sensitivities[ci][q][k];
                            let u = &self.unknowns[q];
                            let at_bound = p[q] <= u.lower || p[q] >= u.upper;
                            if d.is_finite() && !at_bound {
                                d * p[q] / ch.sigma
                            } else {
                                0.0
                            }
                        })
                        .collect(),
                );
            }
        }
        if let Ok(mut g) = self.cache.lock() {
            g.insert(0, (theta.to_vec(), r.clone(), jac.clone()));
            g.truncate(CACHED_POINTS);
        }
        Ok((r, jac))
    }
}

impl<O: ForwardOperator> Operator for OutputErrorProblem<O> {
    type Param = Vec<f64>;
    type Output = Vec<f64>;
    /// Residuals only: a trial step needs no sensitivities (one plain forward solve).
    fn apply(&self, theta: &Vec<f64>) -> Result<Vec<f64>, ArgminError> {
        Ok(self.residuals(theta))
    }
}

impl<O: ForwardOperator> Jacobian for OutputErrorProblem<O> {
    type Param = Vec<f64>;
    type Jacobian = Vec<Vec<f64>>;
    fn jacobian(&self, theta: &Vec<f64>) -> Result<Vec<Vec<f64>>, ArgminError> {
        self.residuals_and_jacobian(theta)
            .map(|(_, j)| j)
            .map_err(|e| ArgminError::msg(e.to_string()))
    }
}
