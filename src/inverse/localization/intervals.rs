//! Stage 5: the likelihood-ratio test against the contact-free fit (χ²(2) at the false-alarm
//! probability, residual variance scaled) and, for a detected contact, the intervals of every
//! distinct minimum within the misfit margin of the best; beside them, the best refinement's
//! predicted signals.

use super::dense::profile_interval;
use super::fits::{detection_statistic, refinement_problem, IntervalSolves};
use super::interval::{contact_interval, ContactInterval, IntervalInputs};
use super::report::{
    ContactEstimate, Detection, LocalizationIssue, NuisanceEstimate, CONTACT_INTERVAL,
};
use super::run::Run;
use crate::forward::ContactOperator;
use crate::inverse::estimation::normal_quantile;

impl<O: ContactOperator> Run<'_, O> {
    /// The refinements at distinct minima (coordinates more than `minima_separation` × the
    /// length apart), best first.
    fn distinct_minima(&self) -> Vec<usize> {
        let mut minima: Vec<usize> = Vec::new();
        let sep = self.settings.minima_separation * self.length_m;
        for (i, r) in self.refined.iter().enumerate() {
            if minima
                .iter()
                .all(|&m| (self.refined[m].fit.estimate[0] - r.fit.estimate[0]).abs() > sep)
            {
                minima.push(i);
            }
        }
        minima
    }

    /// The detection test and, if a contact is detected, the intervals of the minima.
    fn detect_and_bound(&mut self, minima: &[usize], mut ahead: Option<IntervalSolves>) {
        let settings = self.settings;
        let Some(best) = self.refined.first() else {
            return;
        };
        let best_cost = best.fit.cost;
        let (s2, statistic) =
            detection_statistic(self.no_contact_cost, best_cost, self.residuals());
        let threshold = settings.detection_threshold();
        let detected = statistic > threshold;
        self.report.detection = Some(Detection {
            no_contact_cost: self.no_contact_cost,
            best_cost,
            residual_variance: s2,
            statistic,
            threshold,
            detected,
        });
        if detected && !best.fit.status.is_converged() {
            self.issues.push(if self.profile_minimum {
                LocalizationIssue::DenseProfileMinimum {
                    status: best.fit.status.clone(),
                    position_m: best.fit.estimate[0],
                    spacing_m: settings.zoom_spacing_m(self.length_m),
                    points: self.report.zoom.len(),
                }
            } else {
                LocalizationIssue::BestNotConverged {
                    status: best.fit.status.clone(),
                    position_m: best.fit.estimate[0],
                    level_n_m: best.fit.estimate[1],
                    cost: best.fit.cost,
                    iterations: best.fit.iteration_count(),
                }
            });
        }
        if !detected {
            return;
        }
        let z = normal_quantile(settings.confidence_level);
        for (rank, &i) in minima.iter().enumerate() {
            let fit = &self.refined[i].fit;
            if fit.cost > best_cost + settings.misfit_margin * s2 {
                continue;
            }
            if settings.point_estimates_only {
                let nuisance = fit.estimate.len() - 2;
                let note = "intervals not computed: a search for a further contact (the joint fit of every contact gives them)";
                let none = ContactInterval::not_computed(nuisance, note.into());
                self.report_contact(rank, i, best_cost, s2, none, false);
                continue;
            }
            // the zoom decision's solve, if it was at this refinement's estimate
            let kept = self.best_at.take_if(|at| at.estimate == fit.estimate);
            let solved = ahead.take_if(|s| s.estimate == fit.estimate);
            let inputs = IntervalInputs {
                kept,
                solved,
                base: &self.base,
                contact_op: &self.contact_op,
                reference_without_contact: self.reference_without_contact.as_ref(),
                considered: &self.considered,
                settings,
                z,
            };
            match contact_interval(inputs, &self.refined[i]) {
                Ok(interval) => self.report_contact(rank, i, best_cost, s2, interval, true),
                Err(reason) => {
                    // the point estimate is kept (sequential detection goes on from it; the
                    // failure marks a one-contact answer failed)
                    let nuisance = fit.estimate.len() - 2;
                    let none = ContactInterval::not_computed(
                        nuisance,
                        format!("no interval: the contact interval failed ({reason})"),
                    );
                    self.report_contact(rank, i, best_cost, s2, none, false);
                    self.issues.push(LocalizationIssue::StageFailed {
                        stage: CONTACT_INTERVAL,
                        reason,
                    });
                }
            }
        }
    }

    /// Reports the minimum `i` of rank `rank` with its intervals; the best's position interval
    /// is the dense profile's where there is one (and `profiled`).
    fn report_contact(
        &mut self,
        rank: usize,
        i: usize,
        best_cost: f64,
        s2: f64,
        interval: ContactInterval,
        profiled: bool,
    ) {
        let ContactInterval {
            mut position,
            level,
            nuisance,
            mut note,
        } = interval;
        let fit = &self.refined[i].fit;
        if rank == 0 && !self.report.zoom.is_empty() && profiled {
            let p_min = self
                .report
                .zoom
                .iter()
                .map(|p| p.fit.cost)
                .fold(best_cost, f64::min);
            let reference_shift = self.reference_minimum_m.map(|x| x - fit.estimate[0]);
            let (profiled, words) = profile_interval(
                &self.report.zoom,
                fit.estimate[0],
                p_min,
                s2,
                &position,
                reference_shift,
                self.settings,
            );
            position = profiled;
            note += &words;
        }
        self.report.interval_notes.push(note);
        self.report.contacts.push(ContactEstimate {
            rank: rank + 1,
            position_m: fit.estimate[0],
            position,
            level_n_m: fit.estimate[1],
            level,
            misfit: fit.cost,
            refinement: i,
            nuisance: nuisance
                .into_iter()
                .zip(&fit.estimate[2..])
                .map(|(interval, &value)| NuisanceEstimate { value, interval })
                .collect(),
        });
        if rank > 0 {
            self.issues.push(LocalizationIssue::Ambiguous {
                position_m: fit.estimate[0],
                cost: fit.cost,
                best_cost,
            });
        }
    }

    /// Stage 5: detection, intervals and, beside them, the best refinement's prediction.
    pub(super) fn detect_and_intervals(&mut self) {
        let minima = self.distinct_minima();
        (self.stage)("detection test and intervals");
        // the best refinement's predicted signals (for the recording), beside the intervals
        let best_problem = self.refined.first().map(|best| {
            (
                refinement_problem(&self.base, &self.contact_op, best),
                best.fit.estimate.clone(),
            )
        });
        // (the retry's solves beside the profile, if they are at the best's estimate)
        let (ahead, ahead_prediction) = match self.kept_solves.take() {
            Some(mut s)
                if self
                    .refined
                    .first()
                    .is_some_and(|b| b.fit.estimate == s.estimate) =>
            {
                let prediction = s.prediction.take();
                (Some(s), prediction)
            }
            _ => (None, None),
        };
        let predict_best = || {
            ahead_prediction.or_else(|| {
                best_problem
                    .as_ref()
                    .and_then(|(problem, estimate)| problem.predict_plain(estimate).ok())
            })
        };
        let t_profile = self.elapsed();
        self.report.best_prediction =
            rayon::join(|| self.detect_and_bound(&minima, ahead), predict_best).1;
        self.report.seconds.uncertainty = self.elapsed() - t_profile;
    }
}
