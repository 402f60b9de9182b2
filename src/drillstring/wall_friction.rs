//! Speed-dependent friction laws behind one interface ([`SpeedFrictionLaw`]): the bench's Ψ2
//! (paper Eq. 4–7) and the smooth Coulomb–Stribeck law of the field strings. Either can act as
//! a concentrated torque on the bench ([`LawTorque`], a [`ConcentratedTorque`]) or along a
//! string (wall friction, tight spots).
//!
//! ```text
//! Coulomb–Stribeck:  μ(ω)/μ_s = tanh(ω/ω_ε) · [r + (1 − r) exp(−(ω/ω_th)²)]
//! ```
//! μ_s the static coefficient, r = μ_d/μ_s the dynamic ratio, ω_th the threshold speed of the
//! published code (static friction below it, dynamic above: here a Gaussian Stribeck decay of
//! that width), ω_ε the regularization of the Coulomb jump at ω = 0 (drillprobe's choice; the
//! published code switches between stick and slip instead).

use std::sync::Arc;

use crate::continuous::modal::ConcentratedTorque;
use crate::error::ModelError;
use crate::friction::FrictionTorque;

/// A friction law as a shape: the torque is `level × shape(ω)`, with the shape ≈ 1 at
/// breakaway (static) and odd in ω.
pub trait SpeedFrictionLaw: Send + Sync + std::fmt::Debug {
    /// (shape(ω), d shape/dω [s/rad]).
    fn shape_and_slope(&self, speed_rad_s: f64) -> (f64, f64);
    /// A short name for tables.
    fn name(&self) -> &'static str;
}

/// The smooth Coulomb–Stribeck law (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoulombStribeck {
    /// μ_s, static coefficient (multiplies the normal force).
    pub static_coefficient: f64,
    /// r = μ_d/μ_s.
    pub dynamic_ratio: f64,
    /// ω_th [rad/s].
    pub threshold_speed_rad_s: f64,
    /// ω_ε [rad/s].
    pub regularization_speed_rad_s: f64,
}

impl CoulombStribeck {
    /// μ_s = 0: no wall friction (the bench).
    pub fn frictionless() -> Self {
        Self {
            static_coefficient: 0.0,
            dynamic_ratio: 1.0,
            threshold_speed_rad_s: 1.0,
            regularization_speed_rad_s: 0.05,
        }
    }

    /// Rejects a negative coefficient, a ratio outside (0, 1], non-positive speeds, and a
    /// regularization not well below the threshold (the law would lose its static peak).
    pub fn validate(&self) -> Result<(), ModelError> {
        if !(self.static_coefficient.is_finite() && self.static_coefficient >= 0.0) {
            return Err(ModelError::invalid(
                "wall_friction.static_coefficient",
                self.static_coefficient,
                "must be finite and >= 0",
            ));
        }
        if !(self.dynamic_ratio > 0.0 && self.dynamic_ratio <= 1.0) {
            return Err(ModelError::invalid(
                "wall_friction.dynamic_ratio",
                self.dynamic_ratio,
                "must lie in (0, 1]: dynamic friction is at most the static one",
            ));
        }
        for (k, v) in [
            (
                "wall_friction.threshold_speed_rad_s",
                self.threshold_speed_rad_s,
            ),
            (
                "wall_friction.regularization_speed_rad_s",
                self.regularization_speed_rad_s,
            ),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ModelError::invalid(k, v, "must be finite and > 0"));
            }
        }
        if self.regularization_speed_rad_s > 0.2 * self.threshold_speed_rad_s {
            return Err(ModelError::invalid(
                "wall_friction.regularization_speed_rad_s",
                self.regularization_speed_rad_s,
                format!(
                    "must be at most a fifth of the threshold speed ({} rad/s), or the static peak is smoothed away",
                    self.threshold_speed_rad_s
                ),
            ));
        }
        Ok(())
    }

    /// ∂shape/∂r at ω: ∂/∂r of tanh(ω/ω_ε)[r + (1 − r)e^{−(ω/ω_th)²}] = tanh(ω/ω_ε)(1 − e^{−(ω/ω_th)²}).
    pub fn shape_ratio_derivative(&self, speed_rad_s: f64) -> f64 {
        let t = (speed_rad_s / self.regularization_speed_rad_s).tanh();
        let q = speed_rad_s / self.threshold_speed_rad_s;
        t * (1.0 - (-q * q).exp())
    }

    /// μ(ω) and dμ/dω.
    pub fn coefficient_and_slope(&self, speed_rad_s: f64) -> (f64, f64) {
        let (f, df) = self.shape_and_slope(speed_rad_s);
        (self.static_coefficient * f, self.static_coefficient * df)
    }
}

impl SpeedFrictionLaw for CoulombStribeck {
    fn shape_and_slope(&self, w: f64) -> (f64, f64) {
        let r = self.dynamic_ratio;
        let u = w / self.regularization_speed_rad_s;
        let t = u.tanh();
        let q = w / self.threshold_speed_rad_s;
        // e^{−q²} < 4.3e-18 beyond q² = 40: below half an ulp of g ≥ r, so g is unchanged and
        // the slope moves by < 1e-16 of the threshold's scale; one exp saved per sliding node
        let e = if q * q > 40.0 { 0.0 } else { (-q * q).exp() };
        let g = r + (1.0 - r) * e;
        let dg = (1.0 - r) * e * (-2.0 * q / self.threshold_speed_rad_s);
        let dt = (1.0 - t * t) / self.regularization_speed_rad_s;
        (t * g, dt * g + t * dg)
    }
    fn name(&self) -> &'static str {
        "coulomb_stribeck"
    }
}

/// Ψ2 as a [`SpeedFrictionLaw`]: shape(ω) = Ψ2(ω/ω0) (peak 1 at ω0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Psi2Law(pub FrictionTorque);

impl SpeedFrictionLaw for Psi2Law {
    fn shape_and_slope(&self, w: f64) -> (f64, f64) {
        let f = self.0;
        let eta = w / f.speed_scale_rad_s;
        (f.shape.value(eta), f.shape.slope(eta) / f.speed_scale_rad_s)
    }
    fn name(&self) -> &'static str {
        "psi2"
    }
}

/// A concentrated friction torque −level·shape(ω) at a position, with any law: a bench
/// contact with the Coulomb–Stribeck law, or a tight spot with Ψ2.
#[derive(Debug, Clone)]
pub struct LawTorque {
    /// Where it acts [m from the drive end].
    pub position_m: f64,
    /// Level (static/peak torque) [N·m].
    pub level_n_m: f64,
    /// The law.
    pub law: Arc<dyn SpeedFrictionLaw>,
}

impl ConcentratedTorque for LawTorque {
    fn position_m(&self) -> f64 {
        self.position_m
    }
    fn torque(&self, _t: f64, _angle: f64, speed: f64) -> f64 {
        -self.level_n_m * self.law.shape_and_slope(speed).0
    }
    fn partials(&self, _t: f64, _angle: f64, speed: f64) -> (f64, f64) {
        (0.0, -self.level_n_m * self.law.shape_and_slope(speed).1)
    }
}
