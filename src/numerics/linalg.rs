//! Dense least-squares pieces: JᵀJ, Jᵀr, the pseudo-inverse of a symmetric positive
//! semi-definite matrix through its eigen-decomposition, and the minimum-norm solution of an
//! over- or under-determined system through the truncated SVD.
//!
//! ```text
//! H⁺ = Σ_{λ_i > cut·λ_max} v_i v_iᵀ / λ_i          (H = Σ λ_i v_i v_iᵀ, symmetric PSD)
//! x  = Σ_{σ_i > cut·σ_max} v_i (u_iᵀ b) / σ_i      (A = U Σ Vᵀ)
//! ```
//!
//! A damped least-squares problem [J; √μ I] h ≈ [−r; 0] has the singular values
//! √(σ_i² + μ) and the right singular vectors of J, so one SVD of J answers it for every μ
//! ([`DampedLeastSquares`]): the Levenberg–Marquardt trials of one Jacobian.

use faer::{Mat, Side};

use crate::error::NumericalError;

/// H = JᵀJ for a Jacobian stored by rows (`jac[sample][parameter]`).
pub fn gram(jac: &[Vec<f64>]) -> Mat<f64> {
    let p = jac.first().map_or(0, |row| row.len());
    Mat::from_fn(p, p, |a, b| {
        jac.iter().map(|row| row[a] * row[b]).sum::<f64>()
    })
}

/// g = Jᵀr.
pub fn gradient(jac: &[Vec<f64>], r: &[f64]) -> Vec<f64> {
    let p = jac.first().map_or(0, |row| row.len());
    (0..p)
        .map(|a| jac.iter().zip(r).map(|(row, v)| row[a] * v).sum())
        .collect()
}

/// The eigen-decomposition of a symmetric positive semi-definite matrix with a relative cut:
/// eigenvalues at or below `cut · λ_max` are treated as zero (directions the data do not see).
#[derive(Debug, Clone)]
pub struct SymmetricPseudoInverse {
    values: Vec<f64>,
    vectors: Mat<f64>,
    cut: f64,
}

impl SymmetricPseudoInverse {
    /// Decomposes `h` (only its lower triangle is read) with the relative cut `relative_cut`.
    pub fn new(h: &Mat<f64>, relative_cut: f64) -> Result<Self, NumericalError> {
        let eig = h.self_adjoint_eigen(Side::Lower).map_err(|e| {
            NumericalError::new(
                "symmetric eigen-decomposition",
                format!("faer did not converge: {e:?}"),
            )
        })?;
        let p = h.nrows();
        let values: Vec<f64> = (0..p).map(|i| eig.S().column_vector()[i]).collect();
        if values.iter().any(|v| !v.is_finite()) {
            return Err(NumericalError::new(
                "symmetric eigen-decomposition",
                "non-finite eigenvalues (the matrix holds NaN or infinity)",
            ));
        }
        let vectors = eig.U().to_owned();
        let lmax = values.iter().copied().fold(0.0, f64::max);
        Ok(Self {
            values,
            vectors,
            cut: relative_cut * lmax,
        })
    }

    /// Dimension.
    pub fn dim(&self) -> usize {
        self.values.len()
    }

    /// The eigenvalues, ascending.
    pub fn eigenvalues(&self) -> &[f64] {
        &self.values
    }

    /// λ_max / λ_min (infinite when λ_min ≤ 0).
    pub fn condition_number(&self) -> f64 {
        let lmax = self.values.iter().copied().fold(0.0, f64::max);
        let lmin = self.values.iter().copied().fold(f64::INFINITY, f64::min);
        if lmin > 0.0 {
            lmax / lmin
        } else {
            f64::INFINITY
        }
    }

    fn kept(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.dim()).filter(|&i| self.values[i] > self.cut)
    }

    /// v_iᵀ g for eigenvector i.
    fn project(&self, i: usize, g: &[f64]) -> f64 {
        (0..self.dim()).map(|a| self.vectors[(a, i)] * g[a]).sum()
    }

    /// H⁺ g.
    pub fn apply(&self, g: &[f64]) -> Vec<f64> {
        let proj: Vec<(usize, f64)> = self.kept().map(|i| (i, self.project(i, g))).collect();
        (0..self.dim())
            .map(|a| {
                proj.iter()
                    .map(|&(i, c)| self.vectors[(a, i)] * c / self.values[i])
                    .sum()
            })
            .collect()
    }

    /// gᵀ H⁺ g.
    pub fn quadratic_form(&self, g: &[f64]) -> f64 {
        self.kept()
            .map(|i| {
                let c = self.project(i, g);
                c * c / self.values[i]
            })
            .sum()
    }

    /// H⁺ as a matrix.
    pub fn matrix(&self) -> Mat<f64> {
        let p = self.dim();
        let kept: Vec<usize> = self.kept().collect();
        Mat::from_fn(p, p, |a, b| {
            kept.iter()
                .map(|&i| self.vectors[(a, i)] * self.vectors[(b, i)] / self.values[i])
                .sum::<f64>()
        })
    }

    /// The unit eigenvectors whose eigenvalue is cut (the null space as the data see it).
    pub fn null_directions(&self) -> Vec<Vec<f64>> {
        (0..self.dim())
            .filter(|&i| self.values[i] <= self.cut)
            .map(|i| (0..self.dim()).map(|a| self.vectors[(a, i)]).collect())
            .collect()
    }
}

/// Minimum-norm least-squares solution of A x ≈ b by truncated SVD: singular values at or
/// below `cut · σ_max` are dropped.
pub fn min_norm_solve(a: &Mat<f64>, b: &[f64], cut: f64) -> Result<Vec<f64>, NumericalError> {
    let svd = a
        .thin_svd()
        .map_err(|e| NumericalError::new("singular value decomposition", format!("faer: {e:?}")))?;
    let (u, s, v) = (svd.U(), svd.S().column_vector(), svd.V());
    let k = s.nrows();
    let smax = (0..k).map(|i| s[i]).fold(0.0, f64::max);
    if !smax.is_finite() {
        return Err(NumericalError::new(
            "singular value decomposition",
            "non-finite singular values",
        ));
    }
    let mut x = vec![0.0; a.ncols()];
    for i in 0..k {
        if s[i] > cut * smax {
            let coef: f64 = (0..a.nrows()).map(|r| u[(r, i)] * b[r]).sum::<f64>() / s[i];
            for (q, xq) in x.iter_mut().enumerate() {
                *xq += coef * v[(q, i)];
            }
        }
    }
    Ok(x)
}

/// The thin SVD of a Jacobian J (m × n) with J's residual projections, for the minimum-norm
/// solutions of [J; √μ I] h ≈ [−r; 0] at any damping μ:
///
/// ```text
/// h(μ) = −Σ_{√(σ_i² + μ) > cut·√(σ_max² + μ)} σ_i (u_iᵀ r) / (σ_i² + μ) · v_i
/// ```
///
/// which is [`min_norm_solve`] of the stacked system (its singular values √(σ_i² + μ), its
/// left vectors [J v_i; √μ v_i] / √(σ_i² + μ)); directions with σ_i = 0 (m < n) add nothing.
#[derive(Debug, Clone)]
pub struct DampedLeastSquares {
    /// σ_i, one per column of `directions`.
    singular_values: Vec<f64>,
    /// u_iᵀ r.
    projections: Vec<f64>,
    /// v_i (n × k).
    directions: Mat<f64>,
}

impl DampedLeastSquares {
    /// Decomposes J (`jac[row][parameter]`) and projects r on its left singular vectors.
    pub fn new(jac: &[Vec<f64>], r: &[f64]) -> Result<Self, NumericalError> {
        let (m, n) = (r.len(), jac.first().map_or(0, |row| row.len()));
        let a = Mat::from_fn(m, n, |i, q| jac[i][q]);
        let svd = a.thin_svd().map_err(|e| {
            NumericalError::new("singular value decomposition", format!("faer: {e:?}"))
        })?;
        let (u, s, v) = (svd.U(), svd.S().column_vector(), svd.V());
        let k = s.nrows();
        let singular_values: Vec<f64> = (0..k).map(|i| s[i]).collect();
        if singular_values.iter().any(|v| !v.is_finite()) {
            return Err(NumericalError::new(
                "singular value decomposition",
                "non-finite singular values",
            ));
        }
        let projections = (0..k)
            .map(|i| (0..m).map(|row| u[(row, i)] * r[row]).sum())
            .collect();
        Ok(Self {
            singular_values,
            projections,
            directions: v.to_owned(),
        })
    }

    /// h(μ), with singular values of the stacked system at or below `cut` times its largest
    /// dropped.
    pub fn step(&self, mu: f64, cut: f64) -> Vec<f64> {
        let n = self.directions.nrows();
        let largest = self.singular_values.iter().fold(0.0f64, |m, &s| m.max(s));
        let threshold = cut * (largest * largest + mu).sqrt();
        let mut h = vec![0.0; n];
        for (i, (&sigma, &projection)) in self
            .singular_values
            .iter()
            .zip(&self.projections)
            .enumerate()
        {
            let damped = sigma * sigma + mu;
            if damped.sqrt() > threshold && sigma > 0.0 {
                let coef = -sigma * projection / damped;
                for (q, hq) in h.iter_mut().enumerate() {
                    *hq += coef * self.directions[(q, i)];
                }
            }
        }
        h
    }
}

/// Negative pivots of the LDLᵀ factorization of the symmetric tridiagonal matrix with
/// diagonal `diag` and off-diagonal `off` (`off[i]` couples i and i+1), restricted to the rows
/// and columns `rows` (a clamped end drops its node): by Sylvester's law of inertia, the number
/// of negative eigenvalues — the Wittrick–Williams sign count. A zero pivot counts as negative
/// (the count of eigenvalues strictly below the shift).
pub fn tridiagonal_negative_pivots(
    diag: &[f64],
    off: &[f64],
    rows: std::ops::Range<usize>,
) -> usize {
    let first = rows.start;
    let mut negatives = 0usize;
    let mut pivot = 0.0f64;
    for i in rows {
        let mut d = diag[i];
        if i > first {
            d -= off[i - 1] * off[i - 1] / pivot;
        }
        if d == 0.0 {
            d = -f64::EPSILON * diag[i].abs().max(1.0);
        }
        if d < 0.0 {
            negatives += 1;
        }
        pivot = d;
    }
    negatives
}

/// The dense m × m matrix (row-major) of a linear map given by its products `apply(v, out)`
/// (out = A v), built column by column from A e_k.
pub fn dense_from_products(m: usize, mut apply: impl FnMut(&[f64], &mut [f64])) -> Vec<f64> {
    let mut a = vec![0.0; m * m];
    let mut e = vec![0.0; m];
    let mut col = vec![0.0; m];
    for k in 0..m {
        e[k] = 1.0;
        apply(&e, &mut col);
        e[k] = 0.0;
        for r in 0..m {
            a[r * m + k] = col[r];
        }
    }
    a
}
