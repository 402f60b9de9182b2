//! The modal forward operator of the continuous model (Eq. 23–25), in SI units.
//!
//! With SI-normalised modes Φ_j (∫ρJΦ_iΦ_j dx + Σ I_kΦ_iΦ_j = δ_ij), ω_j = λ_j/T and
//! d_ij = (D/ρJ)∫θ̄_iθ̄_j dx* [1/s] (Eq. 23 divided by T):
//!
//! ```text
//! ξ̈_j + Σ_k d_jk ξ̇_k + ω_j² ξ_j = Σ_F T_F(t, θ(x_F), θ̇(x_F)) Φ_j(x_F)
//! θ(x, t) = Σ_j ξ_j(t) Φ_j(x)                                           (Eq. 25)
//! ```
//! Concentrated torques (motor, bearing friction, a rubbing contact, an impulse) enter through
//! the mode values at their positions and may depend on time and on the local angle and speed.

use super::ModeSet;
use crate::friction::FrictionTorque;

/// A concentrated torque acting on the shaft at one position.
pub trait ConcentratedTorque: Send + Sync {
    /// Where it acts [m from the drive end].
    fn position_m(&self) -> f64;
    /// The torque [N·m] (positive in the direction of positive θ).
    fn torque(&self, time_s: f64, angle_rad: f64, speed_rad_s: f64) -> f64;
    /// (∂torque/∂angle [N·m/rad], ∂torque/∂speed [N·m·s/rad]) for Jacobians.
    fn partials(&self, time_s: f64, angle_rad: f64, speed_rad_s: f64) -> (f64, f64);
}

/// A torque that depends on time only, e.g. the approximate impulse of Eq. 29.
pub struct TimeTorque<F: Fn(f64) -> f64 + Send + Sync> {
    /// Position [m].
    pub position_m: f64,
    /// torque(t) [N·m].
    pub law: F,
}

impl<F: Fn(f64) -> f64 + Send + Sync> ConcentratedTorque for TimeTorque<F> {
    fn position_m(&self) -> f64 {
        self.position_m
    }
    fn torque(&self, time_s: f64, _angle: f64, _speed: f64) -> f64 {
        (self.law)(time_s)
    }
    fn partials(&self, _t: f64, _a: f64, _s: f64) -> (f64, f64) {
        (0.0, 0.0)
    }
}

/// Friction at a position, opposing the local speed: torque = −T_S(θ̇(x)) (Eq. 3–4).
pub struct FrictionAt {
    /// Position [m].
    pub position_m: f64,
    /// The friction law.
    pub law: FrictionTorque,
}

impl ConcentratedTorque for FrictionAt {
    fn position_m(&self) -> f64 {
        self.position_m
    }
    fn torque(&self, _t: f64, _angle: f64, speed_rad_s: f64) -> f64 {
        -self.law.torque(speed_rad_s)
    }
    fn partials(&self, _t: f64, _angle: f64, speed_rad_s: f64) -> (f64, f64) {
        (0.0, -self.law.torque_slope(speed_rad_s))
    }
}

struct LoadTerm {
    load: Box<dyn ConcentratedTorque>,
    shape: Vec<f64>,
}

/// The modal equations as a first-order system y = (ξ, ξ̇) of size 2n.
pub struct ModalOperator {
    /// ω_j [rad/s].
    pub omegas_rad_s: Vec<f64>,
    /// d_ij [1/s], row-major n×n.
    pub damping_per_s: Vec<f64>,
    loads: Vec<LoadTerm>,
    modes: ModeSet,
}

impl ModalOperator {
    /// Builds the operator for the given modes, a distributed damping D [N·s] and loads.
    pub fn new(
        modes: &ModeSet,
        distributed_damping_n_s: f64,
        loads: Vec<Box<dyn ConcentratedTorque>>,
    ) -> Self {
        let time_scale = modes.model.shaft.time_scale_s();
        let omegas_rad_s = modes.modes.iter().map(|m| m.lambda / time_scale).collect();
        let d = modes.damping_dimensionless(distributed_damping_n_s);
        let n = modes.len();
        let mut damping_per_s = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                damping_per_s[i * n + j] = d[(i, j)] / time_scale;
            }
        }
        let mut op = Self {
            omegas_rad_s,
            damping_per_s,
            loads: Vec::new(),
            modes: modes.clone(),
        };
        for load in loads {
            op.add_load(load);
        }
        op
    }

    /// Adds a concentrated torque.
    pub fn add_load(&mut self, load: Box<dyn ConcentratedTorque>) {
        let x = load.position_m();
        let shape = (0..self.modes.len())
            .map(|j| self.modes.value_si(j, x))
            .collect();
        self.loads.push(LoadTerm { load, shape });
    }

    /// Number of modes n.
    pub fn n_modes(&self) -> usize {
        self.omegas_rad_s.len()
    }

    /// Number of first-order states 2n.
    pub fn n_states(&self) -> usize {
        2 * self.n_modes()
    }

    /// The modes.
    pub fn modes(&self) -> &ModeSet {
        &self.modes
    }

    fn local(shape: &[f64], y: &[f64]) -> (f64, f64) {
        let n = shape.len();
        let angle = shape.iter().zip(&y[..n]).map(|(a, b)| a * b).sum();
        let speed = shape.iter().zip(&y[n..]).map(|(a, b)| a * b).sum();
        (angle, speed)
    }

    /// θ(x) and θ̇(x) from the state (Eq. 25).
    pub fn angle_and_speed_at(&self, y: &[f64], x_m: f64) -> (f64, f64) {
        let shape: Vec<f64> = (0..self.n_modes())
            .map(|j| self.modes.value_si(j, x_m))
            .collect();
        Self::local(&shape, y)
    }

    /// dy/dt.
    pub fn rhs(&self, time_s: f64, y: &[f64], dy: &mut [f64]) {
        let n = self.n_modes();
        dy[..n].copy_from_slice(&y[n..]);
        for j in 0..n {
            let mut acc = -self.omegas_rad_s[j].powi(2) * y[j];
            for k in 0..n {
                acc -= self.damping_per_s[j * n + k] * y[n + k];
            }
            dy[n + j] = acc;
        }
        for term in &self.loads {
            let (angle, speed) = Self::local(&term.shape, y);
            let torque = term.load.torque(time_s, angle, speed);
            for j in 0..n {
                dy[n + j] += torque * term.shape[j];
            }
        }
    }

    /// ∂(dy/dt)/∂y, row-major 2n×2n.
    pub fn jacobian(&self, time_s: f64, y: &[f64]) -> Vec<f64> {
        let n = self.n_modes();
        let m = 2 * n;
        let mut jac = vec![0.0; m * m];
        for j in 0..n {
            jac[j * m + n + j] = 1.0;
            jac[(n + j) * m + j] = -self.omegas_rad_s[j].powi(2);
            for k in 0..n {
                jac[(n + j) * m + n + k] = -self.damping_per_s[j * n + k];
            }
        }
        for term in &self.loads {
            let (angle, speed) = Self::local(&term.shape, y);
            let (d_angle, d_speed) = term.load.partials(time_s, angle, speed);
            for j in 0..n {
                for k in 0..n {
                    jac[(n + j) * m + k] += term.shape[j] * d_angle * term.shape[k];
                    jac[(n + j) * m + n + k] += term.shape[j] * d_speed * term.shape[k];
                }
            }
        }
        jac
    }

    /// Static response ξ_j = Q_j/ω_j² to constant loads evaluated at rest (elastic modes only;
    /// `None` if a rigid mode is loaded: no static equilibrium exists).
    pub fn static_response(&self) -> Option<Vec<f64>> {
        let n = self.n_modes();
        let mut q = vec![0.0; n];
        for term in &self.loads {
            let torque = term.load.torque(0.0, 0.0, 0.0);
            for j in 0..n {
                q[j] += torque * term.shape[j];
            }
        }
        let mut xi = vec![0.0; n];
        for j in 0..n {
            let w2 = self.omegas_rad_s[j].powi(2);
            if w2 == 0.0 {
                if q[j].abs() > 0.0 {
                    return None;
                }
            } else {
                xi[j] = q[j] / w2;
            }
        }
        Some(xi)
    }
}
