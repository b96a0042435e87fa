//! The APS frame model (`simulation.md` §3): the irradiance averaged over the exposure (motion blur),
//! Poisson shot noise on the photo-electrons with fixed PRNU, read noise, pixel DSNU and column FPN, then
//! quantisation to `bits` with saturation. With the defaults (full well 10⁴ e⁻, read noise 18 e⁻) the
//! usable range is about 55 dB, so DoLP collapses in clipped and dark regions as in real frames.

use crate::rng::Rng;
use polfuse_io::SensorGeometry;

/// Settings of the APS model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApsConfig {
    /// Frames per second.
    pub fps: f64,
    /// Exposure time, µs.
    pub exposure_us: i64,
    /// ADC bits (10 for the DAVIS346).
    pub bits: u8,
    /// Electrons at irradiance 1.0 (full scale).
    pub full_well: f64,
    /// Read noise, electrons rms.
    pub read_noise_e: f64,
    /// Photo-response non-uniformity: the pixels' relative gain spread (std).
    pub prnu: f64,
    /// Dark-signal non-uniformity: the pixels' offset spread, electrons (std).
    pub dsnu_e: f64,
    /// Column fixed-pattern offset spread, electrons (std).
    pub column_fpn_e: f64,
    /// Sub-samples of the exposure at least (more when the image moves by more pixels).
    pub min_subsamples: usize,
    /// Noise off: exact exposure-averaged irradiance, quantised.
    pub noiseless: bool,
}

impl Default for ApsConfig {
    fn default() -> Self {
        Self {
            fps: 25.0,
            exposure_us: 5_000,
            bits: 10,
            full_well: 1e4,
            read_noise_e: 18.0,
            prnu: 0.01,
            dsnu_e: 4.0,
            column_fpn_e: 4.0,
            min_subsamples: 2,
            noiseless: false,
        }
    }
}

/// Fixed-pattern parameters and the noise stream.
pub struct ApsModel {
    /// The settings.
    pub cfg: ApsConfig,
    gain: Vec<f32>,
    offset: Vec<f32>,
    rng: Rng,
}

impl ApsModel {
    /// The model of a sensor of `geometry`, its fixed pattern drawn from `seed`.
    pub fn new(geometry: SensorGeometry, cfg: ApsConfig, seed: u64) -> Self {
        let mut r = Rng::new(seed, 3);
        let w = geometry.width as usize;
        let cols: Vec<f64> = (0..w).map(|_| cfg.column_fpn_e * r.normal()).collect();
        let n = geometry.pixels();
        let gain = (0..n).map(|_| (1.0 + cfg.prnu * r.normal()) as f32).collect();
        let offset = (0..n).map(|i| (cfg.dsnu_e * r.normal() + cols[i % w]) as f32).collect();
        Self {
            cfg,
            gain,
            offset,
            rng: Rng::new(seed, 4),
        }
    }

    /// Converts exposure-averaged irradiances (full scale 1.0) to samples.
    pub fn quantise(&mut self, irradiance: &[f64]) -> Vec<u16> {
        let max = ((1u32 << self.cfg.bits) - 1) as f64;
        let fw = self.cfg.full_well;
        irradiance
            .iter()
            .enumerate()
            .map(|(i, &e)| {
                let v = if self.cfg.noiseless {
                    e.max(0.0) * fw
                } else {
                    let electrons = self.rng.poisson(e.max(0.0) * fw * self.gain[i] as f64) as f64;
                    electrons + self.cfg.read_noise_e * self.rng.normal() + self.offset[i] as f64
                };
                (v / fw * max).round().clamp(0.0, max) as u16
            })
            .collect()
    }
}
