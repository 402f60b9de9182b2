//! Stage 4: the misfit profile (x_c held at each point, level and nuisance refitted) from the
//! best refinement; a profile point clearly below the best refinement restarts the refinement
//! from there. Beside it, a best refinement that stopped short of convergence gets its retry
//! at tighter tolerances (4b) and, where the retry is taken, the solves of its interval
//! (step 5); the retry's solves follow one another, so they would otherwise leave a core idle.

use rayon::prelude::*;

use super::fits::{
    fit_at_position, interval_solves, refine, refinement_problem, residual_variance,
    retry_at_tighter_tolerances, Speculative,
};
use super::report::{ProfilePoint, Refinement};
use super::run::{Param, Run};
use super::screening::local_minima;
use super::settings::ScreeningMode;
use crate::forward::ContactOperator;

/// The profile's points, the positions it restarted from, and the refinements from there.
type Profiled<P> = (Vec<ProfilePoint>, Vec<f64>, Vec<Refinement<P>>);

impl<O: ContactOperator> Run<'_, O> {
    /// The misfit profile about the best refinement and the refinements it restarts.
    fn misfit_profile(&self) -> Option<Profiled<Param<O>>> {
        let settings = self.settings;
        let l = self.length_m;
        let held_screening = settings.screening == ScreeningMode::HeldFits;
        let best = self.refined.first()?;
        let points: Vec<ProfilePoint> = if held_screening {
            // the held fits are the profile
            self.report
                .held
                .iter()
                .map(|h| ProfilePoint {
                    position_m: h.position_m,
                    fit: h.fit.clone(),
                })
                .collect()
        } else {
            let px: Vec<f64> = (0..settings.profile_points)
                .map(|k| {
                    l * (settings.range[0]
                        + (settings.range[1] - settings.range[0]) * k as f64
                            / (settings.profile_points - 1) as f64)
                })
                .collect();
            let u = best.unknowns_at_estimate();
            px.par_iter()
                .map(|&x| ProfilePoint {
                    position_m: x,
                    fit: fit_at_position(
                        &self.base,
                        &self.contact_op,
                        &u,
                        x,
                        settings,
                        settings.profile_iterations,
                    ),
                })
                .collect()
        };
        let px: Vec<f64> = points.iter().map(|p| p.position_m).collect();
        let pm: Vec<f64> = points.iter().map(|p| p.fit.cost).collect();
        // a profile point clearly below the best refinement is a minimum the shortlist missed
        let s2 = residual_variance(best.fit.cost, self.residuals());
        let mut restarts: Vec<(f64, Vec<f64>)> = Vec::new();
        for k in local_minima(&pm) {
            if pm[k] < best.fit.cost - settings.misfit_margin * s2
                && restarts.len() < settings.shortlist
            {
                restarts.push((px[k], points[k].fit.estimate.clone()));
            }
        }
        let more: Vec<Refinement<Param<O>>> = restarts
            .par_iter()
            .map(|(x, held)| {
                refine(
                    &self.base,
                    &self.contact_op,
                    &self.unknowns,
                    *x,
                    held,
                    settings,
                )
            })
            .collect();
        Some((points, restarts.iter().map(|r| r.0).collect(), more))
    }

    /// The retry of a stalled best refinement at tighter tolerances, with its interval's
    /// solves where it is taken.
    fn speculate(&self) -> Option<Speculative<O>> {
        let best = self.refined.first().filter(|b| self.stalled(b))?;
        let began = std::time::Instant::now();
        let retried =
            retry_at_tighter_tolerances(&self.base, &self.contact_op, best, self.settings)?;
        let solves = retried.record.accepted.then(|| {
            interval_solves(
                &refinement_problem(&self.base, &retried.tight, &retried.again),
                &retried.again.fit.estimate,
                self.reference_without_contact.as_ref(),
                &self.considered,
                true,
            )
        });
        Some(Speculative {
            stalled_estimate: best.fit.estimate.clone(),
            retried,
            solves,
            seconds: began.elapsed().as_secs_f64(),
        })
    }

    /// The misfit profile and, beside it, the retry of a stalled best refinement; none where
    /// the best refinement's statistic is below the settings' `profile_floor` × the threshold.
    pub(super) fn profile(&mut self) {
        let floor = self.settings.profile_floor * self.settings.detection_threshold();
        let below = self.refined.first().is_none_or(|best| {
            super::fits::detection_statistic(self.no_contact_cost, best.fit.cost, self.residuals())
                .1
                < floor
        });
        if floor > 0.0 && below {
            return;
        }
        (self.stage)("misfit profile");
        // the finer reference with the calibrated values (the model discrepancy of every
        // interval); it keeps its tolerances when the estimator's are tightened (4b): where
        // its contact node chatters its residuals at two tolerances differ by far less than
        // it differs from the estimator
        self.reference_without_contact = self.reference.map(|r| {
            let mut r = r.clone();
            for (param, _) in &self.considered {
                r.set_value(*param, self.op.value(*param));
            }
            r
        });
        // (the retry first: its solves follow one another, and the profile's run on the
        // other core)
        let (speculative, profiled) = rayon::join(|| self.speculate(), || self.misfit_profile());
        self.report.seconds.retry_beside_profile = speculative.as_ref().map_or(0.0, |s| s.seconds);
        self.speculative = speculative;
        if let Some((points, restarts_m, more)) = profiled {
            if !more.is_empty() {
                self.report.restarts_m = restarts_m;
                self.refined.extend(more);
                self.refined
                    .sort_by(|a, b| a.fit.cost.total_cmp(&b.fit.cost));
            }
            self.report.profile = points;
        }
    }
}
