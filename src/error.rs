//! Errors. Bad input ([`InputError`], [`ModelError`]) stops a study before it runs (exit code
//! 2); a numerical failure ([`NumericalError`]: a factorization, an integration or a convex
//! program that failed) stops it after it started (exit code 1, results so far kept).
//! Non-convergence of an optimizer is not an error: solvers return a status.

use std::path::PathBuf;

/// An unphysical or inconsistent model parameter, named with the reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{parameter} = {value}: {reason}")]
pub struct ModelError {
    /// Name of the offending parameter (code name, SI unit in the name where it has one).
    pub parameter: String,
    /// The rejected value.
    pub value: f64,
    /// Why it is rejected.
    pub reason: String,
}

impl ModelError {
    /// Builds a rejection of `parameter = value` for `reason`.
    pub fn invalid(parameter: impl Into<String>, value: f64, reason: impl Into<String>) -> Self {
        Self {
            parameter: parameter.into(),
            value,
            reason: reason.into(),
        }
    }
}

/// A problem with an input file: which file, which key, which line, and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}{}{}: {reason}", file.display(), line.map(|l| format!(":{l}")).unwrap_or_default(), key.as_ref().map(|k| format!(": key `{k}`")).unwrap_or_default())]
pub struct InputError {
    /// The file the problem is in.
    pub file: PathBuf,
    /// The dotted key path (`shaft.diameter_m`), when the problem belongs to one key.
    pub key: Option<String>,
    /// The 1-based line number, when known.
    pub line: Option<usize>,
    /// What is wrong.
    pub reason: String,
}

impl InputError {
    /// An error about a whole file (missing, unreadable, empty).
    pub fn file(file: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Self {
            file: file.into(),
            key: None,
            line: None,
            reason: reason.into(),
        }
    }
}

/// A numerical step that failed: what was being computed and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{context}: {reason}")]
pub struct NumericalError {
    /// What was being computed (`symmetric eigen-decomposition`, `truth model`, …).
    pub context: String,
    /// What went wrong.
    pub reason: String,
}

impl NumericalError {
    /// A failure of `context` for `reason`.
    pub fn new(context: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            context: context.into(),
            reason: reason.into(),
        }
    }
}

/// Everything that can stop a run; `exit_code` maps it to the CLI contract.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Bad input: the study did not run (exit code 2).
    #[error(transparent)]
    Input(#[from] InputError),
    /// A physical parameter was rejected (exit code 2).
    #[error("unphysical parameter: {0}")]
    Model(#[from] ModelError),
    /// A numerical failure (exit code 1).
    #[error("numerical failure: {0}")]
    Numerical(#[from] NumericalError),
    /// The run started but failed (exit code 1).
    #[error("run failed: {0}")]
    Run(String),
    /// Writing outputs failed (exit code 1).
    #[error("output failed: {0}")]
    Output(String),
}

impl Error {
    /// 2 for bad input, 1 for a failed run.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Input(_) | Error::Model(_) => 2,
            Error::Numerical(_) | Error::Run(_) | Error::Output(_) => 1,
        }
    }
}
