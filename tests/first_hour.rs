//! What a new user meets in the first hour: output folders that never mix two runs, a run that wrote
//! nothing failing and leaving nothing, bad numbers refused by name, errors said once and naming what
//! the user gave, the same answer from `fuse` and `reconstruct` to a sensor without polarizers, and
//! results that say how to look at them.

use std::path::Path;
use std::process::{Command, Output};

fn polfuse(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_polfuse")).args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn fuse_into(dir: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["fuse", "-o", dir.to_str().unwrap(), "--seconds", "0.15", "--method"];
    args.extend_from_slice(extra);
    polfuse(&args)
}

#[test]
fn fuse_refuses_a_folder_with_another_runs_outputs() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("out");
    let o = fuse_into(&dir, &["frames,cf"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Another run into the same folder would leave cf/ beside a shorter frames/.
    let o = fuse_into(&dir, &["frames"]);
    assert!(!o.status.success(), "a second run mixed into the first");
    let e = stderr(&o);
    assert!(
        e.contains("holds the outputs of an earlier run") && e.contains("--overwrite"),
        "{e}"
    );
    assert!(
        dir.join("cf/intensity.npy").is_file(),
        "the refused run touched the folder"
    );
    // --overwrite replaces polfuse's files and keeps the user's.
    std::fs::write(dir.join("notes.txt"), "mine").unwrap();
    let o = fuse_into(&dir, &["frames", "--overwrite"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!dir.join("cf").exists(), "the earlier run's cf/ is still there");
    assert!(dir.join("frames/intensity.npy").is_file());
    assert_eq!(std::fs::read_to_string(dir.join("notes.txt")).unwrap(), "mine");
    // --resume (same settings) goes on into it.
    let o = fuse_into(&dir, &["frames", "--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn a_run_that_wrote_nothing_fails_and_leaves_nothing() {
    let t = tempfile::tempdir().unwrap();
    let sample = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("data/sample.aedat4")).unwrap();
    let cut = t.path().join("cut.aedat4");
    std::fs::write(&cut, &sample[..100_000]).unwrap();
    let out = t.path().join("tout");
    let o = polfuse(&["fuse", cut.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("nothing was written") && !e.contains("kept"), "{e}");
    assert!(!out.exists(), "an empty or partial folder was left");
    let out = t.path().join("r");
    let o = polfuse(&["reconstruct", cut.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("nothing was written"), "{}", stderr(&o));
    assert!(!out.exists(), "an empty or partial folder was left");
}

#[test]
fn bad_numbers_are_refused_by_name() {
    let t = tempfile::tempdir().unwrap();
    let o = t.path().join("o");
    let o = o.to_str().unwrap();
    let cases: &[(&[&str], &str, &str)] = &[
        (
            &["fuse", "-o", o, "--seconds=-1"],
            "--seconds",
            "must be a positive number, got -1",
        ),
        (
            &["fuse", "-o", o, "--seconds", "-1"],
            "--seconds",
            "must be a positive number, got -1",
        ),
        (
            &["fuse", "-o", o, "--seconds=inf"],
            "--seconds",
            "must be finite, got inf",
        ),
        (
            &["fuse", "-o", o, "--seconds=NaN"],
            "--seconds",
            "must be a number, got NaN",
        ),
        (
            &["fuse", "-o", o, "--every", "-5ms"],
            "--every",
            "expected between-frames",
        ),
        (
            &["reconstruct", "-o", o, "--seconds=-1"],
            "--seconds",
            "must be a positive number",
        ),
        (
            &["reconstruct", "-o", o, "--tolerance", "-0.1"],
            "--tolerance",
            "zero or a positive number",
        ),
        (
            &["simulate", "--seconds", "0", "--out", o],
            "--seconds",
            "must be a positive number, got 0",
        ),
        (
            &["eval", "--protocol", "truth", "--seconds=-2"],
            "--seconds",
            "must be a positive number",
        ),
        (&["bench", "--every-ms", "0"], "--every-ms", "must be a positive number"),
    ];
    for (args, flag, want) in cases {
        let out = polfuse(args);
        assert!(!out.status.success(), "{args:?} was accepted");
        let e = stderr(&out);
        assert!(e.contains(flag) && e.contains(want), "{args:?}: {e}");
        assert!(!e.contains("'-- "), "{args:?}: clap's tip about --: {e}");
    }
    assert!(!Path::new(o).exists());
}

#[test]
fn errors_say_things_once_and_name_what_was_given() {
    let t = tempfile::tempdir().unwrap();
    let missing = t.path().join("missing.aedat4");
    let e = stderr(&polfuse(&["info", missing.to_str().unwrap()]));
    assert_eq!(e.matches("No such file").count(), 1, "{e}");
    assert_eq!(e.matches("missing.aedat4").count(), 1, "{e}");
    let e = stderr(&polfuse(&["info", t.path().to_str().unwrap()]));
    assert!(e.contains("is a folder, not a recording"), "{e}");
    let junk = t.path().join("junk.bin");
    std::fs::write(&junk, [0x38u8, 0x84, 0x9b, 0x00, 0xff]).unwrap();
    let e = stderr(&polfuse(&["info", junk.to_str().unwrap()]));
    assert!(e.contains("first bytes 38 84 9b 00 ff"), "{e}");
    // An output that cannot be created is named as given, not by our temporary name.
    let out = t.path().join("no/such/folder/x.aedat4");
    let e = stderr(&polfuse(&[
        "simulate",
        "--scene",
        "static",
        "--seconds",
        "0.1",
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(e.contains("x.aedat4") && !e.contains("partial"), "{e}");
}

#[test]
fn fuse_and_reconstruct_refuse_a_sensor_without_polarizers_alike() {
    let t = tempfile::tempdir().unwrap();
    let mut said = Vec::new();
    for cmd in ["fuse", "reconstruct"] {
        let out = t.path().join(cmd);
        let o = polfuse(&[cmd, "-o", out.to_str().unwrap(), "--mosaic", "none", "--seconds", "0.1"]);
        assert!(!o.status.success(), "{cmd} accepted --mosaic none");
        let e = stderr(&o);
        assert!(
            e.contains("the mosaic is 'none'") && e.contains("--mosaic e2p"),
            "{cmd}: {e}"
        );
        assert!(!out.exists(), "{cmd} wrote into {}", out.display());
        said.push(e);
    }
    assert_eq!(said[0], said[1]);
}

#[test]
fn results_say_how_to_look_at_them() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("f");
    let o = fuse_into(&dir, &["frames"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("polfuse export") && text.contains("polfuse-app"),
        "{text}"
    );
    let o = polfuse(&["eval"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("lower is better") && text.contains("zoh ="), "{text}");
    let on = text.split("on [").nth(1).unwrap_or("");
    assert!(
        on.len() > 6 && on.as_bytes()[1] == b'.' && on[2..5].bytes().all(|b| b.is_ascii_digit()) && &on[5..7] == ", ",
        "thresholds to 3 decimals: {text}"
    );
}
