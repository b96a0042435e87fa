//! The error type of `polfuse-fusion`.

use std::path::PathBuf;

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can go wrong while filtering or calibrating.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Input arrived out of time order (the filter never guesses: feed it sorted data).
    #[error("time went backwards: {what} at {t_us} µs after {last_us} µs")]
    TimeWentBackwards {
        /// What came out of order (`event`, `frame`, `readout`).
        what: &'static str,
        /// Its time, µs.
        t_us: i64,
        /// The latest time seen before it, µs.
        last_us: i64,
    },
    /// A frame or event does not fit the filter's sensor.
    #[error("size mismatch: {0}")]
    Size(String),
    /// A setting is out of its valid range.
    #[error("invalid setting: {0}")]
    Setting(String),
    /// Reading a recording failed.
    #[error(transparent)]
    Io(#[from] polfuse_io::Error),
    /// A thresholds file could not be read or written.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// [`Error::TimeWentBackwards`] unless `t_us` ≥ `last_us`.
pub(crate) fn ensure_forward(what: &'static str, t_us: i64, last_us: i64) -> Result<()> {
    if t_us < last_us {
        return Err(Error::TimeWentBackwards { what, t_us, last_us });
    }
    Ok(())
}
