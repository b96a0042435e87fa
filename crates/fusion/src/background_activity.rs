//! Background-activity filter: sensor noise (shot noise, leak events) is spatially isolated, motion is
//! not. An event passes when at least [`SUPPORTS`] of its 24 neighbours (the 5x5 block around it) fired
//! an event of the same polarity within the last `window_us`; its own time is recorded either way, so
//! that noise events can still support the events that follow them, as jAER's BackgroundActivityFilter
//! lets them.
//!
//! **Why this neighbourhood.** Three choices, each measured with the simulator's labels (`polfuse info
//! FILE --noise-filter-ms W` on `simulate --shot-noise-hz 0.5 --hot-pixel-fraction 0.0001`, seed 0;
//! signal kept / noise removed):
//! - *Same polarity*: an edge fires its pixels with one sign, shot noise with either, so noise finds
//!   half the support by chance and an edge keeps nearly all of its own. With the 3x3 block and one
//!   support, slow-pan went from 59.8 % / 81.1 % (any polarity, 20 ms) to 76.6 % / 81.0 % (same, 50 ms).
//! - *5x5, two supports*: the pixels that fire along a slowly moving edge do so tens of milliseconds
//!   apart (threshold mismatch), and a 5x5 block holds more of them, while asking for two lets far
//!   fewer noise events through by chance (for Poisson noise, P(N ≥ 2) against P(N ≥ 1)). Against the
//!   3x3 block with one support (both same polarity): slow-pan 87.8 % / 83.3 % at 50 ms against
//!   76.5 % / 81.5 %; low-light 76.8 % / 96.4 % (50 ms) against 55.3 % / 96.1 % (20 ms); fast-motion
//!   97.5 % / 57.8 % (20 ms) against 89.5 % / 61.4 %; static 96.7 % of the noise removed at 50 ms
//!   against 90.9 %.
//! - *Across the polarizer mosaic*: an edge moving over a PDAVIS fires the pixels of all four channels
//!   that it crosses, whatever its polarization, while the same channel's nearest neighbours lie 2
//!   pixels away and a fine texture can move past one without reaching the next.
//!
//! A still pixel's noise event at rate r per pixel finds two supports with probability about
//! P(Poisson(λ) ≥ 2), λ = 24·(r/2)·window: under 5 % while λ < 0.36, that is window < 0.03 s / r.
//!
//! One 32-bit timestamp per pixel and polarity, relative to a base that moves forward every 2^30 µs (18
//! minutes), with a border of two pixels so that the test needs no bounds checks: O(1) per event (25
//! comparisons without branches), two 370 kB maps for a DAVIS346, streaming, deterministic, for hours.
//!
//! Hot pixels (see [`crate::hot_pixels`]) are dropped before the test and never recorded: a pixel that
//! fires on its own all the time would otherwise support every neighbour's noise.

use polfuse_io::{EventBatch, SensorGeometry};

/// See the module documentation.
#[derive(Debug, Clone)]
pub struct BackgroundActivityFilter {
    width: usize,
    height: usize,
    /// Last OFF and ON event time per pixel relative to `base`, (width + 4) x (height + 4) with a
    /// border of two pixels that never fire.
    last: [Vec<i32>; 2],
    base: Option<i64>,
    window_us: i64,
    passed: u64,
    dropped: u64,
    /// Per pixel (row-major, no border): a hot pixel, whose events are dropped; empty when none is.
    hot: Vec<bool>,
}

/// Time of a pixel that has not fired (far enough back that no window reaches it).
const NEVER: i32 = i32::MIN / 2;
/// Neighbours (of the 24 in the 5x5 block) that must have fired within the window.
pub const SUPPORTS: u32 = 2;
/// The border around the maps, pixels.
const BORDER: usize = 2;
/// The base moves when an event is this far past it, µs.
const REBASE: i64 = 1 << 30;

impl BackgroundActivityFilter {
    /// A filter for `geometry` with a support window of `window_us` (noise at rate r per pixel
    /// survives with probability about P(Poisson(12·r·window) ≥ 2): the module documentation).
    pub fn new(geometry: SensorGeometry, window_us: i64) -> Self {
        let (w, h) = (geometry.width as usize, geometry.height as usize);
        Self {
            width: w,
            height: h,
            last: [
                vec![NEVER; (w + 2 * BORDER) * (h + 2 * BORDER)],
                vec![NEVER; (w + 2 * BORDER) * (h + 2 * BORDER)],
            ],
            base: None,
            window_us: window_us.clamp(0, REBASE / 2),
            passed: 0,
            dropped: 0,
            hot: Vec::new(),
        }
    }

    /// The filter, also dropping every event of the listed hot pixels (indices y·width + x; those
    /// outside the sensor are ignored).
    pub fn with_hot_pixels(mut self, hot: &[u32]) -> Self {
        self.hot = vec![false; self.width * self.height];
        for &i in hot {
            if let Some(h) = self.hot.get_mut(i as usize) {
                *h = true;
            }
        }
        if !self.hot.contains(&true) {
            self.hot.clear();
        }
        self
    }

    /// Hot pixels it drops.
    pub fn hot_pixel_count(&self) -> usize {
        self.hot.iter().filter(|&&h| h).count()
    }

    /// Whether the event at (x, y, t) passes; records it (unless it is outside the sensor or hot).
    #[inline]
    fn admit(&mut self, t: i64, x: usize, y: usize, on: bool) -> bool {
        if x >= self.width || y >= self.height || (!self.hot.is_empty() && self.hot[y * self.width + x]) {
            self.dropped += 1;
            return false;
        }
        let stride = self.width + 2 * BORDER;
        let c = (y + BORDER) * stride + x + BORDER;
        let base = *self.base.get_or_insert(t);
        if t - base >= REBASE {
            self.rebase(t);
        }
        let base = self.base.expect("set above");
        // Times before the base (input going back) count as the base.
        let rel = (t - base).max(0) as i32;
        let since = rel - self.window_us as i32;
        // The neighbours of the same polarity that fired within the window, without branches (five
        // rows of five, the centre taken off; the border makes every index valid).
        let l = &self.last[on as usize];
        // One bounds check for the block, fixed-size rows the compiler unrolls.
        let block = &l[c - 2 * stride - 2..c + 2 * stride + 3];
        let mut n = 0u32;
        for row in 0..5 {
            let r: &[i32; 5] = block[row * stride..row * stride + 5].try_into().expect("five");
            n += r.iter().map(|&v| (v >= since) as u32).sum::<u32>();
        }
        n -= (l[c] >= since) as u32;
        let supported = n >= SUPPORTS;
        self.last[on as usize][c] = rel;
        if supported {
            self.passed += 1;
        } else {
            self.dropped += 1;
        }
        supported
    }

    /// Keeps the events of `batch` (time-ordered) that have a neighbour's support, in order, appended
    /// to `out`. Events outside the sensor are dropped.
    pub fn filter_into(&mut self, batch: &EventBatch, out: &mut EventBatch) {
        for i in 0..batch.len() {
            if self.admit(batch.t[i], batch.x[i] as usize, batch.y[i] as usize, batch.polarity[i]) {
                out.push(batch.get(i));
            }
        }
    }

    /// The filter's decision on every event of `batch` (time-ordered), in order, appended to `keep`:
    /// what [`filter_into`](Self::filter_into) does, for scoring a filter against labelled events.
    pub fn decide_into(&mut self, batch: &EventBatch, keep: &mut Vec<bool>) {
        keep.reserve(batch.len());
        for i in 0..batch.len() {
            keep.push(self.admit(batch.t[i], batch.x[i] as usize, batch.y[i] as usize, batch.polarity[i]));
        }
    }

    /// Moves the base to `t − window`, keeping every stored time's meaning (those older than the
    /// window only need to stay older).
    fn rebase(&mut self, t: i64) {
        let new = t - self.window_us;
        let delta = (new - self.base.unwrap_or(new)).clamp(0, i32::MAX as i64) as i32;
        for v in self.last.iter_mut().flatten() {
            *v = v.saturating_sub(delta).max(NEVER);
        }
        self.base = Some(new);
    }

    /// [`filter_into`](Self::filter_into) into a new batch.
    pub fn filter(&mut self, batch: &EventBatch) -> EventBatch {
        let mut out = EventBatch::new();
        self.filter_into(batch, &mut out);
        out
    }

    /// Writes the filter's state for a checkpoint.
    pub fn save(&self, w: &mut polfuse_io::output::snapshot::SnapshotWriter) {
        w.i64(self.window_us);
        w.bool(self.base.is_some());
        w.i64(self.base.unwrap_or(0));
        w.u64(self.passed);
        w.u64(self.dropped);
        w.bytes(
            &self
                .last
                .iter()
                .flatten()
                .flat_map(|v| v.to_le_bytes())
                .collect::<Vec<u8>>(),
        );
    }

    /// Restores what [`save`](Self::save) wrote into a filter of the same geometry and window.
    pub fn restore(&mut self, r: &mut polfuse_io::output::snapshot::SnapshotReader) -> polfuse_io::Result<()> {
        let window = r.i64()?;
        if window != self.window_us {
            return Err(r.error(
                &format!("a noise filter window of {} µs", self.window_us),
                format!("{window} µs"),
            ));
        }
        let has_base = r.bool()?;
        let base = r.i64()?;
        let (passed, dropped) = (r.u64()?, r.u64()?);
        let b = r.bytes()?;
        r.expect_len("noise filter times", b.len(), 2 * self.last[0].len() * 4)?;
        for (v, c) in self.last.iter_mut().flatten().zip(b.chunks_exact(4)) {
            *v = i32::from_le_bytes(c.try_into().expect("4 bytes"));
        }
        self.base = has_base.then_some(base);
        (self.passed, self.dropped) = (passed, dropped);
        Ok(())
    }

    /// Events passed and dropped so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.passed, self.dropped)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use polfuse_io::testing::XorShift;
    use polfuse_io::Event;

    const G: SensorGeometry = SensorGeometry::DAVIS346;

    fn batch(mut ev: Vec<Event>) -> EventBatch {
        ev.sort_by_key(|e| e.t);
        ev.into_iter().collect()
    }

    /// Uniform noise at `hz` per pixel over `seconds`.
    fn noise(hz: f64, seconds: f64, seed: u64) -> Vec<Event> {
        let mut r = XorShift::new(seed);
        let n = (hz * seconds * G.pixels() as f64) as usize;
        (0..n)
            .map(|_| Event {
                t: r.below((seconds * 1e6) as u64) as i64,
                x: r.below(G.width as u64) as u16,
                y: r.below(G.height as u64) as u16,
                polarity: r.below(2) == 1,
            })
            .collect()
    }

    /// A vertical edge moving right at `px_s`, firing every pixel of each column it crosses.
    fn edge(px_s: f64, seconds: f64) -> Vec<Event> {
        let mut ev = Vec::new();
        let cols = ((px_s * seconds) as usize).min(G.width as usize);
        for x in 0..cols {
            let t = (x as f64 / px_s * 1e6) as i64;
            for y in 0..G.height {
                ev.push(Event {
                    t: t + y as i64 % 7,
                    x: x as u16,
                    y,
                    polarity: true,
                });
            }
        }
        ev
    }

    #[test]
    fn removes_sparse_noise_and_keeps_a_moving_edge() {
        let mut f = BackgroundActivityFilter::new(G, 5_000);
        let n = batch(noise(0.5, 2.0, 1));
        let kept = f.filter(&n).len() as f64 / n.len() as f64;
        // Two of 24 same-polarity neighbours at 0.25 Hz over 5 ms: about 0.04 % find support.
        assert!(kept < 0.004, "noise kept {kept}");
        let mut f = BackgroundActivityFilter::new(G, 5_000);
        let e = batch(edge(400.0, 0.5));
        let kept = f.filter(&e).len() as f64 / e.len() as f64;
        // The previous column (2.5 ms earlier) gives each event five supports; only the first column
        // stands alone.
        assert!(kept > 0.97, "edge kept {kept}");
        assert_eq!(f.counts().0 + f.counts().1, e.len() as u64);
    }

    fn on(t: i64, x: u16, y: u16) -> Event {
        Event {
            t,
            x,
            y,
            polarity: true,
        }
    }

    #[test]
    fn an_event_needs_two_neighbours_not_itself_and_borders_are_safe() {
        let mut f = BackgroundActivityFilter::new(G, 1_000);
        let b = batch(vec![
            on(0, 0, 0),
            on(10, 0, 0),
            on(20, 1, 1),
            on(30, 2, 2),
            on(40, 4, 2),
            on(5_000, 345, 259),
            on(5_010, 343, 257),
            on(5_020, 344, 258),
        ]);
        let out = f.filter(&b);
        // (0,0) twice: its own earlier event is no support; (1,1) has one neighbour, (0,0); (2,2) has
        // two, (0,0) and (1,1), 2 px away at most; (4,2) has one, (2,2); in the corner, (344,258) has
        // the two before it.
        assert_eq!(out.t, vec![30, 5_020]);
        // Outside the sensor: dropped, not a panic.
        let out = f.filter(&batch(vec![on(6_000, 346, 0), on(6_001, 0, 260)]));
        assert!(out.is_empty());
    }

    #[test]
    fn hours_of_events_keep_the_window_exact() {
        let mut f = BackgroundActivityFilter::new(G, 1_000);
        let mut kept = Vec::new();
        // Two neighbours, then a third 500 µs after the first (it passes) and a fourth 1,500 µs
        // after the second (its supports have expired), every 10 minutes over 3 hours: across
        // several moves of the base.
        for k in 0..18i64 {
            let t = k * 600_000_000;
            let ev = vec![
                on(t, 10, 10),
                on(t + 1, 11, 10),
                on(t + 500, 12, 10),
                on(t + 2_100, 13, 11),
            ];
            kept.extend(f.filter(&batch(ev)).t);
        }
        let want: Vec<i64> = (0..18i64).map(|k| k * 600_000_000 + 500).collect();
        assert_eq!(kept, want);
    }

    #[test]
    fn a_restored_filter_goes_on_as_the_original() {
        let ev = batch(noise(20.0, 0.2, 4));
        let (a, b) = ev.t.split_at(ev.len() / 2);
        let (a, b) = (a.len(), b.len());
        let mut first = EventBatch::new();
        first.extend_from_range(&ev, 0..a);
        let mut second = EventBatch::new();
        second.extend_from_range(&ev, a..a + b);
        let mut f = BackgroundActivityFilter::new(G, 3_000);
        f.filter(&first);
        let mut w = polfuse_io::output::snapshot::SnapshotWriter::new();
        f.save(&mut w);
        let bytes = w.into_bytes();
        let mut g = BackgroundActivityFilter::new(G, 3_000);
        let mut r = polfuse_io::output::snapshot::SnapshotReader::new(std::path::Path::new("x"), &bytes).unwrap();
        g.restore(&mut r).unwrap();
        assert_eq!(f.filter(&second), g.filter(&second));
        assert_eq!(f.counts(), g.counts());
        let mut other = BackgroundActivityFilter::new(G, 1_000);
        let mut r = polfuse_io::output::snapshot::SnapshotReader::new(std::path::Path::new("x"), &bytes).unwrap();
        assert!(other.restore(&mut r).is_err(), "another window was accepted");
    }

    #[test]
    fn hot_pixels_are_dropped_and_support_no_neighbour() {
        let b = batch(vec![on(0, 10, 10), on(50, 11, 10), on(100, 12, 10), on(200, 13, 10)]);
        // Without the list: (12) is supported by the hot (10) and (11), (13) by (11) and (12).
        let mut f = BackgroundActivityFilter::new(G, 1_000);
        assert_eq!(f.filter(&b).t, vec![100, 200]);
        let mut f = BackgroundActivityFilter::new(G, 1_000).with_hot_pixels(&[10 * 346 + 10, u32::MAX]);
        assert_eq!(f.hot_pixel_count(), 1);
        let mut keep = Vec::new();
        f.decide_into(&b, &mut keep);
        // (10) is hot: dropped, and no support for (12), which has (11) only; (13) has (11) and (12).
        assert_eq!(keep, vec![false, false, false, true]);
        assert_eq!(f.counts(), (1, 3));
    }

    #[test]
    fn support_comes_from_the_same_polarity_only() {
        let at = |t, x, polarity| Event { t, x, y: 10, polarity };
        let mut f = BackgroundActivityFilter::new(G, 1_000);
        // (12, OFF) after (10, ON) and (11, OFF): one OFF support only; (13, OFF) has (11) and (12).
        let out = f.filter(&batch(vec![
            at(0, 10, true),
            at(50, 11, false),
            at(100, 12, false),
            at(200, 13, false),
        ]));
        assert_eq!(out.t, vec![200]);
        // Noise of random polarity: 4 times less chance support than of one polarity (P(N ≥ 2)
        // scales with the square of the rate).
        let n = batch(noise(5.0, 1.0, 3));
        let kept = BackgroundActivityFilter::new(G, 5_000).filter(&n).len() as f64 / n.len() as f64;
        // λ = 24 · 2.5 Hz · 5 ms = 0.3: P(N ≥ 2) ≈ 3.7 %.
        assert!((0.025..0.05).contains(&kept), "noise kept {kept}");
    }

    #[test]
    fn support_expires_after_the_window() {
        let mut f = BackgroundActivityFilter::new(G, 1_000);
        let out = f.filter(&batch(vec![
            on(0, 10, 10),
            on(1, 11, 10),
            on(999, 12, 10),
            on(1_500, 13, 10),
            on(3_000, 14, 10),
        ]));
        // (12) has (10) and (11) within 1 ms; (13) has only (12), (11) being 1,499 µs before it;
        // (14) has none.
        assert_eq!(out.t, vec![999]);
    }
}
