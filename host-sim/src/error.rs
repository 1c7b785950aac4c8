//! The one error type the CLI prints: a single line, never a backtrace.

use crate::io::error::IoError;
use crate::model::ModelError;

#[derive(Debug)]
pub enum HostError {
    Io(IoError),
    Model { path: String, err: ModelError },
    /// Inputs that are readable but unusable together (size mismatch, empty image…).
    Input(String),
    /// A request the current build cannot serve.
    Unsupported(String),
}

impl std::fmt::Display for HostError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            HostError::Io(e) => write!(f, "{e}"),
            HostError::Model { path, err } => write!(f, "model {path}: {err}"),
            HostError::Input(s) | HostError::Unsupported(s) => f.write_str(s),
        }
    }
}

impl std::error::Error for HostError {}

impl From<IoError> for HostError {
    fn from(e: IoError) -> Self {
        HostError::Io(e)
    }
}
