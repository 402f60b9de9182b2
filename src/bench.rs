//! Physical parameter sets of the bench (SI units, the unit in every name), loaded from
//! `data/bench/*.toml`, with named variants and per-study overrides.
//!
//! Derived quantities follow the paper with ERRATA 1: polar moment J = π d⁴/32, wave speed
//! c = √(G/ρ), time scale T = l/c (Eq. 3 text), reference inertia ρJl, dimensionless inertias
//! γ = I/(ρJl) and the relative rotor position x̄1 = l1/l.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::InputError;
use crate::friction::{FrictionTorque, Psi2};
use crate::input::TomlDocument;

/// One number of a parameter file: SI value, where it comes from, and a flag if it is doubtful.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Quantity {
    /// The value in SI units (the unit is in the key name).
    pub value: f64,
    /// Where the value comes from.
    pub source: String,
    /// Why the value is doubtful (assumption, erratum), if it is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flag: Option<String>,
}

/// DC motor and gearbox (Table 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorRecord {
    /// J_m [kg·m²], motor side of the gearbox.
    pub drive_rotor_inertia_kg_m2: Quantity,
    /// L [H].
    pub armature_inductance_h: Quantity,
    /// C_m [N·m·s/rad], motor side of the gearbox.
    pub damping_n_m_s_per_rad: Quantity,
    /// n_R: motor speed / gearbox output speed.
    pub gear_ratio: Quantity,
    /// k_t [N·m/A].
    pub torque_constant_n_m_per_a: Quantity,
    /// k_e [V·s/rad].
    pub back_emf_constant_v_s_per_rad: Quantity,
    /// R [Ω] (an assumption: ERRATA 7).
    pub armature_resistance_ohm: Quantity,
}

/// The slender shaft (Table 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShaftRecord {
    /// l [m].
    pub length_m: Quantity,
    /// d [m].
    pub diameter_m: Quantity,
    /// ρ [kg/m³].
    pub density_kg_m3: Quantity,
    /// G [Pa].
    pub shear_modulus_pa: Quantity,
    /// D [N·s] = N·m·s/rad per metre of shaft.
    pub distributed_damping_n_s: Quantity,
}

/// The two rotors of the double pendulum (Table 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotorsRecord {
    /// J_1 [kg·m²] at the shaft end x = l.
    pub rotor1_inertia_kg_m2: Quantity,
    /// J_2 [kg·m²] at x = l_1.
    pub rotor2_inertia_kg_m2: Quantity,
    /// l_1 [m].
    pub rotor2_position_m: Quantity,
}

/// Bearing friction (Table 1, Eq. 4–7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionRecord {
    /// α_s.
    pub alpha_s: Quantity,
    /// λ_s.
    pub lambda_s: Quantity,
    /// ω_0 [rad/s].
    pub speed_scale_rad_s: Quantity,
    /// T_S0,1 [N·m] (J_1 bearing).
    pub rotor1_level_n_m: Quantity,
    /// T_S0,2 [N·m] (J_2 bearing).
    pub rotor2_level_n_m: Quantity,
    /// T_S0,3 [N·m] (drive bearing, on the gearbox output).
    pub drive_level_n_m: Quantity,
}

/// A named set of replacement values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    /// What the variant is and why it exists.
    pub description: String,
    /// dotted key path -> SI value.
    pub values: BTreeMap<String, f64>,
}

/// The bench file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchRecord {
    /// Name of the parameter set.
    pub name: String,
    /// Source of the parameter set.
    pub source: String,
    /// Motor and gearbox.
    pub motor: MotorRecord,
    /// Shaft.
    pub shaft: ShaftRecord,
    /// Rotors.
    pub rotors: RotorsRecord,
    /// Bearing friction.
    pub friction: FrictionRecord,
    /// Named alternatives.
    #[serde(default)]
    pub variants: BTreeMap<String, Variant>,
}

impl BenchRecord {
    /// Every quantity with its dotted path, in file order.
    pub fn quantities(&self) -> Vec<(&'static str, &Quantity)> {
        let m = &self.motor;
        let s = &self.shaft;
        let r = &self.rotors;
        let f = &self.friction;
        vec![
            (
                "motor.drive_rotor_inertia_kg_m2",
                &m.drive_rotor_inertia_kg_m2,
            ),
            ("motor.armature_inductance_h", &m.armature_inductance_h),
            ("motor.damping_n_m_s_per_rad", &m.damping_n_m_s_per_rad),
            ("motor.gear_ratio", &m.gear_ratio),
            (
                "motor.torque_constant_n_m_per_a",
                &m.torque_constant_n_m_per_a,
            ),
            (
                "motor.back_emf_constant_v_s_per_rad",
                &m.back_emf_constant_v_s_per_rad,
            ),
            ("motor.armature_resistance_ohm", &m.armature_resistance_ohm),
            ("shaft.length_m", &s.length_m),
            ("shaft.diameter_m", &s.diameter_m),
            ("shaft.density_kg_m3", &s.density_kg_m3),
            ("shaft.shear_modulus_pa", &s.shear_modulus_pa),
            ("shaft.distributed_damping_n_s", &s.distributed_damping_n_s),
            ("rotors.rotor1_inertia_kg_m2", &r.rotor1_inertia_kg_m2),
            ("rotors.rotor2_inertia_kg_m2", &r.rotor2_inertia_kg_m2),
            ("rotors.rotor2_position_m", &r.rotor2_position_m),
            ("friction.alpha_s", &f.alpha_s),
            ("friction.lambda_s", &f.lambda_s),
            ("friction.speed_scale_rad_s", &f.speed_scale_rad_s),
            ("friction.rotor1_level_n_m", &f.rotor1_level_n_m),
            ("friction.rotor2_level_n_m", &f.rotor2_level_n_m),
            ("friction.drive_level_n_m", &f.drive_level_n_m),
        ]
    }

    fn quantity_mut(&mut self, path: &str) -> Option<&mut Quantity> {
        let m = &mut self.motor;
        let s = &mut self.shaft;
        let r = &mut self.rotors;
        let f = &mut self.friction;
        Some(match path {
            "motor.drive_rotor_inertia_kg_m2" => &mut m.drive_rotor_inertia_kg_m2,
            "motor.armature_inductance_h" => &mut m.armature_inductance_h,
            "motor.damping_n_m_s_per_rad" => &mut m.damping_n_m_s_per_rad,
            "motor.gear_ratio" => &mut m.gear_ratio,
            "motor.torque_constant_n_m_per_a" => &mut m.torque_constant_n_m_per_a,
            "motor.back_emf_constant_v_s_per_rad" => &mut m.back_emf_constant_v_s_per_rad,
            "motor.armature_resistance_ohm" => &mut m.armature_resistance_ohm,
            "shaft.length_m" => &mut s.length_m,
            "shaft.diameter_m" => &mut s.diameter_m,
            "shaft.density_kg_m3" => &mut s.density_kg_m3,
            "shaft.shear_modulus_pa" => &mut s.shear_modulus_pa,
            "shaft.distributed_damping_n_s" => &mut s.distributed_damping_n_s,
            "rotors.rotor1_inertia_kg_m2" => &mut r.rotor1_inertia_kg_m2,
            "rotors.rotor2_inertia_kg_m2" => &mut r.rotor2_inertia_kg_m2,
            "rotors.rotor2_position_m" => &mut r.rotor2_position_m,
            "friction.alpha_s" => &mut f.alpha_s,
            "friction.lambda_s" => &mut f.lambda_s,
            "friction.speed_scale_rad_s" => &mut f.speed_scale_rad_s,
            "friction.rotor1_level_n_m" => &mut f.rotor1_level_n_m,
            "friction.rotor2_level_n_m" => &mut f.rotor2_level_n_m,
            "friction.drive_level_n_m" => &mut f.drive_level_n_m,
            _ => return None,
        })
    }

    /// Replaces one value by dotted path, recording where the new value came from.
    pub fn set(&mut self, path: &str, value: f64, source: &str) -> Result<(), String> {
        let known: Vec<&str> = self.quantities().iter().map(|(p, _)| *p).collect();
        let q = self
            .quantity_mut(path)
            .ok_or_else(|| format!("unknown bench parameter; known: {}", known.join(", ")))?;
        q.source = format!("{source} (was {} from: {})", q.value, q.source);
        q.value = value;
        Ok(())
    }
}

/// The resolved bench: plain SI numbers, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct Bench {
    /// The record it was resolved from (values include variant and overrides).
    pub record: BenchRecord,
    /// J_m [kg·m²].
    pub drive_rotor_inertia_kg_m2: f64,
    /// L [H].
    pub armature_inductance_h: f64,
    /// C_m [N·m·s/rad].
    pub motor_damping_n_m_s_per_rad: f64,
    /// n_R.
    pub gear_ratio: f64,
    /// k_t [N·m/A].
    pub torque_constant_n_m_per_a: f64,
    /// k_e [V·s/rad].
    pub back_emf_constant_v_s_per_rad: f64,
    /// R [Ω].
    pub armature_resistance_ohm: f64,
    /// l [m].
    pub shaft_length_m: f64,
    /// d [m].
    pub shaft_diameter_m: f64,
    /// ρ [kg/m³].
    pub density_kg_m3: f64,
    /// G [Pa].
    pub shear_modulus_pa: f64,
    /// D [N·s].
    pub distributed_damping_n_s: f64,
    /// J_1 [kg·m²].
    pub rotor1_inertia_kg_m2: f64,
    /// J_2 [kg·m²].
    pub rotor2_inertia_kg_m2: f64,
    /// l_1 [m].
    pub rotor2_position_m: f64,
    /// α_s.
    pub alpha_s: f64,
    /// λ_s.
    pub lambda_s: f64,
    /// ω_0 [rad/s].
    pub friction_speed_scale_rad_s: f64,
    /// T_S0,1 [N·m].
    pub rotor1_friction_n_m: f64,
    /// T_S0,2 [N·m].
    pub rotor2_friction_n_m: f64,
    /// T_S0,3 [N·m].
    pub drive_friction_n_m: f64,
}

/// Where a bench value may come from when a study loads it.
#[derive(Debug, Clone, Default)]
pub struct BenchSelection {
    /// A variant name from the file's `[variants]`.
    pub variant: Option<String>,
    /// dotted path -> value, applied after the variant.
    pub overrides: BTreeMap<String, f64>,
}

impl Bench {
    /// Loads a bench file, applies a variant and overrides, and validates the result.
    /// `origin` locates variant/override errors (the study file and its keys).
    pub fn load(
        path: &Path,
        selection: &BenchSelection,
        origin: Option<(&TomlDocument, &str)>,
    ) -> Result<Self, InputError> {
        let doc = TomlDocument::read(path)?;
        let mut record: BenchRecord = doc.deserialize()?;
        let origin_error = |key: &str, reason: String| match origin {
            Some((study, prefix)) => study.error(&format!("{prefix}.{key}"), reason),
            None => doc.error(key, reason),
        };
        if let Some(name) = &selection.variant {
            let variant = record.variants.get(name).cloned().ok_or_else(|| {
                let known: Vec<&String> = record.variants.keys().collect();
                origin_error(
                    "variant",
                    format!(
                        "no variant `{name}` in {}; known: {known:?}",
                        path.display()
                    ),
                )
            })?;
            for (key, value) in &variant.values {
                record
                    .set(key, *value, &format!("variant `{name}`"))
                    .map_err(|r| doc.error(&format!("variants.{name}.values.{key}"), r))?;
            }
        }
        for (key, value) in &selection.overrides {
            record
                .set(key, *value, "study override")
                .map_err(|r| origin_error(&format!("overrides.{key}"), r))?;
        }
        Self::from_record(record).map_err(|(key, reason)| {
            if selection.overrides.contains_key(&key) {
                origin_error(&format!("overrides.{key}"), reason)
            } else {
                doc.error(&key, reason)
            }
        })
    }

    /// Validates a record; the error names the dotted key and the reason.
    pub fn from_record(record: BenchRecord) -> Result<Self, (String, String)> {
        for (path, q) in record.quantities() {
            if !q.value.is_finite() {
                return Err((path.to_string(), format!("value {} is not finite", q.value)));
            }
            let may_be_zero = path.starts_with("friction.") && path.ends_with("_level_n_m")
                || path == "motor.damping_n_m_s_per_rad"
                || path == "shaft.distributed_damping_n_s";
            if may_be_zero && q.value < 0.0 {
                return Err((path.to_string(), format!("value {} must be >= 0", q.value)));
            }
            if !may_be_zero && q.value <= 0.0 {
                return Err((path.to_string(), format!("value {} must be > 0", q.value)));
            }
        }
        let r = &record;
        let length = r.shaft.length_m.value;
        let l1 = r.rotors.rotor2_position_m.value;
        if l1 == length {
            return Err((
                "rotors.rotor2_position_m".into(),
                format!("rotor J2 at {l1} m sits where J1 is (x = l = {length} m): two rotors at one position"),
            ));
        }
        if l1 >= length {
            return Err((
                "rotors.rotor2_position_m".into(),
                format!("rotor J2 at {l1} m is not inside the shaft (0, {length}) m"),
            ));
        }
        if let Err(e) = Psi2::new(r.friction.alpha_s.value, r.friction.lambda_s.value) {
            return Err(("friction.lambda_s".into(), e.to_string()));
        }
        Ok(Self {
            drive_rotor_inertia_kg_m2: r.motor.drive_rotor_inertia_kg_m2.value,
            armature_inductance_h: r.motor.armature_inductance_h.value,
            motor_damping_n_m_s_per_rad: r.motor.damping_n_m_s_per_rad.value,
            gear_ratio: r.motor.gear_ratio.value,
            torque_constant_n_m_per_a: r.motor.torque_constant_n_m_per_a.value,
            back_emf_constant_v_s_per_rad: r.motor.back_emf_constant_v_s_per_rad.value,
            armature_resistance_ohm: r.motor.armature_resistance_ohm.value,
            shaft_length_m: length,
            shaft_diameter_m: r.shaft.diameter_m.value,
            density_kg_m3: r.shaft.density_kg_m3.value,
            shear_modulus_pa: r.shaft.shear_modulus_pa.value,
            distributed_damping_n_s: r.shaft.distributed_damping_n_s.value,
            rotor1_inertia_kg_m2: r.rotors.rotor1_inertia_kg_m2.value,
            rotor2_inertia_kg_m2: r.rotors.rotor2_inertia_kg_m2.value,
            rotor2_position_m: l1,
            alpha_s: r.friction.alpha_s.value,
            lambda_s: r.friction.lambda_s.value,
            friction_speed_scale_rad_s: r.friction.speed_scale_rad_s.value,
            rotor1_friction_n_m: r.friction.rotor1_level_n_m.value,
            rotor2_friction_n_m: r.friction.rotor2_level_n_m.value,
            drive_friction_n_m: r.friction.drive_level_n_m.value,
            record,
        })
    }

    /// Polar second moment of the solid circular shaft, J = π d⁴/32 [m⁴] (ERRATA 1; the paper
    /// prints π d⁴/4).
    pub fn polar_moment_m4(&self) -> f64 {
        std::f64::consts::PI * self.shaft_diameter_m.powi(4) / 32.0
    }

    /// Torsional wave speed c_p = √(G/ρ) [m/s].
    pub fn wave_speed_m_s(&self) -> f64 {
        (self.shear_modulus_pa / self.density_kg_m3).sqrt()
    }

    /// Time scale T = l/c_p [s] of the dimensionless form.
    pub fn time_scale_s(&self) -> f64 {
        self.shaft_length_m / self.wave_speed_m_s()
    }

    /// Reference inertia ρJl [kg·m²]: the inertia of the whole shaft.
    pub fn reference_inertia_kg_m2(&self) -> f64 {
        self.density_kg_m3 * self.polar_moment_m4() * self.shaft_length_m
    }

    /// Drive inertia reflected to the gearbox output, n_R² J_m [kg·m²] (γ_1 ρJl).
    pub fn reflected_drive_inertia_kg_m2(&self) -> f64 {
        self.gear_ratio.powi(2) * self.drive_rotor_inertia_kg_m2
    }

    /// Motor damping reflected to the gearbox output, n_R² C_m [N·m·s/rad].
    pub fn reflected_motor_damping_n_m_s_per_rad(&self) -> f64 {
        self.gear_ratio.powi(2) * self.motor_damping_n_m_s_per_rad
    }

    /// x̄1 = l_1/l.
    pub fn rotor2_relative_position(&self) -> f64 {
        self.rotor2_position_m / self.shaft_length_m
    }

    /// The Ψ2 shape of the bearings (validated in [`Bench::from_record`]).
    pub fn psi2(&self) -> Psi2 {
        Psi2::new(self.alpha_s, self.lambda_s).expect("validated when the bench was built")
    }

    /// Friction torque of one bearing with this bench's Ψ2 and ω0.
    pub fn bearing_friction(&self, level_n_m: f64) -> FrictionTorque {
        FrictionTorque {
            level_n_m,
            speed_scale_rad_s: self.friction_speed_scale_rad_s,
            shape: self.psi2(),
        }
    }
}
