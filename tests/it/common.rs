//! Helpers shared by the tests.

use std::path::PathBuf;

use drillprobe::bench::{Bench, BenchSelection};

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The paper bench with an optional variant.
pub fn paper_bench(variant: Option<&str>) -> Bench {
    let sel = BenchSelection {
        variant: variant.map(str::to_string),
        overrides: Default::default(),
    };
    Bench::load(&repo().join("data/bench/paper_bench.toml"), &sel, None).expect("paper bench loads")
}

/// Bisection to machine precision on a continuous function with a sign change in [a, b].
pub fn bisect(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let mut fa = f(a);
    assert!(fa * f(b) < 0.0, "no sign change in [{a}, {b}]");
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if m <= a || m >= b {
            break;
        }
        let fm = f(m);
        if fm * fa <= 0.0 {
            b = m;
        } else {
            a = m;
            fa = fm;
        }
    }
    0.5 * (a + b)
}
