//! Numerical building blocks shared by every solver in the crate, each written once:
//!
//! - [`linalg`]: Gram matrices, the symmetric pseudo-inverse (eigen-decomposition, faer) and the
//!   minimum-norm least-squares solution (truncated SVD, faer);
//! - [`qp`]: convex quadratic programs with linear inequality constraints (clarabel), with the
//!   solver status checked before a solution is used;
//! - [`lm`]: the minimum-norm Levenberg–Marquardt solver (an argmin `Solver`) with a typed exit,
//!   used by the frequency fit of the lumped chain and by the output-error estimators;
//! - [`roots`]: Brent's method and the complete search for every eigenvalue below a bound by
//!   bisection on an eigenvalue count (Sturm, Wittrick–Williams), written once;
//! - [`chain`]: spring chains (tridiagonal assembly, eigenpairs through M^{-1/2}), for the
//!   bench's lumped chain and a string's FE chain alike;
//! - [`banded_lu`]: a banded LU for the integrators' Newton matrices, in a bandwidth-reducing
//!   order found from the matrix (a lumped chain's Jacobian is banded in the interleaved order);
//! - [`ode`]: the integrator settings, work counters and typed results, diffsol's BDF and
//!   Tsitouras 4(5) with and without forward sensitivities, and the phase driver that restarts
//!   the integration at every event;
//! - [`imex`]: an additive Runge–Kutta integrator whose implicit part is local (a string's tight
//!   spots), for stiffness that lives on a few components.
//!
//! Nothing here knows about the bench: these are plain matrices and vectors.

pub mod banded_lu;
pub mod chain;
pub mod imex;
pub mod linalg;
pub mod lm;
pub mod ode;
pub mod qp;
pub mod roots;

/// Makes faer's dense kernels sequential (process-wide). The estimators parallelize over fits
/// (rayon), not inside the small factorizations; a parallel reduction inside faer (the SVD of a
/// tall Jacobian) would make the rounding, and through the integrators' step control a fit's
/// path, depend on how many threads happened to be free. Called by every pipeline entry point;
/// idempotent.
pub fn sequential_kernels() {
    faer::set_global_parallelism(faer::Par::Seq);
}

/// The index of the value nearest to `x` (the first of equally near ones; 0 for an empty slice).
pub fn nearest_index(values: &[f64], x: f64) -> usize {
    values
        .iter()
        .enumerate()
        .min_by(|a, b| (a.1 - x).abs().total_cmp(&(b.1 - x).abs()))
        .map(|(k, _)| k)
        .unwrap_or(0)
}
