//! Bench parameters the inverse problems estimate, with ∂f/∂p of the coupled right-hand side.
//! Every one of them enters f linearly, so ∂f/∂p is the term it multiplies:
//!
//! ```text
//! R:       ∂i̇/∂R = −i/L                 k_e:  ∂i̇/∂k_e = −n_R ω_d/L
//! k_t:     ∂(Mq̈)/∂k_t = b_d n_R i       T_S0,k: ∂(Mq̈)/∂T_S0,k = −b_k Ψ2(ω_k/ω0)
//! C_m:     ∂(Mq̈)/∂C_m = −b_d n_R² ω_d   D:    ∂(Mq̈)/∂D = −(C/D) q̇ (shaft damping ∝ D)
//! ```
//! With the exact lock the projection P M⁻¹ is applied to ∂(Mq̈)/∂p as to the forces.

use serde::{Deserialize, Serialize};

use super::{CoupledBench, RotorConstraint, Structure};

/// An estimable parameter of the coupled bench (SI).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BenchParameter {
    /// R [Ω].
    ArmatureResistanceOhm,
    /// k_t [N·m/A].
    TorqueConstantNmPerA,
    /// k_e [V·s/rad].
    BackEmfConstantVsPerRad,
    /// T_S0,3, drive bearing [N·m].
    DriveFrictionNm,
    /// T_S0,2, J2 bearing [N·m].
    Rotor2FrictionNm,
    /// T_S0,1, J1 bearing [N·m].
    Rotor1FrictionNm,
    /// C_m, motor viscous damping (motor side) [N·m·s/rad].
    MotorDampingNmsPerRad,
    /// D, shaft damping [N·s] (scales every shaft damper).
    ShaftDampingNs,
    /// ω0 of the bearings' Ψ2 law [rad/s] (shared by the three bearings).
    FrictionSpeedScaleRadS,
    /// α_s of the bearings' Ψ2 law.
    FrictionAlphaS,
    /// λ_s of the bearings' Ψ2 law (sliding / breakaway ratio).
    FrictionLambdaS,
    /// x_c of the k-th rubbing contact [m].
    ContactPositionM(usize),
    /// T_c0 of the k-th rubbing contact [N·m].
    ContactLevelNm(usize),
}

const CONTACT_POSITION_NAMES: [&str; 4] = [
    "contact1_position_m",
    "contact2_position_m",
    "contact3_position_m",
    "contact4_position_m",
];
const CONTACT_LEVEL_NAMES: [&str; 4] = [
    "contact1_level_n_m",
    "contact2_level_n_m",
    "contact3_level_n_m",
    "contact4_level_n_m",
];

/// At most this many contacts can be named as unknowns.
pub const MAX_CONTACTS: usize = 4;

impl BenchParameter {
    /// Every parameter.
    pub const ALL: [BenchParameter; 11] = [
        Self::ArmatureResistanceOhm,
        Self::TorqueConstantNmPerA,
        Self::BackEmfConstantVsPerRad,
        Self::DriveFrictionNm,
        Self::Rotor2FrictionNm,
        Self::Rotor1FrictionNm,
        Self::MotorDampingNmsPerRad,
        Self::ShaftDampingNs,
        Self::FrictionSpeedScaleRadS,
        Self::FrictionAlphaS,
        Self::FrictionLambdaS,
    ];

    /// The code name (as in study files and tables).
    pub fn name(&self) -> &'static str {
        match self {
            Self::ArmatureResistanceOhm => "armature_resistance_ohm",
            Self::TorqueConstantNmPerA => "torque_constant_n_m_per_a",
            Self::BackEmfConstantVsPerRad => "back_emf_constant_v_s_per_rad",
            Self::DriveFrictionNm => "drive_friction_n_m",
            Self::Rotor2FrictionNm => "rotor2_friction_n_m",
            Self::Rotor1FrictionNm => "rotor1_friction_n_m",
            Self::MotorDampingNmsPerRad => "motor_damping_n_m_s_per_rad",
            Self::ShaftDampingNs => "distributed_damping_n_s",
            Self::FrictionSpeedScaleRadS => "friction_speed_scale_rad_s",
            Self::FrictionAlphaS => "friction_alpha_s",
            Self::FrictionLambdaS => "friction_lambda_s",
            Self::ContactPositionM(k) => CONTACT_POSITION_NAMES[(*k).min(MAX_CONTACTS - 1)],
            Self::ContactLevelNm(k) => CONTACT_LEVEL_NAMES[(*k).min(MAX_CONTACTS - 1)],
        }
    }

    /// The SI unit.
    pub fn unit(&self) -> &'static str {
        match self {
            Self::ArmatureResistanceOhm => "ohm",
            Self::TorqueConstantNmPerA => "N m/A",
            Self::BackEmfConstantVsPerRad => "V s/rad",
            Self::DriveFrictionNm | Self::Rotor2FrictionNm | Self::Rotor1FrictionNm => "N m",
            Self::MotorDampingNmsPerRad => "N m s/rad",
            Self::ShaftDampingNs => "N s",
            Self::FrictionSpeedScaleRadS => "rad/s",
            Self::FrictionAlphaS | Self::FrictionLambdaS => "1",
            Self::ContactPositionM(_) => "m",
            Self::ContactLevelNm(_) => "N m",
        }
    }

    /// The paper's symbol.
    pub fn symbol(&self) -> &'static str {
        match self {
            Self::ArmatureResistanceOhm => "R",
            Self::TorqueConstantNmPerA => "k_t",
            Self::BackEmfConstantVsPerRad => "k_e",
            Self::DriveFrictionNm => "T_S0,3",
            Self::Rotor2FrictionNm => "T_S0,2",
            Self::Rotor1FrictionNm => "T_S0,1",
            Self::MotorDampingNmsPerRad => "C_m",
            Self::ShaftDampingNs => "D",
            Self::FrictionSpeedScaleRadS => "omega_0",
            Self::FrictionAlphaS => "alpha_s",
            Self::FrictionLambdaS => "lambda_s",
            Self::ContactPositionM(_) => "x_c",
            Self::ContactLevelNm(_) => "T_c0",
        }
    }

    /// Parses a code name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == name)
            .or_else(|| {
                (0..MAX_CONTACTS).find_map(|k| {
                    if CONTACT_POSITION_NAMES[k] == name {
                        Some(Self::ContactPositionM(k))
                    } else if CONTACT_LEVEL_NAMES[k] == name {
                        Some(Self::ContactLevelNm(k))
                    } else {
                        None
                    }
                })
            })
    }

    /// Its value in `model`.
    pub fn get(&self, model: &CoupledBench) -> f64 {
        match self {
            Self::ArmatureResistanceOhm => model.armature_resistance_ohm,
            Self::TorqueConstantNmPerA => model.torque_constant_n_m_per_a,
            Self::BackEmfConstantVsPerRad => model.back_emf_constant_v_s_per_rad,
            Self::DriveFrictionNm => model.drive_friction.level_n_m,
            Self::Rotor2FrictionNm => model.rotor2_friction.level_n_m,
            Self::Rotor1FrictionNm => model.rotor1_friction.level_n_m,
            Self::MotorDampingNmsPerRad => {
                model.reflected_motor_damping_n_m_s / model.gear_ratio.powi(2)
            }
            Self::ShaftDampingNs => model.shaft_damping_n_s,
            Self::FrictionSpeedScaleRadS => model.drive_friction.speed_scale_rad_s,
            Self::FrictionAlphaS => model.drive_friction.shape.alpha_s,
            Self::FrictionLambdaS => model.drive_friction.shape.lambda_s,
            Self::ContactPositionM(k) => {
                model.contacts().get(*k).map_or(f64::NAN, |c| c.position_m)
            }
            Self::ContactLevelNm(k) => model
                .contacts()
                .get(*k)
                .map_or(f64::NAN, |c| c.law.level_n_m),
        }
    }

    /// Sets its value in `model` (the shaft damping rescales every shaft damper).
    pub fn set(&self, model: &mut CoupledBench, value: f64) {
        match self {
            Self::ArmatureResistanceOhm => model.armature_resistance_ohm = value,
            Self::TorqueConstantNmPerA => model.torque_constant_n_m_per_a = value,
            Self::BackEmfConstantVsPerRad => model.back_emf_constant_v_s_per_rad = value,
            Self::DriveFrictionNm => model.drive_friction.level_n_m = value,
            Self::Rotor2FrictionNm => model.rotor2_friction.level_n_m = value,
            Self::Rotor1FrictionNm => model.rotor1_friction.level_n_m = value,
            Self::MotorDampingNmsPerRad => {
                model.reflected_motor_damping_n_m_s = value * model.gear_ratio.powi(2)
            }
            Self::ShaftDampingNs => {
                let old = model.shaft_damping_n_s;
                let scale = if old > 0.0 { value / old } else { 0.0 };
                match &mut model.structure {
                    Structure::Chain {
                        dampers_n_m_s,
                        ground_dampers_n_m_s,
                        ..
                    } => {
                        dampers_n_m_s.iter_mut().for_each(|c| *c *= scale);
                        ground_dampers_n_m_s.iter_mut().for_each(|c| *c *= scale);
                    }
                    Structure::Modal { damping_per_s, .. } => {
                        damping_per_s.iter_mut().for_each(|c| *c *= scale)
                    }
                }
                model.shaft_damping_n_s = value;
            }
            Self::FrictionSpeedScaleRadS => {
                for law in bearing_laws(model) {
                    law.speed_scale_rad_s = value;
                }
            }
            Self::FrictionAlphaS | Self::FrictionLambdaS => {
                let shape = model.drive_friction.shape;
                let (a, l) = match self {
                    Self::FrictionAlphaS => (value, shape.lambda_s),
                    _ => (shape.alpha_s, value),
                };
                // an invalid (α_s, λ_s) keeps the old law; bounds in the study keep it valid
                if let Ok(new) = crate::friction::Psi2::new(a, l) {
                    for law in bearing_laws(model) {
                        law.shape = new;
                    }
                }
            }
            Self::ContactPositionM(k) => {
                if let Some(mut c) = model.contacts().get(*k).copied() {
                    c.position_m = value;
                    model.set_contact(*k, c);
                }
            }
            Self::ContactLevelNm(k) => {
                if let Some(mut c) = model.contacts().get(*k).copied() {
                    c.law.level_n_m = value;
                    model.set_contact(*k, c);
                }
            }
        }
    }
}

impl CoupledBench {
    /// out = ∂(dy/dt)/∂p at (t, y) (zero rows for q and the energy integrals).
    pub fn parameter_derivative(
        &self,
        p: BenchParameter,
        t: f64,
        y: &[f64],
        c: RotorConstraint,
        out: &mut [f64],
    ) {
        let n = self.structure.n();
        out.iter_mut().for_each(|v| *v = 0.0);
        let (qd, current) = (&y[n..2 * n], y[2 * n]);
        let wd = self.drive.dot(qd);
        let l = self.armature_inductance_h;
        {
            let force = &mut out[n..2 * n];
            match p {
                BenchParameter::ArmatureResistanceOhm | BenchParameter::BackEmfConstantVsPerRad => {
                }
                BenchParameter::TorqueConstantNmPerA => {
                    self.drive.add_scaled(self.gear_ratio * current, force)
                }
                BenchParameter::DriveFrictionNm => self
                    .drive
                    .add_scaled(-unit_torque(&self.drive_friction, wd), force),
                BenchParameter::Rotor2FrictionNm => self.rotor2.add_scaled(
                    -unit_torque(&self.rotor2_friction, self.rotor2.dot(qd)),
                    force,
                ),
                BenchParameter::Rotor1FrictionNm => self.rotor1.add_scaled(
                    -unit_torque(&self.rotor1_friction, self.rotor1.dot(qd)),
                    force,
                ),
                BenchParameter::MotorDampingNmsPerRad => {
                    self.drive.add_scaled(-self.gear_ratio.powi(2) * wd, force)
                }
                BenchParameter::ContactLevelNm(k) => {
                    if let Some(site) = self.contact_site(k) {
                        let c = site.contact.expect("a contact");
                        let w = site.shape.dot(qd);
                        if c.active(t) {
                            site.shape.add_scaled(-unit_torque(&c.law, w), force);
                        }
                    }
                }
                BenchParameter::ContactPositionM(k) if self.contact_node(k).is_some() => {
                    // the contact's node moves with x_c: the chain itself changes
                    // (contact_chain::position_derivative), the torque's shape does not
                    if let (Some(mesh), Some(node)) = (&self.mesh, self.contact_node(k)) {
                        let mut u = vec![0.0; n];
                        self.forces(t, y, c, &mut u);
                        for (i, v) in u.iter_mut().enumerate() {
                            *v /= self.structure.mass(i);
                        }
                        super::contact_chain::position_derivative(
                            mesh,
                            &self.structure,
                            node,
                            &y[..n],
                            qd,
                            &u,
                            force,
                        );
                    }
                }
                BenchParameter::ContactPositionM(k) => {
                    // d/dx [b(x) T(b(x)·q̇)] = b' T + b T'(ω) (b'·q̇)
                    if let Some(site) = self.contact_site(k) {
                        let c = site.contact.expect("a contact");
                        if c.active(t) {
                            let slope = self.structure.shape_slope_at(c.position_m);
                            let w = site.shape.dot(qd);
                            slope.add_scaled(-c.law.torque(w), force);
                            site.shape
                                .add_scaled(-c.law.torque_slope(w) * slope.dot(qd), force);
                        }
                    }
                }
                BenchParameter::FrictionSpeedScaleRadS => {
                    // ∂/∂ω0 of −T0 Ψ2(ω/ω0) = T0 Ψ2'(η) η/ω0
                    for (shape, law) in self.bearings() {
                        let w = shape.dot(qd);
                        let eta = w / law.speed_scale_rad_s;
                        shape.add_scaled(
                            law.level_n_m * law.shape.slope(eta) * eta / law.speed_scale_rad_s,
                            force,
                        );
                    }
                }
                BenchParameter::FrictionAlphaS | BenchParameter::FrictionLambdaS => {
                    // η1 and B follow from (α_s, λ_s) through Eq. 6–7: ∂Ψ2/∂p by a central
                    // difference of the law itself (smooth in p; ~1e-9 relative)
                    let base = self.drive_friction.shape;
                    let is_alpha = p == BenchParameter::FrictionAlphaS;
                    let v = if is_alpha {
                        base.alpha_s
                    } else {
                        base.lambda_s
                    };
                    let h = 1e-6 * v.abs().max(1e-3);
                    let law_at = |x: f64| {
                        let (a, l) = if is_alpha {
                            (x, base.lambda_s)
                        } else {
                            (base.alpha_s, x)
                        };
                        crate::friction::Psi2::new(a, l).ok()
                    };
                    if let (Some(up), Some(dn)) = (law_at(v + h), law_at(v - h)) {
                        for (shape, law) in self.bearings() {
                            let eta = shape.dot(qd) / law.speed_scale_rad_s;
                            let d = (up.value(eta) - dn.value(eta)) / (2.0 * h);
                            shape.add_scaled(-law.level_n_m * d, force);
                        }
                    }
                }
                BenchParameter::ShaftDampingNs => {
                    if self.shaft_damping_n_s > 0.0 {
                        let zero = vec![0.0; n];
                        self.structure.internal_force(&zero, qd, force);
                        force.iter_mut().for_each(|v| *v /= self.shaft_damping_n_s);
                    }
                }
            }
            for (k, v) in force.iter_mut().enumerate() {
                *v /= self.structure.mass(k);
            }
            if c.lock_rotor1 {
                self.project_lock(force);
            }
        }
        out[2 * n] = match p {
            BenchParameter::ArmatureResistanceOhm => -current / l,
            BenchParameter::BackEmfConstantVsPerRad => -self.gear_ratio * wd / l,
            _ => 0.0,
        };
    }
}

/// Ψ2(ω/ω0): the friction torque per unit level.
fn unit_torque(law: &crate::friction::FrictionTorque, w: f64) -> f64 {
    law.shape.value(w / law.speed_scale_rad_s)
}

/// The three bearing laws of a model (they share ω0, α_s, λ_s).
fn bearing_laws(model: &mut CoupledBench) -> [&mut crate::friction::FrictionTorque; 3] {
    [
        &mut model.drive_friction,
        &mut model.rotor2_friction,
        &mut model.rotor1_friction,
    ]
}
