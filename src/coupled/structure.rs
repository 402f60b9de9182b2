//! The torsional structure inside the coupled bench, in generalized coordinates: a lumped
//! chain (node angles) or the modal model (coordinates of M-orthonormal modes), and how a
//! concentrated torque or a measurement point sees them ([`Shape`]).
//!
//! ```text
//! M q̈ = −K q − C q̇ + Σ_s b_s T_s          chain: M = diag(I_k), K, C tridiagonal
//!                                         modal: M = I, K = diag(ω_j²), C from Eq. 23
//! ```

use crate::continuous::ModeSet;

/// How a concentrated torque or a measurement point sees the generalized coordinates: the local
/// angle is Σ w_k q_k and a torque T adds T w_k to generalized force k.
#[derive(Debug, Clone, PartialEq)]
pub struct Shape(pub Vec<(usize, f64)>);

impl Shape {
    /// Σ w_k x_k.
    pub fn dot(&self, x: &[f64]) -> f64 {
        self.0.iter().map(|&(k, w)| w * x[k]).sum()
    }
    /// out_k += torque · w_k.
    pub fn add_scaled(&self, torque: f64, out: &mut [f64]) {
        for &(k, w) in &self.0 {
            out[k] += torque * w;
        }
    }
}

/// How the shaft damping D enters the models (ERRATA 14).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModalDamping {
    /// Eq. 23 as printed (the default): D acts on the absolute speed along the shaft, so it also
    /// brakes the rigid rotation (a torque D l ω in free running). Its lumped form is a damper
    /// to ground at each node, D l times the shaft inertia share of the node
    /// ([`CoupledBench::lumped_distributed`]); the two converge as N and the modes grow.
    #[default]
    Absolute,
    /// Eq. 23 without the rigid mode's row and column: D acts on the elastic modes only.
    ElasticOnly,
}

/// The torsional forward operator inside the coupled bench.
#[derive(Debug, Clone)]
pub enum Structure {
    /// A lumped chain (node angles).
    Chain {
        /// Node positions [m].
        positions_m: Vec<f64>,
        /// Node inertias [kg·m²].
        inertias_kg_m2: Vec<f64>,
        /// Segment stiffnesses [N·m/rad].
        stiffness_n_m_per_rad: Vec<f64>,
        /// Segment dampers [N·m·s/rad] (relative: they act on the twist rate).
        dampers_n_m_s: Vec<f64>,
        /// Node dampers to ground [N·m·s/rad] (absolute: the lumped form of Eq. 23's D).
        ground_dampers_n_m_s: Vec<f64>,
    },
    /// The modal model (modal coordinates of M-orthonormal modes).
    Modal {
        /// ω_j [rad/s].
        omegas_rad_s: Vec<f64>,
        /// Modal damping [1/s], row-major n×n.
        damping_per_s: Vec<f64>,
        /// The modes.
        modes: Box<ModeSet>,
    },
}

impl Structure {
    /// The modal structure of `modes` (any end conditions and inertias) with the shaft damping
    /// D [N·s] of Eq. 23: d_ij = (D/ρJ)∫θ̄_iθ̄_j dx*/T [1/s], ω_j = λ_j/T; with
    /// `ElasticOnly` the rigid mode's row and column are dropped.
    pub fn modal(modes: ModeSet, distributed_damping_n_s: f64, damping: ModalDamping) -> Self {
        let n_modes = modes.len();
        let t = modes.model.shaft.time_scale_s();
        let d = modes.damping_dimensionless(distributed_damping_n_s);
        let rigid = modes.modes.iter().position(|m| m.lambda == 0.0);
        let mut damping_per_s = vec![0.0; n_modes * n_modes];
        for i in 0..n_modes {
            for j in 0..n_modes {
                let elastic_only = damping == ModalDamping::ElasticOnly;
                let touches_rigid = Some(i) == rigid || Some(j) == rigid;
                if !(elastic_only && touches_rigid) {
                    damping_per_s[i * n_modes + j] = d[(i, j)] / t;
                }
            }
        }
        Self::Modal {
            omegas_rad_s: modes.modes.iter().map(|m| m.lambda / t).collect(),
            damping_per_s,
            modes: Box::new(modes),
        }
    }

    /// Number of generalized coordinates.
    pub fn n(&self) -> usize {
        match self {
            Self::Chain { inertias_kg_m2, .. } => inertias_kg_m2.len(),
            Self::Modal { omegas_rad_s, .. } => omegas_rad_s.len(),
        }
    }

    /// Diagonal of M.
    pub fn mass(&self, k: usize) -> f64 {
        match self {
            Self::Chain { inertias_kg_m2, .. } => inertias_kg_m2[k],
            Self::Modal { .. } => 1.0,
        }
    }

    /// The shape at position x [m]: for a chain the two neighbouring nodes with linear
    /// interpolation weights (one node if x is a node); for the modal model Φ_j(x).
    pub fn shape_at(&self, x_m: f64) -> Shape {
        match self {
            Self::Chain { positions_m, .. } => {
                let n = positions_m.len();
                if let Some(k) = positions_m.iter().position(|&p| (p - x_m).abs() < 1e-12) {
                    return Shape(vec![(k, 1.0)]);
                }
                let k = positions_m.partition_point(|&p| p <= x_m).clamp(1, n - 1);
                let (a, b) = (positions_m[k - 1], positions_m[k]);
                let w = ((x_m - a) / (b - a)).clamp(0.0, 1.0);
                Shape(vec![(k - 1, 1.0 - w), (k, w)])
            }
            Self::Modal { modes, .. } => Shape(
                (0..modes.len())
                    .map(|j| (j, modes.value_si(j, x_m)))
                    .collect(),
            ),
        }
    }

    /// d shape/dx at x [m] (the sensitivity of a site to its position).
    pub fn shape_slope_at(&self, x_m: f64) -> Shape {
        match self {
            Self::Chain { positions_m, .. } => {
                let n = positions_m.len();
                let k = positions_m.partition_point(|&p| p <= x_m).clamp(1, n - 1);
                let h = positions_m[k] - positions_m[k - 1];
                Shape(vec![(k - 1, -1.0 / h), (k, 1.0 / h)])
            }
            Self::Modal { modes, .. } => Shape(
                (0..modes.len())
                    .map(|j| (j, modes.slope_si(j, x_m)))
                    .collect(),
            ),
        }
    }

    /// out = −K q − C q̇ (generalized internal forces of the shaft).
    pub fn internal_force(&self, q: &[f64], qd: &[f64], out: &mut [f64]) {
        match self {
            Self::Chain {
                stiffness_n_m_per_rad,
                dampers_n_m_s,
                ground_dampers_n_m_s,
                ..
            } => {
                for (o, (c, v)) in out.iter_mut().zip(ground_dampers_n_m_s.iter().zip(qd)) {
                    *o = -c * v;
                }
                for s in 0..stiffness_n_m_per_rad.len() {
                    let t = stiffness_n_m_per_rad[s] * (q[s + 1] - q[s])
                        + dampers_n_m_s[s] * (qd[s + 1] - qd[s]);
                    out[s] += t;
                    out[s + 1] -= t;
                }
            }
            Self::Modal {
                omegas_rad_s,
                damping_per_s,
                ..
            } => {
                let n = omegas_rad_s.len();
                for j in 0..n {
                    let row = &damping_per_s[j * n..(j + 1) * n];
                    out[j] = -omegas_rad_s[j].powi(2) * q[j]
                        - row.iter().zip(qd).map(|(d, v)| d * v).sum::<f64>();
                }
            }
        }
    }

    /// ½ q̇ᵀ M q̇ [J].
    pub fn kinetic_energy(&self, qd: &[f64]) -> f64 {
        0.5 * qd
            .iter()
            .enumerate()
            .map(|(k, v)| self.mass(k) * v * v)
            .sum::<f64>()
    }

    /// ½ qᵀ K q [J].
    pub fn elastic_energy(&self, q: &[f64]) -> f64 {
        match self {
            Self::Chain {
                stiffness_n_m_per_rad,
                ..
            } => {
                0.5 * stiffness_n_m_per_rad
                    .iter()
                    .enumerate()
                    .map(|(s, k)| k * (q[s + 1] - q[s]).powi(2))
                    .sum::<f64>()
            }
            Self::Modal { omegas_rad_s, .. } => {
                0.5 * omegas_rad_s
                    .iter()
                    .zip(q)
                    .map(|(w, x)| w * w * x * x)
                    .sum::<f64>()
            }
        }
    }

    /// Generalized coordinates of a rigid rotation by 1 rad (every point of the shaft turns by
    /// the same angle).
    pub fn rigid_rotation(&self) -> Vec<f64> {
        match self {
            Self::Chain { inertias_kg_m2, .. } => vec![1.0; inertias_kg_m2.len()],
            Self::Modal { modes, .. } => {
                // only the rigid mode (λ = 0, constant shape) carries a rigid rotation
                let mut r = vec![0.0; modes.len()];
                if let Some(j) = modes.modes.iter().position(|m| m.lambda == 0.0) {
                    r[j] = 1.0 / modes.value_si(j, 0.0);
                }
                r
            }
        }
    }

    /// rᵀ C r for the rigid rotation r: the shaft damping that brakes free running [N·m·s/rad].
    pub fn rigid_damping_n_m_s(&self) -> f64 {
        let r = self.rigid_rotation();
        let zero = vec![0.0; r.len()];
        let mut f = vec![0.0; r.len()];
        self.internal_force(&zero, &r, &mut f);
        -r.iter().zip(&f).map(|(a, b)| a * b).sum::<f64>()
    }
}
