//! Stages of the localization proven on a toy contact operator with a known answer.
//!
//! The retry at tighter tolerances (`LocalizationSettings::stalled_rtol_factor`), on an operator
//! whose sensitivities are only as good as its tolerance, as an integrator's derivative solves
//! are: y(t) = a + Σ_k T_k exp(−(t − x_k)²/w²), with the
//! reported ∂y/∂x_k off by ε(x_k) T_k cos 5t, ε proportional to the relative tolerance and of
//! pseudo-random size and sign at every x_k (1 nm apart), as the error of a solve's derivative
//! changes with the solve's step sequence. At rtol 1e-6
//! the error turns the Gauss–Newton step away from descent near the minimum, and the refinement
//! stops short of convergence (no damped step decreases the cost; it predicts a gain above the
//! noise floor), as the bench's contact next to J2 does at rtol 1e-6; at 1e-8 it converges.
//!
//! The dense profile that walks out to the χ²₁ threshold (`ZoomExtent::Threshold`) against the
//! one that fits the whole window, on the same operator with exact sensitivities (rtol 0).

use drillprobe::forward::{
    Channel, ContactOperator, ForwardFailure, ForwardOperator, ModelParameter, Prediction,
    SensitivePrediction, Unknown,
};
use drillprobe::inverse::fit::FitStatus;
use drillprobe::inverse::localization::{ZoomExtent, ZoomWhen};
use drillprobe::inverse::localize;
use drillprobe::inverse::LocalizationSettings;
use drillprobe::measurement::{MeasuredChannel, MeasuredData};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use std::sync::{Arc, Mutex};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum BumpParameter {
    Offset,
    Position(usize),
    Level(usize),
}

impl ModelParameter for BumpParameter {
    fn name(&self) -> &'static str {
        match self {
            Self::Offset => "offset",
            Self::Position(_) => "contact_position_m",
            Self::Level(_) => "contact_level_n_m",
        }
    }
    fn symbol(&self) -> &'static str {
        self.name()
    }
    fn unit(&self) -> &'static str {
        match self {
            Self::Offset => "A",
            Self::Position(_) => "m",
            Self::Level(_) => "N m",
        }
    }
}

const WIDTH: f64 = 0.3;
const LENGTH: f64 = 4.0;
/// Sensitivity error per unit of rtol (|ε| ≤ 5 /m at rtol 1e-6).
const SENSITIVITY_ERROR_PER_RTOL: f64 = 5e6;

/// A pseudo-random number in [−1, 1] for each nanometre of x.
fn pseudo_random(x: f64) -> f64 {
    let mut z = ((x * 1e9).floor() as i64 as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z ^= z >> 31;
    z = z.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z ^= z >> 29;
    (z % 20_001) as f64 / 10_000.0 - 1.0
}
const SIGMA: f64 = 0.01;

#[derive(Debug, Clone)]
struct BumpOperator {
    times: Vec<f64>,
    offset: f64,
    contacts: Vec<(f64, f64)>,
    rtol: f64,
    /// The contacts of every plain solve (`predict`), shared by its clones.
    plain_solves: Arc<Mutex<Vec<Vec<(f64, f64)>>>>,
}

impl BumpOperator {
    fn bump(x: f64, t: f64) -> f64 {
        (-((t - x) / WIDTH).powi(2)).exp()
    }
    fn signal(&self) -> Vec<f64> {
        self.times
            .iter()
            .map(|&t| {
                self.offset
                    + self
                        .contacts
                        .iter()
                        .map(|&(x, c)| c * Self::bump(x, t))
                        .sum::<f64>()
            })
            .collect()
    }
    fn sensitivity(&self, p: BumpParameter) -> Vec<f64> {
        self.times
            .iter()
            .map(|&t| match p {
                BumpParameter::Offset => 1.0,
                BumpParameter::Position(k) => {
                    let (x, c) = self.contacts[k];
                    c * Self::bump(x, t) * 2.0 * (t - x) / (WIDTH * WIDTH)
                        + self.rtol
                            * SENSITIVITY_ERROR_PER_RTOL
                            * pseudo_random(x)
                            * c
                            * (5.0 * t).cos()
                }
                BumpParameter::Level(k) => Self::bump(self.contacts[k].0, t),
            })
            .collect()
    }
}

impl ForwardOperator for BumpOperator {
    type Parameter = BumpParameter;
    fn label(&self) -> String {
        "bump".into()
    }
    fn sample_times_s(&self) -> &[f64] {
        &self.times
    }
    fn set_sample_times_s(&mut self, times_s: Vec<f64>) {
        self.times = times_s;
    }
    fn channels(&self) -> Vec<Channel> {
        vec![Channel::Current]
    }
    fn value(&self, p: BumpParameter) -> f64 {
        match p {
            BumpParameter::Offset => self.offset,
            BumpParameter::Position(k) => self.contacts[k].0,
            BumpParameter::Level(k) => self.contacts[k].1,
        }
    }
    fn set_value(&mut self, p: BumpParameter, value: f64) {
        match p {
            BumpParameter::Offset => self.offset = value,
            BumpParameter::Position(k) => self.contacts[k].0 = value,
            BumpParameter::Level(k) => self.contacts[k].1 = value,
        }
    }
    fn relative_tolerance(&self) -> Option<f64> {
        Some(self.rtol)
    }
    fn scale_tolerances(&mut self, factor: f64) {
        self.rtol *= factor;
    }
    fn predict(&self, channels: &[Channel]) -> Result<Prediction, ForwardFailure> {
        if let Ok(mut solves) = self.plain_solves.lock() {
            solves.push(self.contacts.clone());
        }
        Ok(Prediction {
            signals: channels.iter().map(|_| self.signal()).collect(),
        })
    }
    fn predict_with_sensitivities(
        &self,
        channels: &[Channel],
        wrt: &[BumpParameter],
    ) -> Result<SensitivePrediction, ForwardFailure> {
        Ok(SensitivePrediction {
            signals: channels.iter().map(|_| self.signal()).collect(),
            sensitivities: channels
                .iter()
                .map(|_| wrt.iter().map(|&p| self.sensitivity(p)).collect())
                .collect(),
        })
    }
}

impl ContactOperator for BumpOperator {
    fn length_m(&self) -> f64 {
        LENGTH
    }
    fn kinks_m(&self) -> Vec<f64> {
        vec![]
    }
    fn contact_count(&self) -> usize {
        self.contacts.len()
    }
    fn add_contact(&mut self, position_m: f64, level_n_m: f64) {
        self.contacts.push((position_m, level_n_m));
    }
    fn contact_position(&self, k: usize) -> BumpParameter {
        BumpParameter::Position(k)
    }
    fn contact_level(&self, k: usize) -> BumpParameter {
        BumpParameter::Level(k)
    }
}

const TRUE_POSITION_M: f64 = 1.7;
const TRUE_LEVEL: f64 = 0.1;

fn operator(rtol: f64) -> BumpOperator {
    BumpOperator {
        times: (0..400).map(|k| k as f64 * 0.01).collect(),
        offset: 0.4,
        contacts: vec![],
        rtol,
        plain_solves: Arc::default(),
    }
}

/// Data from the smooth model (the limit rtol → 0) plus noise.
fn data(seed: u64) -> MeasuredData {
    let mut truth = operator(0.0);
    truth.offset = 0.5;
    truth.add_contact(TRUE_POSITION_M, TRUE_LEVEL);
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let noise = Normal::new(0.0, SIGMA).unwrap();
    let values: Vec<f64> = truth
        .signal()
        .into_iter()
        .map(|v| v + noise.sample(&mut rng))
        .collect();
    MeasuredData {
        file: "synthetic".into(),
        time_s: truth.times.clone(),
        voltage_v: vec![0.0; values.len()],
        channels: vec![MeasuredChannel {
            channel: Channel::Current,
            values,
            sigma: SIGMA,
        }],
    }
}

fn run(factor: f64, seed: u64) -> drillprobe::inverse::LocalizationReport<BumpParameter> {
    let settings = LocalizationSettings {
        level_max_n_m: 1.0,
        stalled_rtol_factor: factor,
        ..LocalizationSettings::default()
    };
    run_with(1e-6, &settings, seed)
}

fn run_with(
    rtol: f64,
    settings: &LocalizationSettings,
    seed: u64,
) -> drillprobe::inverse::LocalizationReport<BumpParameter> {
    let nuisance = vec![Unknown {
        parameter: BumpParameter::Offset,
        initial: 0.3,
        lower: 1e-3,
        upper: 10.0,
    }];
    localize(
        &operator(rtol),
        None,
        data(seed),
        nuisance,
        None,
        settings,
        &|_| {},
    )
}

#[test]
fn a_refinement_stopped_by_a_rough_misfit_converges_at_tighter_tolerances() {
    let mut stalled = 0;
    for seed in 1..=8 {
        let without = run(1.0, seed);
        let with = run(0.01, seed);
        let best_without = &without.refinements[0];
        if best_without.fit.status.is_converged() {
            // nothing to retry: the retry must not run and the answer must not change
            assert!(with.tolerance_retry.is_none(), "seed {seed}");
            assert_eq!(with.refinements[0].fit.estimate, best_without.fit.estimate);
            continue;
        }
        stalled += 1;
        // without the retry the run fails, and says so
        assert!(without.failed(), "seed {seed}: {:?}", without.issues);
        assert!(without.tolerance_retry.is_none());
        // with it: the retry ran from where the fit stopped, at rtol 1e-8, and was taken
        let retry = with.tolerance_retry.as_ref().expect("the retry ran");
        assert_eq!(retry.rtol, [1e-6, 1e-8]);
        assert!(retry.accepted, "seed {seed}: {retry:?}");
        assert_eq!(retry.stalled_position_m, best_without.fit.estimate[0]);
        assert!(matches!(
            retry.stalled_status,
            FitStatus::NotConverged { .. }
        ));
        let best = &with.refinements[0];
        assert!(
            best.fit.status.is_converged(),
            "seed {seed}: {}",
            best.fit.status
        );
        assert!(!with.failed(), "seed {seed}: {:?}", with.issues);
        // and the answer is the smooth model's: within 3 σ of its interval of the truth
        let c = with.best().expect("a contact is reported");
        assert!(
            (c.position_m - TRUE_POSITION_M).abs() <= 3.0 * c.position.std,
            "seed {seed}: {} ± {}",
            c.position_m,
            c.position.std
        );
        assert!(c.position.low <= c.position_m && c.position_m <= c.position.high);
    }
    assert!(
        stalled >= 2,
        "{stalled} of 8 seeds stalled at rtol 1e-6: the sensitivity error no longer tests the retry"
    );
}

#[test]
fn the_dense_profile_walked_to_the_threshold_gives_the_window_s_interval_in_fewer_fits() {
    for (seed, spacing_m) in [(1, 0.002), (2, 0.004), (3, 0.008)] {
        // 21 points about the estimate; σ(x_c) is about 3 mm here, so the χ²₁ set spans a few
        // spacings and the window reaches well past it on both sides
        let window = LocalizationSettings {
            level_max_n_m: 1.0,
            zoom_points: 21,
            zoom_half_width: 10.0 * spacing_m / LENGTH,
            zoom_iterations: 6,
            zoom_when: ZoomWhen::Always,
            ..LocalizationSettings::default()
        };
        let walked = LocalizationSettings {
            zoom_extent: ZoomExtent::Threshold,
            ..window.clone()
        };
        let (a, b) = (run_with(0.0, &window, seed), run_with(0.0, &walked, seed));
        let (ca, cb) = (a.best().expect("a contact"), b.best().expect("a contact"));
        assert_eq!(a.zoom.len(), 21, "seed {seed}");
        assert!(
            b.zoom.len() < a.zoom.len(),
            "seed {seed}: {} points walked",
            b.zoom.len()
        );
        // the same χ²₁ set: the walk stopped only past the threshold where the profile rises
        assert!(
            (ca.position.low - cb.position.low).abs() < 1e-12
                && (ca.position.high - cb.position.high).abs() < 1e-12,
            "seed {seed}: window [{}, {}] vs walked [{}, {}]",
            ca.position.low,
            ca.position.high,
            cb.position.low,
            cb.position.high
        );
        // and each side ends on a point past the threshold
        let s2 = b.detection.unwrap().residual_variance;
        let p_min = b
            .zoom
            .iter()
            .map(|p| p.fit.cost)
            .fold(f64::INFINITY, f64::min);
        for end in [&b.zoom[0], &b.zoom[b.zoom.len() - 1]] {
            assert!(2.0 * (end.fit.cost - p_min) / s2 > 3.84, "seed {seed}");
        }
        assert!(
            ca.position.low <= TRUE_POSITION_M + 0.02 && TRUE_POSITION_M - 0.02 <= ca.position.high
        );
    }
}

/// The retry of a stalled best runs beside the misfit profile and, once taken, solves its
/// interval there: the finer reference is solved once, at the retried estimate, and the
/// estimate's sensitivities are the retried fit's own (at the tighter tolerance), not solved
/// again.
#[test]
fn a_taken_retry_solves_the_finer_reference_once_at_its_estimate() {
    let settings = LocalizationSettings {
        level_max_n_m: 1.0,
        stalled_rtol_factor: 0.01,
        ..LocalizationSettings::default()
    };
    let nuisance = vec![Unknown {
        parameter: BumpParameter::Offset,
        initial: 0.3,
        lower: 1e-3,
        upper: 10.0,
    }];
    let mut retried = 0;
    for seed in 1..=8 {
        let reference = operator(0.0);
        let report = localize(
            &operator(1e-6),
            Some(&reference),
            data(seed),
            nuisance.clone(),
            None,
            &settings,
            &|_| {},
        );
        let Some(retry) = &report.tolerance_retry else {
            continue;
        };
        retried += 1;
        assert!(retry.accepted, "seed {seed}: {retry:?}");
        let best = &report.refinements[0];
        let c = report.best().expect("a contact is reported");
        assert_eq!(c.position_m, best.fit.estimate[0]);
        let solved = reference.plain_solves.lock().unwrap().clone();
        assert_eq!(
            solved,
            vec![vec![(best.fit.estimate[0], best.fit.estimate[1])]],
            "seed {seed}: the reference's solves"
        );
        let kept = best
            .fit
            .final_point
            .as_ref()
            .expect("the retry keeps its point");
        assert_eq!(kept.relative_tolerance, Some(1e-8));
        assert!(c.position.parts.sandwich > 0.0);
    }
    assert!(retried >= 2, "{retried} of 8 seeds retried");
}
