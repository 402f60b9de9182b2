//! The additive Runge–Kutta integrator (`numerics::imex`): its tableau against the order
//! conditions, and its behaviour on a stiff linear problem with a known solution.

use drillprobe::numerics::imex::{ark436l2sa, integrate_imex, ImexSettings, SplitSystem};

fn dot(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn times(a: &[[f64; 6]; 6], v: &[f64; 6]) -> [f64; 6] {
    let mut o = [0.0; 6];
    for i in 0..6 {
        o[i] = dot(&a[i], v);
    }
    o
}

/// ARK4(3)6L[2]SA: both tableaus have the stage times as row sums, the weights satisfy every
/// order condition to order 4 for each part and for each coupling of the parts (b is shared, so
/// the trees differ only in which A sits at each node), the embedded weights to order 3, and the
/// implicit part is stiffly accurate (last row = b) with γ = 1/4 on its diagonal. A mistyped
/// coefficient fails one of these.
#[test]
fn ark436_tableau_satisfies_the_order_conditions() {
    let t = ark436l2sa();
    let tol = 1e-14;
    for a in [&t.explicit, &t.implicit] {
        for i in 0..6 {
            let row: f64 = a[i].iter().sum();
            assert!(
                (row - t.c[i]).abs() < tol,
                "row {i}: {row} vs c = {}",
                t.c[i]
            );
        }
    }
    for i in 0..6 {
        for j in i + 1..6 {
            assert_eq!(t.explicit[i][j], 0.0);
            assert_eq!(t.implicit[i][j], 0.0);
        }
        assert_eq!(t.explicit[i][i], 0.0);
        if i > 0 {
            assert_eq!(t.implicit[i][i], 0.25);
        }
    }
    assert_eq!(t.implicit[5], t.b);
    let c = t.c;
    let c2 = c.map(|x| x * x);
    let c3 = c.map(|x| x * x * x);
    let ones = [1.0; 6];
    for (name, w, order) in [("b", t.b, 4), ("b_embedded", t.b_embedded, 3)] {
        let check = |value: f64, expected: f64, what: &str| {
            assert!(
                (value - expected).abs() < tol,
                "{name}: {what} = {value}, expected {expected}"
            );
        };
        check(dot(&w, &ones), 1.0, "Σb");
        check(dot(&w, &c), 0.5, "b·c");
        check(dot(&w, &c2), 1.0 / 3.0, "b·c²");
        for (x, ax) in [("E", &t.explicit), ("I", &t.implicit)] {
            check(dot(&w, &times(ax, &c)), 1.0 / 6.0, &format!("b·A{x}c"));
        }
        if order < 4 {
            continue;
        }
        check(dot(&w, &c3), 0.25, "b·c³");
        for (x, ax) in [("E", &t.explicit), ("I", &t.implicit)] {
            let ac = times(ax, &c);
            let cac: [f64; 6] = std::array::from_fn(|i| c[i] * ac[i]);
            check(dot(&w, &cac), 1.0 / 8.0, &format!("b·(c∘A{x}c)"));
            check(dot(&w, &times(ax, &c2)), 1.0 / 12.0, &format!("b·A{x}c²"));
            for (y, ay) in [("E", &t.explicit), ("I", &t.implicit)] {
                check(
                    dot(&w, &times(ax, &times(ay, &c))),
                    1.0 / 24.0,
                    &format!("b·A{x}A{y}c"),
                );
            }
        }
    }
}

/// y' = −y (explicit) − k(y − cos t) (implicit), y(0) = 0: the stiff part is solved exactly
/// per stage.
struct StiffRelaxation {
    k: f64,
}

impl SplitSystem for StiffRelaxation {
    fn len(&self) -> usize {
        1
    }
    fn explicit_rhs(&self, _t: f64, y: &[f64], out: &mut [f64]) {
        out[0] = -y[0];
    }
    fn solve_implicit(
        &self,
        t: f64,
        g: f64,
        z: &mut [f64],
        fi: &mut [f64],
    ) -> Result<usize, String> {
        z[0] = (z[0] + g * self.k * t.cos()) / (1.0 + g * self.k);
        fi[0] = -self.k * (z[0] - t.cos());
        Ok(1)
    }
}

/// y' + (1 + k)y = k cos t, y(0) = 0.
fn relaxation_exact(k: f64, t: f64) -> f64 {
    let a = 1.0 + k;
    let particular = |t: f64| k * (a * t.cos() + t.sin()) / (a * a + 1.0);
    particular(t) - particular(0.0) * (-a * t).exp()
}

/// On a problem whose stiffness (k up to 1e6) would hold an explicit method to about k·T/3
/// steps, the additive method takes about as many steps as on the non-stiff one (k = 1) and
/// its error at the output times follows the tolerance (within 30× of it, and 1e-10 is more
/// accurate than 1e-6 by more than 100×).
#[test]
fn imex_is_accurate_and_not_stability_limited_on_a_stiff_relaxation() {
    let t_eval: Vec<f64> = (1..=20).map(|i| 0.1 * i as f64).collect();
    let run = |k: f64, tol: f64| {
        let solution = integrate_imex(
            &StiffRelaxation { k },
            0.0,
            &[0.0],
            &t_eval,
            ImexSettings {
                rtol: tol,
                atol: tol,
                max_steps: 100_000,
                controlled: 1,
            },
        );
        let (out, counters, failure) = (solution.states, solution.counters, solution.failure);
        assert!(failure.is_none(), "{failure:?}");
        assert_eq!(out.len(), t_eval.len());
        let err = out
            .iter()
            .zip(&t_eval)
            .map(|(y, &t)| (y[0] - relaxation_exact(k, t)).abs())
            .fold(0.0, f64::max);
        (err, counters.steps)
    };
    for k in [1.0, 1e3, 1e6] {
        let (coarse, steps_coarse) = run(k, 1e-6);
        let (fine, steps_fine) = run(k, 1e-10);
        assert!(coarse < 30.0 * 1e-6, "k = {k}: error {coarse} at tol 1e-6");
        assert!(fine < 30.0 * 1e-10, "k = {k}: error {fine} at tol 1e-10");
        assert!(fine < coarse / 100.0, "k = {k}: {fine} vs {coarse}");
        assert!(steps_fine > steps_coarse);
        // the transient e^{−(1+k)t} needs its steps; the stability limit (k·2 s/3) would need
        // 6.7e5 at k = 1e6
        assert!(
            steps_coarse < 400,
            "k = {k}: {steps_coarse} steps at tol 1e-6"
        );
    }
}
