//! Killed at any moment: `fuse`, `reconstruct` and `convert` are stopped with SIGKILL at seeded
//! random times (from before their first checkpoint to after their end). After each kill a file under
//! an output's final name is a whole one with the uninterrupted run's bytes (partial files keep a
//! `.partial` name), and `--resume` (for `convert`, a plain rerun) must give the same bytes as a run that was never
//! interrupted.
#![cfg(unix)]

use polfuse::io::testing::XorShift;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn polfuse() -> Command {
    Command::new(env!("CARGO_BIN_EXE_polfuse"))
}

/// A delay within 1.2 times `span` seconds, seeded, so that a failure names its seed and delay.
fn delay_within(rng: &mut XorShift, span: f64) -> Duration {
    Duration::from_secs_f64(1.2 * span * rng.next_u64() as f64 / u64::MAX as f64)
}

/// Every file under `dir`, relative to it, sorted.
fn files(dir: &Path) -> Vec<PathBuf> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.push(p.strip_prefix(root).unwrap().to_path_buf());
            }
        }
    }
    let mut out = Vec::new();
    if dir.exists() {
        walk(dir, dir, &mut out);
    }
    out.sort();
    out
}

/// Runs `cmd` and kills it with SIGKILL after `delay`; true when it finished first.
fn run_killed(mut cmd: Command, delay: Duration) -> bool {
    let mut child = cmd
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while start.elapsed() < delay {
        if let Some(status) = child.try_wait().unwrap() {
            assert!(status.success(), "the run failed on its own: {status}");
            return true;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL on unix
    child.wait().unwrap();
    false
}

/// The same files with the same bytes in `got` as in `want`.
fn assert_same_outputs(want: &Path, got: &Path, what: &str) {
    let names = files(want);
    assert_eq!(names, files(got), "{what}: the files differ");
    for f in &names {
        assert!(
            std::fs::read(want.join(f)).unwrap() == std::fs::read(got.join(f)).unwrap(),
            "{what}: {} differs",
            f.display()
        );
    }
}

/// `args` into a fresh folder, killed at `kills` seeded times within 1.2x the uninterrupted run's
/// duration, then resumed: the outputs match the uninterrupted run's, and a file under its final name
/// after a kill is always a whole one, with the uninterrupted run's bytes.
fn kill_and_resume(args: &[&str], seed: u64, kills: usize) {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    let started = Instant::now();
    let o = polfuse().args(args).arg("--out").arg(&whole).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let span = started.elapsed().as_secs_f64();
    let finals = files(&whole);
    let mut rng = XorShift::new(seed);
    let mut interrupted = 0;
    for k in 0..kills {
        let cut = dir.path().join(format!("cut{k}"));
        let delay = delay_within(&mut rng, span);
        let mut cmd = polfuse();
        cmd.args(args).arg("--checkpoint-every").arg("3").arg("--out").arg(&cut);
        let what = format!("{} killed after {delay:?} (seed {seed}, kill {k})", args[0]);
        if !run_killed(cmd, delay) {
            interrupted += 1;
            // Each output is written atomically, one after another: a kill between two of them
            // leaves the first complete under its name, never a part of a file.
            for f in &finals {
                if let Ok(bytes) = std::fs::read(cut.join(f)) {
                    assert!(
                        bytes == std::fs::read(whole.join(f)).unwrap(),
                        "{what}: {} exists under its final name with other bytes",
                        f.display()
                    );
                }
            }
        }
        let o = polfuse()
            .args(args)
            .arg("--checkpoint-every")
            .arg("3")
            .args(["--resume", "--out"])
            .arg(&cut)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{what}: the resumed run failed: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert_same_outputs(&whole, &cut, &what);
    }
    eprintln!("{}: {interrupted} of {kills} runs killed before their end", args[0]);
    assert!(
        interrupted > 0,
        "no kill landed before the run's end: nothing was tested"
    );
}

#[test]
fn fuse_killed_at_random_moments_resumes_to_the_same_bytes() {
    kill_and_resume(&["fuse", "--method", "frames,cf", "--seconds", "1"], 11, 6);
}

#[test]
fn reconstruct_killed_at_random_moments_resumes_to_the_same_bytes() {
    kill_and_resume(&["reconstruct", "--seconds", "0.4"], 12, 5);
}

/// `convert` keeps no checkpoint: a killed conversion leaves no file under the output's name, or the
/// whole one when the kill came after its rename, and running it again gives the uninterrupted
/// conversion's bytes.
#[test]
fn convert_killed_at_random_moments_leaves_no_partial_output_and_reruns_to_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("sample.aedat4");
    std::fs::write(&input, polfuse::sample::BYTES).unwrap();
    for ext in ["aedat4", "aedat", "h5"] {
        let whole = dir.path().join(format!("whole.{ext}"));
        // The span of a warm run: the first one, with cold caches, takes up to twice as long, and
        // delays drawn from it would land after the killed runs had ended.
        let mut span = f64::MAX;
        for _ in 0..2 {
            let started = Instant::now();
            let o = polfuse().arg("convert").arg(&input).arg(&whole).output().unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            span = span.min(started.elapsed().as_secs_f64());
        }
        let want = std::fs::read(&whole).unwrap();
        let mut rng = XorShift::new(13);
        let mut interrupted = 0;
        for k in 0..4 {
            let sub = dir.path().join(format!("{ext}{k}"));
            std::fs::create_dir(&sub).unwrap();
            let out = sub.join(format!("out.{ext}"));
            let delay = delay_within(&mut rng, span);
            let mut cmd = polfuse();
            cmd.arg("convert").arg(&input).arg(&out);
            let what = format!("convert to .{ext} killed after {delay:?} (kill {k})");
            if run_killed(cmd, delay) {
                assert!(
                    std::fs::read(&out).unwrap() == want,
                    "{what}: finished with other bytes"
                );
            } else {
                interrupted += 1;
                // Killed after the rename but before the process ended, the output is whole;
                // before the rename, there is none.
                if let Ok(bytes) = std::fs::read(&out) {
                    assert!(bytes == want, "{what}: a partial output under the final name");
                }
            }
            let o = polfuse().arg("convert").arg(&input).arg(&out).output().unwrap();
            assert!(
                o.status.success(),
                "{what}: the rerun failed: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            assert!(
                std::fs::read(&out).unwrap() == want,
                "{what}: the rerun gave other bytes"
            );
        }
        eprintln!("convert to .{ext}: {interrupted} of 4 runs killed before their end");
        assert!(
            interrupted > 0,
            "no kill landed before the conversion's end: nothing was tested"
        );
    }
}

/// A kill in the middle of an atomic write leaves its temporary file (`NAME.partial-PID`) beside the
/// complete file it was to replace: `--resume` removes it (the first kill test found one left behind).
#[test]
fn resume_removes_the_temporary_files_of_a_killed_atomic_write() {
    let dir = tempfile::tempdir().unwrap();
    let (whole, cut) = (dir.path().join("whole"), dir.path().join("cut"));
    let args = [
        "fuse",
        "--method",
        "frames,cf",
        "--seconds",
        "0.3",
        "--checkpoint-every",
        "2",
    ];
    let o = polfuse().args(args).arg("--out").arg(&whole).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = polfuse()
        .args(args)
        .args(["--abort-after", "3", "--out"])
        .arg(&cut)
        .output()
        .unwrap();
    assert!(!o.status.success());
    for stale in [
        "settings.json.partial-4242",
        "readouts.csv.partial-4242",
        ".fuse-checkpoint.partial-7",
    ] {
        std::fs::write(cut.join(stale), b"half a write").unwrap();
    }
    let o = polfuse()
        .args(args)
        .args(["--resume", "--out"])
        .arg(&cut)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_outputs(&whole, &cut, "resumed over stale temporary files");
}
