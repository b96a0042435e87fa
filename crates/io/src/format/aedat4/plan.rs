//! Reading order from the file's packet table.
//!
//! AEDAT 4 lets a writer put its streams in any order: DV's live recorder interleaves them as they
//! arrive, while dv-processing's `MonoCameraWriter` keeps the caller's order, which may be every event
//! packet first and every frame packet after. The packet table at the end of the file (FTAB) gives each
//! packet's offset, stream and time range, so the reader can visit the packets of the event stream and
//! the frame stream in time order whatever their order in the file, holding no more than one packet of
//! each at a time.

use super::packet::TableEntry;

/// The wanted streams' packets in file order, and the next of each to read.
#[derive(Debug, Clone)]
pub struct Plan {
    events: Vec<TableEntry>,
    frames: Vec<TableEntry>,
    next_event: usize,
    next_frame: usize,
}

impl Plan {
    /// Checks the table against the file and keeps the entries of `event_stream` and `frame_stream`.
    ///
    /// The table is used only when it accounts for every byte between `packets_start` and `end` (the
    /// packets, contiguous, each with its 8-byte header), so that no packet it leaves out can be lost,
    /// and when each wanted stream's time ranges are ordered. The error says what was wrong.
    pub fn new(
        table: &[TableEntry],
        packets_start: u64,
        end: u64,
        event_stream: Option<i32>,
        frame_stream: Option<i32>,
    ) -> Result<Self, String> {
        let mut sorted: Vec<&TableEntry> = table.iter().collect();
        sorted.sort_by_key(|e| e.byte_offset);
        let mut at = packets_start;
        for e in &sorted {
            if e.size < 0 || e.byte_offset != at + 8 {
                return Err(format!(
                    "a packet at byte {} (the packets are contiguous), found the table's next packet at \
                     byte {} with {} bytes",
                    at,
                    e.byte_offset.saturating_sub(8),
                    e.size
                ));
            }
            at = e.byte_offset + e.size as u64;
        }
        if at != end {
            return Err(format!(
                "packets up to byte {end}, found the table's last packet ending at byte {at}"
            ));
        }
        let stream = |id: Option<i32>| -> Result<Vec<TableEntry>, String> {
            let Some(id) = id else { return Ok(Vec::new()) };
            let v: Vec<TableEntry> = sorted.iter().filter(|e| e.stream_id == id).map(|e| **e).collect();
            for (i, w) in v.windows(2).enumerate() {
                if w[1].t_start < w[0].t_start {
                    return Err(format!(
                        "stream {id}'s packets in time order, found packet {} starting at {} after one \
                         starting at {}",
                        i + 1,
                        w[1].t_start,
                        w[0].t_start
                    ));
                }
            }
            if let Some(e) = v.iter().find(|e| e.t_end < e.t_start) {
                return Err(format!(
                    "a time range with its start before its end, found {}..{} at byte {}",
                    e.t_start, e.t_end, e.byte_offset
                ));
            }
            Ok(v)
        };
        Ok(Self {
            events: stream(event_stream)?,
            frames: stream(frame_stream)?,
            next_event: 0,
            next_frame: 0,
        })
    }

    /// The next packet to read, or None when both streams are done. A frame packet goes first when it
    /// starts no later than the next event packet, or no later than `newest_event_t` (the newest event
    /// already read: a long event packet may have run past it). `frames`: whether frames are read at all.
    pub fn next(&mut self, frames: bool, newest_event_t: Option<i64>) -> Option<TableEntry> {
        let e = self.events.get(self.next_event);
        let f = self.frames.get(self.next_frame).filter(|_| frames);
        let frame_first = match (e, f) {
            (_, None) => false,
            (None, Some(_)) => true,
            (Some(e), Some(f)) => f.t_start <= e.t_start || newest_event_t.is_some_and(|n| f.t_start <= n),
        };
        if frame_first {
            self.next_frame += 1;
            f.copied()
        } else {
            self.next_event += 1;
            e.copied()
        }
    }

    /// True when a frame packet must be read before any more items are released: it starts no later
    /// than the newest event read, so events after it may already be waiting in the orderer.
    pub fn frame_due(&self, frames: bool, newest_event_t: Option<i64>) -> bool {
        frames
            && self
                .frames
                .get(self.next_frame)
                .is_some_and(|f| newest_event_t.is_some_and(|n| f.t_start <= n))
    }

    /// Restarts at the first packet of each stream that ends at or after `t_us`.
    pub fn seek(&mut self, t_us: i64) {
        self.next_event = self
            .events
            .iter()
            .position(|e| e.t_end >= t_us)
            .unwrap_or(self.events.len());
        self.next_frame = self
            .frames
            .iter()
            .position(|e| e.t_end >= t_us)
            .unwrap_or(self.frames.len());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(offset: u64, sid: i32, size: i32, t0: i64, t1: i64) -> TableEntry {
        TableEntry {
            byte_offset: offset + 8,
            stream_id: sid,
            size,
            num_elements: 1,
            t_start: t0,
            t_end: t1,
        }
    }

    /// Events stored first and frames after, as dv-processing's writer may do.
    fn streams_apart() -> Vec<TableEntry> {
        vec![
            entry(100, 0, 10, 0, 90),
            entry(118, 0, 10, 100, 190),
            entry(136, 0, 10, 200, 290),
            entry(154, 1, 20, 50, 50),
            entry(182, 1, 20, 150, 150),
            entry(210, 2, 4, 0, 300),
        ]
    }

    #[test]
    fn visits_packets_in_time_order_whatever_the_file_order() {
        let mut p = Plan::new(&streams_apart(), 100, 222, Some(0), Some(1)).unwrap();
        let mut order = Vec::new();
        let mut newest = None;
        while let Some(e) = p.next(true, newest) {
            if e.stream_id == 0 {
                newest = Some(e.t_end);
            }
            order.push((e.stream_id, e.t_start));
        }
        assert_eq!(order, vec![(0, 0), (1, 50), (0, 100), (1, 150), (0, 200)]);
    }

    #[test]
    fn a_frame_inside_a_read_event_packet_is_due_at_once() {
        let mut p = Plan::new(&streams_apart(), 100, 222, Some(0), Some(1)).unwrap();
        let first = p.next(true, None).unwrap();
        assert_eq!(first.t_start, 0);
        assert!(p.frame_due(true, Some(first.t_end)));
        assert!(!p.frame_due(false, Some(first.t_end)));
        assert!(!p.frame_due(true, Some(40)));
    }

    #[test]
    fn skipped_frames_and_seeking() {
        let mut p = Plan::new(&streams_apart(), 100, 222, Some(0), Some(1)).unwrap();
        let mut n = 0;
        while let Some(e) = p.next(false, None) {
            assert_eq!(e.stream_id, 0);
            n += 1;
        }
        assert_eq!(n, 3);
        p.seek(120);
        assert_eq!(p.next(true, None).map(|e| (e.stream_id, e.t_start)), Some((0, 100)));
        assert_eq!(
            p.next(true, Some(190)).map(|e| (e.stream_id, e.t_start)),
            Some((1, 150))
        );
    }

    #[test]
    fn a_table_that_misses_a_packet_or_is_out_of_order_is_refused() {
        let mut t = streams_apart();
        t.remove(1);
        let e = Plan::new(&t, 100, 222, Some(0), Some(1)).unwrap_err();
        assert!(e.contains("byte 118"), "{e}");
        let e = Plan::new(&streams_apart(), 100, 230, Some(0), Some(1)).unwrap_err();
        assert!(e.contains("up to byte 230"), "{e}");
        let mut t = streams_apart();
        t[2].t_start = 10;
        let e = Plan::new(&t, 100, 222, Some(0), Some(1)).unwrap_err();
        assert!(e.contains("time order"), "{e}");
    }
}
