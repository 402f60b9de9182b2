//! The inverse layer: estimators that see a forward operator only through the traits of
//! [`crate::forward`].
//!
//! - [`problem`]: the output-error least-squares problem on any operator (whitened residuals,
//!   exact Jacobian from the operator's sensitivities, counted solves);
//! - [`fit`]: the Levenberg–Marquardt fit with a typed [`fit::FitStatus`] (converged, at the
//!   noise floor, not converged, numerical failure);
//! - [`uncertainty`]: Gauss–Newton, white-residual and HAC covariances, first-order shifts
//!   (model discrepancy, consider terms);
//! - [`adequacy`]: χ²/n and residual whiteness against the noise model (model inadequate);
//! - [`estimation`]: inverse problem I — `(operator, data, unknowns, settings) → report`;
//! - [`localization`]: inverse problem II — where a rubbing contact sits.
//!
//! Nothing here writes files or prints: reports are data; the study layer turns them into
//! tables and recordings.

pub mod adequacy;
pub mod estimation;
pub mod fit;
pub mod information;
pub mod localization;
pub mod problem;
pub mod uncertainty;

pub use estimation::{estimate, EstimationReport, EstimationSettings};
pub use fit::{fit_output_error, FitReport, FitSettings, FitStatus};
pub use localization::{localize, LocalizationReport, LocalizationSettings};
pub use problem::{OutputErrorProblem, SolveCounts};
