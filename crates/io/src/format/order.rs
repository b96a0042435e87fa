//! Merges event batches and late-arriving frames into one time-ordered item stream.
//!
//! Recorders write a frame only after its readout, so a frame whose exposure midpoint is T usually arrives
//! after events later than T. The orderer holds events back until it knows where each frame belongs: a
//! frame is released once an event at or after its timestamp has been seen (or the input ends, or the
//! frame is older than `max_lag_us` behind the newest input); events are released up to the oldest held
//! frame, or up to `max_lag_us` behind the newest event when no frame is held. Memory is bounded by the
//! event rate times `max_lag_us`.
//!
//! A frame that arrives after later events were already released is emitted anyway (never dropped)
//! and counted; when the input ends the orderer warns once, with the count and the file.

use crate::event::EventBatch;
use crate::frame::Frame;
use crate::recording::Item;
use std::collections::VecDeque;
use std::path::PathBuf;

/// Default lag bound: how far behind the newest event a frame may still arrive, µs.
pub const DEFAULT_MAX_LAG_US: i64 = 500_000;

enum Held {
    Frame(Frame),
}

impl Held {
    fn t(&self) -> i64 {
        match self {
            Held::Frame(f) => f.timestamp_us,
        }
    }
}

/// See the module documentation.
pub struct TimeOrderer {
    /// Pending events as pushed, oldest first; released whole when possible (no copy).
    chunks: VecDeque<EventBatch>,
    held: VecDeque<Held>,
    max_lag_us: i64,
    max_batch: usize,
    newest_event_t: Option<i64>,
    released_until: i64,
    late_frames: u64,
    source: PathBuf,
    reported: bool,
}

impl TimeOrderer {
    /// An orderer for the file `source` (named in its warning) releasing at most `max_batch` events per item.
    pub fn new(source: impl Into<PathBuf>, max_lag_us: i64, max_batch: usize) -> Self {
        Self {
            chunks: VecDeque::new(),
            held: VecDeque::new(),
            max_lag_us: max_lag_us.max(0),
            max_batch: max_batch.max(1),
            newest_event_t: None,
            released_until: i64::MIN,
            late_frames: 0,
            source: source.into(),
            reported: false,
        }
    }

    /// Last event timestamp pushed so far.
    pub fn newest_event_t(&self) -> Option<i64> {
        self.newest_event_t
    }

    /// Frames that arrived after events later than them had already been released (emitted anyway).
    #[cfg(test)]
    pub fn late_frames(&self) -> u64 {
        self.late_frames
    }

    /// Adds time-ordered events; the caller guarantees they do not go back before earlier pushes.
    pub fn push_events(&mut self, batch: EventBatch) {
        if batch.is_empty() {
            return;
        }
        self.newest_event_t = batch.last_t();
        self.chunks.push_back(batch);
    }

    fn first_event_t(&self) -> Option<i64> {
        self.chunks.front().and_then(EventBatch::first_t)
    }

    /// Adds a frame; frames must be pushed in timestamp order.
    pub fn push_frame(&mut self, frame: Frame) {
        self.push_held(Held::Frame(frame));
    }

    fn push_held(&mut self, h: Held) {
        if h.t() < self.released_until {
            self.late_frames += 1;
        }
        // Keep held items sorted (stable for equal timestamps).
        let t = h.t();
        let at = self.held.iter().rposition(|x| x.t() <= t).map_or(0, |i| i + 1);
        self.held.insert(at, h);
    }

    /// Next releasable item. With `finished`, everything left is released.
    pub fn pop(&mut self, finished: bool) -> Option<Item> {
        let item = self.next(finished);
        if item.is_none() && finished && self.late_frames > 0 && !self.reported {
            self.reported = true;
            tracing::warn!(
                "{}: {} frame(s) arrived after events later than them had been released (the file stores \
                 its streams more than the {} ms reorder window apart); they were emitted out of place",
                self.source.display(),
                self.late_frames,
                self.max_lag_us / 1000
            );
        }
        item
    }

    fn next(&mut self, finished: bool) -> Option<Item> {
        let newest = self.newest_event_t.unwrap_or(i64::MIN);
        if let Some(front_t) = self.held.front().map(Held::t) {
            let releasable = finished || newest >= front_t || newest.saturating_sub(front_t) > self.max_lag_us;
            // Events before the held frame can always go first.
            if self.first_event_t().is_some_and(|t| t < front_t) {
                return Some(self.release_before(front_t));
            }
            if releasable {
                let h = self.held.pop_front().expect("front exists");
                self.released_until = self.released_until.max(h.t());
                return Some(match h {
                    Held::Frame(f) => Item::Frame(f),
                });
            }
            return None;
        }
        if self.chunks.is_empty() {
            return None;
        }
        if finished {
            return Some(self.release_before(i64::MAX));
        }
        let bound = newest.saturating_sub(self.max_lag_us);
        if self.first_event_t().is_some_and(|t| t < bound) {
            return Some(self.release_before(bound));
        }
        None
    }

    /// Releases up to `max_batch` events with t < `bound` from the oldest chunk (one must exist).
    fn release_before(&mut self, bound: i64) -> Item {
        let front = self.chunks.front_mut().expect("a pending chunk");
        let out = if front.last_t().is_some_and(|t| t < bound) && front.len() <= self.max_batch {
            self.chunks.pop_front().expect("a pending chunk")
        } else {
            let n = front.t.partition_point(|&t| t < bound).min(self.max_batch);
            front.split_first(n)
        };
        if self.chunks.front().is_some_and(EventBatch::is_empty) {
            self.chunks.pop_front();
        }
        if let Some(t) = out.last_t() {
            self.released_until = self.released_until.max(t + 1);
        }
        Item::Events(out)
    }

    /// True when nothing is held.
    #[cfg(test)]
    pub fn is_empty(&self) -> bool {
        self.chunks.is_empty() && self.held.is_empty()
    }
}

/// What a reader whose events and frames come from two separate time-sorted sources emits next.
pub(crate) enum MergeStep {
    Events(EventBatch),
    Frame,
    End,
}

/// Events before the next frame go first (at most `max_batch` at once), then the frame. After a
/// failure (`failed`), only frames up to the last good event time are still delivered.
pub(crate) fn merge_next(
    pending: &mut EventBatch,
    next_frame_t: Option<i64>,
    failed: bool,
    last_good_t: Option<i64>,
    max_batch: usize,
) -> MergeStep {
    let frame_t = next_frame_t.filter(|&f| !failed || last_good_t.is_some_and(|t| f <= t));
    let bound = frame_t.unwrap_or(i64::MAX);
    if pending.first_t().is_some_and(|t| t < bound) {
        let n = pending.t.partition_point(|&t| t < bound).min(max_batch);
        return MergeStep::Events(pending.split_first(n));
    }
    if frame_t.is_some() {
        MergeStep::Frame
    } else {
        MergeStep::End
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Event;

    fn ev(ts: &[i64]) -> EventBatch {
        ts.iter()
            .map(|&t| Event {
                t,
                x: 0,
                y: 0,
                polarity: true,
            })
            .collect()
    }

    fn frame(t: i64) -> Frame {
        Frame::new(1, 1, 8, t, t, vec![0]).unwrap()
    }

    fn drain(o: &mut TimeOrderer, finished: bool) -> Vec<String> {
        let mut v = Vec::new();
        while let Some(i) = o.pop(finished) {
            v.push(match i {
                Item::Events(b) => format!("e{:?}", b.t),
                Item::Frame(f) => format!("f{}", f.timestamp_us),
                Item::Truth(t) => format!("g{}", t.timestamp_us),
            });
        }
        v
    }

    #[test]
    fn late_frame_is_placed_between_events() {
        let mut o = TimeOrderer::new("t", 1000, 1 << 20);
        o.push_events(ev(&[1, 5, 10, 20]));
        o.push_frame(frame(7));
        o.push_events(ev(&[30]));
        assert_eq!(drain(&mut o, false), vec!["e[1, 5]", "f7"]);
        assert_eq!(drain(&mut o, true), vec!["e[10, 20]", "e[30]"]);
        assert_eq!(o.late_frames(), 0);
    }

    #[test]
    fn events_wait_for_lag_without_frames() {
        let mut o = TimeOrderer::new("t", 100, 1 << 20);
        o.push_events(ev(&[0, 50, 120, 300]));
        assert_eq!(drain(&mut o, false), vec!["e[0, 50, 120]"]);
        assert_eq!(drain(&mut o, true), vec!["e[300]"]);
        assert!(o.is_empty());
    }

    #[test]
    fn frame_waits_for_an_event_at_or_after_it() {
        let mut o = TimeOrderer::new("t", 1000, 1 << 20);
        o.push_events(ev(&[1, 2]));
        o.push_frame(frame(5));
        assert_eq!(drain(&mut o, false), vec!["e[1, 2]"]);
        o.push_events(ev(&[5]));
        assert_eq!(drain(&mut o, false), vec!["f5"]);
    }

    #[test]
    fn batches_are_limited() {
        let mut o = TimeOrderer::new("t", 0, 2);
        o.push_events(ev(&[1, 2, 3, 4, 5]));
        assert_eq!(drain(&mut o, true), vec!["e[1, 2]", "e[3, 4]", "e[5]"]);
    }

    #[test]
    fn frame_later_than_released_events_is_counted() {
        let mut o = TimeOrderer::new("t", 10, 1 << 20);
        o.push_events(ev(&[0, 100]));
        assert_eq!(drain(&mut o, false), vec!["e[0]"]);
        o.push_frame(frame(-5));
        assert_eq!(o.late_frames(), 1);
        assert_eq!(drain(&mut o, true), vec!["f-5", "e[100]"]);
    }
}
