//! The surface's input: the set-point program the top drive follows and its PI speed
//! controller with the torque limit.

use super::TopDrive;
use crate::error::ModelError;

/// A set-point program: piecewise linear through (t, Ω) points, constant outside; a repeated
/// time is a step.
#[derive(Debug, Clone, PartialEq)]
pub struct SetpointProgram {
    /// (time [s], speed [rad/s]), times non-decreasing.
    pub points: Vec<(f64, f64)>,
}

impl SetpointProgram {
    /// A ramp from 0 at t = 0 to `speed_rad_s` at `ramp_s`, then constant.
    pub fn ramp(speed_rad_s: f64, ramp_s: f64) -> Self {
        Self {
            points: vec![(0.0, 0.0), (ramp_s, speed_rad_s)],
        }
    }

    /// Constant speed.
    pub fn constant(speed_rad_s: f64) -> Self {
        Self {
            points: vec![(0.0, speed_rad_s)],
        }
    }

    /// Rejects an empty program, non-finite values or decreasing times.
    pub fn validate(&self) -> Result<(), ModelError> {
        if self.points.is_empty() {
            return Err(ModelError::invalid(
                "setpoint.points",
                0.0,
                "needs at least one point",
            ));
        }
        for w in self.points.windows(2) {
            if w[1].0 < w[0].0 {
                return Err(ModelError::invalid(
                    "setpoint.time_s",
                    w[1].0,
                    "times must not decrease",
                ));
            }
        }
        for (t, v) in &self.points {
            if !(t.is_finite() && v.is_finite()) {
                return Err(ModelError::invalid("setpoint", *v, "values must be finite"));
            }
        }
        Ok(())
    }

    /// Ω_set(t) [rad/s] (right-continuous at steps).
    pub fn at(&self, t: f64) -> f64 {
        let p = &self.points;
        if t < p[0].0 {
            return p[0].1;
        }
        let mut k = p.len() - 1;
        while k > 0 && p[k].0 > t {
            k -= 1;
        }
        if k + 1 < p.len() && p[k + 1].0 > p[k].0 {
            let w = (t - p[k].0) / (p[k + 1].0 - p[k].0);
            p[k].1 + w * (p[k + 1].1 - p[k].1)
        } else {
            p[k].1
        }
    }

    /// Times where the program has a kink or step (phase boundaries of the integration).
    pub fn breakpoints(&self) -> Vec<f64> {
        self.points.iter().map(|p| p.0).collect()
    }
}

/// The PI speed controller with its torque limit at surface speed ω_0 and integral z:
/// (τ, whether the integral runs, ∂τ/∂ω_0, ∂τ/∂z); τ = sat_{±τmax}(k_p e + k_i z), e = Ω_set − ω_0,
/// the integral stopped while saturated outward (conditional integration).
pub fn pi_controller(
    drive: &TopDrive,
    setpoint: &SetpointProgram,
    t: f64,
    surface_speed_rad_s: f64,
    integral: f64,
) -> (f64, bool, f64, f64) {
    let e = setpoint.at(t) - surface_speed_rad_s;
    let raw =
        drive.proportional_gain_n_m_s_per_rad * e + drive.integral_gain_n_m_per_rad * integral;
    let lim = drive.torque_limit_n_m;
    if raw.abs() <= lim {
        (
            raw,
            true,
            -drive.proportional_gain_n_m_s_per_rad,
            drive.integral_gain_n_m_per_rad,
        )
    } else {
        (lim.copysign(raw), e * raw < 0.0, 0.0, 0.0)
    }
}
