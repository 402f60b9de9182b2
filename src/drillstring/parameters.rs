//! The parameters of a string that the estimators set and the forward sensitivities are taken
//! with respect to (their names, symbols and units: [`crate::forward::ModelParameter`]).

/// The parameters a string's forward sensitivities are taken with respect to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StringParameter {
    /// μ_s, the static wall-friction coefficient (the dynamic one is r μ_s).
    WallFrictionCoefficient,
    /// r = μ_d/μ_s (wall and tight spot).
    DynamicRatio,
    /// Measured depth of the (first) tight spot [m].
    TightSpotDepth,
    /// Static level of the (first) tight spot [N·m].
    TightSpotLevel,
}

impl StringParameter {
    /// Every parameter.
    pub const ALL: [StringParameter; 4] = [
        Self::WallFrictionCoefficient,
        Self::DynamicRatio,
        Self::TightSpotDepth,
        Self::TightSpotLevel,
    ];
}
