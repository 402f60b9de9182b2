//! Armature voltage programs v_A(t): constant, steps, ramps (piecewise linear) or a table read
//! from a file. One representation serves all: breakpoints (t_k, v_k), linear in between,
//! constant before the first and after the last; a time given twice is a step (the value jumps).
//! The integrator restarts at every step so that no error control is spent on the jump.

use crate::error::ModelError;

/// v_A(t) as breakpoints, linear in between; a repeated time is a jump.
#[derive(Debug, Clone, PartialEq)]
pub struct VoltageProgram {
    times_s: Vec<f64>,
    values_v: Vec<f64>,
}

impl VoltageProgram {
    /// v_A(t) = `voltage_v` for all t.
    pub fn constant(voltage_v: f64) -> Self {
        Self {
            times_s: vec![0.0],
            values_v: vec![voltage_v],
        }
    }

    /// `initial_v` until the first step, then each (time, new value) in turn.
    pub fn steps(initial_v: f64, steps: &[(f64, f64)]) -> Result<Self, ModelError> {
        let mut times = vec![0.0];
        let mut values = vec![initial_v];
        let mut level = initial_v;
        for &(t, v) in steps {
            times.push(t);
            values.push(level);
            times.push(t);
            values.push(v);
            level = v;
        }
        Self::piecewise_linear(times, values)
    }

    /// Linear between the breakpoints (ramps); a time given twice is a step.
    pub fn piecewise_linear(times_s: Vec<f64>, values_v: Vec<f64>) -> Result<Self, ModelError> {
        if times_s.is_empty() || times_s.len() != values_v.len() {
            return Err(ModelError::invalid(
                "voltage.times_s",
                times_s.len() as f64,
                format!(
                    "needs at least one breakpoint and as many values ({}) as times",
                    values_v.len()
                ),
            ));
        }
        for (k, (&t, &v)) in times_s.iter().zip(&values_v).enumerate() {
            if !t.is_finite() || !v.is_finite() {
                return Err(ModelError::invalid(
                    format!("voltage breakpoint {k}"),
                    if t.is_finite() { v } else { t },
                    "times and voltages must be finite",
                ));
            }
            if k > 0 && t < times_s[k - 1] {
                return Err(ModelError::invalid(
                    format!("voltage.times_s[{k}]"),
                    t,
                    format!(
                        "times must not decrease (previous {}); give a time twice for a step",
                        times_s[k - 1]
                    ),
                ));
            }
            if k > 1 && t == times_s[k - 1] && t == times_s[k - 2] {
                return Err(ModelError::invalid(
                    format!("voltage.times_s[{k}]"),
                    t,
                    "a time may appear at most twice (once before and once after a step)",
                ));
            }
        }
        Ok(Self { times_s, values_v })
    }

    /// v_A(t), right-continuous at steps.
    pub fn at(&self, time_s: f64) -> f64 {
        self.evaluate(time_s, false)
    }

    /// The left limit v_A(t⁻) (the value just before a step at t).
    pub fn left_limit(&self, time_s: f64) -> f64 {
        self.evaluate(time_s, true)
    }

    fn evaluate(&self, t: f64, left: bool) -> f64 {
        let (ts, vs) = (&self.times_s, &self.values_v);
        let n = ts.len();
        if (left && t <= ts[0]) || (!left && t < ts[0]) {
            return vs[0];
        }
        // the last breakpoint k with t_k ≤ t (right) or t_k < t (left)
        let k = if left {
            ts.partition_point(|&tk| tk < t)
        } else {
            ts.partition_point(|&tk| tk <= t)
        } - 1;
        if k + 1 >= n {
            return vs[n - 1];
        }
        let (t0, t1) = (ts[k], ts[k + 1]);
        if t1 == t0 {
            return if left { vs[k] } else { vs[k + 1] };
        }
        vs[k] + (vs[k + 1] - vs[k]) * (t - t0) / (t1 - t0)
    }

    /// Times where v_A jumps (the integrator restarts there).
    pub fn discontinuities(&self) -> Vec<f64> {
        self.times_s
            .windows(2)
            .filter(|w| w[0] == w[1])
            .map(|w| w[0])
            .collect()
    }

    /// The breakpoints (t_k, v_k).
    pub fn breakpoints(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.times_s
            .iter()
            .copied()
            .zip(self.values_v.iter().copied())
    }

    /// Largest |v_A| of the program [V].
    pub fn max_abs_v(&self) -> f64 {
        self.values_v.iter().fold(0.0, |m, v| m.max(v.abs()))
    }
}
