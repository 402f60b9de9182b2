//! Spring chains, written once for the bench's lumped chain and a string's FE chain: the
//! symmetric tridiagonal matrix of element values between neighbouring nodes, and the
//! eigenpairs of K φ = μ M φ through the symmetric M^{-1/2} K M^{-1/2} (faer).

use faer::{Mat, Side};

use crate::error::NumericalError;

/// The symmetric chain matrix of element values e_i between nodes i and i+1 (a node's diagonal
/// is the sum of its elements, its neighbours −e), plus `first` on (0, 0).
pub fn chain_matrix(elements: &[f64], first: f64) -> Mat<f64> {
    let n = elements.len() + 1;
    Mat::from_fn(n, n, |i, j| {
        if i == j {
            let mut d = if i == 0 { first } else { 0.0 };
            if i > 0 {
                d += elements[i - 1];
            }
            if i + 1 < n {
                d += elements[i];
            }
            d
        } else if i.abs_diff(j) == 1 {
            -elements[i.min(j)]
        } else {
            0.0
        }
    })
}

/// Eigenpairs of a chain: μ ascending and the modes as columns, M-normalised (φᵀMφ = 1).
#[derive(Debug, Clone)]
pub struct ChainEigenpairs {
    /// Eigenvalues μ_j = ω_j² (ascending).
    pub mu: Vec<f64>,
    /// Modes, one column per eigenvalue, over the free nodes.
    pub modes: Mat<f64>,
}

/// Eigenpairs of K φ = μ M φ for springs `stiffness[e]` between nodes e and e+1 and node
/// inertias `inertias`, with the nodes before `first_free` held (0: all free, 1: the first
/// node clamped). `what` names the problem in an error (faer's QR iteration not converging).
pub fn chain_eigenpairs(
    stiffness: &[f64],
    inertias: &[f64],
    first_free: usize,
    what: &str,
) -> Result<ChainEigenpairs, NumericalError> {
    let nodes = inertias.len();
    let n = nodes - first_free;
    let k = stiffness;
    let s: Vec<f64> = (0..n)
        .map(|i| 1.0 / inertias[i + first_free].sqrt())
        .collect();
    let a = Mat::from_fn(n, n, |i, j| {
        let (gi, gj) = (i + first_free, j + first_free);
        if i == j {
            let mut d = 0.0;
            if gi > 0 {
                d += k[gi - 1];
            }
            if gi + 1 < nodes {
                d += k[gi];
            }
            d * s[i] * s[i]
        } else if gi.abs_diff(gj) == 1 {
            -k[gi.min(gj)] * s[i] * s[j]
        } else {
            0.0
        }
    });
    let evd = a
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| NumericalError::new(what, format!("faer: {e:?}")))?;
    let mu: Vec<f64> = evd.S().column_vector().iter().copied().collect();
    let u = evd.U();
    Ok(ChainEigenpairs {
        mu,
        modes: Mat::from_fn(n, n, |i, j| u[(i, j)] * s[i]),
    })
}
