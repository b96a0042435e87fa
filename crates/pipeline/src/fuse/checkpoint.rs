//! Checkpoints of a [`Fuser`]: every method's state, the latest frame, the pending window and the
//! networks' last outputs, written to and read from a snapshot (`polfuse_io::output::snapshot`).

use super::Fuser;
use polfuse_io::output::snapshot::{SnapshotReader, SnapshotWriter};
use polfuse_io::{EventBatch, Frame, PolarizationImage};

impl Fuser {
    /// Writes every method's state for a checkpoint.
    pub fn save(&self, w: &mut SnapshotWriter) {
        if let Some(cf) = &self.cf {
            cf.save(w);
        }
        if let Some(a) = &self.arbiter {
            a.save(w);
        }
        for net in [&self.net, &self.firenet].into_iter().flatten() {
            net.save(w);
        }
        w.bool(self.latest.is_some());
        if let Some(f) = &self.latest {
            save_frame(f, w);
        }
        w.i64s(&self.window.t);
        w.u16s(&self.window.x);
        w.u16s(&self.window.y);
        w.bytes(&self.window.polarity.iter().map(|&p| p as u8).collect::<Vec<_>>());
        if let Some(f) = &self.noise {
            f.save(w);
        }
        // The E2P mask's inputs: the exploration clock and the last blend's weights.
        w.u64(self.steps);
        w.f32s(&self.weights);
        for out in [&self.e2p_out, &self.firenet_out] {
            w.bool(out.is_some());
            if let Some(img) = out {
                w.u64(img.width as u64);
                w.u64(img.height as u64);
                for v in [&img.intensity, &img.aolp, &img.dolp] {
                    w.f32s(v);
                }
            }
        }
    }

    /// Restores what [`Fuser::save`] wrote into a fuser made with the same settings.
    pub fn restore(&mut self, r: &mut SnapshotReader) -> crate::Result<()> {
        if let Some(cf) = &mut self.cf {
            cf.restore(r)?;
        }
        if let Some(a) = &mut self.arbiter {
            a.restore(r)?;
        }
        for net in [&mut self.net, &mut self.firenet].into_iter().flatten() {
            net.restore(r)?;
        }
        self.latest = if r.bool()? {
            let f = load_frame(r)?;
            let g = self.geometry;
            if (f.width, f.height) != (g.width, g.height) {
                let found = format!("{}x{}", f.width, f.height);
                return Err(r
                    .error(&format!("a frame of the {}x{} sensor", g.width, g.height), found)
                    .into());
            }
            Some(f)
        } else {
            None
        };
        let (t, x, y, p) = (r.i64s()?, r.u16s()?, r.u16s()?, r.bytes()?);
        for n in [x.len(), y.len(), p.len()] {
            r.expect_len("window events", n, t.len())?;
        }
        self.window = EventBatch {
            t,
            x,
            y,
            polarity: p.iter().map(|&b| b != 0).collect(),
        };
        if let Some(f) = &mut self.noise {
            f.restore(r)?;
        }
        // The arbiter's planes are recomputed from the restored estimates when next needed.
        self.planes = Default::default();
        self.steps = r.u64()?;
        let weights = r.f32s()?;
        let n = self.geometry.macro_size().0 * self.geometry.macro_size().1;
        if !(weights.is_empty() || weights.len() == n * self.arbiter_candidates().len()) {
            let want = format!("0 or {} blend weights", n * self.arbiter_candidates().len());
            return Err(r.error(&want, weights.len().to_string()).into());
        }
        self.weights = weights;
        for out in [&mut self.e2p_out, &mut self.firenet_out] {
            *out = if r.bool()? {
                let (w, h) = (r.u64()?, r.u64()?);
                // The fuser's macro-pixel grid, checked before anything is allocated for it.
                let (mw, mh) = self.geometry.macro_size();
                if (w, h) != (mw as u64, mh as u64) {
                    return Err(r
                        .error(&format!("an estimate of {mw}x{mh} macro-pixels"), format!("{w}x{h}"))
                        .into());
                }
                let (w, h) = (mw, mh);
                let mut img = PolarizationImage::zeros(w, h);
                for v in [&mut img.intensity, &mut img.aolp, &mut img.dolp] {
                    *v = r.f32s()?;
                    r.expect_len("estimate values", v.len(), w * h)?;
                }
                Some(img)
            } else {
                None
            };
        }
        Ok(())
    }
}

fn save_frame(f: &Frame, w: &mut SnapshotWriter) {
    w.u64(f.width as u64);
    w.u64(f.height as u64);
    w.u64(f.bit_depth as u64);
    for v in [f.exposure_start_us, f.exposure_end_us, f.timestamp_us] {
        w.i64(v);
    }
    w.u16s(&f.pixels);
}

fn load_frame(r: &mut SnapshotReader) -> crate::Result<Frame> {
    let (width, height, bit_depth) = (r.u64()?, r.u64()?, r.u64()?);
    let (Ok(width), Ok(height), Ok(bit_depth)) = (u16::try_from(width), u16::try_from(height), u8::try_from(bit_depth))
    else {
        let found = format!("{width}x{height}, {bit_depth} bits");
        return Err(r.error("a frame's size and bit depth", found).into());
    };
    let (exposure_start_us, exposure_end_us, timestamp_us) = (r.i64()?, r.i64()?, r.i64()?);
    let f = Frame {
        width,
        height,
        bit_depth,
        exposure_start_us,
        exposure_end_us,
        timestamp_us,
        pixels: r.u16s()?,
    };
    f.validate()?;
    Ok(f)
}
