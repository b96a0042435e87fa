//! The two loops that turn a reader's decoded data into items, written once for each family of
//! readers.
//!
//! - Packet readers (AEDAT 2.0, 3.1 and 4) decode a packet or chunk at a time into a
//!   [`TimeOrderer`], which puts late frames in their place. [`next_packet_item`] gives what the orderer
//!   can release, reads more when it has nothing, and after a read error gives every item decoded
//!   before it and then the error.
//! - Framed readers (E2PD, event_cnn HDF5, RPG text) hold events and frames apart, each in time order,
//!   and merge them. [`next_framed_item`] decodes more events when none are pending, gives the events
//!   before the next frame, then the frame; after a decoding error it gives the good events, the
//!   frames up to the last good event, and then the error, and reads nothing more.
//!
//! A reader implements [`Packets`] or [`Framed`] and its `next_item` calls the loop.

use super::order::{merge_next, MergeStep, TimeOrderer};
use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::frame::Frame;
use crate::recording::Item;

/// A packet reader's orderer, and how its reading ended.
pub(crate) struct Pump {
    /// Where decoded events and frames go.
    pub orderer: TimeOrderer,
    /// The file is read to its end, or to an error.
    finished: bool,
    /// The error reading stopped at, given after the items decoded before it.
    error: Option<Error>,
}

impl Pump {
    /// A pump at the start of a file.
    pub fn new(orderer: TimeOrderer) -> Self {
        Self {
            orderer,
            finished: false,
            error: None,
        }
    }
}

/// A reader that decodes a packet (or chunk) at a time into its [`Pump`].
pub(crate) trait Packets {
    /// Its pump.
    fn pump(&mut self) -> &mut Pump;
    /// Decodes the next packet or chunk into the pump's orderer; false at the end of the file.
    fn read_more(&mut self) -> Result<bool>;
    /// True while the orderer must not release items because more must be read first (AEDAT 4: a
    /// frame its packet table places before the events held). Asked only before the end.
    fn hold(&mut self) -> bool {
        false
    }
}

/// The next item of a [`Packets`] reader (see the module documentation).
pub(crate) fn next_packet_item(r: &mut impl Packets) -> Result<Option<Item>> {
    loop {
        let hold = !r.pump().finished && r.hold();
        let p = r.pump();
        if !hold {
            if let Some(item) = p.orderer.pop(p.finished) {
                return Ok(Some(item));
            }
        }
        if p.finished {
            return p.error.take().map_or(Ok(None), Err);
        }
        match r.read_more() {
            Ok(true) => {}
            Ok(false) => r.pump().finished = true,
            Err(e) => {
                let p = r.pump();
                p.finished = true;
                p.error = Some(e);
            }
        }
    }
}

/// A framed reader's pending events and how decoding them went.
pub(crate) struct Merge {
    /// Decoded events not yet given, in time order.
    pub pending: EventBatch,
    /// The decoding error events stopped at.
    pub error: Option<Error>,
    /// The last good event's time: after an error, frames up to it are still given.
    pub last_t: Option<i64>,
    /// Events given at most at once.
    pub max_batch: usize,
}

impl Merge {
    /// Nothing pending, for batches of at most `max_batch` events.
    pub fn new(max_batch: usize) -> Self {
        Self {
            pending: EventBatch::new(),
            error: None,
            last_t: None,
            max_batch,
        }
    }
}

/// A reader that holds its events and frames apart and merges them by time.
pub(crate) trait Framed {
    /// Its pending events.
    fn merge(&mut self) -> &mut Merge;
    /// True while events are left to decode.
    fn events_left(&self) -> bool;
    /// Decodes more events into the pending ones (called when none are pending). Events decoded
    /// before a bad one stay pending, with `last_t` at the last of them, and are given first.
    fn refill(&mut self) -> Result<()>;
    /// The time of the next frame, if any is left.
    fn next_frame_t(&self) -> Option<i64>;
    /// Reads the next frame and moves past it.
    fn take_frame(&mut self) -> Result<Frame>;
    /// After a decoding error has been given: nothing past what was delivered is read again.
    fn stop(&mut self);
    /// The reader's own choice of the next step, tried before merging by time (E2PD's frame_idx).
    fn merge_by_index(&mut self) -> Option<MergeStep> {
        None
    }
}

/// The next item of a [`Framed`] reader (see the module documentation).
pub(crate) fn next_framed_item(r: &mut impl Framed) -> Result<Option<Item>> {
    if r.merge().pending.is_empty() && r.events_left() && r.merge().error.is_none() {
        if let Err(e) = r.refill() {
            r.merge().error = Some(e);
        }
    }
    let next = r.next_frame_t();
    let step = match r.merge_by_index() {
        Some(step) => step,
        None => {
            let m = r.merge();
            merge_next(&mut m.pending, next, m.error.is_some(), m.last_t, m.max_batch)
        }
    };
    match step {
        MergeStep::Events(b) => Ok(Some(Item::Events(b))),
        MergeStep::Frame => r.take_frame().map(|f| Some(Item::Frame(f))),
        MergeStep::End => match r.merge().error.take() {
            Some(e) => {
                r.stop();
                Err(e)
            }
            None => Ok(None),
        },
    }
}
