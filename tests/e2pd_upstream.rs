//! E2PD as upstream E2P makes and reads it. A file laid out as upstream's `my_merge_h5.py` writes one
//! (`tests/data/e2pd_upstream_fixture.py`: y flipped, `/frame_idx` from a binary search that lands
//! inside the runs of events at the frame times, chunked datasets, no `source`) gives upstream's
//! between-frames windows and upstream's V16 outputs; `convert` keeps such a file's indices and gives
//! the same bytes when a file is converted again; and the files polfuse writes open in a loader that
//! makes upstream's checks (`tests/upstream_loader.py`, with h5py).

use polfuse::io::testing::{events_before_frames, read_npy};
use std::path::{Path, PathBuf};
use std::process::Command;

fn polfuse() -> Command {
    Command::new(env!("CARGO_BIN_EXE_polfuse"))
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

/// What the fixture script printed: its `/frame_idx`, and where the first event at each frame's time
/// is (numpy's searchsorted-left, which polfuse used before it followed the stored indices).
const FRAME_IDX: [usize; 5] = [434, 1669, 2905, 4164, 5424];
const RUN_STARTS: [usize; 5] = [399, 1647, 2888, 4145, 5397];

fn run(cmd: &mut Command) -> String {
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Upstream's raw output and polfuse's value to the same encoding.
type Encode = fn(f64, f64) -> (f64, f64);

/// `reconstruct --window between-frames --no-trailing-window` on the fixture: one window per frame
/// with exactly the events `/frame_idx` assigns it, and for the frames but the last (upstream's
/// loader has one item fewer than frames) V16's outputs, post-processed as upstream does (AoLP and
/// DoLP clipped to [0, 1]), equal to what upstream's code computed, within 2e-5.
#[test]
fn upstream_windows_and_v16_outputs_on_a_my_merge_h5_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    run(polfuse()
        .arg("reconstruct")
        .arg(data("e2pd_upstream.h5"))
        .args(["--window", "between-frames", "--no-trailing-window", "--out"])
        .arg(&out));
    let csv = std::fs::read_to_string(out.join("windows.csv")).unwrap();
    let counts: Vec<usize> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(3).unwrap().parse().unwrap())
        .collect();
    let want = |bounds: &[usize]| -> Vec<usize> {
        let mut prev = 0;
        bounds
            .iter()
            .map(|&b| {
                let n = b - prev;
                prev = b;
                n
            })
            .collect()
    };
    assert_eq!(counts, want(&FRAME_IDX), "events per window follow /frame_idx");
    assert_ne!(counts, want(&RUN_STARTS), "the fixture tells the two rules apart");

    // Upstream's raw output and polfuse's value, both as upstream post-processes them: intensity
    // as is, AoLP and DoLP clipped to [0, 1] (polfuse's AoLP is in radians, π·a − π/2).
    let quantities: [(&str, Encode); 3] = [
        ("intensity", |u, g| (u, g)),
        ("aolp", |u, g| {
            (
                u.clamp(0.0, 1.0),
                (g + std::f64::consts::FRAC_PI_2) / std::f64::consts::PI,
            )
        }),
        ("dolp", |u, g| (u.clamp(0.0, 1.0), g)),
    ];
    let mut worst: f64 = 0.0;
    for (name, encode) in quantities {
        let (up_shape, up) = read_npy(&data(&format!("e2pd_upstream_v16_{name}.npy")));
        let (shape, got) = read_npy(&out.join(format!("{name}.npy")));
        assert_eq!(shape[1..], up_shape[1..], "{name}: macro-pixel grid");
        assert_eq!(
            shape[0],
            up_shape[0] + 1,
            "{name}: one window per frame, upstream one fewer"
        );
        for (k, (&u, &g)) in up.iter().zip(&got).enumerate() {
            let (want, got) = encode(u, g);
            let e = (want - got).abs();
            assert!(e <= 2e-5, "{name}[{k}]: polfuse {got} against upstream's {want}");
            worst = worst.max(e);
        }
    }
    eprintln!("largest difference from upstream's V16 outputs: {worst:.2e}");
}

/// `convert` of E2PD keeps the file's `/frame_idx` (upstream's, inside the runs) and its origin, so a
/// converted file converted again is byte-identical, with truth, for upstream's layout and polfuse's.
#[test]
fn convert_round_trips_of_e2pd_are_byte_identical() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim.h5");
    run(polfuse()
        .args(["simulate", "--scene", "polarized-objects", "--seconds", "0.3", "--out"])
        .arg(&sim));
    for input in [sim, data("e2pd_upstream.h5")] {
        let (a, b) = (dir.path().join("a.h5"), dir.path().join("b.h5"));
        run(polfuse().arg("convert").arg(&input).arg(&a));
        run(polfuse().arg("convert").arg(&a).arg(&b));
        let (bytes_a, bytes_b) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        assert!(bytes_a == bytes_b, "{}: converted twice, other bytes", input.display());
        assert_eq!(
            events_before_frames(&a, 1 << 16),
            events_before_frames(&input, 1 << 16),
            "{}: frames where the input had them",
            input.display()
        );
        if input.ends_with("sim.h5") {
            assert!(
                std::fs::read(&input).unwrap() == bytes_a,
                "simulate's file converted: other bytes"
            );
        }
    }
    assert_eq!(events_before_frames(&data("e2pd_upstream.h5"), 1 << 16), FRAME_IDX);
}

/// The files polfuse writes (`simulate`, and `convert` of the embedded AEDAT 4 sample and of the
/// upstream-layout fixture) pass the checks upstream's loader makes: a `source` that `str.index`
/// accepts, `sensor_resolution`, dataset shapes and dtypes, `/frame_idx` windows within the events
/// at each frame's time, truth on the macro-pixel grid; where PyTorch is installed, voxel grids, a
/// 112 crop and V16 steps too.
#[test]
fn polfuse_written_e2pd_opens_as_upstreams_loader_opens_it() {
    let Some(python) = polfuse::io::testing::h5py_python() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (sim, sample, fixture) = (
        dir.path().join("sim.h5"),
        dir.path().join("sample.h5"),
        dir.path().join("fixture.h5"),
    );
    run(polfuse()
        .args(["simulate", "--scene", "slow-pan", "--seconds", "0.3", "--out"])
        .arg(&sim));
    let aedat = dir.path().join("sample.aedat4");
    std::fs::write(&aedat, polfuse::sample::BYTES).unwrap();
    run(polfuse().arg("convert").arg(&aedat).arg(&sample));
    run(polfuse().arg("convert").arg(data("e2pd_upstream.h5")).arg(&fixture));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/upstream_loader.py");
    let stdout = run(Command::new(&python).arg(script).args([&sim, &sample, &fixture]));
    eprint!("{stdout}");
    assert_eq!(stdout.lines().count(), 3, "{stdout}");
    assert!(
        stdout.contains("260x346, truth ['aolp', 'dolp', 'intensity']"),
        "{stdout}"
    );
    assert!(stdout.contains("fixture.h5: 4 items"), "{stdout}");
}
