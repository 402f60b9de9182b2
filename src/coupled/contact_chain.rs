//! A lumped chain that re-meshes around its rubbing contacts: the fixed nodes (the three rotors
//! and an even grid in each rotor-bounded segment) plus one node at every contact.
//!
//! A concentrated torque on a node is exact statics for the (nearly massless) shaft segments on
//! either side; shared between two nodes of a fixed grid by linear interpolation it is not, and
//! near J2 that difference dominates what the drive sees of a contact. Measured against a
//! converged 320-node chain for a contact 4 cm left of J2 (½χ² of the predicted current and
//! drive speed in noise units, 4 V clamp test): uniform 40 nodes 41, modal 24 modes 42, modal 6
//! modes 653 — 12 fixed nodes plus the contact node 1.9, 20 plus it 0.8.
//!
//! ```text
//! nodes  x_i: fixed ∪ {x_c}; a contact closer than `rotor_gap_m` to a rotor gets no node of
//!        its own but an auxiliary node at the rotor ± `rotor_gap_m`, and is shared between the
//!        two by linear interpolation (continuous at the switch, where it sits on the auxiliary
//!        node); a fixed interior node closer than `min_gap_fraction` × its grid spacing to a
//!        contact's node (its own or the auxiliary one) is dropped
//! I_i = ρJ (x_{i+1} − x_{i−1})/2 (+ a rotor),  k_i = GJ/(x_{i+1} − x_i),
//! g_i = D (x_{i+1} − x_{i−1})/2  (Eq. 23's absolute damping, lumped)
//! contact node c between a = c−1 and b = c+1, moving with x_c:
//! ∂k_{a,c}/∂x_c = −k²/GJ,  ∂k_{c,b}/∂x_c = +k²/GJ,  ∂I_a = −∂I_b = ρJ/2,  ∂g_a = −∂g_b = D/2
//! ∂q̈/∂x_c = P M⁻¹ (∂F − ∂M M⁻¹F)
//! ```

use super::structure::Structure;

/// The fixed part of a contact chain and the shaft properties it is meshed with.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactMesh {
    /// The fixed nodes [m], sorted (0, J2 and l among them).
    pub fixed_m: Vec<f64>,
    /// The rotors: (x [m], I [kg·m²]) for the drive (n_R² J_m), J2 and J1.
    pub rotors: [(f64, f64); 3],
    /// ρJ [kg·m] (shaft inertia per length).
    pub inertia_per_m: f64,
    /// GJ [N·m²].
    pub torsional_rigidity: f64,
    /// D [N·s] (absolute shaft damping per length).
    pub damping_per_m: f64,
    /// A fixed interior node closer than this fraction of its grid spacing to a contact is
    /// dropped.
    pub min_gap_fraction: f64,
    /// Closer than this to a rotor [m], a contact is interpolated between the rotor and an
    /// auxiliary node this far from it: a light contact node on a very short, stiff segment
    /// chatters between stick and slip on the falling branch of Ψ2: the BDF steps grow from
    /// thousands to millions as the segment shrinks to millimetres (docs/inverse-problems.md).
    pub rotor_gap_m: f64,
}

impl ContactMesh {
    /// The rotor within `rotor_gap_m` of `x` (not at it), if any.
    pub(crate) fn rotor_near(&self, x: f64) -> Option<f64> {
        self.rotors
            .iter()
            .map(|r| r.0)
            .find(|&r| (x - r).abs() < self.rotor_gap_m && (x - r).abs() > 1e-12)
    }

    /// Whether `x` is a rotor's position.
    pub fn is_rotor(&self, x: f64) -> bool {
        self.rotors.iter().any(|r| (r.0 - x).abs() <= 1e-12)
    }
}

/// The chain of a mesh with contacts at `contacts_m`, and the node of each contact.
pub fn mesh_chain(mesh: &ContactMesh, contacts_m: &[f64]) -> (Structure, Vec<usize>) {
    let length = *mesh.fixed_m.last().unwrap_or(&0.0);
    let is_rotor = |x: f64| {
        mesh.rotors
            .iter()
            .any(|r| (r.0 - x).abs() <= 1e-12 * length.max(1.0))
    };
    let spacing = |i: usize| {
        let f = &mesh.fixed_m;
        let left = if i > 0 {
            f[i] - f[i - 1]
        } else {
            f64::INFINITY
        };
        let right = if i + 1 < f.len() {
            f[i + 1] - f[i]
        } else {
            f64::INFINITY
        };
        left.min(right)
    };
    // the node each contact puts into the mesh: its own, or next to a rotor the auxiliary node
    // the contact is interpolated onto (which, as the contact's own node, drops the fixed nodes
    // within the minimum gap: a short stiff segment at a light node makes the contact chatter)
    let placed: Vec<f64> = contacts_m
        .iter()
        .map(|&c| match mesh.rotor_near(c) {
            Some(r) => r + (c - r).signum() * mesh.rotor_gap_m,
            None => c,
        })
        .collect();
    let mut nodes: Vec<f64> = mesh
        .fixed_m
        .iter()
        .enumerate()
        .filter(|&(i, &x)| {
            is_rotor(x)
                || !placed
                    .iter()
                    .any(|&c| (c - x).abs() < mesh.min_gap_fraction * spacing(i))
        })
        .map(|(_, &x)| x)
        .collect();
    for &at in &placed {
        // a contact on a rotor (or on another contact) shares its node
        if !nodes
            .iter()
            .any(|&x| (x - at).abs() <= 1e-12 * length.max(1.0))
        {
            nodes.push(at);
        }
    }
    nodes.sort_by(f64::total_cmp);
    let n = nodes.len();
    let mut inertias = vec![0.0; n];
    let mut ground = vec![0.0; n];
    let mut stiffness = Vec::with_capacity(n - 1);
    for s in 0..n - 1 {
        let h = nodes[s + 1] - nodes[s];
        inertias[s] += 0.5 * mesh.inertia_per_m * h;
        inertias[s + 1] += 0.5 * mesh.inertia_per_m * h;
        ground[s] += 0.5 * mesh.damping_per_m * h;
        ground[s + 1] += 0.5 * mesh.damping_per_m * h;
        stiffness.push(mesh.torsional_rigidity / h);
    }
    for (x, inertia) in mesh.rotors {
        if let Some(i) = nodes
            .iter()
            .position(|&p| (p - x).abs() <= 1e-12 * length.max(1.0))
        {
            inertias[i] += inertia;
        }
    }
    let contact_nodes = contacts_m
        .iter()
        .map(|&c| crate::numerics::nearest_index(&nodes, c))
        .collect();
    (
        Structure::Chain {
            positions_m: nodes,
            inertias_kg_m2: inertias,
            stiffness_n_m_per_rad: stiffness,
            dampers_n_m_s: vec![0.0; n - 1],
            ground_dampers_n_m_s: ground,
        },
        contact_nodes,
    )
}

/// ∂F/∂x_c − ∂M u of the structure for the contact node `c` (u = M⁻¹F, the unconstrained
/// accelerations), added to `out` (generalized forces).
pub fn position_derivative(
    mesh: &ContactMesh,
    structure: &Structure,
    c: usize,
    q: &[f64],
    qd: &[f64],
    u: &[f64],
    out: &mut [f64],
) {
    let Structure::Chain {
        stiffness_n_m_per_rad: k,
        ..
    } = structure
    else {
        return;
    };
    let n = q.len();
    if c == 0 || c + 1 >= n {
        return;
    }
    let (a, b) = (c - 1, c + 1);
    let gj = mesh.torsional_rigidity;
    // segment (a, c): dk = −k²/GJ; segment (c, b): dk = +k²/GJ; t_s = k_s (q_{s+1} − q_s)
    let dt_left = -k[a] * k[a] / gj * (q[c] - q[a]);
    let dt_right = k[c] * k[c] / gj * (q[b] - q[c]);
    out[a] += dt_left;
    out[c] -= dt_left;
    out[c] += dt_right;
    out[b] -= dt_right;
    // ground dampers and inertia shares of the neighbours
    let (dg, dm) = (0.5 * mesh.damping_per_m, 0.5 * mesh.inertia_per_m);
    out[a] -= dg * qd[a] + dm * u[a];
    out[b] += dg * qd[b] + dm * u[b];
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2.4 m shaft, rotors at 0, 1.7 and 2.4 m, fixed nodes every 0.03 m in the second
    /// segment.
    fn mesh() -> ContactMesh {
        let mut fixed_m: Vec<f64> = (0..=17).map(|k| 0.1 * k as f64).collect();
        fixed_m.extend((1..=23).map(|k| 1.7 + 0.7 * k as f64 / 23.0));
        ContactMesh {
            fixed_m,
            rotors: [(0.0, 1.0), (1.7, 0.1), (2.4, 0.1)],
            inertia_per_m: 1e-5,
            torsional_rigidity: 10.0,
            damping_per_m: 0.0,
            min_gap_fraction: 0.25,
            rotor_gap_m: 0.024,
        }
    }

    fn shortest_segment(structure: &Structure) -> f64 {
        let Structure::Chain { positions_m, .. } = structure else {
            unreachable!()
        };
        positions_m
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn no_segment_shorter_than_the_minimum_gap_next_to_a_contact_node() {
        let m = mesh();
        let h = 0.7 / 23.0;
        // the auxiliary node of a contact 1.8 cm right of J2 sits at 1.724 m, 6.4 mm
        // (0.21 h) from the fixed node 1.7304 m: that node goes, as for a contact's own node
        for c in [1.718, 1.76, 1.75, 1.78, 1.7304 + 0.2 * h] {
            let (s, nodes) = mesh_chain(&m, &[c]);
            assert!(
                shortest_segment(&s) >= m.min_gap_fraction * h - 1e-12,
                "contact at {c}: shortest segment {} < {}",
                shortest_segment(&s),
                m.min_gap_fraction * h
            );
            let Structure::Chain { positions_m, .. } = &s else {
                unreachable!()
            };
            // the contact's node is its own, or the auxiliary one next to J2
            let expected = if (c - 1.7f64).abs() < m.rotor_gap_m {
                1.7 + (c - 1.7f64).signum() * m.rotor_gap_m
            } else {
                c
            };
            assert!((positions_m[nodes[0]] - expected).abs() < 1e-12, "{c}");
        }
        // the rotors are never dropped
        let (s, _) = mesh_chain(&m, &[1.7 + 0.3 * m.rotor_gap_m]);
        let Structure::Chain { positions_m, .. } = &s else {
            unreachable!()
        };
        assert!(positions_m.iter().any(|&x| (x - 1.7).abs() < 1e-12));
    }
}
