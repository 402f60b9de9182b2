//! The information limit: the Fisher information of a forward operator's predicted channels and
//! the Cramér–Rao bound it gives, for white Gaussian sensor noise of σ_c per channel.
//!
//! ```text
//! F_qr = Σ_c Σ_k (∂ŷ_c(t_k)/∂p_q)(∂ŷ_c(t_k)/∂p_r) / σ_c²,     Cov(p̂) ⪰ F⁻¹
//! σ_CRB(p_q) = √(F⁻¹)_qq
//! ```
//! No unbiased estimator from these data can do better; evaluated on the *truth* model at the
//! true parameters it is the limit the data set, whatever estimator is used. Parameters not in
//! the list are known (held); listing a nuisance parameter makes the bound pay for it.

use crate::error::NumericalError;
use crate::forward::{Channel, ForwardOperator};
use crate::numerics::linalg::SymmetricPseudoInverse;

/// The Cramér–Rao bound of a set of parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct CramerRao<P> {
    /// The parameters, in order.
    pub parameters: Vec<P>,
    /// Their values [SI].
    pub values: Vec<f64>,
    /// σ_CRB [SI].
    pub std: Vec<f64>,
    /// Correlation matrix of F⁻¹.
    pub correlation: Vec<Vec<f64>>,
    /// λ_max/λ_min of F scaled to relative parameters.
    pub condition_number: f64,
}

/// F⁻¹ at the operator's current parameter values, for channels with noise σ.
pub fn cramer_rao<O: ForwardOperator>(
    operator: &O,
    channels: &[(Channel, f64)],
    wrt: &[O::Parameter],
) -> Result<CramerRao<O::Parameter>, NumericalError> {
    let list: Vec<Channel> = channels.iter().map(|c| c.0).collect();
    let pred = operator
        .predict_with_sensitivities(&list, wrt)
        .map_err(|e| NumericalError::new("Cramér–Rao bound", e.to_string()))?;
    let p = wrt.len();
    let values: Vec<f64> = wrt.iter().map(|q| operator.value(*q)).collect();
    // in relative parameters (p_q ∂/∂p_q), so that the cut and the condition number mean the
    // same for a position in metres and a torque in N·m
    let scale: Vec<f64> = values.iter().map(|v| v.abs().max(1e-300)).collect();
    let f = faer::Mat::from_fn(p, p, |a, b| {
        let mut s = 0.0;
        for (ci, (_, sigma)) in channels.iter().enumerate() {
            let (sa, sb) = (&pred.sensitivities[ci][a], &pred.sensitivities[ci][b]);
            s += sa.iter().zip(sb).map(|(x, y)| x * y).sum::<f64>() / (sigma * sigma);
        }
        s * scale[a] * scale[b]
    });
    let pinv = SymmetricPseudoInverse::new(&f, 1e-14)?;
    let inv = pinv.matrix();
    let std: Vec<f64> = (0..p)
        .map(|a| inv[(a, a)].max(0.0).sqrt() * scale[a])
        .collect();
    let correlation = (0..p)
        .map(|a| {
            (0..p)
                .map(|b| inv[(a, b)] / (inv[(a, a)] * inv[(b, b)]).sqrt().max(1e-300))
                .collect()
        })
        .collect();
    Ok(CramerRao {
        parameters: wrt.to_vec(),
        values,
        std: if pinv.null_directions().is_empty() {
            std
        } else {
            vec![f64::INFINITY; p]
        },
        correlation,
        condition_number: pinv.condition_number(),
    })
}

/// The Hammersley–Chapman–Robbins bound of one parameter: a lower bound on the variance of
/// any unbiased estimator that needs no derivative of the model, from test points a finite
/// step away (Chapman & Robbins 1951), for white Gaussian noise of σ_c per channel:
///
/// ```text
/// σ²_HCR = max_h h² / (exp(‖P⊥ Δμ(h)‖²) − 1),   Δμ_c(t_k; h) = (ŷ_c(t_k; p + h e₀) − ŷ_c(t_k; p)) / σ_c
/// ```
/// P⊥ projects off the span of the other parameters' (weighted) sensitivities: the nuisance
/// moves to explain what it can of the shifted signals (to first order), as in the CRB with
/// the nuisance free. As h → 0 it tends to the CRB; a step of a few elements sees past a
/// mesh's roughness, where the local derivative of a Coulomb breakaway front is not resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct ChapmanRobbins {
    /// σ_HCR of the first parameter [SI].
    pub std: f64,
    /// The step h [SI] that attains it (signed).
    pub step: f64,
    /// Per step tried (signed): h and its bound σ(h) (NaN where the shifted solve failed).
    pub per_step: Vec<(f64, f64)>,
}

/// [`ChapmanRobbins`] of `wrt[0]` with `wrt[1..]` free, at the operator's current values, over
/// the steps ±`steps` (each > 0, SI). Err: the solve at the current values failed; a failed
/// shifted solve only drops its step.
pub fn chapman_robbins<O: ForwardOperator>(
    operator: &O,
    channels: &[(Channel, f64)],
    wrt: &[O::Parameter],
    steps: &[f64],
) -> Result<ChapmanRobbins, NumericalError> {
    use rayon::prelude::*;
    let list: Vec<Channel> = channels.iter().map(|c| c.0).collect();
    let base = operator
        .predict_with_sensitivities(&list, &wrt[1..])
        .map_err(|e| NumericalError::new("Chapman–Robbins bound", e.to_string()))?;
    // the weighted sensitivities of the free parameters by rows (sample × parameter)
    let rows: Vec<Vec<f64>> = channels
        .iter()
        .enumerate()
        .flat_map(|(ci, (_, sigma))| {
            let s = &base.sensitivities[ci];
            (0..base.signals[ci].len())
                .map(|k| s.iter().map(|col| col[k] / sigma).collect::<Vec<f64>>())
                .collect::<Vec<_>>()
        })
        .collect();
    let free = if wrt.len() > 1 {
        Some(SymmetricPseudoInverse::new(
            &crate::numerics::linalg::gram(&rows),
            1e-14,
        )?)
    } else {
        None
    };
    let value = operator.value(wrt[0]);
    let signed: Vec<f64> = steps.iter().flat_map(|&h| [h, -h]).collect();
    let per_step: Vec<(f64, f64)> = signed
        .par_iter()
        .map(|&h| {
            let mut shifted = operator.clone();
            shifted.set_value(wrt[0], value + h);
            let Ok(pred) = shifted.predict(&list) else {
                return (h, f64::NAN);
            };
            let delta: Vec<f64> = channels
                .iter()
                .enumerate()
                .flat_map(|(ci, (_, sigma))| {
                    pred.signals[ci]
                        .iter()
                        .zip(&base.signals[ci])
                        .map(|(a, b)| (a - b) / sigma)
                        .collect::<Vec<_>>()
                })
                .collect();
            let mut distance: f64 = delta.iter().map(|d| d * d).sum();
            if let Some(free) = &free {
                let g = crate::numerics::linalg::gradient(&rows, &delta);
                distance -= free.quadratic_form(&g);
            }
            let distance = distance.max(0.0);
            (h, (h * h / distance.exp_m1()).sqrt())
        })
        .collect();
    let (step, std) = per_step
        .iter()
        .filter(|(_, s)| !s.is_nan())
        .copied()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .ok_or_else(|| {
            NumericalError::new("Chapman–Robbins bound", "every shifted solve failed")
        })?;
    Ok(ChapmanRobbins {
        std,
        step,
        per_step,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forward::{ForwardFailure, ModelParameter, Prediction, SensitivePrediction};

    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    enum Coefficient {
        A,
        B,
    }

    impl ModelParameter for Coefficient {
        fn name(&self) -> &'static str {
            match self {
                Self::A => "a",
                Self::B => "b",
            }
        }
        fn symbol(&self) -> &'static str {
            self.name()
        }
        fn unit(&self) -> &'static str {
            "1"
        }
    }

    /// ŷ(t) = a sin t + b t on one channel, or (`step`) a step at t = a (a model whose
    /// derivative in a is zero almost everywhere: a mesh's breakaway front in one line).
    #[derive(Debug, Clone)]
    struct Toy {
        t: Vec<f64>,
        a: f64,
        b: f64,
        step: bool,
    }

    impl Toy {
        fn signal(&self) -> Vec<f64> {
            self.t
                .iter()
                .map(|&t| {
                    if self.step {
                        f64::from(u8::from(t >= self.a)) + self.b * t
                    } else {
                        self.a * t.sin() + self.b * t
                    }
                })
                .collect()
        }
    }

    impl ForwardOperator for Toy {
        type Parameter = Coefficient;
        fn label(&self) -> String {
            "toy".into()
        }
        fn sample_times_s(&self) -> &[f64] {
            &self.t
        }
        fn set_sample_times_s(&mut self, times_s: Vec<f64>) {
            self.t = times_s;
        }
        fn channels(&self) -> Vec<Channel> {
            vec![Channel::Current]
        }
        fn value(&self, p: Coefficient) -> f64 {
            match p {
                Coefficient::A => self.a,
                Coefficient::B => self.b,
            }
        }
        fn set_value(&mut self, p: Coefficient, value: f64) {
            match p {
                Coefficient::A => self.a = value,
                Coefficient::B => self.b = value,
            }
        }
        fn predict(&self, _: &[Channel]) -> Result<Prediction, ForwardFailure> {
            Ok(Prediction {
                signals: vec![self.signal()],
            })
        }
        fn predict_with_sensitivities(
            &self,
            _: &[Channel],
            wrt: &[Coefficient],
        ) -> Result<SensitivePrediction, ForwardFailure> {
            let sens = wrt
                .iter()
                .map(|p| match (p, self.step) {
                    (Coefficient::A, true) => vec![0.0; self.t.len()],
                    (Coefficient::A, false) => self.t.iter().map(|t| t.sin()).collect(),
                    (Coefficient::B, _) => self.t.clone(),
                })
                .collect();
            Ok(SensitivePrediction {
                signals: vec![self.signal()],
                sensitivities: vec![sens],
            })
        }
    }

    fn toy(step: bool) -> Toy {
        Toy {
            t: (0..400).map(|k| 0.01 * k as f64).collect(),
            a: if step { 1.503 } else { 2.0 },
            b: 0.3,
            step,
        }
    }

    /// On a linear model the bound is h²/expm1(h² F) with F the Fisher information of a with
    /// b free (its Schur complement), and tends to the CRB as h → 0.
    #[test]
    fn on_a_linear_model_the_bound_is_analytic_and_tends_to_the_crb() {
        let op = toy(false);
        let sigma = 0.05;
        let channels = [(Channel::Current, sigma)];
        let wrt = [Coefficient::A, Coefficient::B];
        let (s, t): (Vec<f64>, Vec<f64>) = op.t.iter().map(|&t| (t.sin(), t)).unzip();
        let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(a, b)| a * b).sum::<f64>();
        let schur = (dot(&s, &s) - dot(&s, &t).powi(2) / dot(&t, &t)) / (sigma * sigma);
        for h in [0.001, 0.003, 0.01] {
            let hcr = chapman_robbins(&op, &channels, &wrt, &[h]).unwrap();
            let want = (h * h / (h * h * schur).exp_m1()).sqrt();
            assert!(
                (hcr.std - want).abs() < 1e-9 * want,
                "h {h}: {} against {want}",
                hcr.std
            );
            assert_eq!(hcr.per_step.len(), 2);
        }
        let crb = cramer_rao(&op, &channels, &wrt).unwrap().std[0];
        let small = chapman_robbins(&op, &channels, &wrt, &[1e-6]).unwrap().std;
        assert!((small - crb).abs() < 1e-6 * crb, "{small} against {crb}");
        // the largest over several steps is the smallest step's here (h²/expm1 falls with h)
        let several = chapman_robbins(&op, &channels, &wrt, &[1e-6, 0.003, 0.01]).unwrap();
        assert_eq!(several.std, small);
        assert_eq!(several.step.abs(), 1e-6);
    }

    /// Where the local derivative is zero (a step's position between samples), the CRB is
    /// infinite and the bound from finite steps is finite: the step moves past samples. A test
    /// point the data cannot tell from the truth gives an infinite bound, as it must.
    #[test]
    fn where_the_derivative_vanishes_the_bound_stays_finite() {
        let op = toy(true);
        let channels = [(Channel::Current, 0.5)];
        let wrt = [Coefficient::A, Coefficient::B];
        assert!(cramer_rao(&op, &channels, &wrt).unwrap().std[0].is_infinite());
        let hcr = chapman_robbins(&op, &channels, &wrt, &[0.02, 0.05]).unwrap();
        assert!(hcr.std.is_finite() && hcr.std > 0.0, "{hcr:?}");
        // a step shorter than the sample spacing that crosses no sample sees nothing
        let none = chapman_robbins(&op, &channels, &wrt, &[0.001]).unwrap();
        assert!(none.std.is_infinite(), "{none:?}");
    }
}
