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

/// Asserts that a row-major Jacobian `jac` of `f` at `y` matches central differences, allowing
/// for the rounding noise of the difference quotient (large terms next to small ones).
pub fn assert_jacobian_matches_fd(
    f: impl Fn(&[f64], &mut [f64]),
    jac: &[f64],
    y: &[f64],
    rel_step: f64,
) {
    let m = y.len();
    let (mut f1, mut f0) = (vec![0.0; m], vec![0.0; m]);
    for q in 0..m {
        let h = rel_step * (1.0 + y[q].abs());
        let mut up = y.to_vec();
        up[q] += h;
        let mut dn = y.to_vec();
        dn[q] -= h;
        f(&up, &mut f1);
        f(&dn, &mut f0);
        for r in 0..m {
            let fd = (f1[r] - f0[r]) / (2.0 * h);
            let a = jac[r * m + q];
            let noise = 8.0 * f64::EPSILON * (f1[r].abs() + f0[r].abs()) / (2.0 * h);
            assert!(
                (fd - a).abs() <= 1e-5 * a.abs() + noise + 1e-12,
                "J[{r},{q}] = {a}, fd {fd} (noise {noise:e})"
            );
        }
    }
}

/// A scratch folder removed when dropped (the tests' only use of temporary files; written here
/// rather than taken from `tempfile`, whose `rustix/fs` feature would make `cargo test` rebuild
/// half of the dependency tree that `cargo run` built without it).
pub struct TempDir(PathBuf);

impl TempDir {
    /// The folder.
    pub fn path(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A new, empty scratch folder under the system's temporary folder.
pub fn tempdir() -> std::io::Result<TempDir> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    let p = std::env::temp_dir().join(format!(
        "drillprobe-test-{}-{}",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&p);
    std::fs::create_dir_all(&p)?;
    Ok(TempDir(p))
}

/// The rerun CLI matching the SDK (0.36.3): `$RERUN_CLI`, `.venv/bin/rerun`, or `rerun` on PATH.
pub fn rerun_cli() -> Option<PathBuf> {
    let candidates = [
        std::env::var_os("RERUN_CLI").map(PathBuf::from),
        Some(repo().join(".venv/bin/rerun")),
        Some(PathBuf::from("rerun")),
    ];
    for c in candidates.into_iter().flatten() {
        if let Ok(o) = std::process::Command::new(&c).arg("--version").output() {
            if o.status.success() && String::from_utf8_lossy(&o.stdout).contains("0.36.3") {
                return Some(c);
            }
        }
    }
    None
}

/// What `rerun rrd print` says of a recording (stdout and stderr: the chunk list per store).
pub fn rrd_print(cli: &std::path::Path, rrd: &std::path::Path) -> String {
    let out = std::process::Command::new(cli)
        .args(["rrd", "print"])
        .arg(rrd)
        .output()
        .unwrap();
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}
