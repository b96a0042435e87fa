//! Flags of the arbiter shared by `fuse` and `eval`.

use clap::Args;
use polfuse_fusion::ArbiterConfig;

/// Arbiter settings.
#[derive(Debug, Clone, Args)]
pub struct ArbiterArgs {
    /// Arbiter: time constant of the event activity, ms.
    #[arg(long, default_value_t = 200.0)]
    pub memory_ms: f64,
    /// Arbiter: decayed events per macro-pixel at which E2P gets weight 1 − 1/e on a good frame.
    #[arg(long, default_value_t = 4.0)]
    pub events_scale: f64,
}

impl ArbiterArgs {
    pub fn config(&self) -> ArbiterConfig {
        ArbiterConfig {
            memory_us: (self.memory_ms * 1e3).round() as i64,
            events_scale: self.events_scale,
            ..ArbiterConfig::default()
        }
    }
}
