//! The phase driver: a run split at its events (times where the equations change: a voltage
//! step, a clamp, a set-point kink), the integrator restarted at each, and the samples
//! collected across the phases. Written once for the bench and the strings.

use super::{IntegratorCounters, OdeFailure};

/// One phase [t0, t1] of a run: `t_eval` holds the sample times strictly inside it, then t1
/// (the integrator's stop time); `end_is_sample` says whether t1 is also a sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Phase {
    /// Its index in the run.
    pub index: usize,
    /// Start [s].
    pub t0: f64,
    /// End [s].
    pub t1: f64,
    /// The output times: the samples inside (t0, t1), then t1.
    pub t_eval: Vec<f64>,
    /// Whether t1 is a sample.
    pub end_is_sample: bool,
}

impl Phase {
    /// The number of samples inside (t0, t1).
    pub fn inside(&self) -> usize {
        self.t_eval.len() - 1
    }
}

/// The phases of a run from `start_s` through the event times `boundaries_s` (increasing; the
/// last one is the end), with the samples `sample_times_s` (increasing) assigned to the phase
/// that contains them; a sample within 1e-12 s of a boundary is that boundary's.
pub fn phases(start_s: f64, boundaries_s: &[f64], sample_times_s: &[f64]) -> Vec<Phase> {
    let mut out = Vec::with_capacity(boundaries_s.len());
    let mut t0 = start_s;
    for (index, &t1) in boundaries_s.iter().enumerate() {
        let mut t_eval: Vec<f64> = sample_times_s
            .iter()
            .copied()
            .filter(|&t| t > t0 + 1e-12 && t < t1 - 1e-12)
            .collect();
        t_eval.push(t1);
        out.push(Phase {
            index,
            t0,
            t1,
            t_eval,
            end_is_sample: sample_times_s.iter().any(|&s| (s - t1).abs() <= 1e-12),
        });
        t0 = t1;
    }
    out
}

/// What one phase's integration returned: a row per output time reached (the state, or the
/// state with its sensitivities), the work counters, and where it stopped if it failed.
#[derive(Debug, Clone, PartialEq)]
pub struct PhaseSolution<R> {
    /// One row per output time reached.
    pub rows: Vec<R>,
    /// Work counters.
    pub counters: IntegratorCounters,
    /// Where and why it stopped early.
    pub failure: Option<OdeFailure>,
}

/// A run through its phases: the samples reached, the phase each came from, the counters.
#[derive(Debug, Clone, PartialEq)]
pub struct PhasedRun<R> {
    /// Sample times [s].
    pub times_s: Vec<f64>,
    /// A row per sample.
    pub rows: Vec<R>,
    /// The phase of each row.
    pub phase_of_row: Vec<usize>,
    /// Work counters, summed over the phases.
    pub counters: IntegratorCounters,
    /// Where and why it stopped early (the rows up to there are kept).
    pub failure: Option<OdeFailure>,
}

/// Runs `phases` from the state `start`: the samples at or before the first phase's start
/// (within 1e-12 s) are `start` itself; each phase is integrated by `integrate(phase, state)`,
/// which may change the state it starts from (an impulsive constraint) and returns a row per
/// output time; the state at a phase's end starts the next. A failed phase keeps the samples it
/// reached and ends the run.
pub fn integrate_in_phases<R: Clone>(
    phases: &[Phase],
    sample_times_s: &[f64],
    start: R,
    mut integrate: impl FnMut(&Phase, &mut R) -> PhaseSolution<R>,
) -> PhasedRun<R> {
    let mut run = PhasedRun {
        times_s: vec![],
        rows: vec![],
        phase_of_row: vec![],
        counters: IntegratorCounters::default(),
        failure: None,
    };
    let first = phases.first().map_or(f64::INFINITY, |p| p.t0);
    for &t in sample_times_s.iter().take_while(|&&t| t <= first + 1e-12) {
        run.times_s.push(t);
        run.rows.push(start.clone());
        run.phase_of_row.push(0);
    }
    let mut state = start;
    for phase in phases {
        let solution = integrate(phase, &mut state);
        run.counters.add(&solution.counters);
        let samples = phase.inside() + usize::from(phase.end_is_sample);
        let last = solution.rows.last().cloned();
        for (k, row) in solution.rows.into_iter().enumerate().take(samples) {
            run.times_s.push(phase.t_eval[k]);
            run.rows.push(row);
            run.phase_of_row.push(phase.index);
        }
        if solution.failure.is_some() {
            run.failure = solution.failure;
            break;
        }
        if let Some(last) = last {
            state = last;
        }
    }
    run
}
