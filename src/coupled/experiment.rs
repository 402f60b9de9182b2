//! The bench's protocol and its simulation: an [`Experiment`] (voltage program, record, the
//! clamp of J1, the start) run on the coupled bench in phases between its events — a voltage
//! step, the start and end of the clamp — with the integrator restarted at each
//! ([`crate::numerics::ode::integrate_in_phases`]: the equations change there; no error control
//! is spent on a jump). Entering an exact lock, the speeds are projected M-orthogonally onto
//! b_1·q̇ = 0 (the impulsive constraint: J1 stops, the rest keeps its momentum); the kinetic
//! energy this removes is reported.
//!
//! Not-converged is a result: a failed phase ends the trajectory early with
//! [`IntegrationStatus::Failed`] and the samples computed so far are kept.

use super::parameters::BenchParameter;
use super::voltage::VoltageProgram;
use super::{CoupledBench, RotorConstraint};
use crate::numerics::ode::{
    integrate_in_phases, integrate_ode, integrate_with_sensitivities, phases, IntegrationStatus,
    IntegratorCounters, IntegratorSettings, Phase, PhaseSolution, SensitivityProblem,
};

/// How J1 is clamped (ERRATA 10: K_clamp is never defined in the paper).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum ClampMode {
    /// b_1·q̇ = 0 from the clamp time: the equation of J1 is replaced by the constraint.
    ExactLock,
    /// A velocity brake −g ω_1 on J1 [g in N·m·s/rad]; it tends to the exact lock as g grows.
    PenaltyBrake {
        /// Brake gain g [N·m·s/rad].
        gain_n_m_s_per_rad: f64,
    },
}

/// The clamp of J1 from `start_s` to `end_s` (the end of the record if none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clamp {
    /// Start [s].
    pub start_s: f64,
    /// Release [s], if before the end of the record.
    pub end_s: Option<f64>,
    /// Lock or brake.
    pub mode: ClampMode,
}

impl Clamp {
    /// A clamp from `start_s` to the end of the record.
    pub fn from(start_s: f64, mode: ClampMode) -> Self {
        Self {
            start_s,
            end_s: None,
            mode,
        }
    }
}

/// Where the run starts.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum InitialState {
    /// Everything at rest, no current.
    #[default]
    Rest,
    /// A given state vector (length n_states).
    Given(Vec<f64>),
}

/// One experiment: voltage program, record length and sampling, the clamp, the start.
#[derive(Debug, Clone, PartialEq)]
pub struct Experiment {
    /// v_A(t).
    pub voltage: VoltageProgram,
    /// Record length [s].
    pub t_end_s: f64,
    /// Output sample step [s].
    pub sample_s: f64,
    /// Clamp of J1.
    pub clamp: Option<Clamp>,
    /// Initial state.
    pub initial: InitialState,
    /// Output times [s] instead of the uniform `sample_s` grid (e.g. a measurement's, which may
    /// be non-uniform).
    pub output_times_s: Option<Vec<f64>>,
}

impl Experiment {
    /// The paper's clamp test: constant voltage from rest, J1 clamped from `clamp_start_s`.
    pub fn clamp_test(voltage_v: f64, t_end_s: f64, sample_s: f64, clamp: Option<Clamp>) -> Self {
        Self {
            voltage: VoltageProgram::constant(voltage_v),
            t_end_s,
            sample_s,
            clamp,
            initial: InitialState::Rest,
            output_times_s: None,
        }
    }

    /// The constraint on J1 during (t0, t1).
    fn constraint_in(&self, t0: f64, t1: f64) -> RotorConstraint {
        let Some(c) = self.clamp else {
            return RotorConstraint::default();
        };
        let mid = 0.5 * (t0 + t1);
        let active = mid >= c.start_s && c.end_s.is_none_or(|e| mid < e);
        match (active, c.mode) {
            (false, _) => RotorConstraint::default(),
            (true, ClampMode::ExactLock) => RotorConstraint {
                lock_rotor1: true,
                brake_gain_n_m_s_per_rad: 0.0,
            },
            (true, ClampMode::PenaltyBrake { gain_n_m_s_per_rad }) => RotorConstraint {
                lock_rotor1: false,
                brake_gain_n_m_s_per_rad: gain_n_m_s_per_rad,
            },
        }
    }

    /// Phase boundaries: 0, every event inside the record, t_end.
    pub fn phase_boundaries(&self) -> Vec<f64> {
        let mut b = vec![0.0, self.t_end_s];
        b.extend(self.voltage.discontinuities());
        if let Some(c) = self.clamp {
            b.push(c.start_s);
            b.extend(c.end_s);
        }
        b.retain(|&t| t >= 0.0 && t <= self.t_end_s);
        b.sort_by(f64::total_cmp);
        b.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
        b
    }

    /// The output sample times 0, h, 2h, … ≤ t_end.
    pub fn sample_times(&self) -> Vec<f64> {
        if let Some(times) = &self.output_times_s {
            return times.clone();
        }
        let n = (self.t_end_s / self.sample_s + 1e-9).floor() as usize + 1;
        (0..n).map(|k| k as f64 * self.sample_s).collect()
    }
}

/// A sampled trajectory.
#[derive(Debug, Clone)]
pub struct Trajectory {
    /// Sample times [s].
    pub times_s: Vec<f64>,
    /// States at each sample.
    pub states: Vec<Vec<f64>>,
    /// v_A at each sample [V].
    pub voltages_v: Vec<f64>,
    /// Torque of the exact lock on J1 at each sample [N·m] (0 when not locked).
    pub clamp_torque_n_m: Vec<f64>,
    /// Kinetic energy removed by the impulsive lock(s) [J].
    pub clamp_impact_loss_j: f64,
    /// Work counters.
    pub counters: IntegratorCounters,
    /// Completed or failed.
    pub status: IntegrationStatus,
}

/// A trajectory with its forward sensitivities: `sensitivities[sample][parameter][state]`.
#[derive(Debug, Clone)]
pub struct SensitivityTrajectory {
    /// The trajectory.
    pub trajectory: Trajectory,
    /// The parameters, in the order of the sensitivities.
    pub parameters: Vec<BenchParameter>,
    /// ∂y/∂p at each sample.
    pub sensitivities: Vec<Vec<Vec<f64>>>,
}

/// Runs `experiment` on `model`: phases between events, restart at each, samples at the
/// experiment's rate (the event times are integrated exactly but only sample times are kept).
pub fn simulate(
    model: &CoupledBench,
    experiment: &Experiment,
    settings: IntegratorSettings,
) -> Trajectory {
    run_phases(model, experiment, settings, &[]).trajectory
}

/// As [`simulate`], with the forward sensitivities of every state to `params` (exact to the
/// integrator tolerance; through the clamp the velocity part is projected like the state).
pub fn simulate_with_sensitivities(
    model: &CoupledBench,
    experiment: &Experiment,
    params: &[BenchParameter],
    settings: IntegratorSettings,
) -> SensitivityTrajectory {
    run_phases(model, experiment, settings, params)
}

/// A row of a run: the state and, with sensitivities, ∂y/∂p per parameter.
type Row = (Vec<f64>, Vec<Vec<f64>>);

/// One phase of `experiment` on `model` from `row` (the lock projected on entry), retried at a
/// 10× and 100× tighter tolerance where it fails: Newton can fail in the stick–slip band of a
/// stiff contact (diffsol gives up after repeated convergence failures).
fn integrate_phase(
    model: &CoupledBench,
    experiment: &Experiment,
    settings: IntegratorSettings,
    params: &[BenchParameter],
    phase: &Phase,
    row: &mut Row,
    impact_loss_j: &mut f64,
) -> PhaseSolution<Row> {
    let n = model.n_coordinates();
    let (t0, t1) = (phase.t0, phase.t1);
    let c = experiment.constraint_in(t0, t1);
    if c.lock_rotor1 {
        // impulsive lock: q̇⁺ = P q̇⁻ (M-orthogonal projection), energy loss recorded; the
        // projection does not depend on the parameters, so ∂q̇⁺/∂p = P ∂q̇⁻/∂p
        let before = model.structure.kinetic_energy(&row.0[n..2 * n]);
        model.project_lock(&mut row.0[n..2 * n]);
        for s in &mut row.1 {
            model.project_lock(&mut s[n..2 * n]);
        }
        *impact_loss_j += before - model.structure.kinetic_energy(&row.0[n..2 * n]);
    }
    let program = experiment.voltage.clone();
    let voltage = move |t: f64| {
        if t >= t1 {
            program.left_limit(t1)
        } else if t <= t0 {
            program.at(t0)
        } else {
            program.at(t)
        }
    };
    let mut counters = IntegratorCounters::default();
    let mut attempt = 0;
    loop {
        let phase_settings = IntegratorSettings {
            rtol: settings.rtol * 0.1f64.powi(attempt),
            atol: settings.atol * 0.1f64.powi(attempt),
            ..settings
        };
        let mut solution = if params.is_empty() {
            let (v1, v2) = (voltage.clone(), voltage.clone());
            let (m1, m2) = (model.clone(), model.clone());
            let s = integrate_ode(
                t0,
                &row.0,
                &phase.t_eval,
                move |t, x, dy| m1.rhs(t, x, v1(t), c, dy),
                move |t, x, v, out| m2.jacobian_times_with_voltage(t, x, v2(t), c, v, out),
                phase_settings,
            );
            PhaseSolution {
                rows: s.states.into_iter().map(|y| (y, vec![])).collect(),
                counters: s.counters,
                failure: s.failure,
            }
        } else {
            sensitivity_phase(
                model,
                params,
                c,
                voltage.clone(),
                phase,
                row,
                phase_settings,
            )
        };
        counters.add(&solution.counters);
        if solution.failure.is_none() || attempt == 2 {
            solution.counters = counters;
            return solution;
        }
        attempt += 1;
        counters.retries += 1;
    }
}

/// One phase with forward sensitivities (diffsol's `bdf_sens`).
fn sensitivity_phase(
    model: &CoupledBench,
    params: &[BenchParameter],
    c: RotorConstraint,
    voltage: impl Fn(f64) -> f64 + Clone + 'static,
    phase: &Phase,
    row: &Row,
    settings: IntegratorSettings,
) -> PhaseSolution<Row> {
    let (m1, m2, m3) = (model.clone(), model.clone(), model.clone());
    let (v1, v2) = (voltage.clone(), voltage);
    let owned = params.to_vec();
    let p0: Vec<f64> = params.iter().map(|p| p.get(model)).collect();
    let start = SensitivityProblem {
        t0: phase.t0,
        y0: &row.0,
        s0: &row.1,
        parameters: &p0,
    };
    match integrate_with_sensitivities(
        start,
        &phase.t_eval,
        move |t, x, y| m1.rhs(t, x, v1(t), c, y),
        move |t, x, v, y| m2.jacobian_times_with_voltage(t, x, v2(t), c, v, y),
        move |k, t, x, out| m3.parameter_derivative(owned[k], t, x, c, out),
        settings,
    ) {
        Ok(s) => PhaseSolution {
            rows: s.states.into_iter().zip(s.sensitivities).collect(),
            counters: s.counters,
            failure: None,
        },
        Err(e) => PhaseSolution {
            rows: vec![],
            counters: IntegratorCounters::default(),
            failure: Some(crate::numerics::ode::OdeFailure::new(phase.t0, e)),
        },
    }
}

fn run_phases(
    model: &CoupledBench,
    experiment: &Experiment,
    settings: IntegratorSettings,
    params: &[BenchParameter],
) -> SensitivityTrajectory {
    let nstates = model.n_states();
    let samples = experiment.sample_times();
    let bounds = experiment.phase_boundaries();
    let y = match &experiment.initial {
        InitialState::Rest => vec![0.0; nstates],
        InitialState::Given(y0) => {
            let mut y = y0.clone();
            y.resize(nstates, 0.0);
            y
        }
    };
    let start: Row = (y, vec![vec![0.0; nstates]; params.len()]);
    let phases = phases(bounds[0], &bounds[1..], &samples);
    let mut impact_loss_j = 0.0;
    let run = integrate_in_phases(&phases, &samples, start, |phase, row| {
        integrate_phase(
            model,
            experiment,
            settings,
            params,
            phase,
            row,
            &mut impact_loss_j,
        )
    });
    let at_start = run
        .times_s
        .iter()
        .take_while(|&&t| t <= bounds[0] + 1e-12)
        .count();
    let mut traj = Trajectory {
        voltages_v: run
            .times_s
            .iter()
            .enumerate()
            .map(|(k, &t)| {
                if k < at_start {
                    experiment.voltage.at(t)
                } else {
                    experiment.voltage.left_limit(t)
                }
            })
            .collect(),
        clamp_torque_n_m: (0..run.rows.len())
            .map(|k| {
                if k < at_start {
                    return 0.0;
                }
                let p = &phases[run.phase_of_row[k]];
                let c = experiment.constraint_in(p.t0, p.t1);
                model.clamp_torque_n_m(run.times_s[k], &run.rows[k].0, c)
            })
            .collect(),
        times_s: run.times_s,
        states: vec![],
        clamp_impact_loss_j: impact_loss_j,
        counters: run.counters,
        status: run.failure.map_or(IntegrationStatus::Completed, Into::into),
    };
    let (states, sensitivities): (Vec<Vec<f64>>, Vec<Vec<Vec<f64>>>) = run.rows.into_iter().unzip();
    traj.states = states;
    SensitivityTrajectory {
        trajectory: traj,
        parameters: params.to_vec(),
        sensitivities: if params.is_empty() {
            vec![]
        } else {
            sensitivities
        },
    }
}
