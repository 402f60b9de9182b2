//! The chain split for the IMEX integrator: the tight spots' friction implicit, the rest
//! explicit.

use super::{StringDynamics, StringParameter};
use crate::drillstring::chain::ChainSpot;
use crate::drillstring::wall_friction::SpeedFrictionLaw;
use crate::numerics::imex::SplitSystem;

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
    pub(super) model: &'a StringDynamics,
    pub(super) params: Vec<StringParameter>,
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
