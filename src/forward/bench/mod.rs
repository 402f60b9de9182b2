//! The coupled bench ([`CoupledBench`], lumped chain or modal model) and an [`Experiment`] as a
//! forward operator: predicted armature current and drive speed at the output times, and their
//! forward sensitivities (diffsol `bdf_sens`, ∂f/∂p of [`crate::coupled::parameters`]).
//!
//! ```text
//! ŷ_current(t_k) = i(t_k),      ŷ_drive(t_k) = b_d · q̇(t_k)      (b_d: the drive's shape)
//! ```

pub mod equation_error;

use crate::coupled::experiment::{simulate, simulate_with_sensitivities, Experiment, Trajectory};
use crate::coupled::parameters::BenchParameter;
use crate::coupled::{ContactFriction, CoupledBench};
use crate::friction::FrictionTorque;
use crate::numerics::ode::{IntegrationStatus, IntegratorSettings};

use super::{
    Channel, ContactOperator, ContactPart, ForwardFailure, ForwardOperator, ModelParameter,
    Prediction, SensitivePrediction,
};

impl ModelParameter for BenchParameter {
    fn name(&self) -> &'static str {
        BenchParameter::name(self)
    }
    fn symbol(&self) -> &'static str {
        BenchParameter::symbol(self)
    }
    fn unit(&self) -> &'static str {
        BenchParameter::unit(self)
    }
    fn contact(&self) -> Option<(usize, ContactPart)> {
        match *self {
            BenchParameter::ContactPositionM(k) => Some((k, ContactPart::Coordinate)),
            BenchParameter::ContactLevelNm(k) => Some((k, ContactPart::Level)),
            _ => None,
        }
    }
}

/// The bench on one structure, run through one experiment, sampled at given times.
#[derive(Debug, Clone)]
pub struct BenchOperator {
    /// The model at its current parameter values.
    pub model: CoupledBench,
    /// The protocol (its `output_times_s` are the sample times).
    pub experiment: Experiment,
    /// Integrator settings.
    pub settings: IntegratorSettings,
    times_s: Vec<f64>,
}

impl BenchOperator {
    /// The operator sampled at the experiment's times.
    pub fn new(
        model: CoupledBench,
        mut experiment: Experiment,
        settings: IntegratorSettings,
    ) -> Self {
        let times_s = experiment.sample_times();
        experiment.output_times_s = Some(times_s.clone());
        Self {
            model,
            experiment,
            settings,
            times_s,
        }
    }

    /// The value of channel `c` in state (or state sensitivity) `y` of `model` (both channels
    /// are linear in the state).
    pub fn channel_value(model: &CoupledBench, c: Channel, y: &[f64]) -> f64 {
        let n = model.n_coordinates();
        match c {
            Channel::Current => y[model.current_index()],
            Channel::DriveSpeed => model.drive.dot(&y[n..2 * n]),
            // not a bench channel (`channels()` does not offer it)
            _ => f64::NAN,
        }
    }

    /// The trajectory at the sample times, or where and why it stopped.
    pub fn trajectory(&self) -> Result<Trajectory, ForwardFailure> {
        let traj = simulate(&self.model, &self.experiment, self.settings);
        complete(&traj, self.times_s.len())?;
        Ok(traj)
    }

    /// The friction law of a contact of level `level_n_m`: the bearings' Ψ2 and ω0.
    pub fn contact_law(&self, level_n_m: f64) -> FrictionTorque {
        FrictionTorque {
            level_n_m,
            ..self.model.drive_friction
        }
    }
}

fn complete(traj: &Trajectory, samples: usize) -> Result<(), ForwardFailure> {
    match &traj.status {
        IntegrationStatus::Failed { time_s, reason } => Err(ForwardFailure {
            time_s: *time_s,
            reason: reason.clone(),
        }),
        IntegrationStatus::Completed if traj.states.len() < samples => Err(ForwardFailure {
            time_s: traj.times_s.last().copied().unwrap_or(0.0),
            reason: format!("{} of {samples} samples computed", traj.states.len()),
        }),
        IntegrationStatus::Completed => Ok(()),
    }
}

impl ForwardOperator for BenchOperator {
    type Parameter = BenchParameter;

    fn label(&self) -> String {
        self.model.label.clone()
    }

    fn sample_times_s(&self) -> &[f64] {
        &self.times_s
    }

    fn set_sample_times_s(&mut self, times_s: Vec<f64>) {
        self.experiment.output_times_s = Some(times_s.clone());
        self.times_s = times_s;
    }

    fn channels(&self) -> Vec<Channel> {
        Channel::ALL.to_vec()
    }

    fn integrator_settings(&self) -> Option<&IntegratorSettings> {
        Some(&self.settings)
    }

    fn integrator_settings_mut(&mut self) -> Option<&mut IntegratorSettings> {
        Some(&mut self.settings)
    }

    fn value(&self, p: BenchParameter) -> f64 {
        p.get(&self.model)
    }

    fn set_value(&mut self, p: BenchParameter, value: f64) {
        p.set(&mut self.model, value);
    }

    fn predict(&self, channels: &[Channel]) -> Result<Prediction, ForwardFailure> {
        let traj = self.trajectory()?;
        let signals = channels
            .iter()
            .map(|&c| {
                traj.states
                    .iter()
                    .take(self.times_s.len())
                    .map(|y| Self::channel_value(&self.model, c, y))
                    .collect()
            })
            .collect();
        Ok(Prediction { signals })
    }

    fn predict_with_sensitivities(
        &self,
        channels: &[Channel],
        wrt: &[BenchParameter],
    ) -> Result<SensitivePrediction, ForwardFailure> {
        let st = simulate_with_sensitivities(&self.model, &self.experiment, wrt, self.settings);
        complete(&st.trajectory, self.times_s.len())?;
        let m = self.times_s.len();
        let mut signals = Vec::with_capacity(channels.len());
        let mut sensitivities = Vec::with_capacity(channels.len());
        for &c in channels {
            let value = |y: &[f64]| Self::channel_value(&self.model, c, y);
            signals.push(
                st.trajectory
                    .states
                    .iter()
                    .take(m)
                    .map(|y| value(y))
                    .collect(),
            );
            sensitivities.push(
                (0..wrt.len())
                    .map(|q| {
                        st.sensitivities
                            .iter()
                            .take(m)
                            .map(|s| value(&s[q]))
                            .collect()
                    })
                    .collect(),
            );
        }
        Ok(SensitivePrediction {
            signals,
            sensitivities,
        })
    }

    fn convex_start(
        &self,
        data: &crate::measurement::MeasuredData,
        unknowns: &[super::Unknown<BenchParameter>],
        current: &[f64],
    ) -> Option<Result<super::ConvexStart, crate::error::NumericalError>> {
        Some(equation_error::equation_error_estimate(
            self, data, unknowns, current,
        ))
    }
}

impl ContactOperator for BenchOperator {
    fn length_m(&self) -> f64 {
        self.model.shaft_length_m
    }

    fn kinks_m(&self) -> Vec<f64> {
        vec![self.model.rotor2_position_m]
    }

    fn contact_count(&self) -> usize {
        self.model.contacts().len()
    }

    fn add_contact(&mut self, position_m: f64, level_n_m: f64) {
        let k = self.contact_count();
        let contact = ContactFriction::always_active(position_m, self.contact_law(level_n_m));
        self.model.add_contact(format!("contact{}", k + 1), contact);
    }

    fn contact_position(&self, k: usize) -> BenchParameter {
        BenchParameter::ContactPositionM(k)
    }

    fn contact_level(&self, k: usize) -> BenchParameter {
        BenchParameter::ContactLevelNm(k)
    }
}
