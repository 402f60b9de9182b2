//! The finite-element chain of a string: linear two-node torsion elements per section with
//! lumped (diagonal) mass, the top drive and concentrated inertias at nodes.
//!
//! **Mesh rule.** For a target of N elements over the measured depth D, every section
//! boundary and every tight spot is a node: a section is cut at the spots inside it, and a
//! piece of length L gets max(1, round(N L / D)) equal elements. No element spans two
//! sections, and the element length is within a factor of two of D/N (except a piece shorter
//! than D/(2N), which gets one element). A concentrated inertia sits at the nearest node.
//!
//! **Tight spots.** A tight spot at depth d is a point friction of the material point at d.
//! At its own node it holds that node, and its depth moves the nodes of its section at fixed
//! element counts ([`MeshDerivative`]): the record is then smooth in d and converges in depth
//! as the mesh is refined. (Inside an element, as the shape functions place it, ω(d) =
//! (1 − w)ω_e + wω_{e+1}, w = (d − x_e)/h, and the consistent point load: a stuck spot then
//! holds a mix of two nodes, and the misfit over depth has a spike at every node, 15 χ² units
//! high on Well B at 120 elements, that moved the estimated depth by metres between meshes;
//! docs/field.md.) A spot closer than a tenth of D/N to a section boundary or to another
//! spot's node keeps that placement inside its element.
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

/// A tight spot on the chain: inside `element`, at the share `weight` = w of its lower node
/// (0 or 1 where the mesh has a node at the spot).
#[derive(Debug, Clone, PartialEq)]
pub struct ChainSpot {
    /// Element e (nodes e, e+1).
    pub element: usize,
    /// w = (d − x_e)/h ∈ [0, 1].
    pub weight: f64,
    /// Static level [N·m].
    pub level_n_m: f64,
    /// Where the mesh has a node at the spot: how the chain's arrays move with its depth (the
    /// spot's node carries the nodes of its section along); None where it sits inside an
    /// element (then ∂/∂d moves its share w).
    pub mesh_derivative: Option<MeshDerivative>,
}

/// ∂/∂d of the chain's arrays for a tight spot at a node, at fixed element counts (only the
/// nodes and elements of the spot's section move).
#[derive(Debug, Clone, PartialEq)]
pub struct MeshDerivative {
    /// ∂k_e/∂d per element [N·m/rad/m].
    pub stiffness: Vec<f64>,
    /// ∂c_e/∂d of the internal damping η k_e per element [N·m·s/rad/m].
    pub element_damping: Vec<f64>,
    /// ∂M_i/∂d per node (string share and concentrated inertias) [kg·m²/m].
    pub inertia: Vec<f64>,
    /// ∂c_i/∂d of the node damping per node [N·m·s/rad/m].
    pub node_damping: Vec<f64>,
    /// ∂F_i/∂d of the node's static wall friction per node [N·m/m].
    pub static_friction: Vec<f64>,
}

impl ChainSpot {
    /// ω(d) = (1 − w)ω_e + wω_{e+1}: the speed of the material point at the spot.
    pub fn speed(&self, omega: &[f64]) -> f64 {
        (1.0 - self.weight) * omega[self.element] + self.weight * omega[self.element + 1]
    }

    /// The nodes it loads: e where w < 1, e + 1 where w > 0.
    pub fn loaded_nodes(&self) -> impl Iterator<Item = usize> {
        [
            (self.element, self.weight < 1.0),
            (self.element + 1, self.weight > 0.0),
        ]
        .into_iter()
        .filter(|&(_, loaded)| loaded)
        .map(|(node, _)| node)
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
        let mesh = Mesh::new(string, target_elements);
        let node_depth = mesh.node_depths(string, &[]);
        // a concentrated inertia sits at the nearest node (kept there when a spot's node moves)
        let inertia_nodes: Vec<usize> = string
            .inertias
            .iter()
            .map(|c| crate::numerics::nearest_index(&node_depth, c.measured_depth_m))
            .collect();
        let arrays = Assembly::new(string, &node_depth, &mesh.element_section, &inertia_nodes);
        let tight = string
            .tight_spots
            .iter()
            .enumerate()
            .map(|(k, t)| {
                let (element, mut weight) = element_share(&node_depth, t.measured_depth_m);
                if mesh.spot_cut[k] {
                    // the spot's node ends its element
                    weight = weight.round();
                }
                let mesh_derivative = mesh.spot_cut[k].then(|| {
                    // ∂/∂d of the assembly by central differences: the node positions are
                    // linear in d at fixed element counts, the assembly smooth in them
                    let step = 1e-3;
                    let at = |delta: f64| {
                        let mut moved = vec![0.0; string.tight_spots.len()];
                        moved[k] = delta;
                        let nodes = mesh.node_depths(string, &moved);
                        Assembly::new(string, &nodes, &mesh.element_section, &inertia_nodes)
                    };
                    at(step).difference(&at(-step), 2.0 * step)
                });
                ChainSpot {
                    element,
                    weight,
                    level_n_m: t.level_n_m,
                    mesh_derivative,
                }
            })
            .collect();
        Ok(Self {
            node_depth_m: node_depth,
            element_stiffness_n_m: arrays.stiffness,
            element_damping_n_m_s: arrays.element_damping,
            element_section: mesh.element_section,
            node_inertia_kg_m2: arrays.inertia,
            top_drive_inertia_kg_m2: string.top_drive.inertia_kg_m2,
            node_damping_n_m_s: arrays.node_damping,
            node_static_friction_n_m: arrays.static_friction,
            tight_spots: tight,
            node_normal_moment_n_m: arrays.normal_moment,
            elements_per_section: mesh.per_section,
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

/// No piece of a section cut at a tight spot is shorter than this fraction of the target
/// element length D/N: a spot closer to a section boundary or another spot's node sits inside
/// its element by the shape functions instead (a shorter element would stiffen the chain
/// beyond the explicit integrators' step).
const MIN_PIECE_FRACTION: f64 = 0.1;

/// A section boundary or a tight spot: where a piece of the mesh starts or ends.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Cut {
    /// A section boundary at this depth [m].
    Boundary(f64),
    /// Tight spot k (at its depth, moved by the caller's offset).
    Spot(usize),
}

/// The mesh's topology: pieces between cuts with their element counts.
#[derive(Debug, Clone)]
struct Mesh {
    /// (start, end, elements, section) per piece, surface first.
    pieces: Vec<(Cut, Cut, usize, usize)>,
    element_section: Vec<usize>,
    per_section: Vec<usize>,
    /// Whether spot k has a node of its own.
    spot_cut: Vec<bool>,
}

impl Mesh {
    /// The mesh rule (module docs): every section boundary and every tight spot a node.
    fn new(string: &DrillString, target_elements: usize) -> Self {
        let depth = string.measured_depth_m();
        let bounds = string.section_boundaries_m();
        let min_piece = MIN_PIECE_FRACTION * depth / target_elements as f64;
        let mut spot_cut = vec![false; string.tight_spots.len()];
        let (mut pieces, mut element_section, mut per_section) = (vec![], vec![], vec![]);
        for k in 0..string.sections.len() {
            let (a, b) = (bounds[k], bounds[k + 1]);
            let mut inside: Vec<(f64, usize)> = string
                .tight_spots
                .iter()
                .enumerate()
                .map(|(j, t)| (t.measured_depth_m, j))
                .filter(|&(d, _)| d - a >= min_piece && b - d >= min_piece)
                .collect();
            inside.sort_by(|x, y| x.0.total_cmp(&y.0));
            let mut cuts = vec![(a, Cut::Boundary(a))];
            for (d, j) in inside {
                if d - cuts[cuts.len() - 1].0 >= min_piece {
                    cuts.push((d, Cut::Spot(j)));
                    spot_cut[j] = true;
                }
            }
            cuts.push((b, Cut::Boundary(b)));
            if let [.., (last_spot, Cut::Spot(j)), _] = cuts[..] {
                if b - last_spot < min_piece {
                    spot_cut[j] = false;
                    cuts.remove(cuts.len() - 2);
                }
            }
            let mut total = 0;
            for w in cuts.windows(2) {
                let n =
                    ((target_elements as f64 * (w[1].0 - w[0].0) / depth).round() as usize).max(1);
                pieces.push((w[0].1, w[1].1, n, k));
                element_section.extend(std::iter::repeat_n(k, n));
                total += n;
            }
            per_section.push(total);
        }
        Self {
            pieces,
            element_section,
            per_section,
            spot_cut,
        }
    }

    /// Node depths with spot k at its depth + `moved[k]` (0 where `moved` is short), the
    /// element counts fixed.
    fn node_depths(&self, string: &DrillString, moved: &[f64]) -> Vec<f64> {
        let at = |c: Cut| match c {
            Cut::Boundary(x) => x,
            Cut::Spot(j) => string.tight_spots[j].measured_depth_m + moved.get(j).unwrap_or(&0.0),
        };
        let mut nodes = vec![0.0];
        for &(start, end, n, _) in &self.pieces {
            let (a, b) = (at(start), at(end));
            nodes.extend((1..=n).map(|e| {
                if e == n {
                    b
                } else {
                    a + (b - a) * e as f64 / n as f64
                }
            }));
        }
        nodes
    }
}

/// The chain's arrays on given nodes (the fields of [`StringChain`] of the same names).
#[derive(Debug, Clone)]
struct Assembly {
    stiffness: Vec<f64>,
    element_damping: Vec<f64>,
    inertia: Vec<f64>,
    node_damping: Vec<f64>,
    static_friction: Vec<f64>,
    normal_moment: Vec<f64>,
}

impl Assembly {
    /// Element e: stiffness GJ/h, ρJh/2 of inertia at each node, the normal moment
    /// ∫φ N' r_o of its two hat functions φ (the consistent load of a distributed torque,
    /// 4-point Gauss on the survey); concentrated inertias at `inertia_nodes`. Internal
    /// damping η k_e, node damping the damping rate × the string's inertia at the node, static
    /// wall friction μ_s × the normal moment.
    fn new(
        string: &DrillString,
        node_depth: &[f64],
        element_section: &[usize],
        inertia_nodes: &[usize],
    ) -> Self {
        let n_nodes = node_depth.len();
        let mut stiffness = Vec::with_capacity(n_nodes - 1);
        let mut inertia = vec![0.0; n_nodes];
        let mut normal_moment = vec![0.0; n_nodes];
        for e in 0..n_nodes - 1 {
            let s = &string.sections[element_section[e]];
            let (a, b) = (node_depth[e], node_depth[e + 1]);
            let h = b - a;
            stiffness.push(s.torsional_stiffness_n_m2() / h);
            let half = 0.5 * s.inertia_per_length_kg_m() * h;
            inertia[e] += half;
            inertia[e + 1] += half;
            let (mid, rad) = (0.5 * (a + b), 0.5 * h);
            for (x, w) in GAUSS4 {
                let md = mid + rad * x;
                let load = w
                    * rad
                    * string.normal_force_per_length_n_m(md)
                    * 0.5
                    * string.section_at(md).outer_diameter_m;
                let upper = (b - md) / h;
                normal_moment[e] += upper * load;
                normal_moment[e + 1] += (1.0 - upper) * load;
            }
        }
        let node_damping = inertia
            .iter()
            .map(|m| string.damping_rate_per_s * m)
            .collect();
        for (c, &node) in string.inertias.iter().zip(inertia_nodes) {
            inertia[node] += c.inertia_kg_m2;
        }
        let mu = string.wall_friction.static_coefficient;
        Self {
            element_damping: stiffness
                .iter()
                .map(|k| string.internal_damping_s * k)
                .collect(),
            stiffness,
            inertia,
            node_damping,
            static_friction: normal_moment.iter().map(|n| mu * n).collect(),
            normal_moment,
        }
    }

    /// (self − other)/step, array by array.
    fn difference(&self, other: &Self, step: f64) -> MeshDerivative {
        let d = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y) / step).collect();
        MeshDerivative {
            stiffness: d(&self.stiffness, &other.stiffness),
            element_damping: d(&self.element_damping, &other.element_damping),
            inertia: d(&self.inertia, &other.inertia),
            node_damping: d(&self.node_damping, &other.node_damping),
            static_friction: d(&self.static_friction, &other.static_friction),
        }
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
