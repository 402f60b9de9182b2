//! Convex quadratic programs with clarabel, assembled in one place:
//!
//! ```text
//! min ½ xᵀ P x + qᵀ x   subject to   a_kᵀ x ≤ b_k  (k = 1..m)
//! ```
//! (clarabel's form A x + s = b, s ≥ 0). P is given dense and symmetric (its upper triangle is
//! passed on), the constraint rows sparse. The solution is returned only if clarabel reports
//! `Solved` or `AlmostSolved`; any other status is a [`QpFailure`] that says which.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};
use faer::Mat;

use crate::error::NumericalError;

/// One constraint row a_kᵀ x ≤ b_k, as (column, coefficient) pairs.
#[derive(Debug, Clone, PartialEq)]
pub struct Constraint {
    /// Non-zero coefficients of a_k.
    pub coefficients: Vec<(usize, f64)>,
    /// b_k.
    pub bound: f64,
}

impl Constraint {
    /// x_j ≥ lower, written −x_j ≤ −lower.
    pub fn lower(j: usize, lower: f64) -> Self {
        Self {
            coefficients: vec![(j, -1.0)],
            bound: -lower,
        }
    }

    /// x_j ≤ upper.
    pub fn upper(j: usize, upper: f64) -> Self {
        Self {
            coefficients: vec![(j, 1.0)],
            bound: upper,
        }
    }
}

/// Solver accuracy: clarabel's absolute and relative duality-gap tolerances (None: its defaults).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct QpTolerances {
    /// `tol_gap_abs` and `tol_gap_rel`.
    pub gap: Option<f64>,
}

/// A solved program.
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution {
    /// x.
    pub x: Vec<f64>,
    /// `Solved` or `AlmostSolved`.
    pub status: SolverStatus,
    /// Interior-point iterations.
    pub iterations: u32,
}

impl QpSolution {
    /// Whether the accuracy is the requested one (not clarabel's reduced "almost").
    pub fn is_exact(&self) -> bool {
        self.status == SolverStatus::Solved
    }
}

/// A program clarabel could not solve: its status (or the setup error).
#[derive(Debug, Clone, PartialEq)]
pub struct QpFailure {
    /// clarabel's status, if it ran.
    pub status: Option<SolverStatus>,
    /// What went wrong.
    pub reason: String,
}

impl std::fmt::Display for QpFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.reason)
    }
}

impl From<QpFailure> for NumericalError {
    fn from(e: QpFailure) -> Self {
        NumericalError::new("quadratic program (clarabel)", e.reason)
    }
}

/// P as clarabel's upper-triangular CSC (every entry of the upper triangle stored, zeros too,
/// so that the sparsity does not depend on the data).
fn upper_triangle(p: &Mat<f64>) -> CscMatrix<f64> {
    let n = p.nrows();
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], vec![], vec![]);
    for b in 0..n {
        for a in 0..=b {
            rowval.push(a);
            nzval.push(p[(a, b)]);
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(n, n, colptr, rowval, nzval)
}

/// The constraint rows as CSC (rows in increasing order within each column).
fn constraint_matrix(rows: &[Constraint], n: usize) -> CscMatrix<f64> {
    let mut columns: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for (k, row) in rows.iter().enumerate() {
        for &(j, v) in &row.coefficients {
            columns[j].push((k, v));
        }
    }
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], vec![], vec![]);
    for col in columns {
        for (k, v) in col {
            rowval.push(k);
            nzval.push(v);
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows.len(), n, colptr, rowval, nzval)
}

/// Solves min ½xᵀPx + qᵀx s.t. the constraint rows (P symmetric PSD, dense).
pub fn solve_qp(
    p: &Mat<f64>,
    q: &[f64],
    constraints: &[Constraint],
    tolerances: QpTolerances,
) -> Result<QpSolution, QpFailure> {
    let n = q.len();
    if p.nrows() != n || p.ncols() != n {
        return Err(QpFailure {
            status: None,
            reason: format!("P is {}x{} for {n} unknowns", p.nrows(), p.ncols()),
        });
    }
    if let Some(bad) = constraints
        .iter()
        .flat_map(|c| &c.coefficients)
        .find(|(j, _)| *j >= n)
    {
        return Err(QpFailure {
            status: None,
            reason: format!("a constraint names unknown {} of {n}", bad.0),
        });
    }
    let pm = upper_triangle(p);
    let a = constraint_matrix(constraints, n);
    let b: Vec<f64> = constraints.iter().map(|c| c.bound).collect();
    let cones = [NonnegativeConeT(constraints.len())];
    let mut builder = DefaultSettingsBuilder::default();
    builder.verbose(false);
    if let Some(gap) = tolerances.gap {
        builder.tol_gap_abs(gap).tol_gap_rel(gap);
    }
    let settings = builder.build().map_err(|e| QpFailure {
        status: None,
        reason: format!("clarabel settings: {e:?}"),
    })?;
    let mut solver =
        DefaultSolver::new(&pm, q, &a, &b, &cones, settings).map_err(|e| QpFailure {
            status: None,
            reason: format!("clarabel setup: {e:?}"),
        })?;
    solver.solve();
    let status = solver.solution.status;
    match status {
        SolverStatus::Solved | SolverStatus::AlmostSolved
            if solver.solution.x.iter().all(|v| v.is_finite()) =>
        {
            Ok(QpSolution {
                x: solver.solution.x.clone(),
                status,
                iterations: solver.solution.iterations,
            })
        }
        _ => Err(QpFailure {
            status: Some(status),
            reason: format!(
                "clarabel stopped with status {status:?} after {} iterations",
                solver.solution.iterations
            ),
        }),
    }
}
