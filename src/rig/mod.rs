//! The UFRJ stick-slip test rig (Real et al., J. Pet. Sci. Eng. 170 (2018) 755–762) as a
//! one-degree-of-freedom torsional plant driven kinematically at the top.
//!
//! ```text
//! dφ/dt   = ω_top(t) − ω_b                                  (twist of the shaft)
//! J dω_b/dt = k φ + c (ω_top − ω_b) − T_f(ω_b, W(t))          (bit inertia)
//! T_f     = W μ_s tanh(ω_b/ω_ε) [r + (1 − r) exp(−(ω_b/ω_th)²)] + c_b ω_b
//! T_s     = k φ + c (ω_top − ω_b)                             (the torque sensor above the bit)
//! ```
//! ω_top(t) and the weight on bit W(t) are the measured channels (linear between samples), not
//! modelled: the motor and its controller are outside the model, and the top speed's glitches
//! are masked before it drives the plant ([`hygiene`]). The friction law is the string's smooth
//! Coulomb–Stribeck law ([`crate::drillstring::wall_friction::CoulombStribeck`]: same form, μ_s
//! here an effective radius times the friction coefficient [m], so that W μ_s is a torque) with
//! an optional viscous term c_b at the bit. Outputs: the bit speed ω_b and the torque T_s.
//! Every state, output and parameter in SI.

pub mod hygiene;
pub mod identify;

use std::sync::Arc;

use crate::drillstring::wall_friction::{CoulombStribeck, SpeedFrictionLaw};
use crate::error::ModelError;

/// The friction law's form (the model-selection candidates).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BitLawForm {
    /// r = 1: a regularized Coulomb law (μ_s only).
    Coulomb,
    /// μ_s, r, ω_th: Coulomb with a Stribeck drop.
    Stribeck,
    /// Stribeck plus a viscous torque c_b ω_b.
    StribeckViscous,
}

impl BitLawForm {
    /// Every form, simplest first.
    pub const ALL: [BitLawForm; 3] = [Self::Coulomb, Self::Stribeck, Self::StribeckViscous];

    /// The name a study file uses.
    pub fn name(self) -> &'static str {
        match self {
            Self::Coulomb => "coulomb",
            Self::Stribeck => "stribeck",
            Self::StribeckViscous => "stribeck_viscous",
        }
    }

    /// The law's parameters that are free under this form.
    pub fn parameters(self) -> &'static [RigParameter] {
        use RigParameter::*;
        match self {
            Self::Coulomb => &[FrictionRadius],
            Self::Stribeck => &[FrictionRadius, DynamicRatio, ThresholdSpeed],
            Self::StribeckViscous => &[
                FrictionRadius,
                DynamicRatio,
                ThresholdSpeed,
                BitViscousDamping,
            ],
        }
    }
}

/// A parameter of the rig model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RigParameter {
    /// k [N·m/rad].
    ShaftStiffness,
    /// J [kg·m²].
    BitInertia,
    /// c [N·m·s/rad].
    ShaftDamping,
    /// μ_s [m]: static friction torque per newton of weight on bit.
    FrictionRadius,
    /// r = μ_d/μ_s [-].
    DynamicRatio,
    /// ω_th [rad/s].
    ThresholdSpeed,
    /// c_b [N·m·s/rad].
    BitViscousDamping,
    /// φ(t0) [rad], the twist at the start of the window.
    InitialTwist,
}

impl RigParameter {
    /// Every parameter, in state-derivative order.
    pub const ALL: [RigParameter; 8] = [
        Self::ShaftStiffness,
        Self::BitInertia,
        Self::ShaftDamping,
        Self::FrictionRadius,
        Self::DynamicRatio,
        Self::ThresholdSpeed,
        Self::BitViscousDamping,
        Self::InitialTwist,
    ];
}

/// The rig's parameters (module docs).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigModel {
    /// k [N·m/rad].
    pub shaft_stiffness_n_m_per_rad: f64,
    /// J [kg·m²].
    pub bit_inertia_kg_m2: f64,
    /// c [N·m·s/rad].
    pub shaft_damping_n_m_s_per_rad: f64,
    /// μ_s [m].
    pub friction_radius_m: f64,
    /// r [-] (1 under the Coulomb form).
    pub dynamic_ratio: f64,
    /// ω_th [rad/s].
    pub threshold_speed_rad_s: f64,
    /// ω_ε [rad/s], the regularization of the jump at ω = 0 (held, not estimated).
    pub regularization_speed_rad_s: f64,
    /// c_b [N·m·s/rad] (0 unless the form has it).
    #[serde(default)]
    pub bit_viscous_damping_n_m_s_per_rad: f64,
}

impl RigModel {
    /// Rejects non-positive inertia, stiffness or speeds, negative damping or friction, and a
    /// ratio outside (0, 1.5] (above 1 the law rises with speed, a velocity-strengthening bit).
    pub fn validate(&self) -> Result<(), ModelError> {
        let positive = [
            (
                "shaft_stiffness_n_m_per_rad",
                self.shaft_stiffness_n_m_per_rad,
            ),
            ("bit_inertia_kg_m2", self.bit_inertia_kg_m2),
            ("threshold_speed_rad_s", self.threshold_speed_rad_s),
            (
                "regularization_speed_rad_s",
                self.regularization_speed_rad_s,
            ),
        ];
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(ModelError::invalid(k, v, "must be finite and > 0"));
            }
        }
        for (k, v) in [
            (
                "shaft_damping_n_m_s_per_rad",
                self.shaft_damping_n_m_s_per_rad,
            ),
            ("friction_radius_m", self.friction_radius_m),
            (
                "bit_viscous_damping_n_m_s_per_rad",
                self.bit_viscous_damping_n_m_s_per_rad,
            ),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ModelError::invalid(k, v, "must be finite and >= 0"));
            }
        }
        if !(self.dynamic_ratio > 0.0 && self.dynamic_ratio <= 1.5) {
            return Err(ModelError::invalid(
                "dynamic_ratio",
                self.dynamic_ratio,
                "must lie in (0, 1.5]",
            ));
        }
        Ok(())
    }

    /// The value of a parameter (the initial twist is not the model's: NaN).
    pub fn value(&self, p: RigParameter) -> f64 {
        use RigParameter::*;
        match p {
            ShaftStiffness => self.shaft_stiffness_n_m_per_rad,
            BitInertia => self.bit_inertia_kg_m2,
            ShaftDamping => self.shaft_damping_n_m_s_per_rad,
            FrictionRadius => self.friction_radius_m,
            DynamicRatio => self.dynamic_ratio,
            ThresholdSpeed => self.threshold_speed_rad_s,
            BitViscousDamping => self.bit_viscous_damping_n_m_s_per_rad,
            InitialTwist => f64::NAN,
        }
    }

    /// Sets a parameter (the initial twist is not the model's: ignored).
    pub fn set(&mut self, p: RigParameter, v: f64) {
        use RigParameter::*;
        match p {
            ShaftStiffness => self.shaft_stiffness_n_m_per_rad = v,
            BitInertia => self.bit_inertia_kg_m2 = v,
            ShaftDamping => self.shaft_damping_n_m_s_per_rad = v,
            FrictionRadius => self.friction_radius_m = v,
            DynamicRatio => self.dynamic_ratio = v,
            ThresholdSpeed => self.threshold_speed_rad_s = v,
            BitViscousDamping => self.bit_viscous_damping_n_m_s_per_rad = v,
            InitialTwist => {}
        }
    }

    /// The law as the shared Coulomb–Stribeck shape.
    pub fn law(&self) -> CoulombStribeck {
        CoulombStribeck {
            static_coefficient: self.friction_radius_m,
            dynamic_ratio: self.dynamic_ratio,
            threshold_speed_rad_s: self.threshold_speed_rad_s,
            regularization_speed_rad_s: self.regularization_speed_rad_s,
        }
    }

    /// T_f(ω, W) and ∂T_f/∂ω.
    pub fn friction(&self, w: f64, weight_n: f64) -> (f64, f64) {
        let (s, ds) = self.law().shape_and_slope(w);
        let cb = self.bit_viscous_damping_n_m_s_per_rad;
        let a = weight_n * self.friction_radius_m;
        (a * s + cb * w, a * ds + cb)
    }

    /// ∂T_f/∂p at (ω, W) for the law's parameters (0 for the others).
    pub fn friction_derivative(&self, p: RigParameter, w: f64, weight_n: f64) -> f64 {
        let t = (w / self.regularization_speed_rad_s).tanh();
        let q = w / self.threshold_speed_rad_s;
        let e = if q * q > 40.0 { 0.0 } else { (-q * q).exp() };
        let r = self.dynamic_ratio;
        let a = weight_n * self.friction_radius_m;
        match p {
            RigParameter::FrictionRadius => weight_n * t * (r + (1.0 - r) * e),
            RigParameter::DynamicRatio => a * t * (1.0 - e),
            // ∂e/∂ω_th = e · 2q²/ω_th
            RigParameter::ThresholdSpeed => {
                a * t * (1.0 - r) * e * 2.0 * q * q / self.threshold_speed_rad_s
            }
            RigParameter::BitViscousDamping => w,
            _ => 0.0,
        }
    }
}

/// The measured inputs of a window: ω_top and W at the sample times (linear between).
#[derive(Debug, Clone, PartialEq)]
pub struct RigInput {
    /// t [s], uniform.
    pub time_s: Arc<Vec<f64>>,
    /// ω_top [rad/s] (glitches masked).
    pub top_speed_rad_s: Arc<Vec<f64>>,
    /// W [N].
    pub weight_on_bit_n: Arc<Vec<f64>>,
}

impl RigInput {
    /// (ω_top, W) at time t (held beyond the ends).
    pub fn at(&self, t: f64) -> (f64, f64) {
        let ts = &self.time_s;
        let n = ts.len();
        if n < 2 || t <= ts[0] {
            return (self.top_speed_rad_s[0], self.weight_on_bit_n[0]);
        }
        let dt = (ts[n - 1] - ts[0]) / (n - 1) as f64;
        let x = (t - ts[0]) / dt;
        let i = (x.floor() as usize).min(n - 2);
        let a = (x - i as f64).clamp(0.0, 1.0);
        let lerp = |v: &[f64]| v[i] * (1.0 - a) + v[i + 1] * a;
        (lerp(&self.top_speed_rad_s), lerp(&self.weight_on_bit_n))
    }
}

/// dy/dt of y = (φ, ω_b).
pub fn rhs(m: &RigModel, input: &RigInput, t: f64, y: &[f64], dy: &mut [f64]) {
    let (wt, weight) = input.at(t);
    let (tf, _) = m.friction(y[1], weight);
    dy[0] = wt - y[1];
    dy[1] = (m.shaft_stiffness_n_m_per_rad * y[0] + m.shaft_damping_n_m_s_per_rad * (wt - y[1])
        - tf)
        / m.bit_inertia_kg_m2;
}

/// (∂f/∂y) v.
pub fn jacobian_times(
    m: &RigModel,
    input: &RigInput,
    t: f64,
    y: &[f64],
    v: &[f64],
    out: &mut [f64],
) {
    let (_, weight) = input.at(t);
    let (_, dtf) = m.friction(y[1], weight);
    let j = m.bit_inertia_kg_m2;
    out[0] = -v[1];
    out[1] =
        (m.shaft_stiffness_n_m_per_rad * v[0] - (m.shaft_damping_n_m_s_per_rad + dtf) * v[1]) / j;
}

/// ∂f/∂p (the initial twist enters through y(t0) only: 0).
pub fn parameter_derivative(
    m: &RigModel,
    input: &RigInput,
    p: RigParameter,
    t: f64,
    y: &[f64],
    out: &mut [f64],
) {
    let (wt, weight) = input.at(t);
    let j = m.bit_inertia_kg_m2;
    out[0] = 0.0;
    out[1] = match p {
        RigParameter::ShaftStiffness => y[0] / j,
        RigParameter::ShaftDamping => (wt - y[1]) / j,
        RigParameter::BitInertia => {
            let mut dy = [0.0; 2];
            rhs(m, input, t, y, &mut dy);
            -dy[1] / j
        }
        RigParameter::InitialTwist => 0.0,
        law => -m.friction_derivative(law, y[1], weight) / j,
    };
}

/// The sensor torque T_s = k φ + c (ω_top − ω_b) at time t.
pub fn shaft_torque(m: &RigModel, input: &RigInput, t: f64, y: &[f64]) -> f64 {
    let (wt, _) = input.at(t);
    m.shaft_stiffness_n_m_per_rad * y[0] + m.shaft_damping_n_m_s_per_rad * (wt - y[1])
}
