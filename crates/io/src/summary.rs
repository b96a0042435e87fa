//! Streaming statistics of a recording: counts, time span, frame rate, exposure, event rates and the
//! balance of events across the polarizer channels. Computed in one pass with constant memory (plus one
//! timestamp per frame).

use crate::error::Result;
use crate::format::RecordingReader;
use crate::geometry::MosaicLayout;
use crate::recording::Item;

/// Bin width of the event-rate statistics, µs.
pub const RATE_BIN_US: i64 = 10_000;

/// What `polfuse info` reports.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Summary {
    /// Events in all.
    pub events: u64,
    /// ON events.
    pub on_events: u64,
    /// OFF events.
    pub off_events: u64,
    /// APS frames.
    pub frames: u64,
    /// Ground-truth samples.
    pub truth_samples: u64,
    /// The first item's time, µs.
    pub t_start_us: Option<i64>,
    /// The last item's time, µs.
    pub t_end_us: Option<i64>,
    /// 1 / median frame interval.
    pub frame_rate_hz: Option<f64>,
    /// Median exposure.
    pub exposure_us: Option<i64>,
    /// The frames' bit depth.
    pub frame_bit_depth: Option<u8>,
    /// Events per second over the whole span.
    pub mean_event_rate_hz: f64,
    /// Highest event rate in a 10 ms bin.
    pub peak_event_rate_hz: f64,
    /// Median event rate over the 10 ms bins between the first and last event.
    pub median_event_rate_hz: f64,
    /// Events per polarizer channel (0°, 45°, 90°, 135°), when the mosaic is polarized.
    pub channel_events: Option<[u64; 4]>,
}

impl Summary {
    /// Span in seconds.
    pub fn duration_s(&self) -> f64 {
        match (self.t_start_us, self.t_end_us) {
            (Some(a), Some(b)) => (b - a) as f64 / 1e6,
            _ => 0.0,
        }
    }
}

/// Reads `reader` to the end and summarises it; `progress` gets the bytes-read estimate (0..=1).
pub fn summarize(reader: &mut dyn RecordingReader, mut progress: impl FnMut(&Summary)) -> Result<Summary> {
    let mosaic = reader.info().mosaic;
    let mut s = Summary {
        channel_events: matches!(mosaic, MosaicLayout::Polarized(_)).then_some([0; 4]),
        ..Default::default()
    };
    let mut frame_t = Vec::new();
    let mut exposures = Vec::new();
    let mut bins: Vec<u64> = Vec::new();
    let mut first_event: Option<i64> = None;
    let mut last_event = 0i64;
    let span = |s: &mut Summary, t: i64| {
        s.t_start_us = Some(s.t_start_us.map_or(t, |a| a.min(t)));
        s.t_end_us = Some(s.t_end_us.map_or(t, |b| b.max(t)));
    };
    while let Some(item) = reader.next_item()? {
        match item {
            Item::Events(b) => {
                if b.is_empty() {
                    continue;
                }
                let on = b.on_count() as u64;
                s.events += b.len() as u64;
                s.on_events += on;
                s.off_events += b.len() as u64 - on;
                span(&mut s, b.t[0]);
                span(&mut s, b.t[b.len() - 1]);
                let t0 = *first_event.get_or_insert(b.t[0]);
                for &t in &b.t {
                    let k = ((t - t0) / RATE_BIN_US) as usize;
                    if k >= bins.len() {
                        bins.resize(k + 1, 0);
                    }
                    bins[k] += 1;
                }
                last_event = b.t[b.len() - 1];
                if let (Some(ch), MosaicLayout::Polarized(_)) = (s.channel_events.as_mut(), mosaic) {
                    for i in 0..b.len() {
                        if let Some(a) = mosaic.angle_at(b.x[i], b.y[i]) {
                            ch[a.channel()] += 1;
                        }
                    }
                }
            }
            Item::Frame(f) => {
                s.frames += 1;
                span(&mut s, f.timestamp_us);
                frame_t.push(f.timestamp_us);
                exposures.push(f.exposure_us());
                s.frame_bit_depth = Some(f.bit_depth);
            }
            Item::Truth(g) => {
                s.truth_samples += 1;
                span(&mut s, g.timestamp_us);
            }
        }
        progress(&s);
    }
    if frame_t.len() >= 2 {
        let mut d: Vec<i64> = frame_t.windows(2).map(|w| w[1] - w[0]).collect();
        d.sort_unstable();
        let med = d[d.len() / 2];
        if med > 0 {
            s.frame_rate_hz = Some(1e6 / med as f64);
        }
    }
    if !exposures.is_empty() {
        exposures.sort_unstable();
        s.exposure_us = Some(exposures[exposures.len() / 2]);
    }
    if let Some(t0) = first_event {
        let dur = (last_event - t0).max(1) as f64 / 1e6;
        s.mean_event_rate_hz = s.events as f64 / dur;
        let per_s = 1e6 / RATE_BIN_US as f64;
        s.peak_event_rate_hz = bins.iter().copied().max().unwrap_or(0) as f64 * per_s;
        let mut sorted = bins.clone();
        sorted.sort_unstable();
        s.median_event_rate_hz = sorted.get(sorted.len() / 2).copied().unwrap_or(0) as f64 * per_s;
    }
    Ok(s)
}
