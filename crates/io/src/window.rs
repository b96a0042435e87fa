//! Time windows over a recording: fixed duration, fixed event count, or between frames.
//!
//! Windows are half-open, `[t_start, t_end)`. Duration windows start at the first item's time and are
//! emitted even when empty (E2P is fed empty windows too); event-count windows hold exactly `n` events
//! (the last one fewer); between-frame windows end at each frame's timestamp (the E2P `between_frames`
//! protocol: window k holds the events before frame k and after frame k−1), and trailing events after
//! the last frame form a final window without a frame.

use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::format::Recording;
use crate::frame::Frame;
use crate::output::snapshot::{SnapshotReader, SnapshotWriter};
use crate::recording::{Item, Truth};

/// How to cut windows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WindowSpec {
    /// Fixed duration in µs (E2P live demo: 50,000).
    Duration(i64),
    /// Fixed number of events.
    EventCount(usize),
    /// Between consecutive frames.
    BetweenFrames,
}

impl std::str::FromStr for WindowSpec {
    type Err = Error;
    /// `between-frames`, `<N>ms`, `<N>us` or `<N>ev`.
    fn from_str(s: &str) -> Result<Self> {
        let bad = || Error::InvalidSetting(format!("window '{s}': expected between-frames, <N>ms, <N>us or <N>ev"));
        if s == "between-frames" || s == "frames" {
            return Ok(WindowSpec::BetweenFrames);
        }
        let num = |suffix: &str| {
            s.strip_suffix(suffix)
                .and_then(|v| v.parse::<i64>().ok())
                .filter(|&v| v > 0)
        };
        if let Some(v) = num("ms") {
            return v.checked_mul(1000).map(WindowSpec::Duration).ok_or_else(bad);
        }
        if let Some(v) = num("us") {
            return Ok(WindowSpec::Duration(v));
        }
        if let Some(v) = num("ev") {
            return Ok(WindowSpec::EventCount(v as usize));
        }
        Err(bad())
    }
}

/// The form [`WindowSpec`]'s parser reads back: `between-frames`, `<N>ms` for whole milliseconds,
/// else `<N>us`, and `<N>ev`.
impl std::fmt::Display for WindowSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            WindowSpec::Duration(us) if us % 1000 == 0 => write!(f, "{}ms", us / 1000),
            WindowSpec::Duration(us) => write!(f, "{us}us"),
            WindowSpec::EventCount(n) => write!(f, "{n}ev"),
            WindowSpec::BetweenFrames => f.write_str("between-frames"),
        }
    }
}

#[cfg(test)]
mod spec_tests {
    use super::WindowSpec;

    #[test]
    fn a_spec_reads_back_what_it_writes() {
        for s in ["50ms", "1500us", "20000ev", "between-frames", "1us"] {
            let w: WindowSpec = s.parse().unwrap();
            assert_eq!(w.to_string(), s);
            assert_eq!(w.to_string().parse::<WindowSpec>().unwrap(), w);
        }
        assert_eq!("frames".parse::<WindowSpec>().unwrap().to_string(), "between-frames");
        assert_eq!("2000us".parse::<WindowSpec>().unwrap().to_string(), "2ms");
    }

    #[test]
    fn a_duration_too_long_for_microseconds_is_an_error() {
        let e = format!("{}ms", i64::MAX / 10).parse::<WindowSpec>().unwrap_err();
        assert!(e.to_string().contains("expected between-frames"), "{e}");
        for bad in ["0ms", "-5ms", "ms", "5 ms", "5s", ""] {
            assert!(bad.parse::<WindowSpec>().is_err(), "{bad}");
        }
    }
}

/// One window of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Window {
    /// The window's number, from 0.
    pub index: usize,
    /// Its start, µs (inclusive).
    pub t_start: i64,
    /// Its end, µs (exclusive).
    pub t_end: i64,
    /// Its events.
    pub events: EventBatch,
    /// Frames whose timestamp lies in the window (for `BetweenFrames`: the frame that closes it).
    pub frames: Vec<Frame>,
    /// Truth samples in the window.
    pub truth: Vec<Truth>,
}

/// Where a run of windows stands after the window it returned last, to continue it exactly later (a
/// checkpoint): the next window's number and start, and the newest item time consumed, with how many
/// events, frames and truth samples of that very time were consumed. Items of one timestamp can fall
/// in two windows (an event count reached mid-microsecond, events stamped with the closing frame's
/// time), so a time alone would not say where to go on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Position {
    /// The next window's number.
    pub index: usize,
    /// The next window's start (None: from the next item).
    pub next_start: Option<i64>,
    /// `i64::MIN` before anything was consumed.
    pub t: i64,
    /// Events of time `t` consumed.
    pub events: u64,
    /// Frames of time `t` consumed.
    pub frames: u64,
    /// Truth samples of time `t` consumed.
    pub truth: u64,
}

impl Default for Position {
    fn default() -> Self {
        Self {
            index: 0,
            next_start: None,
            t: i64::MIN,
            events: 0,
            frames: 0,
            truth: 0,
        }
    }
}

impl Position {
    /// Notes `count` items of `kind` (0 events, 1 frames, 2 truth) consumed at time `t`.
    fn consume(&mut self, t: i64, kind: usize, count: u64) {
        if t > self.t {
            (self.t, self.events, self.frames, self.truth) = (t, 0, 0, 0);
        }
        if t == self.t {
            *[&mut self.events, &mut self.frames, &mut self.truth][kind] += count;
        }
    }

    /// Writes the position into a checkpoint.
    pub fn save(&self, w: &mut SnapshotWriter) {
        w.u64(self.index as u64);
        w.bool(self.next_start.is_some());
        w.i64(self.next_start.unwrap_or(0));
        w.i64(self.t);
        w.u64(self.events);
        w.u64(self.frames);
        w.u64(self.truth);
    }

    /// Reads what [`Position::save`] wrote.
    pub fn load(r: &mut SnapshotReader) -> Result<Self> {
        let index = r.u64()? as usize;
        let has_start = r.bool()?;
        let start = r.i64()?;
        Ok(Self {
            index,
            next_start: has_start.then_some(start),
            t: r.i64()?,
            events: r.u64()?,
            frames: r.u64()?,
            truth: r.u64()?,
        })
    }
}

/// Iterator of [`Window`]s; see the module documentation.
pub struct Windows<'a> {
    rec: &'a mut Recording,
    spec: WindowSpec,
    index: usize,
    next_start: Option<i64>,
    done: bool,
    /// What has been consumed, at the newest time.
    consumed: Position,
    /// After a resume: the items of `skip.t` a previous run consumed, still to pass over.
    skip: Option<Position>,
}

impl<'a> Windows<'a> {
    /// Windows over `rec`. Fails for non-positive sizes.
    pub fn new(rec: &'a mut Recording, spec: WindowSpec) -> Result<Self> {
        match spec {
            WindowSpec::Duration(d) if d <= 0 => {
                return Err(Error::InvalidSetting(format!(
                    "window duration {d} µs must be positive"
                )))
            }
            WindowSpec::EventCount(0) => {
                return Err(Error::InvalidSetting("window event count must be positive".into()))
            }
            _ => {}
        }
        Ok(Self {
            rec,
            spec,
            index: 0,
            next_start: None,
            done: false,
            consumed: Position::default(),
            skip: None,
        })
    }

    /// Where the run stands after the window returned last (see [`Position`]).
    pub fn position(&self) -> Position {
        Position {
            index: self.index,
            next_start: self.next_start,
            ..self.consumed
        }
    }

    /// Continues windows of any kind after a checkpoint: the recording is sought to the position's
    /// time, the items a previous run consumed there are passed over, and the windows that follow are
    /// numbered and cut exactly as an uninterrupted run would cut them.
    pub fn resume(rec: &'a mut Recording, spec: WindowSpec, at: &Position) -> Result<Self> {
        let mut w = Self::new(rec, spec)?;
        if at.t > i64::MIN {
            w.rec.seek(at.t)?;
            w.skip = Some(*at);
        }
        (w.index, w.next_start, w.consumed) = (at.index, at.next_start, *at);
        Ok(w)
    }

    /// The next item of the recording, less what a resumed run must pass over.
    fn pull(&mut self) -> Result<Option<Item>> {
        loop {
            let Some(item) = self.rec.next_item()? else {
                return Ok(None);
            };
            let Some(skip) = self.skip.as_mut() else {
                return Ok(Some(item));
            };
            let item = match item {
                Item::Events(mut b) => {
                    let _ = b.split_before(skip.t);
                    let same = b.t.iter().take_while(|&&t| t == skip.t).count() as u64;
                    let drop = same.min(skip.events);
                    let _ = b.split_first(drop as usize);
                    skip.events -= drop;
                    if b.is_empty() {
                        continue;
                    }
                    Item::Events(b)
                }
                other => {
                    let t = other.first_t().unwrap_or(i64::MIN);
                    let left = match other {
                        Item::Frame(_) => &mut skip.frames,
                        _ => &mut skip.truth,
                    };
                    if t < skip.t || (t == skip.t && *left > 0) {
                        *left = left.saturating_sub((t == skip.t) as u64);
                        continue;
                    }
                    other
                }
            };
            if item.first_t().is_some_and(|t| t > skip.t) {
                self.skip = None;
            }
            return Ok(Some(item));
        }
    }

    fn next_window(&mut self) -> Result<Option<Window>> {
        if self.done {
            return Ok(None);
        }
        let mut w = Window {
            index: self.index,
            t_start: self.next_start.unwrap_or(i64::MIN),
            t_end: i64::MAX,
            events: EventBatch::new(),
            frames: Vec::new(),
            truth: Vec::new(),
        };
        if let WindowSpec::Duration(d) = self.spec {
            if self.next_start.is_none() {
                let Some(item) = self.pull()? else {
                    self.done = true;
                    return Ok(None);
                };
                let t0 = item.first_t().unwrap_or(0);
                self.rec.unread(item);
                w.t_start = t0;
            }
            w.t_end = w.t_start.saturating_add(d);
        }
        let mut any = false;
        loop {
            let Some(item) = self.pull()? else {
                self.done = true;
                break;
            };
            any = true;
            match item {
                Item::Events(mut b) => match self.spec {
                    WindowSpec::Duration(_) => {
                        let head = b.split_before(w.t_end);
                        self.note_events(&head);
                        w.events.extend_from(&head);
                        if !b.is_empty() {
                            self.rec.unread(Item::Events(b));
                            break;
                        }
                    }
                    WindowSpec::EventCount(n) => {
                        let head = b.split_first(n - w.events.len());
                        self.note_events(&head);
                        w.events.extend_from(&head);
                        if w.events.len() == n {
                            if !b.is_empty() {
                                self.rec.unread(Item::Events(b));
                            }
                            break;
                        }
                    }
                    WindowSpec::BetweenFrames => {
                        self.note_events(&b);
                        w.events.extend_from(&b)
                    }
                },
                Item::Frame(f) => {
                    if matches!(self.spec, WindowSpec::Duration(_)) && f.timestamp_us >= w.t_end {
                        self.rec.unread(Item::Frame(f));
                        break;
                    }
                    let t = f.timestamp_us;
                    self.consumed.consume(t, 1, 1);
                    w.frames.push(f);
                    if self.spec == WindowSpec::BetweenFrames {
                        w.t_end = t;
                        break;
                    }
                }
                Item::Truth(g) => {
                    if matches!(self.spec, WindowSpec::Duration(_)) && g.timestamp_us >= w.t_end {
                        self.rec.unread(Item::Truth(g));
                        break;
                    }
                    self.consumed.consume(g.timestamp_us, 2, 1);
                    w.truth.push(g);
                }
            }
        }
        if !any && !matches!(self.spec, WindowSpec::Duration(_)) {
            return Ok(None);
        }
        if self.done && w.events.is_empty() && w.frames.is_empty() && w.truth.is_empty() && !any {
            return Ok(None);
        }
        match self.spec {
            WindowSpec::Duration(_) => self.next_start = Some(w.t_end),
            WindowSpec::EventCount(_) => {
                w.t_start = w
                    .events
                    .first_t()
                    .or(w.frames.first().map(|f| f.timestamp_us))
                    .unwrap_or(0);
                w.t_end = w.events.last_t().map_or(w.t_start, |t| t + 1);
            }
            WindowSpec::BetweenFrames => {
                if w.t_start == i64::MIN {
                    w.t_start = w.events.first_t().unwrap_or(w.t_end);
                }
                if w.t_end == i64::MAX {
                    w.t_end = w.events.last_t().map_or(w.t_start, |t| t + 1);
                }
                self.next_start = Some(w.t_end);
            }
        }
        self.index += 1;
        Ok(Some(w))
    }
}

impl Windows<'_> {
    fn note_events(&mut self, b: &EventBatch) {
        if let Some(last) = b.last_t() {
            let at_last = b.t.iter().rev().take_while(|&&t| t == last).count();
            self.consumed.consume(last, 0, at_last as u64);
        }
    }
}

impl Iterator for Windows<'_> {
    type Item = Result<Window>;
    fn next(&mut self) -> Option<Self::Item> {
        match self.next_window() {
            Ok(w) => w.map(Ok),
            Err(e) => {
                self.done = true;
                Some(Err(e))
            }
        }
    }
}
