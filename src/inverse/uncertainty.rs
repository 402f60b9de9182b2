//! Uncertainty of an output-error estimate at its optimum, in θ = ln(p/p0).
//!
//! ```text
//! H = JᵀJ (whitened residuals r, Jacobian J = ∂r/∂θ)
//! nominal:   Cov = H⁺                               (white noise of the nominal σ)
//! residual:  Cov = s² H⁺, s² = ‖r‖²/(m − p)         (white noise of the observed size)
//! HAC:       Cov = H⁺ S H⁺, S = Σ_{|l|≤L} (1 − |l|/(L+1)) Σ_t g_t g_{t−l}ᵀ, g_t = J_tᵀ r_t
//! ```
//! The last (Newey–West, Bartlett weights) is what the tables report: it takes the residuals as
//! they are — larger than the sensor noise and correlated over many samples when the model is
//! coarser than the truth — and needs no model of the discrepancy. The bandwidth L per channel
//! is twice the lag at which the residual autocorrelation first drops below 0.05 (at most m/4).
//! Sums run within a channel (no lag crosses from one channel into the next). H⁺ drops the
//! eigenvalues below `eigenvalue_cut · λ_max` (default 1e-10): those directions are reported as
//! not identifiable.
//!
//! Two first-order shifts complete an interval (one Gauss–Newton step from the optimum, where
//! Jᵀr = 0): the model discrepancy Δθ = −H⁺Jᵀδ for the prediction difference δ of a finer
//! reference model, and a consider term of the same form for a held parameter off by its σ.

use faer::Mat;

use crate::error::NumericalError;
use crate::numerics::linalg::{gradient, gram, SymmetricPseudoInverse};

/// The covariances and what they say about identifiability.
#[derive(Debug, Clone)]
pub struct Uncertainty {
    /// σ(θ) from H⁺ (nominal noise).
    pub nominal_std: Vec<f64>,
    /// σ(θ) from s² H⁺.
    pub residual_std: Vec<f64>,
    /// σ(θ) from the HAC sandwich (reported).
    pub honest_std: Vec<f64>,
    /// Correlation matrix of the HAC covariance.
    pub correlation: Vec<Vec<f64>>,
    /// RMS of the whitened residuals (1 if the misfit is sensor noise only).
    pub residual_rms: f64,
    /// HAC bandwidth per channel [samples].
    pub bandwidths: Vec<usize>,
    /// λ_max/λ_min of H.
    pub condition_number: f64,
    /// Eigenvectors of H with λ ≤ cut·λ_max: directions the data do not determine, as unit
    /// vectors over the unknowns.
    pub unidentifiable_directions: Vec<Vec<f64>>,
}

/// Computes the three covariances. `channel_lengths` splits r and J into channels.
pub fn gauss_newton_uncertainty(
    r: &[f64],
    jac: &[Vec<f64>],
    channel_lengths: &[usize],
    eigenvalue_cut: f64,
) -> Result<Uncertainty, NumericalError> {
    let m = r.len();
    let p = jac.first().map(|row| row.len()).unwrap_or(0);
    let pinv = SymmetricPseudoInverse::new(&gram(jac), eigenvalue_cut)?;
    let hinv = pinv.matrix();
    let rss: f64 = r.iter().map(|v| v * v).sum();
    let s2 = rss / (m.saturating_sub(p)).max(1) as f64;
    // HAC meat, channel by channel
    let g: Vec<Vec<f64>> = jac
        .iter()
        .zip(r)
        .map(|(row, ri)| row.iter().map(|v| v * ri).collect())
        .collect();
    let mut meat = Mat::<f64>::zeros(p, p);
    let mut bandwidths = Vec::new();
    let mut start = 0;
    for &len in channel_lengths {
        let rc = &r[start..start + len];
        let gc = &g[start..start + len];
        let bw = bandwidth(rc);
        bandwidths.push(bw);
        for lag in 0..=bw {
            let w = if lag == 0 {
                1.0
            } else {
                1.0 - lag as f64 / (bw as f64 + 1.0)
            };
            for t in lag..len {
                for a in 0..p {
                    for b in 0..p {
                        let v = gc[t][a] * gc[t - lag][b];
                        meat[(a, b)] += w * v;
                        if lag > 0 {
                            meat[(b, a)] += w * v;
                        }
                    }
                }
            }
        }
        start += len;
    }
    let hac = &hinv * &meat * &hinv;
    let nominal_std: Vec<f64> = (0..p).map(|a| hinv[(a, a)].max(0.0).sqrt()).collect();
    let residual_std: Vec<f64> = nominal_std.iter().map(|s| s * s2.sqrt()).collect();
    let honest_std: Vec<f64> = (0..p).map(|a| hac[(a, a)].max(0.0).sqrt()).collect();
    let correlation = (0..p)
        .map(|a| {
            (0..p)
                .map(|b| hac[(a, b)] / (honest_std[a] * honest_std[b]).max(1e-300))
                .collect()
        })
        .collect();
    Ok(Uncertainty {
        nominal_std,
        residual_std,
        honest_std,
        correlation,
        residual_rms: (rss / m.max(1) as f64).sqrt(),
        bandwidths,
        condition_number: pinv.condition_number(),
        unidentifiable_directions: pinv.null_directions(),
    })
}

/// Twice the first lag where the autocorrelation of `r` drops below 0.05 (at most len/4).
fn bandwidth(r: &[f64]) -> usize {
    let n = r.len();
    let mean = r.iter().sum::<f64>() / n.max(1) as f64;
    let c0: f64 = r.iter().map(|v| (v - mean).powi(2)).sum();
    if c0 <= 0.0 || n < 8 {
        return 0;
    }
    let max_lag = n / 4;
    for lag in 1..max_lag {
        let c: f64 = (lag..n).map(|t| (r[t] - mean) * (r[t - lag] - mean)).sum();
        if c / c0 < 0.05 {
            return (2 * lag).min(max_lag);
        }
    }
    max_lag
}

/// The shift Δθ = −H⁺ Jᵀ δ the estimate would make for a change δ of the whitened residuals
/// (one Gauss–Newton step from the optimum, where Jᵀr = 0): with δ = (ŷ_ref − ŷ)/σ of a finer
/// reference model it is the model-discrepancy term of the intervals; with δ = ∂r/∂c · σ_c of a
/// held parameter c it is that parameter's consider term.
pub fn first_order_shift(
    jac: &[Vec<f64>],
    delta: &[f64],
    eigenvalue_cut: f64,
) -> Result<Vec<f64>, NumericalError> {
    let pinv = SymmetricPseudoInverse::new(&gram(jac), eigenvalue_cut)?;
    Ok(pinv
        .apply(&gradient(jac, delta))
        .into_iter()
        .map(|v| -v)
        .collect())
}
