//! drillprobe's test suite: one binary (see Cargo.toml), one module per concern.

mod architecture;
mod bad_input;
mod cli;
mod common;
mod continuous_analytic;
mod continuous_paper;
mod coupled_bench;
mod estimation;
mod field_string;
mod friction_law;
mod fuzz_inputs;
mod imex;
mod inverse_layer;
mod localization;
mod localization_toy_operator;
mod lumped_chain;
mod lumped_damping;
mod modal_operator;
mod paper_figures;
mod plant_seam;
mod recording_layout;
mod sensitivities;
mod signal_spectra;
mod study_files;
mod study_runs;
mod sweeps;
