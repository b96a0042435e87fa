//! The sensor's own contrast thresholds per channel, and the log offset of its pixels, from the same
//! pass as the filter's thresholds.
//!
//! A pair of consecutive frames gives a pixel's sample when the pixel's level, in all four frames
//! from the one before the pair to the one after it, was well exposed and moved one way by at least
//! [`MIN_STEP`] at each step, and its latest event before the pair had that sign: its change ΔL and
//! its net events N of that sign. Per channel and sign θ̂ = Σ|ΔL|/ΣN ([`super::fit`]: where a pixel
//! kept moving one way, where its reference sat at either frame averages out, so the frames and the
//! pixel's past choose the samples and the pair's own events never do), with a statistical error and
//! a systematic one from the data (the disagreement of the darker and brighter pixels and of the
//! smaller and larger changes, and the offset's). The offset is the one at which the darker and the
//! brighter pixels' thresholds agree ([`super::fit::best_offset`]).
//!
//! These are not the filter's thresholds. The filter predicts each frame from the last one and the
//! events between them, and for that the frame-rate ratio of gated pairs serves it better (with the
//! sensor's own thresholds the filter's AoLP on `dark-pan` carps, seed 11, was 16 to 23 % worse),
//! although it reads the sensor's thresholds a median 45 % off (`benches/calibration.rs` of
//! `polfuse-pipeline`, seed 12).

use super::fit::{self, Sample};
use super::{ChannelCalibration, Estimate};
use crate::log_domain::LogDomain;
use serde::Serialize;
use std::collections::VecDeque;

/// Smallest change of the log level at each of the three frame steps around a sample's pair.
pub const MIN_STEP: f32 = 0.03;

/// Samples the sensor's estimate keeps per channel and sign at most (a uniform subset of all of
/// them beyond; 8 MiB each), whatever the filter's bound.
pub const MAX_SAMPLES: usize = 1 << 19;

/// The sensor's thresholds and the log domain they are stated in.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensorThresholds {
    /// The log domain: its offset estimated where the data can tell (`offset_fitted`).
    pub domain: LogDomain,
    /// Whether the offset was estimated (else it is the pass's own).
    pub offset_fitted: bool,
    /// One entry per channel (no per-pixel spreads).
    pub channels: Vec<ChannelCalibration>,
}

/// A recent frame, and the events of the pair it ends.
struct Recent {
    /// Per pixel, the polarity of its latest event at the frame's time: 0 none, 1 ON, 2 OFF.
    latest: Vec<u8>,
    log: Vec<f32>,
    dn8: Vec<f32>,
    exposure: f64,
    on: Vec<u32>,
    off: Vec<u32>,
}

/// The streaming half of the sensor's calibration, fed by the [`super::Calibrator`].
pub(super) struct SensorPass {
    /// The latest three frames, oldest first.
    recent: VecDeque<Recent>,
    /// Per pixel, the polarity of its latest event: 0 none, 1 ON, 2 OFF.
    latest: Vec<u8>,
    /// Per channel, the rising and the falling samples, and how many were offered.
    samples: Vec<[Vec<Sample>; 2]>,
    offered: Vec<[u64; 2]>,
    rng: polfuse_io::testing::XorShift,
}

impl SensorPass {
    pub(super) fn new(pixels: usize, channels: usize) -> Self {
        Self {
            recent: VecDeque::new(),
            latest: vec![0; pixels],
            samples: (0..channels).map(|_| Default::default()).collect(),
            offered: vec![[0; 2]; channels],
            rng: polfuse_io::testing::XorShift::new(2),
        }
    }

    /// A pixel's event.
    #[inline]
    pub(super) fn event(&mut self, pixel: usize, on: bool) {
        self.latest[pixel] = if on { 1 } else { 2 };
    }

    /// A frame: its log, levels (DN₈) and exposure term, the counts of the pair it ends, each pixel's
    /// channel, the well-exposed range and the samples' bound per channel and sign.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn frame(
        &mut self,
        log: &[f32],
        dn8: &[f32],
        exposure: f64,
        (on, off): (&[u32], &[u32]),
        channel: &[u8],
        exposed: impl Fn(f32) -> bool,
        max_samples: usize,
    ) {
        // Frames a, b, c and this one: the pair (b, c) gives a pixel's sample where its level moved
        // one way by at least MIN_STEP at each of the three steps, and its latest event before the
        // pair had that sign (its reference sits in that half of the band; a turn not yet followed by
        // an event would not).
        if self.recent.len() == 3 {
            let (a, b, c) = (&self.recent[0], &self.recent[1], &self.recent[2]);
            let de = (c.exposure - b.exposure) as f32;
            for i in 0..log.len() {
                if ![a.dn8[i], b.dn8[i], c.dn8[i], dn8[i]].iter().all(|&d| exposed(d)) {
                    continue;
                }
                let l = [a.log[i], b.log[i], c.log[i], log[i]];
                let sign = if l.windows(2).all(|w| w[1] - w[0] >= MIN_STEP) {
                    0
                } else if l.windows(2).all(|w| w[0] - w[1] >= MIN_STEP) {
                    1
                } else {
                    continue;
                };
                if b.latest[i] != sign as u8 + 1 {
                    continue;
                }
                let (same, other) = if sign == 0 {
                    (c.on[i], c.off[i])
                } else {
                    (c.off[i], c.on[i])
                };
                let ch = channel[i] as usize;
                let seen = self.offered[ch][sign];
                self.offered[ch][sign] += 1;
                let sample = Sample {
                    d0: b.dn8[i],
                    d1: c.dn8[i],
                    de,
                    events: same as f32 - other as f32,
                };
                let set = &mut self.samples[ch][sign];
                if (seen as usize) < max_samples {
                    set.push(sample);
                } else {
                    // Algorithm R: the new sample replaces a random one with probability max/seen.
                    let j = self.rng.below(seen + 1) as usize;
                    if j < max_samples {
                        set[j] = sample;
                    }
                }
            }
        }
        // This frame joins the recent ones (the oldest's buffers reused).
        let mut end = if self.recent.len() == 3 {
            self.recent.pop_front().expect("three")
        } else {
            Recent {
                latest: Vec::new(),
                log: Vec::new(),
                dn8: Vec::new(),
                exposure: 0.0,
                on: Vec::new(),
                off: Vec::new(),
            }
        };
        end.latest.clone_from(&self.latest);
        end.log.clear();
        end.log.extend_from_slice(log);
        end.dn8.clear();
        end.dn8.extend_from_slice(dn8);
        end.exposure = exposure;
        end.on.clear();
        end.on.extend_from_slice(on);
        end.off.clear();
        end.off.extend_from_slice(off);
        self.recent.push_back(end);
    }

    /// The estimates in `domain`, its offset estimated first unless `fixed_offset`; `angles` names
    /// the channels.
    pub(super) fn finish(self, domain: LogDomain, fixed_offset: bool, angles: &[Option<u16>]) -> SensorThresholds {
        let sets: Vec<(&[Sample], usize)> = self
            .samples
            .iter()
            .flat_map(|s| [(&s[0][..], 0), (&s[1][..], 1)])
            .collect();
        let fitted = if fixed_offset { None } else { fit::best_offset(&sets) };
        let domain = LogDomain {
            offset: fitted.unwrap_or(domain.offset),
            ..domain
        };
        let c = domain.offset;
        let channels = self
            .samples
            .iter()
            .zip(angles)
            .map(|(s, &angle_deg)| {
                let [on, off] = std::array::from_fn(|sign| estimate(&s[sign], c, sign, fitted.is_some()));
                ChannelCalibration {
                    angle_deg,
                    on,
                    off,
                    on_pixels: None,
                    off_pixels: None,
                }
            })
            .collect();
        SensorThresholds {
            domain,
            offset_fitted: fitted.is_some(),
            channels,
        }
    }
}

/// One channel and sign's threshold in ln(DN₈ + c), with the systematic uncertainty: the largest of
/// half the darker and brighter pixels' difference, half the smaller and larger changes' difference
/// and, with a fitted offset, half the change over one step of the offset grid either way.
fn estimate(samples: &[Sample], c: f64, sign: usize, fitted: bool) -> Option<Estimate> {
    let e = fit::fit(samples, c, sign, None)?;
    let mut systematic = fit::level_split(samples, c, sign).max(fit::change_split(samples, c, sign));
    if fitted {
        for o in [c / std::f64::consts::SQRT_2, c * std::f64::consts::SQRT_2] {
            if let Some(g) = fit::fit(samples, o, sign, None) {
                systematic = systematic.max((g.value - e.value).abs() / 2.0);
            }
        }
    }
    Some(Estimate { systematic, ..e })
}
