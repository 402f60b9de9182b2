//! The continuous (wave-equation) model of a uniform shaft carrying concentrated inertias
//! (paper §2.2.1, Eq. 13–25).
//!
//! In the scaled coordinates x* = x/l, t* = t/T (T = l/c_p) the shaft obeys θ_tt = θ_xx
//! (Eq. 13); an inertia γ_k = I_k/(ρJl) at x*_k adds the jump θ_x(x_k⁺) − θ_x(x_k⁻) =
//! γ_k θ_tt(x_k) (Eq. 14 ii, with ERRATA 5: γ_{N1+1}); free ends carry their inertia as in
//! Eq. 14 i/iv, fixed ends have θ = 0. Frequencies come out as dimensionless λ (ω = λ/T).
//!
//! **Completeness.** Eq. 16 has poles (ERRATA 4). Here the eigenvalues are *counted* with the
//! Wittrick–Williams algorithm on the dynamic stiffness matrix of the node chain (number of
//! eigenvalues below λ = fixed-end segment eigenvalues below λ + negative pivots of D(λ)),
//! which isolates every root — however close two roots are — by bisection on an integer.
//! Each isolated root is then polished with Brent's method (argmin) on the pole-free boundary
//! residual of a transfer matrix propagated along the shaft. The eigenvalues of this
//! Sturm–Liouville problem are simple, so each bracket holds one sign change.
//!
//! **Modes** (the equivalent of Eq. 19 for any layout): on each segment
//! φ = A_k cos λs + B_k sin λs; the coefficients span the null space of the assembled
//! boundary/continuity/jump system (faer SVD), and the mode is normalised with the inertia
//! operator of Eq. 20–22.

pub mod modal;
pub mod modes;

use modes::gauss_legendre_12;
pub use modes::{ModeSet, ModeShape};

use crate::error::ModelError;
use crate::numerics::roots::{every_root_below, CountedEigenproblem};
use serde::{Deserialize, Serialize};

/// Boundary condition at a shaft end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum EndCondition {
    /// Free end (an inertia there enters the boundary condition, Eq. 14 i/iv).
    #[default]
    Free,
    /// Clamped end, θ = 0.
    Fixed,
}

/// A concentrated inertia on the shaft (SI).
#[derive(Debug, Clone, PartialEq)]
pub struct PointInertia {
    /// Name used in tables and recordings.
    pub label: String,
    /// Position from the drive end, 0 ≤ x ≤ l [m].
    pub position_m: f64,
    /// Inertia [kg·m²].
    pub inertia_kg_m2: f64,
}

/// A uniform elastic shaft (SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UniformShaft {
    /// l [m].
    pub length_m: f64,
    /// J [m⁴] (π d⁴/32 for a solid circular section).
    pub polar_moment_m4: f64,
    /// ρ [kg/m³].
    pub density_kg_m3: f64,
    /// G [Pa].
    pub shear_modulus_pa: f64,
}

impl UniformShaft {
    /// c_p = √(G/ρ) [m/s].
    pub fn wave_speed_m_s(&self) -> f64 {
        (self.shear_modulus_pa / self.density_kg_m3).sqrt()
    }
    /// T = l/c_p [s].
    pub fn time_scale_s(&self) -> f64 {
        self.length_m / self.wave_speed_m_s()
    }
    /// ρJl [kg·m²].
    pub fn reference_inertia_kg_m2(&self) -> f64 {
        self.density_kg_m3 * self.polar_moment_m4 * self.length_m
    }
    /// GJ/l [N·m/rad], the static stiffness of the whole shaft.
    pub fn stiffness_n_m_per_rad(&self) -> f64 {
        self.shear_modulus_pa * self.polar_moment_m4 / self.length_m
    }
}

/// Shaft + inertias + end conditions: the continuous model of Eq. 13–14 for any layout.
#[derive(Debug, Clone, PartialEq)]
pub struct ContinuousModel {
    /// The shaft.
    pub shaft: UniformShaft,
    /// Inertias sorted by position.
    pub inertias: Vec<PointInertia>,
    /// Condition at x = 0 (drive end).
    pub left: EndCondition,
    /// Condition at x = l.
    pub right: EndCondition,
    /// Scaled node positions x* (0, every inertia position, 1; strictly increasing).
    node_x: Vec<f64>,
    /// Dimensionless inertia γ at each node (0 where there is none).
    node_gamma: Vec<f64>,
}

pub use crate::numerics::roots::RootCounters;

/// How a root search ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RootStatus {
    /// Every root below λmax found to tolerance.
    Converged,
    /// Some roots only reached a wider bracket; the message says which.
    Degraded(String),
}

/// Every natural frequency below λmax.
#[derive(Debug, Clone, PartialEq)]
pub struct Spectrum {
    /// λmax of the search.
    pub lambda_max: f64,
    /// Dimensionless frequencies λ_j, ascending (λ = ωT), the rigid mode 0 included when both
    /// ends are free.
    pub lambdas: Vec<f64>,
    /// Half-width of the final bracket of each root (Brent's stopping tolerance where Brent
    /// polished it).
    pub bracket_half_widths: Vec<f64>,
    /// Work counters.
    pub counters: RootCounters,
    /// Status.
    pub status: RootStatus,
}

impl ContinuousModel {
    /// Builds and validates the model: positive shaft data, inertias ≥ 0 inside [0, l], no
    /// two inertias at one position.
    pub fn new(
        shaft: UniformShaft,
        mut inertias: Vec<PointInertia>,
        left: EndCondition,
        right: EndCondition,
    ) -> Result<Self, ModelError> {
        for (name, v) in [
            ("shaft_length_m", shaft.length_m),
            ("polar_moment_m4", shaft.polar_moment_m4),
            ("density_kg_m3", shaft.density_kg_m3),
            ("shear_modulus_pa", shaft.shear_modulus_pa),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ModelError::invalid(name, v, "must be finite and > 0"));
            }
        }
        let l = shaft.length_m;
        for p in &inertias {
            if !(p.position_m.is_finite() && (0.0..=l).contains(&p.position_m)) {
                return Err(ModelError::invalid(
                    format!("{}.position_m", p.label),
                    p.position_m,
                    format!("outside the shaft [0, {l}] m"),
                ));
            }
            if !(p.inertia_kg_m2.is_finite() && p.inertia_kg_m2 >= 0.0) {
                return Err(ModelError::invalid(
                    format!("{}.inertia_kg_m2", p.label),
                    p.inertia_kg_m2,
                    "must be finite and >= 0",
                ));
            }
        }
        inertias.sort_by(|a, b| a.position_m.total_cmp(&b.position_m));
        for w in inertias.windows(2) {
            if (w[1].position_m - w[0].position_m).abs() <= 1e-12 * l {
                return Err(ModelError::invalid(
                    format!("{}.position_m", w[1].label),
                    w[1].position_m,
                    format!(
                        "two inertias at one position ({} and {})",
                        w[0].label, w[1].label
                    ),
                ));
            }
        }
        let reference = shaft.reference_inertia_kg_m2();
        let mut node_x = vec![0.0];
        let mut node_gamma = vec![0.0];
        for p in &inertias {
            let x = p.position_m / l;
            let g = p.inertia_kg_m2 / reference;
            if x <= 1e-12 {
                node_gamma[0] += g;
            } else if x >= 1.0 - 1e-12 {
                continue;
            } else {
                node_x.push(x);
                node_gamma.push(g);
            }
        }
        node_x.push(1.0);
        node_gamma.push(
            inertias
                .iter()
                .filter(|p| p.position_m / l >= 1.0 - 1e-12)
                .map(|p| p.inertia_kg_m2 / reference)
                .sum(),
        );
        Ok(Self {
            shaft,
            inertias,
            left,
            right,
            node_x,
            node_gamma,
        })
    }

    /// The paper's triple pendulum: n_R²J_m at 0, J_2 at l_1, J_1 at l, free ends.
    pub fn from_bench(bench: &crate::bench::Bench) -> Result<Self, ModelError> {
        let shaft = UniformShaft {
            length_m: bench.shaft_length_m,
            polar_moment_m4: bench.polar_moment_m4(),
            density_kg_m3: bench.density_kg_m3,
            shear_modulus_pa: bench.shear_modulus_pa,
        };
        let inertias = vec![
            PointInertia {
                label: "drive".into(),
                position_m: 0.0,
                inertia_kg_m2: bench.reflected_drive_inertia_kg_m2(),
            },
            PointInertia {
                label: "rotor2".into(),
                position_m: bench.rotor2_position_m,
                inertia_kg_m2: bench.rotor2_inertia_kg_m2,
            },
            PointInertia {
                label: "rotor1".into(),
                position_m: bench.shaft_length_m,
                inertia_kg_m2: bench.rotor1_inertia_kg_m2,
            },
        ];
        Self::new(shaft, inertias, EndCondition::Free, EndCondition::Free)
    }

    /// Scaled node positions x* (ends included).
    pub fn node_positions(&self) -> &[f64] {
        &self.node_x
    }

    /// Dimensionless inertia γ at each node.
    pub fn node_gammas(&self) -> &[f64] {
        &self.node_gamma
    }

    /// Whether the model has a rigid-body mode (both ends free).
    pub fn has_rigid_mode(&self) -> bool {
        self.left == EndCondition::Free && self.right == EndCondition::Free
    }

    /// ω = λ/T [rad/s].
    pub fn omega_rad_s(&self, lambda: f64) -> f64 {
        lambda / self.shaft.time_scale_s()
    }

    /// f = λ/(2πT) [Hz] (Table 3).
    pub fn freq_hz(&self, lambda: f64) -> f64 {
        self.omega_rad_s(lambda) / (2.0 * std::f64::consts::PI)
    }

    /// Number of eigenvalues strictly below `lambda` > 0 (Wittrick–Williams):
    /// J = Σ_segments #{kπ/h < λ} + #negative pivots of the dynamic stiffness D(λ).
    pub fn count_below(&self, lambda: f64) -> usize {
        let n = self.node_x.len();
        let mut j0 = 0usize;
        // dynamic stiffness of the chain, scaled units (GJ/l = 1)
        let mut diag = vec![0.0; n];
        let mut off = vec![0.0; n - 1];
        for s in 0..n - 1 {
            let h = self.node_x[s + 1] - self.node_x[s];
            let z = lambda * h;
            let m = (z / std::f64::consts::PI).ceil() as usize;
            j0 += m.saturating_sub(1);
            let (sin, cos) = z.sin_cos();
            let sin = if sin == 0.0 { f64::MIN_POSITIVE } else { sin };
            let kd = lambda * cos / sin;
            diag[s] += kd;
            diag[s + 1] += kd;
            off[s] = -lambda / sin;
        }
        for (d, g) in diag.iter_mut().zip(&self.node_gamma) {
            *d -= lambda * lambda * g;
        }
        let first = if self.left == EndCondition::Fixed {
            1
        } else {
            0
        };
        let last = if self.right == EndCondition::Fixed {
            n - 1
        } else {
            n
        };
        j0 + crate::numerics::linalg::tridiagonal_negative_pivots(&diag, &off, first..last)
    }

    /// Pole-free boundary residual: the transfer state (φ, φ'/λ²) started from the left
    /// boundary condition and propagated through every segment and inertia jump, evaluated in
    /// the right boundary condition. Zero exactly at the eigenvalues; renormalised on the way
    /// (a positive factor) so that large inertias cannot overflow it.
    pub fn boundary_residual(&self, lambda: f64) -> f64 {
        let n = self.node_x.len();
        let (mut phi, mut psi) = match self.left {
            EndCondition::Free => (1.0, -self.node_gamma[0]),
            EndCondition::Fixed => (0.0, 1.0),
        };
        for s in 0..n - 1 {
            let h = self.node_x[s + 1] - self.node_x[s];
            let (sin, cos) = (lambda * h).sin_cos();
            let sinc_h = if lambda * h == 0.0 { h } else { sin / lambda };
            let p = cos * phi + lambda * sin * psi;
            let q = -sinc_h * phi + cos * psi;
            phi = p;
            psi = q;
            if s + 1 < n - 1 || self.right == EndCondition::Free {
                psi -= self.node_gamma[s + 1] * phi;
            }
            let norm = phi.abs().max(psi.abs());
            if norm > 1e100 || (norm < 1e-100 && norm > 0.0) {
                phi /= norm;
                psi /= norm;
            }
        }
        match self.right {
            EndCondition::Free => psi,
            EndCondition::Fixed => phi,
        }
    }

    /// Every natural frequency λ < `lambda_max`, none missed (see module docs).
    /// `rel_tol` is the relative bracket width at which a root counts as found.
    pub fn natural_frequencies(
        &self,
        lambda_max: f64,
        rel_tol: f64,
    ) -> Result<Spectrum, ModelError> {
        if !(lambda_max.is_finite() && lambda_max > 0.0) {
            return Err(ModelError::invalid(
                "lambda_max",
                lambda_max,
                "must be finite and > 0",
            ));
        }
        let search = every_root_below(self, lambda_max, self.has_rigid_mode(), rel_tol);
        let problems: Vec<String> = search
            .wide
            .iter()
            .map(|w| {
                format!(
                    "root {} bracket [{}, {}] wider than tolerance",
                    w.index, w.lo, w.hi
                )
            })
            .collect();
        let status = if problems.is_empty() {
            RootStatus::Converged
        } else {
            RootStatus::Degraded(problems.join("; "))
        };
        Ok(Spectrum {
            lambda_max,
            lambdas: search.roots,
            bracket_half_widths: search.half_widths,
            counters: search.counters,
            status,
        })
    }

    /// The lowest `count` frequencies: [`ContinuousModel::natural_frequencies`] with λmax doubled
    /// from 25 until enough roots lie below it.
    pub fn first_frequencies(&self, count: usize, rel_tol: f64) -> Result<Spectrum, ModelError> {
        let mut lambda_max = 25.0;
        loop {
            let mut s = self.natural_frequencies(lambda_max, rel_tol)?;
            if s.lambdas.len() >= count || lambda_max > 1e6 {
                s.lambdas.truncate(count);
                s.bracket_half_widths.truncate(count);
                return Ok(s);
            }
            lambda_max *= 2.0;
        }
    }

    /// M-normalised modes (Eq. 19–22) for the given frequencies.
    pub fn modes(&self, lambdas: &[f64]) -> ModeSet {
        let segments = self.node_x.len() - 1;
        let modes = lambdas
            .iter()
            .map(|&lambda| {
                let mut coeffs = if lambda == 0.0 {
                    vec![(1.0, 0.0); segments]
                } else {
                    self.mode_coefficients(lambda)
                };
                let mut shape = ModeShape {
                    lambda,
                    coeffs: coeffs.clone(),
                };
                let norm = self.inertia_product(&shape, &shape).sqrt();
                // sign convention: the largest node amplitude is positive
                let sign = {
                    let mut best = 0.0f64;
                    for i in 0..=segments {
                        let v = self.eval_shape(&shape, self.node_x[i]);
                        if v.abs() > best.abs() {
                            best = v;
                        }
                    }
                    if best < 0.0 {
                        -1.0
                    } else {
                        1.0
                    }
                };
                for c in coeffs.iter_mut() {
                    c.0 *= sign / norm;
                    c.1 *= sign / norm;
                }
                shape.coeffs = coeffs;
                shape
            })
            .collect();
        ModeSet {
            model: self.clone(),
            modes,
        }
    }

    /// Null vector of the boundary/continuity/jump system at an eigenvalue λ > 0.
    fn mode_coefficients(&self, lambda: f64) -> Vec<(f64, f64)> {
        let n = self.node_x.len();
        let segs = n - 1;
        let dim = 2 * segs;
        let mut a = faer::Mat::<f64>::zeros(dim, dim);
        let mut row = 0;
        // left boundary
        match self.left {
            EndCondition::Free => {
                a[(row, 1)] = 1.0;
                a[(row, 0)] = lambda * self.node_gamma[0];
            }
            EndCondition::Fixed => a[(row, 0)] = 1.0,
        }
        row += 1;
        for k in 1..segs {
            let h = self.node_x[k] - self.node_x[k - 1];
            let (s, c) = (lambda * h).sin_cos();
            // continuity: A_{k-1} c + B_{k-1} s − A_k = 0
            a[(row, 2 * (k - 1))] = c;
            a[(row, 2 * (k - 1) + 1)] = s;
            a[(row, 2 * k)] = -1.0;
            row += 1;
            // jump: B_k + A_{k-1} s − B_{k-1} c + λγ_k A_k = 0
            a[(row, 2 * k + 1)] = 1.0;
            a[(row, 2 * (k - 1))] = s;
            a[(row, 2 * (k - 1) + 1)] = -c;
            a[(row, 2 * k)] = lambda * self.node_gamma[k];
            row += 1;
        }
        let h = self.node_x[n - 1] - self.node_x[n - 2];
        let (s, c) = (lambda * h).sin_cos();
        let k = segs - 1;
        match self.right {
            EndCondition::Free => {
                let g = lambda * self.node_gamma[n - 1];
                a[(row, 2 * k)] = -s - g * c;
                a[(row, 2 * k + 1)] = c - g * s;
            }
            EndCondition::Fixed => {
                a[(row, 2 * k)] = c;
                a[(row, 2 * k + 1)] = s;
            }
        }
        // equilibrate rows so the large λγ terms do not dominate the SVD
        for r in 0..dim {
            let m = (0..dim).map(|j| a[(r, j)].abs()).fold(0.0, f64::max);
            if m > 0.0 {
                for j in 0..dim {
                    a[(r, j)] /= m;
                }
            }
        }
        let svd = a.svd().expect("SVD of a small finite matrix");
        let v = svd.V();
        let s = svd.S().column_vector();
        let mut jmin = 0;
        for j in 0..dim {
            if s[j] < s[jmin] {
                jmin = j;
            }
        }
        (0..segs)
            .map(|k| (v[(2 * k, jmin)], v[(2 * k + 1, jmin)]))
            .collect()
    }

    fn segment_of(&self, x_star: f64) -> usize {
        let n = self.node_x.len();
        match self.node_x.binary_search_by(|p| p.total_cmp(&x_star)) {
            Ok(i) => i.min(n - 2),
            Err(i) => i.saturating_sub(1).min(n - 2),
        }
    }

    fn eval_shape(&self, m: &ModeShape, x_star: f64) -> f64 {
        let k = self.segment_of(x_star);
        let s = x_star - self.node_x[k];
        let (a, b) = m.coeffs[k];
        let (sn, cs) = (m.lambda * s).sin_cos();
        a * cs + b * sn
    }

    /// The inertia operator M(φ_i, φ_j) of Eq. 20 (any layout): ∫φ_iφ_j dx* + Σ γ_k φ_i φ_j.
    fn inertia_product(&self, a: &ModeShape, b: &ModeShape) -> f64 {
        let mut total = self.shaft_product(a, b);
        for (i, (&x, &g)) in self.node_x.iter().zip(&self.node_gamma).enumerate() {
            let fixed = (i == 0 && self.left == EndCondition::Fixed)
                || (i == self.node_x.len() - 1 && self.right == EndCondition::Fixed);
            if g > 0.0 && !fixed {
                total += g * self.eval_shape(a, x) * self.eval_shape(b, x);
            }
        }
        total
    }

    /// ∫_0^1 φ_i φ_j dx* by Gauss–Legendre on sub-intervals short against both wavelengths.
    fn shaft_product(&self, a: &ModeShape, b: &ModeShape) -> f64 {
        let (nodes, weights) = gauss_legendre_12();
        let lam = a.lambda.max(b.lambda);
        let mut total = 0.0;
        for k in 0..self.node_x.len() - 1 {
            let h = self.node_x[k + 1] - self.node_x[k];
            let pieces = ((lam * h).ceil() as usize).max(1);
            let dh = h / pieces as f64;
            let (ca, cb) = (a.coeffs[k], b.coeffs[k]);
            for p in 0..pieces {
                let s0 = p as f64 * dh;
                for (t, w) in nodes.iter().zip(weights.iter()) {
                    let s = s0 + 0.5 * dh * (t + 1.0);
                    let (sa, ka) = (a.lambda * s).sin_cos();
                    let (sb, kb) = (b.lambda * s).sin_cos();
                    total += 0.5 * dh * w * (ca.0 * ka + ca.1 * sa) * (cb.0 * kb + cb.1 * sb);
                }
            }
        }
        total
    }
}

impl CountedEigenproblem for ContinuousModel {
    fn count_below(&self, lambda: f64) -> usize {
        ContinuousModel::count_below(self, lambda)
    }
    fn residual(&self, lambda: f64) -> f64 {
        self.boundary_residual(lambda)
    }
}
