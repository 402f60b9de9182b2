//! Stage 0: the calibration on a contact-free run of the same protocol. Every nuisance unknown
//! is fitted; the `held` ones are then fixed at their calibrated values, their σ (HAC ⊕ model
//! discrepancy) carried into the intervals as a consider covariance.

use super::fits::convex_start;
use super::report::{CalibratedValue, CalibrationReport, LocalizationIssue};
use super::run::{Param, Run};
use super::Calibration;
use crate::forward::{ContactOperator, Unknown};
use crate::inverse::fit::fit_output_error;
use crate::inverse::uncertainty::{first_order_shift, gauss_newton_uncertainty};

impl<O: ContactOperator> Run<'_, O> {
    /// Fits the nuisance to the calibration run and holds the `held` ones.
    pub(super) fn calibrate(&mut self, cal: &Calibration<Param<O>>) {
        let settings = self.settings;
        (self.stage)("calibration on the contact-free run");
        let problem = self.root.with_data(cal.data.clone());
        let start = convex_start(&problem, settings.convex_rounds);
        let fit = fit_output_error(
            &problem,
            &start,
            &settings.fit(settings.calibration_iterations),
        );
        let n = self.nuisance.len();
        let theta = problem.encode(&fit.estimate);
        let rel = problem
            .residuals_and_jacobian(&theta)
            .map_err(|e| e.to_string())
            .and_then(|(r, jac)| {
                let lengths = problem.data.channel_lengths();
                let unc = gauss_newton_uncertainty(&r, &jac, &lengths, settings.eigenvalue_cut)
                    .map_err(|e| e.to_string())?;
                let shift = match self.reference {
                    Some(reference) => {
                        let r_ref = problem.with_operator(reference.clone()).residuals(&theta);
                        let delta: Vec<f64> = r_ref.iter().zip(&r).map(|(a, b)| a - b).collect();
                        first_order_shift(&jac, &delta, settings.eigenvalue_cut)
                            .map_err(|e| e.to_string())?
                    }
                    None => vec![0.0; n],
                };
                Ok((0..n)
                    .map(|k| unc.honest_std[k].hypot(shift[k]))
                    .collect::<Vec<f64>>())
            });
        let rel = match rel {
            Ok(v) if v.iter().all(|x| x.is_finite()) => v,
            Ok(_) => {
                self.issues.push(LocalizationIssue::StageFailed {
                    stage: "calibration",
                    reason: "non-finite calibration uncertainty".into(),
                });
                vec![f64::NAN; n]
            }
            Err(reason) => {
                self.issues.push(LocalizationIssue::StageFailed {
                    stage: "calibration",
                    reason,
                });
                vec![f64::NAN; n]
            }
        };
        if !fit.status.is_converged() {
            self.issues.push(LocalizationIssue::StageFailed {
                stage: "calibration",
                reason: format!("the fit did not converge: {}", fit.status),
            });
        }
        let mut values = Vec::new();
        for (k, u) in self.nuisance.iter().enumerate() {
            let held = cal.held.contains(&u.parameter);
            values.push(CalibratedValue {
                parameter: u.parameter,
                value: fit.estimate[k],
                std: fit.estimate[k] * rel[k],
                held,
            });
            if held {
                self.op.set_value(u.parameter, fit.estimate[k]);
                self.considered.push((u.parameter, rel[k]));
            }
        }
        self.nuisance = self
            .nuisance
            .iter()
            .zip(&fit.estimate)
            .filter(|(u, _)| !cal.held.contains(&u.parameter))
            .map(|(u, v)| Unknown { initial: *v, ..*u })
            .collect();
        self.report.calibration = Some(CalibrationReport { fit, values });
    }
}
