//! The modal operator of a string: the free-top string's exact modes ([`super::exact`]:
//! transfer matrices across sections and inertias, the top drive's inertia at the top)
//! truncated to the lowest K, driven by the PI top drive, with the wall friction and the
//! viscous damping evaluated at the nodes of a quadrature chain and the tight spots at their
//! depths (the continuous counterpart of [`super::dynamics`], as the bench's modal model is of
//! its lumped chain).
//!
//! States y = [q_0 … q_{K−1}, q̇_0 … q̇_{K−1}, z] (modal coordinates of the inertia-normalised
//! modes φ_k, Σ I φ² + ∫ρJφ² dx = 1, the rigid mode first; z = ∫e dt):
//! ```text
//! q̈_k = −ω_k² (q_k + η q̇_k) + φ_k(0) τ − Σ_j φ_k(x_j) [c_j ω(x_j) + F_j f(ω(x_j))] − Σ_s φ_k(d_s) T_s f(ω(d_s))
//! ω(x) = Σ_k φ_k(x) q̇_k,  τ = sat(k_p (Ω_set − ω(0)) + k_i z)
//! ```
//! with η the Kelvin–Voigt time (C_int = ηK is diagonal in the modes), c_j, F_j the quadrature chain's node damping and static wall friction (the same
//! integrals as the FE chain's) and f the Coulomb–Stribeck shape. The damping and friction
//! couple the modes; their stiffness is ω_K², not the chain's highest mode. Surface signals: τ
//! and ω(0).

use super::chain::StringChain;
use super::exact::{ExactString, TopCondition};
use super::parameters::StringParameter;
use super::setpoint::{pi_controller, SetpointProgram};
use super::surface_loop::SurfaceLoop;
use super::wall_friction::{CoulombStribeck, SpeedFrictionLaw};
use super::{DrillString, TopDrive};
use crate::error::ModelError;

/// A tight spot in modal form.
#[derive(Debug, Clone, PartialEq)]
pub struct ModalSpot {
    /// Static level [N·m].
    pub level_n_m: f64,
    /// φ_k(d).
    pub modes: Vec<f64>,
    /// dφ_k/dd (central difference of the transfer relation) [1/m].
    pub mode_slopes: Vec<f64>,
}

/// The modal closed loop.
#[derive(Debug, Clone)]
pub struct ModalStringDynamics {
    /// ω_k [rad/s] (0 first: the rigid mode).
    pub omegas_rad_s: Vec<f64>,
    /// φ_k(0).
    pub top_modes: Vec<f64>,
    /// Quadrature points [m].
    pub points_m: Vec<f64>,
    /// φ_k(x_j), point-major (K per point).
    pub point_modes: Vec<f64>,
    /// c_j [N·m·s/rad].
    pub point_damping_n_m_s: Vec<f64>,
    /// η, Kelvin–Voigt internal damping time [s].
    pub internal_damping_s: f64,
    /// F_j = μ_s × the normal moment [N·m].
    pub point_static_friction_n_m: Vec<f64>,
    /// The normal moment ∫N' r_o per point [N·m] (F_j per unit μ_s).
    pub point_normal_moment_n_m: Vec<f64>,
    /// Tight spots.
    pub spots: Vec<ModalSpot>,
    /// Drive.
    pub drive: TopDrive,
    /// Friction shape.
    pub law: CoulombStribeck,
    /// Set point.
    pub setpoint: SetpointProgram,
}

impl ModalStringDynamics {
    /// The lowest `modes` modes of the free-top string with its top drive (rigid mode
    /// included), the friction and damping at the nodes of a `quadrature_elements` chain.
    pub fn new(
        string: &DrillString,
        modes: usize,
        quadrature_elements: usize,
        setpoint: SetpointProgram,
    ) -> Result<Self, ModelError> {
        if modes < 2 {
            return Err(ModelError::invalid(
                "modes",
                modes as f64,
                "the modal operator needs at least 2 modes (the rigid one and one elastic)",
            ));
        }
        setpoint.validate()?;
        string.wall_friction.validate()?;
        let exact = ExactString::new(string, TopCondition::FreeWithTopDrive)?;
        let spectrum = exact.first_frequencies(modes, 1e-12)?;
        if spectrum.omegas_rad_s.len() < modes {
            return Err(ModelError::invalid(
                "modes",
                modes as f64,
                format!(
                    "only {} modes found below {:.3e} rad/s",
                    spectrum.omegas_rad_s.len(),
                    spectrum.omega_max_rad_s
                ),
            ));
        }
        let shapes: Vec<_> = spectrum
            .omegas_rad_s
            .iter()
            .map(|&w| exact.mode(w))
            .collect();
        let at =
            |x: f64| -> Vec<f64> { shapes.iter().map(|m| exact.mode_value_at(m, x)).collect() };
        // the quadrature of the wall friction and damping: a mesh that does not move with the
        // spots (their depth acts through the exact modes)
        let mut wall_only = string.clone();
        wall_only.tight_spots.clear();
        let chain = StringChain::new(&wall_only, quadrature_elements)?;
        let points_m = chain.node_depth_m.clone();
        let point_modes: Vec<f64> = points_m.iter().flat_map(|&x| at(x)).collect();
        let depth = string.measured_depth_m();
        let spots = string
            .tight_spots
            .iter()
            .map(|s| {
                let d = s.measured_depth_m.clamp(0.0, depth);
                let h = 1e-3;
                let (lo, hi) = ((d - h).max(0.0), (d + h).min(depth));
                let (a, b) = (at(lo), at(hi));
                ModalSpot {
                    level_n_m: s.level_n_m,
                    modes: at(d),
                    mode_slopes: a.iter().zip(&b).map(|(a, b)| (b - a) / (hi - lo)).collect(),
                }
            })
            .collect();
        Ok(Self {
            omegas_rad_s: spectrum.omegas_rad_s,
            top_modes: at(0.0),
            points_m,
            point_modes,
            point_damping_n_m_s: chain.node_damping_n_m_s.clone(),
            internal_damping_s: string.internal_damping_s,
            point_static_friction_n_m: chain.node_static_friction_n_m.clone(),
            point_normal_moment_n_m: chain.node_normal_moment_n_m.clone(),
            spots,
            drive: string.top_drive,
            law: string.wall_friction,
            setpoint,
        })
    }

    /// Number of modes K.
    pub fn modes(&self) -> usize {
        self.omegas_rad_s.len()
    }

    /// φ_k(x_j) for point j.
    fn point(&self, j: usize) -> &[f64] {
        let k = self.modes();
        &self.point_modes[j * k..(j + 1) * k]
    }

    fn dot(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(x, y)| x * y).sum()
    }

    fn controller(&self, t: f64, y: &[f64]) -> (f64, bool, f64, f64) {
        let k = self.modes();
        pi_controller(
            &self.drive,
            &self.setpoint,
            t,
            Self::dot(&self.top_modes, &y[k..2 * k]),
            y[2 * k],
        )
    }
}

impl SurfaceLoop for ModalStringDynamics {
    fn n_states(&self) -> usize {
        2 * self.modes() + 1
    }

    fn setpoint(&self) -> &SetpointProgram {
        &self.setpoint
    }

    fn rhs(&self, t: f64, y: &[f64], dy: &mut [f64]) {
        let k = self.modes();
        let (tau, integrating, _, _) = self.controller(t, y);
        dy[..k].copy_from_slice(&y[k..2 * k]);
        for m in 0..k {
            dy[k + m] = -self.omegas_rad_s[m]
                * self.omegas_rad_s[m]
                * (y[m] + self.internal_damping_s * y[k + m])
                + self.top_modes[m] * tau;
        }
        for j in 0..self.points_m.len() {
            let phi = self.point(j);
            let w = Self::dot(phi, &y[k..2 * k]);
            let (f, _) = self.law.shape_and_slope(w);
            let g = self.point_damping_n_m_s[j] * w + self.point_static_friction_n_m[j] * f;
            for m in 0..k {
                dy[k + m] -= phi[m] * g;
            }
        }
        for s in &self.spots {
            let w = Self::dot(&s.modes, &y[k..2 * k]);
            let g = s.level_n_m * self.law.shape_and_slope(w).0;
            for m in 0..k {
                dy[k + m] -= s.modes[m] * g;
            }
        }
        dy[2 * k] = if integrating {
            self.setpoint.at(t) - Self::dot(&self.top_modes, &y[k..2 * k])
        } else {
            0.0
        };
    }

    fn jacobian_times(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]) {
        let k = self.modes();
        let (_, integrating, dtau_dw0, dtau_dz) = self.controller(t, y);
        let dw0 = Self::dot(&self.top_modes, &v[k..2 * k]);
        let dtau = dtau_dw0 * dw0 + dtau_dz * v[2 * k];
        out[..k].copy_from_slice(&v[k..2 * k]);
        for m in 0..k {
            out[k + m] = -self.omegas_rad_s[m]
                * self.omegas_rad_s[m]
                * (v[m] + self.internal_damping_s * v[k + m])
                + self.top_modes[m] * dtau;
        }
        for j in 0..self.points_m.len() {
            let phi = self.point(j);
            let w = Self::dot(phi, &y[k..2 * k]);
            let dw = Self::dot(phi, &v[k..2 * k]);
            let (_, df) = self.law.shape_and_slope(w);
            let dg = (self.point_damping_n_m_s[j] + self.point_static_friction_n_m[j] * df) * dw;
            for m in 0..k {
                out[k + m] -= phi[m] * dg;
            }
        }
        for s in &self.spots {
            let w = Self::dot(&s.modes, &y[k..2 * k]);
            let dw = Self::dot(&s.modes, &v[k..2 * k]);
            let dg = s.level_n_m * self.law.shape_and_slope(w).1 * dw;
            for m in 0..k {
                out[k + m] -= s.modes[m] * dg;
            }
        }
        out[2 * k] = if integrating { -dw0 } else { 0.0 };
    }

    fn parameter_derivative(&self, p: StringParameter, _t: f64, y: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|o| *o = 0.0);
        let k = self.modes();
        let v = &y[k..2 * k];
        match p {
            StringParameter::WallFrictionCoefficient | StringParameter::DynamicRatio => {
                for j in 0..self.points_m.len() {
                    let phi = self.point(j);
                    let w = Self::dot(phi, v);
                    let g = if p == StringParameter::WallFrictionCoefficient {
                        self.point_normal_moment_n_m[j] * self.law.shape_and_slope(w).0
                    } else {
                        self.point_static_friction_n_m[j] * self.law.shape_ratio_derivative(w)
                    };
                    for m in 0..k {
                        out[k + m] -= phi[m] * g;
                    }
                }
                if p == StringParameter::DynamicRatio {
                    for s in &self.spots {
                        let g =
                            s.level_n_m * self.law.shape_ratio_derivative(Self::dot(&s.modes, v));
                        for m in 0..k {
                            out[k + m] -= s.modes[m] * g;
                        }
                    }
                }
            }
            StringParameter::TightSpotLevel(j) => {
                if let Some(s) = self.spots.get(j) {
                    let f = self.law.shape_and_slope(Self::dot(&s.modes, v)).0;
                    for m in 0..k {
                        out[k + m] = -s.modes[m] * f;
                    }
                }
            }
            StringParameter::TightSpotDepth(j) => {
                if let Some(s) = self.spots.get(j) {
                    // ∂/∂d [φ_m(d) T f(ω(d))], ω(d) = Σ φ_l(d) q̇_l
                    let (f, df) = self.law.shape_and_slope(Self::dot(&s.modes, v));
                    let dw = Self::dot(&s.mode_slopes, v);
                    for m in 0..k {
                        out[k + m] = -s.level_n_m * (s.mode_slopes[m] * f + s.modes[m] * df * dw);
                    }
                }
            }
        }
    }

    fn surface_speed(&self, y: &[f64]) -> f64 {
        let k = self.modes();
        Self::dot(&self.top_modes, &y[k..2 * k])
    }

    fn surface_torque_n_m(&self, t: f64, y: &[f64]) -> f64 {
        self.controller(t, y).0
    }

    fn surface_torque_sensitivity(&self, t: f64, y: &[f64], s: &[f64]) -> f64 {
        let k = self.modes();
        let (_, _, dw, dz) = self.controller(t, y);
        dw * Self::dot(&self.top_modes, &s[k..2 * k]) + dz * s[2 * k]
    }
}
