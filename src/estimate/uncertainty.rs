//! Uncertainty of an output-error estimate at its optimum, in θ = ln(p/p0).
//!
//! ```text
//! H = JᵀJ (whitened residuals r, Jacobian J = ∂r/∂θ)
//! nominal:   Cov = H⁻¹                              (white noise of the nominal σ)
//! residual:  Cov = s² H⁻¹, s² = ‖r‖²/(m − p)        (white noise of the observed size)
//! HAC:       Cov = H⁻¹ S H⁻¹, S = Σ_{|l|≤L} (1 − |l|/(L+1)) Σ_t g_t g_{t−l}ᵀ, g_t = J_tᵀ r_t
//! ```
//! The last (Newey–West, Bartlett weights) is what the tables report: it takes the residuals as
//! they are — larger than the sensor noise and correlated over many samples when the model is
//! coarser than the truth — and needs no model of the discrepancy. The bandwidth L per channel
//! is twice the lag at which the residual autocorrelation first drops below 0.05 (at most m/4).
//! Sums run within a channel (no lag crosses from one channel into the next).

use faer::Mat;

/// The covariances and what they say about identifiability.
#[derive(Debug, Clone)]
pub struct Uncertainty {
    /// σ(θ) from H⁻¹ (nominal noise).
    pub nominal_std: Vec<f64>,
    /// σ(θ) from s² H⁻¹.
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
    /// Eigenvectors of H with λ < 1e-10 λ_max: directions the data do not determine,
    /// as unit vectors over the unknowns.
    pub unidentifiable_directions: Vec<Vec<f64>>,
}

/// Computes the three covariances. `channel_lengths` splits r and J into channels.
pub fn gauss_newton_uncertainty(
    r: &[f64],
    jac: &[Vec<f64>],
    channel_lengths: &[usize],
) -> Uncertainty {
    let m = r.len();
    let p = jac.first().map(|row| row.len()).unwrap_or(0);
    let h = Mat::from_fn(p, p, |a, b| {
        jac.iter().map(|row| row[a] * row[b]).sum::<f64>()
    });
    // pseudo-inverse through the eigen-decomposition (H is symmetric PSD)
    let eig = h
        .self_adjoint_eigen(faer::Side::Lower)
        .expect("eigen-decomposition of a finite symmetric matrix");
    let (vals, vecs) = (eig.S().column_vector(), eig.U());
    let lmax = (0..p).map(|i| vals[i]).fold(0.0, f64::max);
    let lmin = (0..p).map(|i| vals[i]).fold(f64::INFINITY, f64::min);
    let cut = 1e-10 * lmax;
    let mut unidentifiable = Vec::new();
    let hinv = Mat::from_fn(p, p, |a, b| {
        (0..p)
            .filter(|&i| vals[i] > cut)
            .map(|i| vecs[(a, i)] * vecs[(b, i)] / vals[i])
            .sum::<f64>()
    });
    for i in 0..p {
        if vals[i] <= cut {
            unidentifiable.push((0..p).map(|a| vecs[(a, i)]).collect());
        }
    }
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
    Uncertainty {
        nominal_std,
        residual_std,
        honest_std,
        correlation,
        residual_rms: (rss / m.max(1) as f64).sqrt(),
        bandwidths,
        condition_number: if lmin > 0.0 {
            lmax / lmin
        } else {
            f64::INFINITY
        },
        unidentifiable_directions: unidentifiable,
    }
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

/// The shift Δθ = −H⁺ Jᵀ δ the estimate would make if the estimation model were replaced by a
/// finer reference model: δ = (ŷ_ref − ŷ)/σ at the estimate (whitened), one Gauss–Newton step
/// (Jᵀr = 0 at the optimum). |Δθ| is the model-discrepancy term of the reported intervals.
pub fn discrepancy_shift(jac: &[Vec<f64>], delta: &[f64]) -> Vec<f64> {
    let p = jac.first().map(|row| row.len()).unwrap_or(0);
    let h = Mat::from_fn(p, p, |a, b| {
        jac.iter().map(|row| row[a] * row[b]).sum::<f64>()
    });
    let g: Vec<f64> = (0..p)
        .map(|a| jac.iter().zip(delta).map(|(row, d)| row[a] * d).sum())
        .collect();
    let eig = h
        .self_adjoint_eigen(faer::Side::Lower)
        .expect("eigen-decomposition of a finite symmetric matrix");
    let (vals, vecs) = (eig.S().column_vector(), eig.U());
    let lmax = (0..p).map(|i| vals[i]).fold(0.0, f64::max);
    (0..p)
        .map(|a| {
            -(0..p)
                .filter(|&i| vals[i] > 1e-10 * lmax)
                .map(|i| {
                    let proj: f64 = (0..p).map(|b| vecs[(b, i)] * g[b]).sum();
                    vecs[(a, i)] * proj / vals[i]
                })
                .sum::<f64>()
        })
        .collect()
}
