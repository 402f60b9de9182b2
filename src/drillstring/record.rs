//! String files (`data/strings/*.toml`): every value an inline table with `value` (SI, the
//! unit in the key name), `source` and an optional `flag`, as the bench files. The drill pipe
//! (`[pipe]`) fills the measured depth above the BHA (`[[bha]]`, top section first).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::wall_friction::CoulombStribeck;
use super::{DrillString, Section, Survey, TopDrive};
use crate::bench::Quantity;
use crate::error::InputError;
use crate::input::TomlDocument;

/// A list of numbers with its source.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuantityList {
    /// Values (SI unless the key says otherwise, e.g. `_deg`).
    pub values: Vec<f64>,
    /// Where they come from.
    pub source: String,
    /// Why they are doubtful, if they are.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flag: Option<String>,
}

/// `[pipe]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipeRecord {
    /// OD [m].
    pub outer_diameter_m: Quantity,
    /// ID [m].
    pub inner_diameter_m: Quantity,
    /// G [Pa].
    pub shear_modulus_pa: Quantity,
    /// ρ [kg/m³].
    pub density_kg_m3: Quantity,
}

/// One `[[bha]]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BhaRecord {
    /// Name.
    pub label: String,
    /// Length [m].
    pub length_m: Quantity,
    /// OD [m].
    pub outer_diameter_m: Quantity,
    /// ID [m].
    pub inner_diameter_m: Quantity,
    /// G [Pa].
    pub shear_modulus_pa: Quantity,
    /// ρ [kg/m³].
    pub density_kg_m3: Quantity,
}

/// One `[[inertia]]`: a concentrated inertia on the string (a sub, a stabilizer).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InertiaRecord {
    /// Name.
    pub label: String,
    /// Measured depth [m].
    pub measured_depth_m: Quantity,
    /// Inertia [kg·m²].
    pub inertia_kg_m2: Quantity,
}

/// `[uniform_collar]`: the published code's BHA convention.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UniformCollarRecord {
    /// Collar length [m].
    pub length_m: Quantity,
}

/// `[top_drive]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopDriveRecord {
    /// [kg·m²].
    pub inertia_kg_m2: Quantity,
    /// k_p [N·m·s/rad].
    pub proportional_gain_n_m_s_per_rad: Quantity,
    /// k_i [N·m/rad].
    pub integral_gain_n_m_per_rad: Quantity,
    /// τ_max [N·m].
    pub torque_limit_n_m: Quantity,
    /// Set point [rpm].
    pub setpoint_rpm: Quantity,
}

/// `[survey]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurveyRecord {
    /// Measured depths [m].
    pub measured_depth_m: QuantityList,
    /// Inclinations [deg].
    pub inclination_deg: QuantityList,
}

/// `[wall_friction]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallFrictionRecord {
    /// μ_s.
    pub static_coefficient: Quantity,
    /// μ_d/μ_s.
    pub dynamic_ratio: Quantity,
    /// ω_th [rad/s].
    pub threshold_speed_rad_s: Quantity,
    /// ω_ε [rad/s].
    pub regularization_speed_rad_s: Quantity,
}

/// `[mud]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MudRecord {
    /// [kg/m³].
    pub density_kg_m3: Quantity,
}

/// `[damping]`: either or both of the two damping forms (an absent one is 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DampingRecord {
    /// External viscous damping rate r on the absolute speed, torque ρJ r ω per metre [1/s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_per_s: Option<Quantity>,
    /// Internal Kelvin–Voigt damping time η, section torque GJ(θ' + η θ̇') [s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kelvin_voigt_s: Option<Quantity>,
}

/// A string file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StringRecord {
    /// Name.
    pub name: String,
    /// Where the string comes from.
    pub source: String,
    /// Measured depth of the bit [m].
    pub measured_depth_m: Quantity,
    /// g [m/s²].
    pub gravity_m_s2: Quantity,
    /// The drill pipe.
    pub pipe: PipeRecord,
    /// BHA sections, top first.
    #[serde(default)]
    pub bha: Vec<BhaRecord>,
    /// Concentrated inertias along the string.
    #[serde(default)]
    pub inertia: Vec<InertiaRecord>,
    /// The uniform-collar convention, if the source has one.
    #[serde(default)]
    pub uniform_collar: Option<UniformCollarRecord>,
    /// The top drive.
    pub top_drive: TopDriveRecord,
    /// The survey.
    pub survey: SurveyRecord,
    /// Wall friction.
    pub wall_friction: WallFrictionRecord,
    /// Mud.
    pub mud: MudRecord,
    /// Damping.
    pub damping: DampingRecord,
}

/// Which BHA a study uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BhaConvention {
    /// Every `[[bha]]` section at its length.
    #[default]
    Sections,
    /// The `[uniform_collar]` (the published code's convention).
    UniformCollar,
}

impl StringRecord {
    /// Reads a string file; errors name the file, key and line.
    pub fn load(path: &Path) -> Result<(Self, TomlDocument), InputError> {
        let doc = TomlDocument::read(path)?;
        let record: Self = doc.deserialize()?;
        Ok((record, doc))
    }

    /// The validated string for a convention and an optional measured depth; `doc` locates
    /// the offending key.
    pub fn build(
        &self,
        doc: &TomlDocument,
        convention: BhaConvention,
        measured_depth_m: Option<f64>,
    ) -> Result<DrillString, InputError> {
        let md = measured_depth_m.unwrap_or(self.measured_depth_m.value);
        let bha_length: f64 = self.bha.iter().map(|b| b.length_m.value).sum();
        let p = &self.pipe;
        let mut sections = vec![Section {
            label: "pipe".into(),
            length_m: md - bha_length,
            outer_diameter_m: p.outer_diameter_m.value,
            inner_diameter_m: p.inner_diameter_m.value,
            shear_modulus_pa: p.shear_modulus_pa.value,
            density_kg_m3: p.density_kg_m3.value,
        }];
        if !(md - bha_length > 0.0) {
            return Err(doc.error(
                "measured_depth_m",
                format!("{md} m does not exceed the BHA's {bha_length} m"),
            ));
        }
        for b in &self.bha {
            sections.push(Section {
                label: b.label.clone(),
                length_m: b.length_m.value,
                outer_diameter_m: b.outer_diameter_m.value,
                inner_diameter_m: b.inner_diameter_m.value,
                shear_modulus_pa: b.shear_modulus_pa.value,
                density_kg_m3: b.density_kg_m3.value,
            });
        }
        let sv = &self.survey;
        if sv.measured_depth_m.values.len() != sv.inclination_deg.values.len() {
            return Err(doc.error(
                "survey.inclination_deg",
                "needs one inclination per measured depth",
            ));
        }
        let td = &self.top_drive;
        let wf = &self.wall_friction;
        let string = DrillString {
            name: self.name.clone(),
            sections,
            inertias: self
                .inertia
                .iter()
                .map(|c| super::ConcentratedInertia {
                    label: c.label.clone(),
                    measured_depth_m: c.measured_depth_m.value,
                    inertia_kg_m2: c.inertia_kg_m2.value,
                })
                .collect(),
            survey: Survey {
                measured_depth_m: sv.measured_depth_m.values.clone(),
                inclination_rad: sv
                    .inclination_deg
                    .values
                    .iter()
                    .map(|d| d.to_radians())
                    .collect(),
            },
            top_drive: TopDrive {
                inertia_kg_m2: td.inertia_kg_m2.value,
                proportional_gain_n_m_s_per_rad: td.proportional_gain_n_m_s_per_rad.value,
                integral_gain_n_m_per_rad: td.integral_gain_n_m_per_rad.value,
                torque_limit_n_m: td.torque_limit_n_m.value,
                setpoint_rad_s: td.setpoint_rpm.value * std::f64::consts::PI / 30.0,
            },
            mud_density_kg_m3: self.mud.density_kg_m3.value,
            gravity_m_s2: self.gravity_m_s2.value,
            damping_rate_per_s: self.damping.rate_per_s.as_ref().map_or(0.0, |q| q.value),
            internal_damping_s: self
                .damping
                .kelvin_voigt_s
                .as_ref()
                .map_or(0.0, |q| q.value),
            wall_friction: CoulombStribeck {
                static_coefficient: wf.static_coefficient.value,
                dynamic_ratio: wf.dynamic_ratio.value,
                threshold_speed_rad_s: wf.threshold_speed_rad_s.value,
                regularization_speed_rad_s: wf.regularization_speed_rad_s.value,
            },
            tight_spots: vec![],
        };
        let located = |e: crate::error::ModelError| {
            let key = key_of(&e.parameter, self);
            doc.error(&key, e.to_string())
        };
        string.validate().map_err(located)?;
        match convention {
            BhaConvention::Sections => Ok(string),
            BhaConvention::UniformCollar => {
                let Some(c) = &self.uniform_collar else {
                    return Err(doc.error(
                        "uniform_collar",
                        "the study asks for the uniform-collar convention; the string file has no [uniform_collar]",
                    ));
                };
                string
                    .with_uniform_collar(c.length_m.value)
                    .map_err(located)
            }
        }
    }
}

/// The file key of a model parameter name (`bha2.inner_diameter_m` → `bha[1].inner_diameter_m`
/// is not a TOML path; the section's table is reported).
fn key_of(parameter: &str, record: &StringRecord) -> String {
    if let Some((label, rest)) = parameter.split_once('.') {
        if label == "pipe" {
            return format!("pipe.{rest}");
        }
        if record.bha.iter().any(|b| b.label == label) {
            return "bha".into();
        }
        if record.inertia.iter().any(|b| b.label == label) {
            return "inertia".into();
        }
    }
    parameter.to_string()
}
