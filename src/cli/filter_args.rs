//! Flags of the complementary filter shared by `eval`, `bench`, `fuse` and the viewer.

use anyhow::Context;
use clap::Args;
use polfuse_fusion::calibration::CalibrationOptions;
use polfuse_fusion::{AdaptiveGain, CfConfig, KalmanGain, LogDomain, Thresholds, KALMAN_PARAMETERS};
use std::path::PathBuf;

/// Complementary-filter settings. By default the filter sets itself from the data: the thresholds are
/// calibrated on a first pass over the recording, and the frames' gain comes from a noise model
/// fitted online (`--frame-gain kalman`).
#[derive(Debug, Clone, Args)]
pub struct FilterArgs {
    /// Crossover frequency α in rad/s (default 2π, i.e. 1 Hz): the pull toward the frames under
    /// `--frame-gain crossover`, and the events-only high-pass before any frame.
    #[arg(long, default_value_t = 2.0 * std::f64::consts::PI)]
    pub alpha: f64,
    /// Constant α instead of the paper's adaptive gain (`--frame-gain crossover`).
    #[arg(long)]
    pub no_adaptive_gain: bool,
    /// Thresholds: a number c (ON = OFF = c, ln units), a JSON file from `polfuse calibrate`, `auto`
    /// (calibrate each channel on the data the method is allowed to see) or `auto-pixel` (the same, and
    /// a map of every pixel's own pair). Default `auto`; a streaming `Fuser`, which sees no recording
    /// ahead, takes 0.25 instead.
    #[arg(long, value_name = "C|FILE|auto|auto-pixel")]
    pub thresholds: Option<String>,
    /// Offset of the log domain ln(DN₈ + offset) − ln(exposure_ms); stated thresholds are read in it.
    #[arg(long, default_value_t = 10.0, value_name = "OFFSET")]
    pub log_offset: f64,
    /// Deadband of the polarization readout, in contrast thresholds: a macro-pixel's event-driven
    /// change of polarization smaller than this is read as quantisation noise and the frames'
    /// polarization holds (0: off).
    #[arg(long, default_value_t = 1.0, value_name = "K")]
    pub polarization_deadband: f64,
    /// How the frames correct the events: `kalman` (a gain per pixel and frame from a noise model
    /// fitted to the frames' innovations), `kalman:a,b,u,v,w,wc,h` (that model held fixed) or
    /// `crossover` (the paper's constant α with the adaptive gain).
    #[arg(
        long,
        default_value = "kalman",
        value_name = "kalman|kalman:a,b,u,v,w,wc,h|crossover"
    )]
    pub frame_gain: String,
}

/// Parses `--frame-gain`.
fn frame_gain(s: &str) -> anyhow::Result<Option<KalmanGain>> {
    match s {
        "crossover" => Ok(None),
        "kalman" => Ok(Some(KalmanGain::default())),
        _ => {
            let fixed = s
                .strip_prefix("kalman:")
                .map(|v| {
                    v.split(',')
                        .map(|x| x.trim().parse::<f64>())
                        .collect::<Result<Vec<_>, _>>()
                })
                .and_then(|v| v.ok())
                .and_then(|v| <[f64; KALMAN_PARAMETERS]>::try_from(v).ok())
                .filter(|v| v.iter().all(|x| x.is_finite() && *x >= 0.0));
            anyhow::ensure!(
                fixed.is_some(),
                "--frame-gain {s}: expected kalman, crossover or kalman:a,b,u,v,w,wc,h (seven non-negative numbers)"
            );
            Ok(Some(KalmanGain {
                fixed,
                ..KalmanGain::default()
            }))
        }
    }
}

impl FilterArgs {
    /// The filter settings, and how to calibrate the thresholds when they are to be calibrated.
    pub fn config(&self, mosaic: polfuse_io::MosaicLayout) -> anyhow::Result<(CfConfig, Option<CalibrationOptions>)> {
        self.config_with(mosaic, "auto")
    }

    /// [`FilterArgs::config`] for a consumer that sees no recording ahead (a streaming `Fuser`):
    /// without `--thresholds`, the default thresholds in the stated domain, never a calibration.
    pub fn config_streaming(
        &self,
        mosaic: polfuse_io::MosaicLayout,
    ) -> anyhow::Result<(CfConfig, Option<CalibrationOptions>)> {
        self.config_with(mosaic, "0.25")
    }

    fn config_with(
        &self,
        mosaic: polfuse_io::MosaicLayout,
        default_thresholds: &str,
    ) -> anyhow::Result<(CfConfig, Option<CalibrationOptions>)> {
        let thresholds = self.thresholds.as_deref().unwrap_or(default_thresholds);
        let offset = self.log_offset;
        anyhow::ensure!(offset > 0.0 && offset.is_finite(), "--log-offset must be positive");
        let domain = LogDomain {
            offset,
            ..LogDomain::default()
        };
        // Values stated here are in --log-offset's domain; a file states its own.
        let in_domain = |t: Thresholds| Thresholds { domain, ..t };
        let (thresholds, auto) = match thresholds {
            a @ ("auto" | "auto-pixel") => (
                in_domain(Thresholds::default()),
                Some(CalibrationOptions {
                    domain,
                    per_pixel: a == "auto-pixel",
                    ..Default::default()
                }),
            ),
            s => match s.parse::<f64>() {
                Ok(c) => (in_domain(Thresholds::uniform(c, c)), None),
                Err(_) => (
                    Thresholds::load(&PathBuf::from(s)).with_context(|| format!("--thresholds {s}"))?,
                    None,
                ),
            },
        };
        let config = CfConfig {
            alpha_rad_s: self.alpha,
            adaptive: (!self.no_adaptive_gain).then(AdaptiveGain::default),
            thresholds,
            mosaic,
            polarization_deadband: self.polarization_deadband,
            kalman: frame_gain(&self.frame_gain)?,
            ..CfConfig::default()
        };
        Ok((config, auto))
    }

    /// [`FilterArgs::config`] for a recording, with `auto` thresholds calibrated on a first pass over
    /// it (`open` opens it again); a recording that turns bad midway is calibrated on what came
    /// before.
    pub fn config_for(
        &self,
        mosaic: polfuse_io::MosaicLayout,
        open: impl FnOnce() -> anyhow::Result<Box<dyn polfuse_io::RecordingReader>>,
    ) -> anyhow::Result<CfConfig> {
        let (mut cf, auto) = self.config(mosaic)?;
        if let Some(opts) = auto {
            match super::calibrate::calibrate_pass_with(open()?.as_mut(), opts, true) {
                Ok(c) => cf.thresholds = c.thresholds(&cf.thresholds),
                // Calibrating by default, not by request: a recording it cannot calibrate on (no two
                // frames, or bad before them) keeps the default thresholds, and the run that follows
                // says what is wrong with it, if anything.
                Err(e) if self.thresholds.is_none() => {
                    tracing::warn!("{e:#}; the filter keeps its default thresholds (give --thresholds to set them)")
                }
                Err(e) => return Err(e),
            }
        }
        Ok(cf)
    }
}
