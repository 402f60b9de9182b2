//! Stage 3: for each shortlisted start, in parallel, a fit with x_c held (level and nuisance),
//! then a free fit for the starts whose held fit comes within `keep_fraction` of the best one's
//! gain; where the best so far leaves a lack of fit, held fits at every other candidate (a
//! strong contact the linearized screening missed).

use rayon::prelude::*;

use super::fits::{fit_at_position, refine};
use super::report::{HeldFit, Refinement};
use super::run::{Param, Run};
use super::settings::ScreeningMode;
use crate::forward::{ContactOperator, Unknown};
use crate::inverse::fit::FitReport;

/// A held fit: (candidate index, start level, the fit).
type Held = (usize, f64, FitReport);

impl<O: ContactOperator> Run<'_, O> {
    /// The operator with the estimated contact and the unknowns of a refinement.
    fn contact_unknowns(&mut self) {
        let settings = self.settings;
        let l = self.length_m;
        let mut contact_op = self.op.clone();
        contact_op.add_contact(self.positions[0], 0.01);
        let k = contact_op.contact_count() - 1;
        let mut unknowns = vec![
            Unknown {
                parameter: contact_op.contact_position(k),
                initial: self.positions[0],
                lower: l * settings.range[0].min(0.01),
                upper: l * settings.range[1].max(0.99),
            },
            Unknown {
                parameter: contact_op.contact_level(k),
                initial: 0.01,
                lower: settings.level_min_n_m,
                upper: settings.level_max_n_m,
            },
        ];
        unknowns.extend(self.report.nuisance.iter().copied());
        self.contact_op = contact_op;
        self.unknowns = unknowns;
    }

    /// The start level at candidate j: the linearized level, clamped (the geometric mean of
    /// the range without a screening).
    fn start_level(&self, j: usize) -> f64 {
        let s = self.settings;
        let (lo, hi) = (
            s.start_level_min_n_m,
            s.level_max_n_m * s.start_level_max_fraction,
        );
        match &self.screening {
            Some(sc) => sc.single_levels_n_m[j].clamp(lo, hi),
            None => (lo * hi).sqrt(),
        }
    }

    /// Level and nuisance with x_c held at candidate j.
    fn held_fit(&self, j: usize) -> Held {
        let mut u = self.unknowns.clone();
        u[1].initial = self.start_level(j);
        let fit = fit_at_position(
            &self.base,
            &self.contact_op,
            &u,
            self.positions[j],
            self.settings,
            self.settings.held_iterations,
        );
        (j, u[1].initial, fit)
    }

    /// Everything free from held fits (in parallel).
    fn refine_from(&self, held: &[&Held]) -> Vec<Refinement<Param<O>>> {
        held.par_iter()
            .map(|(j, _, fit)| {
                refine(
                    &self.base,
                    &self.contact_op,
                    &self.unknowns,
                    self.positions[*j],
                    &fit.estimate,
                    self.settings,
                )
            })
            .collect()
    }

    /// Held fits at the shortlist, free refinements from the best of them, and the widening
    /// to every candidate on a lack of fit.
    pub(super) fn refine(&mut self) {
        let settings = self.settings;
        (self.stage)("refinement");
        self.contact_unknowns();
        let no_contact_cost = self.no_contact_cost;
        let held_screening = settings.screening == ScreeningMode::HeldFits;
        let held: Vec<Held> = self
            .shortlist
            .par_iter()
            .map(|&j| self.held_fit(j))
            .collect();
        // everything free from the held fits within `keep_fraction` of the best one's gain
        let best_held = held.iter().map(|h| h.2.cost).fold(f64::INFINITY, f64::min);
        let keep = best_held + settings.keep_fraction * (no_contact_cost - best_held).max(0.0);
        // with held-fit screening, the best `shortlist` of them (the held fits are the screening)
        let mut kept: Vec<&Held> = held.iter().filter(|h| h.2.cost <= keep).collect();
        if held_screening {
            kept.sort_by(|a, b| a.2.cost.total_cmp(&b.2.cost));
            kept.truncate(settings.shortlist);
        }
        let kept_positions: Vec<usize> = kept.iter().map(|h| h.0).collect();
        let mut refined = self.refine_from(&kept);
        let mut held = held;
        // lack of fit: the shortlist of the linearized screening can miss a strong contact (its
        // trajectory is far from the contact-free one); then every other candidate gets a held
        // fit. The best fit so far is the contact-free one where nothing was refined (no
        // candidate of the screening gained over it: contact-free data, which the contact-free
        // fit explains)
        let best_refined = refined
            .iter()
            .map(|r| r.fit.cost)
            .fold(f64::INFINITY, f64::min);
        let variance_ratio = 2.0 * best_refined.min(no_contact_cost) / self.residuals();
        if let (Some(screening), true) =
            (&self.screening, variance_ratio > settings.lack_of_fit_ratio)
        {
            self.report.widened_at_variance = Some(variance_ratio);
            let others: Vec<usize> = (0..self.positions.len())
                .filter(|j| !self.shortlist.contains(j))
                .filter(|&j| screening.linear_profile[j].is_finite())
                .collect();
            let more: Vec<Held> = others.par_iter().map(|&j| self.held_fit(j)).collect();
            let best_more = more.iter().map(|h| h.2.cost).fold(f64::INFINITY, f64::min);
            let keep_more =
                best_more + settings.keep_fraction * (no_contact_cost - best_more).max(0.0);
            let chosen: Vec<&Held> = more
                .iter()
                .filter(|h| h.2.cost <= keep_more && h.2.cost < best_refined)
                .collect();
            refined.append(&mut self.refine_from(&chosen));
            held.extend(more);
        }
        self.report.held = held
            .into_iter()
            .map(|(j, level, fit)| HeldFit {
                position_m: self.positions[j],
                start_level_n_m: level,
                refined: kept_positions.contains(&j),
                fit,
            })
            .collect();
        let s = &self.report.seconds;
        self.report.seconds.refinement = self.elapsed() - s.null - s.screening;
        refined.sort_by(|a, b| a.fit.cost.total_cmp(&b.fit.cost));
        self.refined = refined;
    }
}
