//! Contrast thresholds: ON and OFF per polarizer channel, optionally per pixel, in the filter's log
//! domain, and the JSON file that `polfuse calibrate` writes and the other commands read.

use crate::error::{Error, Result};
use crate::log_domain::LogDomain;
use polfuse_io::{MosaicLayout, PolarizerAngle, SensorGeometry};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One channel's ON/OFF thresholds (positive numbers, ln units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OnOff {
    /// The ON threshold.
    pub on: f64,
    /// The OFF threshold.
    pub off: f64,
}

/// Thresholds of the four polarizer channels (channel order 0°, 45°, 90°, 135°; all four equal for a
/// plain sensor), with an optional per-pixel override map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Thresholds {
    /// The log domain the values are stated in.
    pub domain: LogDomain,
    /// Per channel, in the order 0°, 45°, 90°, 135°.
    pub channels: [OnOff; 4],
    /// Row-major per-pixel (on, off), or empty.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub per_pixel: Vec<(f32, f32)>,
    /// Hot pixels (row-major indices y·width + x) that the calibration found
    /// ([`crate::hot_pixels`]): the noise filter drops their events.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub hot_pixels: Vec<u32>,
    /// The sensor's noise rate per pixel (Hz) that the calibration measured, for the noise filter's
    /// `auto` window.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_rate_hz: Option<f64>,
}

/// jAER's default contrast threshold, 0.25 ln units for ON and OFF.
pub const DEFAULT_THRESHOLD: f64 = 0.25;

impl Default for Thresholds {
    fn default() -> Self {
        Self::uniform(DEFAULT_THRESHOLD, DEFAULT_THRESHOLD)
    }
}

impl Thresholds {
    /// The same ON/OFF pair for every pixel.
    pub fn uniform(on: f64, off: f64) -> Self {
        Self {
            domain: LogDomain::default(),
            channels: [OnOff { on, off }; 4],
            per_pixel: Vec::new(),
            hot_pixels: Vec::new(),
            noise_rate_hz: None,
        }
    }

    /// Checks that every value is finite and positive, and the map size.
    pub fn validate(&self, geometry: SensorGeometry) -> Result<()> {
        // The filter holds its steps in f32: a value that is 0 or infinite there is no threshold.
        let bad = |v: f64| !((v as f32).is_finite() && v as f32 > 0.0);
        if self.channels.iter().any(|c| bad(c.on) || bad(c.off)) {
            return Err(Error::Setting(format!(
                "thresholds must be finite and positive (in f32): {:?}",
                self.channels
            )));
        }
        if let Some(&i) = self.hot_pixels.iter().find(|&&i| i as usize >= geometry.pixels()) {
            return Err(Error::Size(format!(
                "hot pixel {i} outside a {}x{} sensor ({} pixels)",
                geometry.width,
                geometry.height,
                geometry.pixels()
            )));
        }
        if !self.per_pixel.is_empty() {
            if self.per_pixel.len() != geometry.pixels() {
                return Err(Error::Size(format!(
                    "per-pixel thresholds for {} pixels on a {}x{} sensor",
                    self.per_pixel.len(),
                    geometry.width,
                    geometry.height
                )));
            }
            if self.per_pixel.iter().any(|&(a, b)| bad(a as f64) || bad(b as f64)) {
                return Err(Error::Setting(
                    "per-pixel thresholds must be finite and positive".into(),
                ));
            }
        }
        Ok(())
    }

    /// Thresholds of pixel (x, y).
    pub fn at(&self, x: u16, y: u16, width: u16, mosaic: MosaicLayout) -> OnOff {
        if !self.per_pixel.is_empty() {
            let (on, off) = self.per_pixel[y as usize * width as usize + x as usize];
            return OnOff {
                on: on as f64,
                off: off as f64,
            };
        }
        let ch = mosaic.angle_at(x, y).map_or(0, PolarizerAngle::channel);
        self.channels[ch]
    }

    /// Reads a thresholds file (the JSON written by `polfuse calibrate`, or this struct's JSON).
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::File {
            path: path.into(),
            message: e.to_string(),
        })?;
        Self::from_json(path, &text)
    }

    /// Parses a thresholds file's text (read from `path`, named in errors): the JSON written by
    /// `polfuse calibrate`, or this struct's JSON. Whether the values suit a sensor is
    /// [`Thresholds::validate`]'s to say.
    pub fn from_json(path: &Path, text: &str) -> Result<Self> {
        #[derive(Deserialize)]
        struct Wrapped {
            thresholds: Thresholds,
        }
        serde_json::from_str::<Thresholds>(text)
            .or_else(|_| serde_json::from_str::<Wrapped>(text).map(|w| w.thresholds))
            .map_err(|e| Error::File {
                path: path.into(),
                message: format!("expected a thresholds JSON object: {e}"),
            })
    }
}
