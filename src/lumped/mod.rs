//! The lumped N-DOF chain (paper §2.2.2, Eq. 11, 12, 26, 27 with the corrections of ERRATA 5).
//!
//! Dimensionless view: nodes at x*_1 = 0 < x*_2 < … < x*_N = 1 with inertias γ_i; segment
//! stiffness k_i = 1/(x*_{i+1} − x*_i). K̃ is the ordinary chain (tridiagonal) matrix of the k_i,
//! Γ = diag(γ), and the paper's K* = Γ⁻¹K̃ (Eq. 12, every row i scaled by 1/γ_i). The dampers
//! c_i of Eq. 11 form the same chain C̃ plus the reflected motor damping n_R²C_m on entry (1,1);
//! C* = (T/ρJl) Γ⁻¹C̃.
//!
//! SI view of the same definition: stiffness GJ/Δx = (GJ/l)·k_i [N·m/rad], inertia γ_i ρJl
//! [kg·m²], dampers c_i [N·m·s/rad]. ω = λ/T.
//!
//! Eigen-analysis (faer): K̃φ = λ²Γφ through the symmetric tridiagonal Γ^{-1/2}K̃Γ^{-1/2}; modes
//! are Γ-orthonormal (φᵀΓφ = 1). Eigenvalue sensitivities: ∂λ²/∂p = φᵀ(∂K̃ − λ²∂Γ)φ.

pub mod damping;
pub mod fit;

use faer::Mat;

use crate::numerics::chain::{chain_eigenpairs, chain_matrix};

use crate::bench::Bench;
use crate::continuous::UniformShaft;
use crate::error::{ModelError, NumericalError};

/// A chain layout in dimensionless form.
#[derive(Debug, Clone, PartialEq)]
pub struct LumpedChain {
    /// The shaft it discretises (for the SI view).
    pub shaft: UniformShaft,
    /// Node positions x*_i, strictly increasing from 0 to 1.
    pub x_star: Vec<f64>,
    /// Node inertias γ_i > 0.
    pub gamma: Vec<f64>,
}

/// Eigenpairs of a chain: λ ascending, Γ-orthonormal modes (column j of `modes`).
#[derive(Debug, Clone)]
pub struct LumpedEigen {
    /// λ_pc,j = √(max(0, μ_j)), ascending.
    pub lambdas: Vec<f64>,
    /// μ_j = λ_pc,j² (may be a tiny negative rounding value for the rigid mode).
    pub lambda_squared: Vec<f64>,
    /// Γ-orthonormal modes, N×N, column j for μ_j.
    pub modes: Mat<f64>,
}

/// The paper's N1 = ⌊x̄1 (N−1)⌋: node N1 + 1 (1-based) carries J2.
pub fn paper_n1(n_dof: usize, rotor2_relative_position: f64) -> usize {
    (rotor2_relative_position * (n_dof - 1) as f64).floor() as usize
}

impl LumpedChain {
    /// Validates and builds a chain: N ≥ 3, x*_1 = 0, x*_N = 1, strictly increasing, γ > 0.
    pub fn new(shaft: UniformShaft, x_star: Vec<f64>, gamma: Vec<f64>) -> Result<Self, ModelError> {
        let n = x_star.len();
        if n < 3 {
            return Err(ModelError::invalid(
                "n_dof",
                n as f64,
                "a chain needs N >= 3 nodes",
            ));
        }
        if gamma.len() != n {
            return Err(ModelError::invalid(
                "gamma",
                gamma.len() as f64,
                format!("needs {n} inertias, one per node"),
            ));
        }
        if x_star[0] != 0.0 || x_star[n - 1] != 1.0 {
            return Err(ModelError::invalid(
                "x_star",
                x_star[0],
                "the chain must start at x* = 0 and end at x* = 1",
            ));
        }
        for i in 1..n {
            if !(x_star[i] > x_star[i - 1]) || !x_star[i].is_finite() {
                return Err(ModelError::invalid(
                    format!("x_star[{i}]"),
                    x_star[i],
                    "node positions must be finite and strictly increasing",
                ));
            }
        }
        for (i, g) in gamma.iter().enumerate() {
            if !(g.is_finite() && *g > 0.0) {
                return Err(ModelError::invalid(
                    format!("gamma[{i}]"),
                    *g,
                    "inertias must be finite and > 0",
                ));
            }
        }
        Ok(Self {
            shaft,
            x_star,
            gamma,
        })
    }

    /// The shaft of a bench (J = πd⁴/32).
    pub fn bench_shaft(bench: &Bench) -> UniformShaft {
        UniformShaft {
            length_m: bench.shaft_length_m,
            polar_moment_m4: bench.polar_moment_m4(),
            density_kg_m3: bench.density_kg_m3,
            shear_modulus_pa: bench.shear_modulus_pa,
        }
    }

    /// The fixed main-rotor inertias (γ_1, γ_{N1+1}, γ_N) of the bench.
    pub fn main_gammas(bench: &Bench) -> [f64; 3] {
        let r = bench.reference_inertia_kg_m2();
        [
            bench.reflected_drive_inertia_kg_m2() / r,
            bench.rotor2_inertia_kg_m2 / r,
            bench.rotor1_inertia_kg_m2 / r,
        ]
    }

    /// The paper's initial layout (§2.2.3 with the offset of ERRATA 13): nodes evenly spaced in
    /// each segment, free inertias γ_j = x*_j − x*_{j−1}, main rotors fixed.
    pub fn paper_initial(bench: &Bench, n_dof: usize) -> Result<Self, ModelError> {
        let xbar = bench.rotor2_relative_position();
        if n_dof < 3 {
            return Err(ModelError::invalid(
                "n_dof",
                n_dof as f64,
                "a chain needs N >= 3 nodes",
            ));
        }
        let n1 = paper_n1(n_dof, xbar);
        if n1 < 1 || n1 + 1 >= n_dof {
            return Err(ModelError::invalid(
                "n_dof",
                n_dof as f64,
                "N1 = floor(x1 (N-1)) leaves no node for J2 inside the shaft",
            ));
        }
        let mut x = vec![0.0; n_dof];
        // 0-based: node n1 is J2 (1-based N1 + 1)
        for (i, xi) in x.iter_mut().enumerate().take(n1 + 1) {
            *xi = i as f64 * xbar / n1 as f64;
        }
        let rest = (n_dof - 1 - n1) as f64;
        for (k, xi) in x.iter_mut().enumerate().skip(n1 + 1) {
            *xi = xbar + (k - n1) as f64 * (1.0 - xbar) / rest;
        }
        x[n1] = xbar;
        x[n_dof - 1] = 1.0;
        let [g1, g2, gn] = Self::main_gammas(bench);
        let mut gamma: Vec<f64> = (0..n_dof)
            .map(|i| if i == 0 { 0.0 } else { x[i] - x[i - 1] })
            .collect();
        gamma[0] = g1;
        gamma[n1] = g2;
        gamma[n_dof - 1] = gn;
        Self::new(Self::bench_shaft(bench), x, gamma)
    }

    /// A uniform chain with the main rotors at their nodes and the shaft inertia lumped by the
    /// half-segment rule (no optimisation): the convergence reference.
    pub fn uniform(bench: &Bench, n_dof: usize) -> Result<Self, ModelError> {
        let mut chain = Self::paper_initial(bench, n_dof)?;
        let n = n_dof;
        let mut shaft_share = vec![0.0; n];
        for i in 0..n - 1 {
            let h = chain.x_star[i + 1] - chain.x_star[i];
            shaft_share[i] += 0.5 * h;
            shaft_share[i + 1] += 0.5 * h;
        }
        let n1 = paper_n1(n, bench.rotor2_relative_position());
        let [g1, g2, gn] = Self::main_gammas(bench);
        for i in 0..n {
            chain.gamma[i] = shaft_share[i]
                + match i {
                    0 => g1,
                    _ if i == n1 => g2,
                    _ if i == n - 1 => gn,
                    _ => 0.0,
                };
        }
        Ok(chain)
    }

    /// N.
    pub fn n_dof(&self) -> usize {
        self.x_star.len()
    }

    /// Segment stiffnesses k_i = 1/(x*_{i+1} − x*_i) (dimensionless).
    pub fn segment_stiffness(&self) -> Vec<f64> {
        self.x_star
            .windows(2)
            .map(|w| 1.0 / (w[1] - w[0]))
            .collect()
    }

    /// The symmetric chain matrix K̃ of the segment stiffnesses (dimensionless).
    pub fn stiffness_matrix(&self) -> Mat<f64> {
        chain_matrix(&self.segment_stiffness(), 0.0)
    }

    /// The paper's K* = Γ⁻¹K̃ (Eq. 12 with ERRATA 5).
    pub fn k_star(&self) -> Mat<f64> {
        let k = self.stiffness_matrix();
        Mat::from_fn(k.nrows(), k.ncols(), |i, j| k[(i, j)] / self.gamma[i])
    }

    /// The symmetric damper chain C̃ [N·m·s/rad] from dampers c_i and the reflected motor damping
    /// on entry (1,1).
    pub fn damping_matrix_si(
        &self,
        dampers_n_m_s: &[f64],
        reflected_motor_damping: f64,
    ) -> Mat<f64> {
        chain_matrix(dampers_n_m_s, reflected_motor_damping)
    }

    /// The paper's C* = (T/ρJl) Γ⁻¹C̃ (Eq. 11 with ERRATA 5).
    pub fn c_star(&self, dampers_n_m_s: &[f64], reflected_motor_damping: f64) -> Mat<f64> {
        let c = self.damping_matrix_si(dampers_n_m_s, reflected_motor_damping);
        let s = self.shaft.time_scale_s() / self.shaft.reference_inertia_kg_m2();
        Mat::from_fn(c.nrows(), c.ncols(), |i, j| s * c[(i, j)] / self.gamma[i])
    }

    /// SI stiffness matrix [N·m/rad]: (GJ/l) K̃.
    pub fn stiffness_matrix_si(&self) -> Mat<f64> {
        let s = self.shaft.stiffness_n_m_per_rad();
        let k = self.stiffness_matrix();
        Mat::from_fn(k.nrows(), k.ncols(), |i, j| s * k[(i, j)])
    }

    /// SI inertias [kg·m²]: γ_i ρJl.
    pub fn inertias_si(&self) -> Vec<f64> {
        let r = self.shaft.reference_inertia_kg_m2();
        self.gamma.iter().map(|g| g * r).collect()
    }

    /// Node positions [m].
    pub fn positions_m(&self) -> Vec<f64> {
        self.x_star
            .iter()
            .map(|x| x * self.shaft.length_m)
            .collect()
    }

    /// Eigenpairs of K̃φ = λ²Γφ (faer, symmetric tridiagonal through Γ^{-1/2}). Fails only for
    /// non-finite layouts (which [`LumpedChain::new`] rejects) or if the QR iteration does not
    /// converge.
    pub fn eigen(&self) -> Result<LumpedEigen, NumericalError> {
        if !(self.x_star.iter().chain(&self.gamma).all(|v| v.is_finite())
            && self.x_star.windows(2).all(|w| w[1] > w[0]))
        {
            return Err(NumericalError::new(
                "chain eigen-decomposition",
                "non-finite or unordered chain (an optimizer left the admissible layouts)",
            ));
        }
        let pairs = chain_eigenpairs(
            &self.segment_stiffness(),
            &self.gamma,
            0,
            "chain eigen-decomposition",
        )?;
        Ok(LumpedEigen {
            lambdas: pairs.mu.iter().map(|m| m.max(0.0).sqrt()).collect(),
            lambda_squared: pairs.mu,
            modes: pairs.modes,
        })
    }
}

impl LumpedEigen {
    /// ∂μ_j/∂x*_i for every node i (ends included, though they are not free in the fits):
    /// φᵀ ∂K̃/∂x_i φ with ∂k_{i−1}/∂x_i = −k_{i−1}², ∂k_i/∂x_i = +k_i².
    pub fn d_mu_d_x(&self, chain: &LumpedChain, j: usize) -> Vec<f64> {
        let k = chain.segment_stiffness();
        let n = chain.n_dof();
        let phi = |i: usize| self.modes[(i, j)];
        let seg_term = |s: usize| (phi(s + 1) - phi(s)).powi(2);
        (0..n)
            .map(|i| {
                let mut d = 0.0;
                if i > 0 {
                    d -= k[i - 1] * k[i - 1] * seg_term(i - 1);
                }
                if i + 1 < n {
                    d += k[i] * k[i] * seg_term(i);
                }
                d
            })
            .collect()
    }

    /// ∂μ_j/∂γ_i = −μ_j φ_ij² for every node i.
    pub fn d_mu_d_gamma(&self, j: usize) -> Vec<f64> {
        let mu = self.lambda_squared[j];
        (0..self.modes.nrows())
            .map(|i| -mu * self.modes[(i, j)].powi(2))
            .collect()
    }
}
