//! Stick-slip metrics of a string run over an analysis window (after the start-up).

use super::dynamics::StringTrajectory;

/// What a run shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StickSlipMetrics {
    /// Window start [s].
    pub window_start_s: f64,
    /// Bit speed minimum [rad/s].
    pub bit_speed_min_rad_s: f64,
    /// Bit speed maximum [rad/s].
    pub bit_speed_max_rad_s: f64,
    /// Surface torque mean [N·m].
    pub surface_torque_mean_n_m: f64,
    /// Surface torque peak-to-peak [N·m].
    pub surface_torque_peak_to_peak_n_m: f64,
    /// Fraction of the window with |ω_bit| below the stick speed.
    pub stick_fraction: f64,
    /// Period of the bit-speed oscillation: 1/f of the highest peak of its amplitude spectrum
    /// over the window (Hann, mean removed, zero-padded ×4, rustfft; the peak refined by a
    /// parabola through the log-amplitudes of its three bins) [s]; NaN without a peak.
    pub period_s: f64,
    /// Whether stick-slip develops: the bit sticks (|ω_bit| below the stick speed) in the
    /// window.
    pub stick_slip: bool,
}

/// Metrics over `[window_start_s, end]`; `stick_speed_rad_s` is the speed below which the bit
/// counts as stuck.
pub fn metrics(
    run: &StringTrajectory,
    window_start_s: f64,
    stick_speed_rad_s: f64,
) -> Option<StickSlipMetrics> {
    let idx: Vec<usize> = (0..run.times_s.len())
        .filter(|&k| run.times_s[k] >= window_start_s)
        .collect();
    let bit: Vec<f64> = idx.iter().map(|&k| run.bit_speed_rad_s[k]).collect();
    let tq: Vec<f64> = idx.iter().map(|&k| run.surface_torque_n_m[k]).collect();
    let t: Vec<f64> = idx.iter().map(|&k| run.times_s[k]).collect();
    signal_metrics(&t, &bit, &tq, stick_speed_rad_s).map(|m| StickSlipMetrics {
        window_start_s,
        ..m
    })
}

/// The metrics of signals already cut to their window: times `t` (uniform), bit speed and a
/// torque (a string's surface torque; a rig's torque on bit) of one length.
pub fn signal_metrics(
    t: &[f64],
    bit: &[f64],
    tq: &[f64],
    stick_speed_rad_s: f64,
) -> Option<StickSlipMetrics> {
    if t.len() < 3 {
        return None;
    }
    let window_start_s = t[0];
    let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let max = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let stuck = bit.iter().filter(|w| w.abs() < stick_speed_rad_s).count();
    let step = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
    let (freqs, amps) =
        crate::signal::amplitude_spectrum(bit, step, &crate::signal::SpectrumSettings::default());
    // the highest local maximum, refined by a parabola through log-amplitudes of its bins
    let top = (1..amps.len().saturating_sub(1))
        .filter(|&k| amps[k] > amps[k - 1] && amps[k] >= amps[k + 1])
        .max_by(|&a, &b| amps[a].total_cmp(&amps[b]));
    let period_s = top
        .map(|k| {
            let (a, b, c) = (amps[k - 1].ln(), amps[k].ln(), amps[k + 1].ln());
            let shift = 0.5 * (a - c) / (a - 2.0 * b + c);
            let df = freqs[1] - freqs[0];
            1.0 / (freqs[k] + shift.clamp(-0.5, 0.5) * df)
        })
        .filter(|p| p.is_finite() && *p > 0.0)
        .unwrap_or(f64::NAN);
    Some(StickSlipMetrics {
        window_start_s,
        bit_speed_min_rad_s: min(bit),
        bit_speed_max_rad_s: max(bit),
        surface_torque_mean_n_m: tq.iter().sum::<f64>() / tq.len() as f64,
        surface_torque_peak_to_peak_n_m: max(tq) - min(tq),
        stick_fraction: stuck as f64 / bit.len() as f64,
        period_s,
        stick_slip: stuck > 0,
    })
}
