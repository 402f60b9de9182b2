//! Amplitude spectra (rustfft) and peak picking for sampled signals.
//!
//! Amplitude spectrum of N samples x_k with window w_k, mean removed (optional), zero-padded to
//! M ≥ N points: A(f_m) = 2 |Σ w_k x_k e^{−2πi km/M}| / Σ w_k, so that a sine of amplitude a
//! on a bin reads a (the coherent gain Σw/N of the window is divided out).

use rustfft::num_complex::Complex;
use rustfft::FftPlanner;
use serde::{Deserialize, Serialize};

/// Window applied before the FFT.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Window {
    /// No window.
    Rectangular,
    /// Hann window.
    #[default]
    Hann,
}

/// Spectrum settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpectrumSettings {
    /// Window.
    #[serde(default)]
    pub window: Window,
    /// Remove the mean first.
    #[serde(default = "yes")]
    pub detrend_mean: bool,
    /// Zero-pad to this factor × the next power of two of the length.
    #[serde(default = "default_padding")]
    pub zero_padding: usize,
}

fn yes() -> bool {
    true
}
fn default_padding() -> usize {
    4
}

impl Default for SpectrumSettings {
    fn default() -> Self {
        Self {
            window: Window::Hann,
            detrend_mean: true,
            zero_padding: default_padding(),
        }
    }
}

/// One-sided amplitude spectrum: (frequencies [Hz], amplitudes [signal unit]).
pub fn amplitude_spectrum(
    samples: &[f64],
    sample_step_s: f64,
    settings: &SpectrumSettings,
) -> (Vec<f64>, Vec<f64>) {
    let n = samples.len();
    if n < 2 {
        return (vec![], vec![]);
    }
    let mean = if settings.detrend_mean {
        samples.iter().sum::<f64>() / n as f64
    } else {
        0.0
    };
    let w: Vec<f64> = (0..n)
        .map(|k| match settings.window {
            Window::Rectangular => 1.0,
            Window::Hann => {
                0.5 - 0.5 * (2.0 * std::f64::consts::PI * k as f64 / (n - 1) as f64).cos()
            }
        })
        .collect();
    let gain: f64 = w.iter().sum();
    let m = n.next_power_of_two() * settings.zero_padding.max(1);
    let mut buf: Vec<Complex<f64>> = (0..m)
        .map(|k| {
            Complex::new(
                if k < n {
                    (samples[k] - mean) * w[k]
                } else {
                    0.0
                },
                0.0,
            )
        })
        .collect();
    FftPlanner::<f64>::new()
        .plan_fft_forward(m)
        .process(&mut buf);
    let half = m / 2 + 1;
    let df = 1.0 / (m as f64 * sample_step_s);
    let freqs = (0..half).map(|k| k as f64 * df).collect();
    let amps = (0..half)
        .map(|k| buf[k].norm() * if k == 0 { 1.0 } else { 2.0 } / gain)
        .collect();
    (freqs, amps)
}

/// The `count` largest local maxima (above the zero bin), as (frequency, amplitude), largest first.
pub fn peaks(freqs: &[f64], amps: &[f64], count: usize) -> Vec<(f64, f64)> {
    let mut found: Vec<(f64, f64)> = (1..amps.len().saturating_sub(1))
        .filter(|&k| amps[k] > amps[k - 1] && amps[k] >= amps[k + 1])
        .map(|k| (freqs[k], amps[k]))
        .collect();
    found.sort_by(|a, b| b.1.total_cmp(&a.1));
    found.truncate(count);
    found
}
