//! Deterministic test patterns for tests, fuzz seeds and benchmarks: a pseudo-random but reproducible
//! recording with time-ordered events and frames. This is not a sensor model (see `polfuse-sim`).

use crate::event::{Event, EventBatch};
use crate::frame::Frame;
use crate::geometry::SensorGeometry;

/// A small xorshift generator, stable across platforms and releases.
#[derive(Debug, Clone)]
pub struct XorShift(u64);

impl XorShift {
    /// A generator from `seed` (any value, 0 included).
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0 = x;
        x
    }

    /// Uniform in `0..n`.
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n.max(1)
    }

    /// Uniform in [0, 1), from the top 53 bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A standard normal draw (Box–Muller, two uniforms).
    pub fn gauss(&mut self) -> f64 {
        let u = self.uniform().max(1e-12);
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * self.uniform()).cos()
    }
}

/// `n_events` events over `[t0, t0 + span_us)` and `n_frames` frames of `bit_depth` bits spread over the
/// same span (exposure `exposure_us`, stamped at mid-exposure).
#[allow(clippy::too_many_arguments)] // a flat call reads best at the many test call sites
pub fn pattern(
    geometry: SensorGeometry,
    t0: i64,
    span_us: i64,
    n_events: usize,
    n_frames: usize,
    bit_depth: u8,
    exposure_us: i64,
    seed: u64,
) -> (EventBatch, Vec<Frame>) {
    let mut r = XorShift::new(seed);
    let mut ts: Vec<i64> = (0..n_events)
        .map(|_| t0 + r.below(span_us.max(1) as u64) as i64)
        .collect();
    ts.sort_unstable();
    let events = ts
        .into_iter()
        .map(|t| Event {
            t,
            x: r.below(geometry.width as u64) as u16,
            y: r.below(geometry.height as u64) as u16,
            polarity: r.below(2) == 1,
        })
        .collect();
    let max = (1u64 << bit_depth) - 1;
    let frames = (0..n_frames)
        .map(|k| {
            let mid = t0 + (k as i64 * span_us) / n_frames.max(1) as i64 + exposure_us / 2;
            let px = (0..geometry.pixels()).map(|_| r.below(max + 1) as u16).collect();
            Frame::new(
                geometry.width,
                geometry.height,
                bit_depth,
                mid - exposure_us / 2,
                mid - exposure_us / 2 + exposure_us,
                px,
            )
            .expect("valid pattern frame")
        })
        .collect();
    (events, frames)
}

/// The shared fixtures folder (`shared/fixtures` beside the checkout), found from a crate's manifest
/// folder. When it is absent, tests must say so rather than pass silently: this prints a note, and
/// panics under CI (`CI` set), which always has the fixtures.
pub fn shared_fixtures(manifest_dir: &str) -> Option<std::path::PathBuf> {
    let start = std::path::Path::new(manifest_dir);
    if let Some(p) = start
        .ancestors()
        .map(|a| a.join("shared/fixtures"))
        .find(|p| p.is_dir())
    {
        return Some(p);
    }
    if std::env::var_os("CI").is_some() {
        panic!(
            "shared fixtures not found above {} (CI must have them)",
            start.display()
        );
    }
    eprintln!(
        "NOTE: shared fixtures not found above {}: this fixture test checks nothing on this machine",
        start.display()
    );
    None
}

/// Reads a little-endian `.npy` array of f32, u8 or i64 as f64 values with its shape (test oracle files).
pub fn read_npy(path: &std::path::Path) -> (Vec<usize>, Vec<f64>) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&b[..6], b"\x93NUMPY", "{} is not a .npy file", path.display());
    let (hlen, start) = if b[6] == 1 {
        (u16::from_le_bytes([b[8], b[9]]) as usize, 10)
    } else {
        (u32::from_le_bytes([b[8], b[9], b[10], b[11]]) as usize, 12)
    };
    let header = String::from_utf8_lossy(&b[start..start + hlen]).into_owned();
    let data = &b[start + hlen..];
    let shape = header
        .split("'shape': (")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .unwrap_or("")
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    let vals = if header.contains("'<f4'") {
        data.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64)
            .collect()
    } else if header.contains("'|u1'") {
        data.iter().map(|&v| v as f64).collect()
    } else if header.contains("'<i8'") {
        data.chunks_exact(8)
            .map(|c| i64::from_le_bytes(c.try_into().expect("8 bytes")) as f64)
            .collect()
    } else {
        panic!("{}: unsupported .npy dtype in {header}", path.display())
    };
    (shape, vals)
}

/// A Python that imports `modules` for an interoperability test: the interpreter the variable `var`
/// names when set (`.ci/run` points it at its virtual environment), else `python3`. None, with a
/// note, when there is none; a failure when `var` or `CI` is set, where the test was asked for.
fn python_with(var: &str, modules: &str, install: &str) -> Option<std::path::PathBuf> {
    let asked = std::env::var_os(var);
    let python = asked.clone().unwrap_or_else(|| "python3".into());
    let ok = std::process::Command::new(&python)
        .args(["-c", &format!("import {modules}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        return Some(python.into());
    }
    let msg = format!(
        "{} cannot import {modules} ({install}, or set {var})",
        std::path::Path::new(&python).display()
    );
    if asked.is_some() || std::env::var_os("CI").is_some() {
        panic!("{msg}: it was asked for ({var} or CI set)");
    }
    eprintln!("NOTE: {msg}: this interoperability test checks nothing on this machine");
    None
}

/// A Python that imports iniVation's `dv_processing`, for the AEDAT 4 interoperability tests
/// (`POLFUSE_DV_PYTHON`, else `python3`). None, with a note, when there is none; a failure when the
/// variable or `CI` is set.
pub fn dv_processing_python() -> Option<std::path::PathBuf> {
    python_with("POLFUSE_DV_PYTHON", "dv_processing", "pip install dv-processing")
}

/// A Python with h5py and NumPy for the tests that read polfuse's files as upstream's code does
/// (`POLFUSE_H5PY_PYTHON`, else `python3`). None, with a note, when there is none; a failure when
/// the variable or `CI` is set.
pub fn h5py_python() -> Option<std::path::PathBuf> {
    python_with("POLFUSE_H5PY_PYTHON", "h5py, numpy", "pip install h5py")
}

/// The events `path`'s reader delivers before each frame (batches of at most `max_batch` events),
/// in item order: where the frames fall in the event stream.
pub fn events_before_frames(path: &std::path::Path, max_batch: usize) -> Vec<usize> {
    let opts = crate::ReaderOptions {
        max_batch_events: max_batch,
        ..Default::default()
    };
    let mut r = crate::open(path, &opts).unwrap_or_else(|e| panic!("{e}"));
    let (mut n, mut before) = (0usize, Vec::new());
    while let Some(item) = r.next_item().unwrap_or_else(|e| panic!("{e}")) {
        match item {
            crate::Item::Events(b) => n += b.len(),
            crate::Item::Frame(_) => before.push(n),
            crate::Item::Truth(_) => {}
        }
    }
    before
}

/// An RGB PNG's width, height and samples (it must be RGB, 8 bits).
pub fn read_png_rgb(path: &std::path::Path) -> (u32, u32, Vec<u8>) {
    let f = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut r = png::Decoder::new(std::io::BufReader::new(f)).read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb, "{}", path.display());
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

/// Events and frames as `crates/io/tests/dv/dv_interop.py` dumps them: events `(t, x, y, polarity)`,
/// frames `(timestamp, exposure µs, width, height, samples)`.
pub type DvDump = (Vec<(i64, u16, u16, bool)>, Vec<(i64, i64, u16, u16, Vec<u16>)>);

/// Reads a dump folder of `dv_interop.py` (`events.bin`, `frames.bin`; layout in the script).
pub fn read_dv_dump(dir: &std::path::Path) -> DvDump {
    let ev = std::fs::read(dir.join("events.bin")).expect("events.bin");
    assert_eq!(ev.len() % 13, 0, "events.bin holds 13-byte records");
    let events = ev
        .chunks_exact(13)
        .map(|r| {
            let t = i64::from_le_bytes(r[0..8].try_into().expect("8 bytes"));
            let x = i16::from_le_bytes([r[8], r[9]]) as u16;
            let y = i16::from_le_bytes([r[10], r[11]]) as u16;
            (t, x, y, r[12] != 0)
        })
        .collect();
    let fr = std::fs::read(dir.join("frames.bin")).expect("frames.bin");
    let mut frames = Vec::new();
    let mut p = 0;
    while p < fr.len() {
        let i64_at = |q: usize| i64::from_le_bytes(fr[q..q + 8].try_into().expect("8 bytes"));
        let i32_at = |q: usize| i32::from_le_bytes(fr[q..q + 4].try_into().expect("4 bytes"));
        let (ts, exposure) = (i64_at(p), i64_at(p + 8));
        let (w, h, bpp) = (
            i32_at(p + 16) as usize,
            i32_at(p + 20) as usize,
            i32_at(p + 24) as usize,
        );
        p += 28;
        let px = &fr[p..p + w * h * bpp];
        let samples = if bpp == 1 {
            px.iter().map(|&v| v as u16).collect()
        } else {
            px.chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]])).collect()
        };
        p += w * h * bpp;
        frames.push((ts, exposure, w as u16, h as u16, samples));
    }
    (events, frames)
}
