//! The exact torsional frequencies of a piecewise-uniform string with concentrated inertias,
//! by transfer matrices across sections, the roots counted by Wittrick–Williams.
//!
//! On a uniform segment of length L, wave speed c, stiffness GJ (β = ω/c, k = GJβ), the state
//! (θ, T = GJθ') propagates as
//! ```text
//! θ(L) = cos βL θ(0) + sin βL / k · T(0)
//! T(L) = −k sin βL θ(0) + cos βL T(0)
//! ```
//! and a concentrated inertia I adds the jump T⁺ = T⁻ − ω²Iθ. Top: free with the top drive's
//! inertia (θ, T) = (1, −ω²I_td), or clamped (0, 1); bit: free (off bottom), T = 0. The
//! residual uses T̃ = T/ω² so that it is finite and pole-free on [0, ω_max].
//!
//! **Completeness** (as for the bench, [`crate::continuous`]): the number of eigenvalues below
//! ω is J(ω) = Σ_segments #{nπc/L < ω} + #negative pivots of the dynamic stiffness
//! D(ω) = tridiag(−k/sin βL; k cot βL + k cot βL − ω²I) (Wittrick & Williams 1971); bisection on
//! this integer isolates every root however close, Brent polishes it on the residual.

use crate::numerics::roots::{every_root_below, CountedEigenproblem};

use super::DrillString;
use crate::error::ModelError;

/// The top boundary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TopCondition {
    /// Free, carrying the top drive's inertia (controller off).
    FreeWithTopDrive,
    /// Clamped (an infinitely stiff speed controller).
    Clamped,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    length_m: f64,
    stiffness_n_m2: f64,
    inertia_per_length_kg_m: f64,
    wave_speed_m_s: f64,
    shear_modulus_pa: f64,
    section: usize,
}

/// A string reduced to its node chain: segments between nodes (section boundaries and
/// concentrated inertias), an inertia at each node.
#[derive(Debug, Clone, PartialEq)]
pub struct ExactString {
    segments: Vec<Segment>,
    /// Depth of each node [m] (surface first, bit last).
    pub node_depth_m: Vec<f64>,
    /// Concentrated inertia at each node [kg·m²] (the top drive at node 0 when free).
    pub node_inertia_kg_m2: Vec<f64>,
    /// Top boundary.
    pub top: TopCondition,
}

/// Work counters of a root search.
pub type SearchCounters = crate::numerics::roots::RootCounters;

/// Every natural frequency below ω_max.
#[derive(Debug, Clone, PartialEq)]
pub struct StringSpectrum {
    /// ω_max [rad/s].
    pub omega_max_rad_s: f64,
    /// ω_j [rad/s], ascending (0 first for the free-top rigid mode).
    pub omegas_rad_s: Vec<f64>,
    /// Counters.
    pub counters: SearchCounters,
    /// Roots that only reached a wider bracket (empty: all converged).
    pub problems: Vec<String>,
}

impl StringSpectrum {
    /// f_j [Hz].
    pub fn frequencies_hz(&self) -> Vec<f64> {
        self.omegas_rad_s
            .iter()
            .map(|w| w / (2.0 * std::f64::consts::PI))
            .collect()
    }
    /// The elastic frequencies [Hz] (the rigid mode dropped).
    pub fn elastic_frequencies_hz(&self) -> Vec<f64> {
        self.frequencies_hz()
            .into_iter()
            .filter(|&f| f > 0.0)
            .collect()
    }
}

/// A mode: ω, the transfer state at each node, normalised so Σ I θ² + ∫ρJθ² = 1.
#[derive(Debug, Clone, PartialEq)]
pub struct StringMode {
    /// ω [rad/s].
    pub omega_rad_s: f64,
    /// θ at each node (1/√(kg·m²)).
    pub node_angle: Vec<f64>,
    /// T = GJθ' just below each node (the last: above the bit).
    pub node_torque: Vec<f64>,
}

impl ExactString {
    /// The node chain of a string; inertias at the same depth as a boundary join that node.
    pub fn new(string: &DrillString, top: TopCondition) -> Result<Self, ModelError> {
        string.validate()?;
        let bounds = string.section_boundaries_m();
        let total = bounds[bounds.len() - 1];
        let tol = 1e-9 * total;
        let mut depths: Vec<f64> = bounds.clone();
        for c in &string.inertias {
            if !depths.iter().any(|d| (d - c.measured_depth_m).abs() <= tol) {
                depths.push(c.measured_depth_m);
            }
        }
        depths.sort_by(f64::total_cmp);
        let mut inertia = vec![0.0; depths.len()];
        for c in &string.inertias {
            let k = depths
                .iter()
                .position(|d| (d - c.measured_depth_m).abs() <= tol)
                .expect("every inertia depth is a node");
            inertia[k] += c.inertia_kg_m2;
        }
        if top == TopCondition::FreeWithTopDrive {
            inertia[0] += string.top_drive.inertia_kg_m2;
        }
        let mut segments = Vec::with_capacity(depths.len() - 1);
        for w in depths.windows(2) {
            let mid = 0.5 * (w[0] + w[1]);
            let section = (0..string.sections.len())
                .find(|&k| mid < bounds[k + 1])
                .unwrap_or(string.sections.len() - 1);
            let s = &string.sections[section];
            segments.push(Segment {
                length_m: w[1] - w[0],
                stiffness_n_m2: s.torsional_stiffness_n_m2(),
                inertia_per_length_kg_m: s.inertia_per_length_kg_m(),
                wave_speed_m_s: s.wave_speed_m_s(),
                shear_modulus_pa: s.shear_modulus_pa,
                section,
            });
        }
        Ok(Self {
            segments,
            node_depth_m: depths,
            node_inertia_kg_m2: inertia,
            top,
        })
    }

    /// Whether ω = 0 is a mode (free top, free bit).
    pub fn has_rigid_mode(&self) -> bool {
        self.top == TopCondition::FreeWithTopDrive
    }

    /// Number of eigenvalues strictly below ω > 0 (Wittrick–Williams).
    pub fn count_below(&self, omega: f64) -> usize {
        let n = self.node_depth_m.len();
        let mut j0 = 0usize;
        let mut diag = vec![0.0; n];
        let mut off = vec![0.0; n - 1];
        for (s, seg) in self.segments.iter().enumerate() {
            let z = omega / seg.wave_speed_m_s * seg.length_m;
            j0 += ((z / std::f64::consts::PI).ceil() as usize).saturating_sub(1);
            let (sin, cos) = z.sin_cos();
            let sin = if sin == 0.0 { f64::MIN_POSITIVE } else { sin };
            let k = seg.stiffness_n_m2 * omega / seg.wave_speed_m_s;
            diag[s] += k * cos / sin;
            diag[s + 1] += k * cos / sin;
            off[s] = -k / sin;
        }
        for (d, i) in diag.iter_mut().zip(&self.node_inertia_kg_m2) {
            *d -= omega * omega * i;
        }
        let first = usize::from(self.top == TopCondition::Clamped);
        j0 + crate::numerics::linalg::tridiagonal_negative_pivots(&diag, &off, first..n)
    }

    /// Propagates (θ, T̃ = T/ω²) from the top; calls `visit(node, θ, T̃ below the node)`.
    fn propagate(&self, omega: f64, mut visit: impl FnMut(usize, f64, f64)) -> (f64, f64) {
        let (mut th, mut tt) = match self.top {
            TopCondition::FreeWithTopDrive => (1.0, -self.node_inertia_kg_m2[0]),
            TopCondition::Clamped => (0.0, 1.0),
        };
        visit(0, th, tt);
        for (s, seg) in self.segments.iter().enumerate() {
            let z = omega / seg.wave_speed_m_s * seg.length_m;
            let (sin, cos) = z.sin_cos();
            // k sin z / ω² = ρJ L sinc z ;  ω² sin z / k = ω c sin z / GJ
            let sinc = if z == 0.0 { 1.0 } else { sin / z };
            let a = seg.inertia_per_length_kg_m * seg.length_m * sinc;
            let b = omega * seg.wave_speed_m_s * sin / seg.stiffness_n_m2;
            let th1 = cos * th + b * tt;
            let tt1 = -a * th + cos * tt;
            th = th1;
            tt = tt1 - self.node_inertia_kg_m2[s + 1] * th;
            visit(s + 1, th, tt);
        }
        (th, tt)
    }

    /// Pole-free residual: T̃ at the bit (zero at the eigenvalues).
    pub fn boundary_residual(&self, omega: f64) -> f64 {
        self.propagate(omega, |_, _, _| {}).1
    }

    /// Every natural frequency below `omega_max_rad_s`, none missed; `rel_tol` is the relative
    /// bracket width at which a root counts as found.
    pub fn natural_frequencies(
        &self,
        omega_max_rad_s: f64,
        rel_tol: f64,
    ) -> Result<StringSpectrum, ModelError> {
        if !(omega_max_rad_s.is_finite() && omega_max_rad_s > 0.0) {
            return Err(ModelError::invalid(
                "omega_max_rad_s",
                omega_max_rad_s,
                "must be finite and > 0",
            ));
        }
        let search = every_root_below(self, omega_max_rad_s, self.has_rigid_mode(), rel_tol);
        Ok(StringSpectrum {
            omega_max_rad_s,
            omegas_rad_s: search.roots,
            counters: search.counters,
            problems: search
                .wide
                .iter()
                .map(|w| format!("root {}: bracket [{}, {}] rad/s", w.index, w.lo, w.hi))
                .collect(),
        })
    }

    /// The lowest `count` frequencies (ω_max doubled from 2 rad/s until enough roots lie below).
    pub fn first_frequencies(
        &self,
        count: usize,
        rel_tol: f64,
    ) -> Result<StringSpectrum, ModelError> {
        let mut omega_max = 2.0;
        loop {
            let mut s = self.natural_frequencies(omega_max, rel_tol)?;
            if s.omegas_rad_s.len() >= count || omega_max > 1e7 {
                s.omegas_rad_s.truncate(count);
                return Ok(s);
            }
            omega_max *= 2.0;
        }
    }

    /// The mode at ω, normalised with the inertia operator (Σ I θ² + ∫ρJθ² dx = 1), the
    /// largest node amplitude positive.
    pub fn mode(&self, omega: f64) -> StringMode {
        let n = self.node_depth_m.len();
        let mut th = vec![0.0; n];
        let mut tq = vec![0.0; n];
        self.propagate(omega, |k, a, t| {
            th[k] = a;
            tq[k] = t * omega * omega;
        });
        if omega == 0.0 {
            tq.iter_mut().for_each(|t| *t = 0.0);
        }
        let mut m = 0.0;
        for (k, seg) in self.segments.iter().enumerate() {
            m += seg.inertia_per_length_kg_m * segment_integrals(seg, omega, th[k], tq[k]).0;
        }
        for (a, i) in th.iter().zip(&self.node_inertia_kg_m2) {
            m += i * a * a;
        }
        let big = th
            .iter()
            .fold(0.0f64, |b, &v| if v.abs() > b.abs() { v } else { b });
        let scale = big.signum() / m.sqrt();
        StringMode {
            omega_rad_s: omega,
            node_angle: th.iter().map(|v| v * scale).collect(),
            node_torque: tq.iter().map(|v| v * scale).collect(),
        }
    }

    /// θ of a mode at a depth [m] (inside a segment by the transfer relation).
    pub fn mode_value_at(&self, mode: &StringMode, md_m: f64) -> f64 {
        let k = self
            .node_depth_m
            .windows(2)
            .position(|w| md_m <= w[1])
            .unwrap_or(self.segments.len() - 1);
        let seg = &self.segments[k];
        let s = (md_m - self.node_depth_m[k]).clamp(0.0, seg.length_m);
        let beta = mode.omega_rad_s / seg.wave_speed_m_s;
        let (sin, cos) = (beta * s).sin_cos();
        let kk = seg.stiffness_n_m2 * beta;
        let b = if kk == 0.0 {
            s / seg.stiffness_n_m2
        } else {
            sin / kk
        };
        cos * mode.node_angle[k] + b * mode.node_torque[k]
    }

    /// dω/dG for each section's shear modulus [rad/s/Pa] and dω/dI_td [rad/s per kg·m²]
    /// (zero when the top is clamped), from the Rayleigh quotient of the normalised mode:
    /// dω²/dG_s = ∫_s J θ'² dx, dω²/dI_td = −ω² θ_top² (the mode normalised to unit inertia).
    pub fn frequency_sensitivities(&self, mode: &StringMode, n_sections: usize) -> (Vec<f64>, f64) {
        let w = mode.omega_rad_s;
        let mut d_shear = vec![0.0; n_sections];
        if w == 0.0 {
            return (d_shear, 0.0);
        }
        for (k, seg) in self.segments.iter().enumerate() {
            let (_, strain_energy_integral) =
                segment_integrals(seg, w, mode.node_angle[k], mode.node_torque[k]);
            // ∫GJθ'² = ∫T²/GJ; at a fixed shape d/dG ∫GJθ'² = ∫Jθ'² = (1/G)∫T²/GJ
            d_shear[seg.section] += strain_energy_integral / seg.shear_modulus_pa / (2.0 * w);
        }
        let d_top = match self.top {
            TopCondition::FreeWithTopDrive => -w * w * mode.node_angle[0].powi(2) / (2.0 * w),
            TopCondition::Clamped => 0.0,
        };
        (d_shear, d_top)
    }
}

/// (∫θ² ds, ∫T²/GJ ds) over one segment for the state (θ0, T0) at its top.
fn segment_integrals(seg: &Segment, omega: f64, th0: f64, t0: f64) -> (f64, f64) {
    let l = seg.length_m;
    if omega == 0.0 {
        return (th0 * th0 * l, 0.0);
    }
    let beta = omega / seg.wave_speed_m_s;
    let k = seg.stiffness_n_m2 * beta;
    // θ = a cos βs + b sin βs, a = θ0, b = T0/k; T = k(−a sin βs + b cos βs)
    let (a, b) = (th0, t0 / k);
    let s2 = (2.0 * beta * l).sin() / (4.0 * beta);
    let c2 = (1.0 - (2.0 * beta * l).cos()) / (2.0 * beta);
    let int_cos2 = 0.5 * l + s2;
    let int_sin2 = 0.5 * l - s2;
    let theta2 = a * a * int_cos2 + b * b * int_sin2 + a * b * c2;
    let strain = k * k * (a * a * int_sin2 + b * b * int_cos2 - a * b * c2) / seg.stiffness_n_m2;
    (theta2, strain)
}

impl CountedEigenproblem for ExactString {
    fn count_below(&self, omega: f64) -> usize {
        ExactString::count_below(self, omega)
    }
    fn residual(&self, omega: f64) -> f64 {
        self.boundary_residual(omega)
    }
}
