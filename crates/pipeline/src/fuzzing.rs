//! The bodies of the pipeline's fuzz targets (`fuzz/`), also replayed over the committed corpus by the
//! tests: whatever the bytes, a checkpoint snapshot or a thresholds file gives a clear error or a state
//! that then runs, and never a panic or an allocation beyond what the input justifies.

use crate::fuse::{Fuser, FuserConfig, GridState};
use polfuse_e2p::nets::e2p::E2pState;
use polfuse_fusion::{Arbiter, ArbiterConfig, Candidate, CfConfig, ComplementaryFilter, Thresholds};
use polfuse_io::output::snapshot::{SnapshotReader, SnapshotWriter};
use polfuse_io::{Event, EventBatch, Frame, MosaicLayout, PolarizationImage, SensorGeometry};
use std::path::Path;

/// The small sensor the targets run on.
pub const GEOMETRY: SensorGeometry = SensorGeometry { width: 16, height: 12 };

const CANDIDATES: [Candidate; 3] = [Candidate::Frames, Candidate::Filter, Candidate::E2p];

fn fuser() -> Fuser {
    let config = FuserConfig {
        noise_window_us: Some(2_000),
        ..FuserConfig::default()
    };
    Fuser::new(GEOMETRY, MosaicLayout::E2P, config).expect("a valid configuration")
}

fn arbiter() -> Arbiter {
    Arbiter::new(GEOMETRY, MosaicLayout::E2P, &CANDIDATES, ArbiterConfig::default()).expect("valid")
}

fn frame(t: i64, k: usize) -> Frame {
    let px = (0..GEOMETRY.pixels())
        .map(|i| (100 + (i * 37 + k * 11) % 600) as u16)
        .collect();
    Frame::new(GEOMETRY.width, GEOMETRY.height, 10, t - 500, t + 500, px).expect("valid")
}

fn events(t0: i64, n: usize) -> EventBatch {
    let mut b = EventBatch::new();
    for k in 0..n {
        b.push(Event {
            t: t0 + 10 * k as i64,
            x: (k * 5 % GEOMETRY.width as usize) as u16,
            y: (k * 3 % GEOMETRY.height as usize) as u16,
            polarity: k % 3 != 0,
        });
    }
    b
}

/// A valid snapshot of everything [`restore_all`] reads, in its order: a fuser (frames and filter,
/// with its noise filter) after two frames and events, a grid state, an arbiter with evidence and a
/// fresh E2P state (the seed of the `checkpoint_state` corpus).
pub fn snapshot_seed() -> Vec<u8> {
    let mut f = fuser();
    let mut a = arbiter();
    let mut w = SnapshotWriter::new();
    for k in 0..3 {
        let t = 40_000 * k as i64 + 20_000;
        f.events(&events(t - 19_000, 200)).expect("in order");
        a.events(&events(t - 19_000, 200)).expect("in order");
        let img = PolarizationImage::zeros(8, 6);
        a.observe(&frame(t, k), &[Some(&img), Some(&img), Some(&img)])
            .expect("valid");
        f.frame(frame(t, k)).expect("in order");
    }
    f.save(&mut w);
    GridState {
        at: 100_000,
        next: 150_000,
        end: 1_000_000,
        written: 3,
    }
    .save(&mut w);
    a.save(&mut w);
    E2pState::default().save(&mut w);
    w.into_bytes()
}

/// Restores `data` as [`snapshot_seed`] lays it out, running each restored part on a little more
/// input; returns the errors' messages.
pub fn restore_all(data: &[u8]) -> Vec<String> {
    let path = Path::new("x.checkpoint");
    let mut errors = Vec::new();
    let mut r = match SnapshotReader::new(path, data) {
        Ok(r) => r,
        Err(e) => return vec![e.to_string()],
    };
    let mut f = fuser();
    if let Err(e) = f.restore(&mut r) {
        return vec![e.to_string()];
    }
    for t in [0, 130_000, 1 << 40] {
        if let Err(e) = f.readout(t, true) {
            errors.push(e.to_string());
        }
    }
    let more = [f.events(&events(1 << 41, 50)).err(), f.frame(frame(1 << 42, 4)).err()];
    errors.extend(more.into_iter().flatten().map(|e| e.to_string()));
    if let Err(e) = GridState::restore(&mut r) {
        errors.push(e.to_string());
        return errors;
    }
    let mut a = arbiter();
    if let Err(e) = a.restore(&mut r) {
        errors.push(e.to_string());
        return errors;
    }
    let img = PolarizationImage::zeros(8, 6);
    let est = [Some(&img), Some(&img), Some(&img)];
    let (mut weights, mut out) = (Vec::new(), PolarizationImage::zeros(8, 6));
    let ran = [
        a.events(&events(1 << 41, 50)).err(),
        a.observe(&frame(1 << 42, 5), &est).err(),
        a.blend(1 << 42, &est, &mut weights, &mut out).err(),
    ];
    errors.extend(ran.into_iter().flatten().map(|e| e.to_string()));
    if let Err(e) = E2pState::restore(&mut r) {
        errors.push(e.to_string());
    }
    errors
}

/// A thresholds file's bytes (as text, lossily): parsed, validated for the small sensor and, when
/// valid, run in a complementary filter over a frame, events and a readout; returns the error's
/// message.
pub fn thresholds(data: &[u8]) -> Option<String> {
    let path = Path::new("x.json");
    let text = String::from_utf8_lossy(data);
    let run = || -> crate::Result<()> {
        let thresholds = Thresholds::from_json(path, &text)?;
        let config = CfConfig {
            thresholds,
            ..CfConfig::default()
        };
        let mut cf = ComplementaryFilter::new(GEOMETRY, config)?;
        cf.frame(&frame(20_000, 0))?;
        cf.events(&events(21_000, 300))?;
        let mut out = Vec::new();
        cf.readout_log(30_000, &mut out)?;
        Ok(())
    };
    run().err().map(|e| e.to_string())
}
