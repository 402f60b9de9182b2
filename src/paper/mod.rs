//! `drillprobe paper`: runs the paper's studies and regenerates its figures (plotters, SVG and
//! PNG with an embedded font) and tables (Markdown, ours beside the printed values) from the run
//! tables — never from a separate simulation. A sink: it reads run folders and writes files.

use std::path::PathBuf;

use crate::error::Error;
use crate::study::{runner, sweep_run, Study};

mod bench_figures;
mod common;
mod design_figures;
mod field_figures;
mod plot;
mod rig_figures;
mod tables;
pub use plot::{line_figure, plot_figure, Curve, Plot};

/// What to regenerate and where.
#[derive(Debug, Clone)]
pub struct PaperOptions {
    /// The repository root (where `studies/` is).
    pub repo_root: PathBuf,
    /// Output folder (`paper/`): `figures/` and `tables/` go below it.
    pub out_dir: PathBuf,
    /// Root of the run folders.
    pub runs_dir: PathBuf,
    /// Only the studies behind the figures and tables, without the slow contact localization
    /// (the full run covers every study in `studies/`).
    pub quick: bool,
}

/// What was written.
#[derive(Debug, Clone, Default)]
pub struct PaperReport {
    /// Figure files (SVG and PNG).
    pub figures: Vec<PathBuf>,
    /// Table files.
    pub tables: Vec<PathBuf>,
    /// The run folder of each study.
    pub runs: Vec<(String, PathBuf)>,
    /// Sweep cases that failed (a sweep's statistics keep them; the paper is still drawn).
    pub failed_cases: Vec<String>,
    /// Studies not run by the paper job, and why.
    pub skipped: Vec<String>,
    /// Studies drawn from an earlier run (which one, and how to make a fresh one).
    pub reused: Vec<String>,
}

/// The runs a paper job draws from, where its figures go, and what it wrote.
pub(crate) struct Figures {
    /// The run folder of each study (by its name under `studies/`).
    pub(crate) run_of: std::collections::BTreeMap<String, PathBuf>,
    /// The runs folder (for the newest complete sweeps).
    pub(crate) runs_dir: PathBuf,
    /// The figures folder.
    pub(crate) dir: PathBuf,
    /// What was written.
    pub(crate) report: PaperReport,
    /// J2's position on the bench [m], where a bench study gave it.
    pub(crate) j2_m: Option<f64>,
    /// The bench's shaft length [m], where a bench study gave it.
    pub(crate) shaft_length_m: Option<f64>,
}

impl Figures {
    /// The run of a study the figure needs (an error if it did not run).
    pub(crate) fn run(&self, name: &str) -> Result<PathBuf, Error> {
        self.run_of
            .get(name)
            .cloned()
            .ok_or_else(|| Error::Run(format!("the paper job has no run of {name}")))
    }
}

/// The studies of a paper job: the figure studies, and with the full job every shipped study
/// (the bench's, then the field's as `field/<stem>`).
fn study_names(opts: &PaperOptions) -> Result<Vec<String>, Error> {
    let mut names: Vec<String> = [
        "table3_natural_frequencies",
        "fig2_friction_law",
        "table4_lumped_frequency_fit",
        "table5_damping_fit",
        "fig3_clamp_test",
        "fig4_spectra",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    if opts.quick {
        return Ok(names);
    }
    for f in crate::study::collect_study_files(&[opts.repo_root.join("studies")])? {
        let stem = f
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        if !stem.starts_with('.') && !names.contains(&stem) {
            names.push(stem);
        }
    }
    // the resolution limit of two contacts and the experiment designs (their figures); the
    // several-contact and design Monte Carlo sweeps are run by `drillprobe run studies/several`
    // and `drillprobe run studies/design`
    names.extend(REUSED.iter().map(|s| s.to_string()));
    // the real rig record: run when its record is present, listed as skipped otherwise
    names.push(rig_figures::RIG_STUDY.to_string());
    for f in crate::study::collect_study_files(&[opts.repo_root.join("studies").join("field")])? {
        if let Some(stem) = f.file_stem() {
            names.push(format!("field/{}", stem.to_string_lossy()));
        }
    }
    Ok(names)
}

/// Runs the paper's studies and regenerates figures and tables.
pub fn regenerate(opts: &PaperOptions) -> Result<PaperReport, Error> {
    let names = study_names(opts)?;
    let figures = opts.out_dir.join("figures");
    let tables = opts.out_dir.join("tables");
    for d in [&figures, &tables] {
        std::fs::create_dir_all(d).map_err(|e| Error::Run(format!("{}: {e}", d.display())))?;
    }
    let mut f = Figures {
        run_of: Default::default(),
        runs_dir: opts.runs_dir.clone(),
        dir: figures,
        report: PaperReport::default(),
        j2_m: None,
        shaft_length_m: None,
    };
    run_studies(opts, &names, &mut f)?;
    bench_figures::draw(&mut f)?;
    field_figures::draw(&mut f)?;
    design_figures::draw(&mut f)?;
    rig_figures::draw(&mut f)?;
    let written = tables::write(&f, &tables)?;
    f.report.tables.extend(written);
    Ok(f.report)
}

/// Studies of a minute or two that the paper job draws from their newest succeeded run under
/// the runs folder where there is one (listed in the report as reused, the run named in the
/// figure's title), and runs otherwise.
const REUSED: &[&str] = &[
    "several/resolution_limit",
    "design/bench_first_segment",
    "design/well_b_start_up",
];

/// Runs each study (a sweep its quick cases; the information limit is taken from its newest
/// succeeded run) into the runs folder.
fn run_studies(opts: &PaperOptions, names: &[String], f: &mut Figures) -> Result<(), Error> {
    for name in names {
        let path = opts.repo_root.join("studies").join(format!("{name}.toml"));
        let study = match Study::load(&path) {
            // a record drillprobe may not ship (data/external/README.md says where to get it)
            Err(e) if name == rig_figures::RIG_STUDY && e.to_string().contains("rig.file") => {
                f.report.skipped.push(format!(
                    "{name}: its record is not present ({e}); see data/external/README.md"
                ));
                continue;
            }
            other => other?,
        };
        if name == "localization_monte_carlo"
            || name == "information_limit"
            || name == "contact_localization"
        {
            f.j2_m = Some(study.bench()?.rotor2_position_m);
            f.shaft_length_m = Some(study.bench()?.shaft_length_m);
        }
        // the information limit (one sensitivity solve of the 80-node truth per position and
        // level: several minutes on 2 cores) is drawn from its newest
        // succeeded run under the runs folder (`drillprobe run studies/information_limit.toml`),
        // never run here
        if name == "information_limit" {
            match common::newest_succeeded_run(&opts.runs_dir, name) {
                Some(run) => {
                    f.run_of.insert(name.to_string(), run.clone());
                    f.report.runs.push((name.to_string(), run));
                }
                None => f.report.skipped.push(format!(
                    "{name}: no succeeded run under {}; its figure needs `drillprobe run studies/{name}.toml` first (more than 15 min on 2 cores)",
                    opts.runs_dir.display()
                )),
            }
            continue;
        }
        if REUSED.contains(&name.as_str()) {
            if let Some(run) = common::newest_succeeded_run(&opts.runs_dir, &study.name) {
                f.report.reused.push(format!(
                    "{name}: its run {} (a fresh one: `drillprobe run studies/{name}.toml`)",
                    run.display()
                ));
                f.run_of.insert(name.to_string(), run.clone());
                f.report.runs.push((name.to_string(), run));
                continue;
            }
        }
        // a sweep runs its quick cases here; the full sweep is `drillprobe run <study>`
        let is_sweep = study.sweep().is_some();
        let outcome = match study.sweep() {
            Some(_) => sweep_run::run_sweep(
                &study,
                &opts.runs_dir,
                sweep_run::SweepOptions {
                    shard: None,
                    quick: true,
                },
            )?,
            None => runner::run(&study, &opts.runs_dir)?,
        };
        if let Some(e) = outcome.error {
            if !is_sweep {
                return Err(Error::Run(format!("{name}: {e}")));
            }
            // a sweep's failed cases are results of the sweep (status and numbers in its
            // `cases` table), not a reason to stop drawing the paper
            f.report.failed_cases.push(format!("{name}: {e}"));
        }
        f.run_of.insert(name.to_string(), outcome.folder.clone());
        f.report.runs.push((name.to_string(), outcome.folder));
    }
    Ok(())
}
