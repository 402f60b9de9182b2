//! Model adequacy of a fit: does the model explain the data to the noise model's level?
//!
//! With whitened residuals r_i = (y_i − ŷ_i)/σ_i, an adequate model leaves χ²/n = Σr²/n ≈ 1
//! (below 1 where the record is cleaner than the stated noise) and white residuals. A fit with
//! χ²/n above the threshold is *model inadequate*: its residuals are mostly misfit, not noise,
//! and its intervals cannot be the noise's. Whiteness per channel: the lag-1 autocorrelation
//! ρ_1 and the Ljung–Box statistic Q = n(n+2) Σ_{k=1}^{m} ρ_k²/(n − k), χ²_m under white noise
//! (Ljung & Box 1978), m = min(20, n/5). A fit whose residuals in some channel have a
//! Ljung–Box p-value below a stated floor is model inadequate too (off by default; the
//! localizations set it): a wrong set of contacts can reach χ²/n ≈ 1 with residuals that
//! keep the structure of what it missed.

use statrs::distribution::{ChiSquared, ContinuousCDF};

/// The default χ²/n above which a fit is model inadequate (the residual variance 1.5 times
/// the noise model's).
pub const DEFAULT_CHI2_THRESHOLD: f64 = 1.5;

/// Whiteness of one channel's residuals.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelWhiteness {
    /// Samples.
    pub samples: usize,
    /// χ²/n of the channel.
    pub chi2_per_sample: f64,
    /// ρ_1.
    pub lag1_autocorrelation: f64,
    /// Q of Ljung–Box.
    pub ljung_box_q: f64,
    /// m.
    pub lags: usize,
    /// P(χ²_m ≥ Q): small means not white.
    pub p_value: f64,
}

/// The adequacy of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct Adequacy {
    /// n, the residual count.
    pub residual_count: usize,
    /// χ²/n over every channel.
    pub chi2_per_residual: f64,
    /// The threshold it is held to.
    pub threshold: f64,
    /// Per channel, in the data's order.
    pub channels: Vec<ChannelWhiteness>,
    /// A channel whose Ljung–Box p-value is below this is not white (0: not tested).
    pub whiteness_p_min: f64,
}

impl Adequacy {
    /// Whether the model explains the data to the noise model's level.
    pub fn adequate(&self) -> bool {
        self.chi2_per_residual <= self.threshold && self.not_white().is_none()
    }

    /// The first channel whose residuals are not white (its index and whiteness), if any.
    pub fn not_white(&self) -> Option<(usize, &ChannelWhiteness)> {
        self.channels
            .iter()
            .enumerate()
            .find(|(_, c)| c.p_value < self.whiteness_p_min)
    }

    /// The same adequacy with the whiteness floor `p_min` on every channel's Ljung–Box
    /// p-value.
    pub fn with_whiteness(self, p_min: f64) -> Self {
        Self {
            whiteness_p_min: p_min,
            ..self
        }
    }

    /// The factor an inadequate fit's interval parts are multiplied by: √(χ²/n) (the
    /// Birge ratio) when above the threshold, 1 otherwise.
    pub fn interval_factor(&self) -> f64 {
        if self.adequate() {
            1.0
        } else {
            self.chi2_per_residual.sqrt()
        }
    }

    /// The sentence of an inadequate fit: χ²/n against the threshold and the widening.
    pub fn inadequacy_message(&self) -> String {
        if self.chi2_per_residual <= self.threshold {
            if let Some((k, c)) = self.not_white() {
                return format!(
                    "model inadequate: the residuals of channel {} are not white (Ljung-Box Q = {:.1} over {} lags, p = {:.1e}, below {:.0e}; rho1 {:+.3}) though chi2/n = {:.3} over {} residuals is within the threshold {}: the model leaves structure in the data",
                    k + 1,
                    c.ljung_box_q,
                    c.lags,
                    c.p_value,
                    self.whiteness_p_min,
                    c.lag1_autocorrelation,
                    self.chi2_per_residual,
                    self.residual_count,
                    self.threshold
                );
            }
        }
        format!(
            "model inadequate: chi2/n = {:.3} over {} residuals, above the threshold {} (the residual variance is {:.1} times the noise model's); the intervals are widened by sqrt(chi2/n) = {:.2}",
            self.chi2_per_residual,
            self.residual_count,
            self.threshold,
            self.chi2_per_residual,
            self.interval_factor()
        )
    }

    /// One sentence: χ²/n against the threshold, and each channel's whiteness.
    pub fn describe(&self, channel_names: &[&str]) -> String {
        let channels: Vec<String> = self
            .channels
            .iter()
            .enumerate()
            .map(|(k, c)| {
                format!(
                    "{} chi2/n {:.3}, rho1 {:+.3}, Ljung-Box Q {:.1} over {} lags (p {:.2e})",
                    channel_names.get(k).copied().unwrap_or("channel"),
                    c.chi2_per_sample,
                    c.lag1_autocorrelation,
                    c.ljung_box_q,
                    c.lags,
                    c.p_value
                )
            })
            .collect();
        format!(
            "chi2/n = {:.3} over {} residuals (threshold {}): {}; {}",
            self.chi2_per_residual,
            self.residual_count,
            self.threshold,
            if self.adequate() {
                "the model explains the data to the noise level"
            } else {
                "the model does not explain the data"
            },
            channels.join("; ")
        )
    }
}

/// The whiteness of one channel's residuals.
pub fn whiteness(r: &[f64]) -> ChannelWhiteness {
    let n = r.len();
    let chi2 = r.iter().map(|x| x * x).sum::<f64>() / n.max(1) as f64;
    let lags = (n / 5).clamp(1, 20);
    let mean = r.iter().sum::<f64>() / n.max(1) as f64;
    let var: f64 = r.iter().map(|x| (x - mean).powi(2)).sum();
    let rho = |k: usize| -> f64 {
        if var == 0.0 || k >= n {
            return 0.0;
        }
        (0..n - k)
            .map(|i| (r[i] - mean) * (r[i + k] - mean))
            .sum::<f64>()
            / var
    };
    let nf = n as f64;
    let q = nf
        * (nf + 2.0)
        * (1..=lags)
            .map(|k| rho(k).powi(2) / (nf - k as f64))
            .sum::<f64>();
    let p_value = ChiSquared::new(lags as f64)
        .map(|d| 1.0 - d.cdf(q))
        .unwrap_or(f64::NAN);
    ChannelWhiteness {
        samples: n,
        chi2_per_sample: chi2,
        lag1_autocorrelation: rho(1),
        ljung_box_q: q,
        lags,
        p_value,
    }
}

/// The adequacy of whitened residuals `r`, channel after channel of `lengths`.
pub fn assess(r: &[f64], lengths: &[usize], threshold: f64) -> Adequacy {
    let mut channels = Vec::with_capacity(lengths.len());
    let mut start = 0;
    for &len in lengths {
        let end = (start + len).min(r.len());
        channels.push(whiteness(&r[start..end]));
        start = end;
    }
    let n = r.len();
    Adequacy {
        residual_count: n,
        chi2_per_residual: r.iter().map(|x| x * x).sum::<f64>() / n.max(1) as f64,
        threshold,
        channels,
        whiteness_p_min: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic white sequence (a linear congruential generator through Box–Muller).
    fn white(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        let mut u = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| (-2.0 * u().ln()).sqrt() * (2.0 * std::f64::consts::PI * u()).cos())
            .collect()
    }

    #[test]
    fn white_noise_is_adequate_and_white_and_a_smooth_misfit_is_neither() {
        let r = white(4000, 7);
        let a = assess(&r, &[2000, 2000], DEFAULT_CHI2_THRESHOLD);
        assert!(a.adequate(), "{a:?}");
        assert!((a.chi2_per_residual - 1.0).abs() < 0.1);
        assert!(a.channels.iter().all(|c| c.p_value > 0.001), "{a:?}");
        assert_eq!(a.interval_factor(), 1.0);
        // noise plus a slow sine of amplitude 2: chi2/n ≈ 3, strongly correlated
        let misfit: Vec<f64> = r
            .iter()
            .enumerate()
            .map(|(i, x)| x + 2.0 * (i as f64 / 100.0).sin())
            .collect();
        let b = assess(&misfit, &[2000, 2000], DEFAULT_CHI2_THRESHOLD);
        assert!(!b.adequate());
        assert!((b.interval_factor() - b.chi2_per_residual.sqrt()).abs() < 1e-12);
        assert!(b
            .channels
            .iter()
            .all(|c| c.p_value < 1e-6 && c.lag1_autocorrelation > 0.5));
    }
}
