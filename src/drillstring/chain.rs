//! The finite-element chain of a string: linear two-node torsion elements per section with
//! lumped (diagonal) mass, the top drive and concentrated inertias at nodes.
//!
//! **Mesh rule.** For a target of N elements over the measured depth D, section s of length
//! L_s gets n_s = max(1, round(N L_s / D)) equal elements: every section boundary is a node,
//! no element spans two sections, and the element length is within a factor of two of D/N
//! (except a section shorter than D/(2N), which gets one element). A concentrated inertia sits
//! at the nearest node. A tight spot at depth d inside element [x_e, x_e+1] is a point friction
//! of the material point at d: it sees the interpolated speed ω(d) = (1 − w)ω_e + wω_{e+1},
//! w = (d − x_e)/h, and its torque goes to the two nodes by the same shape functions (the
//! consistent point load), so it breaks loose as one contact wherever it sits and its depth is
//! a smooth parameter inside an element. (Sharing its *level* between the nodes instead makes
//! two contacts that stick and slip apart: the misfit over depth then ripples on the element
//! scale, measured in the field localization.)
//!
//! Element e (length h, GJ, ρJ): stiffness GJ/h between its nodes, ρJh/2 of inertia at each.
//! The lumped-mass frequencies converge to the exact ones from below, error O(h²)
//! (tests/it/field_string.rs measures the order).

use faer::Mat;

use crate::numerics::chain::chain_eigenpairs;

use super::exact::TopCondition;
use super::DrillString;
use crate::error::{ModelError, NumericalError};

/// Gauss–Legendre nodes and weights on [−1, 1], 4 points (friction capacity integrals).
const GAUSS4: [(f64, f64); 4] = [
    (-0.861_136_311_594_052_6, 0.347_854_845_137_453_9),
    (-0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
    (0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
    (0.861_136_311_594_052_6, 0.347_854_845_137_453_9),
];

/// The chain: nodes surface → bit.
#[derive(Debug, Clone, PartialEq)]
pub struct StringChain {
    /// Node depths [m].
    pub node_depth_m: Vec<f64>,
    /// Element stiffness GJ/h [N·m/rad] (node k to k+1).
    pub element_stiffness_n_m: Vec<f64>,
    /// Element internal (Kelvin–Voigt) damping η GJ/h [N·m·s/rad]: the element torque is
    /// k_e Δθ + c_e Δω.
    pub element_damping_n_m_s: Vec<f64>,
    /// Element section index.
    pub element_section: Vec<usize>,
    /// Node inertia from the string (ρJh/2 shares) plus concentrated inertias [kg·m²]; the top
    /// drive is not included.
    pub node_inertia_kg_m2: Vec<f64>,
    /// The top drive's inertia (at node 0) [kg·m²].
    pub top_drive_inertia_kg_m2: f64,
    /// Distributed viscous damping per node, r × the string's share of the node inertia
    /// [N·m·s/rad].
    pub node_damping_n_m_s: Vec<f64>,
    /// Static wall-friction torque per node, ∫ φ_i(x) μ_s N'(x) r_o(x) dx with φ_i the node's
    /// hat function (the consistent load) [N·m].
    pub node_static_friction_n_m: Vec<f64>,
    /// The tight spots on the chain (element, share, level).
    pub tight_spots: Vec<ChainSpot>,
    /// ∫ φ_i(x) N'(x) r_o(x) dx [N·m]: the static wall friction per unit
    /// friction coefficient (`node_static_friction_n_m` = μ_s × this).
    pub node_normal_moment_n_m: Vec<f64>,
    /// Elements per section (the mesh rule's result).
    pub elements_per_section: Vec<usize>,
}

/// A tight spot on the chain: inside `element`, at the share `weight` = w of its lower node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainSpot {
    /// Element e (nodes e, e+1).
    pub element: usize,
    /// w = (d − x_e)/h ∈ [0, 1].
    pub weight: f64,
    /// Static level [N·m].
    pub level_n_m: f64,
}

impl ChainSpot {
    /// ω(d) = (1 − w)ω_e + wω_{e+1}: the speed of the material point at the spot.
    pub fn speed(&self, omega: &[f64]) -> f64 {
        (1.0 - self.weight) * omega[self.element] + self.weight * omega[self.element + 1]
    }

    /// Adds `torque` acting at the spot to its two nodes, (1 − w) and w.
    pub fn distribute(&self, torque: f64, nodes: &mut [f64]) {
        nodes[self.element] += (1.0 - self.weight) * torque;
        nodes[self.element + 1] += self.weight * torque;
    }
}

/// Frequencies and M-normalised modes of the chain.
#[derive(Debug, Clone)]
pub struct ChainEigen {
    /// ω_j [rad/s], ascending.
    pub omegas_rad_s: Vec<f64>,
    /// Modes (columns), Σ M_i φ_i² = 1, over the free nodes.
    pub modes: Mat<f64>,
    /// The first free node (1 when the top is clamped).
    pub first_node: usize,
}

impl StringChain {
    /// Meshes a string with about `target_elements` elements (mesh rule in the module docs).
    pub fn new(string: &DrillString, target_elements: usize) -> Result<Self, ModelError> {
        string.validate()?;
        if target_elements == 0 {
            return Err(ModelError::invalid(
                "elements",
                0.0,
                "a chain needs at least one element",
            ));
        }
        let depth = string.measured_depth_m();
        let bounds = string.section_boundaries_m();
        let mut node_depth = vec![0.0];
        let mut element_section = Vec::new();
        let mut per_section = Vec::new();
        for (k, s) in string.sections.iter().enumerate() {
            let n = ((target_elements as f64 * s.length_m / depth).round() as usize).max(1);
            per_section.push(n);
            for e in 1..=n {
                node_depth.push(if e == n {
                    bounds[k + 1]
                } else {
                    bounds[k] + s.length_m * e as f64 / n as f64
                });
                element_section.push(k);
            }
        }
        let n_nodes = node_depth.len();
        let mut stiffness = Vec::with_capacity(n_nodes - 1);
        let mut inertia = vec![0.0; n_nodes];
        let mut friction = vec![0.0; n_nodes];
        for e in 0..n_nodes - 1 {
            let s = &string.sections[element_section[e]];
            let (a, b) = (node_depth[e], node_depth[e + 1]);
            let h = b - a;
            stiffness.push(s.torsional_stiffness_n_m2() / h);
            let half = 0.5 * s.inertia_per_length_kg_m() * h;
            inertia[e] += half;
            inertia[e + 1] += half;
            // normal moment ∫φ N' r_o of the element's two hat functions φ (the consistent
            // load of a distributed torque), 4-point Gauss on the survey
            let (mid, rad) = (0.5 * (a + b), 0.5 * h);
            for (x, w) in GAUSS4 {
                let md = mid + rad * x;
                let load = w
                    * rad
                    * string.normal_force_per_length_n_m(md)
                    * 0.5
                    * string.section_at(md).outer_diameter_m;
                let upper = (b - md) / h;
                friction[e] += upper * load;
                friction[e + 1] += (1.0 - upper) * load;
            }
        }
        let damping: Vec<f64> = inertia
            .iter()
            .map(|m| string.damping_rate_per_s * m)
            .collect();
        let element_damping = stiffness
            .iter()
            .map(|k| string.internal_damping_s * k)
            .collect();
        let nearest = |md: f64| {
            node_depth
                .iter()
                .enumerate()
                .min_by(|a, b| (a.1 - md).abs().total_cmp(&(b.1 - md).abs()))
                .map(|(k, _)| k)
                .unwrap_or(0)
        };
        for c in &string.inertias {
            inertia[nearest(c.measured_depth_m)] += c.inertia_kg_m2;
        }
        let tight = string
            .tight_spots
            .iter()
            .map(|t| {
                let (element, weight) = element_share(&node_depth, t.measured_depth_m);
                ChainSpot {
                    element,
                    weight,
                    level_n_m: t.level_n_m,
                }
            })
            .collect();
        let normal_moment = friction.clone();
        let mu = string.wall_friction.static_coefficient;
        friction.iter_mut().for_each(|f| *f *= mu);
        Ok(Self {
            node_depth_m: node_depth,
            element_stiffness_n_m: stiffness,
            element_damping_n_m_s: element_damping,
            element_section,
            node_inertia_kg_m2: inertia,
            top_drive_inertia_kg_m2: string.top_drive.inertia_kg_m2,
            node_damping_n_m_s: damping,
            node_static_friction_n_m: friction,
            tight_spots: tight,
            node_normal_moment_n_m: normal_moment,
            elements_per_section: per_section,
        })
    }

    /// Number of nodes.
    pub fn n_nodes(&self) -> usize {
        self.node_depth_m.len()
    }

    /// Node inertias with the top drive at node 0 [kg·m²].
    pub fn mass_with_top_drive(&self) -> Vec<f64> {
        let mut m = self.node_inertia_kg_m2.clone();
        m[0] += self.top_drive_inertia_kg_m2;
        m
    }

    /// (K θ)_i: the elastic torque on each node (positive restoring) [N·m].
    pub fn elastic_torque(&self, theta: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|o| *o = 0.0);
        for (e, k) in self.element_stiffness_n_m.iter().enumerate() {
            let t = k * (theta[e] - theta[e + 1]);
            out[e] += t;
            out[e + 1] -= t;
        }
    }

    /// (K θ + C_int ω)_i: the elastic and internal-damping torque on each node (positive
    /// restoring) [N·m]; C_int = η K (Kelvin–Voigt). Returns the internal damping's power
    /// Σ_e c_e (Δω_e)² [W].
    pub fn internal_torque(&self, theta: &[f64], omega: &[f64], out: &mut [f64]) -> f64 {
        self.elastic_torque(theta, out);
        let mut power = 0.0;
        for (e, c) in self.element_damping_n_m_s.iter().enumerate() {
            if *c == 0.0 {
                continue;
            }
            let dw = omega[e] - omega[e + 1];
            let t = c * dw;
            out[e] += t;
            out[e + 1] -= t;
            power += t * dw;
        }
        power
    }

    /// Whether the chain has internal damping.
    pub fn has_internal_damping(&self) -> bool {
        self.element_damping_n_m_s.iter().any(|c| *c != 0.0)
    }

    /// Eigenpairs of Kφ = ω²Mφ (faer, through M^{-1/2}), top free with the top drive or
    /// clamped.
    pub fn eigen(&self, top: TopCondition) -> Result<ChainEigen, NumericalError> {
        let first = usize::from(top == TopCondition::Clamped);
        let pairs = chain_eigenpairs(
            &self.element_stiffness_n_m,
            &self.mass_with_top_drive(),
            first,
            "string chain eigen-decomposition",
        )?;
        Ok(ChainEigen {
            omegas_rad_s: pairs.mu.iter().map(|m| m.max(0.0).sqrt()).collect(),
            modes: pairs.modes,
            first_node: first,
        })
    }

    /// dω_j/dG_s for each section [rad/s/Pa]: dω²/dG_s = Σ_{e∈s} (k_e/G_s)(φ_{e+1} − φ_e)²
    /// with φ M-normalised (Rayleigh; the mass does not depend on G).
    pub fn frequency_shear_sensitivities(
        &self,
        eigen: &ChainEigen,
        j: usize,
        shear_modulus_pa: &[f64],
    ) -> Vec<f64> {
        let w = eigen.omegas_rad_s[j];
        let mut d = vec![0.0; shear_modulus_pa.len()];
        if w == 0.0 {
            return d;
        }
        let f = eigen.first_node;
        let phi = |node: usize| {
            if node < f {
                0.0
            } else {
                eigen.modes[(node - f, j)]
            }
        };
        for (e, k) in self.element_stiffness_n_m.iter().enumerate() {
            let s = self.element_section[e];
            d[s] += k / shear_modulus_pa[s] * (phi(e + 1) - phi(e)).powi(2) / (2.0 * w);
        }
        d
    }
}

/// (element e, w) with node_depth[e] ≤ d ≤ node_depth[e+1] and w = (d − x_e)/h ∈ [0, 1].
fn element_share(node_depth: &[f64], md_m: f64) -> (usize, f64) {
    let last = node_depth.len() - 2;
    let e = node_depth
        .windows(2)
        .position(|w| md_m <= w[1])
        .unwrap_or(last)
        .min(last);
    let h = node_depth[e + 1] - node_depth[e];
    (e, ((md_m - node_depth[e]) / h).clamp(0.0, 1.0))
}
