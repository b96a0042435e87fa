//! The one error type of `polfuse-io`.
//!
//! Decoding errors always say which file, at which byte offset (or line, for text formats), and what was
//! expected there, so that a user can locate the damage with a hex editor.

use std::path::PathBuf;

/// Result alias used throughout the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Position of a problem inside a source.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Position {
    /// Byte offset from the start of the file.
    Byte(u64),
    /// 1-based line number of a text file.
    Line(u64),
    /// Row index inside a named dataset (HDF5).
    Row(u64),
    /// The whole source (no finer position is meaningful).
    Whole,
}

impl std::fmt::Display for Position {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Position::Byte(b) => write!(f, "byte offset {b}"),
            Position::Line(l) => write!(f, "line {l}"),
            Position::Row(r) => write!(f, "row {r}"),
            Position::Whole => write!(f, "file level"),
        }
    }
}

/// Everything that can go wrong while reading or writing recordings.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The operating system refused an operation. The message says it all (the operating system's
    /// reason included), so the reason is not repeated as a separate source.
    #[error("cannot {op} {path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done (`open`, `read`, `write`, ...).
        op: &'static str,
        /// The operating system's error.
        error: std::io::Error,
    },
    /// The content does not follow the format.
    #[error("{path}: at {position}: expected {expected}, found {found}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Where in it.
        position: Position,
        /// What the format has there.
        expected: String,
        /// What the file has there.
        found: String,
    },
    /// The file ends in the middle of a structure.
    #[error("{path}: at {position}: file is truncated: expected {expected}")]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Where it ends.
        position: Position,
        /// What was still expected.
        expected: String,
    },
    /// A valid file that uses a feature polfuse does not implement.
    #[error("{path}: unsupported: {what}")]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// The feature.
        what: String,
    },
    /// No known format signature or extension matched; `head` is the first bytes in hex.
    #[error("{path}: unknown recording format (no AEDAT 2.0/3.1/4, HDF5 or RPG signature; first bytes {head})")]
    UnknownFormat {
        /// The file.
        path: PathBuf,
        /// Its first bytes, in hex.
        head: String,
    },
    /// A folder was given where a recording was expected (an RPG text folder holds events.txt).
    #[error("{path} is a folder, not a recording (an RPG text folder would hold events.txt)")]
    IsFolder {
        /// The folder.
        path: PathBuf,
    },
    /// The HDF5 layer reported a problem.
    #[error("{path}: HDF5 {object}: {message}")]
    Hdf5 {
        /// The file.
        path: PathBuf,
        /// The HDF5 object (dataset, group, attribute).
        object: String,
        /// The HDF5 layer's message.
        message: String,
    },
    /// A caller passed data that violates the data model (writers, constructors).
    #[error("invalid data: {0}")]
    InvalidData(String),
    /// A setting could not be parsed or is inconsistent.
    #[error("invalid setting: {0}")]
    InvalidSetting(String),
}

impl Error {
    pub(crate) fn io(path: impl Into<PathBuf>, op: &'static str, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            op,
            error: source,
        }
    }

    pub(crate) fn corrupt(
        path: impl Into<PathBuf>,
        position: Position,
        expected: impl Into<String>,
        found: impl Into<String>,
    ) -> Self {
        Error::Corrupt {
            path: path.into(),
            position,
            expected: expected.into(),
            found: found.into(),
        }
    }

    pub(crate) fn truncated(path: impl Into<PathBuf>, position: Position, expected: impl Into<String>) -> Self {
        Error::Truncated {
            path: path.into(),
            position,
            expected: expected.into(),
        }
    }

    /// The position this error points at, when it points into a file.
    pub fn position(&self) -> Option<Position> {
        match self {
            Error::Corrupt { position, .. } | Error::Truncated { position, .. } => Some(*position),
            _ => None,
        }
    }
}
