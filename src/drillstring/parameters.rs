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
    /// Measured depth of tight spot k [m] (k from 0, in the string's order).
    TightSpotDepth(usize),
    /// Static level of tight spot k [N·m].
    TightSpotLevel(usize),
}

/// At most this many tight spots can be named as unknowns.
pub const MAX_TIGHT_SPOTS: usize = 4;

impl StringParameter {
    /// Every parameter of a string with one tight spot.
    pub const ALL: [StringParameter; 4] = [
        Self::WallFrictionCoefficient,
        Self::DynamicRatio,
        Self::TightSpotDepth(0),
        Self::TightSpotLevel(0),
    ];

    /// Every parameter a study can name: the wall's and those of up to [`MAX_TIGHT_SPOTS`]
    /// tight spots.
    pub fn estimable() -> Vec<StringParameter> {
        let mut all = vec![Self::WallFrictionCoefficient, Self::DynamicRatio];
        for k in 0..MAX_TIGHT_SPOTS {
            all.extend([Self::TightSpotDepth(k), Self::TightSpotLevel(k)]);
        }
        all
    }

    /// The tight spot this parameter belongs to, if any.
    pub fn spot(&self) -> Option<usize> {
        match self {
            Self::TightSpotDepth(k) | Self::TightSpotLevel(k) => Some(*k),
            _ => None,
        }
    }
}
