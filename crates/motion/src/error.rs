//! The one error type of the motion crate: every variant names the file (or the clip)
//! and the problem, ready to print as a single line.

use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum MotionError {
    // The inner errors are part of the message, not separate `source`s, so a printed
    // error chain says each thing once.
    #[error("{path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("{path}: {error}")]
    Bvh { path: String, error: crate::bvh::BvhError },
    /// A file that parsed but says something unusable (a mapping naming an absent joint,
    /// a body model with the wrong shapes, ...).
    #[error("{path}: {message}")]
    File { path: String, message: String },
    /// A value built in code or derived from several files that is unusable.
    #[error("{0}")]
    Invalid(String),
}

impl MotionError {
    pub fn io(path: &Path, e: std::io::Error) -> MotionError {
        MotionError::Io { path: path.display().to_string(), error: e }
    }

    pub fn file(path: impl AsRef<Path>, message: impl Into<String>) -> MotionError {
        MotionError::File { path: path.as_ref().display().to_string(), message: message.into() }
    }
}

pub type Result<T, E = MotionError> = std::result::Result<T, E>;
