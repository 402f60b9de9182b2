//! Stages 4a–4c on a detected contact: the dense profile about the best refinement (always,
//! when it stalled, or when its σ(x_c) is resolvable on the profile: `zoom_when`), whose lowest
//! converged point below the best becomes the estimate and which gives the position interval;
//! a best refinement still short of convergence refined once more at tighter tolerances
//! (`stalled_rtol_factor`, kept for the rest of the run; the dense profile is then computed
//! again with them); and, for a best refinement still not converged, whether it is the dense
//! profile's minimum.

use super::dense::{
    dense_profile, is_dense_profile_minimum, keep_dense_profile, reference_profile_shift,
    DenseProfileResult,
};
use super::fits::{at_estimate, refine_again, replace_best, retry_at_tighter_tolerances, Retried};
use super::report::Refinement;
use super::run::{Param, Run};
use super::settings::ZoomWhen;
use crate::forward::ContactOperator;

impl<O: ContactOperator> Run<'_, O> {
    /// The dense profile about `best` and, beside it, the finer reference's profile minimum.
    fn zoom(&self, best: &Refinement<Param<O>>) -> DenseProfileResult<Param<O>> {
        let spacing = self.settings.zoom_spacing_m(self.length_m);
        rayon::join(
            || {
                dense_profile(
                    &self.base,
                    &self.contact_op,
                    best,
                    self.settings,
                    self.length_m,
                )
            },
            || {
                self.reference_without_contact.as_ref().map(|r| {
                    best.fit.estimate[0]
                        + reference_profile_shift(&self.base, r, best, spacing, self.settings)
                })
            },
        )
    }

    /// Draws the dense profile about `best` and keeps it (a lower point first among the
    /// refinements); whether it had one.
    fn keep_zoom(&mut self, best: &Refinement<Param<O>>) -> bool {
        let result = self.zoom(best);
        keep_dense_profile(
            result,
            &mut self.refined,
            &mut self.report.zoom,
            &mut self.reference_minimum_m,
        )
    }

    /// 4a: the dense profile about a detected best refinement where `zoom_when` wants it; a
    /// best free refinement still short of convergence (stalled between kinks) gets one more
    /// round from where it stopped. The zoom decision's sensitivity solve is kept for the best
    /// refinement's interval.
    fn dense_profile_stage(&mut self) {
        let settings = self.settings;
        let spacing = settings.zoom_spacing_m(self.length_m);
        let Some(best) = self
            .refined
            .first()
            .filter(|b| self.passes_detection(b))
            .cloned()
        else {
            return;
        };
        let std = if settings.zoom_when == ZoomWhen::Resolvable {
            self.best_at = at_estimate(&self.base, &self.contact_op, &best, settings).ok();
            self.best_at
                .as_ref()
                .map(|at| best.fit.estimate[0] * at.unc.honest_std[0])
        } else {
            None
        };
        if !settings
            .zoom_when
            .wants_zoom(&best.fit.status, std, spacing)
        {
            return;
        }
        let lower = self.keep_zoom(&best);
        if !lower && !best.fit.status.is_converged() {
            let again = refine_again(&self.base, &self.contact_op, &best, settings);
            if again.fit.cost.is_finite() && again.fit.cost <= best.fit.cost {
                replace_best(&mut self.refined, again);
            }
        }
    }

    /// 4b: a best refinement still short of convergence, once more from where it stopped at
    /// tighter tolerances, which the rest of the run keeps if it is taken; the retry beside
    /// the profile (step 4) if it was of this refinement.
    fn tighter_tolerance_stage(&mut self) {
        let Some(best) = self.refined.first().filter(|b| self.stalled(b)).cloned() else {
            return;
        };
        let ahead = self.speculative.take().filter(|s| {
            s.stalled_estimate == best.fit.estimate
                && s.retried.record.stalled_cost == best.fit.cost
        });
        let retried = match ahead {
            Some(s) => {
                self.kept_solves = s.solves;
                Some(s.retried)
            }
            None => {
                (self.stage)("refinement at tighter tolerances");
                retry_at_tighter_tolerances(&self.base, &self.contact_op, &best, self.settings)
            }
        };
        let Some(Retried {
            record,
            again,
            tight,
        }) = retried
        else {
            return;
        };
        let accepted = record.accepted;
        self.report.tolerance_retry = Some(record);
        if accepted {
            replace_best(&mut self.refined, again);
            self.contact_op = tight;
            self.best_at = None;
            if !self.report.zoom.is_empty() {
                let best = self.refined[0].clone();
                self.keep_zoom(&best);
            }
        }
    }

    /// 4c: a best refinement still not converged (after 4a and 4b): the dense profile about
    /// it, drawn here if it was not. Where no point of it is lower on either side, x_c is the
    /// profile's minimum at its spacing and the position interval is the profile's (step 5).
    fn profile_minimum_stage(&mut self) {
        let Some(best) = self
            .refined
            .first()
            .filter(|b| !b.fit.status.is_converged() && self.passes_detection(b))
            .cloned()
        else {
            return;
        };
        if self.report.zoom.is_empty() {
            (self.stage)("dense profile about a refinement that did not converge");
            self.keep_zoom(&best);
            self.best_at = None;
        }
        self.profile_minimum = is_dense_profile_minimum(&self.refined[0], &self.report.zoom);
    }

    /// Stages 4a, 4b and 4c.
    pub(super) fn zoom_and_retry(&mut self) {
        if self.settings.zoom_points >= 3 {
            self.dense_profile_stage();
        }
        self.tighter_tolerance_stage();
        if self.settings.zoom_points >= 3 {
            self.profile_minimum_stage();
        }
        let s = &self.report.seconds;
        self.report.seconds.profile = self.elapsed() - s.null - s.screening - s.refinement;
    }
}
