//! The sections every inverse task reads whatever the plant: `[noise]` (the sensors, per
//! channel), `[measurement]` (a record file, part of it, its start state), `[unknowns]` (a
//! table of names or a list), `[[truth_contact]]` / `tight_spot` (a contact of a truth),
//! `[calibration]` and `[information]`. Each is one type; a plant accepts the keys of its own
//! channels, parameters and coordinate and rejects the others by name.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::common::KeyError;
use crate::forward::string::StartState;
use crate::forward::{Channel, ModelParameter, Unknown};
use crate::input::resolve_relative;

/// How a channel's noise level is given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sigma {
    /// σ in the channel's unit.
    Absolute(f64),
    /// σ = fraction × the mean |value| of the signal over the record.
    FractionOfMeanAbs(f64),
}

impl Sigma {
    /// σ for a signal with these values.
    pub fn of(&self, values: &[f64]) -> f64 {
        match *self {
            Self::Absolute(s) => s,
            Self::FractionOfMeanAbs(f) => {
                let mean = values.iter().map(|v| v.abs()).sum::<f64>() / values.len().max(1) as f64;
                f * mean
            }
        }
    }
}

/// The sensors of a plant, resolved from `[noise]`: the channels in order, each with its noise
/// level, the seed of synthetic noise, and the drive encoder (bench).
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseModel {
    /// Channels and their σ, in table order.
    pub channels: Vec<(Channel, Sigma)>,
    /// The channels synthetic data write (`[noise].channels`; default all).
    pub written: Vec<Channel>,
    /// Seed of the noise generator (synthetic data).
    pub seed: u64,
    /// Encoder counts per revolution of the drive (bench; None: no quantization).
    pub encoder_counts_per_rev: Option<u32>,
}

impl NoiseModel {
    /// σ of a channel for a signal with these values (None: not a channel of the model).
    pub fn sigma(&self, channel: Channel, values: &[f64]) -> Option<f64> {
        self.channels
            .iter()
            .find(|(c, _)| *c == channel)
            .map(|(_, s)| s.of(values))
    }
}

/// `[noise]`: sensor noise of synthetic data and the misfit weights 1/σ. Every key is a channel's
/// (bench: `current_sigma_a`, `drive_speed_sigma_rad_s`, `encoder_counts_per_rev`; string:
/// `torque_sigma_fraction`, `speed_sigma_rad_s`), plus `seed` and `channels`; a plant rejects
/// the keys of another's channels.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSection {
    /// σ of the armature current [A] (bench).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub current_sigma_a: Option<f64>,
    /// σ of the drive speed [rad/s] (bench).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drive_speed_sigma_rad_s: Option<f64>,
    /// Encoder resolution for the drive speed (bench: counts per revolution of the gearbox
    /// output, the speed from count differences over one sample); none: no quantization.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoder_counts_per_rev: Option<u32>,
    /// σ of the surface torque as a fraction of its mean |τ| over the record (string).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque_sigma_fraction: Option<f64>,
    /// σ of the surface speed [rad/s] (string).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_sigma_rad_s: Option<f64>,
    /// Seed of the noise generator (synthetic data).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// The channels written (synthetic data) and fitted (default: all the plant's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channels: Option<Vec<Channel>>,
}

/// One noise key of a plant: its name, the channel, and whether σ is a fraction of the mean.
#[derive(Debug, Clone, Copy)]
pub struct NoiseKey {
    /// The key in `[noise]`.
    pub key: &'static str,
    /// The channel it belongs to.
    pub channel: Channel,
    /// σ = value × mean |signal| rather than the value itself.
    pub fraction: bool,
    /// The default, if the key may be left out.
    pub default: Option<f64>,
}

impl NoiseSection {
    /// The value of a σ key.
    fn sigma_key(&self, key: &str) -> Option<f64> {
        match key {
            "current_sigma_a" => self.current_sigma_a,
            "drive_speed_sigma_rad_s" => self.drive_speed_sigma_rad_s,
            "torque_sigma_fraction" => self.torque_sigma_fraction,
            "speed_sigma_rad_s" => self.speed_sigma_rad_s,
            _ => None,
        }
    }

    /// Resolves the section for a plant whose sensors are `keys` (σ ≥ 0, or > 0 when
    /// `weights` is set: they weight a misfit), `default_seed` and whether it has an encoder;
    /// the keys of other plants' channels are rejected by name. Writes the defaults back, so
    /// that the manifest shows them.
    pub fn resolve(
        &mut self,
        keys: &[NoiseKey],
        default_seed: u64,
        encoder: bool,
        weights: bool,
    ) -> Result<NoiseModel, KeyError> {
        let all = [
            "current_sigma_a",
            "drive_speed_sigma_rad_s",
            "torque_sigma_fraction",
            "speed_sigma_rad_s",
        ];
        let own: Vec<&str> = keys.iter().map(|k| k.key).collect();
        for key in all {
            if self.sigma_key(key).is_some() && !own.contains(&key) {
                return Err((
                    key.into(),
                    format!(
                        "not a sensor of this plant; its noise keys: {}",
                        own.join(", ")
                    ),
                ));
            }
        }
        if self.encoder_counts_per_rev.is_some() && !encoder {
            return Err((
                "encoder_counts_per_rev".into(),
                "this plant has no drive encoder".into(),
            ));
        }
        if self.encoder_counts_per_rev == Some(0) {
            return Err(("encoder_counts_per_rev".into(), "must be > 0".into()));
        }
        let mut channels = Vec::new();
        for k in keys {
            let value = match (self.sigma_key(k.key), k.default) {
                (Some(v), _) => v,
                (None, Some(d)) => d,
                (None, None) => {
                    return Err((k.key.into(), "missing: the channel's noise level".into()))
                }
            };
            if !(value.is_finite() && value >= 0.0) || (weights && value <= 0.0) {
                return Err((
                    k.key.into(),
                    if weights {
                        format!("{value}: the misfit weight 1/sigma needs sigma > 0, finite")
                    } else {
                        format!("{value} must be finite and >= 0")
                    },
                ));
            }
            self.set_sigma_key(k.key, value);
            let sigma = if k.fraction {
                Sigma::FractionOfMeanAbs(value)
            } else {
                Sigma::Absolute(value)
            };
            channels.push((k.channel, sigma));
        }
        if let Some(wanted) = &self.channels {
            if wanted.is_empty() {
                return Err(("channels".into(), "name at least one channel".into()));
            }
            if let Some(c) = wanted
                .iter()
                .find(|c| !channels.iter().any(|(o, _)| o == *c))
            {
                return Err((
                    "channels".into(),
                    format!("`{}` is not a channel of this plant", c.name()),
                ));
            }
        }
        let written: Vec<Channel> = match &self.channels {
            Some(w) => channels
                .iter()
                .map(|(c, _)| *c)
                .filter(|c| w.contains(c))
                .collect(),
            None => channels.iter().map(|(c, _)| *c).collect(),
        };
        let seed = *self.seed.get_or_insert(default_seed);
        Ok(NoiseModel {
            written,
            channels,
            seed,
            encoder_counts_per_rev: self.encoder_counts_per_rev,
        })
    }

    fn set_sigma_key(&mut self, key: &str, value: f64) {
        match key {
            "current_sigma_a" => self.current_sigma_a = Some(value),
            "drive_speed_sigma_rad_s" => self.drive_speed_sigma_rad_s = Some(value),
            "torque_sigma_fraction" => self.torque_sigma_fraction = Some(value),
            "speed_sigma_rad_s" => self.speed_sigma_rad_s = Some(value),
            _ => {}
        }
    }
}

/// `[measurement]`: a record file (CSV or Parquet) of the plant's channels, relative to the
/// study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasurementSection {
    /// The record.
    pub file: PathBuf,
    /// Optional truth table (`parameter, value`) of synthetic data, for comparison only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<PathBuf>,
    /// Channels to fit (default: all present).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channels: Option<Vec<Channel>>,
    /// The part of the record used, `[t0, t1]` [s] (default: all of it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_s: Option<[f64; 2]>,
    /// How the record (or its window) starts: `rest` or `steady_rotation` (strings; checked
    /// against its first samples).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<StartState>,
}

impl MeasurementSection {
    /// Resolves the files against the study file and checks that they exist and the window.
    pub fn resolve_files(&mut self, study_file: &Path) -> Result<(), KeyError> {
        let file = resolve_relative(study_file, &self.file.to_string_lossy());
        if !file.is_file() {
            return Err(("file".into(), format!("{} does not exist", file.display())));
        }
        self.file = file;
        if let Some(t) = &self.truth {
            let p = resolve_relative(study_file, &t.to_string_lossy());
            if !p.is_file() {
                return Err(("truth".into(), format!("{} does not exist", p.display())));
            }
            self.truth = Some(p);
        }
        if let Some([t0, t1]) = self.window_s {
            if !(t0.is_finite() && t1.is_finite() && t0 >= 0.0 && t1 > t0) {
                return Err((
                    "window_s".into(),
                    format!("[{t0}, {t1}]: need 0 <= t0 < t1, finite"),
                ));
            }
        }
        Ok(())
    }

    /// The indices of the samples inside the window (all without one); an error naming
    /// `window_s` if fewer than two are.
    pub fn window_indices(&self, time_s: &[f64]) -> Result<Vec<usize>, KeyError> {
        let keep: Vec<usize> = match self.window_s {
            None => (0..time_s.len()).collect(),
            Some([t0, t1]) => (0..time_s.len())
                .filter(|&k| time_s[k] >= t0 - 1e-12 && time_s[k] <= t1 + 1e-12)
                .collect(),
        };
        if keep.len() < 2 {
            return Err((
                "window_s".into(),
                format!(
                    "{} samples of the record {} ({} .. {} s) lie in the window",
                    keep.len(),
                    self.file.display(),
                    time_s.first().copied().unwrap_or(f64::NAN),
                    time_s.last().copied().unwrap_or(f64::NAN)
                ),
            ));
        }
        Ok(keep)
    }
}

/// One unknown: start and bounds (SI).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnknownSpec {
    /// Start value (SI).
    pub initial: f64,
    /// Lower bound (> 0).
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
}

/// One entry of the list form of `[[unknowns]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NamedUnknown {
    /// The parameter's code name.
    pub parameter: String,
    /// Start value (SI).
    pub initial: f64,
    /// Lower bound (> 0).
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
}

/// `[unknowns]`: a table `name = { initial, lower, upper }` or a list `[[unknowns]]` with
/// `parameter = "name"`; either form for either plant, written back as it was given.
#[derive(Debug, Clone, PartialEq)]
pub enum UnknownsSection {
    /// `[unknowns]` as a table, in name order.
    Table(BTreeMap<String, UnknownSpec>),
    /// `[[unknowns]]` as a list, in the order given.
    List(Vec<NamedUnknown>),
}

impl Default for UnknownsSection {
    fn default() -> Self {
        Self::Table(BTreeMap::new())
    }
}

impl Serialize for UnknownsSection {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Self::Table(t) => t.serialize(s),
            Self::List(l) => l.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for UnknownsSection {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = UnknownsSection;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a table of `name = { initial, lower, upper }` or a list of [[unknowns]] with `parameter`")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                m: A,
            ) -> Result<Self::Value, A::Error> {
                Deserialize::deserialize(serde::de::value::MapAccessDeserializer::new(m))
                    .map(UnknownsSection::Table)
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                s: A,
            ) -> Result<Self::Value, A::Error> {
                Deserialize::deserialize(serde::de::value::SeqAccessDeserializer::new(s))
                    .map(UnknownsSection::List)
            }
        }
        d.deserialize_any(V)
    }
}

impl UnknownsSection {
    /// Whether none is given.
    pub fn is_empty(&self) -> bool {
        match self {
            Self::Table(t) => t.is_empty(),
            Self::List(l) => l.is_empty(),
        }
    }

    /// (key for errors, name, start and bounds), in the section's order.
    fn entries(&self) -> Vec<(String, &str, f64, f64, f64)> {
        match self {
            Self::Table(t) => t
                .iter()
                .map(|(n, u)| (n.clone(), n.as_str(), u.initial, u.lower, u.upper))
                .collect(),
            Self::List(l) => l
                .iter()
                .enumerate()
                .map(|(k, u)| {
                    (
                        format!("[{k}].parameter"),
                        u.parameter.as_str(),
                        u.initial,
                        u.lower,
                        u.upper,
                    )
                })
                .collect(),
        }
    }

    /// The unknowns as the plant's parameters (keys relative to the section): every name one
    /// of `estimable`, 0 < lower ≤ initial ≤ upper, finite.
    pub fn resolve<P: ModelParameter>(&self, estimable: &[P]) -> Result<Vec<Unknown<P>>, KeyError> {
        let mut out: Vec<Unknown<P>> = Vec::new();
        for (key, name, initial, lower, upper) in self.entries() {
            let Some(parameter) = estimable.iter().copied().find(|p| p.name() == name) else {
                let known: Vec<&str> = estimable.iter().map(|p| p.name()).collect();
                return Err((
                    key,
                    format!(
                        "`{name}`: unknown parameter; estimable: {}",
                        known.join(", ")
                    ),
                ));
            };
            if out.iter().any(|u| u.parameter == parameter) {
                return Err((key, format!("`{name}` is listed twice")));
            }
            if !(lower.is_finite()
                && upper.is_finite()
                && initial.is_finite()
                && lower > 0.0
                && lower <= initial
                && initial <= upper)
            {
                return Err((
                    key,
                    format!(
                        "`{name}`: need 0 < lower <= initial <= upper (finite), got {lower} <= {initial} <= {upper}"
                    ),
                ));
            }
            out.push(Unknown {
                parameter,
                initial,
                lower,
                upper,
            });
        }
        Ok(out)
    }
}

/// A contact of a truth (`[[truth_contact]]` on the bench, `tight_spot` in a string's
/// `[truth]`): where (`position_m` along the shaft, or `depth_m` along the string) and how
/// strong (the static level [N·m]); on the bench optionally active in a time window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// x_c [m from the drive] (bench).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_m: Option<f64>,
    /// Measured depth [m] (string).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_m: Option<f64>,
    /// Static level [N·m] (0: a negative control).
    pub level_n_m: f64,
    /// Active from [s] (bench).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub active_from_s: Option<f64>,
    /// Active until [s] (bench).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub active_until_s: Option<f64>,
}

impl ContactSpec {
    /// The coordinate [m], whichever key gave it.
    pub fn coordinate_m(&self) -> f64 {
        self.position_m.or(self.depth_m).unwrap_or(f64::NAN)
    }

    /// Checks the contact for a plant whose coordinate key is `coordinate` (`position_m` or
    /// `depth_m`) on a length of `length_m`; `windows`: whether it may have an activity window.
    pub fn validate(&self, coordinate: &str, length_m: f64, windows: bool) -> Result<(), KeyError> {
        let (given, other) = match coordinate {
            "position_m" => (self.position_m, ("depth_m", self.depth_m)),
            _ => (self.depth_m, ("position_m", self.position_m)),
        };
        if other.1.is_some() {
            return Err((
                other.0.into(),
                format!("this plant places a contact by `{coordinate}`"),
            ));
        }
        let Some(x) = given else {
            return Err((coordinate.into(), "missing".into()));
        };
        if !(x.is_finite() && x > 0.0 && x < length_m) {
            return Err((
                coordinate.into(),
                format!("{x} must lie inside (0, {length_m}) m"),
            ));
        }
        if !(self.level_n_m.is_finite() && self.level_n_m >= 0.0) {
            return Err((
                "level_n_m".into(),
                format!("{} must be finite and >= 0", self.level_n_m),
            ));
        }
        if !windows && (self.active_from_s.is_some() || self.active_until_s.is_some()) {
            return Err((
                "active_from_s".into(),
                "this plant's contacts act over the whole record".into(),
            ));
        }
        Ok(())
    }
}

/// `[calibration]` of a localization: a contact-free run of the same protocol (the bench before
/// it rubs, a start-up before the tight spot appeared). Every nuisance unknown is fitted to it
/// first; those in `held` are then fixed for the localization, their calibration uncertainty
/// carried into the contact's intervals as a consider covariance.
///
/// The run comes from `measurement`, or, with synthetic data, is generated too: the truth
/// without its contacts, read by the same sensors with `noise_seed`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationSection {
    /// The contact-free record, relative to the study file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measurement: Option<PathBuf>,
    /// Noise seed of a generated calibration run (default: the data's seed + 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_seed: Option<u64>,
    /// The nuisance unknowns held at their calibrated values.
    #[serde(default)]
    pub held: Vec<String>,
}

/// `[information]`: where and at which levels the Cramér–Rao bound of a contact's coordinate is
/// computed, and which nuisance parameters the data must pay for. Coordinates: `points` evenly
/// over `range` (fractions of the length) plus `extra_positions_m`, or the list `depths_m`
/// (strings); levels: `levels_n_m` (or one `level_n_m`); nuisance: `nuisance_sets` (each a
/// list of names; `with_friction_free` on a string adds the set with μ_s).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InformationSection {
    /// Coordinates evenly spaced over this range (fractions of the length).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<[f64; 2]>,
    /// Number of evenly spaced coordinates.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub points: Option<usize>,
    /// Extra positions [m] (e.g. next to J2 and the drive).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extra_positions_m: Vec<f64>,
    /// Depths [m] (a string's list of coordinates, instead of `range` and `points`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub depths_m: Vec<f64>,
    /// Contact levels [N·m].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub levels_n_m: Vec<f64>,
    /// One contact level [N·m] (instead of `levels_n_m`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub level_n_m: Option<f64>,
    /// Sets of nuisance parameters estimated with the contact (the others known); one row per
    /// coordinate, level and set.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nuisance_sets: Option<Vec<Vec<String>>>,
    /// Also bound with the wall-friction coefficient free (a string's shorthand for
    /// `nuisance_sets = [[], ["wall_friction_coefficient"]]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub with_friction_free: Option<bool>,
    /// The resolution limit of two contacts: their separations [m] (table `resolution`; each
    /// pair at every level, centred on `pair_center_m`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pair_separations_m: Vec<f64>,
    /// Where the pairs are centred [m] (default: mid-length).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pair_center_m: Option<f64>,
    /// Steps [m] of the Hammersley–Chapman–Robbins bound of the coordinate
    /// (`crate::inverse::information::chapman_robbins`, ± each): a design study ranks by it
    /// instead of σ_CRB (none: the CRB). For a coordinate whose local derivative the truth's
    /// mesh does not resolve (a breakaway front crossing elements).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub chapman_robbins_steps_m: Vec<f64>,
}

/// An information plan: the coordinates, levels and nuisance sets of an `[information]`.
#[derive(Debug, Clone, PartialEq)]
pub struct InformationPlan<P> {
    /// Coordinates [m], sorted.
    pub coordinates_m: Vec<f64>,
    /// Levels [N·m].
    pub levels_n_m: Vec<f64>,
    /// Nuisance sets (each estimated with the contact; the others known).
    pub nuisance_sets: Vec<Vec<P>>,
}

/// A plant's defaults of an `[information]`.
#[derive(Debug, Clone, Copy)]
pub struct InformationDefaults<'a, P> {
    /// The nuisance parameters a set may name.
    pub nuisance: &'a [P],
    /// The sets when neither `nuisance_sets` nor `with_friction_free` is given.
    pub nuisance_sets: &'a [&'a [&'a str]],
    /// The parameter `with_friction_free` adds (None: the plant has no wall friction).
    pub friction: Option<P>,
    /// The levels when none is given (empty: they must be given).
    pub levels_n_m: &'a [f64],
}

impl InformationSection {
    /// The plan on a length `length_m` with the plant's defaults; the defaults used are written
    /// back (the manifest shows them).
    pub fn plan<P: ModelParameter>(
        &mut self,
        length_m: f64,
        defaults: InformationDefaults<'_, P>,
    ) -> Result<InformationPlan<P>, KeyError> {
        if self.chapman_robbins_steps_m.len() > 8
            || self
                .chapman_robbins_steps_m
                .iter()
                .any(|h| !(h.is_finite() && *h > 0.0 && *h < length_m))
        {
            return Err((
                "chapman_robbins_steps_m".into(),
                "at most 8 steps, each finite, > 0 and below the length".into(),
            ));
        }
        let InformationDefaults {
            nuisance: estimable,
            nuisance_sets: default_sets,
            friction,
            levels_n_m: default_levels,
        } = defaults;
        let mut x: Vec<f64> = if self.depths_m.is_empty() {
            let range = self.range.unwrap_or([0.03, 0.97]);
            let points = self.points.unwrap_or(48);
            if !(range[0] > 0.0 && range[0] < range[1] && range[1] < 1.0) {
                return Err((
                    "range".into(),
                    "need 0 < range[0] < range[1] < 1 (fractions of the length)".into(),
                ));
            }
            if !(2..=1000).contains(&points) {
                return Err(("points".into(), "must lie in 2..=1000".into()));
            }
            (self.range, self.points) = (Some(range), Some(points));
            (0..points)
                .map(|k| {
                    length_m * (range[0] + (range[1] - range[0]) * k as f64 / (points - 1) as f64)
                })
                .collect()
        } else {
            if self.range.is_some() || self.points.is_some() {
                return Err((
                    "depths_m".into(),
                    "give either depths_m or range and points".into(),
                ));
            }
            self.depths_m.clone()
        };
        for (key, list) in [
            ("extra_positions_m", &self.extra_positions_m),
            ("depths_m", &self.depths_m),
        ] {
            if let Some(v) = list
                .iter()
                .find(|v| !(v.is_finite() && **v > 0.0 && **v < length_m))
            {
                return Err((key.into(), format!("{v} must lie inside (0, {length_m}) m")));
            }
        }
        x.extend(&self.extra_positions_m);
        x.sort_by(f64::total_cmp);
        let levels = match (self.level_n_m, self.levels_n_m.is_empty()) {
            (Some(_), false) => {
                return Err(("level_n_m".into(), "give level_n_m or levels_n_m".into()))
            }
            (Some(l), true) => vec![l],
            (None, true) if default_levels.is_empty() => {
                return Err((
                    "levels_n_m".into(),
                    "missing: the contact levels [N m]".into(),
                ))
            }
            (None, true) => {
                self.levels_n_m = default_levels.to_vec();
                self.levels_n_m.clone()
            }
            (None, false) => self.levels_n_m.clone(),
        };
        if levels.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(("levels_n_m".into(), "each level finite and > 0".into()));
        }
        let named: Vec<Vec<String>> = match (&self.nuisance_sets, self.with_friction_free) {
            (Some(_), Some(_)) => {
                return Err((
                    "with_friction_free".into(),
                    "give nuisance_sets or with_friction_free".into(),
                ))
            }
            (Some(sets), None) => sets.clone(),
            (None, Some(free)) => {
                let Some(f) = friction else {
                    return Err((
                        "with_friction_free".into(),
                        "this plant has no wall friction".into(),
                    ));
                };
                let mut sets = vec![vec![]];
                if free {
                    sets.push(vec![f.name().to_string()]);
                }
                sets
            }
            (None, None) => {
                let sets: Vec<Vec<String>> = default_sets
                    .iter()
                    .map(|s| s.iter().map(|n| n.to_string()).collect())
                    .collect();
                self.nuisance_sets = Some(sets.clone());
                sets
            }
        };
        if named.is_empty() {
            return Err((
                "nuisance_sets".into(),
                "list at least one set (an empty set: every nuisance known)".into(),
            ));
        }
        let mut sets = Vec::new();
        for set in &named {
            let mut s = Vec::new();
            for name in set {
                match estimable.iter().find(|p| p.name() == name) {
                    Some(p) => s.push(*p),
                    None => {
                        return Err((
                            "nuisance_sets".into(),
                            format!("`{name}` is not a nuisance parameter of this plant"),
                        ))
                    }
                }
            }
            sets.push(s);
        }
        Ok(InformationPlan {
            coordinates_m: x,
            levels_n_m: levels,
            nuisance_sets: sets,
        })
    }
}
