//! `polfuse fuse` end to end on the embedded sample (frames, complementary filter, E2P and the arbiter
//! side by side), the arbiter against ground truth through `polfuse eval --protocol truth --with-e2p`,
//! and clear errors for bad settings and for recordings the methods cannot use.

use polfuse::io::testing::read_npy;
use std::path::Path;
use std::process::Command;

fn polfuse() -> Command {
    Command::new(env!("CARGO_BIN_EXE_polfuse"))
}

fn run_ok(args: &[&str], out: &Path) -> String {
    let o = polfuse().args(args).arg("--out").arg(out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into()
}

/// (shape, intensity, aolp, dolp) of one method's folder, with the physical ranges checked.
fn method(dir: &Path) -> (Vec<usize>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let (shape, i) = read_npy(&dir.join("intensity.npy"));
    let (sa, a) = read_npy(&dir.join("aolp.npy"));
    let (sd, d) = read_npy(&dir.join("dolp.npy"));
    assert_eq!(shape[1..], [130, 173], "{}", dir.display());
    assert_eq!((sa, sd), (shape.clone(), shape.clone()));
    assert!(
        i.iter().all(|v| v.is_finite() && *v >= 0.0),
        "{}: intensity",
        dir.display()
    );
    let half_pi = std::f64::consts::FRAC_PI_2 + 1e-6;
    assert!(
        a.iter().all(|v| v.abs() <= half_pi),
        "{}: AoLP in radians",
        dir.display()
    );
    assert!(
        d.iter().all(|v| (0.0..=1.0).contains(v)),
        "{}: DoLP in [0, 1]",
        dir.display()
    );
    (shape, i, a, d)
}

#[test]
fn all_methods_on_the_embedded_sample() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fused");
    let msg = run_ok(&["fuse", "--seconds", "0.5", "--every", "10ms"], &out);
    assert!(msg.contains("frames, cf, e2p, arbiter"), "{msg}");
    let csv = std::fs::read_to_string(out.join("readouts.csv")).unwrap();
    let times: Vec<i64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert!(times.len() >= 40, "{} readouts in 0.5 s at 10 ms", times.len());
    // A regular grid, and a last readout at the last item before the cut.
    let full = &times[..times.len() - 1];
    assert!(full.windows(2).all(|w| w[1] - w[0] == 10_000), "{times:?}");
    let last = times[times.len() - 1] - full[full.len() - 1];
    assert!(last > 0 && last <= 10_000, "{times:?}");
    let plane = 130 * 173;
    let mut stacks = Vec::new();
    for m in ["frames", "cf", "e2p", "arbiter"] {
        let (shape, i, _, d) = method(&out.join(m));
        assert_eq!(shape[0], times.len(), "{m}: one image per readout");
        stacks.push((i, d));
    }
    // The arbiter's E2P weights: one map per readout, in [0, 1], and not all 0 (the sample moves).
    let (ws, w) = read_npy(&out.join("arbiter/weight.npy"));
    assert_eq!(ws, vec![times.len(), 130, 173]);
    assert!(w.iter().all(|v| (0.0..=1.0).contains(v)) && w.iter().any(|&v| v > 0.5));
    // The frame baseline only changes with a new frame (25 fps: at most every third 10 ms readout has
    // one); the filter moves with the events in between.
    let changed = |v: &Vec<f64>, k: usize| v[k * plane..(k + 1) * plane] != v[(k + 1) * plane..(k + 2) * plane];
    let n = times.len() - 1;
    let frames_changed = (0..n).filter(|&k| changed(&stacks[0].0, k)).count();
    let cf_changed = (0..n).filter(|&k| changed(&stacks[1].0, k)).count();
    assert!(
        frames_changed <= n / 2 + 1 && cf_changed == n,
        "frames {frames_changed}, cf {cf_changed} of {n}"
    );
    // Every candidate's weight, one map per readout each, convex at every macro-pixel; E2P's is the
    // one weight.npy holds.
    let planes: Vec<Vec<f64>> = ["frames", "cf", "e2p"]
        .iter()
        .map(|c| {
            let (shape, v) = read_npy(&out.join(format!("arbiter/weight_{c}.npy")));
            assert_eq!(shape, vec![times.len(), 130, 173], "{c}");
            v
        })
        .collect();
    assert_eq!(planes[2], w, "weight.npy is E2P's weight");
    for (k, ((a, b), c)) in planes[0].iter().zip(&planes[1]).zip(&planes[2]).enumerate() {
        let sum = a + b + c;
        assert!((sum - 1.0).abs() < 1e-4, "{k}: weights sum to {sum}");
    }
    // The arbiter's intensity is a blend of the frames' and the filter's (the networks' intensity is
    // an encoding, never blended), in the log domain, so it never leaves [min, max] of the two (up to
    // f32 rounding).
    let (fr, cf, arb) = (&stacks[0].0, &stacks[1].0, &stacks[3].0);
    for k in 0..cf.len() {
        let (lo, hi) = (cf[k].min(fr[k]), cf[k].max(fr[k]));
        assert!(
            arb[k] >= lo - 1e-5 && arb[k] <= hi + 1e-5,
            "{k}: {} not in [{lo}, {hi}]",
            arb[k]
        );
    }
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("settings.json")).unwrap()).unwrap();
    assert_eq!(s["arbiter"]["tile"], 8, "{s}");
    assert_eq!(s["arbiter"]["significance"], 2.0, "{s}");
}

#[test]
fn a_single_method_runs_alone() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cf");
    run_ok(
        &[
            "fuse",
            "--seconds",
            "0.3",
            "--method",
            "cf",
            "--thresholds",
            "auto",
            "--alpha",
            "15",
        ],
        &out,
    );
    assert!(out.join("cf/dolp.npy").is_file());
    for other in ["frames", "e2p", "arbiter"] {
        assert!(!out.join(other).exists(), "{other} was not asked for");
    }
    // settings.json says what made the stacks: the thresholds as calibrated, not the flag.
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("settings.json")).unwrap()).unwrap();
    assert_eq!(s["command"], "fuse", "{s}");
    assert_eq!(s["methods"], serde_json::json!(["cf"]), "{s}");
    assert_eq!(s["every_us"], 50_000, "{s}");
    assert_eq!(s["input"]["width"], 346, "{s}");
    assert_eq!(s["filter"]["alpha_rad_s"], 15.0, "{s}");
    assert_eq!(s["filter"]["polarization_deadband"], 1.0, "{s}");
    let on = s["filter"]["thresholds_on"][0].as_f64().unwrap();
    assert!(on > 0.0 && on != 0.25, "calibrated ON threshold {on} in {s}");
    assert!(s["e2p"].is_null() && s["arbiter"].is_null(), "{s}");
}

#[test]
fn the_arbiter_falls_back_to_the_filter_where_the_scene_is_static() {
    let o = polfuse()
        .args(["eval", "--protocol", "truth", "--scene", "static", "--seconds", "0.6"])
        .args(["--thresholds", "0.2", "--with-e2p", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let n = &v["network"];
    assert!(n["samples"].as_u64().unwrap() >= 10, "{n}");
    for k in ["intensity_log_mae", "aolp_weighted_mae_deg", "dolp_mae"] {
        let (arb, cf, e2p) = (
            n["arbiter"][k].as_f64().unwrap(),
            n["cf"][k].as_f64().unwrap(),
            n["e2p"][k].as_f64().unwrap(),
        );
        // Static: E2P forgets what it never saw move; the arbiter keeps the filter's estimate.
        assert!(
            arb <= 1.3 * cf && arb < 0.5 * e2p,
            "{k}: arbiter {arb}, cf {cf}, e2p {e2p}"
        );
    }
}

#[test]
fn bad_settings_and_unusable_recordings_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let fail = |args: &[&str], want: &str| {
        let o = polfuse()
            .args(args)
            .arg("--out")
            .arg(dir.path().join("x"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(want), "{args:?}: {err}");
    };
    fail(&["fuse", "--every", "100ev"], "--every must be a duration");
    fail(&["fuse", "--method", "cf,bogus"], "unknown method 'bogus'");
    fail(&["fuse", "--mosaic", "none"], "the mosaic is 'none'");
    fail(&["fuse", "--method", "firenet"], "FireNet weights");
    // Events only (RPG text without images): the frame-based methods have nothing to anchor on.
    let seq = dir.path().join("seq");
    std::fs::create_dir_all(&seq).unwrap();
    let mut text = String::from("346 260\n");
    for k in 0..3000 {
        text += &format!("0.{:06} {} {} {}\n", k * 100, (k * 7) % 346, (k * 13) % 260, k % 2);
    }
    std::fs::write(seq.join("events.txt"), text).unwrap();
    let events = seq.join("events.txt");
    let events = events.to_str().unwrap();
    fail(&["fuse", events, "--method", "cf"], "no APS frame");
    let out = dir.path().join("e2p");
    run_ok(&["fuse", events, "--method", "e2p"], &out);
    let (shape, ..) = method(&out.join("e2p"));
    assert_eq!(
        shape[0], 6,
        "0.3 s of events at 50 ms: five full readouts and the last partial one"
    );
}

#[test]
fn polarization_firenet_beside_e2p_on_the_same_windows() {
    let Some(fx) = polfuse::io::testing::shared_fixtures(env!("CARGO_MANIFEST_DIR")) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("nets");
    let w = fx.join("weights/firenet_1000.pth.tar");
    run_ok(
        &[
            "fuse",
            "--seconds",
            "0.3",
            "--method",
            "e2p,firenet",
            "--firenet-weights",
            w.to_str().unwrap(),
        ],
        &out,
    );
    let (e, ..) = method(&out.join("e2p"));
    let (f, i, _, d) = method(&out.join("firenet"));
    assert_eq!(e[0], f[0], "one image per window for both networks");
    // FireNet's outputs are uint8 codes decoded to [0, 1]: multiples of 1/255.
    for v in i.iter().chain(&d) {
        assert!((v * 255.0 - (v * 255.0).round()).abs() < 1e-3, "{v}");
    }
}

#[test]
fn an_interrupted_run_resumes_to_the_same_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let (whole, cut) = (dir.path().join("whole"), dir.path().join("cut"));
    let base = ["fuse", "--seconds", "0.6", "--checkpoint-every", "3"];
    run_ok(&base, &whole);
    // Killed after 7 readouts: the checkpoint after the 6th stays, with the partial stacks.
    let o = polfuse()
        .args(base)
        .args(["--abort-after", "7", "--out"])
        .arg(&cut)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(cut.join(".fuse-checkpoint").is_file() && !cut.join("cf/dolp.npy").exists());
    // Other settings may not continue it.
    let o = polfuse()
        .args(base)
        .args(["--every", "20ms", "--resume", "--out"])
        .arg(&cut)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("other settings"), "{err}");
    let o = polfuse()
        .args(base)
        .args(["--resume", "--out"])
        .arg(&cut)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("resuming after readout 6"));
    for m in ["frames", "cf", "e2p", "arbiter"] {
        for q in ["intensity", "aolp", "dolp", "weight"]
            .into_iter()
            .filter(|q| *q != "weight" || m == "arbiter")
        {
            let f = format!("{m}/{q}.npy");
            assert_eq!(
                std::fs::read(whole.join(&f)).unwrap(),
                std::fs::read(cut.join(&f)).unwrap(),
                "{f}"
            );
        }
    }
    assert_eq!(
        std::fs::read_to_string(whole.join("readouts.csv")).unwrap(),
        std::fs::read_to_string(cut.join("readouts.csv")).unwrap()
    );
    assert!(
        !cut.join(".fuse-checkpoint").exists(),
        "a finished run removes its checkpoint"
    );
}

#[test]
fn a_recording_that_turns_bad_midway_keeps_the_readouts_before_it() {
    let dir = tempfile::tempdir().unwrap();
    let sample = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("data/sample.aedat4")).unwrap();
    let cut = dir.path().join("cut.aedat4");
    std::fs::write(&cut, &sample[..sample.len() * 6 / 10]).unwrap();
    let out = dir.path().join("out");
    let o = polfuse()
        .args(["fuse", cut.to_str().unwrap(), "--method", "frames,cf", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "a truncated file is an error");
    assert!(err.contains("cut.aedat4") && err.contains("stopped after"), "{err}");
    let (shape, ..) = method(&out.join("cf"));
    let csv = std::fs::read_to_string(out.join("readouts.csv")).unwrap();
    assert!(
        shape[0] > 5 && csv.lines().count() == shape[0] + 1,
        "{} readouts kept",
        shape[0]
    );
}

/// `--noise-filter-ms`: on a still scene with only sensor noise, sparse E2P computes far fewer tiles
/// (noise is isolated, so its events no longer mark tiles active); the setting is recorded; and an
/// interrupted run with it resumes to the same bytes (the filter's state is in the checkpoint).
#[test]
fn the_noise_filter_lets_sparse_e2p_skip_a_still_scene() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("still.aedat4");
    let o = polfuse()
        .args([
            "simulate",
            "--scene",
            "static-then-move",
            "--seconds",
            "0.5",
            "--seed",
            "3",
            "--out",
        ])
        .arg(&rec)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rec = rec.to_str().unwrap();
    let base = [
        "fuse",
        rec,
        "--method",
        "e2p",
        "--tolerance",
        "0.1",
        "--input-tolerance",
        "0.01",
    ];
    let share = |out: &Path| {
        let csv = std::fs::read_to_string(out.join("readouts.csv")).unwrap();
        let (mut c, mut t) = (0usize, 0usize);
        // After the first two steps (the network settles from its zero state).
        for line in csv.lines().skip(3) {
            let f: Vec<usize> = line.split(',').map(|v| v.parse().unwrap()).collect();
            (c, t) = (c + f[3], t + f[4]);
        }
        c as f64 / t as f64
    };
    let (plain, filtered) = (dir.path().join("plain"), dir.path().join("filtered"));
    run_ok(&base, &plain);
    let text = run_ok(&[&base[..], &["--noise-filter-ms", "5"]].concat(), &filtered);
    assert!(text.contains("noise filter:"), "{text}");
    let (a, b) = (share(&plain), share(&filtered));
    assert!(
        a > 0.9 && b < 0.5 * a,
        "tiles computed: {a:.3} without the filter, {b:.3} with it"
    );
    let settings: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(filtered.join("settings.json")).unwrap()).unwrap();
    assert_eq!(settings["noise_filter_us"], 5000, "{settings}");
    // Interrupted after 4 readouts (checkpoint after 3), resumed: the same bytes. Dense E2P and the
    // arbiter, since a sparse run recomputes its first step after a resumption densely (E2pState).
    let (whole, cut) = (dir.path().join("whole"), dir.path().join("cut"));
    let args = [
        "fuse",
        rec,
        "--method",
        "e2p,arbiter",
        "--noise-filter-ms",
        "5",
        "--checkpoint-every",
        "3",
    ];
    run_ok(&args, &whole);
    assert_resumes_to_the_same_bytes(
        &args,
        &whole,
        &cut,
        "4",
        &[
            "e2p/intensity.npy",
            "e2p/dolp.npy",
            "arbiter/aolp.npy",
            "arbiter/weight.npy",
        ],
    );
}

/// Simulates `scene` for `seconds` with `seed` into an E2PD file in `dir`.
fn simulate_h5(dir: &Path, scene: &str, seconds: &str, seed: &str) -> std::path::PathBuf {
    let h5 = dir.join(format!("{scene}.h5"));
    let o = polfuse()
        .args([
            "simulate",
            "--scene",
            scene,
            "--seconds",
            seconds,
            "--seed",
            seed,
            "--out",
        ])
        .arg(&h5)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    h5
}

/// `args` killed after `abort` readouts into `cut`, then resumed there.
fn abort_and_resume(args: &[&str], cut: &Path, abort: &str) {
    let o = polfuse()
        .args(args)
        .args(["--abort-after", abort, "--out"])
        .arg(cut)
        .output()
        .unwrap();
    assert!(!o.status.success(), "the run was not stopped");
    let o = polfuse()
        .args(args)
        .args(["--resume", "--out"])
        .arg(cut)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `args` (already run into `whole`) killed after `abort` readouts into `cut` and resumed there give
/// the same bytes in `files`.
fn assert_resumes_to_the_same_bytes(args: &[&str], whole: &Path, cut: &Path, abort: &str, files: &[&str]) {
    abort_and_resume(args, cut, abort);
    for f in files {
        assert_eq!(
            std::fs::read(whole.join(f)).unwrap(),
            std::fs::read(cut.join(f)).unwrap(),
            "{f}"
        );
    }
}

/// The `t_us` column of a run's readouts.csv.
fn readout_times(dir: &Path) -> Vec<i64> {
    let csv = std::fs::read_to_string(dir.join("readouts.csv")).unwrap();
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect()
}

/// `--every frames` reads out at every frame's timestamp (from the second frame: the methods that need
/// frames have none before), before the frame is taken: the frame baseline there is the previous
/// frame, as `eval FILE --protocol truth` scores it; an interrupted run resumes to the same bytes.
#[test]
fn readouts_at_the_frames_predict_each_frame_and_resume() {
    let dir = tempfile::tempdir().unwrap();
    let h5 = simulate_h5(dir.path(), "slow-pan", "0.5", "4");
    let (whole, cut, grid) = (
        dir.path().join("whole"),
        dir.path().join("cut"),
        dir.path().join("grid"),
    );
    let h5s = h5.to_str().unwrap();
    let base = [
        "fuse",
        h5s,
        "--every",
        "frames",
        "--method",
        "frames,cf,e2p,arbiter",
        "--checkpoint-every",
        "3",
    ];
    let text = run_ok(&base, &whole);
    assert!(text.contains("readouts at the frames"), "{text}");
    // The simulator's frames: every 40 ms from 20 ms, the last at 500 ms.
    let frame_times: Vec<i64> = (1..13).map(|k| 20_000 + 40_000 * k).collect();
    assert_eq!(readout_times(&whole), frame_times, "readouts at frames 1..");
    // The frame baseline at readout k is frame k − 1's polarization: readout 1 equals what a grid
    // readout just after frame 1 (and before frame 2) holds.
    run_ok(
        &["fuse", h5s, "--every", "70ms", "--method", "frames", "--seconds", "0.1"],
        &grid,
    );
    let (_, at_frames, _, _) = method(&whole.join("frames"));
    let (_, on_grid, _, _) = method(&grid.join("frames"));
    let plane = 173 * 130;
    assert_eq!(
        at_frames[plane..2 * plane],
        on_grid[..plane],
        "readout at frame 2 holds frame 1"
    );
    let files = [
        "frames/aolp.npy",
        "cf/dolp.npy",
        "e2p/intensity.npy",
        "arbiter/aolp.npy",
        "readouts.csv",
    ];
    assert_resumes_to_the_same_bytes(&base, &whole, &cut, "7", &files);
}

/// `--at FILE` reads out at the listed times that the recording reaches, each before anything at its
/// time (at a frame's time the filter has not yet taken it, as with `--every frames`), and resumes to
/// the same bytes.
#[test]
fn readouts_at_listed_times() {
    let dir = tempfile::tempdir().unwrap();
    let h5 = simulate_h5(dir.path(), "slow-pan", "0.3", "4");
    let times = dir.path().join("times.csv");
    std::fs::write(
        &times,
        "t_us,label\n# frames at 20, 60, 100 ms\n30000,a\n60000,b\n75000,c\n100000,d\n900000,e\n",
    )
    .unwrap();
    let h5s = h5.to_str().unwrap();
    let at = [
        "fuse",
        h5s,
        "--at",
        times.to_str().unwrap(),
        "--method",
        "frames,cf",
        "--checkpoint-every",
        "1",
    ];
    let (whole, cut, frames) = (
        dir.path().join("whole"),
        dir.path().join("cut"),
        dir.path().join("frames"),
    );
    run_ok(&at, &whole);
    assert_eq!(
        readout_times(&whole),
        [30000, 60000, 75000, 100000],
        "the time past the end is not read out"
    );
    run_ok(
        &[
            "fuse",
            h5s,
            "--every",
            "frames",
            "--method",
            "frames,cf",
            "--seconds",
            "0.07",
        ],
        &frames,
    );
    let (_, cf_at, _, _) = method(&whole.join("cf"));
    let (_, cf_frames, _, _) = method(&frames.join("cf"));
    let plane = 173 * 130;
    assert_eq!(
        cf_at[plane..2 * plane],
        cf_frames[..plane],
        "at 60 ms, before frame 1, as --every frames"
    );
    assert_resumes_to_the_same_bytes(
        &at,
        &whole,
        &cut,
        "3",
        &["frames/aolp.npy", "cf/dolp.npy", "readouts.csv"],
    );
    std::fs::write(&times, "30000\n20000\n").unwrap();
    let o = polfuse()
        .args(at)
        .arg("--out")
        .arg(dir.path().join("bad"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("must increase"), "{err}");
}

/// `--start` sets the grid's origin: readouts at the start plus whole intervals (here on the frame
/// times, where a frame is predicted, not copied), instead of one interval after the first item.
#[test]
fn the_grid_can_start_where_the_user_says() {
    let dir = tempfile::tempdir().unwrap();
    let h5 = simulate_h5(dir.path(), "static", "0.25", "2");
    let h5s = h5.to_str().unwrap();
    let (aligned, plain) = (dir.path().join("aligned"), dir.path().join("shifted"));
    run_ok(
        &["fuse", h5s, "--method", "frames", "--every", "40ms", "--start", "20000"],
        &aligned,
    );
    // The readout at 20 ms comes before frame 0 and has nothing to show.
    assert_eq!(readout_times(&aligned)[..5], [60000, 100000, 140000, 180000, 220000]);
    // Any origin, before the recording included: the grid passes through it.
    run_ok(
        &[
            "fuse", h5s, "--method", "frames", "--every", "40ms", "--start", "-35000",
        ],
        &plain,
    );
    assert_eq!(readout_times(&plain)[..3], [45000, 85000, 125000]);
    let o = polfuse()
        .args(["fuse", h5s, "--every", "frames", "--start", "0", "--out"])
        .arg(dir.path().join("bad"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--start"), "{err}");
}

/// `--e2p-mask`: E2P is computed only where the arbiter gave it weight (every tile at the exploration
/// steps), readouts.csv says how many tiles each step computed, and settings.json records the mask. An
/// interrupted run resumes to the same bytes: the checkpoint does not hold the intermediates that
/// masked tiles keep, so a restored E2P computes every tile on its first step, and `fuse` delays a due
/// checkpoint (every 3 readouts here) to a readout after which the next step explores (every 4th), where
/// the uninterrupted run computes every tile too.
#[test]
fn the_arbiter_mask_skips_e2p_tiles_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let (whole, cut) = (dir.path().join("whole"), dir.path().join("cut"));
    let base = [
        "fuse",
        "--seconds",
        "0.6",
        "--checkpoint-every",
        "3",
        "--e2p-mask",
        "0.05",
        "--e2p-explore-every",
        "4",
    ];
    run_ok(&base, &whole);
    let csv = std::fs::read_to_string(whole.join("readouts.csv")).unwrap();
    let rows: Vec<(usize, usize)> = csv
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<usize> = l.split(',').skip(3).map(|v| v.parse().unwrap()).collect();
            (f[0], f[1])
        })
        .collect();
    assert!(rows.len() >= 10, "{csv}");
    for (k, &(computed, total)) in rows.iter().enumerate() {
        if k % 4 == 0 {
            assert_eq!(computed, total, "readout {k} explores: {csv}");
        }
    }
    assert!(rows.iter().any(|&(c, t)| c < t), "some step skipped tiles: {csv}");
    let settings = std::fs::read_to_string(whole.join("settings.json")).unwrap();
    assert!(
        settings.contains("\"min_weight\": 0.05") && settings.contains("\"explore_every\": 4"),
        "{settings}"
    );
    // Due after readouts 3 and 6, written after 4 (the next step explores); killed after 7.
    assert_resumes_to_the_same_bytes(
        &base,
        &whole,
        &cut,
        "7",
        &[
            "arbiter/dolp.npy",
            "arbiter/aolp.npy",
            "e2p/dolp.npy",
            "e2p/intensity.npy",
            "readouts.csv",
        ],
    );
}
