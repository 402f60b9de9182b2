//! A field string as a forward operator: the closed loop (FE chain, PI top drive, wall friction,
//! tight spots) under a set-point program predicts the surface torque and speed, with forward
//! sensitivities to the wall-friction coefficient, the dynamic ratio and a tight spot's depth
//! and level ([`StringParameter`]).

use crate::drillstring::chain::StringChain;
use crate::drillstring::dynamics::StringDynamics;
use crate::drillstring::modal::ModalStringDynamics;
use crate::drillstring::parameters::{StringParameter, MAX_TIGHT_SPOTS};
use crate::drillstring::setpoint::SetpointProgram;
use crate::drillstring::surface_loop::{simulate_loop_with_sensitivities, SurfaceLoop};
use crate::drillstring::{DrillString, TightSpot};
use crate::forward::{
    Channel, ContactOperator, ContactPart, ForwardFailure, ForwardOperator, ModelParameter,
    Prediction, SensitivePrediction,
};
use crate::numerics::ode::IntegratorSettings;

// the first spot keeps its unnumbered names (the one-spot studies and tables)
const SPOT_DEPTH_NAMES: [&str; MAX_TIGHT_SPOTS] = [
    "tight_spot_depth_m",
    "tight_spot2_depth_m",
    "tight_spot3_depth_m",
    "tight_spot4_depth_m",
];
const SPOT_LEVEL_NAMES: [&str; MAX_TIGHT_SPOTS] = [
    "tight_spot_level_n_m",
    "tight_spot2_level_n_m",
    "tight_spot3_level_n_m",
    "tight_spot4_level_n_m",
];

impl ModelParameter for StringParameter {
    fn name(&self) -> &'static str {
        match self {
            Self::WallFrictionCoefficient => "wall_friction_coefficient",
            Self::DynamicRatio => "dynamic_ratio",
            Self::TightSpotDepth(k) => SPOT_DEPTH_NAMES[(*k).min(MAX_TIGHT_SPOTS - 1)],
            Self::TightSpotLevel(k) => SPOT_LEVEL_NAMES[(*k).min(MAX_TIGHT_SPOTS - 1)],
        }
    }
    fn symbol(&self) -> &'static str {
        match self {
            Self::WallFrictionCoefficient => "μ_s",
            Self::DynamicRatio => "μ_d/μ_s",
            Self::TightSpotDepth(_) => "d_t",
            Self::TightSpotLevel(_) => "T_t",
        }
    }
    fn unit(&self) -> &'static str {
        match self {
            Self::WallFrictionCoefficient | Self::DynamicRatio => "1",
            Self::TightSpotDepth(_) => "m",
            Self::TightSpotLevel(_) => "N·m",
        }
    }
    fn contact(&self) -> Option<(usize, ContactPart)> {
        match self {
            Self::TightSpotDepth(k) => Some((*k, ContactPart::Coordinate)),
            Self::TightSpotLevel(k) => Some((*k, ContactPart::Level)),
            _ => None,
        }
    }
}

/// Where a run starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartState {
    /// At rest (the static friction must break loose).
    #[default]
    Rest,
    /// In steady rotation at the program's first set point
    /// ([`StringDynamics::steady_rotation`]); its sensitivities ∂y0/∂p by central differences
    /// of that algebraic state.
    SteadyRotation,
}

/// What predicts: the FE chain or the modal operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StringBasis {
    /// The FE chain of `elements` elements ([`StringDynamics`]).
    #[default]
    Chain,
    /// The lowest `modes` exact modes of the free-top string, friction and damping at the
    /// nodes of an `elements`-element quadrature chain ([`ModalStringDynamics`]); starts from
    /// rest only.
    Modal {
        /// K (the rigid mode included).
        modes: usize,
    },
}

/// String + experiment + discretization + integrator.
#[derive(Debug, Clone)]
pub struct StringOperator {
    /// Where each run starts.
    pub start: StartState,
    /// The string (its parameters are what the estimators set).
    pub string: DrillString,
    /// Elements of the chain (of the quadrature chain for the modal operator).
    pub elements: usize,
    /// Chain or modal.
    pub basis: StringBasis,
    /// The set point.
    pub setpoint: SetpointProgram,
    /// Integrator.
    pub settings: IntegratorSettings,
    times_s: Vec<f64>,
}

impl StringOperator {
    /// An operator sampling at `times_s`.
    pub fn new(
        string: DrillString,
        elements: usize,
        setpoint: SetpointProgram,
        settings: IntegratorSettings,
        times_s: Vec<f64>,
    ) -> Self {
        Self {
            start: StartState::Rest,
            string,
            elements,
            basis: StringBasis::Chain,
            setpoint,
            settings,
            times_s,
        }
    }

    /// The closed loop at the current parameters.
    pub fn dynamics(&self) -> Result<StringDynamics, ForwardFailure> {
        let fail = |e: crate::error::ModelError| ForwardFailure {
            time_s: 0.0,
            reason: e.to_string(),
        };
        let chain = StringChain::new(&self.string, self.elements).map_err(fail)?;
        StringDynamics::new(
            chain,
            self.string.top_drive,
            self.string.wall_friction,
            self.setpoint.clone(),
        )
        .map_err(fail)
    }

    /// The modal closed loop at the current parameters.
    pub fn modal_dynamics(&self, modes: usize) -> Result<ModalStringDynamics, ForwardFailure> {
        ModalStringDynamics::new(&self.string, modes, self.elements, self.setpoint.clone()).map_err(
            |e| ForwardFailure {
                time_s: 0.0,
                reason: e.to_string(),
            },
        )
    }

    fn run(
        &self,
        channels: &[Channel],
        wrt: &[StringParameter],
    ) -> Result<SensitivePrediction, ForwardFailure> {
        let modes = match self.basis {
            StringBasis::Chain => None,
            StringBasis::Modal { modes } => Some(modes),
        };
        if let Some(modes) = modes {
            if self.start != StartState::Rest {
                return Err(ForwardFailure {
                    time_s: 0.0,
                    reason: "the modal string operator starts from rest only".into(),
                });
            }
            let d = self.modal_dynamics(modes)?;
            let m = SurfaceLoop::n_states(&d);
            return self.sample(
                &d,
                vec![0.0; m],
                vec![vec![0.0; m]; wrt.len()],
                channels,
                wrt,
            );
        }
        let d = self.dynamics()?;
        let (y0, s0) = match self.start {
            StartState::Rest => (
                vec![0.0; d.n_states()],
                vec![vec![0.0; d.n_states()]; wrt.len()],
            ),
            StartState::SteadyRotation => {
                let w0 = self.setpoint.at(0.0);
                let mut s0 = Vec::with_capacity(wrt.len());
                for p in wrt {
                    let v = self.value(*p);
                    let h = 1e-6 * v.abs().max(1e-3);
                    let at = |x: f64| -> Result<Vec<f64>, ForwardFailure> {
                        let mut o = self.clone();
                        o.set_value(*p, x);
                        Ok(o.dynamics()?.steady_rotation(w0))
                    };
                    let (up, dn) = (at(v + h)?, at(v - h)?);
                    s0.push(
                        up.iter()
                            .zip(&dn)
                            .map(|(a, b)| (a - b) / (2.0 * h))
                            .collect(),
                    );
                }
                (d.steady_rotation(w0), s0)
            }
        };
        self.sample(&d, y0, s0, channels, wrt)
    }

    /// Integrates `d` from (y0, ∂y0/∂p) and samples the channels and their sensitivities.
    fn sample<L: SurfaceLoop>(
        &self,
        d: &L,
        y0: Vec<f64>,
        s0: Vec<Vec<f64>>,
        channels: &[Channel],
        wrt: &[StringParameter],
    ) -> Result<SensitivePrediction, ForwardFailure> {
        // the samples after t = 0 (the state at 0 is the start)
        let first = usize::from(self.times_s.first().is_some_and(|&t| t <= 0.0));
        let run = simulate_loop_with_sensitivities(
            d,
            wrt,
            &self.times_s[first..],
            self.settings,
            Some((&y0, &s0)),
        )
        .map_err(|f| ForwardFailure {
            time_s: f.time_s,
            reason: f.reason,
        })?;
        let (states, sens) = (run.states, run.sensitivities);
        let rest = y0.clone();
        let zero_sens = s0.clone();
        let all_states: Vec<&Vec<f64>> = std::iter::repeat_n(&rest, first)
            .chain(states.iter())
            .collect();
        let all_sens: Vec<&Vec<Vec<f64>>> = std::iter::repeat_n(&zero_sens, first)
            .chain(sens.iter())
            .collect();
        let mut signals = Vec::new();
        let mut sensitivities = Vec::new();
        for c in channels {
            let (sig, s): (Vec<f64>, Vec<Vec<f64>>) = match c {
                Channel::SurfaceSpeed => (
                    all_states.iter().map(|y| d.surface_speed(y)).collect(),
                    (0..wrt.len())
                        .map(|q| all_sens.iter().map(|s| d.surface_speed(&s[q])).collect())
                        .collect(),
                ),
                Channel::SurfaceTorque => (
                    all_states
                        .iter()
                        .zip(&self.times_s)
                        .map(|(y, &t)| d.surface_torque_n_m(t, y))
                        .collect(),
                    (0..wrt.len())
                        .map(|q| {
                            all_states
                                .iter()
                                .zip(&all_sens)
                                .zip(&self.times_s)
                                .map(|((y, s), &t)| d.surface_torque_sensitivity(t, y, &s[q]))
                                .collect()
                        })
                        .collect(),
                ),
                other => {
                    return Err(ForwardFailure {
                        time_s: 0.0,
                        reason: format!("a string has no channel {}", other.name()),
                    })
                }
            };
            signals.push(sig);
            sensitivities.push(s);
        }
        Ok(SensitivePrediction {
            signals,
            sensitivities,
        })
    }
}

impl ForwardOperator for StringOperator {
    type Parameter = StringParameter;

    fn label(&self) -> String {
        match self.basis {
            StringBasis::Chain => format!("string_chain_{}", self.elements),
            StringBasis::Modal { modes } => format!("string_modal_{modes}_q{}", self.elements),
        }
    }

    fn sample_times_s(&self) -> &[f64] {
        &self.times_s
    }

    fn set_sample_times_s(&mut self, times_s: Vec<f64>) {
        self.times_s = times_s;
    }

    fn channels(&self) -> Vec<Channel> {
        Channel::FIELD.to_vec()
    }

    fn integrator_settings(&self) -> Option<&IntegratorSettings> {
        Some(&self.settings)
    }

    fn integrator_settings_mut(&mut self) -> Option<&mut IntegratorSettings> {
        Some(&mut self.settings)
    }

    fn value(&self, p: StringParameter) -> f64 {
        match p {
            StringParameter::WallFrictionCoefficient => {
                self.string.wall_friction.static_coefficient
            }
            StringParameter::DynamicRatio => self.string.wall_friction.dynamic_ratio,
            StringParameter::TightSpotDepth(k) => self
                .string
                .tight_spots
                .get(k)
                .map_or(f64::NAN, |t| t.measured_depth_m),
            StringParameter::TightSpotLevel(k) => {
                self.string.tight_spots.get(k).map_or(0.0, |t| t.level_n_m)
            }
        }
    }

    fn set_value(&mut self, p: StringParameter, value: f64) {
        match p {
            StringParameter::WallFrictionCoefficient => {
                self.string.wall_friction.static_coefficient = value
            }
            StringParameter::DynamicRatio => self.string.wall_friction.dynamic_ratio = value,
            StringParameter::TightSpotDepth(k) | StringParameter::TightSpotLevel(k) => {
                // a spot named before it exists starts at mid-depth with no level
                while self.string.tight_spots.len() <= k {
                    self.string.tight_spots.push(TightSpot {
                        measured_depth_m: 0.5 * self.string.measured_depth_m(),
                        level_n_m: 0.0,
                    });
                }
                let t = &mut self.string.tight_spots[k];
                if matches!(p, StringParameter::TightSpotDepth(_)) {
                    t.measured_depth_m = value;
                } else {
                    t.level_n_m = value;
                }
            }
        }
    }

    fn predict(&self, channels: &[Channel]) -> Result<Prediction, ForwardFailure> {
        self.run(channels, &[])
            .map(|p| Prediction { signals: p.signals })
    }

    fn predict_with_sensitivities(
        &self,
        channels: &[Channel],
        wrt: &[StringParameter],
    ) -> Result<SensitivePrediction, ForwardFailure> {
        self.run(channels, wrt)
    }
}

impl ContactOperator for StringOperator {
    fn length_m(&self) -> f64 {
        self.string.measured_depth_m()
    }
    fn kinks_m(&self) -> Vec<f64> {
        let b = self.string.section_boundaries_m();
        b[1..b.len() - 1].to_vec()
    }
    fn contact_count(&self) -> usize {
        self.string.tight_spots.len()
    }
    fn add_contact(&mut self, position_m: f64, level_n_m: f64) {
        self.string.tight_spots.push(TightSpot {
            measured_depth_m: position_m,
            level_n_m,
        });
    }
    fn contact_position(&self, k: usize) -> StringParameter {
        StringParameter::TightSpotDepth(k)
    }
    fn contact_level(&self, k: usize) -> StringParameter {
        StringParameter::TightSpotLevel(k)
    }
}
