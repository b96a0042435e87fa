//! Flags shared by every command that reads a recording.

use anyhow::Context;
use clap::Args;
use polfuse_io::format::ReaderOptions;
use polfuse_io::{MosaicLayout, Orientation, SensorGeometry};

/// How to interpret the source.
#[derive(Debug, Clone, Args)]
pub struct ReaderArgs {
    /// Polarizer layout in top-left coordinates: e2p (default; [[90,45],[135,0]]), jaer, erwv, none
    /// (plain DAVIS), or four angles a,b,c,d for [row even col even, even odd, odd even, odd odd].
    #[arg(long)]
    pub mosaic: Option<MosaicLayout>,
    /// Flips applied to event coordinates: none, x, y or xy (default: what the format implies).
    #[arg(long, value_name = "FLIP")]
    pub flip_events: Option<Orientation>,
    /// Flips applied to frames: none, x, y or xy (default: what the format implies).
    #[arg(long, value_name = "FLIP")]
    pub flip_frames: Option<Orientation>,
    /// Sensor size WxH, for files that do not state it.
    #[arg(long, value_name = "WxH")]
    pub geometry: Option<String>,
}

impl ReaderArgs {
    /// Opens `file`, or the embedded sample without one, with these settings.
    pub fn open(&self, file: Option<&std::path::Path>) -> anyhow::Result<Box<dyn polfuse_io::RecordingReader>> {
        let options = self.options()?;
        Ok(match file {
            // The reader's errors name the file already.
            Some(p) => polfuse_io::open(p, &options)?,
            None => crate::sample::open(&options).context("cannot open the embedded sample")?,
        })
    }

    /// Validated reader settings.
    pub fn options(&self) -> anyhow::Result<ReaderOptions> {
        let geometry = match &self.geometry {
            None => None,
            Some(s) => {
                let (w, h) = s.split_once(['x', 'X']).context("--geometry must look like 346x260")?;
                let w: u16 = w.trim().parse().context("--geometry width")?;
                let h: u16 = h.trim().parse().context("--geometry height")?;
                anyhow::ensure!(w > 0 && h > 0, "--geometry must be positive");
                Some(SensorGeometry { width: w, height: h })
            }
        };
        Ok(ReaderOptions {
            mosaic: self.mosaic,
            event_orientation: self.flip_events,
            frame_orientation: self.flip_frames,
            geometry,
            ..ReaderOptions::default()
        })
    }
}
