//! `[design]`: the experiment-design search of a `design` / `field_design` study. The family of
//! protocols is written as keys of the study file itself (dotted paths such as
//! `experiment.clamp_start_s` or `protocol.setpoint_rpm`), each with its candidate values: the
//! grid is every combination, the study's own values are the default protocol. The prior over
//! the unknowns is the `[information]` plan (coordinates × levels, its first nuisance set
//! free); the criterion is a statistic of σ_CRB of the coordinate over it.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::forward::Channel;

/// The statistic of σ_CRB(coordinate) over the prior that a protocol is ranked by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DesignCriterion {
    /// The largest σ over the prior (minimax).
    #[default]
    Worst,
    /// The mean σ.
    Mean,
    /// The median σ.
    Median,
}

impl DesignCriterion {
    /// The criterion of the σ values: NaN where one is missing (a failed bound); an infinite σ
    /// (a coordinate the protocol does not identify) counts as such (the worst is then
    /// infinite, a median may not be). A protocol whose criterion is not finite is not ranked.
    pub fn of(self, sigmas: &[f64]) -> f64 {
        if sigmas.is_empty() || sigmas.iter().any(|s| s.is_nan()) {
            return f64::NAN;
        }
        match self {
            Self::Worst => sigmas.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            Self::Mean => sigmas.iter().sum::<f64>() / sigmas.len() as f64,
            Self::Median => median(sigmas),
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Worst => "worst",
            Self::Mean => "mean",
            Self::Median => "median",
        }
    }
}

/// The median of finite values.
pub fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// `[design]`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignSection {
    /// The statistic over the prior.
    #[serde(default)]
    pub criterion: DesignCriterion,
    /// The family: a study key (dotted path) → its candidate values (TOML values: numbers,
    /// arrays, tables). Every combination is a protocol.
    #[serde(default)]
    pub variables: BTreeMap<String, Vec<toml::Value>>,
    /// Limits on the truth's noise-free signals without a contact: channel name
    /// (`current_a`, `surface_torque_n_m`, `surface_speed_rad_s`, …) → the largest |value|
    /// allowed. A protocol that exceeds one is never ranked.
    #[serde(default)]
    pub limits: BTreeMap<String, f64>,
    /// A localization study written out with the best protocol (`best_protocol.toml` in the
    /// run folder), relative to the study file; none: the design study's own protocol keys.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub localization_study: Option<PathBuf>,
}

/// The study document `text` with the design keys set (every parent must exist).
pub fn with_values(text: &str, values: &[(String, toml::Value)]) -> Result<toml::Table, String> {
    let mut doc: toml::Table = text.parse().map_err(|e: toml::de::Error| e.to_string())?;
    for (key, value) in values {
        crate::study::sweep::set_path(&mut doc, key, value.clone())
            .map_err(|r| format!("design.variables.{key}: {r}"))?;
    }
    Ok(doc)
}

/// One protocol of a design study as an information study of its own (`[design]` and
/// `[sweep]` removed, `[study].kind` = `information_kind`): what its bound is computed on.
pub fn protocol_study_text(
    text: &str,
    values: &[(String, toml::Value)],
    information_kind: &str,
) -> Result<String, String> {
    let mut doc = with_values(text, values)?;
    doc.remove("design");
    doc.remove("sweep");
    if let Some(toml::Value::Table(header)) = doc.get_mut("study") {
        header.insert("kind".into(), information_kind.into());
    }
    toml::to_string(&doc).map_err(|e| e.to_string())
}

/// The most protocols a grid may hold.
pub const MAX_PROTOCOLS: usize = 400;

impl DesignSection {
    /// The number of protocols of the grid.
    pub fn grid_size(&self) -> usize {
        self.variables.values().map(Vec::len).product()
    }

    /// The values of protocol `index` of the grid (the last key fastest).
    pub fn protocol(&self, index: usize) -> Vec<(String, toml::Value)> {
        crate::study::sweep::grid_point(&self.variables, index)
    }

    /// The limits as channels.
    pub fn channel_limits(&self) -> Result<Vec<(Channel, f64)>, (String, String)> {
        self.limits
            .iter()
            .map(|(name, &v)| {
                let channel = Channel::from_name(name).ok_or_else(|| {
                    (
                        format!("limits.{name}"),
                        "not a channel (current_a, drive_speed_rad_s, surface_torque_n_m, surface_speed_rad_s)".to_string(),
                    )
                })?;
                if !(v.is_finite() && v > 0.0) {
                    return Err((format!("limits.{name}"), "must be finite and > 0".into()));
                }
                Ok((channel, v))
            })
            .collect()
    }

    /// Checks the section (keys relative to it).
    pub fn validate(&self) -> Result<(), (String, String)> {
        if self.variables.is_empty() {
            return Err((
                "variables".into(),
                "name at least one study key with its candidate values, e.g. `\"experiment.clamp_start_s\" = [0.6, 1.2]`".into(),
            ));
        }
        for (key, values) in &self.variables {
            if values.is_empty() {
                return Err((
                    format!("variables.{key}"),
                    "needs at least one value".into(),
                ));
            }
            if key.starts_with("design") || key.starts_with("study") || key.starts_with("sweep") {
                return Err((
                    format!("variables.{key}"),
                    "a design variable is a key of the protocol, not of [study], [sweep] or [design]".into(),
                ));
            }
        }
        let n = self.grid_size();
        if n > MAX_PROTOCOLS {
            return Err((
                "variables".into(),
                format!("the grid holds {n} protocols, more than {MAX_PROTOCOLS}"),
            ));
        }
        self.channel_limits().map(|_| ())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_enumerates_every_combination_once() {
        let mut d = DesignSection::default();
        d.variables.insert("a.x".into(), vec![1.into(), 2.into()]);
        d.variables
            .insert("b.y".into(), vec![10.into(), 20.into(), 30.into()]);
        assert_eq!(d.grid_size(), 6);
        let all: Vec<String> = (0..6).map(|i| format!("{:?}", d.protocol(i))).collect();
        for (i, a) in all.iter().enumerate() {
            assert!(!all[i + 1..].contains(a), "{a} twice");
        }
        assert_eq!(d.protocol(5)[0].1, toml::Value::from(2));
        assert_eq!(d.protocol(5)[1].1, toml::Value::from(30));
    }

    #[test]
    fn criteria_are_their_statistics() {
        let s = [1.0, 4.0, 2.0];
        assert_eq!(DesignCriterion::Worst.of(&s), 4.0);
        assert!((DesignCriterion::Mean.of(&s) - 7.0 / 3.0).abs() < 1e-15);
        assert_eq!(DesignCriterion::Median.of(&s), 2.0);
        assert!(DesignCriterion::Worst.of(&[1.0, f64::NAN]).is_nan());
        let unidentified = [1.0, f64::INFINITY, 2.0];
        assert_eq!(DesignCriterion::Worst.of(&unidentified), f64::INFINITY);
        assert_eq!(DesignCriterion::Median.of(&unidentified), 2.0);
    }
}
