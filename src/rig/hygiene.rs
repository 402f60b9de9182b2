//! Real-record hygiene: the top-speed channel's glitches masked, and the noise level of a
//! channel read off the record.
//!
//! Two kinds of glitch are seen on the UFRJ rig's top speed: single-sample spikes (to −200 rpm
//! from ~50 rpm) and stretches where the reading toggles between two levels while the top is
//! slow. A sample is a spike where it departs from the running median of `median_samples`
//! samples by more than `spike_threshold_rad_s`; a toggling stretch is a run in which spikes
//! come closer than `toggle_gap_samples` to each other, at least `toggle_min_spikes` of them.
//! A spike alone is replaced by the straight line between its unmasked neighbours; a toggling
//! stretch by the running mean of the raw reading over the stretch's scale (the speed sensor's
//! count is right on average: where the bit and the torque show the top at rest, the raw mean
//! is near zero while the reading between spikes is not).

/// How glitches are found.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GlitchSettings {
    /// A sample further than this from the running median is a spike [rad/s].
    #[serde(default = "default_spike")]
    pub spike_threshold_rad_s: f64,
    /// Width of the running median [samples], odd.
    #[serde(default = "default_median")]
    pub median_samples: usize,
    /// Spikes closer than this belong to one toggling stretch [samples].
    #[serde(default = "default_gap")]
    pub toggle_gap_samples: usize,
    /// A stretch of at least this many spikes is a toggling stretch.
    #[serde(default = "default_min_spikes")]
    pub toggle_min_spikes: usize,
}

fn default_spike() -> f64 {
    // 30 rpm
    30.0 * std::f64::consts::PI / 30.0
}
fn default_median() -> usize {
    9
}
fn default_gap() -> usize {
    40
}
fn default_min_spikes() -> usize {
    4
}

impl Default for GlitchSettings {
    fn default() -> Self {
        Self {
            spike_threshold_rad_s: default_spike(),
            median_samples: default_median(),
            toggle_gap_samples: default_gap(),
            toggle_min_spikes: default_min_spikes(),
        }
    }
}

impl GlitchSettings {
    /// Checks the values; the reason names the field.
    pub fn validate(&self) -> Result<(), (String, String)> {
        if !(self.spike_threshold_rad_s.is_finite() && self.spike_threshold_rad_s > 0.0) {
            return Err(("spike_threshold_rad_s".into(), "must be > 0".into()));
        }
        if self.median_samples < 3 || self.median_samples.is_multiple_of(2) {
            return Err(("median_samples".into(), "must be odd and >= 3".into()));
        }
        if self.toggle_gap_samples < 2 {
            return Err(("toggle_gap_samples".into(), "must be >= 2".into()));
        }
        if self.toggle_min_spikes < 2 {
            return Err(("toggle_min_spikes".into(), "must be >= 2".into()));
        }
        Ok(())
    }
}

/// A channel cleaned of its glitches, with what was done.
#[derive(Debug, Clone, PartialEq)]
pub struct Cleaned {
    /// The cleaned samples.
    pub values: Vec<f64>,
    /// Whether each sample was replaced.
    pub masked: Vec<bool>,
    /// Isolated spikes (replaced by interpolation).
    pub spikes: usize,
    /// Toggling stretches as (first, last) sample indices (replaced by the running mean).
    pub toggling: Vec<(usize, usize)>,
}

impl Cleaned {
    /// Samples replaced.
    pub fn masked_count(&self) -> usize {
        self.masked.iter().filter(|m| **m).count()
    }

    /// Samples inside toggling stretches.
    pub fn toggling_samples(&self) -> usize {
        self.toggling.iter().map(|(a, b)| b - a + 1).sum()
    }
}

/// The running median of `x` over `width` samples (shrunk at the ends).
pub fn running_median(x: &[f64], width: usize) -> Vec<f64> {
    let h = width / 2;
    let mut buf = Vec::with_capacity(width);
    (0..x.len())
        .map(|i| {
            buf.clear();
            buf.extend_from_slice(&x[i.saturating_sub(h)..(i + h + 1).min(x.len())]);
            buf.sort_by(f64::total_cmp);
            buf[buf.len() / 2]
        })
        .collect()
}

/// Finds and replaces the glitches of `x` (module docs).
pub fn clean(x: &[f64], s: &GlitchSettings) -> Cleaned {
    let n = x.len();
    let med = running_median(x, s.median_samples);
    let spike: Vec<usize> = (0..n)
        .filter(|&i| (x[i] - med[i]).abs() > s.spike_threshold_rad_s)
        .collect();
    // group the spikes into runs with gaps below toggle_gap_samples
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for &i in &spike {
        match groups.last_mut() {
            Some(g) if i - g[g.len() - 1] < s.toggle_gap_samples => g.push(i),
            _ => groups.push(vec![i]),
        }
    }
    let mut masked = vec![false; n];
    let mut values = x.to_vec();
    let mut toggling = Vec::new();
    let mut isolated = Vec::new();
    for g in groups {
        if g.len() >= s.toggle_min_spikes {
            let (a, b) = (g[0], g[g.len() - 1]);
            toggling.push((a, b));
            // the running mean of the raw reading over the gap scale
            let h = s.toggle_gap_samples;
            for i in a..=b {
                let (lo, hi) = (i.saturating_sub(h), (i + h + 1).min(n));
                values[i] = x[lo..hi].iter().sum::<f64>() / (hi - lo) as f64;
                masked[i] = true;
            }
        } else {
            isolated.extend(g);
        }
    }
    for &i in &isolated {
        masked[i] = true;
    }
    // spikes alone: the straight line between the nearest unmasked neighbours
    for &i in &isolated {
        let before = (0..i).rev().find(|&j| !masked[j]);
        let after = (i + 1..n).find(|&j| !masked[j]);
        values[i] = match (before, after) {
            (Some(a), Some(b)) => {
                let w = (i - a) as f64 / (b - a) as f64;
                values[a] * (1.0 - w) + values[b] * w
            }
            (Some(a), None) => values[a],
            (None, Some(b)) => values[b],
            (None, None) => med[i],
        };
    }
    Cleaned {
        values,
        masked,
        spikes: isolated.len(),
        toggling,
    }
}

/// The noise σ of a smooth signal sampled finely, from its third differences: for white noise
/// of σ, Δ³x has variance 20 σ²; the median absolute deviation makes it robust to the signal's
/// own kinks (σ = 1.4826 MAD(Δ³x) / √20).
pub fn noise_sigma(x: &[f64]) -> f64 {
    if x.len() < 8 {
        return f64::NAN;
    }
    let mut d: Vec<f64> = x
        .windows(4)
        .map(|w| w[3] - 3.0 * w[2] + 3.0 * w[1] - w[0])
        .collect();
    d.sort_by(f64::total_cmp);
    let m = d[d.len() / 2];
    let mut dev: Vec<f64> = d.iter().map(|v| (v - m).abs()).collect();
    dev.sort_by(f64::total_cmp);
    1.4826 * dev[dev.len() / 2] / 20f64.sqrt()
}
