//! Stage 1: the contact-free fit (the null hypothesis), from the convex estimate where there
//! was no calibration.

use super::fits::convex_start;
use super::report::LocalizationIssue;
use super::run::{Param, Run};
use crate::forward::{ContactOperator, Unknown};
use crate::inverse::fit::fit_output_error;

impl<O: ContactOperator> Run<'_, O> {
    /// Fits the nuisance without a contact; `calibrated`: the nuisance starts from the
    /// calibration's values.
    pub(super) fn null_fit(&mut self, calibrated: bool) {
        let settings = self.settings;
        self.base = self
            .root
            .with_operator(self.op.clone())
            .with_unknowns(self.nuisance.clone());
        (self.stage)("contact-free fit");
        let nuisance0: Vec<f64> = if calibrated {
            self.nuisance.iter().map(|u| u.initial).collect()
        } else {
            convex_start(&self.base, settings.convex_rounds)
        };
        let (null_fit, nuisance_fit, no_contact_cost) = if self.nuisance.is_empty() {
            let r = self.base.residuals(&[]);
            (None, vec![], 0.5 * r.iter().map(|v| v * v).sum::<f64>())
        } else {
            let fit = fit_output_error(
                &self.base,
                &nuisance0,
                &settings.fit(settings.null_iterations),
            );
            let (e, c) = (fit.estimate.clone(), fit.cost);
            (Some(fit), e, c)
        };
        if !no_contact_cost.is_finite() {
            self.issues.push(LocalizationIssue::StageFailed {
                stage: "contact-free fit",
                reason: null_fit
                    .as_ref()
                    .map_or("the forward solve failed".to_string(), |f| {
                        f.status.to_string()
                    }),
            });
        }
        self.report.null_prediction = self.base.predict_plain(&nuisance_fit).ok();
        self.report.nuisance = self
            .nuisance
            .iter()
            .zip(&nuisance_fit)
            .map(|(u, v)| Unknown::<Param<O>> { initial: *v, ..*u })
            .collect();
        self.report.null_fit = null_fit;
        self.report.no_contact_cost = no_contact_cost;
        self.no_contact_cost = no_contact_cost;
        self.nuisance_fit = nuisance_fit;
        self.report.seconds.null = self.elapsed();
    }
}
