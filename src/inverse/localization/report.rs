//! What a localization reports: every stage's result, the reported contacts with their
//! intervals, the detection test, typed issues, work and timing.

use crate::forward::{ModelParameter, Unknown};
use crate::inverse::estimation::Interval;
use crate::inverse::fit::{FitReport, FitStatus};
use crate::inverse::problem::SolveCounts;

use super::screening::Screening;

/// One calibrated value.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibratedValue<P> {
    /// Which parameter.
    pub parameter: P,
    /// Fitted value [SI].
    pub value: f64,
    /// Standard deviation [SI] (HAC ⊕ model discrepancy).
    pub std: f64,
    /// Whether the localization holds it.
    pub held: bool,
}

/// The calibration on the contact-free run.
#[derive(Debug, Clone)]
pub struct CalibrationReport<P> {
    /// The fit.
    pub fit: FitReport,
    /// Every nuisance unknown.
    pub values: Vec<CalibratedValue<P>>,
}

/// A fit with x_c held at a shortlisted candidate.
#[derive(Debug, Clone)]
pub struct HeldFit {
    /// x_c [m].
    pub position_m: f64,
    /// Start level [N·m].
    pub start_level_n_m: f64,
    /// The fit (level, then the nuisance).
    pub fit: FitReport,
    /// Whether it went on to the free refinement.
    pub refined: bool,
}

/// A free refinement of (x_c, T_c0, nuisance).
#[derive(Debug, Clone)]
pub struct Refinement<P> {
    /// Start position [m].
    pub start_position_m: f64,
    /// Start level [N·m].
    pub start_level_n_m: f64,
    /// The unknowns (x_c, T_c0, then the nuisance) with their starts.
    pub unknowns: Vec<Unknown<P>>,
    /// The fit.
    pub fit: FitReport,
}

impl<P: Copy> Refinement<P> {
    /// The unknowns with the fit's estimate as their starts.
    pub fn unknowns_at_estimate(&self) -> Vec<Unknown<P>> {
        self.unknowns
            .iter()
            .zip(&self.fit.estimate)
            .map(|(u, v)| Unknown { initial: *v, ..*u })
            .collect()
    }
}

/// One point of the misfit profile.
#[derive(Debug, Clone)]
pub struct ProfilePoint {
    /// x_c [m].
    pub position_m: f64,
    /// The fit with x_c held there.
    pub fit: FitReport,
}

/// The likelihood-ratio test against the contact-free fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// ½χ² of the contact-free fit.
    pub no_contact_cost: f64,
    /// ½χ² of the best contact.
    pub best_cost: f64,
    /// Residual variance s² = max(2·best/m, 1) the statistic is scaled by.
    pub residual_variance: f64,
    /// 2 (no_contact − best) / s².
    pub statistic: f64,
    /// The χ²(2) quantile it is compared with.
    pub threshold: f64,
    /// Whether a contact is detected.
    pub detected: bool,
}

/// A reported contact (one per distinct minimum within the misfit margin of the best).
#[derive(Debug, Clone, PartialEq)]
pub struct ContactEstimate {
    /// 1 = best.
    pub rank: usize,
    /// x_c [m] with its interval.
    pub position_m: f64,
    /// Interval of x_c.
    pub position: Interval,
    /// T_c0 [N·m].
    pub level_n_m: f64,
    /// Interval of T_c0.
    pub level: Interval,
    /// ½χ² at this minimum.
    pub misfit: f64,
    /// Index into the report's refinements.
    pub refinement: usize,
    /// The nuisance estimated with it, in the order of the report's `nuisance`.
    pub nuisance: Vec<NuisanceEstimate>,
}

/// A nuisance parameter as estimated with a contact, with its interval (the contact's parts).
#[derive(Debug, Clone, PartialEq)]
pub struct NuisanceEstimate {
    /// The value [SI].
    pub value: f64,
    /// Its interval.
    pub interval: Interval,
}

/// The stage name of a contact's interval in [`LocalizationIssue::StageFailed`].
pub const CONTACT_INTERVAL: &str = "contact interval";

/// Something the localization found that the caller must know about.
#[derive(Debug, Clone, PartialEq)]
pub enum LocalizationIssue {
    /// The refinement of the best contact did not converge (a failure).
    BestNotConverged {
        /// Its status.
        status: FitStatus,
        /// x_c [m].
        position_m: f64,
        /// T_c0 [N·m].
        level_n_m: f64,
        /// ½χ².
        cost: f64,
        /// Iterations.
        iterations: usize,
    },
    /// The refinement of the best contact did not converge, but no point of the dense profile
    /// about it is lower: x_c is the profile's minimum at its spacing, and the position
    /// interval is the profile's (warning).
    DenseProfileMinimum {
        /// The refinement's status.
        status: FitStatus,
        /// x_c [m].
        position_m: f64,
        /// The dense profile's spacing [m].
        spacing_m: f64,
        /// Its points.
        points: usize,
    },
    /// A second position explains the data within the misfit margin (warning).
    Ambiguous {
        /// x_c [m] of the other minimum.
        position_m: f64,
        /// Its ½χ².
        cost: f64,
        /// The best ½χ².
        best_cost: f64,
    },
    /// The reported model (the best contact, or the contact-free fit) does not explain the
    /// data: χ²/n above the threshold; every interval widened by √(χ²/n).
    ModelInadequate(crate::inverse::adequacy::Adequacy),
    /// A stage could not be computed (a failure): the contact-free fit, the screening, the
    /// calibration, an interval.
    StageFailed {
        /// Which stage.
        stage: &'static str,
        /// Why.
        reason: String,
    },
    /// The convex screening program failed; the shortlist comes from the linear profile alone
    /// (warning).
    ScreeningProgramFailed(String),
    /// Sequential detection: one contact more than the reported `contacts` passes the
    /// likelihood-ratio test, but could not be accepted (its fit failed, or it lies within the
    /// separation of another): the reported count does not explain the data, and neither the
    /// count nor the positions can be trusted (reported as model inadequate).
    CountUndecided {
        /// The contacts reported.
        contacts: usize,
        /// The test statistic of one more.
        statistic: f64,
        /// Its threshold.
        threshold: f64,
        /// Why it was not accepted.
        reason: String,
    },
}

impl LocalizationIssue {
    /// Whether the issue is about the one-contact answer (its convergence, its interval, a
    /// second minimum, its adequacy) rather than the stages before it: sequential detection
    /// goes on past it, and an answer of several contacts replaces it.
    pub fn is_about_one_contact(&self) -> bool {
        match self {
            Self::BestNotConverged { .. }
            | Self::DenseProfileMinimum { .. }
            | Self::Ambiguous { .. }
            | Self::ModelInadequate(_) => true,
            Self::StageFailed { stage, .. } => *stage == CONTACT_INTERVAL,
            _ => false,
        }
    }

    /// Whether the run must be marked failed.
    pub fn is_failure(&self) -> bool {
        matches!(
            self,
            Self::BestNotConverged { .. } | Self::StageFailed { .. }
        )
    }

    /// The sentence for the manifest.
    pub fn message(&self) -> String {
        match self {
            Self::BestNotConverged {
                status,
                position_m,
                level_n_m,
                cost,
                iterations,
            } => format!(
                "the refinement of the best contact did not converge: {status} after {iterations} iterations (x_c = {position_m:.4} m, T_c0 = {level_n_m:.4} N m, cost {cost:.1})"
            ),
            Self::DenseProfileMinimum {
                status,
                position_m,
                spacing_m,
                points,
            } => format!(
                "the refinement of the best contact did not converge ({status}), but none of the {points} held fits of the dense profile about it is lower: x_c = {position_m:.4} m is the profile's minimum at its spacing of {spacing_m:.4} m, and its interval is the profile's"
            ),
            Self::Ambiguous {
                position_m,
                cost,
                best_cost,
            } => format!(
                "ambiguous: a second position x_c = {position_m:.3} m explains the data within the misfit margin (cost {cost:.1} vs best {best_cost:.1})"
            ),
            Self::StageFailed { stage, reason } => format!("{stage} failed: {reason}"),
            Self::ModelInadequate(a) => a.inadequacy_message(),
            Self::CountUndecided {
                contacts,
                statistic,
                threshold,
                reason,
            } => format!(
                "count undecided: one contact more than the {contacts} reported passes the likelihood-ratio test (statistic {statistic:.1} against {threshold:.2}) but was not accepted ({reason}); the {contacts}-contact answer does not explain the data, and its count and positions are doubtful"
            ),
            Self::ScreeningProgramFailed(r) => format!(
                "the convex screening program failed ({r}); the shortlist comes from the linearized profile"
            ),
        }
    }
}

/// Wall time per stage [s].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageSeconds {
    /// Calibration and contact-free fit.
    pub null: f64,
    /// Convex screening.
    pub screening: f64,
    /// Held and free refinements.
    pub refinement: f64,
    /// Misfit profile, restarts and the dense profile (and the retry beside the profile).
    pub profile: f64,
    /// Of `profile`: the wall time of the retry at tighter tolerances that ran beside the
    /// misfit profile, with its interval's solves (0 without one).
    pub retry_beside_profile: f64,
    /// Detection and intervals.
    pub uncertainty: f64,
}

impl StageSeconds {
    /// The whole localization [s].
    pub fn total(&self) -> f64 {
        self.null + self.screening + self.refinement + self.profile + self.uncertainty
    }
}

/// The retry of a best refinement that stopped short of convergence, at tighter tolerances
/// (`LocalizationSettings::stalled_rtol_factor`).
#[derive(Debug, Clone, PartialEq)]
pub struct ToleranceRetry {
    /// The operator's relative tolerance before and after.
    pub rtol: [f64; 2],
    /// How the stopped refinement had ended.
    pub stalled_status: FitStatus,
    /// Its x_c [m] and ½χ² (at the looser tolerance).
    pub stalled_position_m: f64,
    /// See `stalled_position_m`.
    pub stalled_cost: f64,
    /// Whether the retry replaced it (it converged, or ended lower); the rest of the run then
    /// uses the tighter tolerances.
    pub accepted: bool,
}

/// What a localization found.
#[derive(Debug, Clone)]
pub struct LocalizationReport<P> {
    /// The calibration, if one was run.
    pub calibration: Option<CalibrationReport<P>>,
    /// The nuisance unknowns of the localization (after the calibration), with the
    /// contact-free fit's values as their starts.
    pub nuisance: Vec<Unknown<P>>,
    /// The contact-free fit (None without nuisance unknowns).
    pub null_fit: Option<FitReport>,
    /// ½χ² of the contact-free fit.
    pub no_contact_cost: f64,
    /// The screening (None if it failed).
    pub screening: Option<Screening>,
    /// Indices of the shortlisted candidates.
    pub shortlist: Vec<usize>,
    /// The held fits.
    pub held: Vec<HeldFit>,
    /// The free refinements, best (lowest cost) first.
    pub refinements: Vec<Refinement<P>>,
    /// The misfit profile.
    pub profile: Vec<ProfilePoint>,
    /// The dense profile about the best refinement (empty unless `zoom_points` > 0).
    pub zoom: Vec<ProfilePoint>,
    /// Positions the profile restarted the refinement from [m].
    pub restarts_m: Vec<f64>,
    /// The residual variance ratio of the best refinement that widened the held fits to every
    /// screening candidate (lack of fit), if it did.
    pub widened_at_variance: Option<f64>,
    /// The retry at tighter tolerances, if the best refinement stopped short of convergence.
    pub tolerance_retry: Option<ToleranceRetry>,
    /// The detection test (None if there was no refinement).
    pub detection: Option<Detection>,
    /// The reported contacts, best first (empty: no contact detected).
    pub contacts: Vec<ContactEstimate>,
    /// The interval parts of each reported contact, in words.
    pub interval_notes: Vec<String>,
    /// Predicted channels of the best contact (None without one).
    pub best_prediction: Option<Vec<Vec<f64>>>,
    /// Predicted channels of the contact-free fit.
    pub null_prediction: Option<Vec<Vec<f64>>>,
    /// Findings.
    pub issues: Vec<LocalizationIssue>,
    /// χ²/n and whiteness of the reported model (the best contact, else the contact-free fit).
    pub adequacy: Option<crate::inverse::adequacy::Adequacy>,
    /// Every forward solve.
    pub counts: SolveCounts,
    /// Wall time per stage.
    pub seconds: StageSeconds,
    /// The shaft length [m].
    pub length_m: f64,
}

impl<P: ModelParameter> LocalizationReport<P> {
    /// Whether any issue is a failure.
    pub fn failed(&self) -> bool {
        self.issues.iter().any(|i| i.is_failure())
    }

    /// The best contact, if one is reported.
    pub fn best(&self) -> Option<&ContactEstimate> {
        self.contacts.first()
    }
}
