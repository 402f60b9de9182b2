//! The UFRJ rig ([`crate::rig`]) as a forward operator: the measured top speed and weight on
//! bit of a window drive the one-degree-of-freedom bit; it predicts the bit speed and the
//! torque sensor's reading, with forward sensitivities (diffsol's BDF) to every
//! [`RigParameter`], the initial twist included.

use crate::error::NumericalError;
use crate::forward::{
    Channel, ConvexStart, ForwardFailure, ForwardOperator, ModelParameter, Prediction,
    SensitivePrediction, Unknown,
};
use crate::measurement::MeasuredData;
use crate::numerics::ode::{
    integrate_ode, integrate_with_sensitivities, IntegratorSettings, SensitivityProblem,
};
use crate::rig::{self, RigInput, RigModel, RigParameter};

impl ModelParameter for RigParameter {
    fn name(&self) -> &'static str {
        match self {
            Self::ShaftStiffness => "shaft_stiffness_n_m_per_rad",
            Self::BitInertia => "bit_inertia_kg_m2",
            Self::ShaftDamping => "shaft_damping_n_m_s_per_rad",
            Self::FrictionRadius => "friction_radius_m",
            Self::DynamicRatio => "dynamic_ratio",
            Self::ThresholdSpeed => "threshold_speed_rad_s",
            Self::BitViscousDamping => "bit_viscous_damping_n_m_s_per_rad",
            Self::InitialTwist => "initial_twist_rad",
        }
    }
    fn symbol(&self) -> &'static str {
        match self {
            Self::ShaftStiffness => "k",
            Self::BitInertia => "J",
            Self::ShaftDamping => "c",
            Self::FrictionRadius => "μ_s",
            Self::DynamicRatio => "r",
            Self::ThresholdSpeed => "ω_th",
            Self::BitViscousDamping => "c_b",
            Self::InitialTwist => "φ0",
        }
    }
    fn unit(&self) -> &'static str {
        match self {
            Self::ShaftStiffness => "N·m/rad",
            Self::BitInertia => "kg·m²",
            Self::ShaftDamping | Self::BitViscousDamping => "N·m·s/rad",
            Self::FrictionRadius => "m",
            Self::DynamicRatio => "-",
            Self::ThresholdSpeed => "rad/s",
            Self::InitialTwist => "rad",
        }
    }
}

impl RigParameter {
    /// From a study file's name.
    pub fn from_name(name: &str) -> Option<Self> {
        use crate::forward::ModelParameter;
        Self::ALL.into_iter().find(|p| p.name() == name)
    }
}

/// The rig over one window (module docs).
#[derive(Debug, Clone)]
pub struct RigOperator {
    /// The model.
    pub model: RigModel,
    /// The window's measured inputs (their first time is t0).
    pub input: RigInput,
    /// ω_b(t0) [rad/s] (the measured bit speed there).
    pub initial_bit_speed_rad_s: f64,
    /// φ(t0) [rad].
    pub initial_twist_rad: f64,
    /// Output times [s] (the first may be t0).
    pub times_s: Vec<f64>,
    /// Integrator settings.
    pub settings: IntegratorSettings,
    /// What the torque channel reads.
    pub torque_sensor: TorqueSensor,
}

/// What a rig's torque channel reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TorqueSensor {
    /// The torque the shaft passes to the bit, T_s = k φ + c (ω_top − ω_b) (a sensor above
    /// the bit).
    #[default]
    Shaft,
    /// The bit–rock friction torque T_f(ω_b, W) (a sensor under the friction surface).
    BitFriction,
}

impl TorqueSensor {
    /// The name a study file uses.
    pub fn name(self) -> &'static str {
        match self {
            Self::Shaft => "shaft",
            Self::BitFriction => "bit_friction",
        }
    }
}

impl RigOperator {
    /// The operator on `input` sampled at its own times; φ(t0) from the sensor torque at t0
    /// (T_s = k φ + c (ω_top − ω_b)), ω_b(t0) the measured one.
    pub fn new(
        model: RigModel,
        input: RigInput,
        bit_speed0_rad_s: f64,
        torque0_n_m: f64,
        settings: IntegratorSettings,
    ) -> Self {
        let times_s = input.time_s.to_vec();
        let (wt, _) = input.at(times_s[0]);
        let twist = (torque0_n_m - model.shaft_damping_n_m_s_per_rad * (wt - bit_speed0_rad_s))
            / model.shaft_stiffness_n_m_per_rad;
        Self {
            model,
            input,
            initial_bit_speed_rad_s: bit_speed0_rad_s,
            initial_twist_rad: twist,
            times_s,
            settings,
            torque_sensor: TorqueSensor::Shaft,
        }
    }

    /// The same operator with the torque channel reading `sensor` (the initial twist from
    /// the shaft's balance with the measured torque either way).
    pub fn with_sensor(mut self, sensor: TorqueSensor) -> Self {
        self.torque_sensor = sensor;
        self
    }

    fn t0(&self) -> f64 {
        self.input.time_s[0]
    }

    /// The output times after t0 (the integrator's) and whether the first output is t0.
    fn eval_times(&self) -> (Vec<f64>, bool) {
        let t0 = self.t0();
        let at_start = self.times_s.first().is_some_and(|t| *t <= t0);
        let rest = self.times_s.iter().copied().filter(|t| *t > t0).collect();
        (rest, at_start)
    }

    fn output(&self, c: Channel, t: f64, y: &[f64]) -> f64 {
        match c {
            Channel::BitTorque => match self.torque_sensor {
                TorqueSensor::Shaft => rig::shaft_torque(&self.model, &self.input, t, y),
                TorqueSensor::BitFriction => self.model.friction(y[1], self.input.at(t).1).0,
            },
            _ => y[1],
        }
    }

    /// ∂output/∂p given the state's sensitivity s (the torque's explicit dependence on k, c).
    fn output_derivative(&self, c: Channel, p: RigParameter, t: f64, y: &[f64], s: &[f64]) -> f64 {
        match c {
            Channel::BitTorque if self.torque_sensor == TorqueSensor::BitFriction => {
                let weight = self.input.at(t).1;
                self.model.friction(y[1], weight).1 * s[1]
                    + self.model.friction_derivative(p, y[1], weight)
            }
            Channel::BitTorque => {
                let m = &self.model;
                let (wt, _) = self.input.at(t);
                let explicit = match p {
                    RigParameter::ShaftStiffness => y[0],
                    RigParameter::ShaftDamping => wt - y[1],
                    _ => 0.0,
                };
                explicit + m.shaft_stiffness_n_m_per_rad * s[0]
                    - m.shaft_damping_n_m_s_per_rad * s[1]
            }
            _ => s[1],
        }
    }

    fn y0(&self) -> [f64; 2] {
        [self.initial_twist_rad, self.initial_bit_speed_rad_s]
    }
}

/// Least squares ‖A x − b‖ by the normal equations (a few columns, many rows).
pub(crate) fn least_squares(cols: &[Vec<f64>], b: &[f64]) -> Option<Vec<f64>> {
    use faer::linalg::solvers::Solve;
    let m = cols.len();
    let h = faer::Mat::from_fn(m, m, |i, j| {
        cols[i]
            .iter()
            .zip(&cols[j])
            .map(|(a, c)| a * c)
            .sum::<f64>()
    });
    let g = faer::Mat::from_fn(m, 1, |i, _| {
        cols[i].iter().zip(b).map(|(a, c)| a * c).sum::<f64>()
    });
    let x = h.full_piv_lu().solve(&g);
    let v: Vec<f64> = (0..m).map(|i| x[(i, 0)]).collect();
    v.iter().all(|x| x.is_finite()).then_some(v)
}

impl RigOperator {
    /// The equation-error estimate (module docs of [`crate::rig`]): the measured torque is
    /// linear in (k, k φ0, c) given the twist integrated from the measured speeds, and the
    /// bit's balance J dω_b/dt = T_s − W [a tanh(ω_b/ω_ε) + b tanh(ω_b/ω_ε) e^{−(ω_b/ω_th)²}]
    /// − c_b ω_b is linear in (J, a, b, c_b) at the current ω_th (μ_s = a + b, r = a/μ_s);
    /// the bit speed smoothed over 11 samples in the balance (its noise would bias the law's
    /// columns near ω = 0), dω_b/dt by central differences of it.
    fn equation_error(
        &self,
        data: &MeasuredData,
        unknowns: &[Unknown<RigParameter>],
        current: &[f64],
    ) -> Result<ConvexStart, NumericalError> {
        let fail = |r: &str| NumericalError::new("rig equation-error start", r);
        let get = |c: Channel| {
            data.channels
                .iter()
                .find(|m| m.channel == c)
                .map(|m| &m.values)
        };
        let (Some(w), Some(q)) = (get(Channel::BitSpeed), get(Channel::BitTorque)) else {
            return Err(fail("needs the bit speed and the torque"));
        };
        let t = &data.time_s;
        let n = t.len();
        if n < 50 {
            return Err(fail("fewer than 50 samples"));
        }
        let u: Vec<f64> = (0..n).map(|k| self.input.at(t[k]).0 - w[k]).collect();
        let mut twist = vec![0.0; n];
        for k in 1..n {
            twist[k] = twist[k - 1] + 0.5 * (u[k] + u[k - 1]) * (t[k] - t[k - 1]);
        }
        let h = 5;
        let smooth: Vec<f64> = (0..n)
            .map(|i| {
                let (a, b) = (i.saturating_sub(h), (i + h + 1).min(n));
                w[a..b].iter().sum::<f64>() / (b - a) as f64
            })
            .collect();
        let rows: Vec<usize> = (h + 1..n - h - 1).collect();
        let dw: Vec<f64> = rows
            .iter()
            .map(|&i| (smooth[i + 1] - smooth[i - 1]) / (t[i + 1] - t[i - 1]))
            .collect();
        let m = &self.model;
        let has = |p: RigParameter| unknowns.iter().any(|x| x.parameter == p);
        let value_of = |p: RigParameter| {
            unknowns
                .iter()
                .position(|x| x.parameter == p)
                .map_or(self.value(p), |i| current[i])
        };
        let wth = value_of(RigParameter::ThresholdSpeed);
        let tanh =
            |i: usize| (smooth[i] / m.regularization_speed_rad_s).tanh() * self.input.at(t[i]).1;
        let mut cols = vec![dw, rows.iter().map(|&i| tanh(i)).collect::<Vec<f64>>()];
        let stribeck = has(RigParameter::DynamicRatio);
        if stribeck {
            cols.push(
                rows.iter()
                    .map(|&i| tanh(i) * (-(smooth[i] / wth).powi(2)).exp())
                    .collect(),
            );
        }
        let viscous = has(RigParameter::BitViscousDamping);
        if viscous {
            cols.push(rows.iter().map(|&i| smooth[i]).collect());
        }
        let rhs: Vec<f64> = rows.iter().map(|&i| q[i]).collect();
        let (k, phi0, c, inertia, x) = match self.torque_sensor {
            TorqueSensor::Shaft => {
                let kc = least_squares(&[twist.clone(), vec![1.0; n], u.clone()], q)
                    .ok_or_else(|| fail("singular torque equation"))?;
                let x =
                    least_squares(&cols, &rhs).ok_or_else(|| fail("singular balance equation"))?;
                (kc[0], kc[1] / kc[0], kc[2], x[0], x[1..].to_vec())
            }
            TorqueSensor::BitFriction => {
                // the law from the torque itself; the shaft from the balance with it
                let law = least_squares(&cols[1..], &rhs)
                    .ok_or_else(|| fail("singular friction regression"))?;
                let balance = [
                    cols[0].clone(),
                    rows.iter().map(|&i| -twist[i]).collect(),
                    vec![-1.0; rows.len()],
                    rows.iter().map(|&i| -u[i]).collect(),
                ];
                let minus: Vec<f64> = rhs.iter().map(|v| -v).collect();
                let x = least_squares(&balance, &minus)
                    .ok_or_else(|| fail("singular balance equation"))?;
                (x[1], x[2] / x[1], x[3], x[0], law)
            }
        };
        let a = x[0];
        let b = if stribeck { x[1] } else { 0.0 };
        let mu = a + b;
        let mut values = current.to_vec();
        for (i, un) in unknowns.iter().enumerate() {
            let v = match un.parameter {
                RigParameter::ShaftStiffness => k,
                RigParameter::ShaftDamping => c,
                RigParameter::InitialTwist => phi0,
                RigParameter::BitInertia => inertia,
                RigParameter::FrictionRadius => mu,
                RigParameter::DynamicRatio => a / mu,
                RigParameter::BitViscousDamping => x[x.len() - 1],
                RigParameter::ThresholdSpeed => current[i],
            };
            // a value outside the bounds (or not finite) keeps the current one
            if v.is_finite() && v >= un.lower && v <= un.upper {
                values[i] = v;
            }
        }
        Ok(ConvexStart {
            values,
            equations: n + rows.len(),
            full_accuracy: true,
        })
    }
}

impl ForwardOperator for RigOperator {
    type Parameter = RigParameter;

    fn label(&self) -> String {
        "rig_1dof".into()
    }

    fn sample_times_s(&self) -> &[f64] {
        &self.times_s
    }

    fn set_sample_times_s(&mut self, times_s: Vec<f64>) {
        self.times_s = times_s;
    }

    fn channels(&self) -> Vec<Channel> {
        Channel::RIG.to_vec()
    }

    fn integrator_settings(&self) -> Option<&IntegratorSettings> {
        Some(&self.settings)
    }

    fn integrator_settings_mut(&mut self) -> Option<&mut IntegratorSettings> {
        Some(&mut self.settings)
    }

    fn convex_start(
        &self,
        data: &MeasuredData,
        unknowns: &[Unknown<RigParameter>],
        current: &[f64],
    ) -> Option<Result<ConvexStart, NumericalError>> {
        Some(self.equation_error(data, unknowns, current))
    }

    fn value(&self, p: RigParameter) -> f64 {
        match p {
            RigParameter::InitialTwist => self.initial_twist_rad,
            _ => self.model.value(p),
        }
    }

    fn set_value(&mut self, p: RigParameter, value: f64) {
        match p {
            RigParameter::InitialTwist => self.initial_twist_rad = value,
            _ => self.model.set(p, value),
        }
    }

    fn predict(&self, channels: &[Channel]) -> Result<Prediction, ForwardFailure> {
        let (rest, at_start) = self.eval_times();
        let (m1, i1, m2, i2) = (
            self.model,
            self.input.clone(),
            self.model,
            self.input.clone(),
        );
        let y0 = self.y0();
        let sol = integrate_ode(
            self.t0(),
            &y0,
            &rest,
            move |t, y, dy| rig::rhs(&m1, &i1, t, y, dy),
            move |t, y, v, out| rig::jacobian_times(&m2, &i2, t, y, v, out),
            self.settings,
        );
        if let Some(f) = sol.failure {
            return Err(ForwardFailure {
                time_s: f.time_s,
                reason: f.reason,
            });
        }
        let states: Vec<Vec<f64>> = at_start
            .then(|| y0.to_vec())
            .into_iter()
            .chain(sol.states)
            .collect();
        let signals = channels
            .iter()
            .map(|&c| {
                self.times_s
                    .iter()
                    .zip(&states)
                    .map(|(&t, y)| self.output(c, t, y))
                    .collect()
            })
            .collect();
        Ok(Prediction { signals })
    }

    fn predict_with_sensitivities(
        &self,
        channels: &[Channel],
        wrt: &[RigParameter],
    ) -> Result<SensitivePrediction, ForwardFailure> {
        let (rest, at_start) = self.eval_times();
        let y0 = self.y0();
        let s0: Vec<Vec<f64>> = wrt
            .iter()
            .map(|p| match p {
                RigParameter::InitialTwist => vec![1.0, 0.0],
                _ => vec![0.0, 0.0],
            })
            .collect();
        let values: Vec<f64> = wrt.iter().map(|p| self.value(*p)).collect();
        let (m1, i1, m2, i2, m3, i3) = (
            self.model,
            self.input.clone(),
            self.model,
            self.input.clone(),
            self.model,
            self.input.clone(),
        );
        let params = wrt.to_vec();
        let sol = integrate_with_sensitivities(
            SensitivityProblem {
                t0: self.t0(),
                y0: &y0,
                s0: &s0,
                parameters: &values,
            },
            &rest,
            move |t, y, dy| rig::rhs(&m1, &i1, t, y, dy),
            move |t, y, v, out| rig::jacobian_times(&m2, &i2, t, y, v, out),
            move |k, t, y, out| rig::parameter_derivative(&m3, &i3, params[k], t, y, out),
            self.settings,
        )
        .map_err(|reason| ForwardFailure {
            time_s: self.t0(),
            reason,
        })?;
        let mut states = Vec::with_capacity(self.times_s.len());
        let mut sens = Vec::with_capacity(self.times_s.len());
        if at_start {
            states.push(y0.to_vec());
            sens.push(s0.clone());
        }
        states.extend(sol.states);
        sens.extend(sol.sensitivities);
        let mut signals = Vec::with_capacity(channels.len());
        let mut sensitivities = Vec::with_capacity(channels.len());
        for &c in channels {
            let at = |k: usize| (self.times_s[k], &states[k]);
            signals.push(
                (0..self.times_s.len())
                    .map(|k| {
                        let (t, y) = at(k);
                        self.output(c, t, y)
                    })
                    .collect(),
            );
            sensitivities.push(
                wrt.iter()
                    .enumerate()
                    .map(|(q, &p)| {
                        (0..self.times_s.len())
                            .map(|k| {
                                let (t, y) = at(k);
                                self.output_derivative(c, p, t, y, &sens[k][q])
                            })
                            .collect()
                    })
                    .collect(),
            );
        }
        Ok(SensitivePrediction {
            signals,
            sensitivities,
        })
    }
}
