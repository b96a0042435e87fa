//! The writer contract beside the reader's: [`RecordingWriter`] takes a recording's [`Item`]s in time
//! order and lays them out as its format expects; [`RecordingWriter::finish`] makes the file appear,
//! atomically. What a format cannot hold is dropped as the format's own tools do: AEDAT 4 and AEDAT
//! 2.0 keep no ground truth, and E2PD keeps truth at the frame times only.

use super::aedat2::Aedat2Writer;
use super::aedat4::Aedat4Writer;
use super::e2pd::E2pdWriter;
use crate::error::Result;
use crate::recording::Item;

/// A recording being written.
pub trait RecordingWriter {
    /// Adds the next item (events, a frame, truth) in time order.
    fn write_item(&mut self, item: &Item) -> Result<()>;

    /// Writes what is held and moves the file into place.
    fn finish(self: Box<Self>) -> Result<()>;

    /// Adds the simulator's labels of the events written last (one code per event, see
    /// [`super::e2pd::read_event_labels`]); false where the format keeps none (only E2PD does).
    fn write_event_labels(&mut self, _labels: &[u8]) -> bool {
        false
    }
}

impl RecordingWriter for Aedat4Writer {
    fn write_item(&mut self, item: &Item) -> Result<()> {
        match item {
            Item::Events(b) => self.write_events(b),
            // A header that declares no bit depth makes samples read back as full 16-bit ones:
            // frames of 9 to 15 bits are scaled up to keep their brightness.
            Item::Frame(f) if self.declared_bit_depth().is_none() && f.bit_depth > 8 && f.bit_depth < 16 => {
                let s = 16 - f.bit_depth;
                let mut wide = f.clone();
                wide.bit_depth = 16;
                wide.pixels.iter_mut().for_each(|v| *v <<= s);
                self.write_frame(&wide)
            }
            Item::Frame(f) => self.write_frame(f),
            Item::Truth(_) => Ok(()),
        }
    }

    fn finish(self: Box<Self>) -> Result<()> {
        Aedat4Writer::finish(*self)
    }
}

impl RecordingWriter for Aedat2Writer {
    fn write_item(&mut self, item: &Item) -> Result<()> {
        match item {
            Item::Events(b) => self.write_events(b),
            Item::Frame(f) => self.write_frame(f),
            Item::Truth(_) => Ok(()),
        }
    }

    fn finish(self: Box<Self>) -> Result<()> {
        Aedat2Writer::finish(*self)
    }
}

impl RecordingWriter for E2pdWriter {
    fn write_item(&mut self, item: &Item) -> Result<()> {
        match item {
            Item::Events(b) => self.write_events(b),
            Item::Frame(f) => self.write_frame(f),
            Item::Truth(t) if self.last_frame_us() == Some(t.timestamp_us) => self.write_truth(t),
            Item::Truth(_) => Ok(()),
        }
    }

    fn finish(self: Box<Self>) -> Result<()> {
        E2pdWriter::finish(*self)
    }

    fn write_event_labels(&mut self, labels: &[u8]) -> bool {
        E2pdWriter::write_event_labels(self, labels);
        true
    }
}
