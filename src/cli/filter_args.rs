//! Flags of the complementary filter shared by `eval` and later the fusion commands.

use anyhow::Context;
use clap::Args;
use polfuse_fusion::calibration::CalibrationOptions;
use polfuse_fusion::{AdaptiveGain, CfConfig, LogDomain, Thresholds};
use std::path::PathBuf;

/// Complementary-filter settings.
#[derive(Debug, Clone, Args)]
pub struct FilterArgs {
    /// Crossover frequency α in rad/s (default 2π, i.e. 1 Hz).
    #[arg(long, default_value_t = 2.0 * std::f64::consts::PI)]
    pub alpha: f64,
    /// Constant α instead of the paper's adaptive gain.
    #[arg(long)]
    pub no_adaptive_gain: bool,
    /// Thresholds: a number c (ON = OFF = c, ln units), a JSON file from `polfuse calibrate`, `auto`
    /// (calibrate each channel on the data the method is allowed to see) or `auto-pixel` (the same, and
    /// a map of every pixel's own pair). Default 0.25.
    #[arg(long, value_name = "C|FILE|auto|auto-pixel")]
    pub thresholds: Option<String>,
    /// Offset of the log domain ln(DN₈ + offset) − ln(exposure_ms).
    #[arg(long, default_value_t = 10.0)]
    pub log_offset: f64,
    /// Deadband of the polarization readout, in contrast thresholds: a macro-pixel's event-driven
    /// change of polarization smaller than this is read as quantisation noise and the frames'
    /// polarization holds (0: off).
    #[arg(long, default_value_t = 1.0, value_name = "K")]
    pub polarization_deadband: f64,
}

impl FilterArgs {
    /// The filter settings, and how to calibrate the thresholds when they are to be calibrated.
    pub fn config(&self, mosaic: polfuse_io::MosaicLayout) -> anyhow::Result<(CfConfig, Option<CalibrationOptions>)> {
        let domain = LogDomain {
            offset: self.log_offset,
            ..LogDomain::default()
        };
        anyhow::ensure!(
            self.log_offset > 0.0 && self.log_offset.is_finite(),
            "--log-offset must be positive"
        );
        // Values stated here are in --log-offset's domain; a file states its own.
        let in_domain = |t: Thresholds| Thresholds { domain, ..t };
        let (thresholds, auto) = match self.thresholds.as_deref() {
            None => (in_domain(Thresholds::default()), None),
            Some(a @ ("auto" | "auto-pixel")) => (
                in_domain(Thresholds::default()),
                Some(CalibrationOptions {
                    domain,
                    per_pixel: a == "auto-pixel",
                    ..Default::default()
                }),
            ),
            Some(s) => match s.parse::<f64>() {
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
            ..CfConfig::default()
        };
        Ok((config, auto))
    }

    /// [`FilterArgs::config`] for a recording, with `auto` thresholds calibrated on a first pass over
    /// it (`open` opens it again).
    pub fn config_for(
        &self,
        mosaic: polfuse_io::MosaicLayout,
        open: impl FnOnce() -> anyhow::Result<Box<dyn polfuse_io::RecordingReader>>,
    ) -> anyhow::Result<CfConfig> {
        let (mut cf, auto) = self.config(mosaic)?;
        if let Some(opts) = auto {
            let c = super::calibrate::calibrate_pass(open()?.as_mut(), opts)?;
            cf.thresholds = c.thresholds(&cf.thresholds);
        }
        Ok(cf)
    }
}
