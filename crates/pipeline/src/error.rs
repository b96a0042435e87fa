//! The pipeline's error: what a crate below reported, unchanged, or a setup or protocol the pipeline
//! itself refuses, with the message a user reads.

/// `Result` with the pipeline's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Why a pipeline step failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Reading or writing a recording, a snapshot or an output file.
    #[error(transparent)]
    Io(#[from] polfuse_io::Error),
    /// The complementary filter, the frame baseline, calibration or the arbiter.
    #[error(transparent)]
    Fusion(#[from] polfuse_fusion::Error),
    /// E2P, FireNet or their weights.
    #[error(transparent)]
    Network(#[from] polfuse_e2p::Error),
    /// The simulator.
    #[error(transparent)]
    Sim(#[from] polfuse_sim::Error),
    /// A settings record that does not serialise.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// A configuration or request the pipeline cannot serve (no method, no weights, no frame yet, a
    /// readout interval that is not positive, ...).
    #[error("{0}")]
    Invalid(String),
}

/// Returns early with [`Error::Invalid`] unless `cond` holds.
macro_rules! ensure {
    ($cond:expr, $($msg:tt)+) => {
        if !$cond {
            return Err($crate::Error::Invalid(format!($($msg)+)).into());
        }
    };
}

/// Returns early with [`Error::Invalid`].
macro_rules! bail {
    ($($msg:tt)+) => {
        return Err($crate::Error::Invalid(format!($($msg)+)).into())
    };
}

pub(crate) use {bail, ensure};
