//! Polarization from the filter state or a frame, per macro-pixel and without demosaicing: linearise the
//! four channel values, then Stokes, intensity, AoLP and DoLP in the E2P conventions. Intensity is in
//! units of the APS full scale (8-bit DN / 255), like the E2PD ground truth.

use crate::complementary_filter::ComplementaryFilter;
use crate::error::{Error, Result};
use polfuse_io::{Frame, MosaicLayout, PolarizationImage, SensorGeometry, StokesConvention};

/// Polarization of the filter's estimate at time `t`, with the polarization deadband of its settings
/// ([`ComplementaryFilter::readout_linear_deadband`]); `scratch` is reused between calls.
pub fn filter_polarization(
    cf: &ComplementaryFilter,
    t: i64,
    convention: StokesConvention,
    scratch: &mut Vec<f32>,
) -> Result<PolarizationImage> {
    cf.readout_linear_deadband(t, 1.0 / 255.0, scratch)?;
    mosaic_polarization(scratch, cf.geometry(), cf.config().mosaic, convention)
}

/// Frame-only baseline: polarization straight from an APS frame, as a plain polarization camera gives.
pub fn frame_polarization(
    frame: &Frame,
    mosaic: MosaicLayout,
    convention: StokesConvention,
) -> Result<PolarizationImage> {
    let unit = frame.to_unit_f32();
    let g = SensorGeometry {
        width: frame.width,
        height: frame.height,
    };
    mosaic_polarization(&unit, g, mosaic, convention)
}

fn mosaic_polarization(
    linear: &[f32],
    g: SensorGeometry,
    mosaic: MosaicLayout,
    convention: StokesConvention,
) -> Result<PolarizationImage> {
    PolarizationImage::from_mosaic(linear, g, mosaic, convention).map_err(|e| match e {
        polfuse_io::Error::InvalidSetting(m) => Error::Setting(m),
        other => Error::Io(other),
    })
}
