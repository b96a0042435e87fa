//! The error type of `polfuse-e2p`.

use std::path::PathBuf;

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can go wrong while loading weights or building inputs.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A weights file could not be opened or read.
    #[error("cannot {op} {path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done (`open`, `read`).
        op: &'static str,
        /// The operating system's error.
        error: std::io::Error,
    },
    /// The checkpoint container is malformed.
    #[error("{path}: at byte offset {offset}: expected {expected}")]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// Where in it, bytes.
        offset: u64,
        /// What was expected there.
        expected: String,
    },
    /// A tensor the network needs is missing from the weights.
    #[error("missing tensor '{key}' (expected shape {expected:?})")]
    MissingTensor {
        /// The tensor's name.
        key: String,
        /// The shape the network needs.
        expected: Vec<usize>,
    },
    /// A tensor has another shape than the network needs.
    #[error("tensor '{key}' has shape {found:?}, expected {expected:?}")]
    ShapeMismatch {
        /// The tensor's name.
        key: String,
        /// The shape the network needs.
        expected: Vec<usize>,
        /// The shape the weights hold.
        found: Vec<usize>,
    },
    #[error("invalid input: {0}")]
    /// An input the network cannot take (sizes, non-finite values, ...).
    Input(String),
}
