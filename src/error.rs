//! Errors a user can cause, each with the place it came from and an exit code.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A configuration key is unknown or its value is invalid.
    #[error("configuration key `{key}`: {message}")]
    Config { key: String, message: String },
    /// A scene file is malformed; `line` is 1-based where known.
    #[error("{}{}: {message}", path.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
    Scene {
        path: PathBuf,
        line: Option<usize>,
        message: String,
    },
    /// Writing an output failed.
    #[error("{}: {message}", path.display())]
    Output { path: PathBuf, message: String },
    /// A `--config` file is malformed or sets a key wrongly; `line` is 1-based where known.
    #[error("{}{}: {}{message}", path.display(), line.map(|l| format!(":{l}")).unwrap_or_default(),
        key.as_ref().map(|k| format!("configuration key `{k}`: ")).unwrap_or_default())]
    ConfigFile {
        path: PathBuf,
        line: Option<usize>,
        key: Option<String>,
        message: String,
    },
    /// Some points of a sweep or a sensitivity run failed; the others finished.
    #[error("{failed} of {total} runs failed; their errors are in {}", summary.display())]
    RunsFailed {
        failed: usize,
        total: usize,
        summary: PathBuf,
    },
    /// The chip model stopped moving with work outstanding.
    #[error("deadlock at cycle {cycle}: {message}")]
    Deadlock { cycle: u64, message: String },
    /// A watchdog (`--max-cycles`, `--timeout`) stopped a run before its end;
    /// the run's report says what was counted so far (`"complete": false`).
    #[error("stopped at cycle {cycle}: {limit} reached; {what}")]
    Stopped {
        cycle: u64,
        limit: String,
        what: String,
    },
    /// A run broke an invariant of the model (`docs/architecture.md`,
    /// "Invariants"): its outputs cannot be trusted.
    #[error("invariants failed: {failed}{what}")]
    Invariant { failed: String, what: String },
    /// Ctrl-C or SIGTERM stopped the command; `what` says what finished.
    #[error("interrupted: {what}")]
    Interrupted { what: String },
}

impl Error {
    pub fn scene(
        path: impl Into<PathBuf>,
        line: Option<usize>,
        message: impl Into<String>,
    ) -> Self {
        Error::Scene {
            path: path.into(),
            line,
            message: message.into(),
        }
    }

    /// Process exit code: 2 configuration, 3 scene, 4 output, 5 deadlock,
    /// 6 some runs of a sweep or sensitivity failed, 7 a watchdog stopped
    /// the run, 8 an invariant failed, 130 interrupted (Ctrl-C).
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Config { .. } | Error::ConfigFile { .. } => 2,
            Error::Scene { .. } => 3,
            Error::Output { .. } => 4,
            Error::Deadlock { .. } => 5,
            Error::Stopped { .. } => 7,
            Error::RunsFailed { .. } => 6,
            Error::Invariant { .. } => 8,
            Error::Interrupted { .. } => crate::interrupt::EXIT_CODE,
        }
    }
}
