//! Atomic output files: data goes to a temporary file beside the target, which replaces the target only
//! when the writer finishes successfully. An interrupted write leaves any earlier file untouched.

use crate::error::{Error, Result};
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// A file being written atomically.
pub struct AtomicFile {
    target: PathBuf,
    tmp: PathBuf,
    out: Option<BufWriter<File>>,
    pos: u64,
    /// Resumable files keep their partial file when dropped unfinished (a later run continues it).
    keep_partial: bool,
}

impl AtomicFile {
    /// Creates the temporary file `<target>.partial-<pid>` in the target's folder.
    pub fn create(target: &Path) -> Result<Self> {
        let file_name = target
            .file_name()
            .ok_or_else(|| Error::InvalidSetting(format!("output path {} has no file name", target.display())))?;
        let mut tmp_name = file_name.to_os_string();
        tmp_name.push(format!(".partial-{}", std::process::id()));
        Self::start(target, target.with_file_name(tmp_name), false)
    }

    fn start(target: &Path, tmp: PathBuf, keep_partial: bool) -> Result<Self> {
        // Named by the file the user asked for: the temporary name is ours.
        let f = File::create(&tmp).map_err(|e| Error::io(target, "create", e))?;
        Ok(Self {
            target: target.to_path_buf(),
            tmp,
            out: Some(BufWriter::with_capacity(1 << 20, f)),
            pos: 0,
            keep_partial,
        })
    }

    /// The partial file of a resumable target: `<name>.partial`, one per target.
    pub fn partial_path(target: &Path) -> PathBuf {
        let mut name = target.file_name().unwrap_or_default().to_os_string();
        name.push(".partial");
        target.with_file_name(name)
    }

    /// Like [`AtomicFile::create`], but the partial file has a fixed name and survives an unfinished
    /// run, so that [`AtomicFile::reopen`] can continue it.
    pub fn create_resumable(target: &Path) -> Result<Self> {
        Self::start(target, Self::partial_path(target), true)
    }

    /// Continues the partial file of `target` from its first `keep` bytes (what a checkpoint recorded).
    pub fn reopen(target: &Path, keep: u64) -> Result<Self> {
        let tmp = Self::partial_path(target);
        let f = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&tmp)
            .map_err(|e| Error::io(&tmp, "open to resume", e))?;
        let len = f.metadata().map_err(|e| Error::io(&tmp, "stat", e))?.len();
        if len < keep {
            return Err(Error::truncated(
                &tmp,
                crate::error::Position::Byte(len),
                format!("{keep} bytes written before the checkpoint"),
            ));
        }
        f.set_len(keep).map_err(|e| Error::io(&tmp, "truncate", e))?;
        let mut out = BufWriter::with_capacity(1 << 20, f);
        out.seek(SeekFrom::End(0)).map_err(|e| Error::io(&tmp, "seek", e))?;
        Ok(Self {
            target: target.to_path_buf(),
            tmp,
            out: Some(out),
            pos: keep,
            keep_partial: true,
        })
    }

    /// A resumable file: [`AtomicFile::reopen`] at `resume_at` bytes when a checkpoint gave that length,
    /// else a new one starting with `head`.
    pub fn resumable(target: &Path, resume_at: Option<u64>, head: &[u8]) -> Result<Self> {
        match resume_at {
            Some(keep) => Self::reopen(target, keep),
            None => {
                let mut f = Self::create_resumable(target)?;
                f.write_all(head)?;
                Ok(f)
            }
        }
    }

    /// Drops the file unfinished and removes its partial file, resumable or not.
    pub fn discard(mut self) {
        if self.out.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }

    /// Makes everything written so far durable (for a checkpoint); returns the bytes written.
    pub fn sync(&mut self) -> Result<u64> {
        let out = self.out.as_mut().expect("not finished");
        out.flush().map_err(|e| Error::io(&self.tmp, "flush", e))?;
        out.get_ref().sync_data().map_err(|e| Error::io(&self.tmp, "sync", e))?;
        Ok(self.pos)
    }

    /// The final path.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Bytes written so far (the current end of file).
    pub fn pos(&self) -> u64 {
        self.pos
    }

    /// Appends bytes.
    pub fn write_all(&mut self, bytes: &[u8]) -> Result<()> {
        let out = self.out.as_mut().expect("not finished");
        out.write_all(bytes).map_err(|e| Error::io(&self.tmp, "write", e))?;
        self.pos += bytes.len() as u64;
        Ok(())
    }

    /// Overwrites bytes at an earlier offset, then returns to the end.
    pub fn patch(&mut self, offset: u64, bytes: &[u8]) -> Result<()> {
        let out = self.out.as_mut().expect("not finished");
        let err = |e| Error::io(&self.tmp, "patch", e);
        out.seek(SeekFrom::Start(offset)).map_err(err)?;
        out.write_all(bytes).map_err(err)?;
        out.seek(SeekFrom::End(0)).map_err(err)?;
        Ok(())
    }

    /// Flushes, syncs and renames the temporary file over the target.
    pub fn commit(mut self) -> Result<()> {
        let out = self.out.take().expect("not finished");
        let f = out
            .into_inner()
            .map_err(|e| Error::io(&self.tmp, "flush", e.into_error()))?;
        f.sync_all().map_err(|e| Error::io(&self.tmp, "sync", e))?;
        drop(f);
        std::fs::rename(&self.tmp, &self.target).map_err(|e| Error::io(&self.target, "rename", e))?;
        Ok(())
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.out.take().is_some() && !self.keep_partial {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `bytes` to `target` atomically.
pub fn write_atomic(target: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = AtomicFile::create(target)?;
    f.write_all(bytes)?;
    f.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A resumable file starts with its head, continues from the length a checkpoint recorded (what
    /// came after is dropped), appears only when committed, and leaves nothing when discarded.
    #[test]
    fn resumable_files_continue_from_the_checkpoint_and_discard_cleanly() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("rows.csv");
        let mut f = AtomicFile::resumable(&target, None, b"head\n").unwrap();
        f.write_all(b"a\n").unwrap();
        let keep = f.sync().unwrap();
        f.write_all(b"lost\n").unwrap();
        drop(f);
        assert!(!target.exists() && AtomicFile::partial_path(&target).exists());
        let mut f = AtomicFile::resumable(&target, Some(keep), b"ignored").unwrap();
        f.write_all(b"b\n").unwrap();
        f.commit().unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"head\na\nb\n");
        let other = dir.path().join("empty.csv");
        AtomicFile::resumable(&other, None, b"head\n").unwrap().discard();
        assert!(!other.exists() && !AtomicFile::partial_path(&other).exists());
        assert!(
            AtomicFile::resumable(&other, Some(3), b"").is_err(),
            "nothing to resume"
        );
    }
}
