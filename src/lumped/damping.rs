//! Damping fit of the lumped chain to the continuous model (paper §2.2.4, Eq. 29–30, Table 5).
//!
//! Both models are linear and driven by the approximate impulse of Eq. 29 on J2: a torque
//! F = 1/ε* N·m for 0 ≤ t* ≤ ε* (ε* = 0.001, ERRATA 11), i.e. an angular impulse of T N·m·s —
//! the magnitude the paper leaves unstated, so every Φ reported here says it. The continuous
//! target (Eq. 23) carries the distributed damping D; the lumped chain (Eq. 26) carries dampers
//! c_j between its nodes. Both carry the reflected motor damping n_R²C_m at the drive (Eq. 11,
//! added to the continuous model as a concentrated damper at x = 0 so the two are comparable).
//!
//! The responses are computed exactly on the sample grid: the linear system ẋ = A x + b u is
//! propagated with the matrix exponential e^{AΔt} (scaling and squaring), and the sensitivity
//! of the lumped response to each c_k comes from the exponential of the block matrix
//! [[A, 0], [∂A/∂c_k, A]] (Van Loan), so the gradient of Φ_obj is exact up to the quadrature.
//!
//! Φ_obj (Eq. 30) = (1/3) Σ_{rotors} √((1/P) ∫_0^P (θ_lumped − θ_continuous)² dt) [rad]
//! (the ratio ∫/P is the same in t and t*).

use argmin::core::{CostFunction, Executor, Gradient, State};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use faer::Mat;

use super::LumpedChain;
use crate::continuous::ModeSet;
use crate::error::NumericalError;

/// The impulse experiment of Eq. 29–30 in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpulseExperiment {
    /// Where the impulse acts [m] (J2).
    pub position_m: f64,
    /// Pulse duration ε = ε*T [s].
    pub duration_s: f64,
    /// Pulse torque 1/ε* [N·m].
    pub torque_n_m: f64,
    /// Record length P [s].
    pub record_s: f64,
    /// Sample step [s].
    pub sample_step_s: f64,
}

impl ImpulseExperiment {
    /// Eq. 29 with ε* and a record P sampled every `sample_step_s`, at x = `position_m`.
    pub fn paper(
        time_scale_s: f64,
        position_m: f64,
        epsilon_star: f64,
        record_s: f64,
        sample_step_s: f64,
    ) -> Self {
        Self {
            position_m,
            duration_s: epsilon_star * time_scale_s,
            torque_n_m: 1.0 / epsilon_star,
            record_s,
            sample_step_s,
        }
    }

    /// Angular impulse F·ε [N·m·s].
    pub fn angular_impulse_n_m_s(&self) -> f64 {
        self.torque_n_m * self.duration_s
    }

    fn samples(&self) -> usize {
        (self.record_s / self.sample_step_s).round() as usize + 1
    }

    /// Sample times [s]: the end of the pulse, then every step.
    pub fn times_s(&self) -> Vec<f64> {
        (0..self.samples())
            .map(|k| self.duration_s + k as f64 * self.sample_step_s)
            .collect()
    }
}

/// A first-order linear system ẋ = A x + b u with outputs y = C x.
#[derive(Debug, Clone)]
pub struct LinearSystem {
    /// A (n×n).
    pub a: Mat<f64>,
    /// b (n).
    pub b: Vec<f64>,
    /// C (outputs × n).
    pub c: Mat<f64>,
}

/// e^{A} by scaling and squaring with a degree-18 Taylor polynomial (‖A/2^s‖₁ ≤ 0.5).
pub fn expm(a: &Mat<f64>) -> Mat<f64> {
    let n = a.nrows();
    let norm = (0..n)
        .map(|j| (0..n).map(|i| a[(i, j)].abs()).sum::<f64>())
        .fold(0.0, f64::max);
    if !norm.is_finite() {
        // a non-finite system (e.g. a line search probing an absurd damper) has no exponential
        return Mat::from_fn(n, n, |_, _| f64::NAN);
    }
    let s = if norm > 0.5 {
        ((norm / 0.5).log2().ceil() as i32).min(1100)
    } else {
        0
    };
    let scale = 0.5f64.powi(s);
    let a_s = Mat::from_fn(n, n, |i, j| a[(i, j)] * scale);
    let mut result = Mat::<f64>::identity(n, n);
    let mut term = Mat::<f64>::identity(n, n);
    for k in 1..=18 {
        term = &term * &a_s;
        term = Mat::from_fn(n, n, |i, j| term[(i, j)] / k as f64);
        result = &result + &term;
    }
    for _ in 0..s {
        result = &result * &result;
    }
    result
}

impl LinearSystem {
    /// y at the experiment's sample times for the pulse input (x(0) = 0).
    pub fn impulse_response(&self, exp: &ImpulseExperiment) -> Vec<Vec<f64>> {
        let n = self.a.nrows();
        // pulse phase with the input as an extra constant state: d/dt [x; u] = [[A, b], [0, 0]]
        let aug = Mat::from_fn(n + 1, n + 1, |i, j| {
            if i < n && j < n {
                self.a[(i, j)] * exp.duration_s
            } else if i < n && j == n {
                self.b[i] * exp.duration_s
            } else {
                0.0
            }
        });
        let e_pulse = expm(&aug);
        let mut x: Vec<f64> = (0..n).map(|i| e_pulse[(i, n)] * exp.torque_n_m).collect();
        let step = expm(&Mat::from_fn(n, n, |i, j| {
            self.a[(i, j)] * exp.sample_step_s
        }));
        let outputs = self.c.nrows();
        let mut y = vec![Vec::with_capacity(exp.samples()); outputs];
        for k in 0..exp.samples() {
            if k > 0 {
                x = (0..n)
                    .map(|i| (0..n).map(|j| step[(i, j)] * x[j]).sum())
                    .collect();
            }
            for (o, yo) in y.iter_mut().enumerate() {
                yo.push((0..n).map(|j| self.c[(o, j)] * x[j]).sum());
            }
        }
        y
    }

    /// y and ∂y/∂p for a parameter p with ∂A/∂p = `da` (b and C independent of p).
    pub fn impulse_response_sensitivity(
        &self,
        da: &Mat<f64>,
        exp: &ImpulseExperiment,
    ) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let n = self.a.nrows();
        // block system for z = [x; s]: ż = [[A, 0], [∂A, A]] z + [b; 0] u
        let block = Mat::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
            (true, true) => self.a[(i, j)],
            (false, true) => da[(i - n, j)],
            (false, false) => self.a[(i - n, j - n)],
            (true, false) => 0.0,
        });
        let mut b = self.b.clone();
        b.extend(vec![0.0; n]);
        let c = Mat::from_fn(2 * self.c.nrows(), 2 * n, |o, j| {
            let r = self.c.nrows();
            match (o < r, j < n) {
                (true, true) => self.c[(o, j)],
                (false, false) => self.c[(o - r, j - n)],
                _ => 0.0,
            }
        });
        let y = LinearSystem { a: block, b, c }.impulse_response(exp);
        let r = self.c.nrows();
        (y[..r].to_vec(), y[r..].to_vec())
    }
}

/// The continuous target: modal model (Eq. 23) with distributed damping D and the reflected
/// motor damping at x = 0, outputs θ at `output_positions_m`.
pub fn continuous_system(
    modes: &ModeSet,
    distributed_damping_n_s: f64,
    motor_damping_n_m_s: f64,
    exp: &ImpulseExperiment,
    output_positions_m: &[f64],
) -> LinearSystem {
    let n = modes.len();
    let t = modes.model.shaft.time_scale_s();
    let d = modes.damping_dimensionless(distributed_damping_n_s);
    let phi0: Vec<f64> = (0..n).map(|j| modes.value_si(j, 0.0)).collect();
    let a = Mat::from_fn(2 * n, 2 * n, |i, j| {
        if i < n {
            if j == n + i {
                1.0
            } else {
                0.0
            }
        } else if j < n {
            if j == i - n {
                -(modes.modes[j].lambda / t).powi(2)
            } else {
                0.0
            }
        } else {
            -(d[(i - n, j - n)] / t + motor_damping_n_m_s * phi0[i - n] * phi0[j - n])
        }
    });
    let mut b = vec![0.0; n];
    b.extend((0..n).map(|j| modes.value_si(j, exp.position_m)));
    let c = Mat::from_fn(output_positions_m.len(), 2 * n, |o, j| {
        if j < n {
            modes.value_si(j, output_positions_m[o])
        } else {
            0.0
        }
    });
    LinearSystem { a, b, c }
}

/// The lumped chain (Eq. 26) with dampers `c` [N·m·s/rad], outputs at `output_nodes`.
pub fn lumped_system(
    chain: &LumpedChain,
    c: &[f64],
    motor_damping_n_m_s: f64,
    force_node: usize,
    output_nodes: &[usize],
) -> LinearSystem {
    let n = chain.n_dof();
    let k = chain.stiffness_matrix_si();
    let cm = chain.damping_matrix_si(c, motor_damping_n_m_s);
    let m = chain.inertias_si();
    let a = Mat::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
        (true, true) => 0.0,
        (true, false) => {
            if j - n == i {
                1.0
            } else {
                0.0
            }
        }
        (false, true) => -k[(i - n, j)] / m[i - n],
        (false, false) => -cm[(i - n, j - n)] / m[i - n],
    });
    let mut b = vec![0.0; n];
    b.extend((0..n).map(|i| if i == force_node { 1.0 / m[i] } else { 0.0 }));
    let cmat = Mat::from_fn(output_nodes.len(), 2 * n, |o, j| {
        if j == output_nodes[o] {
            1.0
        } else {
            0.0
        }
    });
    LinearSystem { a, b, c: cmat }
}

/// Φ_obj of Eq. 30 [rad] from the lumped and target outputs (trapezoid rule).
pub fn phi_obj(lumped: &[Vec<f64>], target: &[Vec<f64>], exp: &ImpulseExperiment) -> f64 {
    let per: Vec<f64> = lumped
        .iter()
        .zip(target)
        .map(|(a, b)| mean_square(a, b, exp.sample_step_s, exp.record_s).sqrt())
        .collect();
    per.iter().sum::<f64>() / per.len() as f64
}

fn mean_square(a: &[f64], b: &[f64], dt: f64, record: f64) -> f64 {
    let e: Vec<f64> = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).collect();
    let n = e.len();
    let integral = dt * (e.iter().sum::<f64>() - 0.5 * (e[0] + e[n - 1]));
    integral / record
}

/// The damping-fit problem for one chain.
#[derive(Debug, Clone)]
pub struct DampingFit {
    /// The (frequency-fitted) chain.
    pub chain: LumpedChain,
    /// Reflected motor damping n_R²C_m [N·m·s/rad] at node 1.
    pub motor_damping_n_m_s: f64,
    /// 0-based node of J2 (impulse and output).
    pub n1: usize,
    /// The experiment.
    pub experiment: ImpulseExperiment,
    /// Target θ at the three main rotors.
    pub target: Vec<Vec<f64>>,
}

impl DampingFit {
    fn outputs(&self) -> [usize; 3] {
        [0, self.n1, self.chain.n_dof() - 1]
    }

    /// Lumped θ at the three main rotors for dampers `c`.
    pub fn response(&self, c: &[f64]) -> Vec<Vec<f64>> {
        lumped_system(
            &self.chain,
            c,
            self.motor_damping_n_m_s,
            self.n1,
            &self.outputs(),
        )
        .impulse_response(&self.experiment)
    }

    /// Φ_obj(c) [rad].
    pub fn phi(&self, c: &[f64]) -> f64 {
        phi_obj(&self.response(c), &self.target, &self.experiment)
    }

    /// Φ_obj(c) and its exact gradient.
    pub fn phi_and_gradient(&self, c: &[f64]) -> (f64, Vec<f64>) {
        let n = self.chain.n_dof();
        let sys = lumped_system(
            &self.chain,
            c,
            self.motor_damping_n_m_s,
            self.n1,
            &self.outputs(),
        );
        let m = self.chain.inertias_si();
        let exp = &self.experiment;
        let y = sys.impulse_response(exp);
        let rms: Vec<f64> = y
            .iter()
            .zip(&self.target)
            .map(|(a, b)| mean_square(a, b, exp.sample_step_s, exp.record_s).sqrt())
            .collect();
        let phi = rms.iter().sum::<f64>() / 3.0;
        let grad = (0..n - 1)
            .map(|k| {
                // ∂A/∂c_k = [[0, 0], [0, −M⁻¹ (e_k − e_{k+1})(e_k − e_{k+1})ᵀ]]
                let da = Mat::from_fn(2 * n, 2 * n, |i, j| {
                    if i < n || j < n {
                        return 0.0;
                    }
                    let (r, q) = (i - n, j - n);
                    let e = |v: usize| {
                        if v == k {
                            1.0
                        } else if v == k + 1 {
                            -1.0
                        } else {
                            0.0
                        }
                    };
                    -e(r) * e(q) / m[r]
                });
                let (_, dy) = sys.impulse_response_sensitivity(&da, exp);
                (0..3)
                    .map(|o| {
                        if rms[o] == 0.0 {
                            return 0.0;
                        }
                        let prod: Vec<f64> = (0..y[o].len())
                            .map(|t| (y[o][t] - self.target[o][t]) * dy[o][t])
                            .collect();
                        let np = prod.len();
                        let integral = exp.sample_step_s
                            * (prod.iter().sum::<f64>() - 0.5 * (prod[0] + prod[np - 1]));
                        integral / exp.record_s / rms[o] / 3.0
                    })
                    .sum()
            })
            .collect();
        (phi, grad)
    }
}

/// How c is parametrised for the gradient fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DamperBounds {
    /// c free in sign (the paper's fit).
    Free,
    /// c = v² ≥ 0.
    Nonnegative,
}

struct PhiCost<'a> {
    fit: &'a DampingFit,
    bounds: DamperBounds,
    /// evaluations so far and the best (Φ, v), shared with the caller (the executor owns the
    /// problem and drops it on an error)
    log: std::sync::Arc<std::sync::Mutex<EvaluationLog>>,
    /// More–Thuente has no evaluation limit of its own
    budget: u64,
}

#[derive(Default)]
struct EvaluationLog {
    evaluations: u64,
    best: Option<(f64, Vec<f64>)>,
}

impl PhiCost<'_> {
    fn spend(&self, v: &[f64], phi: f64) -> Result<(), argmin::core::Error> {
        let mut log = self
            .log
            .lock()
            .map_err(|_| argmin::core::Error::msg("evaluation log poisoned"))?;
        log.evaluations += 1;
        let k = log.evaluations;
        if phi.is_finite() && log.best.as_ref().is_none_or(|(b, _)| phi < *b) {
            log.best = Some((phi, v.to_vec()));
        }
        if k > self.budget {
            return Err(argmin::core::Error::msg(format!(
                "evaluation budget of {} exhausted",
                self.budget
            )));
        }
        Ok(())
    }

    fn to_c(&self, v: &[f64]) -> Vec<f64> {
        match self.bounds {
            DamperBounds::Free => v.to_vec(),
            DamperBounds::Nonnegative => v.iter().map(|x| x * x).collect(),
        }
    }
}

impl CostFunction for PhiCost<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, v: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        let phi = self.fit.phi(&self.to_c(v));
        self.spend(v, phi)?;
        Ok(phi)
    }
}

impl Gradient for PhiCost<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, v: &Vec<f64>) -> Result<Vec<f64>, argmin::core::Error> {
        let (phi, g) = self.fit.phi_and_gradient(&self.to_c(v));
        self.spend(v, phi)?;
        Ok(match self.bounds {
            DamperBounds::Free => g,
            DamperBounds::Nonnegative => g.iter().zip(v).map(|(gi, vi)| 2.0 * vi * gi).collect(),
        })
    }
}

/// Result of one damping fit.
#[derive(Debug, Clone)]
pub struct DampingFitResult {
    /// Fitted dampers [N·m·s/rad].
    pub c: Vec<f64>,
    /// Φ_obj [rad].
    pub phi_obj: f64,
    /// Iterations.
    pub iterations: u64,
    /// Cost evaluations.
    pub cost_evaluations: u64,
    /// Gradient evaluations.
    pub gradient_evaluations: u64,
    /// How it stopped.
    pub termination: String,
}

impl DampingFit {
    /// Gradient fit (argmin L-BFGS with More–Thuente line search, exact gradient) from `c0`,
    /// at most `max_iters` iterations and 20 evaluations per iteration. If the budget runs out
    /// the best point evaluated is returned and the termination says so.
    pub fn fit_gradient(
        &self,
        c0: &[f64],
        bounds: DamperBounds,
        max_iters: u64,
    ) -> DampingFitResult {
        let v0: Vec<f64> = match bounds {
            DamperBounds::Free => c0.to_vec(),
            DamperBounds::Nonnegative => c0.iter().map(|c| c.max(1e-12).sqrt()).collect(),
        };
        let log = std::sync::Arc::new(std::sync::Mutex::new(EvaluationLog::default()));
        let problem = PhiCost {
            fit: self,
            bounds,
            log: log.clone(),
            budget: 20 * max_iters,
        };
        let run = LBFGS::new(MoreThuenteLineSearch::new(), 7)
            .with_tolerance_grad(1e-14)
            .and_then(|s| s.with_tolerance_cost(1e-12))
            .and_then(|solver| {
                Executor::new(problem, solver)
                    .configure(|s| s.param(v0.clone()).max_iters(max_iters).counting(true))
                    .run()
            });
        let (iterations, cost_evaluations, gradient_evaluations, termination) = match &run {
            Ok(res) => {
                let st = res.state();
                (
                    st.get_iter(),
                    st.get_func_counts().get("cost_count").copied().unwrap_or(0),
                    st.get_func_counts()
                        .get("gradient_count")
                        .copied()
                        .unwrap_or(0),
                    format!("{}", st.get_termination_status()),
                )
            }
            Err(e) => (
                0,
                log.lock().map(|l| l.evaluations).unwrap_or(0),
                0,
                format!("stopped: {e}"),
            ),
        };
        let v = log
            .lock()
            .ok()
            .and_then(|l| l.best.as_ref().map(|(_, v)| v.clone()))
            .unwrap_or(v0);
        let c = match bounds {
            DamperBounds::Free => v,
            DamperBounds::Nonnegative => v.iter().map(|x| x * x).collect(),
        };
        DampingFitResult {
            phi_obj: self.phi(&c),
            c,
            iterations,
            cost_evaluations,
            gradient_evaluations,
            termination,
        }
    }
}

/// The convex modal damping fit: segment dampers and how clarabel solved for them.
#[derive(Debug, Clone, PartialEq)]
pub struct ModalDampingFit {
    /// c_k ≥ 0 [N·m·s/rad].
    pub dampers_n_m_s: Vec<f64>,
    /// clarabel's status (`Solved` or `AlmostSolved`).
    pub status: clarabel::solver::SolverStatus,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// Convex variant (clarabel): choose c ≥ 0 so that the lumped modal damping Φᵀ C Φ matches the
/// continuous modal damping on the first N modes, each entry weighted by 1/√(d_ii d_jj):
/// a nonnegative least-squares QP (the modal damping is linear in c).
pub fn convex_modal_damping_fit(
    chain: &LumpedChain,
    modes: &ModeSet,
    distributed_damping_n_s: f64,
    motor_damping_n_m_s: f64,
) -> Result<ModalDampingFit, NumericalError> {
    use crate::numerics::qp::{solve_qp, Constraint, QpTolerances};
    let n = chain.n_dof();
    let eig = chain.eigen()?;
    let r = chain.shaft.reference_inertia_kg_m2();
    let t = chain.shaft.time_scale_s();
    // SI M-normalised lumped modes (Γ-normalised φ / √(ρJl)), signs aligned to the continuous modes
    let d = modes.damping_dimensionless(distributed_damping_n_s);
    let phi0: Vec<f64> = (0..n).map(|j| modes.value_si(j, 0.0)).collect();
    let target = |i: usize, j: usize| d[(i, j)] / t + motor_damping_n_m_s * phi0[i] * phi0[j];
    let mut phi = Mat::from_fn(n, n, |i, j| eig.modes[(i, j)] / r.sqrt());
    for j in 0..n {
        let dot: f64 = (0..n)
            .map(|i| phi[(i, j)] * modes.value_si(j, chain.x_star[i] * chain.shaft.length_m))
            .sum();
        if dot < 0.0 {
            for i in 0..n {
                phi[(i, j)] = -phi[(i, j)];
            }
        }
    }
    // rows: pairs (i ≤ j); columns: c_k; constant part from the motor damper
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut rhs: Vec<f64> = Vec::new();
    for i in 0..n {
        for j in i..n {
            let w = 1.0 / (target(i, i).abs() * target(j, j).abs()).sqrt().max(1e-300);
            let row: Vec<f64> = (0..n - 1)
                .map(|k| w * (phi[(k, i)] - phi[(k + 1, i)]) * (phi[(k, j)] - phi[(k + 1, j)]))
                .collect();
            let constant = motor_damping_n_m_s * phi[(0, i)] * phi[(0, j)];
            rows.push(row);
            rhs.push(w * (target(i, j) - constant));
        }
    }
    let m = n - 1;
    let ata = |a: usize, b: usize| rows.iter().map(|r| r[a] * r[b]).sum::<f64>();
    let p = Mat::from_fn(m, m, |a, b| ata(a.min(b), a.max(b)));
    let q: Vec<f64> = (0..m)
        .map(|a| -rows.iter().zip(&rhs).map(|(r, y)| r[a] * y).sum::<f64>())
        .collect();
    let constraints: Vec<Constraint> = (0..m).map(|k| Constraint::lower(k, 0.0)).collect();
    let solution = solve_qp(&p, &q, &constraints, QpTolerances { gap: Some(1e-12) })?;
    Ok(ModalDampingFit {
        dampers_n_m_s: solution.x.iter().map(|v| v.max(0.0)).collect(),
        status: solution.status,
        iterations: solution.iterations,
    })
}

/// Is the damper chain C (with the motor damper) positive semi-definite? (smallest eigenvalue)
pub fn damping_min_eigenvalue(chain: &LumpedChain, c: &[f64], motor_damping_n_m_s: f64) -> f64 {
    let cm = chain.damping_matrix_si(c, motor_damping_n_m_s);
    cm.self_adjoint_eigenvalues(faer::Side::Lower)
        .map(|e| e.iter().cloned().fold(f64::INFINITY, f64::min))
        .unwrap_or(f64::NAN)
}
