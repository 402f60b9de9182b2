//! Concentrated torques on the shaft for the modal model of the continuous shaft (Eq. 23–25):
//! with SI-normalised modes Φ_j, a torque T_F at x_F enters mode j as T_F Φ_j(x_F):
//!
//! ```text
//! ξ̈_j + Σ_k d_jk ξ̇_k + ω_j² ξ_j = Σ_F T_F(t, θ(x_F), θ̇(x_F)) Φ_j(x_F)
//! θ(x, t) = Σ_j ξ_j(t) Φ_j(x)                                           (Eq. 25)
//! ```
//! The modal equations themselves are one of the two structures of the coupled bench
//! ([`crate::coupled::Structure::Modal`]); the torques here (a rubbing contact, an impulse,
//! friction at a point) are added to it as site torques.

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
