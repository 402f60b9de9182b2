//! The command line for daily use: `list`, `view`, `--help` with examples, counters printed at
//! the end of a run, and an interrupted run leaving a manifest that says so.

use std::path::PathBuf;
use std::process::Command;

use crate::common::repo;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_drillprobe"));
    c.current_dir(repo());
    c
}

#[test]
fn list_shows_every_shipped_study_with_what_it_reproduces() {
    let o = bin().arg("list").output().unwrap();
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    for entry in std::fs::read_dir(repo().join("studies")).unwrap().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.ends_with(".toml") && !name.starts_with('.') {
            assert!(text.contains(&name), "{name} not listed:\n{text}");
        }
    }
    assert!(
        text.contains("Table 3") && text.contains("[sweep: 52 cases]"),
        "{text}"
    );
}

#[test]
fn every_command_has_help_with_examples() {
    for cmd in ["run", "paper", "check", "list", "view", "merge"] {
        let o = bin().args([cmd, "--help"]).output().unwrap();
        assert!(o.status.success(), "{cmd}");
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(
            text.contains("Example"),
            "{cmd} --help has no example:\n{text}"
        );
    }
}

#[test]
fn view_without_the_viewer_says_how_to_install_the_matching_version() {
    let out = crate::common::tempdir().unwrap();
    let o = bin()
        .args(["run", "studies/fig2_friction_law.toml", "--quiet", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    assert!(o.status.success());
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("work: wall time"),
        "counters printed: {stdout}"
    );
    let run: PathBuf = std::fs::read_dir(out.path().join("fig2_friction_law"))
        .unwrap()
        .flatten()
        .next()
        .unwrap()
        .path();
    let o = bin()
        .arg("view")
        .arg(&run)
        .env("RERUN_CLI", "/nonexistent/rerun")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("pip install rerun-sdk==0.36.3"), "{err}");
    let o = bin().args(["view", "/nonexistent/run"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn verbose_logging_reports_each_run_with_its_counters() {
    let out = crate::common::tempdir().unwrap();
    let o = bin()
        .args(["-v", "run", "studies/fig2_friction_law.toml", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("[info] fig2_friction_law: running into"),
        "{err}"
    );
    assert!(err.contains("Succeeded in"), "{err}");
}

/// Starts the localization study, waits for its run folder's manifest, sends `signal` (as
/// `kill -<signal>`), checks the exit code `code` and the manifest's `interrupted` status;
/// the manifest's text.
#[cfg(unix)]
fn stop_a_run_with(signal: &str, code: i32) -> String {
    let out = crate::common::tempdir().unwrap();
    let mut child = bin()
        .args([
            "run",
            "studies/contact_localization.toml",
            "--quiet",
            "--out",
        ])
        .arg(out.path())
        .spawn()
        .unwrap();
    // wait until the run folder and its manifest exist, then send the signal
    let dir = out.path().join("contact_localization");
    let t0 = std::time::Instant::now();
    let manifest = loop {
        if let Some(run) = std::fs::read_dir(&dir)
            .ok()
            .and_then(|mut d| d.next())
            .and_then(|e| e.ok())
        {
            let m = run.path().join("manifest.toml");
            if m.is_file() {
                break m;
            }
        }
        assert!(t0.elapsed().as_secs() < 60, "no run folder appeared");
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    std::thread::sleep(std::time::Duration::from_millis(500));
    let st = Command::new("kill")
        .args([format!("-{signal}"), child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(code), "after SIG{signal}");
    let text = std::fs::read_to_string(&manifest).unwrap();
    assert!(text.contains("status = \"interrupted\""), "{text}");
    text
}

#[cfg(unix)]
#[test]
fn an_interrupted_run_leaves_a_manifest_that_says_so() {
    let text = stop_a_run_with("INT", 130);
    assert!(
        text.contains("interrupted (Ctrl-C or a stop signal)"),
        "{text}"
    );
}

#[test]
fn version_names_the_commit_it_was_built_from() {
    let o = bin().arg("--version").output().unwrap();
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    let head = Command::new("git")
        .args(["rev-parse", "HEAD"])
        .current_dir(repo())
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    match head {
        Some(commit) => assert!(
            text.contains(&format!("(commit {commit})")),
            "`{text}` does not name HEAD {commit}"
        ),
        None => assert!(text.contains("(commit unknown)"), "{text}"),
    }
    assert!(
        text.starts_with(&format!("drillprobe {}", env!("CARGO_PKG_VERSION"))),
        "{text}"
    );
}

/// The binary outside the repository (as `cargo install --path .` puts it on PATH): a study
/// named by its absolute path runs from any folder, its data files found beside the study, its
/// run folder under that folder's `runs/`.
#[test]
fn a_study_runs_from_any_folder() {
    let here = crate::common::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_drillprobe"))
        .current_dir(here.path())
        .args(["run", "--quiet"])
        .arg(repo().join("studies/fig2_friction_law.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let runs: Vec<_> = std::fs::read_dir(here.path().join("runs/fig2_friction_law"))
        .unwrap()
        .flatten()
        .collect();
    assert_eq!(runs.len(), 1);
    assert!(runs[0].path().join("tables/friction_law.csv").is_file());
}

/// A stop signal (SIGTERM: Slurm's scancel and time limit, a Kubernetes pod's deletion) leaves
/// the manifest marked `interrupted` and exits 143, as Ctrl-C does with 130.
#[cfg(unix)]
#[test]
fn a_stop_signal_marks_the_run_interrupted() {
    stop_a_run_with("TERM", 143);
}
