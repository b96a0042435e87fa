//! Flags of the arbiter shared by `fuse` and `eval`.

use crate::fuse::E2pMask;
use clap::Args;
use polfuse_fusion::ArbiterConfig;

/// Arbiter settings.
#[derive(Debug, Clone, Args)]
pub struct ArbiterArgs {
    /// Arbiter: time constant of the event activity that sorts macro-pixels into regimes of motion, ms.
    #[arg(long, default_value_t = 20.0)]
    pub memory_ms: f64,
    /// Arbiter: side of the tiles (macro-pixels) over which it measures each candidate's error.
    #[arg(long, default_value_t = 8)]
    pub arbiter_tile: usize,
    /// Arbiter: share of a tile's error statistics forgotten at each frame (0 to 1].
    #[arg(long, default_value_t = 0.1)]
    pub arbiter_forget: f64,
    /// Arbiter: compute E2P only in the tiles (16x16 macro-pixels) where the arbiter gave it at least
    /// this weight at the previous readout, and everywhere every --e2p-explore-every steps (off by
    /// default: E2P is computed everywhere).
    #[arg(long, value_name = "WEIGHT", allow_negative_numbers = true, value_parser = super::values::non_negative_f32)]
    pub e2p_mask: Option<f32>,
    /// With --e2p-mask: every this many E2P steps, every tile is computed.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u64).range(1..))]
    pub e2p_explore_every: u64,
}

impl ArbiterArgs {
    pub fn config(&self) -> ArbiterConfig {
        ArbiterConfig {
            memory_us: (self.memory_ms * 1e3).round() as i64,
            tile: self.arbiter_tile,
            forget: self.arbiter_forget,
            ..ArbiterConfig::default()
        }
    }

    /// The E2P mask, when asked for.
    pub fn e2p_mask(&self) -> Option<E2pMask> {
        self.e2p_mask.map(|min_weight| E2pMask {
            min_weight,
            explore_every: self.e2p_explore_every,
        })
    }
}
