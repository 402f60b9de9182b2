//! A banded LU with partial pivoting for diffsol's dense (nalgebra) Newton matrices, in a
//! bandwidth-reducing order of the states found from the matrix itself.
//!
//! ```text
//! A = I c − J (BDF's Newton matrix), P A Pᵀ banded: lower bandwidth p, upper q
//! P: reverse Cuthill–McKee order of the pattern of A + Aᵀ (nonzeros seen so far)
//! factor (LAPACK gbtrf's scheme): P A Pᵀ = P₁L₁ ⋯ P_{n−1}L_{n−1} U, U of upper bandwidth p + q
//! cost per factorization O(n p (p + q)), per solve O(n (2p + q)), against n³/3 and n² dense
//! ```
//! A lumped chain's Jacobian couples each node to its neighbours only (positions, speeds, the
//! motor current beside the drive), so in the interleaved order the order finds it is banded
//! with p, q ≈ 2 whatever the state layout; a modal model's matrix is dense (p, q ≈ n), and
//! nalgebra's dense LU takes it over ([`BandedFactors::pays`]). The pattern is checked at
//! every factorization and the order recomputed when a nonzero falls outside the band, so a
//! matrix that gains couplings (a friction slope that becomes nonzero) is never factored
//! wrongly. Built for [`crate::simulate`]'s BDF runs; nbatch = 1 only.

use diffsol::{
    Context, Matrix, MatrixCommon, NalgebraContext, NalgebraLU, NalgebraMat, NalgebraVec, Vector,
};
use diffsol_la::error::{LaError, LinearSolverError};
use diffsol_la::LinearOp;

/// The banded LU: diffsol's matrix, the order, the pattern and the factors.
#[derive(Default)]
pub struct BandedLu {
    /// The matrix diffsol fills (dense, nalgebra), allocated by `set_sparsity`.
    matrix: Option<NalgebraMat<f64>>,
    /// The factorization of the reordered matrix.
    factors: BandedFactors,
    /// `pattern[i n + j]`: whether A_ij has been nonzero at any factorization.
    pattern: Vec<bool>,
    /// nalgebra's dense LU, which takes over for good once the band is too wide to pay
    /// ([`BandedFactors::pays`]): a modal model's matrix.
    dense: Option<NalgebraLU<f64>>,
}

/// P A Pᵀ = P₁L₁ ⋯ U in a row-major n×n array, with the order P and the bandwidths.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BandedFactors {
    n: usize,
    /// `order[k]`: the state in position k of the reordered matrix.
    order: Vec<usize>,
    /// `position[i]`: where state i sits in the reordered matrix.
    position: Vec<usize>,
    /// Lower bandwidth p of the reordered matrix.
    lower: usize,
    /// Upper bandwidth q of the reordered matrix (U's is p + q after pivoting).
    upper: usize,
    /// U (row k: columns k ..= k + p + q), row-major; below the diagonal the eliminated
    /// entries, which are not read again (L is `multipliers`).
    lu: Vec<f64>,
    /// The row swapped with row k at step k.
    pivots: Vec<usize>,
    /// Step k's multipliers (rows k+1 ..= k+p), p per step, contiguous for the solves.
    multipliers: Vec<f64>,
    /// 1 / U_kk (a solve's back substitution is a chain of dependent rows: a multiplication
    /// there is shorter than a division).
    inverse_diagonal: Vec<f64>,
    /// U's row k right of the diagonal divided by U_kk, p + q per row (zero past column n):
    /// the back substitution's chain of dependent rows then waits for one product per row.
    scaled_upper: Vec<f64>,
    /// A zero pivot was met: the matrix is singular.
    singular: bool,
}

impl BandedFactors {
    /// Lower and upper bandwidth of the reordered matrix.
    pub fn bandwidths(&self) -> (usize, usize) {
        (self.lower, self.upper)
    }

    /// Whether the band is narrow enough to beat a dense LU: 3 (p + q) < n. A contact chain's
    /// band (p = q = 2) pays from about 25 states, most with several sensitivities; a modal
    /// model's (p, q ≈ n) does not, the same arithmetic in less tuned loops (the ratios:
    /// docs/benchmarks.md).
    pub fn pays(&self) -> bool {
        3 * (self.lower + self.upper) < self.n
    }

    /// The order of the states (position → state).
    pub fn order(&self) -> &[usize] {
        &self.order
    }

    /// Sets the order of `pattern` (n×n, row-major): reverse Cuthill–McKee of its symmetric
    /// part, kept only if it narrows the band; then the bandwidths under it.
    pub fn reorder(&mut self, n: usize, pattern: &[bool]) {
        let rcm = reverse_cuthill_mckee(n, pattern);
        let identity: Vec<usize> = (0..n).collect();
        let (band_rcm, band_identity) = (
            bandwidths(n, pattern, &rcm),
            bandwidths(n, pattern, &identity),
        );
        let (order, (lower, upper)) = if band_rcm.0 + band_rcm.1 < band_identity.0 + band_identity.1
        {
            (rcm, band_rcm)
        } else {
            (identity, band_identity)
        };
        self.position = vec![0; n];
        for (k, &i) in order.iter().enumerate() {
            self.position[i] = k;
        }
        self.n = n;
        self.order = order;
        self.lower = lower;
        self.upper = upper;
        self.lu = vec![0.0; n * n];
        self.pivots = vec![0; n];
    }

    /// Whether A_ij lies inside the band of the current order.
    fn in_band(&self, i: usize, j: usize) -> bool {
        let (r, c) = (self.position[i], self.position[j]);
        (r <= c || r - c <= self.lower) && (c <= r || c - r <= self.upper)
    }

    /// Factors A (`entry(i, j)` = A_ij), every nonzero of which lies in the band.
    pub fn factor(&mut self, entry: impl Fn(usize, usize) -> f64) {
        let n = self.n;
        let (p, q) = (self.lower, self.upper);
        let lu = &mut self.lu;
        // row r holds its multipliers in [r − p, r) and U's part in [r, r + p + q]
        for r in 0..n {
            let (first, last) = (r.saturating_sub(p), (r + p + q).min(n - 1));
            let i = self.order[r];
            let row = &mut lu[r * n..(r + 1) * n];
            for (c, value) in row.iter_mut().enumerate().take(last + 1).skip(first) {
                *value = if c <= r + q {
                    entry(i, self.order[c])
                } else {
                    0.0
                };
            }
        }
        self.singular = false;
        self.multipliers.clear();
        self.multipliers.resize(n * p, 0.0);
        self.inverse_diagonal.resize(n, 0.0);
        self.scaled_upper.clear();
        self.scaled_upper.resize(n * (p + q), 0.0);
        for k in 0..n {
            let last_row = (k + p).min(n - 1);
            let last_col = (k + p + q).min(n - 1);
            let mut pivot = k;
            let mut largest = lu[k * n + k].abs();
            for r in k + 1..=last_row {
                let v = lu[r * n + k].abs();
                if v > largest {
                    largest = v;
                    pivot = r;
                }
            }
            self.pivots[k] = pivot;
            if largest == 0.0 || !largest.is_finite() {
                self.singular = true;
                continue;
            }
            if pivot != k {
                for c in k..=last_col {
                    lu.swap(k * n + c, pivot * n + c);
                }
            }
            let (above, below) = lu.split_at_mut((k + 1) * n);
            let pivot_row = &above[k * n + k..k * n + last_col + 1];
            let diagonal = pivot_row[0];
            let inverse = 1.0 / diagonal;
            self.inverse_diagonal[k] = inverse;
            for (scaled, u) in self.scaled_upper[k * (p + q)..(k + 1) * (p + q)]
                .iter_mut()
                .zip(&pivot_row[1..])
            {
                *scaled = u * inverse;
            }
            for (d, r) in (k + 1..=last_row).enumerate() {
                let row = &mut below[(r - k - 1) * n..(r - k) * n];
                let multiplier = row[k] / diagonal;
                self.multipliers[k * p + d] = multiplier;
                if multiplier != 0.0 {
                    for (a, u) in row[k + 1..=last_col].iter_mut().zip(&pivot_row[1..]) {
                        *a -= multiplier * u;
                    }
                }
            }
        }
    }

    /// Solves A X = B in place for W columns at once (`b` column-major, n × W), in lockstep:
    /// a triangular solve is a chain of dependent rows, and W independent chains fill the
    /// pipeline (diffsol hands a step's sensitivities over as the columns of one vector).
    /// False if the matrix is singular.
    pub fn solve_lanes<const W: usize>(&self, b: &mut [f64]) -> bool {
        let n = self.n;
        if self.singular || b.len() != n * W {
            return false;
        }
        let mut on_stack = [[0.0; W]; 64];
        let mut on_heap = Vec::new();
        let x: &mut [[f64; W]] = if n <= on_stack.len() {
            &mut on_stack[..n]
        } else {
            on_heap.resize(n, [0.0; W]);
            &mut on_heap
        };
        for (xk, &i) in x.iter_mut().zip(&self.order) {
            for (w, v) in xk.iter_mut().enumerate() {
                *v = b[w * n + i];
            }
        }
        let (p, q) = (self.lower, self.upper);
        for k in 0..n {
            x.swap(k, self.pivots[k]);
            let xk = x[k];
            let last = (k + p).min(n - 1);
            let m = &self.multipliers[k * p..k * p + (last - k)];
            for (xr, l) in x[k + 1..=last].iter_mut().zip(m) {
                for w in 0..W {
                    xr[w] -= l * xk[w];
                }
            }
        }
        // x_k = x_k / U_kk − Σ_j (U_kj / U_kk) x_j, farthest column first: x_{k+1}, solved
        // just before, enters last, so the chain of dependent rows waits for one product per
        // row rather than for the whole row and a division
        for k in (0..n).rev() {
            let last = (k + p + q).min(n - 1);
            let row = &self.scaled_upper[k * (p + q)..k * (p + q) + (last - k)];
            let inverse = self.inverse_diagonal[k];
            let mut s = x[k];
            for v in &mut s {
                *v *= inverse;
            }
            for (u, xc) in row.iter().zip(&x[k + 1..=last]).rev() {
                for w in 0..W {
                    s[w] -= u * xc[w];
                }
            }
            x[k] = s;
        }
        for (xk, &i) in x.iter().zip(&self.order) {
            for (w, v) in xk.iter().enumerate() {
                b[w * n + i] = *v;
            }
        }
        true
    }

    /// Solves A x = b ([`Self::solve_lanes`] with one lane) or Aᵀ x = b in place; false if the
    /// matrix is singular.
    pub fn solve(&self, b: &mut [f64], transpose: bool) -> bool {
        if !transpose {
            return self.solve_lanes::<1>(b);
        }
        let n = self.n;
        if self.singular || b.len() != n {
            return false;
        }
        let mut on_stack = [0.0; 64];
        let mut on_heap = Vec::new();
        let x: &mut [f64] = if n <= on_stack.len() {
            &mut on_stack[..n]
        } else {
            on_heap.resize(n, 0.0);
            &mut on_heap
        };
        for (xk, &i) in x.iter_mut().zip(&self.order) {
            *xk = b[i];
        }
        let (p, q) = (self.lower, self.upper);
        let lu = &self.lu;
        // Uᵀ z = b, then the steps' transposes in reverse
        for k in 0..n {
            let mut s = x[k];
            for r in k.saturating_sub(p + q)..k {
                s -= lu[r * n + k] * x[r];
            }
            x[k] = s * self.inverse_diagonal[k];
        }
        for k in (0..n).rev() {
            let last = (k + p).min(n - 1);
            if last > k {
                let m = &self.multipliers[k * p..k * p + (last - k)];
                let s: f64 = m.iter().zip(&x[k + 1..=last]).map(|(l, v)| l * v).sum();
                x[k] -= s;
            }
            x.swap(k, self.pivots[k]);
        }
        for (xk, &i) in x.iter().zip(&self.order) {
            b[i] = *xk;
        }
        true
    }
}

/// Lower and upper bandwidth of `pattern` (n×n, row-major) in the order `order`.
fn bandwidths(n: usize, pattern: &[bool], order: &[usize]) -> (usize, usize) {
    let mut position = vec![0; n];
    for (k, &i) in order.iter().enumerate() {
        position[i] = k;
    }
    let (mut lower, mut upper) = (0, 0);
    for i in 0..n {
        for j in 0..n {
            if pattern[i * n + j] {
                let (r, c) = (position[i], position[j]);
                lower = lower.max(r.saturating_sub(c));
                upper = upper.max(c.saturating_sub(r));
            }
        }
    }
    (lower, upper)
}

/// Reverse Cuthill–McKee order of the graph of `pattern` + its transpose: each connected
/// component breadth-first from a node of least degree, neighbours by increasing degree.
fn reverse_cuthill_mckee(n: usize, pattern: &[bool]) -> Vec<usize> {
    let neighbours: Vec<Vec<usize>> = (0..n)
        .map(|i| {
            (0..n)
                .filter(|&j| j != i && (pattern[i * n + j] || pattern[j * n + i]))
                .collect()
        })
        .collect();
    let degree: Vec<usize> = neighbours.iter().map(Vec::len).collect();
    let mut visited = vec![false; n];
    let mut order = Vec::with_capacity(n);
    while order.len() < n {
        let start = (0..n)
            .filter(|&i| !visited[i])
            .min_by_key(|&i| degree[i])
            .expect("an unvisited node is left");
        visited[start] = true;
        let mut head = order.len();
        order.push(start);
        while head < order.len() {
            let node = order[head];
            head += 1;
            let mut next: Vec<usize> = neighbours[node]
                .iter()
                .copied()
                .filter(|&j| !visited[j])
                .collect();
            next.sort_by_key(|&j| (degree[j], j));
            for j in next {
                visited[j] = true;
                order.push(j);
            }
        }
    }
    order.reverse();
    order
}

/// Factors the n×n column-major `values` in `factors`: the nonzeros not seen before join
/// `pattern` (n×n, row-major), and the order is recomputed if one falls outside the band.
/// Returns whether it was.
pub fn factor_column_major(
    factors: &mut BandedFactors,
    pattern: &mut [bool],
    n: usize,
    values: &[f64],
) -> bool {
    if factors.n != n || factors.position.len() != n {
        factors.reorder(n, pattern);
    }
    let mut grown = false;
    for (j, column) in values.chunks_exact(n).enumerate() {
        for (i, &v) in column.iter().enumerate() {
            if v != 0.0 && !pattern[i * n + j] {
                pattern[i * n + j] = true;
                grown |= !factors.in_band(i, j);
            }
        }
    }
    if grown {
        factors.reorder(n, pattern);
    }
    factors.factor(|i, j| values[j * n + i]);
    grown
}

impl BandedLu {
    /// Solves for every column of `b` (diffsol batches right-hand sides, e.g. the
    /// sensitivities of one step, as the columns of one vector).
    fn solve_columns(&self, b: &mut NalgebraVec<f64>, transpose: bool) -> Result<(), LaError> {
        let n = self.factors.n;
        let values = b.inner_mut().as_mut_slice();
        if n == 0 || !values.len().is_multiple_of(n) {
            return Err(LaError::from(
                LinearSolverError::LinearSolverMatrixVectorNotCompatible,
            ));
        }
        let solved = if transpose {
            values
                .chunks_exact_mut(n)
                .all(|column| self.factors.solve(column, true))
        } else {
            values.chunks_mut(4 * n).all(|group| match group.len() / n {
                4 => self.factors.solve_lanes::<4>(group),
                3 => self.factors.solve_lanes::<3>(group),
                2 => self.factors.solve_lanes::<2>(group),
                _ => self.factors.solve_lanes::<1>(group),
            })
        };
        if solved {
            Ok(())
        } else {
            Err(LaError::from(LinearSolverError::LuSolveFailed))
        }
    }
}

impl diffsol_la::LinearSolver<NalgebraMat<f64>> for BandedLu {
    fn set_sparsity<
        C: LinearOp<T = f64, V = NalgebraVec<f64>, M = NalgebraMat<f64>, C = NalgebraContext>,
    >(
        &mut self,
        op: &C,
    ) {
        let n = op.nrows();
        assert_eq!(n, op.ncols(), "a banded LU needs a square matrix");
        assert_eq!(op.context().nbatch(), 1, "a banded LU solves one batch");
        self.matrix = Some(NalgebraMat::new_from_sparsity(
            n,
            n,
            op.sparsity(),
            *op.context(),
        ));
        self.pattern = vec![false; n * n];
        self.factors.reorder(n, &self.pattern);
        self.dense = None;
    }

    fn set_linearisation<
        C: LinearOp<T = f64, V = NalgebraVec<f64>, M = NalgebraMat<f64>, C = NalgebraContext>,
    >(
        &mut self,
        op: &C,
    ) {
        if let Some(dense) = self.dense.as_mut() {
            return dense.set_linearisation(op);
        }
        let matrix = self.matrix.as_mut().expect("set_sparsity comes first");
        op.matrix_inplace(matrix);
        let n = self.factors.n;
        let values = matrix.inner().as_slice();
        factor_column_major(&mut self.factors, &mut self.pattern, n, values);
        if !self.factors.pays() {
            let mut dense = NalgebraLU::default();
            dense.set_sparsity(op);
            dense.set_linearisation(op);
            self.dense = Some(dense);
        }
    }

    fn solve_in_place(&self, b: &mut NalgebraVec<f64>) -> Result<(), LaError> {
        match &self.dense {
            Some(dense) => dense.solve_in_place(b),
            None => self.solve_columns(b, false),
        }
    }

    fn solve_transpose_in_place(&self, b: &mut NalgebraVec<f64>) -> Result<(), LaError> {
        match &self.dense {
            Some(dense) => dense.solve_transpose_in_place(b),
            None => self.solve_columns(b, true),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tridiagonal-by-blocks test matrix in a scrambled order, and a dense solve of it.
    fn scrambled_chain(n: usize) -> (Vec<f64>, Vec<bool>) {
        let scramble = |i: usize| (i * 7 + 3) % n;
        let mut a = vec![0.0; n * n];
        for k in 0..n {
            let (i, j) = (scramble(k), scramble((k + 1) % n));
            a[i * n + i] = 4.0 + k as f64 * 0.1;
            if k + 1 < n {
                a[i * n + j] = -1.0 - 0.01 * k as f64;
                a[j * n + i] = 2.5; // larger than the diagonal's share: pivoting happens
            }
        }
        let pattern = a.iter().map(|&v| v != 0.0).collect();
        (a, pattern)
    }

    fn dense_solve(n: usize, a: &[f64], b: &[f64]) -> Vec<f64> {
        use faer::linalg::solvers::Solve;
        let m = faer::Mat::from_fn(n, n, |i, j| a[i * n + j]);
        let rhs = faer::Mat::from_fn(n, 1, |i, _| b[i]);
        let x = m.partial_piv_lu().solve(&rhs);
        (0..n).map(|i| x[(i, 0)]).collect()
    }

    #[test]
    fn a_scrambled_chain_is_solved_as_a_band() {
        let n = 11;
        let (a, pattern) = scrambled_chain(n);
        let mut f = BandedFactors::default();
        f.reorder(n, &pattern);
        let (p, q) = f.bandwidths();
        assert!(p <= 2 && q <= 2, "bandwidths {p}, {q}");
        f.factor(|i, j| a[i * n + j]);
        let b: Vec<f64> = (0..n).map(|i| (i as f64).sin() + 1.0).collect();
        let mut x = b.clone();
        assert!(f.solve(&mut x, false));
        let expected = dense_solve(n, &a, &b);
        for (u, v) in x.iter().zip(&expected) {
            assert!((u - v).abs() < 1e-12, "{u} vs {v}");
        }
        let mut at = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                at[i * n + j] = a[j * n + i];
            }
        }
        let mut x = b.clone();
        assert!(f.solve(&mut x, true));
        let expected = dense_solve(n, &at, &b);
        for (u, v) in x.iter().zip(&expected) {
            assert!((u - v).abs() < 1e-12, "{u} vs {v}");
        }
    }

    fn column_major(n: usize, a: &[f64]) -> Vec<f64> {
        (0..n * n).map(|k| a[(k % n) * n + k / n]).collect()
    }

    fn assert_solves(f: &BandedFactors, n: usize, a: &[f64]) {
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).cos()).collect();
        let mut x = b.clone();
        assert!(f.solve(&mut x, false));
        for (u, v) in x.iter().zip(dense_solve(n, a, &b)) {
            assert!((u - v).abs() < 1e-11 * v.abs().max(1.0), "{u} vs {v}");
        }
    }

    #[test]
    fn a_coupling_outside_the_band_reorders_before_it_is_factored() {
        let n = 9;
        let (mut a, _) = scrambled_chain(n);
        let mut f = BandedFactors::default();
        let mut pattern = vec![false; n * n];
        assert!(factor_column_major(
            &mut f,
            &mut pattern,
            n,
            &column_major(n, &a)
        ));
        let narrow = f.bandwidths();
        assert_solves(&f, n, &a);
        // the same values again: nothing new, no reordering
        assert!(!factor_column_major(
            &mut f,
            &mut pattern,
            n,
            &column_major(n, &a)
        ));
        // the chain's two ends coupled (a ring): the band must widen, and the solve stay exact
        let (first, last) = (f.order()[0], f.order()[n - 1]);
        a[first * n + last] = 0.9;
        a[last * n + first] = -0.4;
        assert!(factor_column_major(
            &mut f,
            &mut pattern,
            n,
            &column_major(n, &a)
        ));
        let wide = f.bandwidths();
        assert!(
            wide.0 + wide.1 > narrow.0 + narrow.1,
            "{narrow:?} → {wide:?}"
        );
        assert_solves(&f, n, &a);
    }

    #[test]
    fn columns_solved_together_equal_columns_solved_one_by_one() {
        let n = 25;
        let (a, _) = scrambled_chain(n);
        let mut f = BandedFactors::default();
        let mut pattern = vec![false; n * n];
        factor_column_major(&mut f, &mut pattern, n, &column_major(n, &a));
        let b: Vec<f64> = (0..4 * n)
            .map(|k| ((k * 13 % 17) as f64 - 8.0) / 3.0)
            .collect();
        let mut one_by_one = b.clone();
        for column in one_by_one.chunks_exact_mut(n) {
            assert!(f.solve(column, false));
        }
        let mut together = b.clone();
        assert!(f.solve_lanes::<4>(&mut together));
        assert_eq!(
            together, one_by_one,
            "the same operations in the same order"
        );
        let mut three = b[..3 * n].to_vec();
        assert!(f.solve_lanes::<3>(&mut three));
        assert_eq!(three[..], one_by_one[..3 * n]);
    }

    #[test]
    fn a_long_chain_s_band_pays() {
        let n = 25; // the 12-node contact chain's state count
        let (a, _) = scrambled_chain(n);
        let mut f = BandedFactors::default();
        let mut pattern = vec![false; n * n];
        factor_column_major(&mut f, &mut pattern, n, &column_major(n, &a));
        assert!(f.pays(), "bandwidths {:?}", f.bandwidths());
        assert_solves(&f, n, &a);
    }

    #[test]
    fn a_dense_matrix_is_factored_with_full_bandwidths() {
        let n = 7;
        let a: Vec<f64> = (0..n * n)
            .map(|k| ((k * 37 % 11) as f64 - 5.0) + if k % (n + 1) == 0 { 0.5 } else { 0.0 })
            .collect();
        let mut f = BandedFactors::default();
        let mut pattern = vec![false; n * n];
        factor_column_major(&mut f, &mut pattern, n, &column_major(n, &a));
        assert_eq!(f.bandwidths(), (n - 1, n - 1));
        assert!(!f.pays(), "a dense matrix goes to the dense LU");
        assert_solves(&f, n, &a);
    }

    #[test]
    fn a_singular_matrix_is_refused_by_the_solve() {
        let n = 3;
        let a = [1.0, 2.0, 0.0, 2.0, 4.0, 0.0, 0.0, 0.0, 1.0];
        let mut f = BandedFactors::default();
        let mut pattern = vec![false; n * n];
        factor_column_major(&mut f, &mut pattern, n, &column_major(n, &a));
        let mut b = vec![1.0; n];
        assert!(!f.solve(&mut b, false));
        assert!(!f.solve(&mut b, true));
    }
}
