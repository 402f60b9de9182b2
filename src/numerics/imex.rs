//! An additive (IMEX) Runge–Kutta integrator for y' = f_E(t, y) + f_I(t, y) where the stiff part
//! f_I acts on a few components and its stage equations are solved by the system itself.
//!
//! Why it is written here: a strong tight spot while it sticks has a friction slope T/ω_ε that
//! is a large, local, real eigenvalue; it holds an explicit method at its stability limit
//! (Tsit45 takes several times the steps of the run without the spot), while diffsol's
//! implicit methods pay a factorization of the whole chain for it (each slower than Tsit45
//! there: docs/benchmarks.md) and diffsol has no additive method. Here only the spot's scalar
//! stage equation is implicit.
//!
//! The method is ARK4(3)6L[2]SA of Kennedy & Carpenter (2003, Appl. Numer. Math. 44, 139–181):
//! six stages, order 4 with an embedded order 3 for the error estimate, an L-stable, stiffly
//! accurate ESDIRK (γ = 1/4) paired with an explicit tableau; the coefficients as SUNDIALS'
//! ARKODE ships them (`ARK436L2SA_ERK_6_3_4`, `ARK436L2SA_DIRK_6_3_4`), checked by the order
//! conditions in the tests. Stage i:
//! ```text
//! Z_i = y_n + h Σ_{j<i} (aE_ij FE_j + aI_ij FI_j),  Y_i = Z_i + γh f_I(t_i, Y_i),
//! FE_i = f_E(t_i, Y_i), FI_i = f_I(t_i, Y_i);   y_{n+1} = y_n + h Σ b_j (FE_j + FI_j)
//! ```
//! and the error estimate h Σ (b_j − b̂_j)(FE_j + FI_j), filtered by (I − γh J_I)⁻¹
//! ([`SplitSystem::filter_error`]), in an RMS norm over the first `controlled` components. Steps end exactly on the output times (no interpolation), so an
//! augmented system's sensitivities are the exact derivatives of the steps taken.

use super::ode::{IntegratorCounters, OdeFailure, OdeSolution};

/// y' = f_E + f_I with a local implicit part.
pub trait SplitSystem {
    /// Number of components.
    fn len(&self) -> usize;
    /// Whether there are no components.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// f_E(t, y).
    fn explicit_rhs(&self, t: f64, y: &[f64], out: &mut [f64]);
    /// Replaces `z` by the solution Y of Y = z + g f_I(t, Y) (g ≥ 0; g = 0 leaves z) and writes
    /// f_I(t, Y) into `fi` (all components). Returns the Newton iterations it took.
    fn solve_implicit(
        &self,
        t: f64,
        g: f64,
        z: &mut [f64],
        fi: &mut [f64],
    ) -> Result<usize, String>;
    /// Replaces the local error estimate `error` (of the first error.len() components) by
    /// (I − g J_I(y))⁻¹ error: the estimate of the embedded pair is not damped on the stiff
    /// components, and this filter (Hairer & Wanner, Solving ODEs II, IV.8) removes what the
    /// implicit stages damp anyway. The default leaves it.
    fn filter_error(&self, _g: f64, _y: &[f64], _error: &mut [f64]) {}
}

/// ARK4(3)6L[2]SA (module docs): (explicit A, implicit A, b, embedded b̂, c), row-major 6 × 6.
pub struct ArkTableau {
    /// Explicit stage coefficients.
    pub explicit: [[f64; 6]; 6],
    /// Implicit stage coefficients (diagonal γ from the second stage on).
    pub implicit: [[f64; 6]; 6],
    /// Weights (shared by both parts).
    pub b: [f64; 6],
    /// Embedded weights (order 3).
    pub b_embedded: [f64; 6],
    /// Stage times.
    pub c: [f64; 6],
}

/// The tableau of ARK4(3)6L[2]SA.
pub fn ark436l2sa() -> ArkTableau {
    let b = [
        82889.0 / 524892.0,
        0.0,
        15625.0 / 83664.0,
        69875.0 / 102672.0,
        -2260.0 / 8211.0,
        0.25,
    ];
    let explicit = [
        [0.0; 6],
        [0.5, 0.0, 0.0, 0.0, 0.0, 0.0],
        [13861.0 / 62500.0, 6889.0 / 62500.0, 0.0, 0.0, 0.0, 0.0],
        [
            -116923316275.0 / 2393684061468.0,
            -2731218467317.0 / 15368042101831.0,
            9408046702089.0 / 11113171139209.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            -451086348788.0 / 2902428689909.0,
            -2682348792572.0 / 7519795681897.0,
            12662868775082.0 / 11960479115383.0,
            3355817975965.0 / 11060851509271.0,
            0.0,
            0.0,
        ],
        [
            647845179188.0 / 3216320057751.0,
            73281519250.0 / 8382639484533.0,
            552539513391.0 / 3454668386233.0,
            3354512671639.0 / 8306763924573.0,
            4040.0 / 17871.0,
            0.0,
        ],
    ];
    let implicit = [
        [0.0; 6],
        [0.25, 0.25, 0.0, 0.0, 0.0, 0.0],
        [8611.0 / 62500.0, -1743.0 / 31250.0, 0.25, 0.0, 0.0, 0.0],
        [
            5012029.0 / 34652500.0,
            -654441.0 / 2922500.0,
            174375.0 / 388108.0,
            0.25,
            0.0,
            0.0,
        ],
        [
            15267082809.0 / 155376265600.0,
            -71443401.0 / 120774400.0,
            730878875.0 / 902184768.0,
            2285395.0 / 8070912.0,
            0.25,
            0.0,
        ],
        b,
    ];
    ArkTableau {
        explicit,
        implicit,
        b,
        b_embedded: [
            4586570599.0 / 29645900160.0,
            0.0,
            178811875.0 / 945068544.0,
            814220225.0 / 1159782912.0,
            -3700637.0 / 11593932.0,
            61727.0 / 225920.0,
        ],
        c: [0.0, 0.5, 83.0 / 250.0, 31.0 / 50.0, 17.0 / 20.0, 1.0],
    }
}

/// Step control of [`integrate_imex`].
#[derive(Debug, Clone, Copy)]
pub struct ImexSettings {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// Step limit.
    pub max_steps: usize,
    /// The error test covers components 0..controlled (an augmented system's state).
    pub controlled: usize,
}

/// The stages of ARK4(3)6L[2]SA.
const STAGES: usize = 6;

/// The work of one IMEX integration: the system, the tableau, the stage derivatives of the
/// current step, the state, the counters.
struct ImexRun<'a, S: SplitSystem + ?Sized> {
    system: &'a S,
    tab: ArkTableau,
    gamma: f64,
    settings: ImexSettings,
    controlled: usize,
    fe: Vec<Vec<f64>>,
    fi: Vec<Vec<f64>>,
    y: Vec<f64>,
    y_new: Vec<f64>,
    stage: Vec<f64>,
    error: Vec<f64>,
    counters: IntegratorCounters,
}

impl<S: SplitSystem + ?Sized> ImexRun<'_, S> {
    /// f at the start of a step (stage 1 is explicit: Y_1 = y_n; the stage buffer takes the
    /// stage that g = 0 leaves as it is).
    fn start_stage(&mut self, t: f64) -> Result<(), String> {
        self.system.explicit_rhs(t, &self.y, &mut self.fe[0]);
        self.counters.rhs_evaluations += 1;
        self.stage.copy_from_slice(&self.y);
        self.system
            .solve_implicit(t, 0.0, &mut self.stage, &mut self.fi[0])
            .map(|k| self.counters.newton_iterations += k)
    }

    /// Stages 2–6 of a step of size h from (t, y), the candidate y_new and its error norm
    /// (RMS over the controlled components, the error filtered by the implicit part); an
    /// implicit stage that fails gives an infinite norm.
    fn attempt(&mut self, t: f64, h: f64) -> f64 {
        let (tab, gamma) = (&self.tab, self.gamma);
        for i in 1..STAGES {
            self.stage.copy_from_slice(&self.y);
            for j in 0..i {
                let (ae, ai) = (h * tab.explicit[i][j], h * tab.implicit[i][j]);
                let (fej, fij) = (&self.fe[j], &self.fi[j]);
                for ((s, a), b) in self.stage.iter_mut().zip(fej).zip(fij) {
                    *s += ae * a + ai * b;
                }
            }
            let ti = t + tab.c[i] * h;
            match self
                .system
                .solve_implicit(ti, gamma * h, &mut self.stage, &mut self.fi[i])
            {
                Ok(it) => self.counters.newton_iterations += it,
                Err(_) => return f64::INFINITY,
            }
            self.system.explicit_rhs(ti, &self.stage, &mut self.fe[i]);
            self.counters.rhs_evaluations += 1;
        }
        self.y_new.copy_from_slice(&self.y);
        for j in 0..STAGES {
            let w = h * tab.b[j];
            for ((s, a), b) in self.y_new.iter_mut().zip(&self.fe[j]).zip(&self.fi[j]) {
                *s += w * (a + b);
            }
        }
        for (c, e) in self.error.iter_mut().enumerate() {
            *e = h
                * (0..STAGES)
                    .map(|j| (tab.b[j] - tab.b_embedded[j]) * (self.fe[j][c] + self.fi[j][c]))
                    .sum::<f64>();
        }
        self.system
            .filter_error(gamma * h, &self.y_new, &mut self.error);
        let mut sum = 0.0;
        for (c, e) in self.error.iter().enumerate() {
            let scale =
                self.settings.atol + self.settings.rtol * self.y[c].abs().max(self.y_new[c].abs());
            let r = e / scale;
            sum += r * r;
        }
        (sum / self.controlled as f64).sqrt()
    }
}

/// Integrates from (t0, y0) and returns y at each time of `t_eval` (> t0, increasing), the work
/// counters, and on failure the time and reason (with the samples reached so far). Steps end
/// exactly on the output times; a step cut short to land on one does not shrink the next.
pub fn integrate_imex<S: SplitSystem + ?Sized>(
    system: &S,
    t0: f64,
    y0: &[f64],
    t_eval: &[f64],
    settings: ImexSettings,
) -> OdeSolution {
    let tab = ark436l2sa();
    let gamma = tab.implicit[1][1];
    let n = system.len();
    let controlled = settings.controlled.clamp(1, n.max(1)).min(n);
    let mut run = ImexRun {
        system,
        tab,
        gamma,
        settings,
        controlled,
        fe: vec![vec![0.0; n]; STAGES],
        fi: vec![vec![0.0; n]; STAGES],
        y: y0.to_vec(),
        y_new: vec![0.0; n],
        stage: vec![0.0; n],
        error: vec![0.0; controlled],
        counters: IntegratorCounters {
            phases: 1,
            ..Default::default()
        },
    };
    let mut out = Vec::with_capacity(t_eval.len());
    let Some(&t_end) = t_eval.last() else {
        return OdeSolution {
            states: out,
            counters: run.counters,
            failure: None,
        };
    };
    let mut t = t0;
    let stop = |out: Vec<Vec<f64>>, counters, t: f64, reason: String| OdeSolution {
        states: out,
        counters,
        failure: Some(OdeFailure::new(t, reason)),
    };
    if let Err(e) = run.start_stage(t) {
        return stop(out, run.counters, t, e);
    }
    let span = (t_end - t0).abs().max(1e-300);
    let mut h = 1e-6 * span;
    let mut k = 0;
    let mut rejected_last = false;
    while k < t_eval.len() {
        if run.counters.steps + run.counters.rejected_steps >= settings.max_steps {
            let reason = format!("step limit {} reached", settings.max_steps);
            return stop(out, run.counters, t, reason);
        }
        let target = t_eval[k];
        if target <= t {
            // an output time at (or before) the start of the phase: the state itself
            out.push(run.y.clone());
            k += 1;
            continue;
        }
        // end exactly on the next output time; avoid a sliver of a step after this one
        let (h_step, clipped) = if t + 1.05 * h >= target {
            (target - t, true)
        } else {
            (h, false)
        };
        if !(h_step > 1e-14 * t.abs().max(span)) {
            let reason = format!("step size collapsed to {h_step:e} s");
            return stop(out, run.counters, t, reason);
        }
        let err_norm = run.attempt(t, h_step);
        if err_norm.is_finite() && err_norm <= 1.0 {
            run.counters.steps += 1;
            t = if clipped { target } else { t + h_step };
            std::mem::swap(&mut run.y, &mut run.y_new);
            if let Err(e) = run.start_stage(t) {
                return stop(out, run.counters, t, e);
            }
            let grow = if rejected_last { 1.0 } else { 5.0 };
            let factor = if err_norm == 0.0 {
                grow
            } else {
                (0.9 * err_norm.powf(-0.25)).clamp(0.2, grow)
            };
            h = if clipped && factor >= 1.0 {
                h.max(h_step * factor)
            } else {
                h_step * factor
            };
            if clipped {
                out.push(run.y.clone());
                k += 1;
            }
            rejected_last = false;
        } else {
            run.counters.rejected_steps += 1;
            h = if err_norm.is_finite() {
                h_step * (0.9 * err_norm.powf(-0.25)).clamp(0.2, 0.9)
            } else {
                0.2 * h_step
            };
            rejected_last = true;
        }
    }
    OdeSolution {
        states: out,
        counters: run.counters,
        failure: None,
    }
}
