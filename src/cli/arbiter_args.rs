//! Flags of the arbiter shared by `fuse` and `eval`.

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
}
