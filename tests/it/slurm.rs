//! Sweeps on a real Slurm (`scripts/slurm`): a one-node cluster on this machine
//! (`scripts/slurm/local-cluster.sh`: munged, slurmctld, slurmd on localhost), a 4-task job
//! array of a Monte Carlo sweep with its dependent merge job, one task killed while it runs,
//! the merge refusing the set and naming that shard, the task rerun by its index alone, and the
//! merged tables equal byte for byte to the single-machine run's. Where the scheduler is not
//! installed or does not start, the test prints why and returns without checking anything
//! (`.ci/run` installs Debian's `slurm-wlm` and `munge` where it can).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use crate::common::repo;

/// The cluster, stopped when dropped.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new("bash")
            .arg(repo().join("scripts/slurm/local-cluster.sh"))
            .arg("stop")
            .arg(&self.dir)
            .status();
    }
}

impl Cluster {
    /// A Slurm client command against this cluster.
    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    /// Runs a client command; its stdout.
    fn run(&self, program: &str, args: &[&str]) -> String {
        stdout_of(self.command(program).args(args))
    }

    /// The state of a job (or array task) while the controller knows it (None: ended).
    fn state(&self, job: &str) -> Option<String> {
        let out = self
            .command("squeue")
            .args(["-h", "-j", job, "-o", "%T"])
            .output()
            .ok()?;
        let s = String::from_utf8_lossy(&out.stdout).trim().to_string();
        (!s.is_empty()).then_some(s)
    }

    /// Waits until `job` has left the queue.
    fn wait_gone(&self, job: &str, limit: Duration) {
        let t0 = Instant::now();
        while self.state(job).is_some() {
            assert!(
                t0.elapsed() < limit,
                "job {job} still queued after {limit:?}"
            );
            std::thread::sleep(Duration::from_millis(300));
        }
    }
}

/// Runs `c`, asserts that it succeeded (else its stderr); its stdout, trimmed.
fn stdout_of(c: &mut Command) -> String {
    let out = c.output().unwrap();
    assert!(
        out.status.success(),
        "{c:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

/// Starts the cluster in `dir`, or says why it cannot.
fn start(dir: &Path) -> Result<Cluster, String> {
    let out = Command::new("bash")
        .arg(repo().join("scripts/slurm/local-cluster.sh"))
        .arg("start")
        .arg(dir)
        .env("PORT_BASE", "16917")
        .output()
        .map_err(|e| format!("bash: {e}"))?;
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).trim().to_string());
    }
    Ok(Cluster {
        dir: dir.to_path_buf(),
        conf: dir.join("slurm.conf"),
    })
}

/// Every table file of a run folder: (name, bytes).
fn table_bytes(run: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(run.join("tables"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect()
}

/// The only run folder under `root/study`.
fn only_run(root: &Path, study: &str) -> PathBuf {
    let runs: Vec<PathBuf> = std::fs::read_dir(root.join(study))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(runs.len(), 1, "{runs:?}");
    runs[0].clone()
}

#[test]
fn a_sweep_runs_on_slurm_and_a_killed_task_is_rerun_by_its_index() {
    let work = crate::common::tempdir().unwrap();
    let cluster = match start(&work.path().join("cluster")) {
        Ok(c) => c,
        Err(why) => {
            eprintln!("SKIPPED a_sweep_runs_on_slurm...: the scheduler cannot start here: {why}");
            return;
        }
    };
    // the sweep: the friction law over 4 ranges x 2 random point counts (8 cases, 2 per shard)
    let base = std::fs::read_to_string(repo().join("studies/fig2_friction_law.toml"))
        .unwrap()
        .replace(
            "../data/bench/paper_bench.toml",
            &repo()
                .join("data/bench/paper_bench.toml")
                .display()
                .to_string(),
        );
    let study = work.path().join("friction_sweep.toml");
    std::fs::write(
        &study,
        format!(
            "{base}\n[sweep]\ngrid = {{ \"friction_curve.eta_max\" = [2.0, 3.0, 4.0, 6.0] }}\nrandom = {{ \"friction_curve.points\" = {{ integers = [11, 41] }} }}\ndraws = 2\nseed = 5\n"
        ),
    )
    .unwrap();
    let bin = env!("CARGO_BIN_EXE_drillprobe");
    let single_root = work.path().join("single");
    let st = Command::new(bin)
        .args(["run", "--quiet"])
        .arg(&study)
        .arg("--out")
        .arg(&single_root)
        .status()
        .unwrap();
    assert!(st.success());
    // task 3 hangs on its first attempt (before drillprobe starts) until it is killed
    let wrapper = work.path().join("drillprobe-wrapper.sh");
    let once = work.path().join("task3-hung-once");
    std::fs::write(
        &wrapper,
        format!(
            "#!/usr/bin/env bash\nif [ \"$SLURM_ARRAY_TASK_ID\" = 3 ] && [ ! -e {once} ]; then touch {once}; sleep 600; fi\nexec {bin} \"$@\"\n",
            once = once.display()
        ),
    )
    .unwrap();
    Command::new("chmod")
        .arg("+x")
        .arg(&wrapper)
        .status()
        .unwrap();
    let root = work.path().join("shared");
    let scripts = repo().join("scripts/slurm");
    let ids = stdout_of(
        cluster
            .command("bash")
            .arg(scripts.join("submit.sh"))
            .arg(&study)
            .arg(&root)
            .arg("4")
            .arg("--quiet")
            .env("DRILLPROBE", &wrapper)
            .current_dir(work.path()),
    );
    let words: Vec<&str> = ids.split_whitespace().collect();
    let (array, merge) = (words[1].to_string(), words[3].to_string());
    // kill task 3 while it runs
    let t0 = Instant::now();
    let task3 = format!("{array}_3");
    while !(once.exists() && cluster.state(&task3).as_deref() == Some("RUNNING")) {
        assert!(t0.elapsed() < Duration::from_secs(120), "task 3 never ran");
        std::thread::sleep(Duration::from_millis(200));
    }
    cluster.run("scancel", &[&task3]);
    cluster.wait_gone(&array, Duration::from_secs(180));
    cluster.wait_gone(&merge, Duration::from_secs(120));
    // the merge ran after the array and refused the set, naming the shard
    let log = std::fs::read_to_string(root.join(format!("logs/merge-{merge}.out"))).unwrap();
    assert!(log.contains("3/4") && log.contains("missing"), "{log}");
    assert!(
        !root.join("friction_sweep").exists(),
        "no merged folder yet"
    );
    // task 3 alone, then the merge again
    let sweep = scripts.join("sweep.sbatch");
    stdout_of(
        cluster
            .command("sbatch")
            .args(["--parsable", "--wait", "--array=3"])
            .arg(format!("--output={}/logs/rerun-%A_%a.out", root.display()))
            .arg(&sweep)
            .arg(&study)
            .arg(&root)
            .args(["4", "--quiet"])
            .env("DRILLPROBE", bin),
    );
    let merged = cluster
        .command("sbatch")
        .args(["--wait", "--parsable"])
        .arg(format!(
            "--output={}/logs/merge-again-%j.out",
            root.display()
        ))
        .arg(scripts.join("merge.sbatch"))
        .arg(&root)
        .env("DRILLPROBE", bin)
        .output()
        .unwrap();
    let again = std::fs::read_dir(root.join("logs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().contains("merge-again"))
        .map(|p| std::fs::read_to_string(p).unwrap())
        .unwrap_or_default();
    assert!(merged.status.success(), "{again}");
    let (a, b) = (
        table_bytes(&only_run(&single_root, "friction_sweep")),
        table_bytes(&only_run(&root, "friction_sweep")),
    );
    assert_eq!(
        a.iter().map(|t| &t.0).collect::<Vec<_>>(),
        b.iter().map(|t| &t.0).collect::<Vec<_>>()
    );
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!(x == y, "{name} differs from the single-machine run's");
    }
    eprintln!(
        "slurm: 4-task array with task 3 killed and rerun, merged {} tables byte for byte in {:.1} s",
        a.len(),
        t0.elapsed().as_secs_f64()
    );
}
