//! Root finding, written once: Brent's method on a sign change (argmin's `BrentRoot`), and the
//! complete search for every eigenvalue below a bound of a problem whose eigenvalue count
//! below any x is known exactly (Sturm sequence, Wittrick–Williams): bisection on the count
//! isolates each root however close its neighbours, Brent polishes it on a residual that
//! changes sign there, and bisection of the count alone takes over where Brent cannot.

use argmin::core::{CostFunction, Executor, State, TerminationReason, TerminationStatus};
use argmin::solver::brent::BrentRoot;
use serde::{Deserialize, Serialize};

/// Work counters of a root search.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RootCounters {
    /// Eigenvalue-count evaluations.
    pub count_evaluations: u64,
    /// Residual evaluations (Brent and the sign checks).
    pub residual_evaluations: u64,
    /// Roots polished by Brent (the others by bisection of the count alone).
    pub brent_roots: u64,
}

/// What Brent's method returned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrentOutcome {
    /// The best point it found (None: it did not start).
    pub root: Option<f64>,
    /// Whether it stopped on its tolerance (argmin's `SolverConverged`).
    pub converged: bool,
    /// Function evaluations.
    pub evaluations: u64,
}

struct Scalar<'a>(&'a dyn Fn(f64) -> f64);

impl CostFunction for Scalar<'_> {
    type Param = f64;
    type Output = f64;
    fn cost(&self, x: &f64) -> Result<f64, argmin::core::Error> {
        Ok((self.0)(*x))
    }
}

/// Brent's method for a root of `f` in [lo, hi] (a sign change assumed), to the absolute
/// tolerance `tol` (argmin stops when the bracket is below 2ε|b| + tol/2), at most 200
/// iterations, started at the midpoint.
pub fn brent(f: &dyn Fn(f64) -> f64, lo: f64, hi: f64, tol: f64) -> BrentOutcome {
    let solver = BrentRoot::new(lo, hi, tol);
    match Executor::new(Scalar(f), solver)
        .configure(|s| s.param(0.5 * (lo + hi)).max_iters(200).counting(true))
        .run()
    {
        Ok(res) => {
            let st = res.state();
            BrentOutcome {
                root: st.get_best_param().or(st.get_param()).copied(),
                converged: matches!(
                    st.get_termination_status(),
                    TerminationStatus::Terminated(TerminationReason::SolverConverged)
                ),
                evaluations: st.get_func_counts().get("cost_count").copied().unwrap_or(0),
            }
        }
        Err(_) => BrentOutcome {
            root: None,
            converged: false,
            evaluations: 0,
        },
    }
}

/// A problem whose eigenvalues can be counted and whose residual changes sign at each.
pub trait CountedEigenproblem {
    /// The number of eigenvalues below x.
    fn count_below(&self, x: f64) -> usize;
    /// A continuous residual that vanishes (and changes sign) at each eigenvalue.
    fn residual(&self, x: f64) -> f64;
}

/// A root that reached only a wider bracket than asked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WideBracket {
    /// Its index.
    pub index: usize,
    /// The bracket.
    pub lo: f64,
    /// The bracket.
    pub hi: f64,
}

/// Every eigenvalue below `x_max`, none missed.
#[derive(Debug, Clone, PartialEq)]
pub struct RootSearch {
    /// The eigenvalues, ascending (`0` first where the problem has a rigid mode).
    pub roots: Vec<f64>,
    /// Half-width of the final bracket of each root (Brent's stopping tolerance where Brent
    /// polished it).
    pub half_widths: Vec<f64>,
    /// Work counters.
    pub counters: RootCounters,
    /// The roots that only reached a wider bracket (empty: all converged).
    pub wide: Vec<WideBracket>,
}

/// Every eigenvalue of `problem` below `x_max`; `rigid`: an eigenvalue at exactly 0 (counted at
/// 0 itself); `rel_tol` is the relative bracket width at which a root counts as found.
pub fn every_root_below(
    problem: &dyn CountedEigenproblem,
    x_max: f64,
    rigid: bool,
    rel_tol: f64,
) -> RootSearch {
    let mut counters = RootCounters::default();
    let count = |x: f64, c: &mut RootCounters| {
        c.count_evaluations += 1;
        problem.count_below(x)
    };
    let total = count(x_max, &mut counters);
    let first = usize::from(rigid && total > 0);
    let mut roots = Vec::with_capacity(total);
    let mut widths = Vec::with_capacity(total);
    let mut wide = Vec::new();
    if first == 1 {
        roots.push(0.0);
        widths.push(0.0);
    }
    // samples (x, count) seen so far, to start each bracket as tight as possible
    let mut samples: Vec<(f64, usize)> = vec![(x_max, total)];
    for k in first..total {
        // tightest known bracket: count(lo) <= k < count(hi)
        let (mut lo, mut count_lo) = samples
            .iter()
            .filter(|s| s.1 <= k)
            .fold((0.0, first), |a, s| if s.0 > a.0 { *s } else { a });
        let (mut hi, mut count_hi) = samples
            .iter()
            .filter(|s| s.1 > k)
            .fold((x_max, total), |a, s| if s.0 < a.0 { *s } else { a });
        // isolate: exactly one eigenvalue in (lo, hi)
        let mut isolated = count_lo == k && count_hi == k + 1;
        while !isolated && hi - lo > rel_tol * hi {
            let mid = 0.5 * (lo + hi);
            let c = count(mid, &mut counters);
            samples.push((mid, c));
            if c <= k {
                (lo, count_lo) = (mid, c);
            } else {
                (hi, count_hi) = (mid, c);
            }
            isolated = count_lo == k && count_hi == k + 1;
        }
        // polish with Brent on the residual where it changes sign
        let (flo, fhi) = (problem.residual(lo), problem.residual(hi));
        counters.residual_evaluations += 2;
        let mut root = None;
        if isolated && flo * fhi < 0.0 {
            let outcome = brent(&|x| problem.residual(x), lo, hi, rel_tol * hi);
            counters.residual_evaluations += outcome.evaluations;
            if let Some(b) = outcome
                .root
                .filter(|&b| outcome.converged && b > lo && b < hi)
            {
                root = Some(b);
                counters.brent_roots += 1;
            }
        }
        let polished = root.is_some();
        let root = root.unwrap_or_else(|| {
            // bisection on the count alone, to the tolerance
            while hi - lo > rel_tol * hi {
                let mid = 0.5 * (lo + hi);
                if mid <= lo || mid >= hi {
                    break;
                }
                let c = count(mid, &mut counters);
                if c <= k {
                    (lo, count_lo) = (mid, c);
                } else {
                    (hi, count_hi) = (mid, c);
                }
            }
            if hi - lo > 4.0 * rel_tol * hi {
                wide.push(WideBracket { index: k, lo, hi });
            }
            0.5 * (lo + hi)
        });
        roots.push(root);
        widths.push(if polished {
            2.0 * f64::EPSILON * root.abs() + 0.5 * rel_tol * hi
        } else {
            0.5 * (hi - lo)
        });
        samples.push((hi, count_hi));
        samples.push((lo, count_lo));
    }
    RootSearch {
        roots,
        half_widths: widths,
        counters,
        wide,
    }
}
