//! `polfuse convert-weights`: an upstream torch checkpoint (zip or legacy) to safetensors.

use clap::Args;
use std::path::PathBuf;

/// Arguments of `polfuse convert-weights`.
#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// Input: .pth (torch zip, trainer format or bare state dict), .pth.tar (legacy) or .safetensors.
    pub input: PathBuf,
    /// Output .safetensors (written atomically).
    pub output: PathBuf,
}

/// Runs `polfuse convert-weights`.
pub fn run(args: &ConvertArgs) -> anyhow::Result<()> {
    let sd = polfuse_e2p::checkpoint::load(&args.input)?;
    let bytes = polfuse_e2p::checkpoint::safetensors::encode(&sd);
    polfuse_io::output::atomic::write_atomic(&args.output, &bytes)?;
    println!(
        "{}: {} tensors, {} parameters -> {}",
        args.input.display(),
        sd.tensors.len(),
        sd.parameters(),
        args.output.display()
    );
    Ok(())
}
