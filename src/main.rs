//! The `drillprobe` command line.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use drillprobe::study::{collect_study_files, runner, Study};

#[derive(Parser)]
#[command(
    name = "drillprobe",
    version,
    about = "Torsional drill-string dynamics and its inverse problems"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run studies (files or folders of *.toml); each run gets a new folder.
    ///
    /// Example: drillprobe run studies/
    Run {
        /// Study files or folders.
        #[arg(required = true)]
        studies: Vec<PathBuf>,
        /// Root folder for run folders (`<out>/<study>/<UTC stamp>-<id>/`).
        #[arg(long, default_value = "runs")]
        out: PathBuf,
    },
    /// Run every shipped study and regenerate the paper's figures and tables under `paper/`.
    ///
    /// Example: drillprobe paper --quick
    Paper {
        /// Output folder (figures/ and tables/ are written below it).
        #[arg(long, default_value = "paper")]
        out: PathBuf,
        /// Root folder for the run folders.
        #[arg(long, default_value = "runs")]
        runs: PathBuf,
        /// Only the figure studies, without the slow contact localization.
        #[arg(long)]
        quick: bool,
    },
    /// Validate studies without running them.
    ///
    /// Example: drillprobe check studies/table3_natural_frequencies.toml
    Check {
        /// Study files or folders.
        #[arg(required = true)]
        studies: Vec<PathBuf>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let code = match cli.command {
        Command::Check { studies } => check(&studies),
        Command::Run { studies, out } => run(&studies, &out),
        Command::Paper { out, runs, quick } => paper(out, runs, quick),
    };
    ExitCode::from(code as u8)
}

fn load_all(args: &[PathBuf]) -> Result<Vec<Study>, i32> {
    let files = collect_study_files(args).map_err(|e| {
        eprintln!("error: {e}");
        2
    })?;
    let mut studies = Vec::new();
    let mut bad = false;
    for f in files {
        match Study::load(&f) {
            Ok(s) => studies.push(s),
            Err(e) => {
                eprintln!("error: {e}");
                bad = true;
            }
        }
    }
    if bad {
        Err(2)
    } else {
        Ok(studies)
    }
}

fn check(args: &[PathBuf]) -> i32 {
    match load_all(args) {
        Ok(studies) => {
            for s in &studies {
                println!(
                    "ok: {} ({})",
                    s.path.display(),
                    drillprobe::study::kind_name(s.kind())
                );
            }
            0
        }
        Err(code) => code,
    }
}

fn run(args: &[PathBuf], out: &std::path::Path) -> i32 {
    let studies = match load_all(args) {
        Ok(s) => s,
        Err(code) => return code,
    };
    let mut code = 0;
    for s in &studies {
        match runner::run(s, out) {
            Ok(outcome) => {
                match &outcome.error {
                    None => println!(
                        "{:?}: {} -> {}",
                        outcome.status,
                        s.name,
                        outcome.folder.display()
                    ),
                    Some(e) => eprintln!("failed: {} -> {}: {e}", s.name, outcome.folder.display()),
                }
                code = code.max(outcome.exit_code);
            }
            Err(e) => {
                eprintln!("error: {}: {e}", s.name);
                code = code.max(e.exit_code());
            }
        }
    }
    code
}

fn paper(out: PathBuf, runs: PathBuf, quick: bool) -> i32 {
    let started = std::time::Instant::now();
    let opts = drillprobe::paper::PaperOptions {
        repo_root: std::env::current_dir().unwrap_or_else(|_| PathBuf::from(".")),
        out_dir: out,
        runs_dir: runs,
        quick,
    };
    match drillprobe::paper::regenerate(&opts) {
        Ok(report) => {
            for (name, folder) in &report.runs {
                println!("run: {name} -> {}", folder.display());
            }
            for f in report.figures.iter().chain(&report.tables) {
                println!("wrote {}", f.display());
            }
            println!(
                "paper regenerated in {:.1} s",
                started.elapsed().as_secs_f64()
            );
            0
        }
        Err(e) => {
            eprintln!("error: {e}");
            e.exit_code()
        }
    }
}
