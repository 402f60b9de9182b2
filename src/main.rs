//! The `drillprobe` command line.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{ArgAction, Parser, Subcommand};
use drillprobe::study::{collect_study_files, runner, sweep_merge, sweep_run, Study};

#[derive(Parser)]
#[command(
    name = "drillprobe",
    version = env!("DRILLPROBE_VERSION"),
    about = "Torsional drill-string dynamics and its inverse problems",
    after_help = "Examples:\n  drillprobe list\n  drillprobe run studies/contact_localization.toml\n  drillprobe run studies/localization_monte_carlo.toml --quick --shard 1/4\n  drillprobe merge runs/localization_monte_carlo/*\n  drillprobe view runs/contact_localization/<run>\n  drillprobe paper"
)]
struct Cli {
    /// More log output on stderr (-v: each run and its work counters, -vv: stages).
    #[arg(short, long, action = ArgAction::Count, global = true)]
    verbose: u8,
    /// No progress bars (they are also off when stderr is not a terminal).
    #[arg(short, long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run studies (files or folders of *.toml); each run gets a new folder.
    ///
    /// A study with a [sweep] runs its cases in parallel into one sweep folder.
    /// Exit codes: 0 ok, 1 a run failed numerically (recorded in its manifest), 2 bad input.
    #[command(
        after_help = "Examples:\n  drillprobe run studies/\n  drillprobe run studies/fig3_clamp_test.toml --out /tmp/runs\n  drillprobe run studies/localization_monte_carlo.toml --shard 2/8"
    )]
    Run {
        /// Study files or folders.
        #[arg(required = true)]
        studies: Vec<PathBuf>,
        /// Root folder for run folders (`<out>/<study>/<UTC stamp>-<id>/`).
        #[arg(long, default_value = "runs")]
        out: PathBuf,
        /// Sweeps only: run the K-th of N slices of the cases (for Slurm arrays, Kubernetes
        /// Jobs, GNU parallel); join the slices with `drillprobe merge`.
        #[arg(long, value_name = "K/N")]
        shard: Option<String>,
        /// The study's `[quick]` variant where it has one, and a sweep's first `quick_cases`
        /// cases.
        #[arg(long)]
        quick: bool,
    },
    /// Run every shipped study and regenerate the paper's figures and tables under `paper/`.
    #[command(
        after_help = "Examples:\n  drillprobe paper\n  drillprobe paper --quick --out /tmp/paper"
    )]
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
    #[command(after_help = "Example:\n  drillprobe check studies/")]
    Check {
        /// Study files or folders.
        #[arg(required = true)]
        studies: Vec<PathBuf>,
    },
    /// List the shipped studies and what each reproduces.
    #[command(after_help = "Example:\n  drillprobe list --studies studies")]
    List {
        /// Folder of study files.
        #[arg(long, default_value = "studies")]
        studies: PathBuf,
    },
    /// Open a run's recording in the rerun viewer (or say how to install it).
    #[command(
        after_help = "Example:\n  drillprobe view runs/fig3_clamp_test/20261213T170815Z-f8ebb39c"
    )]
    View {
        /// A run folder (or its recording.rrd).
        run: PathBuf,
    },
    /// Join the shard outputs of one sweep into the tables a single run would give.
    #[command(
        after_help = "Example:\n  drillprobe merge runs/localization_monte_carlo/2026*  --out runs"
    )]
    Merge {
        /// The shard run folders.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
        /// Root folder for the merged run folder.
        #[arg(long, default_value = "runs")]
        out: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // log lines on stderr (env_logger), drillprobe's own at the level chosen with -v
    env_logger::Builder::new()
        .filter_level(log::LevelFilter::Off)
        .filter_module(
            "drillprobe",
            match cli.verbose {
                0 => log::LevelFilter::Warn,
                1 => log::LevelFilter::Info,
                2 => log::LevelFilter::Debug,
                _ => log::LevelFilter::Trace,
            },
        )
        .format(|buf, record| {
            use std::io::Write;
            let level = record.level().as_str().to_lowercase();
            writeln!(buf, "[{level}] {}", record.args())
        })
        .init();
    drillprobe::progress::set_quiet(cli.quiet);
    drillprobe::numerics::sequential_kernels();
    watch_for_interrupt();
    let code = match cli.command {
        Command::Check { studies } => check(&studies),
        Command::Run {
            studies,
            out,
            shard,
            quick,
        } => run(&studies, &out, shard.as_deref(), quick),
        Command::Paper { out, runs, quick } => paper(out, runs, quick),
        Command::List { studies } => list(&studies),
        Command::View { run } => view(&run),
        Command::Merge { shards, out } => merge(&shards, &out),
    };
    ExitCode::from(code as u8)
}

/// Ctrl-C, or a scheduler stopping the task (Slurm's `scancel` and time limit, Kubernetes'
/// pod deletion: SIGTERM): a thread waiting on SIGINT and SIGTERM (signal-hook) marks the
/// manifests of the runs in progress as interrupted (what they wrote stays) and exits with
/// 128 + the signal (130, 143).
fn watch_for_interrupt() {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM]) else {
        log::warn!("cannot watch for Ctrl-C: interrupted runs will keep the status `running`");
        return;
    };
    std::thread::spawn(move || {
        if let Some(signal) = signals.forever().next() {
            for f in runner::mark_runs_interrupted() {
                eprintln!("interrupted: {} (manifest marked)", f.display());
            }
            std::process::exit(128 + signal);
        }
    });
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
                println!("ok: {} ({})", s.path.display(), s.kind().name());
            }
            0
        }
        Err(code) => code,
    }
}

fn run(args: &[PathBuf], out: &Path, shard: Option<&str>, quick: bool) -> i32 {
    let shard = match shard.map(drillprobe::study::sweep::parse_shard).transpose() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: --shard {e}");
            return 2;
        }
    };
    let mut studies = match load_all(args) {
        Ok(s) => s,
        Err(code) => return code,
    };
    if quick {
        for s in studies.iter_mut() {
            match s.quick_variant() {
                Ok(Some(v)) => *s = v,
                Ok(None) => {}
                Err(e) => {
                    eprintln!("error: {e}");
                    return 2;
                }
            }
        }
    }
    if shard.is_some() && studies.iter().all(|s| s.sweep().is_none()) {
        eprintln!("error: --shard needs a study with a [sweep]");
        return 2;
    }
    let bar = drillprobe::progress::bar(studies.len() as u64, "studies");
    let mut code = 0;
    for s in &studies {
        bar.set_message(s.name.clone());
        let result = match s.sweep() {
            Some(_) => sweep_run::run_sweep(s, out, sweep_run::SweepOptions { shard, quick }),
            None => runner::run(s, out),
        };
        match result {
            Ok(outcome) => {
                bar.suspend(|| {
                    match &outcome.error {
                        None => println!(
                            "{:?}: {} -> {}",
                            outcome.status,
                            s.name,
                            outcome.folder.display()
                        ),
                        Some(e) => {
                            eprintln!("failed: {} -> {}: {e}", s.name, outcome.folder.display())
                        }
                    }
                    print_counters(&outcome.folder);
                });
                code = code.max(outcome.exit_code);
            }
            Err(e) => {
                bar.suspend(|| eprintln!("error: {}: {e}", s.name));
                code = code.max(e.exit_code());
            }
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    code
}

/// The manifest's work counters, one line.
fn print_counters(folder: &Path) {
    let Ok(text) = std::fs::read_to_string(folder.join("manifest.toml")) else {
        return;
    };
    let Ok(doc) = text.parse::<toml::Table>() else {
        return;
    };
    let mut parts: Vec<String> = Vec::new();
    if let Some(t) = doc.get("wall_time_s").and_then(|v| v.as_float()) {
        parts.push(format!("wall time {t:.2} s"));
    }
    if let Some(c) = doc.get("counters").and_then(|v| v.as_table()) {
        parts.extend(c.iter().map(|(k, v)| format!("{k} {v}")));
    }
    if !parts.is_empty() {
        println!("  work: {}", parts.join(", "));
    }
}

fn list(dir: &Path) -> i32 {
    let files = match collect_study_files(&[dir.to_path_buf()]) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: {e}");
            return 2;
        }
    };
    let mut code = 0;
    for f in files {
        match Study::load(&f) {
            Ok(s) => {
                let sweep = s
                    .sweep()
                    .map(|sw| format!(" [sweep: {} cases]", sw.n_cases()))
                    .unwrap_or_default();
                println!(
                    "{:<44} {:<22} {}{sweep}",
                    f.display(),
                    s.kind().name(),
                    s.description()
                );
            }
            Err(e) => {
                eprintln!("invalid: {e}");
                code = 2;
            }
        }
    }
    code
}

fn view(run: &Path) -> i32 {
    let rrd = if run.is_dir() {
        run.join("recording.rrd")
    } else {
        run.to_path_buf()
    };
    if !rrd.is_file() {
        eprintln!("error: {}: no recording.rrd here", run.display());
        return 2;
    }
    let version = drillprobe::record::recording::RERUN_VERSION;
    let viewer = std::env::var_os("RERUN_CLI")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("rerun"));
    match std::process::Command::new(&viewer).arg(&rrd).status() {
        Ok(status) if status.success() => 0,
        Ok(status) => {
            eprintln!("the rerun viewer exited with {status}");
            1
        }
        Err(_) => {
            eprintln!(
                "the rerun viewer ({}) is not installed. The recording was written by rerun {version}; install the matching viewer with\n  pip install rerun-sdk=={version}\nor\n  cargo install rerun-cli --version ={version} --locked\nthen run `rerun {}` (or set RERUN_CLI to the viewer's path).",
                viewer.display(),
                rrd.display()
            );
            1
        }
    }
}

fn merge(shards: &[PathBuf], out: &Path) -> i32 {
    match sweep_merge::merge_shards(shards, out) {
        Ok(folder) => {
            println!("merged {} shards -> {}", shards.len(), folder.display());
            print_counters(&folder);
            0
        }
        Err(e) => {
            eprintln!("error: {e}");
            e.exit_code()
        }
    }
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
            for c in &report.failed_cases {
                eprintln!("sweep with failed cases (kept in its tables): {c}");
            }
            for c in &report.reused {
                eprintln!("reused: {c}");
            }
            for c in &report.quick_variants {
                eprintln!("quick variant: {c}");
            }
            if !report.not_run.is_empty() {
                eprintln!(
                    "not run (no figure or table is drawn from them; loaded and valid): {}; `drillprobe run studies/ studies/field/` runs them",
                    report.not_run.join(", ")
                );
            }
            for c in &report.skipped {
                eprintln!("not drawn: {c}");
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
