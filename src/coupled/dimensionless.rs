//! The dimensionless form of the coupled lumped bench (paper Eq. 1 with ERRATA 6), derived from
//! the SI model of [`super::CoupledBench`]. Scalings (Table 2): t* = t/T, x* = x/l,
//! i* = i R/(2π k_e), v* = v/(2π k_e); angles stay in radians.
//!
//! ```text
//! θ'' + C* θ' + K* θ + α* i* + (T²/(ρJl)) Γ⁻¹ T_S(θ'/T) = 0
//! i*' + β* θ_1' + σ* i* = σ* v*
//! α*_1 = −2π n_R k_t k_e T² / (ρJl γ_1 R)   (ERRATA 6; the printed −n_R k_t T/(ρJlγ_1) is wrong)
//! β*_1 = n_R R/(2π L),  σ* = R T / L,  C* = (T/(ρJl)) Γ⁻¹ C,  K* = Γ⁻¹ K̃
//! ```

use crate::bench::Bench;
use crate::error::ModelError;
use crate::friction::FrictionTorque;
use crate::lumped::{paper_n1, LumpedChain};

/// Eq. 1 for a chain, J1 free (the clamp is handled in SI).
#[derive(Debug, Clone)]
pub struct DimensionlessLumpedBench {
    /// γ_i.
    pub gamma: Vec<f64>,
    /// 1/(x*_{s+1} − x*_s) per segment (K̃ = Σ of these).
    pub segment_stiffness: Vec<f64>,
    /// (T/(ρJl)) c_s per segment.
    pub segment_damping: Vec<f64>,
    /// (T/(ρJl)) n_R² C_m on node 1.
    pub motor_damping: f64,
    /// α*_1.
    pub alpha_1: f64,
    /// β*_1.
    pub beta_1: f64,
    /// σ*.
    pub sigma: f64,
    /// T²/(ρJl) [1/(N·m)].
    pub friction_scale: f64,
    /// T [s].
    pub time_scale_s: f64,
    /// (node, law) of the three bearings.
    pub bearings: [(usize, FrictionTorque); 3],
    /// 2π k_e [V·s/rad]: v* = v / this, i = i* · this / R.
    pub voltage_scale: f64,
    /// R [Ω].
    pub resistance_ohm: f64,
}

impl DimensionlessLumpedBench {
    /// Derived from the SI bench quantities.
    pub fn new(
        bench: &Bench,
        chain: &LumpedChain,
        dampers_n_m_s: &[f64],
    ) -> Result<Self, ModelError> {
        let n = chain.n_dof();
        if dampers_n_m_s.len() != n - 1 {
            return Err(ModelError::invalid(
                "dampers_n_m_s",
                dampers_n_m_s.len() as f64,
                format!("needs {} dampers", n - 1),
            ));
        }
        let t = chain.shaft.time_scale_s();
        let rho_j_l = chain.shaft.reference_inertia_kg_m2();
        let r = bench.armature_resistance_ohm;
        let (n_r, kt, ke, l) = (
            bench.gear_ratio,
            bench.torque_constant_n_m_per_a,
            bench.back_emf_constant_v_s_per_rad,
            bench.armature_inductance_h,
        );
        let two_pi = 2.0 * std::f64::consts::PI;
        Ok(Self {
            gamma: chain.gamma.clone(),
            segment_stiffness: chain.segment_stiffness(),
            segment_damping: dampers_n_m_s.iter().map(|c| t / rho_j_l * c).collect(),
            motor_damping: t / rho_j_l * bench.reflected_motor_damping_n_m_s_per_rad(),
            alpha_1: -two_pi * n_r * kt * ke * t * t / (rho_j_l * chain.gamma[0] * r),
            beta_1: n_r * r / (two_pi * l),
            sigma: r * t / l,
            friction_scale: t * t / rho_j_l,
            time_scale_s: t,
            bearings: [
                (0, bench.bearing_friction(bench.drive_friction_n_m)),
                (
                    paper_n1(n, bench.rotor2_relative_position()),
                    bench.bearing_friction(bench.rotor2_friction_n_m),
                ),
                (n - 1, bench.bearing_friction(bench.rotor1_friction_n_m)),
            ],
            voltage_scale: two_pi * ke,
            resistance_ohm: r,
        })
    }

    /// N.
    pub fn n_dof(&self) -> usize {
        self.gamma.len()
    }

    /// dz/dt* for z = (θ, θ', i*) at dimensionless voltage v*.
    pub fn rhs(&self, z: &[f64], v_star: f64, dz: &mut [f64]) {
        let n = self.n_dof();
        let (theta, dtheta, i_star) = (&z[..n], &z[n..2 * n], z[2 * n]);
        dz[..n].copy_from_slice(dtheta);
        let mut acc = vec![0.0; n];
        for s in 0..n - 1 {
            let t = self.segment_stiffness[s] * (theta[s + 1] - theta[s])
                + self.segment_damping[s] * (dtheta[s + 1] - dtheta[s]);
            acc[s] += t;
            acc[s + 1] -= t;
        }
        acc[0] -= self.motor_damping * dtheta[0];
        for (node, law) in &self.bearings {
            acc[*node] -= self.friction_scale * law.torque(dtheta[*node] / self.time_scale_s);
        }
        for i in 0..n {
            dz[n + i] = acc[i] / self.gamma[i];
        }
        dz[n] -= self.alpha_1 * i_star;
        dz[2 * n] = -self.beta_1 * dtheta[0] - self.sigma * i_star + self.sigma * v_star;
    }

    /// J·v of [`Self::rhs`].
    pub fn jacobian_times(&self, z: &[f64], v: &[f64], out: &mut [f64]) {
        let n = self.n_dof();
        let dtheta = &z[n..2 * n];
        out[..n].copy_from_slice(&v[n..2 * n]);
        let mut acc = vec![0.0; n];
        for s in 0..n - 1 {
            let t = self.segment_stiffness[s] * (v[s + 1] - v[s])
                + self.segment_damping[s] * (v[n + s + 1] - v[n + s]);
            acc[s] += t;
            acc[s + 1] -= t;
        }
        acc[0] -= self.motor_damping * v[n];
        for (node, law) in &self.bearings {
            acc[*node] -= self.friction_scale / self.time_scale_s
                * law.torque_slope(dtheta[*node] / self.time_scale_s)
                * v[n + node];
        }
        for i in 0..n {
            out[n + i] = acc[i] / self.gamma[i];
        }
        out[n] -= self.alpha_1 * v[2 * n];
        out[2 * n] = -self.beta_1 * v[n] - self.sigma * v[2 * n];
    }

    /// The SI state (θ, ω, i) of a dimensionless state.
    pub fn to_si(&self, z: &[f64]) -> Vec<f64> {
        let n = self.n_dof();
        let mut y = z.to_vec();
        for w in &mut y[n..2 * n] {
            *w /= self.time_scale_s;
        }
        y[2 * n] = z[2 * n] * self.voltage_scale / self.resistance_ohm;
        y
    }
}
