//! The error type of `polfuse-sim`.

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can go wrong while simulating.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    #[error("unknown scene '{0}' (see `polfuse simulate --list`)")]
    /// No scene of that name.
    UnknownScene(String),
    #[error("invalid setting: {0}")]
    /// A setting out of its valid range.
    Setting(String),
    #[error(transparent)]
    /// Reading an image or writing an output failed.
    Io(#[from] polfuse_io::Error),
    /// The consumer of the simulated items failed (for example the output writer).
    #[error("output: {0}")]
    Sink(String),
}
