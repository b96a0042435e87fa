//! The network and arbiter flags of the commands that score them against simulated truth (`eval` and
//! `bench`), and the setup they build from them.

use super::arbiter_args::ArbiterArgs;
use super::e2p_args::{E2pArgs, FireNetArgs};
use crate::eval::truth::NetworkSetup;
use clap::Args;

/// E2P, Polarization FireNet and arbiter flags.
#[derive(Debug, Clone, Args)]
pub struct NetworkArgs {
    #[command(flatten)]
    pub e2p: E2pArgs,
    #[command(flatten)]
    pub firenet: FireNetArgs,
    #[command(flatten)]
    pub arbiter: ArbiterArgs,
    /// Background-activity filter for E2P, FireNet and the arbiter's activity: an event counts when
    /// two of its 24 neighbours (5x5) fired events of the same polarity within this many ms (the
    /// complementary filter sees every event; calibrated hot pixels are dropped too). Off by default.
    #[arg(long, value_name = "MS", allow_negative_numbers = true, value_parser = super::values::positive)]
    pub noise_filter_ms: Option<f64>,
}

impl NetworkArgs {
    /// Fresh networks (FireNet when its weights were given) stepping every `every_us` on a `geometry`
    /// sensor behind the PDAVIS mosaic (the simulator's), with the arbiter's settings.
    pub fn setup(&self, every_us: i64, geometry: polfuse_io::SensorGeometry) -> anyhow::Result<NetworkSetup> {
        Ok(NetworkSetup {
            net: self.e2p.e2p()?,
            firenet: self
                .firenet
                .load(polfuse_io::MosaicLayout::E2P, geometry, self.e2p.kernels()?)?,
            every_us,
            arbiter: self.arbiter.config(),
            noise_filter_us: self.noise_filter_ms.map(|ms| (ms * 1000.0).round().max(1.0) as i64),
            e2p_mask: self.arbiter.e2p_mask(),
        })
    }
}
