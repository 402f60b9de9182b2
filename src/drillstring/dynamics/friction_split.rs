//! The chain split for the IMEX integrator: the tight spots' friction implicit, and with
//! `imex_wall` the wall friction and the node damping too; the chain's elastic and internal
//! torques, the drive and the controller explicit.

use super::{MeshTerms, RhsTerms, StringDynamics, StringParameter};
use crate::drillstring::chain::ChainSpot;
use crate::drillstring::wall_friction::SpeedFrictionLaw;
use crate::numerics::imex::SplitSystem;

/// The chain split for [`crate::numerics::imex`]. The implicit part acts on the node speeds
/// only and is local (below with the wall implicit; without it F_i = c_i = 0 in the stage
/// equations and those terms are explicit): node i's wall friction F_i f(ω_i) and damping c_i ω_i depend on ω_i
/// alone, a tight spot's T f(ω(d)) on its element's two nodes. Its stage equation, per node,
/// ```text
/// M_i (ω_i − ω_Z,i) + g [F_i f(ω_i) + c_i ω_i + Σ_s φ_{s,i} q_s] = 0,   q_s = T_s f(ω(d_s))
/// ```
/// is scalar for a node without a spot (a root lies within ±gF_i/(M_i + gc_i) of
/// M_iω_Z/(M_i + gc_i) since |f| ≤ 1: safeguarded Newton); for a spot's two nodes it is solved
/// as a scalar equation in the spot torque q ∈ [−T, T], each node's speed being the scalar root
/// at that q (nested, both bracketed). Why: with a regularization speed of a few mrad/s the
/// wall friction's slope F_i/ω_ε on a stuck node is a real eigenvalue of 10⁴ 1/s or more that
/// holds an explicit method far below the chain's wave limit; here the step follows the waves.
/// A sensitivity's stage equation is linear with the same structure:
/// ```text
/// a_i σ_i = M_i(σ_Z,i + gβ_i) − g Σ_s φ_{s,i} λ_s,  a_i = M_i + g(F_i f'(ω_i) + c_i),
/// λ_s = T_s f'(ω(d_s)) Σ_i φ_{s,i} σ_i
/// ```
/// with β = ∂f_I/∂p (every parameter is a friction parameter).
#[derive(Debug, Clone)]
pub struct FrictionSplit<'a> {
    model: &'a StringDynamics,
    params: Vec<StringParameter>,
    /// Per node, the tight spot that loads it (at most one).
    spot_of_node: Vec<Option<usize>>,
    /// Whether the wall friction and node damping are implicit.
    wall_implicit: bool,
}

/// The root of M(ω − z) + g(F f(ω) + cω) + gφq = 0 at a node.
struct NodeEquation {
    mass: f64,
    level: f64,
    damping: f64,
}

impl<'a> FrictionSplit<'a> {
    /// The split of `model` with sensitivities to `params`; refused when two tight spots share
    /// a node.
    pub(super) fn new(
        model: &'a StringDynamics,
        params: &[StringParameter],
        wall_implicit: bool,
    ) -> Result<Self, String> {
        let mut spot_of_node = vec![None; model.n_nodes()];
        for (k, spot) in model.chain.tight_spots.iter().enumerate() {
            for node in spot.loaded_nodes() {
                if spot_of_node[node].replace(k).is_some() {
                    return Err(
                        "two tight spots share a chain node: the IMEX split solves one spot at a time"
                            .into(),
                    );
                }
            }
        }
        Ok(Self {
            model,
            params: params.to_vec(),
            spot_of_node,
            wall_implicit,
        })
    }

    /// Node i's stage equation (its wall terms 0 when they are explicit).
    fn node(&self, i: usize) -> NodeEquation {
        let chain = &self.model.chain;
        let wall = if self.wall_implicit { 1.0 } else { 0.0 };
        NodeEquation {
            mass: self.model.mass[i],
            level: wall * chain.node_static_friction_n_m[i],
            damping: wall * chain.node_damping_n_m_s[i],
        }
    }

    /// The node's speed with an extra torque `load` [N·m] on it, and the Newton iterations.
    fn node_speed(
        &self,
        i: usize,
        omega_z: f64,
        g: f64,
        load: f64,
    ) -> Result<(f64, usize), String> {
        let NodeEquation {
            mass,
            level,
            damping,
        } = self.node(i);
        let law = &self.model.law;
        let a = mass + g * damping;
        let centre = (mass * omega_z - g * load) / a;
        let c = g * level / a;
        if c == 0.0 {
            return Ok((centre, 0));
        }
        // ω − centre + c f(ω) = 0, a root within ±c of the centre: of the centre's sign beyond
        // it (start there), else possibly stuck (start from the law linearized at rest,
        // f ≈ ω/ω_ε). Newton's step is accepted once it is below 1e-10 of the speed scale: the
        // convergence is quadratic (the next step would be ~1e-20 relative), and the caller
        // evaluates the law once at the result anyway.
        let (mut lo, mut hi) = (centre - c, centre + c);
        let epsilon = law.regularization_speed_rad_s;
        let mut w = if centre.abs() > c {
            centre
        } else {
            centre / (1.0 + c / epsilon)
        };
        let tol = 1e-10 * (centre.abs() + epsilon);
        for it in 1..=100 {
            let (f, df) = law.shape_and_slope(w);
            let phi = w - centre + c * f;
            if phi > 0.0 {
                hi = w;
            } else {
                lo = w;
            }
            let slope = 1.0 + c * df;
            let mut next = w - phi / slope;
            if !(slope > 0.0 && next >= lo && next <= hi) {
                next = 0.5 * (lo + hi);
            }
            if (next - w).abs() <= tol || hi - lo <= tol {
                return Ok((next, it));
            }
            w = next;
        }
        Err(format!(
            "node {i}'s friction stage equation did not converge (ω_Z = {omega_z} rad/s, gF/M = {c})"
        ))
    }

    /// A spot's two node speeds at the root q of q − T f(ω(d; q)) = 0 on [−T, T] (the spot
    /// torque), each node at its scalar root under the load φq. Returns (ω_e, ω_{e+1},
    /// iterations).
    fn spot_speeds(
        &self,
        spot: &ChainSpot,
        z: &[f64],
        g: f64,
    ) -> Result<(f64, f64, usize), String> {
        let (e, w) = (spot.element, spot.weight);
        let law = &self.model.law;
        let level = spot.level_n_m;
        let mut iterations = 0;
        let mut at = |q: f64| -> Result<(f64, f64, f64, f64), String> {
            let (we, ie) = self.node_speed(e, z[e], g, (1.0 - w) * q)?;
            let (we1, ie1) = self.node_speed(e + 1, z[e + 1], g, w * q)?;
            iterations += ie + ie1;
            let speed = (1.0 - w) * we + w * we1;
            let (f, df) = law.shape_and_slope(speed);
            // dω(d)/dq = −g Σ φ²/a_i, a_i = M_i + g(F_i f'(ω_i) + c_i) (no law where F_i = 0:
            // the wall explicit)
            let slope_of = |i: usize, wi: f64| {
                let eq = self.node(i);
                let df = if eq.level != 0.0 {
                    law.shape_and_slope(wi).1
                } else {
                    0.0
                };
                eq.mass + g * (eq.level * df + eq.damping)
            };
            let dspeed = -g * ((1.0 - w).powi(2) / slope_of(e, we) + w * w / slope_of(e + 1, we1));
            Ok((we, we1, q - level * f, 1.0 - level * df * dspeed))
        };
        if level == 0.0 || g == 0.0 {
            let (we, we1, _, _) = at(0.0)?;
            return Ok((we, we1, iterations));
        }
        let (mut lo, mut hi) = (-level, level);
        let mut q = 0.0;
        let tol = 1e-13 * level;
        for _ in 0..100 {
            let (we, we1, phi, slope) = at(q)?;
            if phi.abs() <= tol {
                return Ok((we, we1, iterations));
            }
            if phi > 0.0 {
                hi = q;
            } else {
                lo = q;
            }
            let mut next = q - phi / slope;
            if !(slope > 0.0 && next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            if hi - lo <= tol {
                let (we, we1, _, _) = at(next)?;
                return Ok((we, we1, iterations));
            }
            q = next;
        }
        Err(format!(
            "a tight spot's stage equation did not converge (level {level} N·m, g = {g} s)"
        ))
    }

    /// Per node (f(ω_i), f'(ω_i)) (0 where the node has no wall friction), per spot
    /// (f(ω(d)), f'(ω(d))): the law evaluated once for a stage.
    fn shapes(&self, omega: &[f64]) -> (Vec<(f64, f64)>, Vec<(f64, f64)>) {
        let d = self.model;
        let nodes = (0..d.n_nodes())
            .map(|i| {
                if self.wall_implicit && d.chain.node_static_friction_n_m[i] != 0.0 {
                    d.law.shape_and_slope(omega[i])
                } else {
                    (0.0, 0.0)
                }
            })
            .collect();
        let spots = d
            .chain
            .tight_spots
            .iter()
            .map(|s| d.law.shape_and_slope(s.speed(omega)))
            .collect();
        (nodes, spots)
    }

    /// Per node a_i = M_i + g(F_i f'(ω_i) + c_i).
    fn diagonal(&self, g: f64, nodes: &[(f64, f64)]) -> Vec<f64> {
        (0..nodes.len())
            .map(|i| {
                let eq = self.node(i);
                eq.mass + g * (eq.level * nodes[i].1 + eq.damping)
            })
            .collect()
    }

    /// (I − g J_I)⁻¹ applied to the speed rows: `rhs` holds M_i(σ_Z,i + gβ_i) on entry and
    /// σ on exit (the structure in the type's docs), with `a` from [`Self::diagonal`].
    fn solve_linear(&self, g: f64, a: &[f64], spots: &[(f64, f64)], rhs: &mut [f64]) {
        for (spot, (_, df)) in self.model.chain.tight_spots.iter().zip(spots) {
            let (e, w) = (spot.element, spot.weight);
            let slope = spot.level_n_m * df;
            let u = (1.0 - w) * rhs[e] / a[e] + w * rhs[e + 1] / a[e + 1];
            let kappa = (1.0 - w).powi(2) / a[e] + w * w / a[e + 1];
            let lambda = slope * u / (1.0 + g * slope * kappa);
            rhs[e] -= g * (1.0 - w) * lambda;
            rhs[e + 1] -= g * w * lambda;
        }
        rhs.iter_mut().zip(a).for_each(|(r, a)| *r /= a);
    }
}

impl SplitSystem for FrictionSplit<'_> {
    fn len(&self) -> usize {
        self.model.n_states() * (1 + self.params.len())
    }

    fn explicit_rhs(&self, t: f64, y: &[f64], out: &mut [f64]) {
        let m = self.model.n_states();
        let (state, sens) = y.split_at(m);
        let (d_state, d_sens) = out.split_at_mut(m);
        let terms = if self.wall_implicit {
            RhsTerms::Conservative
        } else {
            RhsTerms::NoSpots
        };
        if self.params.is_empty() {
            self.model.state_rhs(t, state, d_state, None, terms);
        } else {
            self.model
                .fused_augmented_rhs(t, state, &self.params, sens, d_state, d_sens, terms);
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
        if g > 0.0 {
            let omega_z = z[n..2 * n].to_vec();
            for i in 0..n {
                if self.wall_implicit && self.spot_of_node[i].is_none() {
                    let (w, it) = self.node_speed(i, omega_z[i], g, 0.0)?;
                    z[n + i] = w;
                    iterations += it;
                }
            }
            for spot in &d.chain.tight_spots {
                let (we, we1, it) = self.spot_speeds(spot, &omega_z, g)?;
                // a node the spot does not load keeps its own stage solution (another spot's,
                // or the wall's)
                if spot.weight < 1.0 {
                    z[n + spot.element] = we;
                }
                if spot.weight > 0.0 {
                    z[n + spot.element + 1] = we1;
                }
                iterations += it;
            }
        }
        // f_I's speed rows −(F_i f(ω_i) + c_i ω_i + Σ φ q_s)/M_i at the stage's speeds
        let omega = z[n..2 * n].to_vec();
        let (nodes, spots) = self.shapes(&omega);
        let mut torque: Vec<f64> = (0..n)
            .map(|i| {
                let eq = self.node(i);
                -(eq.level * nodes[i].0 + eq.damping * omega[i])
            })
            .collect();
        for (spot, (f, _)) in d.chain.tight_spots.iter().zip(&spots) {
            spot.distribute(-spot.level_n_m * f, &mut torque);
        }
        for i in 0..n {
            fi[n + i] = torque[i] / d.mass[i];
        }
        if self.params.is_empty() {
            return Ok(iterations);
        }
        let a = self.diagonal(g, &nodes);
        let mut beta = vec![0.0; m];
        let mut sigma = vec![0.0; n];
        // f_I's speed rows: its share of a depth's mesh term
        let acceleration = fi[n..2 * n].to_vec();
        let terms = MeshTerms {
            elastic: false,
            wall: self.wall_implicit,
        };
        for (q, p) in self.params.iter().enumerate() {
            let o = m * (1 + q);
            if !self.wall_implicit {
                beta.iter_mut().for_each(|b| *b = 0.0);
            } else if *p == StringParameter::WallFrictionCoefficient {
                for i in 0..n {
                    beta[n + i] = -d.chain.node_normal_moment_n_m[i] * nodes[i].0 / d.mass[i];
                }
            } else {
                d.wall_parameter_derivative(*p, z, &mut beta);
            }
            if *p != StringParameter::WallFrictionCoefficient || !self.wall_implicit {
                d.add_spot_parameter_derivative(*p, z, &mut beta);
            }
            d.add_mesh_parameter_derivative(*p, z, &acceleration, terms, &mut beta);
            if g > 0.0 {
                for i in 0..n {
                    sigma[i] = d.mass[i] * (z[o + n + i] + g * beta[n + i]);
                }
                self.solve_linear(g, &a, &spots, &mut sigma);
            } else {
                sigma.copy_from_slice(&z[o + n..o + 2 * n]);
            }
            // f_I's sensitivity rows J_I σ + β at the stage's solution σ
            for i in 0..n {
                let eq = self.node(i);
                torque[i] = -(eq.level * nodes[i].1 + eq.damping) * sigma[i];
            }
            for (spot, (_, df)) in d.chain.tight_spots.iter().zip(&spots) {
                spot.distribute(-spot.level_n_m * df * spot.speed(&sigma), &mut torque);
            }
            for i in 0..n {
                fi[o + n + i] = torque[i] / d.mass[i] + beta[n + i];
                z[o + n + i] = sigma[i];
            }
        }
        Ok(iterations)
    }

    /// (I − g J_I(y))⁻¹ on the speed rows of the state's error.
    fn filter_error(&self, g: f64, y: &[f64], error: &mut [f64]) {
        let d = self.model;
        let n = d.n_nodes();
        if error.len() < 2 * n {
            return;
        }
        let (nodes, spots) = self.shapes(&y[n..2 * n]);
        let a = self.diagonal(g, &nodes);
        let mut rhs: Vec<f64> = (0..n).map(|i| d.mass[i] * error[n + i]).collect();
        self.solve_linear(g, &a, &spots, &mut rhs);
        error[n..2 * n].copy_from_slice(&rhs);
    }
}
