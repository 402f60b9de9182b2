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
    /// Studies run as their quick variant (`[quick]` of the study file), with its overrides.
    pub quick_variants: Vec<String>,
    /// Shipped studies no figure or table is drawn from: loaded (validated), not run.
    pub not_run: Vec<String>,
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
    /// The studies run as their quick variant.
    pub(crate) quick: std::collections::BTreeSet<String>,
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

    /// A figure's title, marked where its study ran as its quick variant (the overrides are
    /// in the job's report and the run's manifest).
    pub(crate) fn title(&self, name: &str, title: &str) -> String {
        if self.quick.contains(name) {
            format!("{title} [quick variant]")
        } else {
            title.to_string()
        }
    }
}

/// The bench studies the paper's reproduced figures and tables are drawn from (`--quick`:
/// these only).
const PAPER_STUDIES: &[&str] = &[
    "table3_natural_frequencies",
    "fig2_friction_law",
    "table4_lumped_frequency_fit",
    "table5_damping_fit",
    "fig3_clamp_test",
    "fig4_spectra",
];

/// The studies of the new figures (under `studies/`; `field/…` for the field's): run by the
/// full job, each as its quick variant where its file has one.
const FIGURE_STUDIES: &[&str] = &[
    "contact_localization",
    "localization_monte_carlo",
    "information_limit",
    "several/resolution_limit",
    "design/bench_first_segment",
    "design/well_b_start_up",
    rig_figures::RIG_STUDY,
    "field/well_b_frequencies",
    "field/well_b_depth_sweep",
    "field/well_b_stick_slip",
    "field/well_b_tight_spot_information",
    "field/well_b_tight_spot_localization",
    "field/well_b_tight_spot_monte_carlo",
];

/// The studies of a paper job: those of the reproduced figures and tables, and with the full
/// job those of the new figures.
fn study_names(opts: &PaperOptions) -> Vec<String> {
    let mut names: Vec<String> = PAPER_STUDIES.iter().map(|s| s.to_string()).collect();
    if !opts.quick {
        names.extend(FIGURE_STUDIES.iter().map(|s| s.to_string()));
    }
    names
}

/// The shipped studies (`studies/` and its folders) that no figure or table is drawn from,
/// each loaded so that a bad one stops the job: their names, relative to `studies/`.
fn other_studies(opts: &PaperOptions, names: &[String]) -> Result<Vec<String>, Error> {
    let root = opts.repo_root.join("studies");
    let mut dirs = vec![root.clone()];
    if let Ok(entries) = std::fs::read_dir(&root) {
        let mut sub: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_dir())
            .collect();
        sub.sort();
        dirs.extend(sub);
    }
    let mut others = Vec::new();
    for dir in dirs {
        for f in crate::study::collect_study_files(&[dir])? {
            let Ok(rel) = f.strip_prefix(&root) else {
                continue;
            };
            let name = rel.with_extension("").to_string_lossy().replace('\\', "/");
            if name.starts_with('.') || names.contains(&name) || others.contains(&name) {
                continue;
            }
            match Study::load(&f) {
                Ok(_) => others.push(name),
                // the real rig record is not shipped (data/external/README.md)
                Err(e) if name.starts_with("rig/") && e.to_string().contains("rig.file") => {}
                Err(e) => return Err(e.into()),
            }
        }
    }
    Ok(others)
}

/// Runs the paper's studies and regenerates figures and tables.
pub fn regenerate(opts: &PaperOptions) -> Result<PaperReport, Error> {
    let names = study_names(opts);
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
        quick: Default::default(),
        j2_m: None,
        shaft_length_m: None,
    };
    if !opts.quick {
        f.report.not_run = other_studies(opts, &names)?;
    }
    run_studies(opts, &names, &mut f)?;
    let stage = crate::progress::spinner("paper: the bench's figures");
    bench_figures::draw(&mut f)?;
    crate::progress::stage(&stage, "paper: the field's figures");
    field_figures::draw(&mut f)?;
    crate::progress::stage(&stage, "paper: the design figures");
    design_figures::draw(&mut f)?;
    rig_figures::draw(&mut f)?;
    crate::progress::stage(&stage, "paper: tables");
    let written = tables::write(&f, &tables)?;
    stage.finish_and_clear();
    f.report.tables.extend(written);
    Ok(f.report)
}

/// Studies of a minute or two that the paper job draws from their newest succeeded full run
/// under the runs folder where there is one (listed in the report as reused, the run named in
/// the figure's title), and runs as their quick variant otherwise.
const REUSED: &[&str] = &[
    "several/resolution_limit",
    "design/bench_first_segment",
    "design/well_b_start_up",
];

/// Runs each study (a sweep its quick cases; the information limit is taken from its newest
/// succeeded run) into the runs folder.
fn run_studies(opts: &PaperOptions, names: &[String], f: &mut Figures) -> Result<(), Error> {
    let bar = crate::progress::bar(names.len() as u64, "paper: studies");
    for name in names {
        bar.set_message(format!("paper: {name}"));
        bar.inc(1);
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
                    f.report.reused.push(format!(
                        "{name}: its run {} (a fresh one: `drillprobe run studies/{name}.toml`)",
                        run.display()
                    ));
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
        // the quick variant where the file has one; a sweep runs its quick cases here; the
        // study as written is `drillprobe run <study>`
        let study = match study.quick_variant()? {
            Some(v) => {
                f.report.quick_variants.push(format!(
                    "{name}: {} (as written: `drillprobe run studies/{name}.toml`)",
                    crate::study::quick::describe(&v.quick)
                ));
                f.quick.insert(name.to_string());
                v
            }
            None => study,
        };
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Every study a figure is drawn from is shipped, and the full job's other studies are the
    /// rest of `studies/` (none counted twice).
    #[test]
    fn the_figure_studies_are_shipped_and_the_rest_is_listed_as_not_run() {
        let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
        let opts = PaperOptions {
            repo_root: repo.clone(),
            out_dir: repo.join("paper"),
            runs_dir: repo.join("runs"),
            quick: false,
        };
        let names = study_names(&opts);
        for n in &names {
            assert!(
                repo.join("studies").join(format!("{n}.toml")).is_file(),
                "{n} is not a shipped study"
            );
        }
        let others = other_studies(&opts, &names).unwrap();
        assert!(others.iter().all(|o| !names.contains(o)));
        assert!(others.contains(&"field/well_b_tight_spot_localization_modal".to_string()));
        assert!(others.contains(&"several/two_contacts_monte_carlo".to_string()));
        let mut all = others.clone();
        all.sort();
        all.dedup();
        assert_eq!(all.len(), others.len(), "a study listed twice");
    }
}
