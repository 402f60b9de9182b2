//! The information limit: the Fisher information of a forward operator's predicted channels and
//! the Cramér–Rao bound it gives, for white Gaussian sensor noise of σ_c per channel.
//!
//! ```text
//! F_qr = Σ_c Σ_k (∂ŷ_c(t_k)/∂p_q)(∂ŷ_c(t_k)/∂p_r) / σ_c²,     Cov(p̂) ⪰ F⁻¹
//! σ_CRB(p_q) = √(F⁻¹)_qq
//! ```
//! No unbiased estimator from these data can do better; evaluated on the *truth* model at the
//! true parameters it is the limit the data set, whatever estimator is used. Parameters not in
//! the list are known (held); listing a nuisance parameter makes the bound pay for it.

use crate::error::NumericalError;
use crate::forward::{Channel, ForwardOperator};
use crate::numerics::linalg::SymmetricPseudoInverse;

/// The Cramér–Rao bound of a set of parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct CramerRao<P> {
    /// The parameters, in order.
    pub parameters: Vec<P>,
    /// Their values [SI].
    pub values: Vec<f64>,
    /// σ_CRB [SI].
    pub std: Vec<f64>,
    /// Correlation matrix of F⁻¹.
    pub correlation: Vec<Vec<f64>>,
    /// λ_max/λ_min of F scaled to relative parameters.
    pub condition_number: f64,
}

/// F⁻¹ at the operator's current parameter values, for channels with noise σ.
pub fn cramer_rao<O: ForwardOperator>(
    operator: &O,
    channels: &[(Channel, f64)],
    wrt: &[O::Parameter],
) -> Result<CramerRao<O::Parameter>, NumericalError> {
    let list: Vec<Channel> = channels.iter().map(|c| c.0).collect();
    let pred = operator
        .predict_with_sensitivities(&list, wrt)
        .map_err(|e| NumericalError::new("Cramér–Rao bound", e.to_string()))?;
    let p = wrt.len();
    let values: Vec<f64> = wrt.iter().map(|q| operator.value(*q)).collect();
    // in relative parameters (p_q ∂/∂p_q), so that the cut and the condition number mean the
    // same for a position in metres and a torque in N·m
    let scale: Vec<f64> = values.iter().map(|v| v.abs().max(1e-300)).collect();
    let f = faer::Mat::from_fn(p, p, |a, b| {
        let mut s = 0.0;
        for (ci, (_, sigma)) in channels.iter().enumerate() {
            let (sa, sb) = (&pred.sensitivities[ci][a], &pred.sensitivities[ci][b]);
            s += sa.iter().zip(sb).map(|(x, y)| x * y).sum::<f64>() / (sigma * sigma);
        }
        s * scale[a] * scale[b]
    });
    let pinv = SymmetricPseudoInverse::new(&f, 1e-14)?;
    let inv = pinv.matrix();
    let std: Vec<f64> = (0..p)
        .map(|a| inv[(a, a)].max(0.0).sqrt() * scale[a])
        .collect();
    let correlation = (0..p)
        .map(|a| {
            (0..p)
                .map(|b| inv[(a, b)] / (inv[(a, a)] * inv[(b, b)]).sqrt().max(1e-300))
                .collect()
        })
        .collect();
    Ok(CramerRao {
        parameters: wrt.to_vec(),
        values,
        std: if pinv.null_directions().is_empty() {
            std
        } else {
            vec![f64::INFINITY; p]
        },
        correlation,
        condition_number: pinv.condition_number(),
    })
}
