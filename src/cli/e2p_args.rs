//! Flags of the networks: E2P (shared by `reconstruct`, `fuse`, `eval` and `bench`) and the Polarization
//! FireNet weights for the commands that run it beside E2P.

use crate::reconstruct::SHIPPED_E2P;
use anyhow::Context;
use clap::Args;
use polfuse_e2p::checkpoint::{load, load_bytes, StateDict};
use polfuse_e2p::engine::{Isa, Kernels};
use polfuse_e2p::nets::e2p::{AolpOutput, E2p, Sparsity};
use polfuse_e2p::nets::firenet::PolarizationFireNet;
use std::path::{Path, PathBuf};

/// Network weights and sparse execution.
#[derive(Debug, Clone, Args)]
pub struct E2pArgs {
    /// Weights: torch .pth/.pth.tar or .safetensors (default for E2P: the shipped weights).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Sparse E2P: skip tiles whose state moved less than this (mean |change|); 0 = dense.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true, value_parser = super::values::non_negative_f32)]
    pub tolerance: f32,
    /// Sparse E2P: tiles whose voxel input moved more than this are computed (0: any event).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true, value_parser = super::values::non_negative_f32)]
    pub input_tolerance: f32,
    /// Sparse E2P: computed tiles are grown by this many 16x16 tiles.
    #[arg(long, default_value_t = 1)]
    pub halo: usize,
    /// E2P's AoLP output: clip (to [0, 1] first, as upstream post-processes it) or wrap (modulo the
    /// angle's period).
    #[arg(long, value_enum, default_value = "clip")]
    pub aolp_output: AolpOutputArg,
    /// The networks' kernels: auto (the best this CPU has), avx512, avx2 or portable (im2col + gemm,
    /// libm activations). Every choice computes the same networks up to rounding.
    #[arg(long, default_value = "auto", value_parser = parse_isa)]
    pub isa: IsaArg,
    /// Run the 3x3 layers without Winograd (the direct kernel), to compare.
    #[arg(long)]
    pub no_winograd: bool,
}

/// `--isa`: `auto` or an instruction set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IsaArg(pub Option<Isa>);

fn parse_isa(s: &str) -> Result<IsaArg, String> {
    if s == "auto" {
        return Ok(IsaArg(None));
    }
    s.parse::<Isa>()
        .map(|i| IsaArg(Some(i)))
        .map_err(|e| format!("{e} (or auto)"))
}

/// `--aolp-output`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AolpOutputArg {
    Clip,
    Wrap,
}

impl AolpOutputArg {
    pub fn name(self) -> &'static str {
        match self {
            AolpOutputArg::Clip => "clip",
            AolpOutputArg::Wrap => "wrap",
        }
    }
}

impl E2pArgs {
    /// The kernels `--isa` and `--no-winograd` ask for; an instruction set this CPU lacks is an error.
    pub fn kernels(&self) -> anyhow::Result<Kernels> {
        let isa = self.isa.0.unwrap_or_else(Isa::detect);
        Kernels::new(isa, !self.no_winograd).context("--isa")
    }

    /// The weights given, loaded.
    pub fn state_dict(&self) -> anyhow::Result<Option<StateDict>> {
        self.weights
            .as_ref()
            .map(|p| load(p).with_context(|| format!("cannot load weights {}", p.display())))
            .transpose()
    }

    /// E2P with the weights given (or the shipped ones) and the sparsity settings.
    pub fn e2p(&self) -> anyhow::Result<E2p> {
        let sd = match self.state_dict()? {
            Some(sd) => sd,
            None => load_bytes(Path::new("<embedded>/data/e2p_v16_sim.safetensors"), SHIPPED_E2P)?,
        };
        let mut e = E2p::with_kernels(&sd, self.kernels()?)?;
        e.sparsity = Sparsity {
            tolerance: self.tolerance,
            input_tolerance: self.input_tolerance,
            halo: self.halo,
        };
        e.aolp_output = match self.aolp_output {
            AolpOutputArg::Clip => AolpOutput::Clip,
            AolpOutputArg::Wrap => AolpOutput::Wrap,
        };
        Ok(e)
    }
}

/// The Polarization FireNet baseline's weights, for the commands that run it beside E2P.
#[derive(Debug, Clone, Args)]
pub struct FireNetArgs {
    /// FireNet weights (the upstream firenet_1000.pth.tar); enables the `firenet` method.
    #[arg(long)]
    pub firenet_weights: Option<PathBuf>,
}

impl FireNetArgs {
    /// Polarization FireNet for a `geometry` sensor behind `mosaic`, running `kernels`, when weights
    /// were given.
    pub fn load(
        &self,
        mosaic: polfuse_io::MosaicLayout,
        geometry: polfuse_io::SensorGeometry,
        kernels: Kernels,
    ) -> anyhow::Result<Option<PolarizationFireNet>> {
        let Some(p) = &self.firenet_weights else {
            return Ok(None);
        };
        let sd = load(p).with_context(|| format!("cannot load FireNet weights {}", p.display()))?;
        Ok(Some(PolarizationFireNet::with_kernels(&sd, mosaic, geometry, kernels)?))
    }
}

impl From<&E2pArgs> for crate::settings::NetworkSettings {
    fn from(a: &E2pArgs) -> Self {
        Self {
            weights: a
                .weights
                .as_ref()
                .map_or_else(|| "shipped".to_string(), |p| p.display().to_string()),
            tolerance: a.tolerance,
            input_tolerance: a.input_tolerance,
            halo: a.halo,
            aolp_output: a.aolp_output.name(),
            kernels: a.kernels().map_or_else(|e| format!("{e:#}"), |k| k.to_string()),
        }
    }
}
