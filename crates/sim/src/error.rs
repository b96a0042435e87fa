//! The error type of `polfuse-sim`.

pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can go wrong while simulating.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    #[error("unknown scene '{0}' (see `polfuse simulate --list`)")]
    UnknownScene(String),
    #[error("invalid setting: {0}")]
    Setting(String),
    #[error(transparent)]
    Io(#[from] polfuse_io::Error),
    /// The consumer of the simulated items failed (for example the output writer).
    #[error("output: {0}")]
    Sink(String),
}
