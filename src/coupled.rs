//! The coupled electromechanical bench on a lumped chain, in SI units (paper Eq. 1–3 written
//! from Newton's and Kirchhoff's laws, ERRATA 6–9). Groundwork for issue 4: the right-hand
//! side, its analytic Jacobian and the free-running steady state. Integration (diffsol), the
//! clamp event and the modal variant are not here yet.
//!
//! ```text
//! θ̇ = ω
//! M ω̇ = −K θ − C ω + e_1 (n_R k_t i − T_S3(ω_1)) − e_{N1+1} T_S2(ω_{N1+1}) − e_N T_S1(ω_N)
//! L i̇ = v_A(t) − R i − n_R k_e ω_1
//! ```
//! M = diag(γ ρJl), K = (GJ/l) K̃, C = chain(c) + n_R² C_m on entry (1,1); T_S = T_S0 Ψ2(ω/ω0).
//! State y = (θ_1..θ_N, ω_1..ω_N, i).

use crate::bench::Bench;
use crate::friction::FrictionTorque;
use crate::lumped::{paper_n1, LumpedChain};

/// The bench with a lumped chain as its torsional model.
#[derive(Debug, Clone)]
pub struct CoupledLumpedBench {
    /// Inertias [kg·m²].
    pub inertias_kg_m2: Vec<f64>,
    /// Segment stiffnesses [N·m/rad].
    pub stiffness_n_m_per_rad: Vec<f64>,
    /// Segment dampers [N·m·s/rad].
    pub dampers_n_m_s: Vec<f64>,
    /// n_R² C_m [N·m·s/rad] on node 1.
    pub reflected_motor_damping_n_m_s: f64,
    /// 0-based node of J2.
    pub rotor2_node: usize,
    /// Bearing friction of the drive (node 1), J2 and J1.
    pub drive_friction: FrictionTorque,
    /// J2 bearing.
    pub rotor2_friction: FrictionTorque,
    /// J1 bearing.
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
}

impl CoupledLumpedBench {
    /// The bench of `bench` on `chain` with segment dampers `dampers_n_m_s`.
    pub fn new(bench: &Bench, chain: &LumpedChain, dampers_n_m_s: Vec<f64>) -> Self {
        let k = chain.segment_stiffness();
        let s = chain.shaft.stiffness_n_m_per_rad();
        Self {
            inertias_kg_m2: chain.inertias_si(),
            stiffness_n_m_per_rad: k.iter().map(|v| v * s).collect(),
            dampers_n_m_s,
            reflected_motor_damping_n_m_s: bench.reflected_motor_damping_n_m_s_per_rad(),
            rotor2_node: paper_n1(chain.n_dof(), bench.rotor2_relative_position()),
            drive_friction: bench.bearing_friction(bench.drive_friction_n_m),
            rotor2_friction: bench.bearing_friction(bench.rotor2_friction_n_m),
            rotor1_friction: bench.bearing_friction(bench.rotor1_friction_n_m),
            gear_ratio: bench.gear_ratio,
            torque_constant_n_m_per_a: bench.torque_constant_n_m_per_a,
            back_emf_constant_v_s_per_rad: bench.back_emf_constant_v_s_per_rad,
            armature_inductance_h: bench.armature_inductance_h,
            armature_resistance_ohm: bench.armature_resistance_ohm,
        }
    }

    /// N.
    pub fn n_dof(&self) -> usize {
        self.inertias_kg_m2.len()
    }

    /// Number of states 2N + 1.
    pub fn n_states(&self) -> usize {
        2 * self.n_dof() + 1
    }

    fn bearings(&self) -> [(usize, &FrictionTorque); 3] {
        [
            (0, &self.drive_friction),
            (self.rotor2_node, &self.rotor2_friction),
            (self.n_dof() - 1, &self.rotor1_friction),
        ]
    }

    /// The torques on the nodes that are linear in the state: the shaft segments (stiffness and
    /// dampers), the motor torque n_R k_t i and the reflected motor damping on node 1.
    fn linear_torques(&self, theta: &[f64], omega: &[f64], current: f64) -> Vec<f64> {
        let n = self.n_dof();
        let mut torque = vec![0.0; n];
        for s in 0..n - 1 {
            let t = self.stiffness_n_m_per_rad[s] * (theta[s + 1] - theta[s])
                + self.dampers_n_m_s[s] * (omega[s + 1] - omega[s]);
            torque[s] += t;
            torque[s + 1] -= t;
        }
        torque[0] += self.gear_ratio * self.torque_constant_n_m_per_a * current
            - self.reflected_motor_damping_n_m_s * omega[0];
        torque
    }

    /// dy/dt at armature voltage `voltage_v`.
    pub fn rhs(&self, y: &[f64], voltage_v: f64, dy: &mut [f64]) {
        let n = self.n_dof();
        let (theta, omega, current) = (&y[..n], &y[n..2 * n], y[2 * n]);
        dy[..n].copy_from_slice(omega);
        let mut torque = self.linear_torques(theta, omega, current);
        for (node, law) in self.bearings() {
            torque[node] -= law.torque(omega[node]);
        }
        for i in 0..n {
            dy[n + i] = torque[i] / self.inertias_kg_m2[i];
        }
        dy[2 * n] = (voltage_v
            - self.armature_resistance_ohm * current
            - self.gear_ratio * self.back_emf_constant_v_s_per_rad * omega[0])
            / self.armature_inductance_h;
    }

    /// ∂(dy/dt)/∂y, row-major (2N+1)².
    pub fn jacobian(&self, y: &[f64]) -> Vec<f64> {
        let n = self.n_dof();
        let m = 2 * n + 1;
        let mut jac = vec![0.0; m * m];
        let omega = &y[n..2 * n];
        for i in 0..n {
            jac[i * m + n + i] = 1.0;
        }
        let mut add = |row_node: usize, col: usize, v: f64| {
            jac[(n + row_node) * m + col] += v / self.inertias_kg_m2[row_node]
        };
        for s in 0..n - 1 {
            let (k, c) = (self.stiffness_n_m_per_rad[s], self.dampers_n_m_s[s]);
            for (node, sign) in [(s, 1.0), (s + 1, -1.0)] {
                add(node, s + 1, sign * k);
                add(node, s, -sign * k);
                add(node, n + s + 1, sign * c);
                add(node, n + s, -sign * c);
            }
        }
        add(0, 2 * n, self.gear_ratio * self.torque_constant_n_m_per_a);
        add(0, n, -self.reflected_motor_damping_n_m_s);
        for (node, law) in self.bearings() {
            add(node, n + node, -law.torque_slope(omega[node]));
        }
        jac[2 * n * m + 2 * n] = -self.armature_resistance_ohm / self.armature_inductance_h;
        jac[2 * n * m + n] =
            -self.gear_ratio * self.back_emf_constant_v_s_per_rad / self.armature_inductance_h;
        jac
    }

    /// J·v without forming J (O(N): the chain is tridiagonal), for the integrator.
    pub fn jacobian_times(&self, y: &[f64], v: &[f64], out: &mut [f64]) {
        let n = self.n_dof();
        let omega = &y[n..2 * n];
        let (dtheta, domega, dcurrent) = (&v[..n], &v[n..2 * n], v[2 * n]);
        out[..n].copy_from_slice(domega);
        // the elastic, damping and motor torques are linear: J·v applies the same operator
        let mut torque = self.linear_torques(dtheta, domega, dcurrent);
        for (node, law) in self.bearings() {
            torque[node] -= law.torque_slope(omega[node]) * domega[node];
        }
        for i in 0..n {
            out[n + i] = torque[i] / self.inertias_kg_m2[i];
        }
        out[2 * n] = (-self.armature_resistance_ohm * dcurrent
            - self.gear_ratio * self.back_emf_constant_v_s_per_rad * domega[0])
            / self.armature_inductance_h;
    }

    /// Free running at constant voltage: every node at one speed ω, the shaft untwisted
    /// apart from the static twist that carries the bearing torques, i = (v − n_R k_e ω)/R and
    /// n_R k_t i = n_R² C_m ω + Σ T_S(ω). Returns (ω [rad/s], i [A]) by bisection on the torque
    /// balance, or None if the voltage cannot break the static friction: at ω = ω0 the motor must
    /// beat the sum of the three breakaway levels (at 4 V that needs R < 1.83 Ω; the 1.86 Ω of the
    /// issue counts the drive bearing alone).
    pub fn free_running_steady_state(&self, voltage_v: f64) -> Option<(f64, f64)> {
        let balance = |w: f64| {
            let i = (voltage_v - self.gear_ratio * self.back_emf_constant_v_s_per_rad * w)
                / self.armature_resistance_ohm;
            self.gear_ratio * self.torque_constant_n_m_per_a * i
                - self.reflected_motor_damping_n_m_s * w
                - self
                    .bearings()
                    .iter()
                    .map(|(_, l)| l.torque(w))
                    .sum::<f64>()
        };
        // beyond the friction peak the balance decreases monotonically in ω
        let peak = 1.0 * self.drive_friction.speed_scale_rad_s;
        if balance(peak) <= 0.0 {
            return None;
        }
        let mut lo = peak;
        let mut hi = voltage_v / (self.gear_ratio * self.back_emf_constant_v_s_per_rad);
        if balance(hi) > 0.0 {
            return None;
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if balance(mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let w = 0.5 * (lo + hi);
        Some((
            w,
            (voltage_v - self.gear_ratio * self.back_emf_constant_v_s_per_rad * w)
                / self.armature_resistance_ohm,
        ))
    }

    /// The static twist of the free-running state: angles θ (θ_1 = 0) such that the elastic
    /// torques carry the bearing and inertia-free torque balance at speed ω.
    pub fn free_running_angles(&self, omega: f64) -> Vec<f64> {
        let n = self.n_dof();
        // every node has ω̇ = 0: the torque transmitted through segment s equals the sum of the
        // bearing torques downstream of it
        let mut downstream = vec![0.0; n];
        for (node, law) in self.bearings() {
            downstream[node] += law.torque(omega);
        }
        let mut theta = vec![0.0; n];
        let mut carried: f64 = downstream.iter().sum();
        for s in 0..n - 1 {
            carried -= downstream[s];
            theta[s + 1] = theta[s] - carried / self.stiffness_n_m_per_rad[s];
        }
        theta
    }
}
