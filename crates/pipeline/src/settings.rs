//! What an output records of the settings that produced it: `settings.json` beside the stacks of
//! `polfuse fuse` and `polfuse reconstruct`, and the `filter` record of a truth result. A folder of
//! .npy stacks does not say which thresholds, crossover or weights made it; this does.

use polfuse_fusion::{ArbiterConfig, CfConfig};
use serde::Serialize;
use std::path::Path;

/// The complementary filter's settings, thresholds as used (calibrated ones included).
#[derive(Debug, Clone, Serialize)]
pub struct FilterSettings {
    /// The crossover α, rad/s (time constant 1/α).
    pub alpha_rad_s: f64,
    /// Whether α adapts (the adaptive gain) rather than staying constant.
    pub adaptive_gain: bool,
    /// The channels' ON and OFF thresholds, in the log domain of `log_offset`.
    pub thresholds_on: [f64; 4],
    /// The OFF thresholds, as `thresholds_on`.
    pub thresholds_off: [f64; 4],
    /// Whether every pixel has its own pair (a calibration map).
    pub per_pixel_thresholds: bool,
    /// The hot pixels the thresholds list (row-major indices y·width + x): the noise filter, where
    /// one runs, drops their events.
    pub hot_pixels: Vec<u32>,
    /// Added to the 8-bit-scaled sample before the log (the log domain's offset).
    pub log_offset: f64,
    /// In contrast thresholds; 0 is off. It acts on the polarization readout only, not on the log
    /// estimates that the hold-out protocol scores.
    pub polarization_deadband: f64,
    /// How the frames correct the events: "kalman" (the gain fitted online), "kalman-fixed" (with
    /// `kalman_noise` held) or "crossover" (the paper's α).
    pub frame_gain: &'static str,
    /// The Kalman gain's noise model (a, b, u, v, w, w_c, h) when held fixed, or where its fit starts.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kalman_noise: Option<[f64; polfuse_fusion::KALMAN_PARAMETERS]>,
}

impl From<&CfConfig> for FilterSettings {
    fn from(c: &CfConfig) -> Self {
        Self {
            alpha_rad_s: c.alpha_rad_s,
            adaptive_gain: c.adaptive.is_some(),
            thresholds_on: c.thresholds.channels.map(|t| t.on),
            thresholds_off: c.thresholds.channels.map(|t| t.off),
            per_pixel_thresholds: !c.thresholds.per_pixel.is_empty(),
            hot_pixels: c.thresholds.hot_pixels.clone(),
            log_offset: c.thresholds.domain.offset,
            polarization_deadband: c.polarization_deadband,
            frame_gain: match c.kalman {
                None => "crossover",
                Some(k) if k.fixed.is_some() => "kalman-fixed",
                Some(_) => "kalman",
            },
            kalman_noise: c.kalman.map(|k| k.fixed.unwrap_or(polfuse_fusion::KalmanGain::PRIOR)),
        }
    }
}

/// The arbiter's settings.
#[derive(Debug, Clone, Serialize)]
pub struct ArbiterSettings {
    /// Time constant of the activity trace, µs.
    pub memory_us: i64,
    /// Side of a statistics tile, macro-pixels.
    pub tile: usize,
    /// Share of a cell's old statistics forgotten at each frame that brings it new evidence.
    pub forget: f64,
    /// Fraction of the DN range below saturation where a frame counts as clipped.
    pub exposure_margin: f64,
    /// Standard errors a blend's estimated gain must exceed before the filter is left for it.
    pub significance: f64,
    /// Where E2P was computed, when the arbiter's mask limited it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub e2p_mask: Option<crate::fuse::E2pMask>,
}

impl From<&ArbiterConfig> for ArbiterSettings {
    fn from(c: &ArbiterConfig) -> Self {
        Self {
            memory_us: c.memory_us,
            tile: c.tile,
            forget: c.forget,
            exposure_margin: c.exposure_margin,
            significance: polfuse_fusion::arbiter::reliability::SIGNIFICANCE,
            e2p_mask: None,
        }
    }
}

/// A network's weights and sparse execution.
#[derive(Debug, Clone, Serialize)]
pub struct NetworkSettings {
    /// The weights file, or `shipped` for the embedded E2P weights.
    pub weights: String,
    /// Sparse E2P: tiles whose state moved less than this (mean |change|) are skipped; 0 = dense.
    pub tolerance: f32,
    /// Sparse E2P: tiles whose voxel input moved more than this are computed (0: any event).
    pub input_tolerance: f32,
    /// Sparse E2P: computed tiles are grown by this many 16x16 tiles.
    pub halo: usize,
    /// `clip` or `wrap` (`--aolp-output`).
    pub aolp_output: &'static str,
    /// The kernels the networks ran (`avx512`, `avx2 without Winograd`, `portable`, ...).
    pub kernels: String,
}

/// The recording an output was made from.
#[derive(Debug, Clone, Serialize)]
struct InputSettings {
    path: String,
    width: u16,
    height: u16,
    mosaic: String,
}

impl From<&polfuse_io::RecordingInfo> for InputSettings {
    fn from(i: &polfuse_io::RecordingInfo) -> Self {
        Self {
            path: i.path.display().to_string(),
            width: i.geometry.width,
            height: i.geometry.height,
            mosaic: i.mosaic.to_string(),
        }
    }
}

/// Writes `dir/settings.json`, atomically: the polfuse version, `command`, the recording `input` was
/// read from, and the command's own `fields` (a JSON object).
pub fn write(
    dir: &Path,
    command: &str,
    input: &polfuse_io::RecordingInfo,
    fields: serde_json::Value,
) -> crate::Result<()> {
    let mut record = serde_json::json!({
        "polfuse": env!("CARGO_PKG_VERSION"),
        "command": command,
        "input": InputSettings::from(input),
    });
    let (Some(all), serde_json::Value::Object(own)) = (record.as_object_mut(), fields) else {
        crate::bail!("a {command} settings record takes an object of fields");
    };
    all.extend(own);
    let mut text = serde_json::to_string_pretty(&record)?;
    text.push('\n');
    polfuse_io::output::atomic::write_atomic(&dir.join("settings.json"), text.as_bytes())?;
    Ok(())
}
