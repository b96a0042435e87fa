//! The error type of `polfuse-e2p`.

use std::path::PathBuf;

pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can go wrong while loading weights or building inputs.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    #[error("cannot {op} {path}: {error}")]
    Io {
        path: PathBuf,
        op: &'static str,
        error: std::io::Error,
    },
    /// The checkpoint container is malformed.
    #[error("{path}: at byte offset {offset}: expected {expected}")]
    Checkpoint {
        path: PathBuf,
        offset: u64,
        expected: String,
    },
    /// A tensor the network needs is missing from the weights.
    #[error("missing tensor '{key}' (expected shape {expected:?})")]
    MissingTensor { key: String, expected: Vec<usize> },
    /// A tensor has another shape than the network needs.
    #[error("tensor '{key}' has shape {found:?}, expected {expected:?}")]
    ShapeMismatch {
        key: String,
        expected: Vec<usize>,
        found: Vec<usize>,
    },
    #[error("invalid input: {0}")]
    Input(String),
}
