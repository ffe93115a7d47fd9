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
    /// The chip model stopped moving with work outstanding.
    #[error("deadlock at cycle {cycle}: {message}")]
    Deadlock { cycle: u64, message: String },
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

    /// Process exit code: 2 configuration, 3 scene, 4 output, 5 deadlock.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Config { .. } => 2,
            Error::Scene { .. } => 3,
            Error::Output { .. } => 4,
            Error::Deadlock { .. } => 5,
        }
    }
}
