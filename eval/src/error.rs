//! Errors of the evaluation side, naming the file and key at fault.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A scenario file is malformed (the message names the key and the reason).
    #[error("{path}: {message}")]
    Scenario { path: PathBuf, message: String },
    #[error("unknown scenario `{name}` (known: {known}; or give a path to a .toml file)")]
    UnknownScenario { name: String, known: String },
    #[error(transparent)]
    Sim(#[from] haptic_sim::SimError),
    #[error("{0}")]
    Invalid(String),
}

pub type Result<T, E = EvalError> = std::result::Result<T, E>;
