//! The output folder of `fuse` and `reconstruct`: a folder that holds another run's outputs is
//! refused, unless the run resumes it (`--resume`) or replaces it (`--overwrite`, which removes
//! polfuse's own files only, never anything else in the folder); and a run that wrote nothing leaves
//! nothing behind.

use std::path::{Path, PathBuf};

/// The files a job writes into its folder, relative to it (partial files `NAME.partial-PID` count
/// as the file).
pub struct Outputs {
    pub files: Vec<PathBuf>,
}

impl Outputs {
    /// `fuse`'s outputs.
    pub fn fuse() -> Self {
        let mut files: Vec<PathBuf> = ["settings.json", "readouts.csv", ".fuse-checkpoint"]
            .iter()
            .map(PathBuf::from)
            .collect();
        for m in ["frames", "cf", "e2p", "arbiter", "firenet"] {
            for q in ["intensity", "aolp", "dolp"] {
                files.push(Path::new(m).join(format!("{q}.npy")));
            }
        }
        for w in ["weight", "weight_frames", "weight_cf", "weight_e2p", "weight_firenet"] {
            files.push(Path::new("arbiter").join(format!("{w}.npy")));
        }
        Self { files }
    }

    /// `reconstruct`'s outputs.
    pub fn reconstruct() -> Self {
        let files = [
            "settings.json",
            "windows.csv",
            ".reconstruct-checkpoint",
            "intensity.npy",
            "aolp.npy",
            "dolp.npy",
        ]
        .iter()
        .map(PathBuf::from)
        .collect();
        Self { files }
    }

    /// Those of our files present in `out`, complete or partial.
    fn present(&self, out: &Path) -> Vec<PathBuf> {
        let mut found = Vec::new();
        for f in &self.files {
            let p = out.join(f);
            if p.exists() {
                found.push(p.clone());
            }
            found.extend(partials(&p));
        }
        found
    }

    /// Checks `out` before a run: with `resume`, anything goes (the checkpoint decides), but the
    /// temporary files of atomic writes that a killed run left (`NAME.partial-PID`: the file under its
    /// own name was never replaced, so nothing is lost) are removed; with `overwrite`, our files are
    /// removed; else a folder holding any of them is refused.
    pub fn prepare(&self, out: &Path, resume: bool, overwrite: bool) -> anyhow::Result<()> {
        anyhow::ensure!(!(resume && overwrite), "--resume and --overwrite exclude each other");
        if !out.is_dir() {
            anyhow::ensure!(!out.exists(), "{} exists and is not a folder", out.display());
            return Ok(());
        }
        if resume {
            for f in &self.files {
                for p in partials(&out.join(f)) {
                    std::fs::remove_file(&p).map_err(|e| anyhow::anyhow!("cannot remove {}: {e}", p.display()))?;
                }
            }
            return Ok(());
        }
        let found = self.present(out);
        if found.is_empty() {
            return Ok(());
        }
        if overwrite {
            for p in &found {
                std::fs::remove_file(p).map_err(|e| anyhow::anyhow!("cannot remove {}: {e}", p.display()))?;
            }
            self.remove_empty_dirs(out);
            return Ok(());
        }
        let names: Vec<String> = found
            .iter()
            .take(4)
            .map(|p| p.strip_prefix(out).unwrap_or(p).display().to_string())
            .collect();
        anyhow::bail!(
            "{} holds the outputs of an earlier run ({}{}): pass --overwrite to replace them, --resume to \
             continue that run, or another folder",
            out.display(),
            names.join(", "),
            if found.len() > 4 { ", ..." } else { "" }
        )
    }

    /// After a run that wrote nothing: removes our files and the folders that are then empty (`out`
    /// included), so that nothing suggests a result.
    pub fn clean(&self, out: &Path) {
        for p in self.present(out) {
            let _ = std::fs::remove_file(p);
        }
        self.remove_empty_dirs(out);
    }

    /// Removes the folders of our files that are empty (`out` included).
    fn remove_empty_dirs(&self, out: &Path) {
        let mut dirs: Vec<PathBuf> = self
            .files
            .iter()
            .filter_map(|f| f.parent())
            .map(|d| out.join(d))
            .collect();
        dirs.sort();
        dirs.dedup();
        for d in dirs.iter().rev() {
            let _ = std::fs::remove_dir(d); // only when empty
        }
    }
}

/// What a job that failed after `done` steps (`unit`: readout, window) says: that those steps are kept
/// in `out`, or that nothing was written ("kept" is said only of complete files).
pub fn stopped(recording: &Path, done: usize, unit: &str, out: &Path) -> String {
    if done > 0 {
        format!(
            "{}: stopped after {done} {unit}s; those are kept in {}",
            recording.display(),
            out.display()
        )
    } else {
        format!(
            "{}: stopped before the first {unit}; nothing was written",
            recording.display()
        )
    }
}

/// `PATH.partial-*` beside `p`.
fn partials(p: &Path) -> Vec<PathBuf> {
    let (Some(dir), Some(name)) = (p.parent(), p.file_name().and_then(|n| n.to_str())) else {
        return Vec::new();
    };
    let prefix = format!("{name}.partial-");
    std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_name().to_str().is_some_and(|n| n.starts_with(&prefix)))
        .map(|e| e.path())
        .collect()
}
