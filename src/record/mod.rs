//! Sinks: the run folder and its manifest, polars tables, the rerun recording.
//! The runner owns the folder; physics modules never see it.

pub mod layout;
pub mod recording;
pub mod table;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::SystemTime;

use serde::Serialize;

pub use recording::Recording;
pub use table::{ColumnData, Table};

/// A new, empty folder for one run: `<root>/<study>/<UTC timestamp>-<short id>/`.
/// It is created with `create_dir` (never reused), so a run never overwrites another.
#[derive(Debug, Clone)]
pub struct RunFolder {
    /// The folder.
    pub path: PathBuf,
    /// The short id (also in the manifest).
    pub id: String,
    /// UTC start time, ISO 8601.
    pub started_utc: String,
}

impl RunFolder {
    /// Creates the folder and its `tables/` subfolder.
    pub fn create(root: &Path, study: &str) -> std::io::Result<Self> {
        let parent = root.join(study);
        std::fs::create_dir_all(&parent)?;
        for _ in 0..100 {
            let now = SystemTime::now();
            let id = format!("{:08x}", rand::random::<u32>());
            let stamp = utc_stamp(now, true);
            let path = parent.join(format!("{stamp}-{id}"));
            match std::fs::create_dir(&path) {
                Ok(()) => {
                    std::fs::create_dir(path.join("tables"))?;
                    return Ok(Self {
                        path,
                        id,
                        started_utc: utc_stamp(now, false),
                    });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(e),
            }
        }
        Err(std::io::Error::other(
            "could not find a fresh run folder name",
        ))
    }

    /// `tables/`.
    pub fn tables_dir(&self) -> PathBuf {
        self.path.join("tables")
    }

    /// `recording.rrd`.
    pub fn recording_path(&self) -> PathBuf {
        self.path.join("recording.rrd")
    }

    /// `manifest.toml`.
    pub fn manifest_path(&self) -> PathBuf {
        self.path.join("manifest.toml")
    }
}

/// Status of a run as recorded in the manifest.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Started, not finished (a manifest left like this means the run died).
    Running,
    /// Finished; all outputs written.
    Succeeded,
    /// Finished with a numerical status worth knowing (e.g. a degraded root); outputs written.
    SucceededWithWarnings,
    /// Finished, but the model does not explain the data (χ²/n of a fit above its threshold);
    /// outputs written, intervals widened, `message` says by how much.
    ModelInadequate,
    /// Failed; `error` says why. Outputs written before the failure are kept.
    Failed,
    /// Stopped by the user (Ctrl-C); outputs written before are kept.
    Interrupted,
}

impl RunStatus {
    /// The manifest's name of the status (`succeeded_with_warnings`, `model_inadequate`, …).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Running => "running",
            Self::Succeeded => "succeeded",
            Self::SucceededWithWarnings => "succeeded_with_warnings",
            Self::ModelInadequate => "model_inadequate",
            Self::Failed => "failed",
            Self::Interrupted => "interrupted",
        }
    }
}

/// `manifest.toml`: everything needed to know what a run was and how it ended.
#[derive(Debug, Clone, Serialize)]
pub struct Manifest {
    /// Run id.
    pub run_id: String,
    /// Study name.
    pub study: String,
    /// Study file.
    pub study_file: String,
    /// Status.
    pub status: RunStatus,
    /// Why it failed, or what to look at.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
    /// drillprobe version.
    pub crate_version: String,
    /// git commit of the working tree, if known (with `-dirty` if it had changes).
    pub git_commit: String,
    /// UTC start time.
    pub started_utc: String,
    /// UTC end time.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub finished_utc: Option<String>,
    /// Wall time [s].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_time_s: Option<f64>,
    /// The study file's `[quick]` overrides where this run is its quick variant.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quick_variant: Option<String>,
    /// Work counters (evaluations, iterations, ...).
    pub counters: BTreeMap<String, u64>,
    /// Findings worth knowing that are not problems (e.g. a non-unique fit).
    pub notes: Vec<String>,
    /// Tables written (names).
    pub tables: Vec<String>,
    /// The recording, if written.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording: Option<String>,
    /// The fully resolved study (every default filled in).
    pub resolved_study: toml::Value,
    /// Bench values actually used, with their sources.
    pub bench: toml::Value,
}

impl Manifest {
    /// Writes the manifest (atomically: temp file + rename).
    pub fn write(&self, folder: &RunFolder) -> std::io::Result<()> {
        let text = toml::to_string_pretty(self).map_err(std::io::Error::other)?;
        let tmp = folder.path.join("manifest.toml.tmp");
        std::fs::write(&tmp, text)?;
        std::fs::rename(tmp, folder.manifest_path())
    }
}

/// UTC time as `2026-12-13T11:52:20Z` (RFC 3339, whole seconds), or `20261213T115220Z` for
/// folder names (jiff).
pub fn utc_stamp(t: SystemTime, compact: bool) -> String {
    let ts = jiff::Timestamp::try_from(t).unwrap_or(jiff::Timestamp::UNIX_EPOCH);
    ts.strftime(if compact {
        "%Y%m%dT%H%M%SZ"
    } else {
        "%Y-%m-%dT%H:%M:%SZ"
    })
    .to_string()
}

/// The git commit of the checkout that holds `dir` (the study's folder), `unknown` outside one.
pub fn git_commit(dir: &Path) -> String {
    let head = std::process::Command::new("git")
        .arg("-C")
        .arg(dir)
        .args(["rev-parse", "HEAD"])
        .output();
    match head {
        Ok(o) if o.status.success() => {
            let mut c = String::from_utf8_lossy(&o.stdout).trim().to_string();
            let dirty = std::process::Command::new("git")
                .arg("-C")
                .arg(dir)
                .args(["status", "--porcelain", "--untracked-files=no"])
                .output()
                .map(|o| !o.stdout.is_empty())
                .unwrap_or(false);
            if dirty {
                c.push_str("-dirty");
            }
            c
        }
        _ => "unknown".into(),
    }
}
