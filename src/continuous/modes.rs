//! M-orthonormal modes of the continuous model (Eq. 19–22), evaluable at any position, and the
//! modal matrices (Eq. 23–24) built from them.

use super::{ContinuousModel, EndCondition};

/// One mode: λ and the coefficients (A_k, B_k) of φ = A_k cos λs + B_k sin λs on segment k
/// (s = x* − x*_k), normalised so that M(φ, φ) = 1 (Eq. 20–22).
#[derive(Debug, Clone, PartialEq)]
pub struct ModeShape {
    /// Dimensionless frequency λ.
    pub lambda: f64,
    pub(super) coeffs: Vec<(f64, f64)>,
}

/// M-orthonormal modes of a [`ContinuousModel`], evaluable at any position.
#[derive(Debug, Clone, PartialEq)]
pub struct ModeSet {
    /// The model the modes belong to.
    pub model: ContinuousModel,
    /// The modes, in the order of the frequencies given.
    pub modes: Vec<ModeShape>,
}

impl ModeSet {
    /// Number of modes.
    pub fn len(&self) -> usize {
        self.modes.len()
    }
    /// Whether there are no modes.
    pub fn is_empty(&self) -> bool {
        self.modes.is_empty()
    }

    /// θ̄_j(x*) in the dimensionless normalisation of Eq. 22.
    pub fn value(&self, j: usize, x_star: f64) -> f64 {
        self.model.eval_shape(&self.modes[j], x_star)
    }

    /// dθ̄_j/dx* at x* (at a node: the slope on the segment to its right, or the last segment).
    pub fn slope(&self, j: usize, x_star: f64) -> f64 {
        let m = &self.modes[j];
        let k = self.model.segment_of(x_star);
        let s = x_star - self.model.node_x[k];
        let (a, b) = m.coeffs[k];
        let (sn, cs) = (m.lambda * s).sin_cos();
        m.lambda * (-a * sn + b * cs)
    }

    /// Mode j in SI normalisation at x [m]: Φ_j(x) = θ̄_j(x/l)/√(ρJl) [1/√(kg·m²)], so that
    /// ∫ρJ Φ_iΦ_j dx + Σ I_k Φ_i(x_k)Φ_j(x_k) = δ_ij.
    pub fn value_si(&self, j: usize, x_m: f64) -> f64 {
        let shaft = &self.model.shaft;
        self.value(j, x_m / shaft.length_m) / shaft.reference_inertia_kg_m2().sqrt()
    }

    /// dΦ_j/dx [1/(m·√(kg·m²))] in SI normalisation.
    pub fn slope_si(&self, j: usize, x_m: f64) -> f64 {
        let shaft = &self.model.shaft;
        self.slope(j, x_m / shaft.length_m)
            / (shaft.length_m * shaft.reference_inertia_kg_m2().sqrt())
    }

    /// The Gram matrix of the inertia operator (Eq. 20) over all modes: the identity up to
    /// rounding for M-orthonormal modes.
    pub fn inertia_gram(&self) -> faer::Mat<f64> {
        let n = self.len();
        faer::Mat::from_fn(n, n, |i, j| {
            self.model.inertia_product(&self.modes[i], &self.modes[j])
        })
    }

    /// ∫_0^1 θ̄_i θ̄_j dx* for all pairs.
    pub fn shaft_gram(&self) -> faer::Mat<f64> {
        let n = self.len();
        faer::Mat::from_fn(n, n, |i, j| {
            self.model.shaft_product(&self.modes[i], &self.modes[j])
        })
    }

    /// Stiffness matrix K_c* = diag(λ_j²) (Eq. 24).
    pub fn stiffness_dimensionless(&self) -> Vec<f64> {
        self.modes.iter().map(|m| m.lambda * m.lambda).collect()
    }

    /// Damping matrix D_c* with d_ij = (T D/(ρJ)) ∫θ̄_iθ̄_j dx* (Eq. 23) for a distributed
    /// damping D [N·s].
    pub fn damping_dimensionless(&self, distributed_damping_n_s: f64) -> faer::Mat<f64> {
        let shaft = &self.model.shaft;
        let scale = shaft.time_scale_s() * distributed_damping_n_s
            / (shaft.density_kg_m3 * shaft.polar_moment_m4);
        let g = self.shaft_gram();
        faer::Mat::from_fn(g.nrows(), g.ncols(), |i, j| scale * g[(i, j)])
    }

    /// Sensitivities of λ_j² to the node inertias and interior node positions:
    /// ∂λ²/∂γ_k = −λ² θ̄(x_k)² and ∂λ²/∂x_k = −λ² γ_k θ̄(x_k)(θ̄'(x_k⁻) + θ̄'(x_k⁺)) for
    /// M-normalised modes (stationarity of the Rayleigh quotient). Returns (per node γ, per
    /// node position); the end positions are not parameters (0 there).
    pub fn eigenvalue_sensitivities(&self, j: usize) -> (Vec<f64>, Vec<f64>) {
        let m = &self.modes[j];
        let l2 = m.lambda * m.lambda;
        let nodes = &self.model.node_x;
        let n = nodes.len();
        let mut d_gamma = vec![0.0; n];
        let mut d_x = vec![0.0; n];
        for i in 0..n {
            let fixed = (i == 0 && self.model.left == EndCondition::Fixed)
                || (i == n - 1 && self.model.right == EndCondition::Fixed);
            if fixed {
                continue;
            }
            let v = self.value(j, nodes[i]);
            d_gamma[i] = -l2 * v * v;
            if i > 0 && i < n - 1 {
                let (a, b) = m.coeffs[i - 1];
                let h = nodes[i] - nodes[i - 1];
                let (sn, cs) = (m.lambda * h).sin_cos();
                let left_slope = m.lambda * (-a * sn + b * cs);
                let right_slope = self.slope(j, nodes[i]);
                d_x[i] = -l2 * self.model.node_gamma[i] * v * (left_slope + right_slope);
            }
        }
        (d_gamma, d_x)
    }
}

/// 12-point Gauss–Legendre nodes and weights on [−1, 1] (Newton on P_12, computed once).
pub(super) fn gauss_legendre_12() -> &'static ([f64; 12], [f64; 12]) {
    static RULE: std::sync::OnceLock<([f64; 12], [f64; 12])> = std::sync::OnceLock::new();
    RULE.get_or_init(|| {
        const N: usize = 12;
        let mut x = [0.0; N];
        let mut w = [0.0; N];
        for i in 0..N {
            let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (N as f64 + 0.5)).cos();
            loop {
                let (mut p0, mut p1) = (1.0, z);
                for k in 2..=N {
                    let p2 = ((2 * k - 1) as f64 * z * p1 - (k - 1) as f64 * p0) / k as f64;
                    p0 = p1;
                    p1 = p2;
                }
                let dp = N as f64 * (z * p1 - p0) / (z * z - 1.0);
                let dz = p1 / dp;
                z -= dz;
                if dz.abs() < 1e-16 {
                    let (mut q0, mut q1) = (1.0, z);
                    for k in 2..=N {
                        let q2 = ((2 * k - 1) as f64 * z * q1 - (k - 1) as f64 * q0) / k as f64;
                        q0 = q1;
                        q1 = q2;
                    }
                    let dq = N as f64 * (z * q1 - q0) / (z * z - 1.0);
                    x[i] = z;
                    w[i] = 2.0 / ((1.0 - z * z) * dq * dq);
                    break;
                }
            }
        }
        (x, w)
    })
}
