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
            return Ok(WindowSpec::Duration(v * 1000));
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

/// One window of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Window {
    pub index: usize,
    pub t_start: i64,
    pub t_end: i64,
    pub events: EventBatch,
    /// Frames whose timestamp lies in the window (for `BetweenFrames`: the frame that closes it).
    pub frames: Vec<Frame>,
    pub truth: Vec<Truth>,
}

/// Iterator of [`Window`]s; see the module documentation.
pub struct Windows<'a> {
    rec: &'a mut Recording,
    spec: WindowSpec,
    index: usize,
    next_start: Option<i64>,
    done: bool,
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
        })
    }

    /// Continues duration windows after a checkpoint: the next window is number `index` and starts at
    /// `start` (the recording is sought there), exactly as an uninterrupted run would cut it. Windows
    /// of an event count or between frames cannot be resumed this way.
    pub fn resume(rec: &'a mut Recording, spec: WindowSpec, index: usize, start: i64) -> Result<Self> {
        if !matches!(spec, WindowSpec::Duration(_)) {
            return Err(Error::InvalidSetting(
                "only windows of a fixed duration can be resumed".into(),
            ));
        }
        let mut w = Self::new(rec, spec)?;
        w.rec.seek(start)?;
        (w.index, w.next_start) = (index, Some(start));
        Ok(w)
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
                let Some(item) = self.rec.next_item()? else {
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
            let Some(item) = self.rec.next_item()? else {
                self.done = true;
                break;
            };
            any = true;
            match item {
                Item::Events(mut b) => match self.spec {
                    WindowSpec::Duration(_) => {
                        let head = b.split_before(w.t_end);
                        w.events.extend_from(&head);
                        if !b.is_empty() {
                            self.rec.unread(Item::Events(b));
                            break;
                        }
                    }
                    WindowSpec::EventCount(n) => {
                        let head = b.split_first(n - w.events.len());
                        w.events.extend_from(&head);
                        if w.events.len() == n {
                            if !b.is_empty() {
                                self.rec.unread(Item::Events(b));
                            }
                            break;
                        }
                    }
                    WindowSpec::BetweenFrames => w.events.extend_from(&b),
                },
                Item::Frame(f) => {
                    if matches!(self.spec, WindowSpec::Duration(_)) && f.timestamp_us >= w.t_end {
                        self.rec.unread(Item::Frame(f));
                        break;
                    }
                    let t = f.timestamp_us;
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
