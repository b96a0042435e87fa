//! Checkpoints of the long jobs (`fuse`, `reconstruct`): the flags, and the checkpoint file in the
//! output folder, stamped with a fingerprint of the recording and every setting so that a resumption
//! with anything else is refused.

use anyhow::Context;
use clap::Args;
use polfuse_io::output::atomic::write_atomic;
use polfuse_io::output::snapshot::{SnapshotReader, SnapshotWriter};
use std::path::{Path, PathBuf};

/// Resumption flags.
#[derive(Debug, Clone, Args)]
pub struct CheckpointArgs {
    /// Continue an interrupted run into the same folder from its last checkpoint (with the same
    /// settings); without a checkpoint, start afresh.
    #[arg(long)]
    pub resume: bool,
    /// Replace the outputs of an earlier run in the output folder (polfuse's own files only).
    #[arg(long)]
    pub overwrite: bool,
    /// Save a checkpoint every this many readouts or windows (0: never).
    #[arg(long, default_value_t = 200)]
    pub checkpoint_every: usize,
    /// Testing: end the process abruptly after this many readouts or windows, as an interruption would.
    #[arg(long, hide = true)]
    pub abort_after: Option<usize>,
}

/// One job's checkpoint file.
pub struct Checkpoint {
    path: PathBuf,
    fingerprint: String,
    args: CheckpointArgs,
}

impl Checkpoint {
    /// The checkpoint `name` in `out`, for `recording` (its path, size and modification time count)
    /// and `settings` (everything that must not change between a run and its resumption).
    pub fn new(
        args: &CheckpointArgs,
        out: &Path,
        name: &str,
        recording: &Path,
        settings: impl std::fmt::Debug,
    ) -> Self {
        let file = std::fs::metadata(recording).ok().map(|m| (m.len(), m.modified().ok()));
        Self {
            path: out.join(name),
            fingerprint: format!("{:?}", (recording, file, settings)),
            args: args.clone(),
        }
    }

    /// With `--resume` and a checkpoint present: its bytes, to read with [`Checkpoint::reader`].
    pub fn saved(&self) -> anyhow::Result<Option<Vec<u8>>> {
        if !(self.args.resume && self.path.is_file()) {
            return Ok(None);
        }
        let bytes = std::fs::read(&self.path).with_context(|| format!("cannot read {}", self.path.display()))?;
        Ok(Some(bytes))
    }

    /// A reader of saved bytes, past the fingerprint, which must match.
    pub fn reader<'a>(&self, bytes: &'a [u8]) -> anyhow::Result<SnapshotReader<'a>> {
        let mut r = SnapshotReader::new(&self.path, bytes)?;
        anyhow::ensure!(
            r.str()? == self.fingerprint,
            "{}: the checkpoint was made with other settings or another recording; run without --resume to start afresh",
            self.path.display()
        );
        Ok(r)
    }

    /// Whether a checkpoint is due after `n` readouts or windows.
    pub fn due(&self, n: usize) -> bool {
        self.args.checkpoint_every > 0 && n.is_multiple_of(self.args.checkpoint_every)
    }

    /// A snapshot that starts with the fingerprint.
    pub fn writer(&self) -> SnapshotWriter {
        let mut w = SnapshotWriter::new();
        w.str(&self.fingerprint);
        w
    }

    /// Writes the checkpoint atomically, after `n` readouts or windows.
    pub fn save(&self, w: SnapshotWriter, n: usize) -> anyhow::Result<()> {
        let bytes = w.into_bytes();
        write_atomic(&self.path, &bytes)?;
        tracing::info!(after = n, bytes = bytes.len(), "checkpoint {}", self.path.display());
        Ok(())
    }

    /// The testing hook: ends the process abruptly after `n` when `--abort-after n` asks for it.
    pub fn abort_if_asked(&self, n: usize) {
        if self.args.abort_after == Some(n) {
            std::process::exit(3);
        }
    }

    /// Removes the checkpoint of a finished run.
    pub fn remove(&self) {
        let _ = std::fs::remove_file(&self.path);
    }
}
