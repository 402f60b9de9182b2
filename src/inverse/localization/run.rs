//! The state of one localization as it goes through its stages ([`Run`]): each stage is a
//! method in its own file, called in sequence by [`super::localize`] (the shape of Clarabel's
//! `IPSolver::solve` loop).

use std::time::Instant;

use super::fits::{AtEstimate, IntervalSolves, Speculative};
use super::report::{LocalizationIssue, LocalizationReport, Refinement, StageSeconds};
use super::screening::Screening;
use super::settings::LocalizationSettings;
use crate::forward::{ContactOperator, Unknown};
use crate::inverse::problem::{OutputErrorProblem, SolveCounts};
use crate::measurement::MeasuredData;

/// A parameter of the operator `O`.
pub(super) type Param<O> = <O as crate::forward::ForwardOperator>::Parameter;

/// One localization in progress: its inputs, what the stages found so far, and the report
/// they fill.
pub(super) struct Run<'a, O: ContactOperator> {
    /// The algorithm's settings.
    pub(super) settings: &'a LocalizationSettings,
    /// Told each stage's name.
    pub(super) stage: &'a (dyn Fn(&str) + Sync),
    /// The finer reference without a contact (the model discrepancy).
    pub(super) reference: Option<&'a O>,
    /// When the run started.
    pub(super) started: Instant,
    /// The length of the coordinate [m].
    pub(super) length_m: f64,
    /// The data.
    pub(super) data: MeasuredData,
    /// Findings so far.
    pub(super) issues: Vec<LocalizationIssue>,
    /// The operator with the calibrated values set.
    pub(super) op: O,
    /// The nuisance unknowns (after the calibration: the ones not held).
    pub(super) nuisance: Vec<Unknown<Param<O>>>,
    /// The calibrated values held, with their relative standard deviations.
    pub(super) considered: Vec<(Param<O>, f64)>,
    /// The problem on the operator before the calibration.
    pub(super) root: OutputErrorProblem<O>,
    /// The contact-free problem after the calibration (its unknowns: the nuisance).
    pub(super) base: OutputErrorProblem<O>,
    /// ½χ² of the contact-free fit.
    pub(super) no_contact_cost: f64,
    /// The nuisance of the contact-free fit.
    pub(super) nuisance_fit: Vec<f64>,
    /// The screening's candidate coordinates [m].
    pub(super) positions: Vec<f64>,
    /// The convex screening (None: failed or held-fit screening).
    pub(super) screening: Option<Screening>,
    /// Indices of the candidates refined.
    pub(super) shortlist: Vec<usize>,
    /// The operator with the one contact that is estimated.
    pub(super) contact_op: O,
    /// The unknowns of a refinement: x_c, T_c0, then the nuisance.
    pub(super) unknowns: Vec<Unknown<Param<O>>>,
    /// The free refinements, best first.
    pub(super) refined: Vec<Refinement<Param<O>>>,
    /// The finer reference with the calibrated values (the model discrepancy of every
    /// interval).
    pub(super) reference_without_contact: Option<O>,
    /// The retry of a stalled best refinement run beside the profile.
    pub(super) speculative: Option<Speculative<O>>,
    /// The best refinement's sensitivities where the zoom decision computed them.
    pub(super) best_at: Option<AtEstimate>,
    /// Where the finer reference puts the minimum of the dense profile [m].
    pub(super) reference_minimum_m: Option<f64>,
    /// The retry's interval solves, kept for the intervals.
    pub(super) kept_solves: Option<IntervalSolves>,
    /// Whether the best refinement (not converged) is the dense profile's minimum.
    pub(super) profile_minimum: bool,
    /// The report the stages fill.
    pub(super) report: LocalizationReport<Param<O>>,
}

impl<'a, O: ContactOperator> Run<'a, O> {
    /// A run on `operator` (no contact) with `data` and the nuisance unknowns.
    pub(super) fn new(
        operator: &O,
        reference: Option<&'a O>,
        data: MeasuredData,
        nuisance: Vec<Unknown<Param<O>>>,
        settings: &'a LocalizationSettings,
        stage: &'a (dyn Fn(&str) + Sync),
    ) -> Self {
        let started = Instant::now();
        let root = OutputErrorProblem::new(operator.clone(), data.clone(), nuisance.clone());
        let length_m = operator.length_m();
        Self {
            settings,
            stage,
            reference,
            started,
            length_m,
            data,
            issues: Vec::new(),
            op: operator.clone(),
            nuisance,
            considered: Vec::new(),
            base: root.with_operator(operator.clone()),
            root,
            no_contact_cost: f64::NAN,
            nuisance_fit: Vec::new(),
            positions: Vec::new(),
            screening: None,
            shortlist: Vec::new(),
            contact_op: operator.clone(),
            unknowns: Vec::new(),
            refined: Vec::new(),
            reference_without_contact: None,
            speculative: None,
            best_at: None,
            reference_minimum_m: None,
            kept_solves: None,
            profile_minimum: false,
            report: LocalizationReport {
                calibration: None,
                nuisance: vec![],
                null_fit: None,
                no_contact_cost: f64::NAN,
                screening: None,
                shortlist: vec![],
                held: vec![],
                refinements: vec![],
                profile: vec![],
                zoom: vec![],
                restarts_m: vec![],
                widened_at_variance: None,
                tolerance_retry: None,
                detection: None,
                contacts: vec![],
                interval_notes: vec![],
                best_prediction: None,
                adequacy: None,
                null_prediction: None,
                issues: vec![],
                counts: SolveCounts::default(),
                seconds: StageSeconds::default(),
                length_m,
            },
        }
    }

    /// Seconds since the start.
    pub(super) fn elapsed(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// The total number of residuals.
    pub(super) fn residuals(&self) -> f64 {
        self.data.residual_count() as f64
    }

    /// Whether a refinement passes the detection test of step 5 (4a and 4b refine only the
    /// position of a detected contact).
    pub(super) fn passes_detection(&self, r: &Refinement<Param<O>>) -> bool {
        super::fits::detection_statistic(self.no_contact_cost, r.fit.cost, self.residuals()).1
            > self.settings.detection_threshold()
    }

    /// Whether a refinement stopped short of convergence on a detected contact.
    pub(super) fn stalled(&self, r: &Refinement<Param<O>>) -> bool {
        !r.fit.status.is_converged() && self.passes_detection(r)
    }

    /// The report, with what the run holds moved in, and the adequacy of the reported model:
    /// where χ²/n is above the threshold, an issue and every interval widened by √(χ²/n) about
    /// its estimate.
    pub(super) fn finish(mut self) -> LocalizationReport<Param<O>> {
        let prediction = self
            .report
            .best_prediction
            .as_ref()
            .or(self.report.null_prediction.as_ref());
        if let Some(pred) = prediction {
            let r = self.base.whiten(pred);
            if r.iter().all(|x| x.is_finite()) {
                let a = crate::inverse::adequacy::assess(
                    &r,
                    &self.data.channel_lengths(),
                    self.settings.chi2_threshold,
                )
                .with_whiteness(self.settings.whiteness_p_min);
                if !a.adequate() {
                    let f = a.interval_factor();
                    let widen = |i: &mut crate::inverse::estimation::Interval, x: f64| {
                        i.std *= f;
                        i.low = x - f * (x - i.low);
                        i.high = x + f * (i.high - x);
                    };
                    for c in &mut self.report.contacts {
                        widen(&mut c.position, c.position_m);
                        widen(&mut c.level, c.level_n_m);
                        for n in &mut c.nuisance {
                            widen(&mut n.interval, n.value);
                        }
                    }
                    self.issues
                        .push(LocalizationIssue::ModelInadequate(a.clone()));
                }
                self.report.adequacy = Some(a);
            }
        }
        self.report.screening = self.screening;
        self.report.shortlist = self.shortlist;
        self.report.refinements = self.refined;
        self.report.issues = self.issues;
        self.report.counts = self.base.pipeline_counts();
        self.report
    }
}
