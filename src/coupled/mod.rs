//! The coupled electromechanical bench (paper Eq. 1–3 written from Newton's and Kirchhoff's
//! laws in SI units, ERRATA 6–10) on either torsional forward operator: a lumped chain or the
//! modal model of the continuous shaft. Both are written in generalized coordinates q:
//!
//! ```text
//! M q̈ = −K q − C q̇ + Σ_s b_s T_s(t, b_s·q, b_s·q̇)           (site torques through shapes b_s)
//!       + b_d (n_R k_t i − n_R² C_m ω_d − T_S3(ω_d)) − b_2 T_S2(ω_2) − b_1 (T_S1(ω_1) + g ω_1)
//! L i̇ = v_A(t) − R i − n_R k_e ω_d,        ω_d = b_d·q̇ (drive, the gearbox output θ_1)
//! ```
//! Lumped chain: q = node angles, M = diag(I_k), K and C tridiagonal, b = unit vectors at nodes
//! (linear interpolation between nodes for a torque between them). Modal: q = modal coordinates
//! of M-orthonormal modes Φ_j (Eq. 20–25), M = I, K = diag(ω_j²), C from Eq. 23, b_j = Φ_j(x).
//! The clamp of J1 is either a brake g ω_1 or an exact lock b_1·q̇ = 0, imposed with its
//! Lagrange multiplier: q̈ = P M⁻¹F with P = I − M⁻¹b_1 b_1ᵀ/(b_1ᵀM⁻¹b_1) (for a chain this
//! replaces the equation of J1 by ω̇_N = 0, ERRATA 10).
//!
//! State y = (q, q̇, i) and, with energy accounting on, eight running integrals
//! ([`EnergyLedger`]). SI throughout; the dimensionless form of Eq. 1 is in [`dimensionless`].

pub mod contact_chain;
pub mod dimensionless;
pub mod experiment;
pub mod linearized;
pub mod parameters;
pub mod structure;
pub mod voltage;

use std::sync::Arc;

use crate::bench::Bench;
use crate::continuous::modal::ConcentratedTorque;
use crate::continuous::ContinuousModel;
use crate::error::ModelError;
use crate::friction::FrictionTorque;
use crate::lumped::LumpedChain;
pub use linearized::lumped_max_real_part;
pub use structure::{ModalDamping, Shape, Structure};

/// A concentrated torque added to the bench (a rubbing contact, an impulse, a disturbance).
#[derive(Clone)]
pub struct SiteTorque {
    /// Label for tables and recordings.
    pub label: String,
    /// Its shape in the structure.
    pub shape: Shape,
    /// The torque law (position inside).
    pub law: Arc<dyn ConcentratedTorque>,
    /// For a rubbing contact, its parameters (so that the inverse problems can change them).
    pub contact: Option<ContactFriction>,
}

/// A rubbing contact at x_c: T_c = −T_c0 Ψ2(ω(x_c)/ω0), opposing the local shaft speed, active
/// inside an optional time window (issue 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactFriction {
    /// x_c [m from the drive end].
    pub position_m: f64,
    /// The friction law (level T_c0, its own ω0 and Ψ2).
    pub law: FrictionTorque,
    /// Active from [s] (None: from the start).
    pub active_from_s: Option<f64>,
    /// Active until [s] (None: to the end).
    pub active_until_s: Option<f64>,
}

impl ContactFriction {
    /// A contact at `position_m` with `law`, active over the whole record.
    pub fn always_active(position_m: f64, law: FrictionTorque) -> Self {
        Self {
            position_m,
            law,
            active_from_s: None,
            active_until_s: None,
        }
    }

    fn active(&self, t: f64) -> bool {
        self.active_from_s.is_none_or(|a| t >= a) && self.active_until_s.is_none_or(|b| t < b)
    }
}

impl ConcentratedTorque for ContactFriction {
    fn position_m(&self) -> f64 {
        self.position_m
    }
    fn torque(&self, t: f64, _angle: f64, speed_rad_s: f64) -> f64 {
        if self.active(t) {
            -self.law.torque(speed_rad_s)
        } else {
            0.0
        }
    }
    fn partials(&self, t: f64, _angle: f64, speed_rad_s: f64) -> (f64, f64) {
        if self.active(t) {
            (0.0, -self.law.torque_slope(speed_rad_s))
        } else {
            (0.0, 0.0)
        }
    }
}

impl std::fmt::Debug for SiteTorque {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "SiteTorque({} at {} m)",
            self.label,
            self.law.position_m()
        )
    }
}

/// What constrains J1 during a phase of the experiment.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RotorConstraint {
    /// Exact lock b_1·q̇ = 0 (ERRATA 10).
    pub lock_rotor1: bool,
    /// Penalty brake −g ω_1 on J1 [N·m·s/rad].
    pub brake_gain_n_m_s_per_rad: f64,
}

/// Names of the running energy integrals (J), in state order after (q, q̇, i).
pub const ENERGY_LEDGER: [&str; 8] = [
    "electrical_input_j",
    "resistive_loss_j",
    "back_emf_work_j",
    "motor_mechanical_work_j",
    "viscous_loss_j",
    "friction_loss_j",
    "site_torque_work_j",
    "brake_loss_j",
];

/// The running energy integrals at one instant (see [`ENERGY_LEDGER`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EnergyLedger {
    /// ∫ v_A i dt.
    pub electrical_input_j: f64,
    /// ∫ R i² dt.
    pub resistive_loss_j: f64,
    /// ∫ n_R k_e ω_d i dt (electrical power turned into motion on the electrical side).
    pub back_emf_work_j: f64,
    /// ∫ n_R k_t i ω_d dt (mechanical power of the motor torque).
    pub motor_mechanical_work_j: f64,
    /// ∫ (q̇ᵀCq̇ + n_R² C_m ω_d²) dt.
    pub viscous_loss_j: f64,
    /// ∫ Σ T_S(ω_s) ω_s dt over the bearings.
    pub friction_loss_j: f64,
    /// ∫ Σ T_site ω_site dt (work done by the added site torques).
    pub site_torque_work_j: f64,
    /// ∫ g ω_1² dt (penalty brake).
    pub brake_loss_j: f64,
    /// ½ L i² [J].
    pub magnetic_j: f64,
    /// ½ q̇ᵀMq̇ [J].
    pub kinetic_j: f64,
    /// ½ qᵀKq [J].
    pub elastic_j: f64,
}

/// The bench on one torsional forward operator.
#[derive(Debug, Clone)]
pub struct CoupledBench {
    /// Model label (`lumped_n9_fitted`, `modal_12`, …).
    pub label: String,
    /// The shaft.
    pub structure: Structure,
    /// Shape of the drive (x = 0, the gearbox output θ_1).
    pub drive: Shape,
    /// Shape of J2.
    pub rotor2: Shape,
    /// Shape of J1 (x = l).
    pub rotor1: Shape,
    /// Shaft length [m].
    pub shaft_length_m: f64,
    /// Position of J2 [m] (a concentrated inertia inside the shaft: the local speed has a
    /// kink there).
    pub rotor2_position_m: f64,
    /// n_R² C_m [N·m·s/rad] at the drive.
    pub reflected_motor_damping_n_m_s: f64,
    /// Drive bearing T_S0,3 (acts on θ_1).
    pub drive_friction: FrictionTorque,
    /// J2 bearing T_S0,2.
    pub rotor2_friction: FrictionTorque,
    /// J1 bearing T_S0,1.
    pub rotor1_friction: FrictionTorque,
    /// n_R.
    pub gear_ratio: f64,
    /// k_t [N·m/A].
    pub torque_constant_n_m_per_a: f64,
    /// k_e [V·s/rad].
    pub back_emf_constant_v_s_per_rad: f64,
    /// L [H].
    pub armature_inductance_h: f64,
    /// R [Ω].
    pub armature_resistance_ohm: f64,
    /// Added concentrated torques.
    pub site_torques: Vec<SiteTorque>,
    /// Whether the state carries the eight energy integrals.
    pub energy_accounting: bool,
    /// The shaft damping D [N·s] the shaft dampers were built from (every shaft damper is
    /// proportional to it).
    pub shaft_damping_n_s: f64,
    /// For a chain that re-meshes around its contacts ([`CoupledBench::contact_chain`]): its
    /// fixed nodes and shaft properties. None for every other model.
    pub mesh: Option<contact_chain::ContactMesh>,
}

impl CoupledBench {
    fn with_structure(bench: &Bench, label: String, structure: Structure, rotor2: Shape) -> Self {
        let l = bench.shaft_length_m;
        Self {
            label,
            drive: structure.shape_at(0.0),
            rotor1: structure.shape_at(l),
            rotor2,
            structure,
            shaft_length_m: l,
            rotor2_position_m: bench.rotor2_position_m,
            reflected_motor_damping_n_m_s: bench.reflected_motor_damping_n_m_s_per_rad(),
            drive_friction: bench.bearing_friction(bench.drive_friction_n_m),
            rotor2_friction: bench.bearing_friction(bench.rotor2_friction_n_m),
            rotor1_friction: bench.bearing_friction(bench.rotor1_friction_n_m),
            gear_ratio: bench.gear_ratio,
            torque_constant_n_m_per_a: bench.torque_constant_n_m_per_a,
            back_emf_constant_v_s_per_rad: bench.back_emf_constant_v_s_per_rad,
            armature_inductance_h: bench.armature_inductance_h,
            armature_resistance_ohm: bench.armature_resistance_ohm,
            site_torques: Vec::new(),
            energy_accounting: false,
            shaft_damping_n_s: bench.distributed_damping_n_s,
            mesh: None,
        }
    }

    /// The bench on a chain that re-meshes around its rubbing contacts
    /// ([`contact_chain`]): `n_fixed` nodes laid out as [`LumpedChain::uniform`] (the rotors on
    /// nodes, even spacing in each segment), Eq. 23's damping lumped to ground, plus one node at
    /// every contact added later.
    pub fn contact_chain(bench: &Bench, n_fixed: usize) -> Result<Self, ModelError> {
        let chain = LumpedChain::uniform(bench, n_fixed)?;
        let shaft = LumpedChain::bench_shaft(bench);
        let mesh = contact_chain::ContactMesh {
            fixed_m: chain.positions_m(),
            rotors: [
                (
                    0.0,
                    bench.gear_ratio.powi(2) * bench.drive_rotor_inertia_kg_m2,
                ),
                (bench.rotor2_position_m, bench.rotor2_inertia_kg_m2),
                (bench.shaft_length_m, bench.rotor1_inertia_kg_m2),
            ],
            inertia_per_m: shaft.density_kg_m3 * shaft.polar_moment_m4,
            torsional_rigidity: shaft.shear_modulus_pa * shaft.polar_moment_m4,
            damping_per_m: bench.distributed_damping_n_s,
            min_gap_fraction: 0.25,
            rotor_gap_m: 0.01 * bench.shaft_length_m,
        };
        let (structure, _) = contact_chain::mesh_chain(&mesh, &[]);
        let rotor2 = structure.shape_at(bench.rotor2_position_m);
        let mut model = Self::with_structure(
            bench,
            format!("contact_chain_n{n_fixed}"),
            structure,
            rotor2,
        );
        model.mesh = Some(mesh);
        Ok(model)
    }

    /// Rebuilds a contact chain around its current contacts (every shape recomputed).
    fn remesh(&mut self) {
        let Some(mesh) = &self.mesh else {
            return;
        };
        let positions: Vec<f64> = self.contacts().iter().map(|c| c.position_m).collect();
        let (structure, _) = contact_chain::mesh_chain(mesh, &positions);
        self.structure = structure;
        self.drive = self.structure.shape_at(0.0);
        self.rotor1 = self.structure.shape_at(self.shaft_length_m);
        self.rotor2 = self.structure.shape_at(self.rotor2_position_m);
        for s in &mut self.site_torques {
            s.shape = self.structure.shape_at(s.law.position_m());
        }
    }

    /// The bench on a lumped chain with segment dampers [N·m·s/rad]; J2 sits on node N1 + 1
    /// (paper Eq. 3, N1 = ⌊x̄1 (N−1)⌋).
    pub fn lumped(
        bench: &Bench,
        chain: &LumpedChain,
        dampers_n_m_s: Vec<f64>,
    ) -> Result<Self, ModelError> {
        let n = chain.n_dof();
        if dampers_n_m_s.len() != n - 1 || dampers_n_m_s.iter().any(|c| !c.is_finite()) {
            return Err(ModelError::invalid(
                "dampers_n_m_s",
                dampers_n_m_s.len() as f64,
                format!("a chain of {n} nodes needs {} finite dampers", n - 1),
            ));
        }
        let s = chain.shaft.stiffness_n_m_per_rad();
        let structure = Structure::Chain {
            positions_m: chain.positions_m(),
            inertias_kg_m2: chain.inertias_si(),
            stiffness_n_m_per_rad: chain.segment_stiffness().iter().map(|v| v * s).collect(),
            dampers_n_m_s,
            ground_dampers_n_m_s: vec![0.0; n],
        };
        // J2 sits on the node at its position (N1 + 1 of Eq. 3 for the paper's layouts)
        let rotor2 = structure.shape_at(bench.rotor2_position_m);
        if rotor2.0.len() != 1 {
            return Err(ModelError::invalid(
                "rotors.rotor2_position_m",
                bench.rotor2_position_m,
                "the chain has no node at J2's position",
            ));
        }
        Ok(Self::with_structure(
            bench,
            format!("lumped_n{n}"),
            structure,
            rotor2,
        ))
    }

    /// The bench on a lumped chain with the shaft damping of Eq. 23 in lumped form: ∫D θ̇ dx by
    /// the trapezoid rule on the chain's nodes, i.e. node k gets a damper to ground
    /// D l (Δx*_{k−1} + Δx*_k)/2, and no segment dampers. (Exact for a rigid rotation whatever
    /// the layout; the fitted inertias are not used because the frequency fit hardly constrains
    /// the shaft's own, tiny inertia.)
    pub fn lumped_distributed(bench: &Bench, chain: &LumpedChain) -> Result<Self, ModelError> {
        let n = chain.n_dof();
        let mut model = Self::lumped(bench, chain, vec![0.0; n - 1])?;
        let d_l = bench.distributed_damping_n_s * bench.shaft_length_m;
        if let Structure::Chain {
            ground_dampers_n_m_s,
            ..
        } = &mut model.structure
        {
            for (s, w) in chain.x_star.windows(2).enumerate() {
                ground_dampers_n_m_s[s] += 0.5 * d_l * (w[1] - w[0]);
                ground_dampers_n_m_s[s + 1] += 0.5 * d_l * (w[1] - w[0]);
            }
        }
        Ok(model)
    }

    /// The bench on the modal model of the continuous shaft (Eq. 20–25) with its first
    /// `n_modes` modes (the rigid mode included) and the shaft damping D of Eq. 23.
    pub fn modal(bench: &Bench, n_modes: usize, damping: ModalDamping) -> Result<Self, ModelError> {
        Self::modal_with_root_tolerance(bench, n_modes, damping, 1e-14)
    }

    /// As [`CoupledBench::modal`], with the relative tolerance of the root search of the
    /// continuous model's frequencies.
    pub fn modal_with_root_tolerance(
        bench: &Bench,
        n_modes: usize,
        damping: ModalDamping,
        root_tolerance: f64,
    ) -> Result<Self, ModelError> {
        if n_modes < 2 {
            return Err(ModelError::invalid(
                "n_modes",
                n_modes as f64,
                "the modal model needs at least 2 modes (the rigid mode and one elastic mode)",
            ));
        }
        let continuous = ContinuousModel::from_bench(bench)?;
        let lambdas = continuous
            .first_frequencies(n_modes, root_tolerance)?
            .lambdas;
        let structure = Structure::modal(
            continuous.modes(&lambdas),
            bench.distributed_damping_n_s,
            damping,
        );
        let rotor2 = structure.shape_at(bench.rotor2_position_m);
        Ok(Self::with_structure(
            bench,
            format!("modal_{n_modes}"),
            structure,
            rotor2,
        ))
    }

    /// Adds a concentrated torque at its position (shape from the structure).
    pub fn add_site_torque(&mut self, label: impl Into<String>, law: Arc<dyn ConcentratedTorque>) {
        let shape = self.structure.shape_at(law.position_m());
        self.site_torques.push(SiteTorque {
            label: label.into(),
            shape,
            law,
            contact: None,
        });
    }

    /// The node of a contact chain that carries contact k and moves with it (None for other
    /// models, and for a contact interpolated next to a rotor).
    pub fn contact_node(&self, k: usize) -> Option<usize> {
        let mesh = self.mesh.as_ref()?;
        let site = self.contact_site(k)?;
        let x = site.contact?.position_m;
        match site.shape.0[..] {
            [(node, _)] if !mesh.is_rotor(x) && mesh.rotor_near(x).is_none() => Some(node),
            _ => None,
        }
    }

    /// Adds a rubbing contact (a site torque whose position and level the inverse problems can
    /// estimate: `BenchParameter::ContactPositionM(k)`, `ContactLevelNm(k)` for the k-th one).
    pub fn add_contact(&mut self, label: impl Into<String>, contact: ContactFriction) {
        let shape = self.structure.shape_at(contact.position_m);
        self.site_torques.push(SiteTorque {
            label: label.into(),
            shape,
            law: Arc::new(contact),
            contact: Some(contact),
        });
        self.remesh();
    }

    /// The contacts, in order.
    pub fn contacts(&self) -> Vec<ContactFriction> {
        self.site_torques.iter().filter_map(|s| s.contact).collect()
    }

    /// The site torque of the k-th contact.
    pub(crate) fn contact_site(&self, k: usize) -> Option<&SiteTorque> {
        self.site_torques
            .iter()
            .filter(|s| s.contact.is_some())
            .nth(k)
    }

    /// Replaces the k-th contact (shape recomputed for its position).
    pub fn set_contact(&mut self, k: usize, contact: ContactFriction) {
        let shape = self.structure.shape_at(contact.position_m);
        if let Some(site) = self
            .site_torques
            .iter_mut()
            .filter(|s| s.contact.is_some())
            .nth(k)
        {
            site.shape = shape;
            site.law = Arc::new(contact);
            site.contact = Some(contact);
        }
        self.remesh();
    }

    /// Number of generalized coordinates.
    pub fn n_coordinates(&self) -> usize {
        self.structure.n()
    }

    /// Number of states: 2n + 1, plus 8 with energy accounting.
    pub fn n_states(&self) -> usize {
        2 * self.structure.n() + 1 + if self.energy_accounting { 8 } else { 0 }
    }

    /// Index of the armature current in the state.
    pub fn current_index(&self) -> usize {
        2 * self.structure.n()
    }

    /// (drive, J2, J1) speeds [rad/s] from a state.
    pub fn speeds(&self, y: &[f64]) -> (f64, f64, f64) {
        let n = self.structure.n();
        let qd = &y[n..2 * n];
        (self.drive.dot(qd), self.rotor2.dot(qd), self.rotor1.dot(qd))
    }

    /// θ(x) [rad] from a state.
    pub fn angle_at(&self, y: &[f64], x_m: f64) -> f64 {
        self.structure.shape_at(x_m).dot(&y[..self.structure.n()])
    }

    pub(crate) fn bearings(&self) -> [(&Shape, &FrictionTorque); 3] {
        [
            (&self.drive, &self.drive_friction),
            (&self.rotor2, &self.rotor2_friction),
            (&self.rotor1, &self.rotor1_friction),
        ]
    }

    /// Generalized forces F(t, y) (everything but the clamp reaction).
    fn forces(&self, t: f64, y: &[f64], c: RotorConstraint, f: &mut [f64]) {
        let n = self.structure.n();
        let (q, qd, current) = (&y[..n], &y[n..2 * n], y[2 * n]);
        self.structure.internal_force(q, qd, f);
        let wd = self.drive.dot(qd);
        self.drive.add_scaled(
            self.gear_ratio * self.torque_constant_n_m_per_a * current
                - self.reflected_motor_damping_n_m_s * wd,
            f,
        );
        for (shape, law) in self.bearings() {
            shape.add_scaled(-law.torque(shape.dot(qd)), f);
        }
        if c.brake_gain_n_m_s_per_rad != 0.0 {
            self.rotor1
                .add_scaled(-c.brake_gain_n_m_s_per_rad * self.rotor1.dot(qd), f);
        }
        for s in &self.site_torques {
            s.shape
                .add_scaled(s.law.torque(t, s.shape.dot(q), s.shape.dot(qd)), f);
        }
    }

    /// a ← P a for the exact lock (M-orthogonal projection onto b_1·a = 0); returns the
    /// multiplier λ = b_1ᵀa / (b_1ᵀM⁻¹b_1) of the unprojected a (the clamp torque is −λ). Used
    /// on accelerations (the constrained dynamics) and on speeds (the impulsive lock).
    pub(crate) fn project_lock(&self, a: &mut [f64]) -> f64 {
        let b = &self.rotor1;
        let bmb: f64 =
            b.0.iter()
                .map(|&(k, w)| w * w / self.structure.mass(k))
                .sum();
        let lambda = b.dot(a) / bmb;
        if let [(k, _)] = b.0[..] {
            a[k] = 0.0; // a node: exactly zero, not zero up to rounding
        } else {
            for &(k, w) in &b.0 {
                a[k] -= lambda * w / self.structure.mass(k);
            }
        }
        lambda
    }

    /// The torque the exact lock applies to J1 [N·m] at state y (0 without the lock).
    pub fn clamp_torque_n_m(&self, t: f64, y: &[f64], c: RotorConstraint) -> f64 {
        if !c.lock_rotor1 {
            return 0.0;
        }
        let n = self.structure.n();
        let mut f = vec![0.0; n];
        self.forces(t, y, c, &mut f);
        for (k, v) in f.iter_mut().enumerate() {
            *v /= self.structure.mass(k);
        }
        -self.project_lock(&mut f)
    }

    /// dy/dt at time t with armature voltage `voltage_v` and the J1 constraint `c`.
    pub fn rhs(&self, t: f64, y: &[f64], voltage_v: f64, c: RotorConstraint, dy: &mut [f64]) {
        let n = self.structure.n();
        let (qd, current) = (&y[n..2 * n], y[2 * n]);
        dy[..n].copy_from_slice(qd);
        let accel = &mut dy[n..2 * n];
        self.forces(t, y, c, accel);
        for (k, v) in accel.iter_mut().enumerate() {
            *v /= self.structure.mass(k);
        }
        if c.lock_rotor1 {
            self.project_lock(accel);
        }
        let wd = self.drive.dot(qd);
        let (r, l) = (self.armature_resistance_ohm, self.armature_inductance_h);
        let emf = self.gear_ratio * self.back_emf_constant_v_s_per_rad;
        dy[2 * n] = (voltage_v - r * current - emf * wd) / l;
        if self.energy_accounting {
            let e = &mut dy[2 * n + 1..2 * n + 9];
            e[0] = voltage_v * current;
            e[1] = r * current * current;
            e[2] = emf * wd * current;
            e[3] = self.gear_ratio * self.torque_constant_n_m_per_a * current * wd;
            let zero = vec![0.0; n];
            let mut f = vec![0.0; n];
            self.structure.internal_force(&zero, qd, &mut f);
            e[4] = -qd.iter().zip(&f).map(|(a, b)| a * b).sum::<f64>()
                + self.reflected_motor_damping_n_m_s * wd * wd;
            e[5] = self
                .bearings()
                .iter()
                .map(|(s, law)| {
                    let w = s.dot(qd);
                    law.torque(w) * w
                })
                .sum();
            let q = &y[..n];
            e[6] = self
                .site_torques
                .iter()
                .map(|s| {
                    let w = s.shape.dot(qd);
                    s.law.torque(t, s.shape.dot(q), w) * w
                })
                .sum();
            let w1 = self.rotor1.dot(qd);
            e[7] = c.brake_gain_n_m_s_per_rad * w1 * w1;
        }
    }

    /// J·v = ∂(dy/dt)/∂y · v without forming J.
    pub fn jacobian_times(
        &self,
        t: f64,
        y: &[f64],
        c: RotorConstraint,
        v: &[f64],
        out: &mut [f64],
    ) {
        let n = self.structure.n();
        let (q, qd, current) = (&y[..n], &y[n..2 * n], y[2 * n]);
        let (vq, vqd, vi) = (&v[..n], &v[n..2 * n], v[2 * n]);
        out[..n].copy_from_slice(vqd);
        let da = &mut out[n..2 * n];
        self.structure.internal_force(vq, vqd, da);
        let kt = self.gear_ratio * self.torque_constant_n_m_per_a;
        let wd = self.drive.dot(qd);
        let dwd = self.drive.dot(vqd);
        self.drive
            .add_scaled(kt * vi - self.reflected_motor_damping_n_m_s * dwd, da);
        for (shape, law) in self.bearings() {
            shape.add_scaled(-law.torque_slope(shape.dot(qd)) * shape.dot(vqd), da);
        }
        if c.brake_gain_n_m_s_per_rad != 0.0 {
            self.rotor1
                .add_scaled(-c.brake_gain_n_m_s_per_rad * self.rotor1.dot(vqd), da);
        }
        for s in &self.site_torques {
            let (dth, dw) = s.law.partials(t, s.shape.dot(q), s.shape.dot(qd));
            s.shape
                .add_scaled(dth * s.shape.dot(vq) + dw * s.shape.dot(vqd), da);
        }
        for (k, x) in da.iter_mut().enumerate() {
            *x /= self.structure.mass(k);
        }
        if c.lock_rotor1 {
            self.project_lock(da);
        }
        let (r, l) = (self.armature_resistance_ohm, self.armature_inductance_h);
        let emf = self.gear_ratio * self.back_emf_constant_v_s_per_rad;
        out[2 * n] = (-r * vi - emf * dwd) / l;
        if self.energy_accounting {
            // derivatives of the integrands; the row of ∫v i needs v_A and is filled by
            // `jacobian_times_with_voltage`
            let w1 = self.rotor1.dot(qd);
            let dw1 = self.rotor1.dot(vqd);
            let zero = vec![0.0; n];
            let mut cqd = vec![0.0; n];
            self.structure.internal_force(&zero, qd, &mut cqd);
            let e = &mut out[2 * n + 1..2 * n + 9];
            e[0] = 0.0;
            e[1] = 2.0 * r * current * vi;
            e[2] = emf * (dwd * current + wd * vi);
            e[3] = kt * (vi * wd + current * dwd);
            e[4] = -2.0 * vqd.iter().zip(&cqd).map(|(a, b)| a * b).sum::<f64>()
                + 2.0 * self.reflected_motor_damping_n_m_s * wd * dwd;
            e[5] = self
                .bearings()
                .iter()
                .map(|(s, law)| {
                    let w = s.dot(qd);
                    (law.torque_slope(w) * w + law.torque(w)) * s.dot(vqd)
                })
                .sum();
            e[6] = self
                .site_torques
                .iter()
                .map(|s| {
                    let (th, w) = (s.shape.dot(q), s.shape.dot(qd));
                    let (dth, dw) = s.law.partials(t, th, w);
                    let torque = s.law.torque(t, th, w);
                    (dth * s.shape.dot(vq) + dw * s.shape.dot(vqd)) * w + torque * s.shape.dot(vqd)
                })
                .sum();
            e[7] = 2.0 * c.brake_gain_n_m_s_per_rad * w1 * dw1;
        }
    }

    /// J·v including the voltage-dependent energy row (∂(v_A i)/∂i = v_A).
    pub fn jacobian_times_with_voltage(
        &self,
        t: f64,
        y: &[f64],
        voltage_v: f64,
        c: RotorConstraint,
        v: &[f64],
        out: &mut [f64],
    ) {
        self.jacobian_times(t, y, c, v, out);
        if self.energy_accounting {
            let n = self.structure.n();
            out[2 * n + 1] = voltage_v * v[2 * n];
        }
    }

    /// The dense Jacobian ∂(dy/dt)/∂y, row-major, built column by column from J·e_k.
    pub fn jacobian(&self, t: f64, y: &[f64], voltage_v: f64, c: RotorConstraint) -> Vec<f64> {
        crate::numerics::linalg::dense_from_products(self.n_states(), |v, out| {
            self.jacobian_times_with_voltage(t, y, voltage_v, c, v, out)
        })
    }

    /// The energies stored and dissipated at state y.
    pub fn energy(&self, y: &[f64]) -> EnergyLedger {
        let n = self.structure.n();
        let mut ledger = EnergyLedger {
            magnetic_j: 0.5 * self.armature_inductance_h * y[2 * n].powi(2),
            kinetic_j: self.structure.kinetic_energy(&y[n..2 * n]),
            elastic_j: self.structure.elastic_energy(&y[..n]),
            ..Default::default()
        };
        if self.energy_accounting {
            let e = &y[2 * n + 1..2 * n + 9];
            ledger.electrical_input_j = e[0];
            ledger.resistive_loss_j = e[1];
            ledger.back_emf_work_j = e[2];
            ledger.motor_mechanical_work_j = e[3];
            ledger.viscous_loss_j = e[4];
            ledger.friction_loss_j = e[5];
            ledger.site_torque_work_j = e[6];
            ledger.brake_loss_j = e[7];
        }
        ledger
    }
}
