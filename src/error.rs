//! The one error type for everything a user can cause: bad input, a failed Newton solve, a
//! singular matrix, an unwritable output directory.

use thiserror::Error;

/// Errors reported to the user. Every variant carries enough context to act on.
#[derive(Debug, Error)]
pub enum Error {
    /// A parameter is out of its admissible range or not finite.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParameter { name: String, reason: String },
    /// A configuration file could not be read or parsed.
    #[error("configuration: {0}")]
    Config(String),
    /// Reading or writing a file failed.
    #[error("i/o error on `{path}`: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    /// The sparse factorization failed (structurally or numerically singular matrix).
    #[error("linear solver `{solver}` failed: {reason}")]
    LinearSolver { solver: String, reason: String },
    /// Newton's method did not converge; the residual history says how far it got.
    #[error("Newton did not converge after {iterations} iterations: {reason}; residual history {history:?}")]
    NewtonFailed {
        iterations: usize,
        reason: String,
        history: Vec<f64>,
    },
    /// Writing output (VTU, PNG, JSON) failed.
    #[error("output: {0}")]
    Output(String),
}

/// Result alias used across the crate.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// Wraps an i/o error with the path it concerns.
    pub fn io(path: impl AsRef<std::path::Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().display().to_string(),
            source,
        }
    }
}
