//! The smooth Stribeck-like bearing friction law Ψ2 (paper Eq. 4–7, ERRATA 9).
//!
//! ```text
//! Ψ2(η) = −λs + (λs − B) exp(αs η)      η ≤ −η1
//!       = −η³/2 + 3η/2                  |η| ≤ η1
//!       =  λs + (B − λs) exp(−αs η)      η ≥ η1
//! T_S(ω) = T_S0 Ψ2(ω/ω0)                (Eq. 4)
//! ```
//! η1 is the limit of the Newton sequence of Eq. 6 started at η0 = (1+√3)/2, and
//! B = λs + 3/(2αs)(η1² − 1) exp(αs η1) (Eq. 7). The law is odd, C¹ at ±η1 (not C²),
//! peaks at Ψ2(1) = 1 and tends to ±λs: T_S0 is the breakaway (peak) level and λs·T_S0
//! the sliding level (ERRATA 9).

use crate::error::ModelError;

/// Parameters of the shape function Ψ2 and the derived constants η1 and B.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Psi2 {
    /// Decay rate of the exponential branches (αs, dimensionless).
    pub alpha_s: f64,
    /// Sliding level as a fraction of the peak (λs, dimensionless).
    pub lambda_s: f64,
    /// Junction point between the cubic and the exponential branches (η1, Eq. 6).
    pub eta1: f64,
    /// Amplitude constant of the exponential branches (B, Eq. 7).
    pub b: f64,
    /// Newton iterations used to find η1.
    pub newton_iterations: usize,
}

impl Psi2 {
    /// Builds Ψ2 for (αs, λs); η1 by the Newton sequence of Eq. 6, B by Eq. 7.
    ///
    /// Rejects parameters for which the law does not exist: αs ≤ 0, λs outside (0, 1),
    /// or a Newton sequence that does not converge to a junction η1 > 1.
    pub fn new(alpha_s: f64, lambda_s: f64) -> Result<Self, ModelError> {
        if !(alpha_s.is_finite() && alpha_s > 0.0) {
            return Err(ModelError::invalid(
                "alpha_s",
                alpha_s,
                "must be finite and > 0",
            ));
        }
        if !(lambda_s.is_finite() && lambda_s > 0.0 && lambda_s < 1.0) {
            return Err(ModelError::invalid(
                "lambda_s",
                lambda_s,
                "must lie in (0, 1): the sliding level is below the peak",
            ));
        }
        // Eq. 6: p(η) = η³ + (3/αs) η² − 3η + (2λs − 3/αs)
        let p =
            |e: f64| e * e * e + 3.0 / alpha_s * e * e - 3.0 * e + (2.0 * lambda_s - 3.0 / alpha_s);
        let dp = |e: f64| 3.0 * e * e + 6.0 / alpha_s * e - 3.0;
        let mut eta = (1.0 + 3f64.sqrt()) / 2.0;
        let mut iterations = 0;
        loop {
            let step = p(eta) / dp(eta);
            eta -= step;
            iterations += 1;
            if step.abs() <= 1e-15 * eta.abs().max(1.0) {
                break;
            }
            if iterations >= 100 || !eta.is_finite() {
                return Err(ModelError::invalid(
                    "alpha_s/lambda_s",
                    alpha_s,
                    "the Newton sequence of Eq. 6 for eta1 does not converge",
                ));
            }
        }
        if eta <= 1.0 {
            return Err(ModelError::invalid(
                "alpha_s/lambda_s",
                alpha_s,
                "Eq. 6 gives eta1 <= 1: the cubic branch would not contain the peak at eta = 1",
            ));
        }
        let b = lambda_s + 1.5 / alpha_s * (eta * eta - 1.0) * (alpha_s * eta).exp();
        Ok(Self {
            alpha_s,
            lambda_s,
            eta1: eta,
            b,
            newton_iterations: iterations,
        })
    }

    /// Ψ2(η) (Eq. 5).
    pub fn value(&self, eta: f64) -> f64 {
        let a = eta.abs();
        let v = if a <= self.eta1 {
            -0.5 * a * a * a + 1.5 * a
        } else {
            self.lambda_s + (self.b - self.lambda_s) * decay(self.alpha_s * a)
        };
        v.copysign(eta)
    }

    /// dΨ2/dη (even function; continuous at ±η1).
    pub fn slope(&self, eta: f64) -> f64 {
        let a = eta.abs();
        if a <= self.eta1 {
            -1.5 * a * a + 1.5
        } else {
            -self.alpha_s * (self.b - self.lambda_s) * decay(self.alpha_s * a)
        }
    }

    /// Ψ2 and its slope together.
    pub fn value_and_slope(&self, eta: f64) -> (f64, f64) {
        (self.value(eta), self.slope(eta))
    }
}

/// exp(−x), with the zero that exp returns below −746 given without calling it: the bench's
/// speed scale ω0 = 1e-4 π rad/s puts a sliding bearing at αs ω/ω0 ~ 1e4, and libm's underflow
/// path (which sets errno) is slow.
fn decay(x: f64) -> f64 {
    if x > 746.0 {
        0.0
    } else {
        (-x).exp()
    }
}

/// A bearing or contact friction torque T_S(ω) = T_S0 Ψ2(ω/ω0) (Eq. 4), SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionTorque {
    /// Peak (breakaway) torque T_S0 [N·m].
    pub level_n_m: f64,
    /// Speed scale ω0 [rad/s]: Ψ2 peaks at ω = ω0.
    pub speed_scale_rad_s: f64,
    /// The shape function.
    pub shape: Psi2,
}

impl FrictionTorque {
    /// Rejects a negative level or a non-positive speed scale.
    pub fn new(level_n_m: f64, speed_scale_rad_s: f64, shape: Psi2) -> Result<Self, ModelError> {
        if !(level_n_m.is_finite() && level_n_m >= 0.0) {
            return Err(ModelError::invalid(
                "friction level",
                level_n_m,
                "must be finite and >= 0",
            ));
        }
        if !(speed_scale_rad_s.is_finite() && speed_scale_rad_s > 0.0) {
            return Err(ModelError::invalid(
                "omega0",
                speed_scale_rad_s,
                "must be finite and > 0",
            ));
        }
        Ok(Self {
            level_n_m,
            speed_scale_rad_s,
            shape,
        })
    }

    /// Friction torque [N·m] at speed ω [rad/s]; it opposes ω when subtracted in Newton's law.
    pub fn torque(&self, speed_rad_s: f64) -> f64 {
        self.level_n_m * self.shape.value(speed_rad_s / self.speed_scale_rad_s)
    }

    /// dT_S/dω [N·m·s/rad].
    pub fn torque_slope(&self, speed_rad_s: f64) -> f64 {
        self.level_n_m / self.speed_scale_rad_s
            * self.shape.slope(speed_rad_s / self.speed_scale_rad_s)
    }
}
