//! The inverse layer proven on an operator with a known answer: a model linear in its
//! parameters, y(t) = Σ_q p_q φ_q(t). The output-error fit must reach the weighted
//! least-squares solution p* = (ΦᵀΦ)⁻¹Φᵀy, its nominal interval must equal the analytic
//! covariance σ²(ΦᵀΦ)⁻¹, the intervals must cover at their level over repeated noise, and a
//! forward solve that fails inside the optimizer must be counted and stepped around. Also the
//! shared numerics: the pseudo-inverse, the QP status check, the fit statuses.

use drillprobe::forward::{
    Channel, ForwardFailure, ForwardOperator, ModelParameter, Prediction, SensitivePrediction,
    Unknown,
};
use drillprobe::inverse::fit::{fit_output_error, FitSettings, FitStatus, StopCause};
use drillprobe::inverse::{estimate, EstimationSettings, OutputErrorProblem};
use drillprobe::measurement::{MeasuredChannel, MeasuredData};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// Parameter q of the linear operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Coefficient(usize);

const NAMES: [&str; 3] = ["p0", "p1", "p2"];

impl ModelParameter for Coefficient {
    fn name(&self) -> &'static str {
        NAMES[self.0]
    }
    fn symbol(&self) -> &'static str {
        NAMES[self.0]
    }
    fn unit(&self) -> &'static str {
        "1"
    }
}

/// y(t) = Σ p_q φ_q(t) with φ = (1, t, sin 3t) on the current channel; the solve "fails" when
/// p0 lies in `fails_for_p0` (a stand-in for an integration that stops).
#[derive(Debug, Clone)]
struct LinearOperator {
    times: Vec<f64>,
    p: [f64; 3],
    fails_for_p0: Option<(f64, f64)>,
    /// Report −∂y/∂p (a Jacobian whose every step points uphill).
    negated_sensitivities: bool,
}

fn basis(q: usize, t: f64) -> f64 {
    match q {
        0 => 1.0,
        1 => t,
        _ => (3.0 * t).sin(),
    }
}

impl LinearOperator {
    fn check(&self) -> Result<(), ForwardFailure> {
        match self.fails_for_p0 {
            Some((a, b)) if self.p[0] > a && self.p[0] < b => Err(ForwardFailure {
                time_s: 0.0,
                reason: format!("p0 = {} lies in the failing band", self.p[0]),
            }),
            _ => Ok(()),
        }
    }
    fn signal(&self) -> Vec<f64> {
        self.times
            .iter()
            .map(|&t| (0..3).map(|q| self.p[q] * basis(q, t)).sum())
            .collect()
    }
}

impl ForwardOperator for LinearOperator {
    type Parameter = Coefficient;
    fn label(&self) -> String {
        "linear".into()
    }
    fn sample_times_s(&self) -> &[f64] {
        &self.times
    }
    fn set_sample_times_s(&mut self, times_s: Vec<f64>) {
        self.times = times_s;
    }
    fn channels(&self) -> Vec<Channel> {
        vec![Channel::Current]
    }
    fn value(&self, p: Coefficient) -> f64 {
        self.p[p.0]
    }
    fn set_value(&mut self, p: Coefficient, value: f64) {
        self.p[p.0] = value;
    }
    fn predict(&self, channels: &[Channel]) -> Result<Prediction, ForwardFailure> {
        self.check()?;
        Ok(Prediction {
            signals: channels.iter().map(|_| self.signal()).collect(),
        })
    }
    fn predict_with_sensitivities(
        &self,
        channels: &[Channel],
        wrt: &[Coefficient],
    ) -> Result<SensitivePrediction, ForwardFailure> {
        self.check()?;
        Ok(SensitivePrediction {
            signals: channels.iter().map(|_| self.signal()).collect(),
            sensitivities: channels
                .iter()
                .map(|_| {
                    wrt.iter()
                        .map(|q| {
                            let sign = if self.negated_sensitivities {
                                -1.0
                            } else {
                                1.0
                            };
                            self.times.iter().map(|&t| sign * basis(q.0, t)).collect()
                        })
                        .collect()
                })
                .collect(),
        })
    }
}

const SIGMA: f64 = 0.05;
const TRUTH: [f64; 3] = [2.0, 0.5, 1.5];

fn times() -> Vec<f64> {
    (0..400).map(|k| k as f64 * 0.01).collect()
}

fn data(seed: u64) -> MeasuredData {
    let op = LinearOperator {
        times: times(),
        p: TRUTH,
        fails_for_p0: None,
        negated_sensitivities: false,
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let noise = Normal::new(0.0, SIGMA).unwrap();
    let values = op
        .signal()
        .into_iter()
        .map(|v| v + noise.sample(&mut rng))
        .collect();
    MeasuredData {
        file: "synthetic".into(),
        time_s: times(),
        voltage_v: vec![0.0; 400],
        channels: vec![MeasuredChannel {
            channel: Channel::Current,
            values,
            sigma: SIGMA,
        }],
    }
}

fn unknowns(start: [f64; 3]) -> Vec<Unknown<Coefficient>> {
    (0..3)
        .map(|q| Unknown {
            parameter: Coefficient(q),
            initial: start[q],
            lower: 1e-3,
            upper: 100.0,
        })
        .collect()
}

/// The weighted least-squares solution and its covariance σ²(ΦᵀΦ)⁻¹ (3×3, by Cramer's rule).
fn least_squares(d: &MeasuredData) -> ([f64; 3], [[f64; 3]; 3]) {
    let t = &d.time_s;
    let y = &d.channels[0].values;
    let mut a = [[0.0; 3]; 3];
    let mut b = [0.0; 3];
    for (k, &tk) in t.iter().enumerate() {
        for i in 0..3 {
            b[i] += basis(i, tk) * y[k];
            for j in 0..3 {
                a[i][j] += basis(i, tk) * basis(j, tk);
            }
        }
    }
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d0 = det(a);
    let mut x = [0.0; 3];
    for i in 0..3 {
        let mut m = a;
        for r in 0..3 {
            m[r][i] = b[r];
        }
        x[i] = det(m) / d0;
    }
    let mut inv = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let mut e = [0.0; 3];
            e[j] = 1.0;
            let mut m = a;
            for r in 0..3 {
                m[r][i] = e[r];
            }
            inv[i][j] = SIGMA * SIGMA * det(m) / d0;
        }
    }
    (x, inv)
}

fn operator() -> LinearOperator {
    LinearOperator {
        times: vec![],
        p: [1.0, 1.0, 1.0],
        fails_for_p0: None,
        negated_sensitivities: false,
    }
}

#[test]
fn the_fit_reaches_the_least_squares_solution_and_the_nominal_interval_is_the_analytic_one() {
    let d = data(7);
    let (p_star, cov) = least_squares(&d);
    // past the noise floor (the gain test at 1e-12 of one unit of ½χ²): the LS solution itself
    let exact = EstimationSettings {
        noise_floor_gain: 1e-12,
        ..EstimationSettings::default()
    };
    let report = estimate(
        &operator(),
        None,
        d.clone(),
        unknowns([1.0, 1.0, 1.0]),
        &exact,
    );
    assert!(report.fit.status.is_converged(), "{}", report.fit.status);
    assert!(report.issues.is_empty(), "{:?}", report.issues);
    for q in 0..3 {
        let e = &report.estimates[q];
        assert!(
            ((e.estimate - p_star[q]) / p_star[q]).abs() < 1e-8, // the LM stops on a relative step of 1e-10
            "p{q}: {} vs least squares {}",
            e.estimate,
            p_star[q]
        );
        let analytic = cov[q][q].sqrt();
        assert!(
            ((e.interval.parts.nominal - analytic) / analytic).abs() < 1e-8,
            "p{q}: nominal std {} vs analytic {analytic}",
            e.interval.parts.nominal
        );
        // no reference operator: no model-discrepancy term
        assert_eq!(e.interval.parts.discrepancy, 0.0);
        // white residuals of the nominal size: the sandwich agrees with the analytic std
        assert!(
            (e.interval.parts.sandwich / analytic - 1.0).abs() < 0.2,
            "p{q}: sandwich {} vs analytic {analytic}",
            e.interval.parts.sandwich
        );
    }
    // the convex start is optional: this operator has none, the fit starts from the initial
    assert!(report.convex_rounds.is_empty());
    assert!(report.fit.counts.sensitivity_solves > 0);
    // with the default gain test the fit stops at the noise floor: for a linear model the
    // predicted Gauss-Newton gain is the excess ½χ², so ½ δᵀ Σ⁻¹ δ < g and each parameter is
    // within sqrt(2 g) standard deviations of the LS solution
    let settings = EstimationSettings::default();
    let floor = estimate(&operator(), None, d, unknowns([1.0, 1.0, 1.0]), &settings);
    assert!(floor.fit.status.is_converged(), "{}", floor.fit.status);
    for q in 0..3 {
        let bound = (2.0 * settings.noise_floor_gain).sqrt() * cov[q][q].sqrt();
        let off = (floor.estimates[q].estimate - p_star[q]).abs();
        assert!(
            off <= bound,
            "p{q}: {off} from the LS solution, bound {bound}"
        );
    }
}

#[test]
fn the_intervals_cover_the_truth_at_their_level_over_repeated_noise() {
    let settings = EstimationSettings::default();
    let n = 200;
    let mut covered = [0usize; 3];
    for seed in 0..n {
        let report = estimate(
            &operator(),
            None,
            data(1000 + seed),
            unknowns(TRUTH),
            &settings,
        );
        assert!(report.fit.status.is_converged());
        for q in 0..3 {
            if report.estimates[q].interval.covers(TRUTH[q]) {
                covered[q] += 1;
            }
        }
    }
    for (q, c) in covered.iter().enumerate() {
        let rate = *c as f64 / n as f64;
        // 95 % nominal; the binomial σ over 200 cases is 1.5 %; the HAC interval is a little
        // wider or narrower than the exact one at this sample size
        assert!(
            (0.90..=0.99).contains(&rate),
            "p{q}: coverage {rate} over {n} noise draws"
        );
    }
}

#[test]
fn a_failed_forward_solve_is_counted_and_stepped_around() {
    let d = data(3);
    let (p_star, _) = least_squares(&d);
    // the path from p0 = 0.01 to 2 (0.16 -> 1.21 with the default damping) tries the band that
    // fails; fitted past the noise floor (gain test off) to reach the least-squares solution
    let op = LinearOperator {
        fails_for_p0: Some((0.9, 1.3)),
        ..operator()
    };
    let problem = OutputErrorProblem::new(op, d, unknowns([0.01, 1.0, 1.0]));
    let settings = FitSettings {
        noise_floor_gain: 1e-12,
        ..FitSettings::iterations(60)
    };
    let fit = fit_output_error(&problem, &[0.01, 1.0, 1.0], &settings);
    assert!(
        fit.counts.failed_solves >= 1,
        "no failed solve: {:?}",
        fit.counts
    );
    assert!(fit.status.is_converged(), "{}", fit.status);
    assert!(((fit.estimate[0] - p_star[0]) / p_star[0]).abs() < 1e-8);
    assert_eq!(
        problem.pipeline_counts().failed_solves,
        fit.counts.failed_solves
    );
}

#[test]
fn a_fit_stopped_far_from_the_minimum_is_not_converged_and_says_why() {
    let d = data(5);
    let problem = OutputErrorProblem::new(operator(), d, unknowns([0.01, 0.01, 0.01]));
    let fit = fit_output_error(&problem, &[0.01, 0.01, 0.01], &FitSettings::iterations(1));
    match &fit.status {
        FitStatus::NotConverged {
            predicted_gain,
            stopped_by: StopCause::IterationLimit,
        } => assert!(*predicted_gain > 1.0, "{predicted_gain}"),
        other => panic!("expected NotConverged at the iteration limit, got {other}"),
    }
    assert!(!fit.status.is_converged());
    // a start whose first solve fails is a numerical failure, not a panic
    let failing = LinearOperator {
        fails_for_p0: Some((0.0, 10.0)),
        ..operator()
    };
    let problem = OutputErrorProblem::new(failing, data(5), unknowns([1.0, 1.0, 1.0]));
    let fit = fit_output_error(&problem, &[1.0, 1.0, 1.0], &FitSettings::iterations(5));
    assert!(
        matches!(fit.status, FitStatus::NumericalFailure { .. }),
        "{}",
        fit.status
    );
}

/// A stalled cost decrease is converged only at the noise floor: with a heavy initial damping
/// (tiny steps) and a stall tolerance of 0.9, the optimizer stalls far from the minimum, and
/// the predicted Gauss–Newton gain says it is not converged; started at the least-squares
/// solution, the same settings give a converged fit.
#[test]
fn a_stalled_fit_is_converged_only_at_the_noise_floor() {
    use drillprobe::numerics::lm::LmSettings;
    let d = data(5);
    let settings = FitSettings {
        lm: LmSettings {
            initial_damping: 1e6,
            stall_tolerance: 0.9,
            ..LmSettings::default()
        },
        ..FitSettings::iterations(50)
    };
    let problem = OutputErrorProblem::new(operator(), d.clone(), unknowns([0.01, 0.01, 0.01]));
    let fit = fit_output_error(&problem, &[0.01, 0.01, 0.01], &settings);
    match &fit.status {
        FitStatus::NotConverged {
            predicted_gain,
            stopped_by: StopCause::Stalled,
        } => assert!(*predicted_gain > 1.0, "{predicted_gain}"),
        other => panic!("expected NotConverged by a stall, got {other}"),
    }
    assert!(!fit.status.is_converged());
    assert!(fit.status.to_string().contains("stalled"), "{}", fit.status);
    // started at the least-squares solution: converged
    let (p_ls, _) = least_squares(&d);
    let problem = OutputErrorProblem::new(operator(), d, unknowns(p_ls));
    let fit = fit_output_error(&problem, &p_ls, &settings);
    assert!(fit.status.is_converged(), "{}", fit.status);
}

/// The noise-floor gain of a fit on a bound: a parameter on its bound that the Gauss–Newton
/// step would carry past it is held, and the gain is that of the others (the same number as
/// with its column of J dropped); off the bound, or with a step that points inwards, it is the
/// unconstrained gain.
#[test]
fn the_gain_test_holds_a_parameter_on_its_bound_only_where_the_step_leaves_it() {
    use drillprobe::inverse::fit::{gain_within_bounds, gauss_newton_gain};
    let d = data(5);
    let (p_ls, _) = least_squares(&d);
    let upper = 0.8 * p_ls[0];
    let mut bounded = unknowns(p_ls);
    bounded[0].upper = upper;
    let problem = OutputErrorProblem::new(operator(), d, bounded);
    let gains = |p0: f64| {
        let theta = problem.encode(&[p0, p_ls[1], p_ls[2]]);
        let (r, jac) = problem.residuals_and_jacobian(&theta).unwrap();
        let dropped: Vec<Vec<f64>> = jac.iter().map(|row| vec![0.0, row[1], row[2]]).collect();
        (
            gain_within_bounds(&problem, &theta, &r, &jac),
            gauss_newton_gain(&r, &jac),
            gauss_newton_gain(&r, &dropped),
        )
    };
    // just inside the upper bound, the step (towards p_ls[0]) leaves it: held
    let (within, unconstrained, without_p0) = gains(upper * (1.0 - 1e-5));
    assert!(unconstrained > 10.0, "{unconstrained}");
    assert!(
        (within - without_p0).abs() <= 1e-9 * unconstrained,
        "{within} {without_p0}"
    );
    assert!(within < unconstrained, "{within} {unconstrained}");
    // away from the bound: the unconstrained gain, although the step crosses the bound
    let (within, unconstrained, _) = gains(0.5 * upper);
    assert_eq!(within, unconstrained);
}

#[test]
fn the_pseudo_inverse_is_the_minimum_norm_solution_and_names_the_null_space() {
    use drillprobe::numerics::linalg::SymmetricPseudoInverse;
    // H = v vᵀ + 2 w wᵀ with v ⟂ w in R³: rank 2, null direction u = v × w
    let v = [1.0, 1.0, 0.0];
    let w = [0.0, 0.0, 1.0];
    let h = faer::Mat::from_fn(3, 3, |i, j| v[i] * v[j] + 2.0 * w[i] * w[j]);
    let pinv = SymmetricPseudoInverse::new(&h, 1e-12).unwrap();
    let null = pinv.null_directions();
    assert_eq!(null.len(), 1);
    let u = &null[0];
    assert!((u[0] + u[1]).abs() < 1e-12 && u[2].abs() < 1e-12);
    // H⁺ g for g in the range: the solution orthogonal to the null space
    let g = [3.0, 3.0, 4.0];
    let x = pinv.apply(&g);
    let hx: Vec<f64> = (0..3)
        .map(|i| (0..3).map(|j| h[(i, j)] * x[j]).sum())
        .collect();
    for i in 0..3 {
        assert!((hx[i] - g[i]).abs() < 1e-12, "{hx:?}");
    }
    assert!((x[0] * u[0] + x[1] * u[1] + x[2] * u[2]).abs() < 1e-12);
    assert!(pinv.condition_number().is_infinite());
}

#[test]
fn one_svd_of_the_jacobian_gives_the_damped_step_of_the_stacked_system_at_every_damping() {
    use drillprobe::numerics::linalg::{min_norm_solve, DampedLeastSquares};
    // over-determined (5 × 3, full rank), rank-deficient (5 × 3, column 3 = column 1 + column 2)
    // and under-determined (2 × 4) Jacobians
    let full: Vec<Vec<f64>> = (0..5)
        .map(|i| {
            let t = i as f64;
            vec![1.0 + t, (0.7 * t).sin(), 1.0 / (1.0 + t * t)]
        })
        .collect();
    let deficient: Vec<Vec<f64>> = full
        .iter()
        .map(|row| vec![row[0], row[1], row[0] + row[1]])
        .collect();
    let wide = vec![vec![1.0, 2.0, 0.5, -1.0], vec![0.3, -0.2, 1.5, 0.8]];
    for jac in [full, deficient, wide] {
        let (m, n) = (jac.len(), jac[0].len());
        let r: Vec<f64> = (0..m).map(|i| 0.5 - (1.3 * i as f64).cos()).collect();
        let system = DampedLeastSquares::new(&jac, &r).unwrap();
        for mu in [0.0f64, 1e-6, 1e-2, 1.0, 1e3] {
            let stacked = faer::Mat::from_fn(m + n, n, |i, q| {
                if i < m {
                    jac[i][q]
                } else if i - m == q {
                    mu.sqrt()
                } else {
                    0.0
                }
            });
            let rhs: Vec<f64> = (0..m + n)
                .map(|i| if i < m { -r[i] } else { 0.0 })
                .collect();
            let expected = min_norm_solve(&stacked, &rhs, 1e-10).unwrap();
            let step = system.step(mu, 1e-10);
            // to rounding: a numerically zero σ (the rank-deficient J, ~1e-16 σ_max) enters
            // both as σ (uᵀr) / μ, its rounding amplified by 1/μ at small damping
            let scale = expected.iter().fold(1e-300f64, |a, v| a.max(v.abs()));
            for (a, b) in step.iter().zip(&expected) {
                assert!(
                    (a - b).abs() <= 1e-8 * scale,
                    "μ = {mu}: {step:?} against {expected:?}"
                );
            }
        }
    }
}

#[test]
fn a_quadratic_program_is_used_only_if_clarabel_solved_it() {
    use drillprobe::numerics::qp::{solve_qp, Constraint, QpTolerances};
    let p = faer::Mat::from_fn(1, 1, |_, _| 1.0);
    // min ½(x − 2)² subject to x ≤ 1: x = 1
    let ok = solve_qp(
        &p,
        &[-2.0],
        &[Constraint::upper(0, 1.0)],
        QpTolerances::default(),
    )
    .unwrap();
    assert!((ok.x[0] - 1.0).abs() < 1e-7);
    // x ≤ −1 and x ≥ 1: infeasible, a failure with clarabel's status
    let err = solve_qp(
        &p,
        &[-2.0],
        &[Constraint::upper(0, -1.0), Constraint::lower(0, 1.0)],
        QpTolerances::default(),
    )
    .unwrap_err();
    assert!(
        matches!(
            err.status,
            Some(clarabel::solver::SolverStatus::PrimalInfeasible)
                | Some(clarabel::solver::SolverStatus::AlmostPrimalInfeasible)
        ),
        "{err}"
    );
}

#[test]
fn the_cramer_rao_bound_of_a_linear_model_is_its_analytic_covariance() {
    use drillprobe::inverse::information::cramer_rao;
    let d = data(11);
    let (_, cov) = least_squares(&d);
    let op = LinearOperator {
        times: times(),
        p: TRUTH,
        fails_for_p0: None,
        negated_sensitivities: false,
    };
    let all = [Coefficient(0), Coefficient(1), Coefficient(2)];
    let crb = cramer_rao(&op, &[(Channel::Current, SIGMA)], &all).unwrap();
    for q in 0..3 {
        let analytic = cov[q][q].sqrt();
        assert!(
            (crb.std[q] / analytic - 1.0).abs() < 1e-9,
            "p{q}: sigma_CRB {} vs analytic {analytic}",
            crb.std[q]
        );
        for r in 0..3 {
            let rho = cov[q][r] / (cov[q][q] * cov[r][r]).sqrt();
            assert!((crb.correlation[q][r] - rho).abs() < 1e-9);
        }
    }
    // a parameter known (held) instead of estimated: the bound of the others cannot grow, and
    // with a correlated nuisance it shrinks (1/F_qq ≤ (F⁻¹)_qq)
    let held = cramer_rao(&op, &[(Channel::Current, SIGMA)], &all[..2]).unwrap();
    assert!(held.std[0] <= crb.std[0] * (1.0 + 1e-12));
    assert!(held.std[1] <= crb.std[1] * (1.0 + 1e-12));
    assert!(held.std[0] < crb.std[0] || crb.correlation[0][2].abs() < 1e-12);
    // twice the noise: twice the bound
    let noisy = cramer_rao(&op, &[(Channel::Current, 2.0 * SIGMA)], &all).unwrap();
    assert!((noisy.std[1] / crb.std[1] - 2.0).abs() < 1e-9);
    // a parameter the data cannot see (a basis function that is zero: all times at t where
    // sin 3t = 0 and t = 0) has no finite bound
    let blind = LinearOperator {
        times: vec![0.0; 10],
        ..op
    };
    let none = cramer_rao(&blind, &[(Channel::Current, SIGMA)], &all).unwrap();
    assert!(none.std.iter().all(|s| s.is_infinite()), "{:?}", none.std);
}

/// An iteration's first trial step evaluated with its Jacobian (the estimators' default) takes
/// the same iterates as plain trial steps followed by a Jacobian at each accepted one, with
/// fewer solves (none plain where every first trial is accepted); a failed trial is still a
/// rejected step, counted once.
#[test]
fn sensitive_trials_take_the_same_steps_with_fewer_solves() {
    use drillprobe::numerics::lm::LmSettings;
    let fit_with = |sensitive_trials: bool, fails: Option<(f64, f64)>| {
        let op = LinearOperator {
            fails_for_p0: fails,
            ..operator()
        };
        let problem = OutputErrorProblem::new(op, data(3), unknowns([0.01, 1.0, 1.0]));
        let settings = FitSettings {
            lm: LmSettings {
                sensitive_trials,
                ..LmSettings::default()
            },
            noise_floor_gain: 1e-12,
            ..FitSettings::iterations(60)
        };
        fit_output_error(&problem, &[0.01, 1.0, 1.0], &settings)
    };
    for fails in [None, Some((0.9, 1.3))] {
        let (plain, sensitive) = (fit_with(false, fails), fit_with(true, fails));
        assert!(sensitive.status.is_converged(), "{}", sensitive.status);
        assert_eq!(sensitive.estimate, plain.estimate, "fails {fails:?}");
        assert_eq!(sensitive.iterations.len(), plain.iterations.len());
        assert!(
            sensitive.counts.plain_solves < plain.counts.plain_solves,
            "{:?} vs {:?}",
            sensitive.counts,
            plain.counts
        );
        if fails.is_none() {
            assert_eq!(sensitive.counts.plain_solves, 0, "{:?}", sensitive.counts);
        }
        assert!(
            sensitive.counts.total_solves() < plain.counts.total_solves(),
            "{:?} vs {:?}",
            sensitive.counts,
            plain.counts
        );
        assert_eq!(sensitive.counts.failed_solves, plain.counts.failed_solves);
        if fails.is_some() {
            assert!(sensitive.counts.failed_solves >= 1);
        }
    }
}

/// Data, a start away from the least-squares solution and an operator whose Jacobian points
/// every step uphill (so that every trial step is rejected).
fn uphill() -> (MeasuredData, [f64; 3], LinearOperator) {
    let d = data(2);
    let (p_ls, _) = least_squares(&d);
    let start = [p_ls[0] * 1.5, p_ls[1] * 0.7, p_ls[2] * 1.2];
    let op = LinearOperator {
        negated_sensitivities: true,
        ..operator()
    };
    (d, start, op)
}

/// With a noise floor, the damping loop of an iteration whose steps are all rejected stops once
/// the damped step's predicted gain falls below it (no step could then gain what the data tell
/// apart) instead of trying ever smaller steps, each a forward solve: a Jacobian that points
/// every step uphill, from a start whose Gauss–Newton gain is large.
#[test]
fn rejected_steps_stop_at_the_noise_floor_of_their_predicted_gain() {
    let (d, start, op) = uphill();
    let fit_with = |noise_floor_gain: f64| {
        let problem = OutputErrorProblem::new(op.clone(), d.clone(), unknowns(start));
        let settings = FitSettings {
            noise_floor_gain,
            ..FitSettings::iterations(10)
        };
        fit_output_error(&problem, &start, &settings)
    };
    let (without, with) = (fit_with(0.0), fit_with(0.1));
    for fit in [&without, &with] {
        match &fit.status {
            FitStatus::NotConverged {
                predicted_gain,
                stopped_by: StopCause::NoDecrease { .. },
            } => assert!(*predicted_gain > 100.0, "{predicted_gain}"),
            other => panic!("expected NotConverged by no decrease, got {other}"),
        }
        assert_eq!(fit.estimate, start.to_vec(), "no step was taken");
    }
    // one solve at the start, then one per trial step
    assert!(without.counts.total_solves() > 25, "{:?}", without.counts);
    assert!(
        3 * with.counts.total_solves() < without.counts.total_solves(),
        "{:?} vs {:?}",
        with.counts,
        without.counts
    );
}

/// A fit whose last trial step was rejected ends at the point it had accepted before: the
/// problem's cache keeps that point's sensitivity solve beside the rejected trial's, so neither
/// the iterate observer nor the final gain test solves it again, and the fit hands it on
/// (`FitReport::final_point`) to whoever takes the estimate's interval on the same problem.
#[test]
fn the_estimate_s_sensitivities_are_solved_once_and_kept_with_the_fit() {
    // the one iteration's trials are all rejected, the estimate is the start
    let (d, start, op) = uphill();
    let problem = OutputErrorProblem::new(op.clone(), d.clone(), unknowns(start));
    let settings = FitSettings {
        noise_floor_gain: 0.1,
        ..FitSettings::iterations(10)
    };
    let fit = fit_output_error(&problem, &start, &settings);
    assert_eq!(fit.estimate, start.to_vec());
    assert!(fit.counts.plain_solves >= 2, "{:?}", fit.counts);
    // the start's sensitivity solve and the first trial's: none more at the estimate
    assert_eq!(fit.counts.sensitivity_solves, 2, "{:?}", fit.counts);
    let kept = fit
        .final_point
        .as_ref()
        .expect("the fit keeps its final point");
    // on a problem built like the fit's: what a solve there gives
    let again = OutputErrorProblem::new(op.clone(), d.clone(), unknowns(start));
    let solved = again
        .residuals_and_jacobian(&again.encode(&fit.estimate))
        .unwrap();
    assert_eq!(kept.on(&again, &fit.estimate), Some(solved));
    assert!(
        0.5 * kept.residuals.iter().map(|r| r * r).sum::<f64>() == fit.cost,
        "the kept residuals are the fit's cost"
    );
    // not at another point, nor for other unknowns
    let mut elsewhere = fit.estimate.clone();
    elsewhere[1] *= 1.0 + 1e-12;
    assert_eq!(kept.on(&again, &elsewhere), None);
    let fewer = OutputErrorProblem::new(op, d, unknowns(start)[..2].to_vec());
    assert_eq!(kept.on(&fewer, &fit.estimate[..2]), None);
}

/// The cache holds the last two sensitivity solves: a third point evicts the oldest.
#[test]
fn the_problem_caches_its_last_two_sensitivity_solves() {
    let problem = OutputErrorProblem::new(operator(), data(1), unknowns([1.0, 1.0, 1.0]));
    let theta = |k: f64| vec![0.1 * k, 0.0, -0.1 * k];
    let solve = |k: f64| problem.residuals_and_jacobian(&theta(k)).unwrap();
    let first = solve(1.0);
    solve(2.0);
    assert_eq!(solve(1.0), first, "a cached point is its solve");
    assert_eq!(problem.residuals(&theta(2.0)), solve(2.0).0);
    assert_eq!(problem.counts().sensitivity_solves, 2);
    assert_eq!(problem.counts().plain_solves, 0);
    solve(3.0);
    solve(1.0);
    assert_eq!(
        problem.counts().sensitivity_solves,
        4,
        "point 1 was evicted by 3"
    );
}
