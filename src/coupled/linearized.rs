//! The bench linearized about rest (its eigenvalues: the coupled natural frequencies) and its
//! free-running steady state at a constant voltage (the static balance of motor and friction).

use super::{CoupledBench, RotorConstraint, Structure};
use crate::bench::Bench;
use crate::error::NumericalError;
use crate::lumped::LumpedChain;

impl CoupledBench {
    /// Eigenvalues [1/s] of the bench linearized about rest with the bearing friction and the
    /// site torques left out (J1 free or exactly locked): the coupled natural frequencies the
    /// spectra are compared with. With the lock the constrained direction adds zero eigenvalues.
    pub fn linearized_eigenvalues(
        &self,
        lock_rotor1: bool,
    ) -> Result<Vec<faer::complex::Complex<f64>>, NumericalError> {
        let mut linear = self.clone();
        linear.energy_accounting = false;
        linear.site_torques.clear();
        for law in [
            &mut linear.drive_friction,
            &mut linear.rotor2_friction,
            &mut linear.rotor1_friction,
        ] {
            law.level_n_m = 0.0;
        }
        let m = linear.n_states();
        let c = RotorConstraint {
            lock_rotor1,
            brake_gain_n_m_s_per_rad: 0.0,
        };
        let jac = linear.jacobian(0.0, &vec![0.0; m], 0.0, c);
        faer::Mat::from_fn(m, m, |i, j| jac[i * m + j])
            .eigenvalues()
            .map_err(|e| {
                NumericalError::new("linearized coupled bench", format!("eigenvalues: {e:?}"))
            })
    }

    /// Free running at constant voltage: the whole shaft turns at one speed ω, and
    /// n_R k_t i = (n_R² C_m + rᵀCr) ω + Σ T_S(ω) with i = (v − n_R k_e ω)/R (rᵀCr: the
    /// shaft damping of a rigid rotation, 0 for a chain and for elastic-only modal damping).
    /// Returns (ω [rad/s], i [A]) by Brent's method (argmin), or None if the voltage cannot break the static
    /// friction: the motor must beat the sum of the three breakaway levels at ω = ω0 (at 4 V
    /// that needs R < 1.83 Ω; the 1.86 Ω of the issue counts the drive bearing alone).
    pub fn free_running_steady_state(&self, voltage_v: f64) -> Option<(f64, f64)> {
        let emf = self.gear_ratio * self.back_emf_constant_v_s_per_rad;
        let viscous = self.reflected_motor_damping_n_m_s + self.structure.rigid_damping_n_m_s();
        let balance = |w: f64| {
            let i = (voltage_v - emf * w) / self.armature_resistance_ohm;
            self.gear_ratio * self.torque_constant_n_m_per_a * i
                - viscous * w
                - self
                    .bearings()
                    .iter()
                    .map(|(_, l)| l.torque(w))
                    .sum::<f64>()
        };
        // beyond the friction peak the balance decreases monotonically in ω
        let peak = self.drive_friction.speed_scale_rad_s;
        if balance(peak) <= 0.0 {
            return None;
        }
        let hi = voltage_v / emf;
        if balance(hi) > 0.0 {
            return None;
        }
        let w = brent_root(&balance, peak, hi)?;
        Some((w, (voltage_v - emf * w) / self.armature_resistance_ohm))
    }

    /// The steady free-running state at speed ω as a full state vector with angles at t = 0:
    /// q̇ = ω r and the static twist that carries the bearing torques (K q = F, solved on the
    /// elastic coordinates). Chains and modal models both; the rigid coordinate is set so that
    /// the drive angle is 0.
    pub fn free_running_state(&self, voltage_v: f64) -> Option<Vec<f64>> {
        let (w, i) = self.free_running_steady_state(voltage_v)?;
        let n = self.structure.n();
        let r = self.structure.rigid_rotation();
        let mut y = vec![0.0; self.n_states()];
        for k in 0..n {
            y[n + k] = w * r[k];
        }
        y[2 * n] = i;
        // static part: forces at q = 0 with the steady speeds, then K q = F on elastic coords
        let c = RotorConstraint::default();
        let mut f = vec![0.0; n];
        self.forces(0.0, &y, c, &mut f);
        match &self.structure {
            Structure::Chain {
                stiffness_n_m_per_rad,
                ..
            } => {
                // node s: f_s + t_s − t_{s−1} = 0 for the segment torques t_s = k_s(q_{s+1} − q_s)
                let (mut carried, mut theta) = (0.0, 0.0);
                for s in 0..n - 1 {
                    carried += f[s];
                    theta -= carried / stiffness_n_m_per_rad[s];
                    y[s + 1] = theta;
                }
            }
            Structure::Modal { omegas_rad_s, .. } => {
                for k in 0..n {
                    if omegas_rad_s[k] > 0.0 {
                        y[k] = f[k] / omegas_rad_s[k].powi(2);
                    }
                }
                let offset = self.drive.dot(&y[..n]);
                for k in 0..n {
                    y[k] -= offset * r[k];
                }
            }
        }
        Some(y)
    }
}

/// The root of a continuous f with a sign change on [lo, hi] (Brent, to 1e-15 relative).
fn brent_root(f: &dyn Fn(f64) -> f64, lo: f64, hi: f64) -> Option<f64> {
    crate::numerics::roots::brent(f, lo, hi, 1e-15 * hi).root
}

/// Largest real part of the eigenvalues of the coupled linearized bench (J1 free) on a chain
/// with the segment dampers c ([`CoupledBench::linearized_eigenvalues`]). A positive value means
/// an unstable bench (ERRATA 12); the rigid rotation gives 0.
pub fn lumped_max_real_part(chain: &LumpedChain, c: &[f64], bench: &Bench) -> f64 {
    CoupledBench::lumped(bench, chain, c.to_vec())
        .ok()
        .and_then(|model| model.linearized_eigenvalues(false).ok())
        .map(|ev| ev.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max))
        .unwrap_or(f64::NAN)
}
