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
}

impl NetworkArgs {
    /// Fresh networks (FireNet when its weights were given) stepping every `every_us` on the simulator's
    /// PDAVIS mosaic, with the arbiter's settings.
    pub fn setup(&self, every_us: i64) -> anyhow::Result<NetworkSetup> {
        Ok(NetworkSetup {
            net: self.e2p.e2p()?,
            firenet: self.firenet.load(polfuse_io::MosaicLayout::E2P)?,
            every_us,
            arbiter: self.arbiter.config(),
        })
    }
}
