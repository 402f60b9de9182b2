//! Synthetic measurements: a (finer) truth model run through an experiment, read by a sensor
//! model with seeded noise — the data of the inverse problems when no bench is at hand, made
//! without the inverse crime (the truth model is not the estimator's).
//!
//! ```text
//! i_meas(t_k) = i(t_k) + ε_i,     ε_i ~ N(0, σ_i²)
//! ω_meas(t_k) = ω_d(t_k) + ε_ω    or, with an encoder of C counts per revolution,
//! ω_meas(t_k) = (⌊θ_d(t_k)/q⌋ − ⌊θ_d(t_{k−1})/q⌋) q / (t_k − t_{k−1}) + ε_ω,   q = 2π/C
//! ```

use std::path::PathBuf;

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use crate::coupled::experiment::{simulate, Experiment};
use crate::coupled::parameters::BenchParameter;
use crate::coupled::CoupledBench;
use crate::error::NumericalError;
use crate::forward::Channel;
use crate::measurement::Measurement;
use crate::numerics::ode::{IntegrationStatus, IntegratorCounters, IntegratorSettings};

/// The sensors: noise levels, seed, an optional encoder, the channels written.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorModel {
    /// σ of the current [A].
    pub current_sigma_a: f64,
    /// σ of the drive speed [rad/s].
    pub drive_speed_sigma_rad_s: f64,
    /// Seed of the noise generator.
    pub seed: u64,
    /// Encoder counts per revolution of the gearbox output (None: no quantization).
    pub encoder_counts_per_rev: Option<u32>,
    /// Channels written.
    pub channels: Vec<Channel>,
}

/// One true parameter value.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthValue {
    /// Code name.
    pub name: String,
    /// SI unit.
    pub unit: String,
    /// Value.
    pub value: f64,
}

/// A synthetic data set.
#[derive(Debug, Clone)]
pub struct SyntheticData {
    /// The measurement.
    pub measurement: Measurement,
    /// The noise-free drive speed [rad/s] and current [A] at the samples.
    pub noise_free: Vec<(Channel, Vec<f64>)>,
    /// Every true parameter (the bench's and each contact's position and level).
    pub truth: Vec<TruthValue>,
    /// Work of the truth model's integration.
    pub counters: IntegratorCounters,
}

/// Runs the truth model and reads it with the sensors.
pub fn generate(
    truth_model: &CoupledBench,
    experiment: &Experiment,
    settings: IntegratorSettings,
    sensors: &SensorModel,
) -> Result<SyntheticData, NumericalError> {
    let traj = simulate(truth_model, experiment, settings);
    if let IntegrationStatus::Failed { time_s, reason } = &traj.status {
        return Err(NumericalError::new(
            "truth model",
            format!("the integration failed at t = {time_s} s: {reason}"),
        ));
    }
    let model = truth_model;
    let noise = |s: f64| {
        Normal::new(0.0, s.max(0.0)).map_err(|e| NumericalError::new("sensor noise", e.to_string()))
    };
    let (ni, nw) = (
        noise(sensors.current_sigma_a)?,
        noise(sensors.drive_speed_sigma_rad_s)?,
    );
    let mut rng = rand::rngs::StdRng::seed_from_u64(sensors.seed);
    let n = model.n_coordinates();
    let ic = model.current_index();
    let current_true: Vec<f64> = traj.states.iter().map(|y| y[ic]).collect();
    let current: Vec<f64> = current_true
        .iter()
        .map(|i| i + ni.sample(&mut rng))
        .collect();
    let speed_true: Vec<f64> = traj
        .states
        .iter()
        .map(|y| model.drive.dot(&y[n..2 * n]))
        .collect();
    let speed: Vec<f64> = match sensors.encoder_counts_per_rev {
        Some(cpr) => {
            let q = 2.0 * std::f64::consts::PI / cpr as f64;
            let angle: Vec<f64> = traj
                .states
                .iter()
                .map(|y| model.drive.dot(&y[..n]))
                .collect();
            (0..angle.len())
                .map(|k| {
                    let k0 = k.saturating_sub(1);
                    let dt = (traj.times_s[k] - traj.times_s[k0]).max(1e-300);
                    let counts = (angle[k] / q).floor() - (angle[k0] / q).floor();
                    let w = if k == 0 { 0.0 } else { counts * q / dt };
                    w + nw.sample(&mut rng)
                })
                .collect()
        }
        None => speed_true.iter().map(|w| w + nw.sample(&mut rng)).collect(),
    };
    let want = |c: Channel| sensors.channels.contains(&c);
    let measurement = Measurement {
        file: PathBuf::from("measurement.csv"),
        time_s: traj.times_s.clone(),
        voltage_v: traj.voltages_v.clone(),
        current_a: want(Channel::Current).then_some(current),
        drive_speed_rad_s: want(Channel::DriveSpeed).then_some(speed),
    };
    let mut truth: Vec<TruthValue> = BenchParameter::ALL
        .iter()
        .map(|p| TruthValue {
            name: p.name().to_string(),
            unit: p.unit().to_string(),
            value: p.get(model),
        })
        .collect();
    for k in 0..model.contacts().len() {
        for p in [
            BenchParameter::ContactPositionM(k),
            BenchParameter::ContactLevelNm(k),
        ] {
            truth.push(TruthValue {
                name: p.name().to_string(),
                unit: p.unit().to_string(),
                value: p.get(model),
            });
        }
    }
    Ok(SyntheticData {
        measurement,
        noise_free: vec![
            (Channel::Current, current_true),
            (Channel::DriveSpeed, speed_true),
        ],
        truth,
        counters: traj.counters,
    })
}
