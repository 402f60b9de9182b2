//! The closed loop of a string: the finite-element chain, the top drive with its PI speed
//! controller, wall friction on every node and tight spots.
//!
//! States y = [θ_0 … θ_{n−1}, ω_0 … ω_{n−1}, z] (node angles, node speeds, the controller's
//! integral z = ∫e dt), optionally followed by three work integrals (drive work, friction
//! dissipation, damping dissipation) for the energy ledger.
//! ```text
//! M_i ω̇_i = −(Kθ)_i − (ηKω)_i − c_i ω_i − F_i f(ω_i) − Σ_s φ_{s,i} T_s f(ω(d_s)) + δ_{i0} τ
//! τ = sat_{±τmax}(k_p e + k_i z),  e = Ω_set(t) − ω_0,  ż = e (0 while saturated outward)
//! ```
//! with M_0 including the top drive, ηK the Kelvin–Voigt internal damping, c_i the external
//! viscous damping, F_i the node's static wall friction (μ_s N' r_o
//! integrated), T_s a tight spot's static level at depth d_s, φ_{s,i} the linear shape
//! functions of its element (ω(d_s) = Σ_i φ_{s,i} ω_i, see [`super::chain`]) and f the
//! Coulomb–Stribeck shape ([`super::wall_friction`]). Surface signals: τ (the drive torque)
//! and ω_0. The parameter sensitivities are in [`sensitivities`], the IMEX split (all friction
//! and the node damping implicit) in [`friction_split`].

mod friction_split;
mod sensitivities;

pub use friction_split::FrictionSplit;

use faer::complex::Complex;

use super::chain::{ChainSpot, StringChain};
use super::parameters::StringParameter;
use super::setpoint::{pi_controller, SetpointProgram};
use super::surface_loop::{imex_settings, setpoint_phases};
use super::wall_friction::{CoulombStribeck, SpeedFrictionLaw};
use super::TopDrive;
use crate::error::{ModelError, NumericalError};
use crate::numerics::imex::integrate_imex;
use crate::numerics::ode::{
    integrate_in_phases, integrate_ode, IntegrationStatus, IntegratorCounters, IntegratorSettings,
    OdeMethod, PhaseSolution,
};

/// Which terms of the right-hand side [`StringDynamics::state_rhs`] evaluates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum RhsTerms {
    /// Everything.
    All,
    /// Everything but the tight spots (the explicit part of [`FrictionSplit`] with the wall
    /// friction explicit).
    NoSpots,
    /// The chain's elastic and internal (Kelvin–Voigt) torques, the drive and the controller:
    /// no wall friction, no node damping, no tight spots (the explicit part of
    /// [`FrictionSplit`] with the wall friction implicit).
    Conservative,
}

/// Which torques a part of the right-hand side carries, for the mesh term of a tight spot's
/// depth ([`StringDynamics::add_mesh_parameter_derivative`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct MeshTerms {
    /// The elastic and internal-damping torques.
    elastic: bool,
    /// The wall friction and the node damping.
    wall: bool,
}

impl MeshTerms {
    /// The whole right-hand side.
    const ALL: Self = Self {
        elastic: true,
        wall: true,
    };
}

impl RhsTerms {
    /// The torques each variant evaluates.
    fn mesh_terms(self) -> MeshTerms {
        MeshTerms {
            elastic: true,
            wall: self != Self::Conservative,
        }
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
    /// its friction + damping slope, each tight spot's friction slope. With
    /// [`RhsTerms::Conservative`] the friction and node-damping terms are left out (their
    /// slopes and powers are 0), with [`RhsTerms::NoSpots`] the tight spots.
    fn state_rhs(
        &self,
        t: f64,
        y: &[f64],
        dy: &mut [f64],
        mut slopes: Option<&mut FrictionSlopes>,
        terms: RhsTerms,
    ) -> ((f64, bool, f64, f64), f64, f64) {
        let (wall, all) = (terms != RhsTerms::Conservative, terms == RhsTerms::All);
        let n = self.n_nodes();
        let (theta, omega) = (&y[..n], &y[n..2 * n]);
        let controller = self.controller(t, y);
        let (tau, integrating, _, _) = controller;
        let mut elastic = vec![0.0; n];
        let p_internal = self.chain.internal_torque(theta, omega, &mut elastic);
        dy[..n].copy_from_slice(omega);
        let (mut p_fric, mut p_damp) = (0.0, p_internal);
        for i in 0..n {
            if !wall {
                dy[n + i] = -elastic[i] / self.mass[i];
                continue;
            }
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
        if !wall {
            dy[n] += tau / self.mass[0];
        }
        let active = if all { self.chain.tight_spots.len() } else { 0 };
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
        let ((tau, ..), p_fric, p_damp) = self.state_rhs(t, y, dy, None, RhsTerms::All);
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
        self.chain
            .internal_torque(&v[..n], &v[n..2 * n], &mut elastic);
        out[..n].copy_from_slice(&v[n..2 * n]);
        let dtau = dtau_dw0 * v[n] + dtau_dz * v[2 * n];
        // d/dv of Σ c_e (Δω_e)²
        let dp_internal: f64 = self
            .chain
            .element_damping_n_m_s
            .iter()
            .enumerate()
            .map(|(e, c)| 2.0 * c * (omega[e] - omega[e + 1]) * (v[n + e] - v[n + e + 1]))
            .sum();
        let (mut dp_fric, mut dp_damp) = (0.0, dp_internal);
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
        let y = y0.unwrap_or_else(|| vec![0.0; m]);
        let steps = (t_end_s / sample_s).round() as usize;
        let times: Vec<f64> = (0..=steps).map(|k| k as f64 * sample_s).collect();
        let split = match settings.method {
            OdeMethod::Imex | OdeMethod::ImexWall => {
                match self.friction_split(&[], settings.method == OdeMethod::ImexWall) {
                    Ok(split) => Some(split),
                    Err(reason) => {
                        return self.trajectory(
                            vec![y],
                            &times,
                            IntegratorCounters::default(),
                            IntegrationStatus::Failed {
                                time_s: 0.0,
                                reason,
                            },
                        )
                    }
                }
            }
            _ => None,
        };
        let phases = setpoint_phases(&self.setpoint, t_end_s, &times);
        let run = integrate_in_phases(&phases, &times, y, |phase, y| {
            let solution = match &split {
                Some(split) => integrate_imex(
                    split,
                    phase.t0,
                    y,
                    &phase.t_eval,
                    imex_settings(&settings, m),
                ),
                None => {
                    let (a, b) = (self.clone(), self.clone());
                    integrate_ode(
                        phase.t0,
                        y,
                        &phase.t_eval,
                        move |t, x, d| a.rhs(t, x, d),
                        move |t, x, v, o| b.jacobian_times(t, x, v, o),
                        settings,
                    )
                }
            };
            PhaseSolution {
                rows: solution.states,
                counters: solution.counters,
                failure: solution.failure,
            }
        });
        let status = run.failure.map_or(IntegrationStatus::Completed, Into::into);
        self.trajectory(run.rows, &times, run.counters, status)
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

/// (frequency [Hz], damping ratio) of an eigenvalue with Im > 0.
pub fn frequency_and_damping(z: Complex<f64>) -> (f64, f64) {
    (z.im.abs() / (2.0 * std::f64::consts::PI), -z.re / z.norm())
}
