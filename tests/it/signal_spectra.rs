//! Amplitude spectra (rustfft): a known sine comes back with its frequency and amplitude.

use drillprobe::signal::{amplitude_spectrum, peaks, SpectrumSettings, Window};

#[test]
fn a_sine_is_recovered_with_its_frequency_and_amplitude() {
    let dt = 1e-3;
    let (f0, a0) = (1.65, 0.7);
    let x: Vec<f64> = (0..3000)
        .map(|k| 5.0 + a0 * (2.0 * std::f64::consts::PI * f0 * k as f64 * dt).sin())
        .collect();
    for window in [Window::Hann, Window::Rectangular] {
        let settings = SpectrumSettings {
            window,
            detrend_mean: true,
            zero_padding: 16,
        };
        let (f, a) = amplitude_spectrum(&x, dt, &settings);
        let p = peaks(&f, &a, 1)[0];
        assert!((p.0 - f0).abs() < 0.01, "{window:?}: peak at {} Hz", p.0);
        // on a zero-padded grid the peak is within a fraction of a bin of the true one
        assert!(
            (p.1 - a0).abs() < 0.02 * a0,
            "{window:?}: amplitude {}",
            p.1
        );
        // the offset 5.0 is gone; what is left at 0 Hz is leakage of the sine (≤ 1 %)
        assert!(a[0] < 0.01 * a0, "mean removed: {}", a[0]);
    }
}
