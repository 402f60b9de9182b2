//! # drillprobe
//!
//! Torsional drill-string dynamics and its inverse problems, built on the double torsional
//! pendulum bench of the paper in `shared/paper/` (with the corrections of `ERRATA.md`) and on
//! field drill strings.
//!
//! ## Module tour
//! The layers, from the physics up; each uses only the ones above it (no import circle between
//! source files: `tests/it/architecture.rs`).
//!
//! - [`error`]: bad input ([`InputError`], [`ModelError`]: exit code 2) and numerical failures
//!   ([`NumericalError`]: exit code 1); an optimizer that does not converge is a status.
//! - [`bench`]: the physical parameter set (SI, unit in every name) from `data/bench/*.toml`,
//!   with sources, flagged assumptions, variants and overrides. [`input`]: TOML with positions.
//! - [`friction`]: the Ψ2 law (Eq. 4–7) and friction torques.
//! - [`numerics`]: the numerical pieces every solver shares, each written once: the ODE phase
//!   driver and integrators with sensitivities ([`numerics::ode`], diffsol), the IMEX method of
//!   the field strings ([`numerics::imex`]), the banded LU of the BDF ([`numerics::banded_lu`]),
//!   the complete count-based root search ([`numerics::roots`]), the chain eigen-solve
//!   ([`numerics::chain`], faer), Gram matrices and pseudo-inverses ([`numerics::linalg`]),
//!   convex QPs with their status checked ([`numerics::qp`], clarabel), and the minimum-norm
//!   Levenberg–Marquardt solver with a typed exit ([`numerics::lm`], an argmin `Solver`).
//! - [`continuous`]: the wave-equation model (Eq. 13–25): pole-free root finding,
//!   M-orthonormal modes ([`continuous::modes`]), modal matrices, eigenvalue sensitivities, and
//!   the concentrated torques that act on the modal model ([`continuous::modal`]).
//! - [`lumped`]: the N-DOF chain (Eq. 8–12), the frequency fit (Table 4) and damping fits
//!   (Table 5).
//! - [`coupled`]: the electromechanical bench (Eq. 1–3, SI) on either structure
//!   ([`coupled::structure`]: lumped chain or modal model) with voltage programs, the clamp,
//!   site torques and rubbing contacts ([`coupled::contact_chain`]), the bench's protocol
//!   ([`coupled::experiment`]), the energy ledger, the dimensionless form and ∂f/∂p.
//! - [`drillstring`]: field strings: sections and survey from `data/strings/*.toml`, exact
//!   frequencies by transfer matrices, the FE chain and the modal operator on the exact modes,
//!   the PI top drive ([`drillstring::setpoint`], [`drillstring::surface_loop`]), wall friction,
//!   tight spots and the start-up with its sensitivities ([`drillstring::dynamics`]).
//! - [`forward`]: the forward-operator traits the inverse layer sees
//!   ([`forward::ForwardOperator`]: parameters, predicted channels, predictions with
//!   sensitivities; [`forward::ContactOperator`]: rubbing contacts as parameters), their two
//!   implementations ([`forward::bench::BenchOperator`] with its convex equation-error start,
//!   [`forward::string::StringOperator`]), and operators built from a declarative choice
//!   ([`forward::build`]).
//! - [`measurement`]: records (CSV/Parquet, polars) and the weighted data a misfit compares
//!   with ([`measurement::MeasuredData`]). [`synthetic`]: data from a finer truth model and
//!   seeded sensor noise (no inverse crime).
//! - [`inverse`]: the estimators as library functions, generic over the operator traits:
//!   [`inverse::estimate`] (inverse problem I), [`inverse::localize`] (inverse problem II, a run
//!   state with one module per stage in [`inverse::localization`]) and the Cramér–Rao bound
//!   ([`inverse::information`]), on the output-error problem ([`inverse::problem`]), the fit
//!   with its [`inverse::FitStatus`] ([`inverse::fit`]) and the intervals
//!   ([`inverse::uncertainty`]); typed reports, no I/O.
//! - [`signal`]: spectra (rustfft), windows, peaks.
//! - [`study`]: study files as typed specs ([`study::spec`]), the plant seam
//!   ([`study::plant`]: the bench and the string behind one trait, so that every inverse task is
//!   written once), one module per kind turning a spec into library inputs and a report into
//!   tables ([`study::kinds`]), the runner (run folder, manifest) and sweeps.
//! - [`record`]: sinks: run folder + manifest, polars tables (Parquet + CSV), rerun recording.
//! - [`paper`]: regenerates the paper's figures (plotters) and tables from run tables.
//! - [`reference`]: the paper's printed tables with their tolerances. [`progress`]: bars.
//!
//! Physics, numerics, forward and inverse modules write no files and print nothing.
//!
#![doc = include_str!("../docs/symbols.md")]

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
pub mod mat_record;
pub mod measurement;
pub mod numerics;
pub mod paper;
pub mod progress;
pub mod record;
pub mod reference;
pub mod rig;
pub mod signal;
pub mod study;
pub mod synthetic;

pub use error::{Error, InputError, ModelError, NumericalError};
