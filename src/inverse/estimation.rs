//! Inverse problem I as a library function: estimate named parameters of a forward operator
//! from measured channels, with intervals.
//!
//! ```text
//! (operator, data, unknowns, settings) → EstimationReport
//! ```
//! 1. a convex start ([`ForwardOperator::convex_start`]), `equation_error_rounds` times,
//!    alternating with simulations at the current estimate;
//! 2. output-error least squares by minimum-norm Levenberg–Marquardt with exact
//!    sensitivities ([`super::fit`]);
//! 3. the intervals: a Newey–West (HAC) sandwich on the actual residuals ⊕ the model
//!    discrepancy −H⁺Jᵀδ against a finer reference operator (if one is given), in θ = ln p,
//!    at the stated confidence level;
//! 4. adequacy ([`super::adequacy`]): χ²/n above `chi2_threshold` is *model inadequate* (its
//!    own status, not a failure and not a success), and then every part of the intervals is
//!    multiplied by √(χ²/n), so that an interval admits the misfit it cannot explain;
//! 5. identifiability: a singular Fisher information (eigenvalue below `eigenvalue_cut` λ_max)
//!    is a failure, a correlation above `correlation_limit` a warning that only a combination is
//!    determined.

use serde::{Deserialize, Serialize};

use super::adequacy::{assess, Adequacy};
use super::fit::{fit_output_error, FitReport, FitSettings, FitStatus};
use super::problem::{OutputErrorProblem, SolveCounts};
use super::uncertainty::{first_order_shift, gauss_newton_uncertainty, Uncertainty};
use crate::error::NumericalError;
use crate::forward::{ConvexStart, ForwardOperator, ModelParameter, Unknown};
use crate::measurement::MeasuredData;
use crate::numerics::lm::LmSettings;

/// The settings of an estimation (the `[estimation]` section of a study).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimationSettings {
    /// Levenberg–Marquardt iteration limit.
    #[serde(default = "default_iterations")]
    pub max_iterations: u64,
    /// Rounds of the convex start (estimate, simulate, estimate, …); 0: start from the
    /// initial values.
    #[serde(default = "default_rounds")]
    pub equation_error_rounds: usize,
    /// The Levenberg–Marquardt solver.
    #[serde(default)]
    pub lm: LmSettings,
    /// The solver's initial damping τ (in place of `lm.initial_damping`) when the fit starts
    /// from a convex start that succeeded: τ = 1e-6 for a start believed close to the minimum,
    /// 1e-3 otherwise (Madsen, Nielsen & Tingleff 2004, *Methods for non-linear least squares
    /// problems*, §3.2). From the clamp test's convex start, τ = 1e-3 damps the weak bearings'
    /// steps for six iterations before μ has fallen by 3⁶ (docs/benchmarks.md).
    #[serde(default = "default_convex_start_damping")]
    pub convex_start_damping: f64,
    /// Predicted Gauss–Newton gain in ½χ² below which a stopped fit is at the noise floor.
    #[serde(default = "super::fit::default_noise_floor_gain")]
    pub noise_floor_gain: f64,
    /// Confidence level of the reported intervals.
    #[serde(default = "default_confidence")]
    pub confidence_level: f64,
    /// Eigenvalues of the Fisher information below this fraction of the largest are treated as
    /// zero (a direction the data do not determine).
    #[serde(default = "default_eigenvalue_cut")]
    pub eigenvalue_cut: f64,
    /// |correlation| above this: only a combination of the two parameters is determined.
    #[serde(default = "default_correlation_limit")]
    pub correlation_limit: f64,
    /// |correlation| above this: a warning that the two are nearly not separable.
    #[serde(default = "default_correlation_warning")]
    pub correlation_warning: f64,
    /// χ²/n (whitened residuals) above this: the model does not explain the data.
    #[serde(default = "default_chi2_threshold")]
    pub chi2_threshold: f64,
    /// A channel's residuals with a Ljung–Box p-value below this: model inadequate too
    /// (0, the default: not tested; the localizations' joint fits set it).
    #[serde(default)]
    pub whiteness_p_min: f64,
    /// A global start: the misfit evaluated on this many log-spaced values per unknown
    /// between its bounds (a grid; at most two unknowns), the least one starting the fit if it
    /// beats the convex start. 0: no scan.
    #[serde(default)]
    pub scan_points: usize,
}

fn default_chi2_threshold() -> f64 {
    super::adequacy::DEFAULT_CHI2_THRESHOLD
}

fn default_convex_start_damping() -> f64 {
    1e-6
}

fn default_iterations() -> u64 {
    30
}
fn default_rounds() -> usize {
    2
}
/// 0.95.
pub fn default_confidence() -> f64 {
    0.95
}
/// 1e-10.
pub fn default_eigenvalue_cut() -> f64 {
    1e-10
}
fn default_correlation_limit() -> f64 {
    0.999
}
fn default_correlation_warning() -> f64 {
    0.99
}

impl Default for EstimationSettings {
    fn default() -> Self {
        Self {
            max_iterations: default_iterations(),
            equation_error_rounds: default_rounds(),
            lm: LmSettings::default(),
            convex_start_damping: default_convex_start_damping(),
            noise_floor_gain: super::fit::default_noise_floor_gain(),
            confidence_level: default_confidence(),
            eigenvalue_cut: default_eigenvalue_cut(),
            correlation_limit: default_correlation_limit(),
            correlation_warning: default_correlation_warning(),
            chi2_threshold: default_chi2_threshold(),
            whiteness_p_min: 0.0,
            scan_points: 0,
        }
    }
}

impl EstimationSettings {
    /// Checks the values; the reason names the field (relative to the section).
    pub fn validate(&self) -> Result<(), (String, String)> {
        self.lm
            .validate()
            .map_err(|(k, r)| (format!("lm.{k}"), r))?;
        if !(self.convex_start_damping > 0.0 && self.convex_start_damping <= 1.0) {
            return Err((
                "convex_start_damping".into(),
                format!(
                    "{} must lie in (0, 1] (a relative damping: 1e-6 close to the minimum, 1 far)",
                    self.convex_start_damping
                ),
            ));
        }
        if self.max_iterations == 0 {
            return Err(("max_iterations".into(), "must be > 0".into()));
        }
        if self.equation_error_rounds > 20 {
            return Err(("equation_error_rounds".into(), "must lie in 0..=20".into()));
        }
        check_open_unit("confidence_level", self.confidence_level)?;
        check_open_unit("eigenvalue_cut", self.eigenvalue_cut)?;
        check_open_unit("correlation_limit", self.correlation_limit)?;
        check_open_unit("correlation_warning", self.correlation_warning)?;
        if !(self.noise_floor_gain.is_finite() && self.noise_floor_gain > 0.0) {
            return Err(("noise_floor_gain".into(), "must be finite and > 0".into()));
        }
        if self.scan_points == 1 || self.scan_points > 50 {
            return Err((
                "scan_points".into(),
                format!(
                    "{}: 0 (no scan) or 2..=50 values per unknown",
                    self.scan_points
                ),
            ));
        }
        if !(self.chi2_threshold.is_finite() && self.chi2_threshold >= 1.0) {
            return Err((
                "chi2_threshold".into(),
                format!(
                    "{} must be finite and >= 1 (chi2/n of an adequate model is about 1)",
                    self.chi2_threshold
                ),
            ));
        }
        Ok(())
    }

    /// The settings of the output-error fit.
    pub fn fit(&self) -> FitSettings {
        FitSettings {
            max_iterations: self.max_iterations,
            lm: self.lm,
            noise_floor_gain: self.noise_floor_gain,
        }
    }
}

/// Checks 0 < v < 1.
pub fn check_open_unit(name: &str, v: f64) -> Result<(), (String, String)> {
    if v > 0.0 && v < 1.0 {
        Ok(())
    } else {
        Err((name.into(), format!("{v} must lie in (0, 1)")))
    }
}

/// The two-sided normal quantile z of a confidence level (1.96 for 0.95).
pub fn normal_quantile(confidence_level: f64) -> f64 {
    use statrs::distribution::{ContinuousCDF, Normal};
    Normal::standard().inverse_cdf(0.5 + 0.5 * confidence_level)
}

/// The parts of an interval, as standard deviations in the parameter's SI unit (first order:
/// σ_part ≈ p · σ_θ,part).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct IntervalParts {
    /// From the Gauss–Newton covariance with the nominal noise (not used in the interval).
    pub nominal: f64,
    /// From white residuals of the observed size (not used).
    pub residual_white: f64,
    /// From the HAC sandwich (used).
    pub sandwich: f64,
    /// The model-discrepancy shift (signed; used in quadrature).
    pub discrepancy: f64,
    /// Consider terms of held parameters: (name, shift) (used in quadrature).
    pub consider: Vec<(String, f64)>,
}

/// A reported interval (log-normal: [p e^{−zσ_θ}, p e^{zσ_θ}]).
#[derive(Debug, Clone, PartialEq)]
pub struct Interval {
    /// Standard deviation [SI] (p σ_θ).
    pub std: f64,
    /// Lower end.
    pub low: f64,
    /// Upper end.
    pub high: f64,
    /// What it is made of.
    pub parts: IntervalParts,
}

impl Interval {
    /// The interval of `estimate` for σ_θ = |(sandwich, discrepancy, consider…)| (all relative)
    /// at quantile z.
    pub fn from_relative(estimate: f64, relative: &[f64], z: f64, parts: IntervalParts) -> Self {
        let s = relative.iter().fold(0.0f64, |a, b| a.hypot(*b));
        Self {
            std: estimate * s,
            low: estimate * (-z * s).exp(),
            high: estimate * (z * s).exp(),
            parts,
        }
    }

    /// Whether `value` lies inside.
    pub fn covers(&self, value: f64) -> bool {
        self.low <= value && value <= self.high
    }
}

/// One estimated parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct ParameterEstimate<P> {
    /// Which.
    pub parameter: P,
    /// The estimate [SI].
    pub estimate: f64,
    /// The interval (NaN ends where the parameter is not identifiable).
    pub interval: Interval,
    /// The start given.
    pub initial: f64,
    /// After the convex start.
    pub convex_start: f64,
    /// Whether the data determine it on its own.
    pub identifiable: bool,
}

/// One round of the convex start.
#[derive(Debug, Clone)]
pub struct ConvexRound {
    /// The values after the round (the previous ones if it failed).
    pub values: Vec<f64>,
    /// What the convex solver did.
    pub outcome: Result<ConvexStart, NumericalError>,
}

/// Something the estimation found that the caller must know about.
#[derive(Debug, Clone, PartialEq)]
pub enum EstimationIssue<P> {
    /// The output-error fit did not converge (a failure).
    FitNotConverged(FitStatus),
    /// The Fisher information is singular along `direction` (a failure).
    Unidentifiable {
        /// (parameter, weight) of the unit direction, weights above 0.05 in size.
        direction: Vec<(P, f64)>,
        /// λ_max/λ_min.
        condition_number: f64,
    },
    /// Two parameters correlated above the limit: only a combination is determined (warning).
    Confounded {
        /// First.
        a: P,
        /// Second.
        b: P,
        /// Their correlation.
        correlation: f64,
    },
    /// Two parameters correlated above the warning level (warning).
    NearlyConfounded {
        /// First.
        a: P,
        /// Second.
        b: P,
        /// Their correlation.
        correlation: f64,
    },
    /// A convex round failed (warning: the fit starts from the previous values).
    ConvexStartFailed {
        /// 1-based round.
        round: usize,
        /// Why.
        reason: String,
    },
    /// The uncertainty or the model-discrepancy reference could not be computed (a failure).
    UncertaintyFailed(String),
    /// The fit stopped short of convergence on a rough misfit, but none of the held fits of
    /// the misfit profiles about it is lower: the estimate is the profiles' minimum at their
    /// spacing (a warning, in place of [`Self::FitNotConverged`]; set by the caller that
    /// computed the profiles).
    StalledAtProfileMinimum {
        /// How the fit ended.
        status: FitStatus,
        /// The held fits of the profiles.
        points: usize,
    },
    /// The model does not explain the data (χ²/n above the threshold): a status of its own;
    /// the intervals are widened by √(χ²/n).
    ModelInadequate {
        /// The assessment.
        adequacy: Adequacy,
        /// Whether the fit had also stopped short of convergence (the misfit, not the
        /// optimizer, is the finding).
        fit_converged: bool,
    },
}

impl<P: ModelParameter> EstimationIssue<P> {
    /// Whether the run is model inadequate (neither failed nor succeeded).
    pub fn is_inadequacy(&self) -> bool {
        matches!(self, Self::ModelInadequate { .. })
    }

    /// Whether the run must be marked failed.
    pub fn is_failure(&self) -> bool {
        matches!(
            self,
            Self::FitNotConverged(_) | Self::Unidentifiable { .. } | Self::UncertaintyFailed(_)
        )
    }

    /// The sentence for the manifest.
    pub fn message(&self, fit: &FitReport) -> String {
        match self {
            Self::FitNotConverged(status) => format!(
                "the output-error fit did not converge: {status} after {} iterations (cost {:.6e}, gradient norm {:.3e})",
                fit.iteration_count(),
                fit.cost,
                fit.iterations.last().map_or(f64::NAN, |i| i.gradient_norm)
            ),
            Self::Unidentifiable {
                direction,
                condition_number,
            } => format!(
                "not identifiable from these signals: the Fisher information is singular along {} (condition number {condition_number:.3e}; the data fix only the combinations orthogonal to it; the reported values along it are the start's)",
                direction
                    .iter()
                    .map(|(p, w)| format!("{w:+.3} ln {}", p.symbol()))
                    .collect::<Vec<_>>()
                    .join(" ")
            ),
            Self::Confounded { a, b, correlation } => format!(
                "not identifiable from these signals: {} and {} are correlated at {correlation:+.5}; only a combination of them is determined",
                a.name(),
                b.name()
            ),
            Self::NearlyConfounded { a, b, correlation } => format!(
                "{} and {} are correlated at {correlation:+.4}: nearly not separable from these signals",
                a.name(),
                b.name()
            ),
            Self::ConvexStartFailed { round, reason } => format!(
                "the convex start failed in round {round} ({reason}); the fit starts from the values before it"
            ),
            Self::UncertaintyFailed(reason) => {
                format!("the intervals could not be computed: {reason}")
            }
            Self::StalledAtProfileMinimum { status, points } => format!(
                "the output-error fit stopped short of convergence ({status} after {} iterations, cost {:.6e}), but none of the {points} held fits of the misfit profiles about it is lower: the estimate is the profiles' minimum at their spacing",
                fit.iteration_count(),
                fit.cost
            ),
            Self::ModelInadequate {
                adequacy,
                fit_converged,
            } => format!(
                "{}{}",
                adequacy.inadequacy_message(),
                if *fit_converged {
                    String::new()
                } else {
                    format!(
                        "; the fit also stopped short of convergence ({} after {} iterations, cost {:.6e})",
                        fit.status,
                        fit.iteration_count(),
                        fit.cost
                    )
                }
            ),
        }
    }
}

/// What an estimation found.
#[derive(Debug, Clone)]
pub struct EstimationReport<P> {
    /// The estimates with intervals, in the order of the unknowns.
    pub estimates: Vec<ParameterEstimate<P>>,
    /// The output-error fit.
    pub fit: FitReport,
    /// The rounds of the convex start.
    pub convex_rounds: Vec<ConvexRound>,
    /// Covariances and identifiability (None if they could not be computed).
    pub uncertainty: Option<Uncertainty>,
    /// χ²/n and residual whiteness at the estimate (None if the residuals failed).
    pub adequacy: Option<Adequacy>,
    /// The label of the model-discrepancy reference, if one was used.
    pub discrepancy_reference: Option<String>,
    /// The predicted channels at the estimate (None if that solve failed).
    pub prediction: Option<Vec<Vec<f64>>>,
    /// Findings (failures and warnings).
    pub issues: Vec<EstimationIssue<P>>,
    /// Every forward solve of the estimation.
    pub counts: SolveCounts,
    /// Wall time [s].
    pub wall_seconds: f64,
}

impl<P: ModelParameter> EstimationReport<P> {
    /// Whether any issue is a failure.
    pub fn failed(&self) -> bool {
        self.issues.iter().any(|i| i.is_failure())
    }
}

/// Which estimates the data cannot identify: a parameter in an unidentifiable direction of the
/// Fisher information (singular), or a pair correlated beyond `correlation_limit`
/// (confounded); the issues say which.
fn identifiability<P: ModelParameter>(
    uncertainty: Option<&crate::inverse::uncertainty::Uncertainty>,
    unknowns: &[Unknown<P>],
    settings: &EstimationSettings,
    issues: &mut Vec<EstimationIssue<P>>,
) -> (Vec<bool>, Vec<bool>) {
    let p = unknowns.len();
    let mut singular = vec![false; p];
    let mut confounded = vec![false; p];
    if let Some(unc) = uncertainty {
        for dir in &unc.unidentifiable_directions {
            for (q, w) in dir.iter().enumerate() {
                if w.abs() > 0.05 {
                    singular[q] = true;
                }
            }
            issues.push(EstimationIssue::Unidentifiable {
                direction: unknowns
                    .iter()
                    .zip(dir)
                    .filter(|(_, w)| w.abs() > 0.05)
                    .map(|(u, w)| (u.parameter, *w))
                    .collect(),
                condition_number: unc.condition_number,
            });
        }
        for a in 0..p {
            for b in a + 1..p {
                let c = unc.correlation[a][b];
                let (pa, pb) = (unknowns[a].parameter, unknowns[b].parameter);
                if c.abs() > settings.correlation_limit {
                    confounded[a] = true;
                    confounded[b] = true;
                    issues.push(EstimationIssue::Confounded {
                        a: pa,
                        b: pb,
                        correlation: c,
                    });
                } else if c.abs() > settings.correlation_warning {
                    issues.push(EstimationIssue::NearlyConfounded {
                        a: pa,
                        b: pb,
                        correlation: c,
                    });
                }
            }
        }
    }
    (singular, confounded)
}

/// Runs the estimation (see the module docs). `reference` is the finer operator of the
/// model-discrepancy term (None: no such term).
pub fn estimate<O: ForwardOperator>(
    operator: &O,
    reference: Option<&O>,
    data: MeasuredData,
    unknowns: Vec<Unknown<O::Parameter>>,
    settings: &EstimationSettings,
) -> EstimationReport<O::Parameter> {
    crate::numerics::sequential_kernels();
    let started = std::time::Instant::now();
    let problem = OutputErrorProblem::new(operator.clone(), data, unknowns.clone());
    let mut issues = Vec::new();
    // 1. convex start, alternating with simulations at the current estimate
    let mut start: Vec<f64> = unknowns.iter().map(|u| u.initial).collect();
    let mut convex_rounds = Vec::new();
    for round in 0..settings.equation_error_rounds {
        let op = problem.operator.clone();
        let Some(outcome) = op.convex_start(&problem.data, &unknowns, &start) else {
            break;
        };
        match &outcome {
            Ok(c) => start = c.values.clone(),
            Err(e) => issues.push(EstimationIssue::ConvexStartFailed {
                round: round + 1,
                reason: e.to_string(),
            }),
        }
        convex_rounds.push(ConvexRound {
            values: start.clone(),
            outcome,
        });
    }
    let convex_start = start.clone();
    // 1b. a global start: the least misfit on a log grid of the box
    if settings.scan_points >= 2 && !unknowns.is_empty() && unknowns.len() <= 2 {
        start = scan_start(&problem, &unknowns, &start, settings.scan_points);
    }
    // 2. output-error fit, less damped from a convex start that succeeded (and was not
    // replaced by the scan's grid point)
    let mut fit_settings = settings.fit();
    if start == convex_start && convex_rounds.last().is_some_and(|r| r.outcome.is_ok()) {
        fit_settings.lm.initial_damping = settings.convex_start_damping;
    }
    let fit = fit_output_error(&problem, &start, &fit_settings);
    if !fit.status.is_converged() {
        issues.push(EstimationIssue::FitNotConverged(fit.status.clone()));
    }
    // 3. uncertainty
    let theta = problem.encode(&fit.estimate);
    let z = normal_quantile(settings.confidence_level);
    let p = unknowns.len();
    let mut uncertainty = None;
    let mut adequacy = None;
    let mut shift = vec![f64::NAN; p];
    match problem.residuals_and_jacobian(&theta) {
        Ok((r, jac)) => {
            let lengths = problem.data.channel_lengths();
            adequacy = Some(
                assess(&r, &lengths, settings.chi2_threshold)
                    .with_whiteness(settings.whiteness_p_min),
            );
            match gauss_newton_uncertainty(&r, &jac, &lengths, settings.eigenvalue_cut) {
                Ok(u) => uncertainty = Some(u),
                Err(e) => issues.push(EstimationIssue::UncertaintyFailed(e.to_string())),
            }
            match reference {
                Some(reference) => {
                    let r_ref = problem.with_operator(reference.clone()).residuals(&theta);
                    let delta: Vec<f64> = r_ref.iter().zip(&r).map(|(a, b)| a - b).collect();
                    if delta.iter().all(|d| d.is_finite()) {
                        match first_order_shift(&jac, &delta, settings.eigenvalue_cut) {
                            Ok(s) => shift = s,
                            Err(e) => {
                                issues.push(EstimationIssue::UncertaintyFailed(e.to_string()))
                            }
                        }
                    } else {
                        issues.push(EstimationIssue::UncertaintyFailed(format!(
                            "the model-discrepancy reference {} failed to solve",
                            reference.label()
                        )));
                    }
                }
                None => shift = vec![0.0; p],
            }
        }
        Err(e) => issues.push(EstimationIssue::UncertaintyFailed(e.to_string())),
    }
    // 4. adequacy: an inadequate model is the finding, not the optimizer's stop
    let factor = adequacy.as_ref().map_or(1.0, |a| a.interval_factor());
    if let Some(a) = adequacy.as_ref().filter(|a| !a.adequate()) {
        let fit_converged = fit.status.is_converged();
        issues.retain(|i| !matches!(i, EstimationIssue::FitNotConverged(_)));
        issues.push(EstimationIssue::ModelInadequate {
            adequacy: a.clone(),
            fit_converged,
        });
    }
    // 5. identifiability
    let (singular, confounded) =
        identifiability(uncertainty.as_ref(), &unknowns, settings, &mut issues);
    let estimates = unknowns
        .iter()
        .enumerate()
        .map(|(q, u)| {
            let e = fit.estimate[q];
            let (nominal, white, hac) = uncertainty
                .as_ref()
                .map_or((f64::NAN, f64::NAN, f64::NAN), |unc| {
                    (unc.nominal_std[q], unc.residual_std[q], unc.honest_std[q])
                });
            let parts = IntervalParts {
                nominal: e * nominal,
                residual_white: e * white,
                sandwich: e * hac,
                discrepancy: e * shift[q],
                consider: Vec::new(),
            };
            let mut interval =
                Interval::from_relative(e, &[factor * hac, factor * shift[q]], z, parts);
            if singular[q] {
                interval.std = f64::NAN;
                interval.low = f64::NAN;
                interval.high = f64::NAN;
            }
            ParameterEstimate {
                parameter: u.parameter,
                estimate: e,
                interval,
                initial: u.initial,
                convex_start: convex_start[q],
                identifiable: !(singular[q] || confounded[q]),
            }
        })
        .collect();
    let prediction = problem.predict(&fit.estimate).ok().map(|p| p.signals);
    EstimationReport {
        estimates,
        fit,
        convex_rounds,
        uncertainty,
        adequacy,
        discrepancy_reference: reference.map(|r| r.label()),
        prediction,
        issues,
        counts: problem.pipeline_counts(),
        wall_seconds: started.elapsed().as_secs_f64(),
    }
}

/// The least-misfit point of a log-spaced grid of `points` values per unknown (and `start`
/// itself); ½χ² of each point from a plain solve, a failed solve counting as +∞.
fn scan_start<O: ForwardOperator>(
    problem: &OutputErrorProblem<O>,
    unknowns: &[Unknown<O::Parameter>],
    start: &[f64],
    points: usize,
) -> Vec<f64> {
    let axis = |u: &Unknown<O::Parameter>| -> Vec<f64> {
        (0..points)
            .map(|k| {
                let w = k as f64 / (points - 1) as f64;
                (u.lower.ln() + w * (u.upper.ln() - u.lower.ln())).exp()
            })
            .collect()
    };
    let axes: Vec<Vec<f64>> = unknowns.iter().map(axis).collect();
    let mut candidates = vec![start.to_vec()];
    match axes.len() {
        1 => candidates.extend(axes[0].iter().map(|&a| vec![a])),
        _ => {
            for &a in &axes[0] {
                for &b in &axes[1] {
                    candidates.push(vec![a, b]);
                }
            }
        }
    }
    let cost = |p: &Vec<f64>| -> f64 {
        let r = problem.residuals(&problem.encode(p));
        let c = 0.5 * r.iter().map(|x| x * x).sum::<f64>();
        if c.is_finite() {
            c
        } else {
            f64::INFINITY
        }
    };
    candidates
        .into_iter()
        .map(|p| (cost(&p), p))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, p)| p)
        .unwrap_or_else(|| start.to_vec())
}
