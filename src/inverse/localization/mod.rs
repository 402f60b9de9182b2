//! Inverse problem II as a library function: where along the shaft does a rubbing contact sit,
//! seen from the drive side only.
//!
//! ```text
//! (contact operator, data, nuisance unknowns, calibration, settings) → LocalizationReport
//! ```
//! In this order:
//! 0. optional calibration on a contact-free run of the same protocol: every nuisance unknown
//!    fitted; the `held` ones are then fixed, their σ carried into the intervals as a consider
//!    covariance;
//! 1. the contact-free fit (the null hypothesis);
//! 2. the convex screening ([`screening`]) on a grid of candidate positions; its linear profile
//!    gives the shortlist and a start level per candidate (or, [`ScreeningMode::HeldFits`], a
//!    held fit at every candidate: the misfit profile on the grid);
//! 3. for each shortlisted start, plus the best candidate of each shaft segment (the local
//!    speed, and so the misfit, has a kink at each concentrated inertia, which a fit rarely
//!    crosses), in parallel: a fit with x_c held (level and nuisance), then a free fit for the
//!    starts whose held fit comes within `keep_fraction` of the best one's gain;
//! 4. the misfit profile (x_c held at each point, level and nuisance refitted); a profile point
//!    clearly below the best refinement restarts the refinement from there; where the best
//!    refinement passes the detection test of step 5: optionally a dense profile about the
//!    best (`zoom_points`; always, or `zoom_when` it stalled or its σ(x_c) is resolvable on the
//!    profile; over the window or out to the χ²₁ threshold, `zoom_extent`): its lowest
//!    converged point below the best refinement becomes the estimate, and it gives the
//!    position interval (profile likelihood); then a best refinement still short of
//!    convergence is refined once more at tighter tolerances (`stalled_rtol_factor`), which
//!    the rest of the run keeps (the dense profile is computed again with them). That retry
//!    runs beside the profile, from the best refinement of step 3, and once taken is followed
//!    there by its interval's solves (the finer reference, the consider sensitivities; step 5);
//!    both are used where that refinement is still the best when 4b and step 5 come;
//! 5. a likelihood-ratio test against the contact-free fit (χ²(2) at the false-alarm
//!    probability, residual variance scaled), and intervals = HAC sandwich ⊕ model
//!    discrepancy (a finer reference operator) ⊕ consider terms of the calibrated values.

mod calibration;
mod dense;
mod fits;
mod interval;
mod intervals;
mod joint_fit;
mod joint_intervals;
mod joint_restart;
mod null_fit;
mod profile;
mod refinement;
pub mod report;
mod run;
pub mod screening;
pub mod settings;
pub mod several;
mod shortlist;
mod zoom;

pub use joint_intervals::JointProfile;
pub use report::*;
pub use screening::{local_minima, screen, Screening};
pub use settings::{LocalizationSettings, ScreeningMode, ZoomExtent, ZoomWhen};
pub use several::{localize_several, CountRow, JointContact, SeveralContacts, SeveralSettings};

use crate::forward::{ContactOperator, Unknown};
use crate::measurement::MeasuredData;
use run::Run;

/// A contact-free run of the same protocol and the nuisance parameters it fixes.
#[derive(Debug, Clone)]
pub struct Calibration<P> {
    /// The contact-free data.
    pub data: MeasuredData,
    /// The nuisance unknowns held at their calibrated values in the localization.
    pub held: Vec<P>,
}

/// Runs the localization (see the module docs): its stages in sequence on one [`Run`].
/// `operator` carries no contact; `reference` (finer, no contact) gives the model-discrepancy
/// term. `stage` is told each stage's name.
pub fn localize<O: ContactOperator>(
    operator: &O,
    reference: Option<&O>,
    data: MeasuredData,
    nuisance: Vec<Unknown<O::Parameter>>,
    calibration: Option<Calibration<O::Parameter>>,
    settings: &LocalizationSettings,
    stage: &(dyn Fn(&str) + Sync),
) -> LocalizationReport<O::Parameter> {
    crate::numerics::sequential_kernels();
    let mut run = Run::new(operator, reference, data, nuisance, settings, stage);
    if let Some(cal) = &calibration {
        run.calibrate(cal);
    }
    run.null_fit(calibration.is_some());
    if run.shortlist().is_continue() {
        run.refine();
        run.profile();
        run.zoom_and_retry();
        run.detect_and_intervals();
    }
    run.finish()
}
