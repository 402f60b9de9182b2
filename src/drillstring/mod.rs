//! Field-scale drill strings: a shaft made of piecewise-uniform sections with concentrated
//! inertias, a top drive with a PI speed controller, wall friction along the well from the
//! buoyed weight and the survey, and localized tight spots (issue 16).
//!
//! The lab bench is the same kind of object: one section, three inertias
//! ([`DrillString::from_bench`] builds it; its exact frequencies equal
//! [`crate::continuous::ContinuousModel`]'s).
//!
//! - [`record`]: the string file (`data/strings/*.toml`), every value with unit and source.
//! - [`exact`]: the exact frequency equation by transfer matrices, roots counted by
//!   Wittrick–Williams (none missed), modes.
//! - [`chain`]: the finite-element chain per section (mesh rule, lumped mass) and its
//!   frequencies and frequency sensitivities.
//! - [`wall_friction`]: the smooth Coulomb–Stribeck law, one interface with Ψ2.
//! - [`parameters`]: the string's estimable parameters.
//! - [`setpoint`]: the set-point program and the PI speed controller of the top drive.
//! - [`dynamics`]: the closed loop (string + top drive + PI), its right-hand side, Jacobian,
//!   energy ledger, linearized eigenvalues and time integration.
//! - [`surface_loop`]: a closed loop seen from the surface (the FE chain and the modal operator)
//!   and its integration with forward sensitivities.
//! - [`stick_slip`]: stick-slip metrics of a run.

pub mod chain;
pub mod dynamics;
pub mod exact;
pub mod modal;
pub mod parameters;
pub mod record;
pub mod setpoint;
pub mod stick_slip;
pub mod surface_loop;
pub mod wall_friction;

use crate::error::ModelError;
use wall_friction::CoulombStribeck;

/// g in the published code [m/s²] (a default when the file has none).
pub const STANDARD_GRAVITY_M_S2: f64 = 9.81;

/// One uniform section of pipe (SI).
#[derive(Debug, Clone, PartialEq)]
pub struct Section {
    /// Name in tables (`pipe`, `bha1`, …).
    pub label: String,
    /// Length [m].
    pub length_m: f64,
    /// Outer diameter OD [m].
    pub outer_diameter_m: f64,
    /// Inner diameter ID [m] (0 for a solid shaft).
    pub inner_diameter_m: f64,
    /// G [Pa].
    pub shear_modulus_pa: f64,
    /// ρ [kg/m³].
    pub density_kg_m3: f64,
}

impl Section {
    /// J = π(OD⁴ − ID⁴)/32 [m⁴].
    pub fn polar_moment_m4(&self) -> f64 {
        std::f64::consts::PI * (self.outer_diameter_m.powi(4) - self.inner_diameter_m.powi(4))
            / 32.0
    }
    /// A = π(OD² − ID²)/4 [m²].
    pub fn area_m2(&self) -> f64 {
        std::f64::consts::PI * (self.outer_diameter_m.powi(2) - self.inner_diameter_m.powi(2)) / 4.0
    }
    /// GJ [N·m²/rad].
    pub fn torsional_stiffness_n_m2(&self) -> f64 {
        self.shear_modulus_pa * self.polar_moment_m4()
    }
    /// ρJ, inertia per metre [kg·m].
    pub fn inertia_per_length_kg_m(&self) -> f64 {
        self.density_kg_m3 * self.polar_moment_m4()
    }
    /// c = √(G/ρ) [m/s].
    pub fn wave_speed_m_s(&self) -> f64 {
        (self.shear_modulus_pa / self.density_kg_m3).sqrt()
    }
    /// Characteristic impedance ζ = J√(Gρ) [N·m·s/rad].
    pub fn impedance_n_m_s(&self) -> f64 {
        self.polar_moment_m4() * (self.shear_modulus_pa * self.density_kg_m3).sqrt()
    }

    fn validate(&self) -> Result<(), ModelError> {
        let name = |k: &str| format!("{}.{k}", self.label);
        for (k, v) in [
            ("length_m", self.length_m),
            ("outer_diameter_m", self.outer_diameter_m),
            ("shear_modulus_pa", self.shear_modulus_pa),
            ("density_kg_m3", self.density_kg_m3),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ModelError::invalid(name(k), v, "must be finite and > 0"));
            }
        }
        if !(self.inner_diameter_m.is_finite()
            && self.inner_diameter_m >= 0.0
            && self.inner_diameter_m < self.outer_diameter_m)
        {
            return Err(ModelError::invalid(
                name("inner_diameter_m"),
                self.inner_diameter_m,
                format!(
                    "must lie in [0, OD = {} m): the wall would have no area",
                    self.outer_diameter_m
                ),
            ));
        }
        Ok(())
    }
}

/// A concentrated inertia on the string (a sub, a stabilizer, the bench's rotors) [SI].
#[derive(Debug, Clone, PartialEq)]
pub struct ConcentratedInertia {
    /// Name.
    pub label: String,
    /// Measured depth from the surface [m].
    pub measured_depth_m: f64,
    /// Inertia [kg·m²].
    pub inertia_kg_m2: f64,
}

/// Where the inclination comes from: measured depth → inclination, linear in between and
/// constant beyond the ends.
#[derive(Debug, Clone, PartialEq)]
pub struct Survey {
    /// Measured depths [m], strictly increasing.
    pub measured_depth_m: Vec<f64>,
    /// Inclination from vertical at each depth [rad].
    pub inclination_rad: Vec<f64>,
}

impl Survey {
    /// A vertical well.
    pub fn vertical() -> Self {
        Self {
            measured_depth_m: vec![0.0],
            inclination_rad: vec![0.0],
        }
    }

    /// Inclination at a measured depth [rad] (linear interpolation).
    pub fn inclination_at(&self, md_m: f64) -> f64 {
        let (x, y) = (&self.measured_depth_m, &self.inclination_rad);
        if md_m <= x[0] {
            return y[0];
        }
        for k in 1..x.len() {
            if md_m <= x[k] {
                let w = (md_m - x[k - 1]) / (x[k] - x[k - 1]);
                return y[k - 1] + w * (y[k] - y[k - 1]);
            }
        }
        y[y.len() - 1]
    }

    fn validate(&self) -> Result<(), ModelError> {
        if self.measured_depth_m.is_empty()
            || self.measured_depth_m.len() != self.inclination_rad.len()
        {
            return Err(ModelError::invalid(
                "survey",
                self.measured_depth_m.len() as f64,
                "needs as many inclinations as depths, at least one",
            ));
        }
        for w in self.measured_depth_m.windows(2) {
            if !(w[1] > w[0]) {
                return Err(ModelError::invalid(
                    "survey.measured_depth_m",
                    w[1],
                    "depths must be strictly increasing",
                ));
            }
        }
        for &a in &self.inclination_rad {
            if !(a.is_finite() && (0.0..=std::f64::consts::PI).contains(&a)) {
                return Err(ModelError::invalid(
                    "survey.inclination_deg",
                    a.to_degrees(),
                    "must lie in [0, 180] deg",
                ));
            }
        }
        Ok(())
    }
}

/// The top drive and its PI speed controller τ = k_p e + k_i ∫e, e = Ω_set − ω_top, clipped
/// at ±τ_max (conditional integration while clipped).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TopDrive {
    /// Inertia of the top drive [kg·m²].
    pub inertia_kg_m2: f64,
    /// k_p [N·m·s/rad].
    pub proportional_gain_n_m_s_per_rad: f64,
    /// k_i [N·m/rad].
    pub integral_gain_n_m_per_rad: f64,
    /// τ_max [N·m].
    pub torque_limit_n_m: f64,
    /// Nominal set point [rad/s].
    pub setpoint_rad_s: f64,
}

impl TopDrive {
    fn validate(&self) -> Result<(), ModelError> {
        for (k, v, may_be_zero) in [
            ("top_drive.inertia_kg_m2", self.inertia_kg_m2, false),
            (
                "top_drive.proportional_gain_n_m_s_per_rad",
                self.proportional_gain_n_m_s_per_rad,
                true,
            ),
            (
                "top_drive.integral_gain_n_m_per_rad",
                self.integral_gain_n_m_per_rad,
                true,
            ),
            ("top_drive.torque_limit_n_m", self.torque_limit_n_m, false),
        ] {
            if !v.is_finite() || v < 0.0 || (!may_be_zero && v == 0.0) {
                return Err(ModelError::invalid(
                    k,
                    v,
                    if may_be_zero {
                        "must be finite and >= 0"
                    } else {
                        "must be finite and > 0"
                    },
                ));
            }
        }
        if !self.setpoint_rad_s.is_finite() {
            return Err(ModelError::invalid(
                "top_drive.setpoint_rpm",
                self.setpoint_rad_s,
                "must be finite",
            ));
        }
        Ok(())
    }
}

/// A localized tight spot: a concentrated friction torque at a depth, on top of the wall
/// friction (the field counterpart of the bench's rubbing contact).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TightSpot {
    /// Measured depth [m].
    pub measured_depth_m: f64,
    /// Static (peak) level of the concentrated torque [N·m].
    pub level_n_m: f64,
}

/// A drill string (SI, surface first): sections, concentrated inertias, survey, drive, mud,
/// damping and wall friction.
#[derive(Debug, Clone, PartialEq)]
pub struct DrillString {
    /// Name (from the file).
    pub name: String,
    /// Sections from the surface to the bit.
    pub sections: Vec<Section>,
    /// Concentrated inertias along the string (the top drive is not one: see `top_drive`).
    pub inertias: Vec<ConcentratedInertia>,
    /// Inclination along the well.
    pub survey: Survey,
    /// The top drive.
    pub top_drive: TopDrive,
    /// Mud density [kg/m³] (buoyancy).
    pub mud_density_kg_m3: f64,
    /// g [m/s²].
    pub gravity_m_s2: f64,
    /// External viscous damping rate r: a torque ρJ r ω per metre on the absolute speed
    /// (mud drag) [1/s].
    pub damping_rate_per_s: f64,
    /// Internal (Kelvin–Voigt) damping time η: the section torque is GJ(θ' + η θ̇') [s]
    /// (material damping; it acts on the twist rate only, so a rigid rotation is undamped).
    pub internal_damping_s: f64,
    /// Wall friction law (its coefficient multiplies the normal force).
    pub wall_friction: CoulombStribeck,
    /// Tight spots.
    pub tight_spots: Vec<TightSpot>,
}

impl DrillString {
    /// Checks every value; the error names the parameter and the reason.
    pub fn validate(&self) -> Result<(), ModelError> {
        if self.sections.is_empty() {
            return Err(ModelError::invalid(
                "sections",
                0.0,
                "a string needs at least one section",
            ));
        }
        for s in &self.sections {
            s.validate()?;
        }
        let total = self.measured_depth_m();
        for c in &self.inertias {
            if !(c.measured_depth_m.is_finite() && (0.0..=total).contains(&c.measured_depth_m)) {
                return Err(ModelError::invalid(
                    format!("{}.measured_depth_m", c.label),
                    c.measured_depth_m,
                    format!("outside the string [0, {total}] m"),
                ));
            }
            if !(c.inertia_kg_m2.is_finite() && c.inertia_kg_m2 >= 0.0) {
                return Err(ModelError::invalid(
                    format!("{}.inertia_kg_m2", c.label),
                    c.inertia_kg_m2,
                    "must be finite and >= 0",
                ));
            }
        }
        for t in &self.tight_spots {
            if !(t.measured_depth_m.is_finite() && (0.0..=total).contains(&t.measured_depth_m)) {
                return Err(ModelError::invalid(
                    "tight_spot.measured_depth_m",
                    t.measured_depth_m,
                    format!("outside the string [0, {total}] m"),
                ));
            }
            if !(t.level_n_m.is_finite() && t.level_n_m >= 0.0) {
                return Err(ModelError::invalid(
                    "tight_spot.level_n_m",
                    t.level_n_m,
                    "must be finite and >= 0",
                ));
            }
        }
        self.survey.validate()?;
        self.top_drive.validate()?;
        self.wall_friction.validate()?;
        for (k, v) in [
            ("mud.density_kg_m3", self.mud_density_kg_m3),
            ("gravity_m_s2", self.gravity_m_s2),
            ("damping.rate_per_s", self.damping_rate_per_s),
            ("damping.kelvin_voigt_s", self.internal_damping_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ModelError::invalid(k, v, "must be finite and >= 0"));
            }
        }
        for s in &self.sections {
            if self.mud_density_kg_m3 >= s.density_kg_m3 {
                return Err(ModelError::invalid(
                    "mud.density_kg_m3",
                    self.mud_density_kg_m3,
                    format!(
                        "not below the density of section {} ({} kg/m3): the string would float",
                        s.label, s.density_kg_m3
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Total length = measured depth of the bit [m].
    pub fn measured_depth_m(&self) -> f64 {
        self.sections.iter().map(|s| s.length_m).sum()
    }

    /// Depth of the top of each section and of the bit (sections + 1 values) [m].
    pub fn section_boundaries_m(&self) -> Vec<f64> {
        let mut b = vec![0.0];
        for s in &self.sections {
            b.push(b[b.len() - 1] + s.length_m);
        }
        b
    }

    /// The section at a measured depth (the lower one at a boundary).
    pub fn section_at(&self, md_m: f64) -> &Section {
        let b = self.section_boundaries_m();
        for (k, s) in self.sections.iter().enumerate() {
            if md_m < b[k + 1] {
                return s;
            }
        }
        &self.sections[self.sections.len() - 1]
    }

    /// Wall normal force per metre from the buoyed weight, soft-string:
    /// N' = (ρ_s − ρ_mud) A g sin(inclination) [N/m]. (Tension × curvature in the build
    /// section is neglected, as in the published code.)
    pub fn normal_force_per_length_n_m(&self, md_m: f64) -> f64 {
        let s = self.section_at(md_m);
        (s.density_kg_m3 - self.mud_density_kg_m3)
            * s.area_m2()
            * self.gravity_m_s2
            * self.survey.inclination_at(md_m).sin()
    }

    /// Static wall-friction torque per metre μ_s N' r_o [N·m/m].
    pub fn static_friction_per_length_n_m_per_m(&self, md_m: f64) -> f64 {
        self.wall_friction.static_coefficient
            * self.normal_force_per_length_n_m(md_m)
            * 0.5
            * self.section_at(md_m).outer_diameter_m
    }

    /// The same string with the drill pipe (the first section) lengthened or shortened so the
    /// bit sits at `md_m`; rejects a depth above the BHA.
    pub fn with_measured_depth(&self, md_m: f64) -> Result<Self, ModelError> {
        let below: f64 = self.sections[1..].iter().map(|s| s.length_m).sum();
        if !(md_m.is_finite() && md_m > below) {
            return Err(ModelError::invalid(
                "measured_depth_m",
                md_m,
                format!("must exceed the length below the first section ({below} m)"),
            ));
        }
        let mut s = self.clone();
        s.sections[0].length_m = md_m - below;
        s.validate()?;
        Ok(s)
    }

    /// The published code's BHA convention: the sections below the pipe replaced by one
    /// uniform collar of `collar_length_m` with their length-weighted mean J, A and outer
    /// radius (equivalent OD/ID solved from the mean J and A), the pipe filling the rest of the
    /// measured depth.
    pub fn with_uniform_collar(&self, collar_length_m: f64) -> Result<Self, ModelError> {
        let md = self.measured_depth_m();
        let bha = &self.sections[1..];
        if bha.is_empty() {
            return Ok(self.clone());
        }
        let total: f64 = bha.iter().map(|s| s.length_m).sum();
        let mean = |f: &dyn Fn(&Section) -> f64| {
            bha.iter().map(|s| s.length_m * f(s)).sum::<f64>() / total
        };
        let j = mean(&|s| s.polar_moment_m4());
        let a = mean(&|s| s.area_m2());
        // OD⁴ − ID⁴ = 32J/π, OD² − ID² = 4A/π ⇒ OD² + ID² = (32J/π)/(4A/π) = 8J/A
        let sum_sq = 8.0 * j / a;
        let diff_sq = 4.0 * a / std::f64::consts::PI;
        let od = (0.5 * (sum_sq + diff_sq)).sqrt();
        let id = (0.5 * (sum_sq - diff_sq)).max(0.0).sqrt();
        let collar = Section {
            label: "uniform_collar".into(),
            length_m: collar_length_m,
            outer_diameter_m: od,
            inner_diameter_m: id,
            shear_modulus_pa: mean(&|s| s.shear_modulus_pa),
            density_kg_m3: mean(&|s| s.density_kg_m3),
        };
        let mut s = self.clone();
        s.sections.truncate(1);
        s.sections[0].length_m = md - collar_length_m;
        s.sections.push(collar);
        s.validate()?;
        Ok(s)
    }

    /// The lab bench as a string: one section (the shaft), the drive's reflected inertia as the
    /// "top drive" and the rotors as concentrated inertias; no wall friction, no mud.
    pub fn from_bench(bench: &crate::bench::Bench) -> Result<Self, ModelError> {
        let s = Self {
            name: "bench".into(),
            sections: vec![Section {
                label: "shaft".into(),
                length_m: bench.shaft_length_m,
                outer_diameter_m: bench.shaft_diameter_m,
                inner_diameter_m: 0.0,
                shear_modulus_pa: bench.shear_modulus_pa,
                density_kg_m3: bench.density_kg_m3,
            }],
            inertias: vec![
                ConcentratedInertia {
                    label: "rotor2".into(),
                    measured_depth_m: bench.rotor2_position_m,
                    inertia_kg_m2: bench.rotor2_inertia_kg_m2,
                },
                ConcentratedInertia {
                    label: "rotor1".into(),
                    measured_depth_m: bench.shaft_length_m,
                    inertia_kg_m2: bench.rotor1_inertia_kg_m2,
                },
            ],
            survey: Survey::vertical(),
            top_drive: TopDrive {
                inertia_kg_m2: bench.reflected_drive_inertia_kg_m2(),
                proportional_gain_n_m_s_per_rad: 0.0,
                integral_gain_n_m_per_rad: 0.0,
                torque_limit_n_m: f64::MAX,
                setpoint_rad_s: 0.0,
            },
            mud_density_kg_m3: 0.0,
            gravity_m_s2: STANDARD_GRAVITY_M_S2,
            damping_rate_per_s: 0.0,
            internal_damping_s: 0.0,
            wall_friction: CoulombStribeck::frictionless(),
            tight_spots: vec![],
        };
        s.validate()?;
        Ok(s)
    }
}

/// Overrides of a string's model-form choices (the damping forms and the friction's
/// regularization), from a study's `[string.model_form]` or `[truth.model_form]`; an absent key
/// keeps the string file's value.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelForm {
    /// External viscous damping rate on the absolute speed [1/s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub external_damping_rate_per_s: Option<f64>,
    /// Kelvin–Voigt internal damping time η [s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kelvin_voigt_s: Option<f64>,
    /// The friction law's regularization speed ω_ε [rad/s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub regularization_speed_rad_s: Option<f64>,
}

impl ModelForm {
    /// Whether it changes anything.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }

    /// Checks the values given: the damping finite and ≥ 0, the regularization finite and
    /// > 0; the error names the key.
    pub fn check(&self) -> Result<(), (String, String)> {
        for (key, v, zero_ok) in [
            (
                "external_damping_rate_per_s",
                self.external_damping_rate_per_s,
                true,
            ),
            ("kelvin_voigt_s", self.kelvin_voigt_s, true),
            (
                "regularization_speed_rad_s",
                self.regularization_speed_rad_s,
                false,
            ),
        ] {
            if let Some(v) = v.filter(|v| !(v.is_finite() && (*v > 0.0 || (zero_ok && *v == 0.0))))
            {
                return Err((
                    key.into(),
                    format!(
                        "{v} must be finite and {}",
                        if zero_ok { ">= 0" } else { "> 0" }
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The string with these choices over its own, validated; the error's parameter is the
    /// override's key.
    pub fn apply(&self, string: &DrillString) -> Result<DrillString, ModelError> {
        let mut s = string.clone();
        if let Some(r) = self.external_damping_rate_per_s {
            s.damping_rate_per_s = r;
        }
        if let Some(eta) = self.kelvin_voigt_s {
            s.internal_damping_s = eta;
        }
        if let Some(e) = self.regularization_speed_rad_s {
            s.wall_friction.regularization_speed_rad_s = e;
        }
        s.validate().map_err(|mut e| {
            e.parameter = match e.parameter.as_str() {
                "damping.rate_per_s" => "external_damping_rate_per_s".into(),
                "damping.kelvin_voigt_s" => "kelvin_voigt_s".into(),
                "wall_friction.regularization_speed_rad_s" => "regularization_speed_rad_s".into(),
                other => other.into(),
            };
            e
        })?;
        Ok(s)
    }

    /// A one-line description of a string's model form, for tables and notes.
    pub fn describe(string: &DrillString) -> String {
        format!(
            "external viscous {} 1/s, Kelvin-Voigt {} s, regularization {} rad/s",
            string.damping_rate_per_s,
            string.internal_damping_s,
            string.wall_friction.regularization_speed_rad_s
        )
    }
}
