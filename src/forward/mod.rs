//! Forward operators: a model and an experiment that predict the measured channels, with the
//! sensitivities of the predictions to named parameters. The inverse layer ([`crate::inverse`])
//! sees only these traits; [`bench::BenchOperator`] implements them for the coupled bench on
//! either torsional structure (lumped chain or modal model).
//!
//! ```text
//! predict:                   p ↦ ŷ_c(t_k; p)                  (every channel c, sample k)
//! predict_with_sensitivities p ↦ (ŷ_c(t_k; p), ∂ŷ_c(t_k; p)/∂p_q)
//! ```
//! Capability extensions, in the manner of diffsol's operator traits: [`ContactOperator`] (an
//! operator that can carry rubbing contacts whose position and level are parameters) and an
//! optional convex start ([`ForwardOperator::convex_start`]).

pub mod bench;
pub mod build;
pub mod rig;
pub mod string;

use std::fmt::Debug;

use crate::error::NumericalError;
pub use crate::measurement::Channel;
use crate::measurement::MeasuredData;
use crate::numerics::ode::IntegratorSettings;

/// Which part of a contact a parameter is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContactPart {
    /// Its coordinate (position along the shaft, measured depth) [m].
    Coordinate,
    /// Its static level [N·m].
    Level,
}

/// A parameter an operator can set and differentiate by.
pub trait ModelParameter: Copy + Eq + Debug + Send + Sync + 'static {
    /// Code name (study files, tables).
    fn name(&self) -> &'static str;
    /// The paper's symbol.
    fn symbol(&self) -> &'static str;
    /// SI unit.
    fn unit(&self) -> &'static str;
    /// Contact k's coordinate or level, if this parameter is one.
    fn contact(&self) -> Option<(usize, ContactPart)> {
        None
    }
}

/// Predicted channels: `signals[c][k]` for the requested channels c at the operator's samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// Per channel, per sample.
    pub signals: Vec<Vec<f64>>,
}

/// Predicted channels and `sensitivities[c][q][k]` = ∂ŷ_c(t_k)/∂p_q (SI parameter units).
#[derive(Debug, Clone, PartialEq)]
pub struct SensitivePrediction {
    /// Per channel, per sample.
    pub signals: Vec<Vec<f64>>,
    /// Per channel, per parameter, per sample.
    pub sensitivities: Vec<Vec<Vec<f64>>>,
}

/// A forward solve that did not reach the end of the record.
#[derive(Debug, Clone, PartialEq)]
pub struct ForwardFailure {
    /// Where it stopped [s].
    pub time_s: f64,
    /// Why (the integrator's words).
    pub reason: String,
}

impl std::fmt::Display for ForwardFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "forward solve stopped at t = {} s: {}",
            self.time_s, self.reason
        )
    }
}

/// An unknown parameter with its start and bounds (SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unknown<P> {
    /// Which parameter.
    pub parameter: P,
    /// Start value.
    pub initial: f64,
    /// Lower bound (> 0: the estimators work in ln p).
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
}

/// A convex start: the values (SI, in the order of the unknowns) and how they were obtained.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvexStart {
    /// The estimate (unknowns no equation sees keep their current value).
    pub values: Vec<f64>,
    /// Equations (rows) of the convex program; 0: none sees the unknowns (values = current).
    pub equations: usize,
    /// Whether the convex solver reached its full accuracy (clarabel `Solved`, not `AlmostSolved`).
    pub full_accuracy: bool,
}

/// A model plus an experiment that predicts measured channels (see the module docs).
pub trait ForwardOperator: Clone + Send + Sync + 'static {
    /// The parameters it can set.
    type Parameter: ModelParameter;

    /// A label for tables and notes (`modal_6`, `lumped_n9_fitted`).
    fn label(&self) -> String;

    /// The output sample times [s].
    fn sample_times_s(&self) -> &[f64];

    /// Replaces the output sample times (e.g. by a measurement's, which may be non-uniform).
    fn set_sample_times_s(&mut self, times_s: Vec<f64>);

    /// The channels it can predict.
    fn channels(&self) -> Vec<Channel>;

    /// The current value of a parameter.
    fn value(&self, p: Self::Parameter) -> f64;

    /// Sets a parameter.
    fn set_value(&mut self, p: Self::Parameter, value: f64);

    /// Its integrator's settings, if it has an integrator (the defaults below tighten its
    /// tolerances and cap its steps through them).
    fn integrator_settings(&self) -> Option<&IntegratorSettings> {
        None
    }

    /// The same, mutable.
    fn integrator_settings_mut(&mut self) -> Option<&mut IntegratorSettings> {
        None
    }

    /// The relative tolerance of its integrator, if it has one it can tighten.
    fn relative_tolerance(&self) -> Option<f64> {
        self.integrator_settings().map(|s| s.rtol)
    }

    /// Scales its integrator's tolerances (relative and absolute alike) by `factor` (< 1:
    /// tighter); a no-op where [`Self::relative_tolerance`] is None.
    fn scale_tolerances(&mut self, factor: f64) {
        if let Some(s) = self.integrator_settings_mut() {
            s.rtol *= factor;
            s.atol *= factor;
        }
    }

    /// Caps its integrator's step count at `max_steps` (a solve beyond it fails with a
    /// status, not a hang); a no-op where it has no integrator.
    fn limit_steps(&mut self, max_steps: usize) {
        if let Some(s) = self.integrator_settings_mut() {
            s.max_steps = s.max_steps.min(max_steps);
        }
    }

    /// The channels at every sample time (one forward solve).
    fn predict(&self, channels: &[Channel]) -> Result<Prediction, ForwardFailure>;

    /// The channels and their sensitivities to `wrt` (one forward solve with sensitivities).
    fn predict_with_sensitivities(
        &self,
        channels: &[Channel],
        wrt: &[Self::Parameter],
    ) -> Result<SensitivePrediction, ForwardFailure>;

    /// A convex estimate of `unknowns` from the data, linearized at `current` (SI), if the
    /// operator has one (the bench: its equation-error least squares). None: no convex start.
    fn convex_start(
        &self,
        _data: &MeasuredData,
        _unknowns: &[Unknown<Self::Parameter>],
        _current: &[f64],
    ) -> Option<Result<ConvexStart, NumericalError>> {
        None
    }
}

/// An operator that can carry rubbing contacts at positions along its shaft, with their
/// position and level as parameters (inverse problem II).
pub trait ContactOperator: ForwardOperator {
    /// Length of the shaft [m] (positions run from 0, the drive, to it).
    fn length_m(&self) -> f64;
    /// Positions inside the shaft where a concentrated inertia sits (the local speed, and so
    /// the misfit of a contact, has a kink there) [m].
    fn kinks_m(&self) -> Vec<f64>;
    /// Number of contacts carried.
    fn contact_count(&self) -> usize;
    /// Adds a contact at `position_m` with level `level_n_m` (the bearings' friction law
    /// shape); it becomes contact number `contact_count() − 1`.
    fn add_contact(&mut self, position_m: f64, level_n_m: f64);
    /// The position parameter of contact k.
    fn contact_position(&self, k: usize) -> Self::Parameter;
    /// The level parameter of contact k.
    fn contact_level(&self, k: usize) -> Self::Parameter;
}
