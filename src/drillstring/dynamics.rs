//! The closed loop of a string: the finite-element chain, the top drive with its PI speed
//! controller, wall friction on every node and tight spots.
//!
//! States y = [θ_0 … θ_{n−1}, ω_0 … ω_{n−1}, z] (node angles, node speeds, the controller's
//! integral z = ∫e dt), optionally followed by three work integrals (drive work, friction
//! dissipation, damping dissipation) for the energy ledger.
//! ```text
//! M_i ω̇_i = −(Kθ)_i − c_i ω_i − F_i f(ω_i) − Σ_s φ_{s,i} T_s f(ω(d_s)) + δ_{i0} τ
//! τ = sat_{±τmax}(k_p e + k_i z),  e = Ω_set(t) − ω_0,  ż = e (0 while saturated outward)
//! ```
//! with M_0 including the top drive, F_i the node's static wall friction (μ_s N' r_o
//! integrated), T_s a tight spot's static level at depth d_s, φ_{s,i} the linear shape
//! functions of its element (ω(d_s) = Σ_i φ_{s,i} ω_i, see [`super::chain`]) and f the
//! Coulomb–Stribeck shape ([`super::wall_friction`]). Surface signals: τ (the drive torque)
//! and ω_0.

use faer::complex::Complex;

use super::chain::{ChainSpot, StringChain};
use super::wall_friction::{CoulombStribeck, SpeedFrictionLaw};
use super::TopDrive;
use crate::error::{ModelError, NumericalError};
use crate::numerics::imex::{integrate_imex, ImexSettings, SplitSystem};
use crate::simulate::{
    integrate_ode, integrate_ode_controlling, IntegrationStatus, IntegratorCounters,
    IntegratorSettings, OdeMethod,
};

/// A set-point program: piecewise linear through (t, Ω) points, constant outside; a repeated
/// time is a step.
#[derive(Debug, Clone, PartialEq)]
pub struct SetpointProgram {
    /// (time [s], speed [rad/s]), times non-decreasing.
    pub points: Vec<(f64, f64)>,
}

impl SetpointProgram {
    /// A ramp from 0 at t = 0 to `speed_rad_s` at `ramp_s`, then constant.
    pub fn ramp(speed_rad_s: f64, ramp_s: f64) -> Self {
        Self {
            points: vec![(0.0, 0.0), (ramp_s, speed_rad_s)],
        }
    }

    /// Constant speed.
    pub fn constant(speed_rad_s: f64) -> Self {
        Self {
            points: vec![(0.0, speed_rad_s)],
        }
    }

    /// Rejects an empty program, non-finite values or decreasing times.
    pub fn validate(&self) -> Result<(), ModelError> {
        if self.points.is_empty() {
            return Err(ModelError::invalid(
                "setpoint.points",
                0.0,
                "needs at least one point",
            ));
        }
        for w in self.points.windows(2) {
            if w[1].0 < w[0].0 {
                return Err(ModelError::invalid(
                    "setpoint.time_s",
                    w[1].0,
                    "times must not decrease",
                ));
            }
        }
        for (t, v) in &self.points {
            if !(t.is_finite() && v.is_finite()) {
                return Err(ModelError::invalid("setpoint", *v, "values must be finite"));
            }
        }
        Ok(())
    }

    /// Ω_set(t) [rad/s] (right-continuous at steps).
    pub fn at(&self, t: f64) -> f64 {
        let p = &self.points;
        if t < p[0].0 {
            return p[0].1;
        }
        let mut k = p.len() - 1;
        while k > 0 && p[k].0 > t {
            k -= 1;
        }
        if k + 1 < p.len() && p[k + 1].0 > p[k].0 {
            let w = (t - p[k].0) / (p[k + 1].0 - p[k].0);
            p[k].1 + w * (p[k + 1].1 - p[k].1)
        } else {
            p[k].1
        }
    }

    /// Times where the program has a kink or step (phase boundaries of the integration).
    pub fn breakpoints(&self) -> Vec<f64> {
        self.points.iter().map(|p| p.0).collect()
    }
}

/// The PI speed controller with its torque limit at surface speed ω_0 and integral z:
/// (τ, whether the integral runs, ∂τ/∂ω_0, ∂τ/∂z); τ = sat_{±τmax}(k_p e + k_i z), e = Ω_set − ω_0,
/// the integral stopped while saturated outward (conditional integration).
pub fn pi_controller(
    drive: &TopDrive,
    setpoint: &SetpointProgram,
    t: f64,
    surface_speed_rad_s: f64,
    integral: f64,
) -> (f64, bool, f64, f64) {
    let e = setpoint.at(t) - surface_speed_rad_s;
    let raw =
        drive.proportional_gain_n_m_s_per_rad * e + drive.integral_gain_n_m_per_rad * integral;
    let lim = drive.torque_limit_n_m;
    if raw.abs() <= lim {
        (
            raw,
            true,
            -drive.proportional_gain_n_m_s_per_rad,
            drive.integral_gain_n_m_per_rad,
        )
    } else {
        (lim.copysign(raw), e * raw < 0.0, 0.0, 0.0)
    }
}

/// A closed loop seen from the surface: what [`simulate_loop_with_sensitivities`] and the
/// string operator need of the FE chain ([`StringDynamics`]) and of the modal operator
/// ([`super::modal::ModalStringDynamics`]).
pub trait SurfaceLoop: Clone + Send + Sync + 'static {
    /// Number of states.
    fn n_states(&self) -> usize;
    /// The set point (its breakpoints split the integration).
    fn setpoint(&self) -> &SetpointProgram;
    /// dy/dt.
    fn rhs(&self, t: f64, y: &[f64], dy: &mut [f64]);
    /// J(t, y)·v.
    fn jacobian_times(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]);
    /// ∂f/∂p at (t, y).
    fn parameter_derivative(&self, p: StringParameter, y: &[f64], out: &mut [f64]);
    /// The surface speed ω_0 (linear in y, so also its sensitivity from a state sensitivity).
    fn surface_speed(&self, y: &[f64]) -> f64;
    /// The drive torque [N·m].
    fn surface_torque_n_m(&self, t: f64, y: &[f64]) -> f64;
    /// ∂τ/∂y·s.
    fn surface_torque_sensitivity(&self, t: f64, y: &[f64], s: &[f64]) -> f64;
    /// The augmented system's right-hand side: dy = f(t, y) and, for every parameter q,
    /// ds_q = J(t, y) s_q + ∂f/∂p_q, with `sens` and `dsens` the n_states-long blocks of the
    /// parameters in order. This default calls [`Self::rhs`], [`Self::jacobian_times`] and
    /// [`Self::parameter_derivative`]; a loop can share the work that depends on (t, y) only.
    fn augmented_rhs(
        &self,
        t: f64,
        y: &[f64],
        params: &[StringParameter],
        sens: &[f64],
        dy: &mut [f64],
        dsens: &mut [f64],
    ) {
        generic_augmented_rhs(self, t, y, params, sens, dy, dsens)
    }
    /// The loop split for the IMEX method ([`crate::numerics::imex`]) with sensitivities to
    /// `params`; a loop without one says why.
    fn imex_split(&self, _params: &[StringParameter]) -> Result<Box<dyn SplitSystem + '_>, String> {
        Err("the IMEX method is implemented for the FE chain only".into())
    }
}

/// [`SurfaceLoop::augmented_rhs`] from the loop's rhs, J·v and ∂f/∂p, one parameter at a time.
fn generic_augmented_rhs<L: SurfaceLoop>(
    model: &L,
    t: f64,
    y: &[f64],
    params: &[StringParameter],
    sens: &[f64],
    dy: &mut [f64],
    dsens: &mut [f64],
) {
    model.rhs(t, y, dy);
    let m = model.n_states();
    let mut col = vec![0.0; m];
    for (q, p) in params.iter().enumerate() {
        let block = &mut dsens[q * m..(q + 1) * m];
        model.jacobian_times(t, y, &sens[q * m..(q + 1) * m], block);
        model.parameter_derivative(*p, y, &mut col);
        for (o, c) in block.iter_mut().zip(&col) {
            *o += c;
        }
    }
}

/// Integrates a loop's state and its forward sensitivities to `params` together (the augmented
/// system s_q' = J s_q + ∂f/∂p_q) from `start` = (y0, ∂y0/∂p) or from rest (s(0) = 0: rest
/// does not depend on p), split at the set point's breakpoints, and samples both at `times_s`
/// (> 0, increasing). Meant for Tsit45 (explicit: the augmented Jacobian is not needed); with
/// BDF the Newton matrix is the block-diagonal approximation. Unless
/// `settings.sensitivity_error_control`, only the state takes part in the error test: Tsit45
/// then takes the steps of the run without sensitivities, and the sensitivities are the exact
/// derivatives of those steps (the same Runge–Kutta scheme on the variational equations).
#[allow(clippy::type_complexity)]
pub fn simulate_loop_with_sensitivities<L: SurfaceLoop>(
    model: &L,
    params: &[StringParameter],
    times_s: &[f64],
    settings: IntegratorSettings,
    start: Option<(&[f64], &[Vec<f64>])>,
) -> Result<(Vec<Vec<f64>>, Vec<Vec<Vec<f64>>>, IntegratorCounters), (f64, String)> {
    let m = model.n_states();
    let np = params.len();
    let mut y = vec![0.0; m * (1 + np)];
    if let Some((y0, s0)) = start {
        y[..m].copy_from_slice(y0);
        for (q, s) in s0.iter().enumerate().take(np) {
            y[m * (1 + q)..m * (2 + q)].copy_from_slice(s);
        }
    }
    let mut bounds: Vec<f64> = model
        .setpoint()
        .breakpoints()
        .into_iter()
        .filter(|&b| b > 0.0 && b < times_s[times_s.len() - 1])
        .collect();
    bounds.push(times_s[times_s.len() - 1]);
    bounds.dedup();
    let mut counters = IntegratorCounters::default();
    let mut states = Vec::with_capacity(times_s.len());
    let mut sens = Vec::with_capacity(times_s.len());
    let (mut t0, mut k) = (0.0, 0);
    let split = match settings.method {
        OdeMethod::Imex => Some(model.imex_split(params).map_err(|e| (0.0, e))?),
        _ => None,
    };
    let controlled = if settings.sensitivity_error_control {
        y.len()
    } else {
        m
    };
    for &t1 in &bounds {
        let mut t_eval: Vec<f64> = times_s[k..]
            .iter()
            .copied()
            .take_while(|&t| t < t1 - 1e-12)
            .collect();
        let inside = t_eval.len();
        t_eval.push(t1);
        let (out, c, failure) = if let Some(split) = &split {
            integrate_imex(
                split.as_ref(),
                t0,
                &y,
                &t_eval,
                imex_settings(&settings, controlled),
            )
        } else {
            let (a, b) = (model.clone(), model.clone());
            let params_a = params.to_vec();
            let rhs = move |t: f64, x: &[f64], d: &mut [f64]| {
                let (state, rest) = x.split_at(m);
                let (d_state, d_rest) = d.split_at_mut(m);
                a.augmented_rhs(t, state, &params_a, rest, d_state, d_rest);
            };
            let jv = move |t: f64, x: &[f64], v: &[f64], out: &mut [f64]| {
                for q in 0..=np {
                    b.jacobian_times(
                        t,
                        &x[..m],
                        &v[q * m..(q + 1) * m],
                        &mut out[q * m..(q + 1) * m],
                    );
                }
            };
            integrate_ode_controlling(t0, &y, &t_eval, rhs, jv, settings, controlled)
        };
        counters.add(&c);
        if let Some(f) = failure {
            return Err(f);
        }
        y = out[out.len() - 1].clone();
        let hit = times_s
            .get(k + inside)
            .is_some_and(|&t| (t - t1).abs() <= 1e-12);
        for row in out.into_iter().take(inside + usize::from(hit)) {
            states.push(row[..m].to_vec());
            sens.push(
                (0..np)
                    .map(|q| row[m * (1 + q)..m * (2 + q)].to_vec())
                    .collect(),
            );
        }
        k += inside + usize::from(hit);
        t0 = t1;
    }
    Ok((states, sens, counters))
}

/// The IMEX integrator's step control from the integrator settings.
fn imex_settings(settings: &IntegratorSettings, controlled: usize) -> ImexSettings {
    ImexSettings {
        rtol: settings.rtol,
        atol: settings.atol,
        max_steps: settings.max_steps,
        controlled,
    }
}

/// What the sensitivities reuse of a right-hand side ([`StringDynamics`]' state rows): per
/// node the law's shape and the slope of friction + damping, per tight spot its friction slope.
struct FrictionSlopes {
    shape: Vec<f64>,
    slope: Vec<f64>,
    spot: Vec<f64>,
}

/// The closed-loop string.
#[derive(Debug, Clone)]
pub struct StringDynamics {
    /// The chain.
    pub chain: StringChain,
    /// The drive.
    pub drive: TopDrive,
    /// The friction shape (wall and tight spots).
    pub law: CoulombStribeck,
    /// The set point.
    pub setpoint: SetpointProgram,
    /// Append the three work integrals to the state.
    pub track_work: bool,
    mass: Vec<f64>,
}

/// The parameters a string's forward sensitivities are taken with respect to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StringParameter {
    /// μ_s, the static wall-friction coefficient (the dynamic one is r μ_s).
    WallFrictionCoefficient,
    /// r = μ_d/μ_s (wall and tight spot).
    DynamicRatio,
    /// Measured depth of the (first) tight spot [m].
    TightSpotDepth,
    /// Static level of the (first) tight spot [N·m].
    TightSpotLevel,
}

impl crate::forward::ModelParameter for StringParameter {
    fn name(&self) -> &'static str {
        match self {
            Self::WallFrictionCoefficient => "wall_friction_coefficient",
            Self::DynamicRatio => "dynamic_ratio",
            Self::TightSpotDepth => "tight_spot_depth_m",
            Self::TightSpotLevel => "tight_spot_level_n_m",
        }
    }
    fn symbol(&self) -> &'static str {
        match self {
            Self::WallFrictionCoefficient => "μ_s",
            Self::DynamicRatio => "μ_d/μ_s",
            Self::TightSpotDepth => "d_t",
            Self::TightSpotLevel => "T_t",
        }
    }
    fn unit(&self) -> &'static str {
        match self {
            Self::WallFrictionCoefficient | Self::DynamicRatio => "1",
            Self::TightSpotDepth => "m",
            Self::TightSpotLevel => "N·m",
        }
    }
}

/// Energies at one state [J].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StringEnergy {
    /// ½ Σ M ω² (top drive included).
    pub kinetic_j: f64,
    /// ½ Σ k (Δθ)².
    pub elastic_j: f64,
    /// ∫ τ ω_0 dt (when tracked).
    pub drive_work_j: f64,
    /// ∫ Σ friction·ω dt (when tracked).
    pub friction_dissipated_j: f64,
    /// ∫ Σ c ω² dt (when tracked).
    pub damping_dissipated_j: f64,
}

impl StringEnergy {
    /// Stored + dissipated − supplied: constant along an exact trajectory.
    pub fn balance_j(&self) -> f64 {
        self.kinetic_j + self.elastic_j + self.friction_dissipated_j + self.damping_dissipated_j
            - self.drive_work_j
    }
}

/// A sampled run.
#[derive(Debug, Clone)]
pub struct StringTrajectory {
    /// Sample times [s].
    pub times_s: Vec<f64>,
    /// Ω_set [rad/s].
    pub setpoint_rad_s: Vec<f64>,
    /// Surface (drive) torque τ [N·m].
    pub surface_torque_n_m: Vec<f64>,
    /// Surface speed ω_0 [rad/s].
    pub surface_speed_rad_s: Vec<f64>,
    /// Bit speed ω_{n−1} [rad/s].
    pub bit_speed_rad_s: Vec<f64>,
    /// Full states at each sample.
    pub states: Vec<Vec<f64>>,
    /// Counters.
    pub counters: IntegratorCounters,
    /// Completed or failed.
    pub status: IntegrationStatus,
}

impl StringDynamics {
    /// Builds the loop; rejects an invalid set point or law.
    pub fn new(
        chain: StringChain,
        drive: TopDrive,
        law: CoulombStribeck,
        setpoint: SetpointProgram,
    ) -> Result<Self, ModelError> {
        setpoint.validate()?;
        law.validate()?;
        let mass = chain.mass_with_top_drive();
        Ok(Self {
            chain,
            drive,
            law,
            setpoint,
            track_work: false,
            mass,
        })
    }

    /// Number of nodes.
    pub fn n_nodes(&self) -> usize {
        self.chain.n_nodes()
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        2 * self.n_nodes() + 1 + if self.track_work { 3 } else { 0 }
    }

    /// (τ, whether the integral runs, ∂τ/∂ω_0, ∂τ/∂z).
    fn controller(&self, t: f64, y: &[f64]) -> (f64, bool, f64, f64) {
        let n = self.n_nodes();
        pi_controller(&self.drive, &self.setpoint, t, y[n], y[2 * n])
    }

    /// The drive torque at a state [N·m].
    pub fn surface_torque_n_m(&self, t: f64, y: &[f64]) -> f64 {
        self.controller(t, y).0
    }

    /// Wall-friction torque on node i at speed ω and its slope.
    fn node_friction(&self, i: usize, w: f64) -> (f64, f64) {
        let level = self.chain.node_static_friction_n_m[i];
        if level == 0.0 {
            return (0.0, 0.0);
        }
        let (f, df) = self.law.shape_and_slope(w);
        (level * f, level * df)
    }

    /// A tight spot's speed ω(d), friction torque T f(ω(d)) and slope T f'(ω(d)).
    fn spot_friction(&self, spot: &ChainSpot, omega: &[f64]) -> (f64, f64, f64) {
        let w = spot.speed(omega);
        let (f, df) = self.law.shape_and_slope(w);
        (w, spot.level_n_m * f, spot.level_n_m * df)
    }

    /// The state rows of dy/dt (angles, speeds, the controller's integral; not the work
    /// integrals). Returns the controller's (τ, whether the integral runs, ∂τ/∂ω_0, ∂τ/∂z) and
    /// the friction and damping powers. With `slopes`, also fills what the sensitivities reuse:
    /// each node's law shape (also where μ_s = 0 but the normal moment is not: ∂/∂μ_s needs it),
    /// its friction + damping slope, each tight spot's friction slope. Without `spots`, the
    /// tight spots are left out (the explicit part of [`SpotSplit`]).
    fn state_rhs(
        &self,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
        mut slopes: Option<&mut FrictionSlopes>,
        spots: bool,
    ) -> ((f64, bool, f64, f64), f64, f64) {
        let n = self.n_nodes();
        let (theta, omega) = (&y[..n], &y[n..2 * n]);
        let controller = self.controller(t, y);
        let (tau, integrating, _, _) = controller;
        let mut elastic = vec![0.0; n];
        self.chain.elastic_torque(theta, &mut elastic);
        dy[..n].copy_from_slice(omega);
        let (mut p_fric, mut p_damp) = (0.0, 0.0);
        for i in 0..n {
            let level = self.chain.node_static_friction_n_m[i];
            let damping = self.chain.node_damping_n_m_s[i];
            let need_shape = slopes.is_some() && self.chain.node_normal_moment_n_m[i] != 0.0;
            let (shape, shape_slope) = if level != 0.0 || need_shape {
                self.law.shape_and_slope(omega[i])
            } else {
                (0.0, 0.0)
            };
            let f = level * shape;
            if let Some(sl) = slopes.as_deref_mut() {
                sl.shape[i] = shape;
                sl.slope[i] = damping + level * shape_slope;
            }
            let c = damping * omega[i];
            let mut torque = -elastic[i] - c - f;
            if i == 0 {
                torque += tau;
            }
            dy[n + i] = torque / self.mass[i];
            p_fric += f * omega[i];
            p_damp += c * omega[i];
        }
        let active = if spots {
            self.chain.tight_spots.len()
        } else {
            0
        };
        for (k, spot) in self.chain.tight_spots.iter().enumerate().take(active) {
            let (w, f, df) = self.spot_friction(spot, omega);
            let (e, share) = (spot.element, spot.weight);
            dy[n + e] -= (1.0 - share) * f / self.mass[e];
            dy[n + e + 1] -= share * f / self.mass[e + 1];
            p_fric += f * w;
            if let Some(sl) = slopes.as_deref_mut() {
                sl.spot[k] = df;
            }
        }
        dy[2 * n] = if integrating {
            self.setpoint.at(t) - omega[0]
        } else {
            0.0
        };
        (controller, p_fric, p_damp)
    }

    /// dy/dt.
    pub fn rhs(&self, t: f64, y: &[f64], dy: &mut [f64]) {
        let n = self.n_nodes();
        let ((tau, ..), p_fric, p_damp) = self.state_rhs(t, y, dy, None, true);
        let omega = &y[n..2 * n];
        if self.track_work {
            dy[2 * n + 1] = tau * omega[0];
            dy[2 * n + 2] = p_fric;
            dy[2 * n + 3] = p_damp;
        }
    }

    /// J(t, y)·v.
    pub fn jacobian_times(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]) {
        let n = self.n_nodes();
        let omega = &y[n..2 * n];
        let (tau, integrating, dtau_dw0, dtau_dz) = self.controller(t, y);
        let mut elastic = vec![0.0; n];
        self.chain.elastic_torque(&v[..n], &mut elastic);
        out[..n].copy_from_slice(&v[n..2 * n]);
        let dtau = dtau_dw0 * v[n] + dtau_dz * v[2 * n];
        let (mut dp_fric, mut dp_damp) = (0.0, 0.0);
        for i in 0..n {
            let (f, df) = self.node_friction(i, omega[i]);
            let c = self.chain.node_damping_n_m_s[i];
            let mut d = -elastic[i] - (c + df) * v[n + i];
            if i == 0 {
                d += dtau;
            }
            out[n + i] = d / self.mass[i];
            dp_fric += (df * omega[i] + f) * v[n + i];
            dp_damp += 2.0 * c * omega[i] * v[n + i];
        }
        for spot in &self.chain.tight_spots {
            let (w, f, df) = self.spot_friction(spot, omega);
            let dw = spot.speed(&v[n..2 * n]);
            let (e, share) = (spot.element, spot.weight);
            out[n + e] -= (1.0 - share) * df * dw / self.mass[e];
            out[n + e + 1] -= share * df * dw / self.mass[e + 1];
            dp_fric += (df * w + f) * dw;
        }
        out[2 * n] = if integrating { -v[n] } else { 0.0 };
        if self.track_work {
            out[2 * n + 1] = dtau * omega[0] + tau * v[n];
            out[2 * n + 2] = dp_fric;
            out[2 * n + 3] = dp_damp;
        }
    }

    /// The dense Jacobian (row-major), from n_states products J·e_k.
    pub fn jacobian(&self, t: f64, y: &[f64]) -> Vec<f64> {
        crate::numerics::linalg::dense_from_products(self.n_states(), |v, out| {
            self.jacobian_times(t, y, v, out)
        })
    }

    /// Energies at a state (the work integrals are 0 unless tracked).
    pub fn energy(&self, y: &[f64]) -> StringEnergy {
        let n = self.n_nodes();
        let kinetic_j = 0.5
            * (0..n)
                .map(|i| self.mass[i] * y[n + i] * y[n + i])
                .sum::<f64>();
        let elastic_j = 0.5
            * self
                .chain
                .element_stiffness_n_m
                .iter()
                .enumerate()
                .map(|(e, k)| k * (y[e + 1] - y[e]).powi(2))
                .sum::<f64>();
        let (w, f, d) = if self.track_work {
            (y[2 * n + 1], y[2 * n + 2], y[2 * n + 3])
        } else {
            (0.0, 0.0, 0.0)
        };
        StringEnergy {
            kinetic_j,
            elastic_j,
            drive_work_j: w,
            friction_dissipated_j: f,
            damping_dissipated_j: d,
        }
    }

    /// The steady rotation at a constant set point Ω: every node at Ω, the twist that carries
    /// the friction below each node, z with k_i z = the total friction + damping torque.
    pub fn steady_rotation(&self, speed_rad_s: f64) -> Vec<f64> {
        let n = self.n_nodes();
        let mut y = vec![0.0; self.n_states()];
        let mut load: Vec<f64> = (0..n)
            .map(|i| {
                self.node_friction(i, speed_rad_s).0
                    + self.chain.node_damping_n_m_s[i] * speed_rad_s
            })
            .collect();
        for spot in &self.chain.tight_spots {
            let f = self.spot_friction(spot, &vec![speed_rad_s; n]).1;
            spot.distribute(f, &mut load);
        }
        // element e carries the load of every node below it
        let mut below = 0.0;
        let mut twist = vec![0.0; n - 1];
        for e in (0..n - 1).rev() {
            below += load[e + 1];
            twist[e] = below / self.chain.element_stiffness_n_m[e];
        }
        for e in 0..n - 1 {
            y[e + 1] = y[e] - twist[e];
        }
        for i in 0..n {
            y[n + i] = speed_rad_s;
        }
        let total: f64 = load.iter().sum();
        y[2 * n] = if self.drive.integral_gain_n_m_per_rad > 0.0 {
            total / self.drive.integral_gain_n_m_per_rad
        } else {
            0.0
        };
        y
    }

    /// Eigenvalues [1/s] of the loop linearized about the steady rotation at Ω (friction
    /// slopes included: a falling law gives negative damping). The translation of all angles
    /// is a zero eigenvalue and is dropped.
    pub fn linearized_eigenvalues(
        &self,
        speed_rad_s: f64,
    ) -> Result<Vec<Complex<f64>>, NumericalError> {
        let mut linear = self.clone();
        linear.track_work = false;
        linear.setpoint = SetpointProgram::constant(speed_rad_s);
        let y = linear.steady_rotation(speed_rad_s);
        let m = linear.n_states();
        let jac = linear.jacobian(0.0, &y);
        let ev = faer::Mat::from_fn(m, m, |i, j| jac[i * m + j])
            .eigenvalues()
            .map_err(|e| NumericalError::new("linearized string", format!("eigenvalues: {e:?}")))?;
        let scale = ev.iter().map(|z| z.norm()).fold(0.0f64, f64::max);
        let mut out: Vec<Complex<f64>> = ev
            .into_iter()
            .filter(|z| z.norm() > 1e-9 * scale.max(1.0))
            .collect();
        out.sort_by(|a, b| {
            a.im.abs()
                .total_cmp(&b.im.abs())
                .then(a.re.total_cmp(&b.re))
        });
        Ok(out)
    }

    /// Integrates from `y0` (rest if None) to `t_end_s`, sampled every `sample_s`, in phases
    /// between the set-point program's breakpoints.
    pub fn simulate(
        &self,
        y0: Option<Vec<f64>>,
        t_end_s: f64,
        sample_s: f64,
        settings: IntegratorSettings,
    ) -> StringTrajectory {
        let m = self.n_states();
        let mut y = y0.unwrap_or_else(|| vec![0.0; m]);
        let steps = (t_end_s / sample_s).round() as usize;
        let times: Vec<f64> = (0..=steps).map(|k| k as f64 * sample_s).collect();
        let mut bounds: Vec<f64> = self
            .setpoint
            .breakpoints()
            .into_iter()
            .filter(|&b| b > 0.0 && b < t_end_s)
            .collect();
        bounds.push(t_end_s);
        bounds.dedup();
        let mut states = vec![y.clone()];
        let mut counters = IntegratorCounters::default();
        let mut status = IntegrationStatus::Completed;
        let mut t0 = 0.0;
        let mut k = 1;
        let split = match settings.method {
            OdeMethod::Imex => match self.spot_split(&[]) {
                Ok(split) => Some(split),
                Err(reason) => {
                    return self.trajectory(
                        states,
                        &times,
                        counters,
                        IntegrationStatus::Failed {
                            time_s: 0.0,
                            reason,
                        },
                    )
                }
            },
            _ => None,
        };
        for &t1 in &bounds {
            let mut t_eval: Vec<f64> = times[k..]
                .iter()
                .copied()
                .take_while(|&t| t < t1 - 1e-12)
                .collect();
            let n_inside = t_eval.len();
            t_eval.push(t1);
            let (out, c, failure) = if let Some(split) = &split {
                integrate_imex(split, t0, &y, &t_eval, imex_settings(&settings, m))
            } else {
                let (a, b) = (self.clone(), self.clone());
                integrate_ode(
                    t0,
                    &y,
                    &t_eval,
                    move |t, x, d| a.rhs(t, x, d),
                    move |t, x, v, o| b.jacobian_times(t, x, v, o),
                    settings,
                )
            };
            counters.add(&c);
            if let Some((tf, reason)) = failure {
                states.extend(out.into_iter().take(n_inside));
                status = IntegrationStatus::Failed { time_s: tf, reason };
                break;
            }
            y = out[out.len() - 1].clone();
            let hit = (times[k.min(times.len() - 1)..].first().copied())
                .is_some_and(|t| (t - t1).abs() <= 1e-12);
            states.extend(out.into_iter().take(n_inside + usize::from(hit)));
            k += n_inside + usize::from(hit);
            t0 = t1;
        }
        self.trajectory(states, &times, counters, status)
    }

    /// A sampled run from its states (at the first `states.len()` of `times`).
    fn trajectory(
        &self,
        states: Vec<Vec<f64>>,
        times: &[f64],
        counters: IntegratorCounters,
        status: IntegrationStatus,
    ) -> StringTrajectory {
        let n = self.n_nodes();
        let times_s: Vec<f64> = times[..states.len()].to_vec();
        StringTrajectory {
            setpoint_rad_s: times_s.iter().map(|&t| self.setpoint.at(t)).collect(),
            surface_torque_n_m: times_s
                .iter()
                .zip(&states)
                .map(|(&t, s)| self.surface_torque_n_m(t, s))
                .collect(),
            surface_speed_rad_s: states.iter().map(|s| s[n]).collect(),
            bit_speed_rad_s: states.iter().map(|s| s[2 * n - 1]).collect(),
            times_s,
            states,
            counters,
            status,
        }
    }
}

impl StringDynamics {
    /// ∂f/∂p at (t, y): the explicit dependence of the right-hand side on a parameter
    /// (the chain's wall friction is μ_s × its normal moment; a tight spot at depth d acts at
    /// ω(d) = (1 − w)ω_e + wω_{e+1} and loads its nodes by (1 − w, w), w = (d − x_e)/h, so
    /// ∂/∂d moves both the share and the speed it sees).
    pub fn parameter_derivative(&self, p: StringParameter, y: &[f64], out: &mut [f64]) {
        self.wall_parameter_derivative(p, y, out);
        let n = self.n_nodes();
        let omega = &y[n..2 * n];
        for (k, spot) in self.chain.tight_spots.iter().enumerate() {
            let (a, b) = self.spot_torque_derivative(p, k, spot, omega);
            out[n + spot.element] += a / self.mass[spot.element];
            out[n + spot.element + 1] += b / self.mass[spot.element + 1];
        }
    }

    /// The wall-friction part of [`Self::parameter_derivative`] (0 for a spot's depth and level).
    fn wall_parameter_derivative(&self, p: StringParameter, y: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|o| *o = 0.0);
        let n = self.n_nodes();
        let omega = &y[n..2 * n];
        match p {
            StringParameter::WallFrictionCoefficient => {
                for i in 0..n {
                    let f = self.law.shape_and_slope(omega[i]).0;
                    out[n + i] = -self.chain.node_normal_moment_n_m[i] * f / self.mass[i];
                }
            }
            StringParameter::DynamicRatio => {
                // ∂/∂r of tanh(u)[r + (1 − r)e^{−q²}] = tanh(u)(1 − e^{−q²})
                for i in 0..n {
                    let level = self.chain.node_static_friction_n_m[i];
                    if level != 0.0 {
                        out[n + i] =
                            -level * self.law.shape_ratio_derivative(omega[i]) / self.mass[i];
                    }
                }
            }
            StringParameter::TightSpotDepth | StringParameter::TightSpotLevel => {}
        }
    }

    /// ∂/∂p of the friction torque tight spot `k` puts on its nodes (e, e+1), before the
    /// masses, at node speeds ω: the ratio moves every spot's law; the depth and the level are
    /// those of the first spot (∂w/∂d = 1/h, ∂ω(d)/∂d = (ω_{e+1} − ω_e)/h).
    fn spot_torque_derivative(
        &self,
        p: StringParameter,
        k: usize,
        spot: &ChainSpot,
        omega: &[f64],
    ) -> (f64, f64) {
        let (e, w) = (spot.element, spot.weight);
        match p {
            StringParameter::WallFrictionCoefficient => (0.0, 0.0),
            StringParameter::DynamicRatio => {
                let d = -spot.level_n_m * self.law.shape_ratio_derivative(spot.speed(omega));
                ((1.0 - w) * d, w * d)
            }
            StringParameter::TightSpotDepth | StringParameter::TightSpotLevel if k == 0 => {
                let (shape, shape_slope) = self.law.shape_and_slope(spot.speed(omega));
                if p == StringParameter::TightSpotLevel {
                    (-(1.0 - w) * shape, -w * shape)
                } else {
                    let (f, df) = (spot.level_n_m * shape, spot.level_n_m * shape_slope);
                    let h = self.chain.node_depth_m[e + 1] - self.chain.node_depth_m[e];
                    let dspeed = (omega[e + 1] - omega[e]) / h;
                    (f / h - (1.0 - w) * df * dspeed, -f / h - w * df * dspeed)
                }
            }
            StringParameter::TightSpotDepth | StringParameter::TightSpotLevel => (0.0, 0.0),
        }
    }

    /// ∂τ/∂y·s: the surface torque's sensitivity from a state sensitivity s.
    pub fn surface_torque_sensitivity(&self, t: f64, y: &[f64], s: &[f64]) -> f64 {
        let n = self.n_nodes();
        let (_, _, dw, dz) = self.controller(t, y);
        dw * s[n] + dz * s[2 * n]
    }

    /// [`simulate_loop_with_sensitivities`] on the chain.
    #[allow(clippy::type_complexity)]
    pub fn simulate_with_sensitivities(
        &self,
        params: &[StringParameter],
        times_s: &[f64],
        settings: IntegratorSettings,
        start: Option<(&[f64], &[Vec<f64>])>,
    ) -> Result<(Vec<Vec<f64>>, Vec<Vec<Vec<f64>>>, IntegratorCounters), (f64, String)> {
        simulate_loop_with_sensitivities(self, params, times_s, settings, start)
    }
}

impl SurfaceLoop for StringDynamics {
    fn n_states(&self) -> usize {
        StringDynamics::n_states(self)
    }
    fn setpoint(&self) -> &SetpointProgram {
        &self.setpoint
    }
    fn rhs(&self, t: f64, y: &[f64], dy: &mut [f64]) {
        StringDynamics::rhs(self, t, y, dy)
    }
    fn jacobian_times(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]) {
        StringDynamics::jacobian_times(self, t, y, v, out)
    }
    fn parameter_derivative(&self, p: StringParameter, y: &[f64], out: &mut [f64]) {
        StringDynamics::parameter_derivative(self, p, y, out)
    }
    fn surface_speed(&self, y: &[f64]) -> f64 {
        y[self.n_nodes()]
    }
    fn surface_torque_n_m(&self, t: f64, y: &[f64]) -> f64 {
        StringDynamics::surface_torque_n_m(self, t, y)
    }
    fn surface_torque_sensitivity(&self, t: f64, y: &[f64], s: &[f64]) -> f64 {
        StringDynamics::surface_torque_sensitivity(self, t, y, s)
    }
    /// The chain's f and J s_q + ∂f/∂p_q with the controller's partials and every friction
    /// law evaluated once for the state and all parameters (the rest is linear in s_q: the
    /// elastic torques, the spot's speed). Same values as the default.
    fn augmented_rhs(
        &self,
        t: f64,
        y: &[f64],
        params: &[StringParameter],
        sens: &[f64],
        dy: &mut [f64],
        dsens: &mut [f64],
    ) {
        if self.track_work || params.is_empty() {
            // the work integrals' rows need the friction values too: the generic path
            return generic_augmented_rhs(self, t, y, params, sens, dy, dsens);
        }
        self.fused_augmented_rhs(t, y, params, sens, dy, dsens, true)
    }
    fn imex_split(&self, params: &[StringParameter]) -> Result<Box<dyn SplitSystem + '_>, String> {
        Ok(Box::new(self.spot_split(params)?))
    }
}

impl StringDynamics {
    /// [`SurfaceLoop::augmented_rhs`] with the friction laws evaluated once (no work
    /// integrals); without `spots` the tight spots are left out of f, J s_q and ∂f/∂p_q.
    #[allow(clippy::too_many_arguments)]
    fn fused_augmented_rhs(
        &self,
        t: f64,
        y: &[f64],
        params: &[StringParameter],
        sens: &[f64],
        dy: &mut [f64],
        dsens: &mut [f64],
        spots: bool,
    ) {
        let n = self.n_nodes();
        let m = self.n_states();
        let mut slopes = FrictionSlopes {
            shape: vec![0.0; n],
            slope: vec![0.0; n],
            spot: vec![0.0; self.chain.tight_spots.len()],
        };
        let ((_, integrating, dtau_dw0, dtau_dz), _, _) =
            self.state_rhs(t, y, dy, Some(&mut slopes), spots);
        let mut elastic = vec![0.0; n];
        let mut col = vec![0.0; m];
        let active = if spots {
            self.chain.tight_spots.len()
        } else {
            0
        };
        for (q, p) in params.iter().enumerate() {
            let s = &sens[q * m..(q + 1) * m];
            let o = &mut dsens[q * m..(q + 1) * m];
            self.chain.elastic_torque(&s[..n], &mut elastic);
            o[..n].copy_from_slice(&s[n..2 * n]);
            for i in 0..n {
                o[n + i] = (-elastic[i] - slopes.slope[i] * s[n + i]) / self.mass[i];
            }
            o[n] += (dtau_dw0 * s[n] + dtau_dz * s[2 * n]) / self.mass[0];
            for (spot, df) in self.chain.tight_spots.iter().zip(&slopes.spot).take(active) {
                let dw = spot.speed(&s[n..2 * n]);
                let (e, share) = (spot.element, spot.weight);
                o[n + e] -= (1.0 - share) * df * dw / self.mass[e];
                o[n + e + 1] -= share * df * dw / self.mass[e + 1];
            }
            o[2 * n] = if integrating { -s[n] } else { 0.0 };
            match (*p, spots) {
                (StringParameter::WallFrictionCoefficient, _) => {
                    for i in 0..n {
                        o[n + i] -=
                            self.chain.node_normal_moment_n_m[i] * slopes.shape[i] / self.mass[i];
                    }
                }
                (StringParameter::TightSpotDepth | StringParameter::TightSpotLevel, false) => {}
                (_, true) => {
                    self.parameter_derivative(*p, y, &mut col);
                    o.iter_mut().zip(&col).for_each(|(a, c)| *a += c);
                }
                (_, false) => {
                    self.wall_parameter_derivative(*p, y, &mut col);
                    o.iter_mut().zip(&col).for_each(|(a, c)| *a += c);
                }
            }
        }
    }

    /// The chain split for the IMEX integrator ([`SpotSplit`]) with sensitivities to `params`.
    /// Refused with the work integrals tracked, or when two tight spots share a node (their
    /// stage equations would couple).
    pub fn spot_split(&self, params: &[StringParameter]) -> Result<SpotSplit<'_>, String> {
        if self.track_work {
            return Err("the IMEX split does not carry the work integrals".into());
        }
        let mut nodes: Vec<usize> = self
            .chain
            .tight_spots
            .iter()
            .flat_map(|s| [s.element, s.element + 1])
            .collect();
        nodes.sort_unstable();
        if nodes.windows(2).any(|w| w[0] == w[1]) {
            return Err(
                "two tight spots share a chain node: the IMEX split solves one spot at a time"
                    .into(),
            );
        }
        Ok(SpotSplit {
            model: self,
            params: params.to_vec(),
        })
    }
}

/// The chain split for [`crate::numerics::imex`]: every tight spot's friction is the implicit
/// part, the rest (chain, wall friction, damping, drive) explicit; with parameters, the augmented
/// system (state, then one sensitivity block per parameter). A spot's stage equation is scalar
/// in its speed ω(d) = (1 − w)ω_e + wω_{e+1}:
/// ```text
/// ω − ω_Z + g κ T f(ω) = 0,   κ = (1 − w)²/M_e + w²/M_{e+1}
/// ```
/// (a root lies within ±gκT of ω_Z since |f| ≤ 1: safeguarded Newton), and a sensitivity's is
/// linear: σ (1 + gκT f'(ω)) = σ_Z + g vᵀ∂f_I/∂p.
#[derive(Debug, Clone)]
pub struct SpotSplit<'a> {
    model: &'a StringDynamics,
    params: Vec<StringParameter>,
}

impl SpotSplit<'_> {
    /// A spot's load shares over the node masses, u = ((1 − w)/M_e, w/M_{e+1}), and
    /// κ = (1 − w)u_e + wu_{e+1}: a spot torque F accelerates its nodes by −uF and its own speed
    /// ω(d) by −κF.
    fn shares(&self, spot: &ChainSpot) -> (f64, f64, f64) {
        let (e, w) = (spot.element, spot.weight);
        let (ue, ue1) = ((1.0 - w) / self.model.mass[e], w / self.model.mass[e + 1]);
        (ue, ue1, (1.0 - w) * ue + w * ue1)
    }

    /// The root of ω − ω_Z + c f(ω) = 0 (c = gκT ≥ 0) and the Newton iterations.
    fn spot_speed(&self, omega_z: f64, c: f64) -> Result<(f64, usize), String> {
        if c == 0.0 {
            return Ok((omega_z, 0));
        }
        let law = &self.model.law;
        let (mut lo, mut hi) = (omega_z - c, omega_z + c);
        // start from the better of ω_Z and the root of the law linearized at rest (a stuck
        // spot: f ≈ ω/ω_ε)
        let linear = omega_z / (1.0 + c / law.regularization_speed_rad_s);
        let residual = |w: f64| (w - omega_z + c * law.shape_and_slope(w).0).abs();
        let mut w = if residual(linear) < residual(omega_z) {
            linear
        } else {
            omega_z
        };
        let tol = 1e-14 * (1.0 + omega_z.abs() + c.min(1.0));
        for it in 1..=100 {
            let (f, df) = law.shape_and_slope(w);
            let phi = w - omega_z + c * f;
            if phi > 0.0 {
                hi = w;
            } else {
                lo = w;
            }
            let slope = 1.0 + c * df;
            if slope > 0.0 && (phi / slope).abs() <= tol {
                return Ok((w - phi / slope, it));
            }
            let mut next = w - phi / slope;
            if !(slope > 0.0 && next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            if (next - w).abs() <= tol || hi - lo <= tol {
                return Ok((next, it));
            }
            w = next;
        }
        Err(format!(
            "a tight spot's stage equation did not converge (ω_Z = {omega_z} rad/s, gκT = {c})"
        ))
    }
}

impl SplitSystem for SpotSplit<'_> {
    fn len(&self) -> usize {
        self.model.n_states() * (1 + self.params.len())
    }

    fn explicit_rhs(&self, t: f64, y: &[f64], out: &mut [f64]) {
        let m = self.model.n_states();
        let (state, sens) = y.split_at(m);
        let (d_state, d_sens) = out.split_at_mut(m);
        if self.params.is_empty() {
            self.model.state_rhs(t, state, d_state, None, false);
        } else {
            self.model
                .fused_augmented_rhs(t, state, &self.params, sens, d_state, d_sens, false);
        }
    }

    fn solve_implicit(
        &self,
        _t: f64,
        g: f64,
        z: &mut [f64],
        fi: &mut [f64],
    ) -> Result<usize, String> {
        let d = self.model;
        let (n, m) = (d.n_nodes(), d.n_states());
        fi.iter_mut().for_each(|v| *v = 0.0);
        let mut iterations = 0;
        for (k, spot) in d.chain.tight_spots.iter().enumerate() {
            let (e, w) = (spot.element, spot.weight);
            let (me, me1) = (d.mass[e], d.mass[e + 1]);
            let (ue, ue1, kappa) = self.shares(spot);
            let (speed, it) =
                self.spot_speed(spot.speed(&z[n..2 * n]), g * kappa * spot.level_n_m)?;
            iterations += it;
            let (f, df) = d.law.shape_and_slope(speed);
            let (torque, slope) = (spot.level_n_m * f, spot.level_n_m * df);
            fi[n + e] = -ue * torque;
            fi[n + e + 1] = -ue1 * torque;
            z[n + e] += g * fi[n + e];
            z[n + e + 1] += g * fi[n + e + 1];
            for (q, p) in self.params.iter().enumerate() {
                let o = m * (1 + q);
                let (a, b) = d.spot_torque_derivative(*p, k, spot, &z[n..2 * n]);
                let (be, be1) = (a / me, b / me1);
                let sigma_z = (1.0 - w) * z[o + n + e] + w * z[o + n + e + 1];
                let sigma = (sigma_z + g * ((1.0 - w) * be + w * be1)) / (1.0 + g * kappa * slope);
                fi[o + n + e] = -ue * slope * sigma + be;
                fi[o + n + e + 1] = -ue1 * slope * sigma + be1;
                z[o + n + e] += g * fi[o + n + e];
                z[o + n + e + 1] += g * fi[o + n + e + 1];
            }
        }
        Ok(iterations)
    }

    /// (I − g J_I(y))⁻¹ on the state part of the error: per spot σ' = σ/(1 + gκT f'(ω(d))).
    fn filter_error(&self, g: f64, y: &[f64], error: &mut [f64]) {
        let d = self.model;
        let n = d.n_nodes();
        if error.len() < 2 * n {
            return;
        }
        for spot in &d.chain.tight_spots {
            let e = spot.element;
            let (ue, ue1, kappa) = self.shares(spot);
            let slope = spot.level_n_m * d.law.shape_and_slope(spot.speed(&y[n..2 * n])).1;
            let sigma = spot.speed(&error[n..2 * n]) / (1.0 + g * kappa * slope);
            error[n + e] -= g * ue * slope * sigma;
            error[n + e + 1] -= g * ue1 * slope * sigma;
        }
    }
}

/// (frequency [Hz], damping ratio) of an eigenvalue with Im > 0.
pub fn frequency_and_damping(z: Complex<f64>) -> (f64, f64) {
    (z.im.abs() / (2.0 * std::f64::consts::PI), -z.re / z.norm())
}
