//! Stage 2: the convex screening ([`super::screening`]) on a grid of candidate positions; its
//! linear profile gives the shortlist and a start level per candidate (or, with held-fit
//! screening, every candidate is a start), plus the best candidate of each segment between
//! the plant's kinks (the local speed, and so the misfit, has a kink at each concentrated
//! inertia, which a fit rarely crosses). In a search for one more contact the candidates
//! closer than the stated separation to a carried contact are left out.

use std::ops::ControlFlow;

use super::report::LocalizationIssue;
use super::run::Run;
use super::screening::{local_minima, screen};
use super::settings::ScreeningMode;
use crate::forward::ContactOperator;

impl<O: ContactOperator> Run<'_, O> {
    /// Screens the candidates and picks the starts; breaks where nothing can be refined.
    pub(super) fn shortlist(&mut self) -> ControlFlow<()> {
        let settings = self.settings;
        let l = self.length_m;
        (self.stage)("convex screening");
        self.positions = (0..settings.candidates)
            .map(|j| {
                l * (settings.range[0]
                    + (settings.range[1] - settings.range[0]) * j as f64
                        / (settings.candidates - 1) as f64)
            })
            .collect();
        // a candidate at a carried contact (a search for one more) is that contact again, and
        // on a chain the two would share nodes: none closer than the stated separation
        let carried: Vec<f64> = (0..self.op.contact_count())
            .map(|k| self.op.value(self.op.contact_position(k)))
            .collect();
        let separation = settings.contact_separation * l;
        self.positions
            .retain(|x| carried.iter().all(|c| (x - c).abs() >= separation));
        let held_screening = settings.screening == ScreeningMode::HeldFits;
        let finite = self.no_contact_cost.is_finite();
        self.screening = if finite && !held_screening {
            match screen(
                &self.base,
                &self.nuisance_fit,
                &self.positions,
                settings.level_max_n_m,
            ) {
                Ok(s) => Some(s),
                Err(e) => {
                    self.issues.push(LocalizationIssue::StageFailed {
                        stage: "contact screening",
                        reason: e.to_string(),
                    });
                    None
                }
            }
        } else {
            None
        };
        self.report.seconds.screening = self.elapsed() - self.report.seconds.null;
        if self.screening.is_none() && !(held_screening && finite) {
            return ControlFlow::Break(());
        }
        if let Some(Err(e)) = self.screening.as_ref().map(|s| &s.convex) {
            self.issues
                .push(LocalizationIssue::ScreeningProgramFailed(e.to_string()));
        }
        let positions = &self.positions;
        let mut shortlist: Vec<usize> = match &self.screening {
            Some(screening) => local_minima(&screening.linear_profile)
                .into_iter()
                .filter(|&j| screening.linear_profile[j] < screening.no_contact_cost)
                .take(settings.shortlist)
                .collect(),
            None => (0..positions.len()).collect(),
        };
        // the best candidate of each segment is always a start too
        let mut bounds = vec![f64::NEG_INFINITY];
        bounds.extend(self.op.kinks_m());
        bounds.push(f64::INFINITY);
        if let Some(screening) = &self.screening {
            for seg in bounds.windows(2) {
                let best = (0..positions.len())
                    .filter(|&j| positions[j] > seg[0] && positions[j] < seg[1])
                    .filter(|&j| screening.linear_profile[j] < screening.no_contact_cost)
                    .min_by(|&a, &b| {
                        screening.linear_profile[a].total_cmp(&screening.linear_profile[b])
                    });
                if let Some(j) = best {
                    if !shortlist.contains(&j) {
                        shortlist.push(j);
                    }
                }
            }
        }
        self.shortlist = shortlist;
        ControlFlow::Continue(())
    }
}
