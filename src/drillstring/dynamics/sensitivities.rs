//! The closed loop's parameter sensitivities: ∂f/∂p, ∂τ/∂y, the augmented right-hand side
//! with the friction laws evaluated once, and the loop as a [`SurfaceLoop`].

use super::{FrictionSlopes, FrictionSplit, MeshTerms, RhsTerms, StringDynamics, StringParameter};
use crate::drillstring::chain::{ChainSpot, MeshDerivative};
use crate::drillstring::setpoint::SetpointProgram;
use crate::drillstring::surface_loop::{
    generic_augmented_rhs, simulate_loop_with_sensitivities, LoopSensitivities, SurfaceLoop,
};
use crate::drillstring::wall_friction::SpeedFrictionLaw;
use crate::numerics::imex::SplitSystem;
use crate::numerics::ode::{IntegratorSettings, OdeFailure};

impl StringDynamics {
    /// ∂f/∂p at (t, y): the explicit dependence of the right-hand side on a parameter
    /// (the chain's wall friction is μ_s × its normal moment; a tight spot at its own node
    /// moves the nodes of its section with its depth, [`Self::add_mesh_parameter_derivative`];
    /// one inside an element acts at ω(d) = (1 − w)ω_e + wω_{e+1} and loads its nodes by
    /// (1 − w, w), w = (d − x_e)/h, so ∂/∂d moves both the share and the speed it sees).
    pub fn parameter_derivative(&self, p: StringParameter, t: f64, y: &[f64], out: &mut [f64]) {
        self.wall_parameter_derivative(p, y, out);
        self.add_spot_parameter_derivative(p, y, out);
        if self.mesh_derivative(p).is_some() {
            let mut dy = vec![0.0; y.len()];
            self.state_rhs(t, y, &mut dy, None, RhsTerms::All);
            let n = self.n_nodes();
            self.add_mesh_parameter_derivative(p, y, &dy[n..2 * n], MeshTerms::ALL, out);
        }
    }

    /// The mesh derivative of a depth parameter whose spot has a node of its own.
    fn mesh_derivative(&self, p: StringParameter) -> Option<&MeshDerivative> {
        match p {
            StringParameter::TightSpotDepth(k) => self
                .chain
                .tight_spots
                .get(k)
                .and_then(|s| s.mesh_derivative.as_ref()),
            _ => None,
        }
    }

    /// Adds ∂/∂d of a part of the speed rows for a spot at its own node (the chain's arrays
    /// move with d, [`MeshDerivative`]):
    /// [−∂k_e Δθ_e − ∂c_e Δω_e (elastic) − ∂c_i ω_i − ∂F_i f(ω_i) (wall) − ∂M_i a_i]/M_i, with a_i
    /// the part's speed rows at y (M_i ω̇_i = torque_i, so ∂ω̇_i = (∂torque_i − ∂M_i ω̇_i)/M_i).
    pub(super) fn add_mesh_parameter_derivative(
        &self,
        p: StringParameter,
        y: &[f64],
        acceleration: &[f64],
        terms: MeshTerms,
        out: &mut [f64],
    ) {
        let Some(m) = self.mesh_derivative(p) else {
            return;
        };
        let n = self.n_nodes();
        let (theta, omega) = (&y[..n], &y[n..2 * n]);
        let mut torque: Vec<f64> = (0..n).map(|i| -m.inertia[i] * acceleration[i]).collect();
        if terms.elastic {
            for e in 0..n - 1 {
                let t = m.stiffness[e] * (theta[e] - theta[e + 1])
                    + m.element_damping[e] * (omega[e] - omega[e + 1]);
                torque[e] -= t;
                torque[e + 1] += t;
            }
        }
        if terms.wall {
            for i in 0..n {
                let f = if m.static_friction[i] != 0.0 {
                    m.static_friction[i] * self.law.shape_and_slope(omega[i]).0
                } else {
                    0.0
                };
                torque[i] -= m.node_damping[i] * omega[i] + f;
            }
        }
        for i in 0..n {
            out[n + i] += torque[i] / self.mass[i];
        }
    }

    /// Adds the tight spots' part of [`Self::parameter_derivative`] to `out`.
    pub(super) fn add_spot_parameter_derivative(
        &self,
        p: StringParameter,
        y: &[f64],
        out: &mut [f64],
    ) {
        let n = self.n_nodes();
        let omega = &y[n..2 * n];
        for (k, spot) in self.chain.tight_spots.iter().enumerate() {
            let (a, b) = self.spot_torque_derivative(p, k, spot, omega);
            out[n + spot.element] += a / self.mass[spot.element];
            out[n + spot.element + 1] += b / self.mass[spot.element + 1];
        }
    }

    /// The wall-friction part of [`Self::parameter_derivative`] (0 for a spot's depth and level).
    pub(super) fn wall_parameter_derivative(&self, p: StringParameter, y: &[f64], out: &mut [f64]) {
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
            StringParameter::TightSpotDepth(_) | StringParameter::TightSpotLevel(_) => {}
        }
    }

    /// ∂/∂p of the friction torque tight spot `k` puts on its nodes (e, e+1), before the
    /// masses, at node speeds ω: the ratio moves every spot's law; a depth or a level moves its
    /// own spot only (∂w/∂d = 1/h, ∂ω(d)/∂d = (ω_{e+1} − ω_e)/h).
    pub(super) fn spot_torque_derivative(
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
            // a spot at its own node moves with it: its depth acts through the mesh
            StringParameter::TightSpotDepth(_) if spot.mesh_derivative.is_some() => (0.0, 0.0),
            StringParameter::TightSpotDepth(j) | StringParameter::TightSpotLevel(j) if j == k => {
                let (shape, shape_slope) = self.law.shape_and_slope(spot.speed(omega));
                if matches!(p, StringParameter::TightSpotLevel(_)) {
                    (-(1.0 - w) * shape, -w * shape)
                } else {
                    let (f, df) = (spot.level_n_m * shape, spot.level_n_m * shape_slope);
                    let h = self.chain.node_depth_m[e + 1] - self.chain.node_depth_m[e];
                    let dspeed = (omega[e + 1] - omega[e]) / h;
                    (f / h - (1.0 - w) * df * dspeed, -f / h - w * df * dspeed)
                }
            }
            StringParameter::TightSpotDepth(_) | StringParameter::TightSpotLevel(_) => (0.0, 0.0),
        }
    }

    /// ∂τ/∂y·s: the surface torque's sensitivity from a state sensitivity s.
    pub fn surface_torque_sensitivity(&self, t: f64, y: &[f64], s: &[f64]) -> f64 {
        let n = self.n_nodes();
        let (_, _, dw, dz) = self.controller(t, y);
        dw * s[n] + dz * s[2 * n]
    }

    /// [`simulate_loop_with_sensitivities`] on the chain.
    pub fn simulate_with_sensitivities(
        &self,
        params: &[StringParameter],
        times_s: &[f64],
        settings: IntegratorSettings,
        start: Option<(&[f64], &[Vec<f64>])>,
    ) -> Result<LoopSensitivities, OdeFailure> {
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
    fn parameter_derivative(&self, p: StringParameter, t: f64, y: &[f64], out: &mut [f64]) {
        StringDynamics::parameter_derivative(self, p, t, y, out)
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
        self.fused_augmented_rhs(t, y, params, sens, dy, dsens, RhsTerms::All)
    }
    fn imex_split(
        &self,
        params: &[StringParameter],
        wall_implicit: bool,
    ) -> Result<Box<dyn SplitSystem + '_>, String> {
        Ok(Box::new(self.friction_split(params, wall_implicit)?))
    }
}

impl StringDynamics {
    /// [`SurfaceLoop::augmented_rhs`] with the friction laws evaluated once (no work
    /// integrals); with [`RhsTerms::NoSpots`] the tight spots are left out of f, J s_q and
    /// ∂f/∂p_q, with [`RhsTerms::Conservative`] all friction and the node damping (every
    /// parameter is a friction parameter: ∂f/∂p_q = 0 then).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn fused_augmented_rhs(
        &self,
        t: f64,
        y: &[f64],
        params: &[StringParameter],
        sens: &[f64],
        dy: &mut [f64],
        dsens: &mut [f64],
        terms: RhsTerms,
    ) {
        let n = self.n_nodes();
        let m = self.n_states();
        let mut slopes = FrictionSlopes {
            shape: vec![0.0; n],
            slope: vec![0.0; n],
            spot: vec![0.0; self.chain.tight_spots.len()],
        };
        let ((_, integrating, dtau_dw0, dtau_dz), _, _) =
            self.state_rhs(t, y, dy, Some(&mut slopes), terms);
        let mut elastic = vec![0.0; n];
        let mut col = vec![0.0; m];
        let all = terms == RhsTerms::All;
        let active = if all { self.chain.tight_spots.len() } else { 0 };
        for (q, p) in params.iter().enumerate() {
            let s = &sens[q * m..(q + 1) * m];
            let o = &mut dsens[q * m..(q + 1) * m];
            self.chain
                .internal_torque(&s[..n], &s[n..2 * n], &mut elastic);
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
            match (terms, *p) {
                (RhsTerms::Conservative, _) => {}
                (_, StringParameter::WallFrictionCoefficient) => {
                    for i in 0..n {
                        o[n + i] -=
                            self.chain.node_normal_moment_n_m[i] * slopes.shape[i] / self.mass[i];
                    }
                }
                (RhsTerms::All, _) => {
                    self.wall_parameter_derivative(*p, y, &mut col);
                    self.add_spot_parameter_derivative(*p, y, &mut col);
                    o.iter_mut().zip(&col).for_each(|(a, c)| *a += c);
                }
                (RhsTerms::NoSpots, _) => {
                    self.wall_parameter_derivative(*p, y, &mut col);
                    o.iter_mut().zip(&col).for_each(|(a, c)| *a += c);
                }
            }
            // the part's own speed rows carry its share of the mesh term
            self.add_mesh_parameter_derivative(*p, y, &dy[n..2 * n], terms.mesh_terms(), o);
        }
    }

    /// The chain split for the IMEX integrator ([`FrictionSplit`]) with sensitivities to
    /// `params`: the tight spots implicit, and the wall friction and node damping too with
    /// `wall_implicit`. Refused with the work integrals tracked, or when two tight spots share
    /// a node (their stage equations would couple).
    pub fn friction_split(
        &self,
        params: &[StringParameter],
        wall_implicit: bool,
    ) -> Result<FrictionSplit<'_>, String> {
        if self.track_work {
            return Err("the IMEX split does not carry the work integrals".into());
        }
        FrictionSplit::new(self, params, wall_implicit)
    }
}
