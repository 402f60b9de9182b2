//! The knobs of the localization, every one with its documented default (the `[localization]`
//! section of a study; the resolved values go into the run manifest).

use serde::{Deserialize, Serialize};

use crate::inverse::estimation::{check_open_unit, default_confidence, default_eigenvalue_cut};
use crate::inverse::fit::{default_noise_floor_gain, FitSettings, FitStatus, StopCause};
use crate::numerics::lm::{LmExit, LmSettings};

/// How the candidates are screened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScreeningMode {
    /// The convex program on the model linearized about the contact-free run
    /// ([`super::screening`]); its shortlist gets held fits (widened to every candidate on lack
    /// of fit).
    #[default]
    Linearized,
    /// A held fit (x_c fixed; level and nuisance fitted from the middle of the start-level
    /// range) at every candidate: the misfit profile on the candidate grid, no linearization.
    /// For a contact far outside the linear range about the contact-free run (a field tight
    /// spot that stops the string: the linearized shortlist lands on the range's ends), it is
    /// what the lack-of-fit widening does anyway, without the wasted shortlist first; it is
    /// also the coarse misfit profile (no separate `profile_points` stage).
    HeldFits,
}

/// When the dense profile about the best refinement is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ZoomWhen {
    /// After every localization that found a contact candidate.
    #[default]
    Always,
    /// Only when the best refinement was not stopped by the gain test (the full Gauss–Newton
    /// step would gain less than `noise_floor_gain`): a refinement that stopped because no
    /// damped step decreased the cost, because the decrease stalled or at the iteration limit
    /// may sit on a kink of a rough misfit (on the bench, at its start candidate), while one
    /// the gain test stopped sits at a smooth minimum, where the dense profile only costs time
    /// (most of all next to J2, where the contact node chatters) and its spacing widens an
    /// interval the curvature already gives (docs/inverse-problems.md).
    Stalled,
    /// When the best refinement's Gauss–Newton σ(x_c) (the sandwich of its interval) is at
    /// least a quarter of the dense profile's spacing, so the profile can resolve the
    /// interval, however the refinement stopped: one the gain test stopped can still sit in a
    /// local minimum of a misfit that is rough on the model's element scale (on the bench, a
    /// start candidate a few % of l from a contact whose σ_CRB is centimetres), while next to
    /// J2 (σ ≈ 1 mm) the curvature is the interval, and the dense profile there only costs the
    /// time of the chattering contact node (docs/inverse-problems.md).
    Resolvable,
}

/// How far the dense profile extends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ZoomExtent {
    /// Every point of the window ±`zoom_half_width`·l (all fits in parallel): sees a lower
    /// minimum behind a rise, as a field string's misfit that is rough node by node has.
    #[default]
    Window,
    /// Outwards from the estimate one spacing per round on both sides, each side stopping at
    /// the first point past the χ²₁ threshold that does not descend (or at the window's edge):
    /// the same interval where the profile rises beyond it, in fewer fits where the interval
    /// is narrow against the window (bench, contact at 1.22 m, 0.022 N·m: 2 fits instead of 9).
    Threshold,
}

impl ZoomWhen {
    /// Whether a best refinement that ended with `status` and has the Gauss–Newton position
    /// σ `position_std_m` (None: unknown) gets a dense profile of spacing `spacing_m`.
    pub fn wants_zoom(
        self,
        status: &FitStatus,
        position_std_m: Option<f64>,
        spacing_m: f64,
    ) -> bool {
        match self {
            Self::Always => true,
            Self::Resolvable => position_std_m.is_none_or(|s| !(s < 0.25 * spacing_m)),
            Self::Stalled => !matches!(
                status,
                FitStatus::Converged(LmExit::GainBelowTolerance { .. } | LmExit::CostTolerance)
                    | FitStatus::NoiseFloor {
                        stopped_by: StopCause::GainTest,
                        ..
                    }
            ),
        }
    }
}

/// Settings of [`super::localize`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LocalizationSettings {
    /// Candidate positions of the screening, evenly spaced over the searched range.
    #[serde(default = "default_candidates")]
    pub candidates: usize,
    /// How the candidates are screened.
    #[serde(default)]
    pub screening: ScreeningMode,
    /// Searched range as fractions of the shaft length.
    #[serde(default = "default_range")]
    pub range: [f64; 2],
    /// Shortlisted screening minima refined (the best candidate of each shaft segment is
    /// always refined too); with held-fit screening, free refinements from at most this many
    /// of the held fits that pass `keep_fraction`, best first.
    #[serde(default = "default_shortlist")]
    pub shortlist: usize,
    /// Upper bound of the contact level [N·m].
    #[serde(default = "default_level_max")]
    pub level_max_n_m: f64,
    /// Lower bound of the contact level [N·m] (> 0: the fits work in ln T_c0).
    #[serde(default = "default_level_min")]
    pub level_min_n_m: f64,
    /// Start level of a refinement: the candidate's linearized level, clamped to
    /// [`start_level_min_n_m`, `start_level_max_fraction` · `level_max_n_m`] (the linearization
    /// about the contact-free run overstates it where the contact makes the rotors stick).
    #[serde(default = "default_start_level_min")]
    pub start_level_min_n_m: f64,
    /// See `start_level_min_n_m`.
    #[serde(default = "default_start_level_max_fraction")]
    pub start_level_max_fraction: f64,
    /// Rounds of the operator's convex start before the contact-free fits (the calibration,
    /// or the null fit without one); 0: from the initial values.
    #[serde(default = "default_convex_rounds")]
    pub convex_rounds: usize,
    /// Levenberg–Marquardt steps of the calibration on the contact-free run.
    #[serde(default = "default_calibration_iterations")]
    pub calibration_iterations: u64,
    /// Levenberg–Marquardt steps of the contact-free fit (the null hypothesis).
    #[serde(default = "default_null_iterations")]
    pub null_iterations: u64,
    /// Steps of each refinement with x_c held at its start (level and nuisance free).
    #[serde(default = "default_held_iterations")]
    pub held_iterations: u64,
    /// Held fits that come within this fraction of the best held fit's gain over the
    /// contact-free fit go on to the free refinement.
    #[serde(default = "default_keep_fraction")]
    pub keep_fraction: f64,
    /// Lack of fit: when the best refinement's residual variance 2·½χ²/m exceeds this ratio
    /// to the noise (1 at the noise floor), the held fits are widened to every screening
    /// candidate not yet tried. Measured on the Monte Carlo: correct minima 1.00–1.04, the
    /// wrong valleys a shortlist from the linearized screening led into 2.2–2.4.
    #[serde(default = "default_lack_of_fit_ratio")]
    pub lack_of_fit_ratio: f64,
    /// χ²/n of the reported model above this: model inadequate (its own status), every
    /// interval widened by √(χ²/n).
    #[serde(default = "default_chi2_threshold")]
    pub chi2_threshold: f64,
    /// A channel's residuals with a Ljung–Box p-value below this: model inadequate too, even
    /// at χ²/n within the threshold (0: not tested). White-noise records only: a record whose
    /// noise is coloured fails it with any model.
    #[serde(default = "default_whiteness_p_min")]
    pub whiteness_p_min: f64,
    /// Steps of each refinement with everything free.
    #[serde(default = "default_free_iterations")]
    pub free_iterations: u64,
    /// Steps of the joint refit of every contact in sequential detection (at least
    /// `free_iterations`): it may start from the screening's clusters, farther from its
    /// minimum than a refinement from a held fit.
    #[serde(default = "default_joint_iterations")]
    pub joint_iterations: u64,
    /// Points of the misfit profile over x_c (each a fit with x_c held).
    #[serde(default = "default_profile_points")]
    pub profile_points: usize,
    /// Levenberg–Marquardt steps (level and nuisance refitted) at each profile point.
    #[serde(default = "default_profile_iterations")]
    pub profile_iterations: u64,
    /// Points of the dense misfit profile about the best refinement (0: none), each a fit with
    /// x_c held over [x̂ − `zoom_half_width`·l, x̂ + `zoom_half_width`·l]. For a misfit that is
    /// rough over x_c on the model's element scale (a field string's breakaway front moves
    /// node by node), where the free refinement stalls between kinks: its lowest converged
    /// point below the best refinement becomes the estimate, and the position interval is the
    /// profile-likelihood set {x : 2(P(x) − P_min)/s² ≤ χ²₁(confidence)} widened by one spacing,
    /// its ends moved out by the model discrepancy and consider terms.
    #[serde(default)]
    pub zoom_points: usize,
    /// When the dense profile is computed.
    #[serde(default)]
    pub zoom_when: ZoomWhen,
    /// How far it extends.
    #[serde(default)]
    pub zoom_extent: ZoomExtent,
    /// Half width of the dense profile as a fraction of the shaft length.
    #[serde(default = "default_zoom_half_width")]
    pub zoom_half_width: f64,
    /// Levenberg–Marquardt steps (level and nuisance refitted) at each dense-profile point.
    #[serde(default = "default_zoom_iterations")]
    pub zoom_iterations: u64,
    /// A best refinement that stops short of convergence (not at the noise floor) is refined
    /// once more from where it stopped, with the operator's tolerances (relative and absolute)
    /// scaled by this factor, and the rest of the run (dense profile, intervals, the finer
    /// reference) keeps them; 1: no retry. The misfit of a contact whose node chatters between
    /// stick and slip is rough at the estimator's tolerance, and the roughness, not the data,
    /// stops the fit; at a tolerance a hundred times tighter the gain test stops it instead
    /// (docs/inverse-problems.md).
    #[serde(default = "default_stalled_rtol_factor")]
    pub stalled_rtol_factor: f64,
    /// Local minima within this much of the best (½χ², residual variance scaled) are reported
    /// as alternative positions; a profile point this far below the best refinement restarts it.
    #[serde(default = "default_margin")]
    pub misfit_margin: f64,
    /// Minima closer than this fraction of the shaft length are one minimum.
    #[serde(default = "default_separation")]
    pub minima_separation: f64,
    /// False-alarm probability of the likelihood-ratio test against the contact-free fit
    /// (χ²(2) quantile: 13.8 at 0.001).
    #[serde(default = "default_false_alarm")]
    pub false_alarm_probability: f64,
    /// Confidence level of the intervals.
    #[serde(default = "default_confidence")]
    pub confidence_level: f64,
    /// The Levenberg–Marquardt solver of every fit.
    #[serde(default)]
    pub lm: LmSettings,
    /// Predicted Gauss–Newton gain in ½χ² below which a stopped fit is at the noise floor.
    #[serde(default = "default_noise_floor_gain")]
    pub noise_floor_gain: f64,
    /// Eigenvalue cut of the pseudo-inverses of the intervals (fraction of the largest).
    #[serde(default = "default_eigenvalue_cut")]
    pub eigenvalue_cut: f64,
    /// The most contacts sequential detection reports ([`super::several`]); 1: one contact,
    /// as a single localization.
    #[serde(default = "default_max_contacts")]
    pub max_contacts: usize,
    /// A further contact closer than this fraction of the length to a found one is not new.
    #[serde(default = "default_contact_separation")]
    pub contact_separation: f64,
    /// How far (fraction of the length) a found contact may move when it is refitted with the
    /// next one (1: anywhere; a first contact fitted to two is a compromise between them and
    /// must be free to move to one of them).
    #[serde(default = "default_refit_window")]
    pub refit_window: f64,
    /// Rounds of restarts of a joint fit of several contacts that does not explain the data:
    /// each contact's coarse misfit profile over the candidates (the others refitted), and a
    /// joint refit from its lowest point where that is more than the misfit margin below
    /// ([`super::several`]; 0: none).
    #[serde(default = "default_joint_restarts")]
    pub joint_restarts: usize,
    /// In a search for one more contact, the misfit profile (stage 4) is skipped where the best
    /// refinement's detection statistic is below this fraction of the threshold: the screening
    /// has covered the length, and the profile's restarts look for a lower minimum of a
    /// contact already detected (0: never skipped).
    #[serde(default = "default_further_profile_floor")]
    pub further_profile_floor: f64,
    /// In a search for one more contact, the step budget of each forward solve: a solve whose
    /// contacts chatter (stick-slip of a carried contact at a wrong level) fails at it and the
    /// search goes on without that candidate, instead of integrating to the operator's limit.
    #[serde(default = "default_further_max_steps")]
    pub further_max_steps: usize,
    /// With a generated truth and several contacts, the step budget of the truth's sensitivity
    /// solve for the joint Cramér–Rao bound at the truth: a truth whose contact chatters
    /// between stick and slip needs millions, and the bound is then taken on the estimator's
    /// model at the truth instead (the `contacts` table's `truth_crb_model` says which).
    #[serde(default = "default_truth_bound_max_steps")]
    pub truth_bound_max_steps: usize,
    /// The floor this run applies (set by sequential detection for its searches; 0 in a
    /// single localization).
    #[serde(skip)]
    pub profile_floor: f64,
    /// Report the contacts without intervals (set by sequential detection for its searches:
    /// the joint fit of every contact gives the intervals, and a search's own would be
    /// thrown away).
    #[serde(skip)]
    pub point_estimates_only: bool,
}

fn default_further_profile_floor() -> f64 {
    0.5
}

fn default_further_max_steps() -> usize {
    50_000
}

fn default_truth_bound_max_steps() -> usize {
    300_000
}

fn default_max_contacts() -> usize {
    1
}
fn default_contact_separation() -> f64 {
    0.05
}
fn default_refit_window() -> f64 {
    1.0
}
fn default_joint_restarts() -> usize {
    2
}

fn default_candidates() -> usize {
    24
}
fn default_range() -> [f64; 2] {
    [0.03, 0.97]
}
fn default_shortlist() -> usize {
    3
}
fn default_level_max() -> f64 {
    0.5
}
fn default_level_min() -> f64 {
    1e-5
}
fn default_start_level_min() -> f64 {
    2e-3
}
fn default_start_level_max_fraction() -> f64 {
    0.2
}
fn default_convex_rounds() -> usize {
    2
}
fn default_calibration_iterations() -> u64 {
    30
}
fn default_null_iterations() -> u64 {
    15
}
fn default_held_iterations() -> u64 {
    4
}
fn default_keep_fraction() -> f64 {
    0.1
}
fn default_chi2_threshold() -> f64 {
    crate::inverse::adequacy::DEFAULT_CHI2_THRESHOLD
}
fn default_whiteness_p_min() -> f64 {
    1e-6
}
fn default_lack_of_fit_ratio() -> f64 {
    1.2
}
fn default_free_iterations() -> u64 {
    12
}
fn default_joint_iterations() -> u64 {
    20
}
fn default_profile_points() -> usize {
    12
}
fn default_profile_iterations() -> u64 {
    2
}
fn default_zoom_half_width() -> f64 {
    0.02
}
fn default_zoom_iterations() -> u64 {
    4
}
fn default_stalled_rtol_factor() -> f64 {
    0.01
}
fn default_margin() -> f64 {
    10.0
}
fn default_separation() -> f64 {
    0.02
}
fn default_false_alarm() -> f64 {
    1e-3
}

impl Default for LocalizationSettings {
    fn default() -> Self {
        Self {
            candidates: default_candidates(),
            screening: ScreeningMode::default(),
            range: default_range(),
            shortlist: default_shortlist(),
            level_max_n_m: default_level_max(),
            level_min_n_m: default_level_min(),
            start_level_min_n_m: default_start_level_min(),
            start_level_max_fraction: default_start_level_max_fraction(),
            convex_rounds: default_convex_rounds(),
            calibration_iterations: default_calibration_iterations(),
            null_iterations: default_null_iterations(),
            held_iterations: default_held_iterations(),
            keep_fraction: default_keep_fraction(),
            lack_of_fit_ratio: default_lack_of_fit_ratio(),
            chi2_threshold: default_chi2_threshold(),
            whiteness_p_min: default_whiteness_p_min(),
            free_iterations: default_free_iterations(),
            joint_iterations: default_joint_iterations(),
            profile_points: default_profile_points(),
            profile_iterations: default_profile_iterations(),
            zoom_points: 0,
            zoom_when: ZoomWhen::default(),
            zoom_extent: ZoomExtent::default(),
            zoom_half_width: default_zoom_half_width(),
            zoom_iterations: default_zoom_iterations(),
            stalled_rtol_factor: default_stalled_rtol_factor(),
            misfit_margin: default_margin(),
            minima_separation: default_separation(),
            false_alarm_probability: default_false_alarm(),
            confidence_level: default_confidence(),
            lm: LmSettings::default(),
            noise_floor_gain: default_noise_floor_gain(),
            eigenvalue_cut: default_eigenvalue_cut(),
            max_contacts: default_max_contacts(),
            contact_separation: default_contact_separation(),
            refit_window: default_refit_window(),
            joint_restarts: default_joint_restarts(),
            further_profile_floor: default_further_profile_floor(),
            further_max_steps: default_further_max_steps(),
            truth_bound_max_steps: default_truth_bound_max_steps(),
            profile_floor: 0.0,
            point_estimates_only: false,
        }
    }
}

impl LocalizationSettings {
    /// Checks the values; the reason names the field (relative to the section).
    pub fn validate(&self) -> Result<(), (String, String)> {
        let err = |k: &str, r: &str| Err((k.to_string(), r.to_string()));
        if !(4..=200).contains(&self.candidates) {
            return err("candidates", "must lie in 4..=200");
        }
        if !(1..=4).contains(&self.max_contacts) {
            return err("max_contacts", "must lie in 1..=4");
        }
        if !(self.whiteness_p_min >= 0.0 && self.whiteness_p_min < 0.5) {
            return err(
                "whiteness_p_min",
                "must lie in [0, 0.5) (a Ljung-Box p-value; 0: not tested)",
            );
        }
        if !(self.contact_separation > 0.0 && self.contact_separation < 0.5) {
            return err(
                "contact_separation",
                "must lie in (0, 0.5) (a fraction of the length)",
            );
        }
        if !(self.refit_window > 0.0 && self.refit_window <= 1.0) {
            return err(
                "refit_window",
                "must lie in (0, 1] (a fraction of the length)",
            );
        }
        if self.joint_restarts > 5 {
            return err("joint_restarts", "must lie in 0..=5");
        }
        if !(0.0..=1.0).contains(&self.further_profile_floor) {
            return err(
                "further_profile_floor",
                "must lie in [0, 1] (a fraction of the detection threshold)",
            );
        }
        if !(1_000..=100_000_000).contains(&self.further_max_steps) {
            return err("further_max_steps", "must lie in 1000..=100000000");
        }
        if !(100..=100_000_000).contains(&self.truth_bound_max_steps) {
            return err("truth_bound_max_steps", "must lie in 100..=100000000");
        }
        if !(self.range[0] > 0.0 && self.range[0] < self.range[1] && self.range[1] < 1.0) {
            return err("range", "need 0 < range[0] < range[1] < 1 (fractions of l)");
        }
        if !(1..=10).contains(&self.shortlist) {
            return err("shortlist", "must lie in 1..=10");
        }
        if !(self.level_max_n_m.is_finite() && self.level_max_n_m > 0.0) {
            return err("level_max_n_m", "must be finite and > 0");
        }
        if !(self.level_min_n_m > 0.0 && self.level_min_n_m < self.level_max_n_m) {
            return err("level_min_n_m", "must lie in (0, level_max_n_m)");
        }
        if !(self.start_level_min_n_m >= self.level_min_n_m
            && self.start_level_min_n_m < self.level_max_n_m)
        {
            return err(
                "start_level_min_n_m",
                "must lie in [level_min_n_m, level_max_n_m)",
            );
        }
        if !(self.start_level_max_fraction > 0.0 && self.start_level_max_fraction <= 1.0) {
            return err("start_level_max_fraction", "must lie in (0, 1]");
        }
        if self.convex_rounds > 20 {
            return err("convex_rounds", "must lie in 0..=20");
        }
        if !(2..=200).contains(&self.profile_points) {
            return err("profile_points", "must lie in 2..=200");
        }
        if self.zoom_points != 0 && !(3..=400).contains(&self.zoom_points) {
            return err(
                "zoom_points",
                "must be 0 (no dense profile) or lie in 3..=400",
            );
        }
        if !(self.zoom_half_width > 0.0 && self.zoom_half_width <= 0.5) {
            return err("zoom_half_width", "must lie in (0, 0.5] (a fraction of l)");
        }
        for (k, v) in [
            ("calibration_iterations", self.calibration_iterations),
            ("null_iterations", self.null_iterations),
            ("held_iterations", self.held_iterations),
            ("free_iterations", self.free_iterations),
            ("joint_iterations", self.joint_iterations),
            ("profile_iterations", self.profile_iterations),
            ("zoom_iterations", self.zoom_iterations),
        ] {
            if !(1..=1000).contains(&v) {
                return err(k, "must lie in 1..=1000");
            }
        }
        if !(self.stalled_rtol_factor >= 1e-4 && self.stalled_rtol_factor <= 1.0) {
            return err(
                "stalled_rtol_factor",
                "must lie in [1e-4, 1] (1: no retry at tighter tolerances)",
            );
        }
        if !(self.misfit_margin.is_finite() && self.misfit_margin >= 0.0) {
            return err("misfit_margin", "must be finite and >= 0");
        }
        if !(self.keep_fraction.is_finite() && self.keep_fraction >= 0.0) {
            return err("keep_fraction", "must be finite and >= 0");
        }
        if !(self.lack_of_fit_ratio.is_finite() && self.lack_of_fit_ratio > 1.0) {
            return err(
                "lack_of_fit_ratio",
                "must be finite and > 1 (1 is the noise floor)",
            );
        }
        if !(self.minima_separation > 0.0 && self.minima_separation < 1.0) {
            return err("minima_separation", "must lie in (0, 1)");
        }
        check_open_unit("false_alarm_probability", self.false_alarm_probability)?;
        check_open_unit("confidence_level", self.confidence_level)?;
        check_open_unit("eigenvalue_cut", self.eigenvalue_cut)?;
        if !(self.noise_floor_gain.is_finite() && self.noise_floor_gain > 0.0) {
            return err("noise_floor_gain", "must be finite and > 0");
        }
        self.lm.validate().map_err(|(k, r)| (format!("lm.{k}"), r))
    }

    /// A fit of `iterations` steps with these solver settings.
    pub fn fit(&self, iterations: u64) -> FitSettings {
        FitSettings {
            max_iterations: iterations,
            lm: self.lm,
            noise_floor_gain: self.noise_floor_gain,
        }
    }

    /// The spacing [m] of the dense profile on a shaft of `length_m`.
    pub fn zoom_spacing_m(&self, length_m: f64) -> f64 {
        2.0 * self.zoom_half_width * length_m / (self.zoom_points.max(2) - 1) as f64
    }

    /// The χ²(1) quantile at the confidence level: the profile-likelihood threshold of the
    /// dense profile's interval (and of its walk).
    pub fn profile_threshold(&self) -> f64 {
        use statrs::distribution::{ChiSquared, ContinuousCDF};
        ChiSquared::new(1.0)
            .map(|d| d.inverse_cdf(self.confidence_level))
            .unwrap_or(f64::NAN)
    }

    /// The χ²(2) quantile of the detection test.
    pub fn detection_threshold(&self) -> f64 {
        use statrs::distribution::{ChiSquared, ContinuousCDF};
        ChiSquared::new(2.0)
            .map(|d| d.inverse_cdf(1.0 - self.false_alarm_probability))
            .unwrap_or(f64::NAN)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stalled_zoom_skips_only_fits_the_gain_test_stopped() {
        let gain_test = FitStatus::NoiseFloor {
            predicted_gain: 1e-3,
            stopped_by: StopCause::GainTest,
        };
        let own_gain = FitStatus::Converged(LmExit::GainBelowTolerance {
            predicted_gain: 1e-3,
        });
        let at_candidate = FitStatus::Converged(LmExit::NoDecrease {
            optimality: 1e-7,
            at_minimum: true,
        });
        let stalled = FitStatus::NoiseFloor {
            predicted_gain: 1e-3,
            stopped_by: StopCause::Stalled,
        };
        let at_limit = FitStatus::NoiseFloor {
            predicted_gain: 1e-3,
            stopped_by: StopCause::IterationLimit,
        };
        let not_converged = FitStatus::NotConverged {
            predicted_gain: 5.0,
            stopped_by: StopCause::NoDecrease { optimality: 1e-2 },
        };
        let spacing = 0.012;
        for s in [&gain_test, &own_gain] {
            assert!(
                !ZoomWhen::Stalled.wants_zoom(s, Some(1.0), spacing),
                "{s:?}"
            );
            assert!(ZoomWhen::Always.wants_zoom(s, Some(0.0), spacing));
            // converged: the dense profile only where it resolves σ(x_c)
            assert!(!ZoomWhen::Resolvable.wants_zoom(s, Some(0.002), spacing));
            assert!(ZoomWhen::Resolvable.wants_zoom(s, Some(0.003), spacing));
            assert!(ZoomWhen::Resolvable.wants_zoom(s, None, spacing));
            assert!(ZoomWhen::Resolvable.wants_zoom(s, Some(f64::NAN), spacing));
        }
        for s in [&at_candidate, &stalled, &at_limit, &not_converged] {
            assert!(ZoomWhen::Stalled.wants_zoom(s, None, spacing), "{s:?}");
            // however it stopped: only σ(x_c) decides
            assert!(
                !ZoomWhen::Resolvable.wants_zoom(s, Some(1e-4), spacing),
                "{s:?}"
            );
            assert!(
                ZoomWhen::Resolvable.wants_zoom(s, Some(0.01), spacing),
                "{s:?}"
            );
        }
        let parsed: LocalizationSettings =
            toml::from_str("zoom_points = 13\nzoom_when = \"stalled\"").unwrap();
        assert_eq!(parsed.zoom_when, ZoomWhen::Stalled);
        let parsed: LocalizationSettings = toml::from_str("zoom_when = \"resolvable\"").unwrap();
        assert_eq!(parsed.zoom_when, ZoomWhen::Resolvable);
        assert!(toml::from_str::<LocalizationSettings>("zoom_when = \"sometimes\"").is_err());
    }
}
