//! # drillprobe
//!
//! Torsional drill-string dynamics and its inverse problems, built on the double torsional
//! pendulum bench of the paper in `shared/paper/` (with the corrections of `ERRATA.md`).
//!
//! ## Module tour
//! The layers, from the physics up; each uses only the ones above it.
//!
//! - [`error`]: bad input ([`InputError`], [`ModelError`]: exit code 2) and numerical failures
//!   ([`NumericalError`]: exit code 1); an optimizer that does not converge is a status.
//! - [`bench`]: the physical parameter set (SI, unit in every name) from `data/bench/*.toml`,
//!   with sources, flagged assumptions, variants and overrides. [`input`]: TOML with positions.
//! - [`friction`]: the Ψ2 law (Eq. 4–7) and friction torques.
//! - [`continuous`]: the wave-equation model (Eq. 13–25): complete, pole-free root finding,
//!   M-orthonormal modes ([`continuous::modes`]), modal matrices, eigenvalue sensitivities, and
//!   the concentrated torques that act on the modal model ([`continuous::modal`]).
//! - [`drillstring`]: field-scale strings (issue 16): sections and survey from
//!   `data/strings/*.toml`, exact frequencies by transfer matrices (Wittrick–Williams count),
//!   the FE chain and the modal operator on the exact modes, the PI top drive, wall friction
//!   and stick-slip.
//! - [`lumped`]: the N-DOF chain (Eq. 8–12), the frequency fit (Table 4) and damping fits
//!   (Table 5).
//! - [`coupled`]: the electromechanical bench (Eq. 1–3, SI) on either structure
//!   ([`coupled::structure`]: lumped chain or modal model) with voltage programs, the clamp,
//!   site torques and rubbing contacts, the energy ledger, the dimensionless form and the
//!   parameter derivatives ∂f/∂p.
//! - [`numerics`]: the numerical pieces every solver shares, each written once: Gram matrices,
//!   the symmetric pseudo-inverse and the truncated-SVD solve ([`numerics::linalg`], faer),
//!   convex QPs with their status checked ([`numerics::qp`], clarabel), and the minimum-norm
//!   Levenberg–Marquardt solver with a typed exit ([`numerics::lm`], an argmin `Solver`).
//! - [`forward`]: the forward-operator traits the inverse layer sees
//!   ([`forward::ForwardOperator`]: parameters, predicted channels, predictions with
//!   sensitivities; [`forward::ContactOperator`]: rubbing contacts as parameters), their
//!   implementation for the coupled bench ([`forward::bench::BenchOperator`], with its convex
//!   equation-error start), and operators built from a declarative choice ([`forward::build`]).
//! - [`measurement`]: motor-side measurement files (CSV/Parquet, polars) and the weighted data a
//!   misfit compares with ([`measurement::MeasuredData`]). [`synthetic`]: data from a finer
//!   truth model and seeded sensor noise (no inverse crime).
//! - [`inverse`]: the estimators as library functions, generic over the operator traits —
//!   [`inverse::estimate`] (inverse problem I) and [`inverse::localize`] (inverse problem II),
//!   on the output-error problem ([`inverse::problem`]), the fit with its [`inverse::FitStatus`]
//!   ([`inverse::fit`]) and the intervals ([`inverse::uncertainty`]); typed reports, no I/O.
//! - [`signal`]: spectra (rustfft), windows, peaks.
//! - [`study`]: study files as a typed spec per kind ([`study::spec`]), one module per kind
//!   turning a spec into library inputs and a report into tables ([`study::kinds`]), the runner
//!   (run folder, manifest) and sweeps.
//! - [`record`]: sinks — run folder + manifest, polars tables (Parquet + CSV), rerun recording.
//! - [`paper`]: regenerates the paper's figures (plotters) and tables from run tables.
//! - [`reference`]: the paper's printed tables with their tolerances. [`progress`]: bars.
//!
//! Physics, numerics, forward and inverse modules write no files and print nothing.

//! ## Paper symbols and code names
//! | paper | meaning | code |
//! |---|---|---|
//! | l, d, ρ, G | shaft length, diameter, density, shear modulus | `shaft_length_m`, `shaft_diameter_m`, `density_kg_m3`, `shear_modulus_pa` |
//! | J = πd⁴/32 | polar moment (ERRATA 1) | `Bench::polar_moment_m4` |
//! | c_p = √(G/ρ), T = l/c_p | wave speed, time scale | `wave_speed_m_s`, `time_scale_s` |
//! | l_1, x̄1 = l_1/l | position of J_2 | `rotor2_position_m`, `rotor2_relative_position` |
//! | J_1, J_2 | rotor inertias | `rotor1_inertia_kg_m2`, `rotor2_inertia_kg_m2` |
//! | J_m, C_m, n_R | motor inertia, damping, gear ratio | `drive_rotor_inertia_kg_m2`, `motor_damping_n_m_s_per_rad`, `gear_ratio` |
//! | L, R, k_t, k_e | armature inductance, resistance, torque and back-EMF constants | `armature_inductance_h`, `armature_resistance_ohm`, `torque_constant_n_m_per_a`, `back_emf_constant_v_s_per_rad` |
//! | D | distributed damping | `distributed_damping_n_s` |
//! | α_s, λ_s, ω_0, η_1, B | friction law | `alpha_s`, `lambda_s`, `speed_scale_rad_s`, `Psi2::eta1`, `Psi2::b` |
//! | T_S0,1, T_S0,2, T_S0,3 | bearing friction peaks (J_1, J_2, drive) | `rotor1_friction_n_m`, `rotor2_friction_n_m`, `drive_friction_n_m` |
//! | γ_i = I_i/(ρJl) | dimensionless inertia | `ContinuousModel::node_gammas` |
//! | λ_j, ω_j = λ_j/T | natural frequencies | `Spectrum::lambdas`, `ContinuousModel::omega_rad_s` |
//! | θ̄_j(x*) | M-normalised mode (Eq. 22) | `ModeSet::value` (SI: `ModeSet::value_si`) |
//! | d_ij, K_c* | modal damping and stiffness (Eq. 23–24) | `ModeSet::damping_dimensionless`, `ModeSet::stiffness_dimensionless` |
//! | c_i | lumped segment dampers | `Structure::Chain::dampers_n_m_s` |
//! | θ_1, θ̇_1 = ω_1 | drive angle and speed (gearbox output) | `CoupledBench::drive`, `drive_speed_rad_s` |
//! | i_A, v_A | armature current and voltage | `current_a`, `voltage_v`, `VoltageProgram` |
//! | t_r, K_clamp | clamp start, clamp law (ERRATA 10) | `Clamp::start_s`, `ClampMode` |
//! | α*, β*, σ*, C*, K* | dimensionless coefficients (Eq. 8–12, ERRATA 6) | `DimensionlessLumpedBench::{alpha_1, beta_1, sigma, segment_damping, segment_stiffness}` |
//!
//! Field strings (issue 16, Aarsnes & Shor 2018):
//!
//! | symbol | meaning | code |
//! |---|---|---|
//! | MD, L_s, OD, ID | measured depth, section length and diameters | `DrillString::measured_depth_m`, `Section::{length_m, outer_diameter_m, inner_diameter_m}` |
//! | J = π(OD⁴ − ID⁴)/32, GJ, ρJ | polar moment, stiffness, inertia per metre | `Section::{polar_moment_m4, torsional_stiffness_n_m2, inertia_per_length_kg_m}` |
//! | I_TD, k_p, k_i, τ_max, Ω_set | top drive and its PI controller | `TopDrive::{inertia_kg_m2, proportional_gain_n_m_s_per_rad, integral_gain_n_m_per_rad, torque_limit_n_m, setpoint_rad_s}` |
//! | μ_s, μ_d/μ_s, ω_th | wall friction (static, ratio, threshold) | `CoulombStribeck::{static_coefficient, dynamic_ratio, threshold_speed_rad_s}` |
//! | N' | wall normal force per metre | `DrillString::normal_force_per_length_n_m` |
//! | τ, ω_0, ω_bit | surface torque, surface speed, bit speed | `StringTrajectory::{surface_torque_n_m, surface_speed_rad_s, bit_speed_rad_s}` |

pub mod bench;
pub mod continuous;
pub mod coupled;
pub mod drillstring;
pub mod error;
pub mod forward;
pub mod friction;
pub mod input;
pub mod inverse;
pub mod lumped;
pub mod measurement;
pub mod numerics;
pub mod paper;
pub mod progress;
pub mod record;
pub mod reference;
pub mod signal;
pub mod study;
pub mod synthetic;

pub use error::{Error, InputError, ModelError, NumericalError};
