//! The held-out-frame protocol of `cf.md` for real recordings without ground truth: feed the filter every
//! other frame (even k) plus all events after the first frame; at each held-out frame time (odd k)
//! compare the filter's log estimate with the log of the held-out frame on the pixels whose log
//! intensity changed (|L_k − L_{k−1}| > `changed_threshold`); the baseline is a zero-order hold of the
//! previous fed frame. Errors are per-frame mean absolute log errors over the changed pixels, averaged
//! over the held-out frames. With `calibrate`, thresholds come from a first pass over the fed frames and
//! the events only, so the held-out frames never inform the settings.

use polfuse_fusion::calibration::{Calibration, CalibrationOptions, Calibrator};
use polfuse_fusion::{CfConfig, ComplementaryFilter};
use polfuse_io::{Item, RecordingReader};
use serde::Serialize;

/// Settings of the protocol.
#[derive(Debug, Clone)]
pub struct HoldoutSettings {
    /// The filter as run (its thresholds replaced by calibrated ones with `calibrate`).
    pub filter: CfConfig,
    /// Estimate thresholds from the fed frames first, with these options (see the module documentation).
    pub calibrate: Option<CalibrationOptions>,
    /// A pixel counts as changed when its log differs by more than this between frames k−1 and k.
    pub changed_threshold: f64,
}

impl Default for HoldoutSettings {
    fn default() -> Self {
        Self {
            filter: CfConfig::default(),
            calibrate: None,
            changed_threshold: 0.15,
        }
    }
}

/// What the protocol reports.
#[derive(Debug, Clone, Serialize)]
pub struct HoldoutResult {
    /// The filter's mean absolute log error over the changed pixels of the held-out frames.
    pub cf_error: f64,
    /// The same error of the zero-order hold (the previous fed frame).
    pub zoh_error: f64,
    /// `cf_error / zoh_error`: below 1 the filter predicts the held-out frames better than the hold.
    pub ratio: f64,
    /// Held-out frames that had changed pixels (those scored).
    pub frames_evaluated: usize,
    /// Frames fed to the filter (the even ones).
    pub frames_fed: usize,
    /// Changed pixels per scored frame.
    pub mean_changed_pixels: f64,
    /// Events fed to the filter.
    pub events: u64,
    /// The filter's settings as run, calibrated thresholds included (top-level keys of the JSON).
    #[serde(flatten)]
    pub filter: crate::settings::FilterSettings,
    #[serde(skip_serializing_if = "Option::is_none")]
    /// The calibration the thresholds came from, with `calibrate`.
    pub calibration: Option<Calibration>,
}

/// Runs the protocol; `open` is called once per pass (twice with calibration).
pub fn run<E: From<crate::Error>>(
    mut open: impl FnMut() -> Result<Box<dyn RecordingReader>, E>,
    settings: &HoldoutSettings,
) -> Result<HoldoutResult, E> {
    let mut config = settings.filter.clone();
    let mut calibration = None;
    if let Some(opts) = settings.calibrate {
        let c = calibrate(open()?, &config, opts)?;
        config.thresholds = c.thresholds(&config.thresholds);
        calibration = Some(c);
    }
    Ok(score(open()?, config, settings, calibration)?)
}

/// The calibration pass: thresholds from the fed (even) frames and the events between them.
fn calibrate(
    mut r: Box<dyn RecordingReader>,
    config: &CfConfig,
    opts: CalibrationOptions,
) -> crate::Result<Calibration> {
    let g = r.info().geometry;
    let mut cal = Calibrator::new(g, config.mosaic, opts);
    // Only the fed (even) frames close pairs; events before the first one are dropped there.
    let mut k = 0usize;
    while let Some(item) = r.next_item()? {
        match item {
            Item::Events(b) => cal.events(&b),
            Item::Frame(f) => {
                if k.is_multiple_of(2) {
                    cal.frame(&f);
                }
                k += 1;
            }
            _ => {}
        }
    }
    Ok(cal.finish())
}

/// The scoring pass: the filter fed the even frames, scored at the odd ones.
fn score(
    mut r: Box<dyn RecordingReader>,
    config: CfConfig,
    settings: &HoldoutSettings,
    calibration: Option<Calibration>,
) -> crate::Result<HoldoutResult> {
    let g = r.info().geometry;
    let mut cf = ComplementaryFilter::new(g, config.clone())?;
    let domain = config.thresholds.domain;
    let mut k = 0usize;
    let mut prev_log: Vec<f32> = Vec::new();
    let mut zoh_log: Vec<f32> = Vec::new();
    let mut cur_log = Vec::new();
    let mut est = Vec::new();
    let (mut cf_sum, mut zoh_sum, mut evaluated, mut fed, mut changed_sum) = (0.0, 0.0, 0usize, 0usize, 0usize);
    let mut events = 0u64;
    while let Some(item) = r.next_item()? {
        match item {
            Item::Events(b) if cf.has_frame() => {
                events += b.len() as u64;
                cf.events(&b)?;
            }
            Item::Frame(f) => {
                domain.log_frame(&f, &mut cur_log);
                if k.is_multiple_of(2) {
                    cf.frame(&f)?;
                    zoh_log.clone_from(&cur_log);
                    fed += 1;
                } else if cf.has_frame() {
                    cf.readout_log(f.timestamp_us, &mut est)?;
                    let (mut n, mut e_cf, mut e_zoh) = (0usize, 0.0f64, 0.0f64);
                    for i in 0..cur_log.len() {
                        if ((cur_log[i] - prev_log[i]) as f64).abs() > settings.changed_threshold {
                            n += 1;
                            e_cf += ((est[i] - cur_log[i]) as f64).abs();
                            e_zoh += ((zoh_log[i] - cur_log[i]) as f64).abs();
                        }
                    }
                    if n > 0 {
                        cf_sum += e_cf / n as f64;
                        zoh_sum += e_zoh / n as f64;
                        changed_sum += n;
                        evaluated += 1;
                    }
                }
                std::mem::swap(&mut prev_log, &mut cur_log);
                k += 1;
            }
            _ => {}
        }
    }
    crate::ensure!(
        evaluated > 0,
        "no held-out frame had changed pixels (frames: {k}); nothing to score"
    );
    let (cf_error, zoh_error) = (cf_sum / evaluated as f64, zoh_sum / evaluated as f64);
    Ok(HoldoutResult {
        cf_error,
        zoh_error,
        ratio: cf_error / zoh_error,
        frames_evaluated: evaluated,
        frames_fed: fed,
        mean_changed_pixels: changed_sum as f64 / evaluated as f64,
        events,
        filter: (&config).into(),
        calibration,
    })
}
