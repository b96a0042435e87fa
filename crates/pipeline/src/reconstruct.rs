//! Offline reconstruction from events alone: each window of a recording goes through E2P (dense or
//! sparse) or the Polarization FireNet baseline, giving intensity, AoLP in radians and DoLP in [0, 1]
//! on the macro-pixel grid (half the sensor size).

use polfuse_e2p::engine::Tensor;
use polfuse_e2p::nets::e2p::{E2p, E2pState};
use polfuse_e2p::nets::firenet::{PolarizationFireNet, PolarizationFireNetState};
use polfuse_e2p::voxel::events_to_voxel;
use polfuse_io::output::snapshot::{SnapshotReader, SnapshotWriter};
use polfuse_io::polarization::unit_to_aolp;
use polfuse_io::{EventBatch, PolarizationImage, SensorGeometry};

/// The shipped E2P weights (trained on simulated data by `train/train_e2p.py`; see data/README.md).
pub const SHIPPED_E2P: &[u8] = include_bytes!("../../../data/e2p_v16_sim.safetensors");

/// E2P with the shipped weights.
pub fn shipped_e2p() -> crate::Result<E2p> {
    let sd = polfuse_e2p::checkpoint::load_bytes(std::path::Path::new(SHIPPED_NAME), SHIPPED_E2P)?;
    Ok(E2p::new(&sd)?)
}

/// How the shipped weights are named in messages.
pub const SHIPPED_NAME: &str = "<embedded>/data/e2p_v16_sim.safetensors";

/// A network with its recurrent state.
pub enum Reconstructor {
    /// E2P and its recurrent state.
    E2p {
        /// The network.
        net: Box<E2p>,
        /// Its state between windows.
        state: Box<E2pState>,
    },
    /// Polarization FireNet and its four sequences' state.
    FireNet {
        /// The network.
        net: Box<PolarizationFireNet>,
        /// Its state between windows.
        state: Box<PolarizationFireNetState>,
    },
}

/// What one window gave.
pub struct Reconstruction {
    /// Intensity, AoLP (radians) and DoLP on the macro-pixel grid.
    pub image: PolarizationImage,
    /// Tiles computed and tiles in all (E2P; FireNet computes everything).
    pub tiles: (usize, usize),
}

impl Reconstructor {
    /// E2P with a fresh recurrent state.
    pub fn e2p(net: E2p) -> Self {
        Reconstructor::E2p {
            net: Box::new(net),
            state: Box::default(),
        }
    }

    /// Polarization FireNet with a fresh recurrent state.
    pub fn firenet(net: PolarizationFireNet) -> Self {
        Reconstructor::FireNet {
            net: Box::new(net),
            state: Box::default(),
        }
    }

    /// Writes the recurrent state for a checkpoint.
    pub fn save(&self, w: &mut SnapshotWriter) {
        match self {
            Reconstructor::E2p { state, .. } => state.save(w),
            Reconstructor::FireNet { state, .. } => state.save(w),
        }
    }

    /// Restores what [`Reconstructor::save`] wrote.
    pub fn restore(&mut self, r: &mut SnapshotReader) -> polfuse_io::Result<()> {
        match self {
            Reconstructor::E2p { state, .. } => **state = E2pState::restore(r)?,
            Reconstructor::FireNet { state, .. } => **state = PolarizationFireNetState::restore(r)?,
        }
        Ok(())
    }

    /// Limits E2P's next steps to these tiles ([`E2pState::want_tiles`]); FireNet computes everything.
    pub fn want_tiles(&mut self, mask: Option<Vec<bool>>) {
        if let Reconstructor::E2p { state, .. } = self {
            state.want_tiles(mask);
        }
    }

    /// Forgets the recurrent state (the next window starts a new sequence).
    pub fn reset(&mut self) {
        match self {
            Reconstructor::E2p { state, .. } => **state = E2pState::default(),
            Reconstructor::FireNet { state, .. } => **state = PolarizationFireNetState::default(),
        }
    }

    /// One window of full-sensor events.
    pub fn step(&mut self, events: &EventBatch, g: SensorGeometry) -> crate::Result<Reconstruction> {
        let (w, h) = (g.width as usize, g.height as usize);
        match self {
            Reconstructor::E2p { net, state } => {
                let v = events_to_voxel(events, 5, h, w)?;
                let out = net.step(&Tensor::from_vec(5, h, w, v.data), state)?;
                Ok(Reconstruction {
                    image: out.to_polarization_with(net.aolp_output),
                    tiles: state.last_active(),
                })
            }
            Reconstructor::FireNet { net, state } => {
                if net.geometry() != g {
                    return Err(crate::Error::Invalid(format!(
                        "Polarization FireNet was built for a {}x{} sensor, not {}x{}",
                        net.geometry().width,
                        net.geometry().height,
                        g.width,
                        g.height
                    )));
                }
                let o = net.step(events, state)?;
                let mut image = PolarizationImage::zeros(w / 2, h / 2);
                for k in 0..image.intensity.len() {
                    image.intensity[k] = o.intensity[k] as f32 / 255.0;
                    // The uint8 AoLP code is trunc((AoLP + π/2)·255/π): decode to the bin's start.
                    image.aolp[k] = unit_to_aolp(o.aolp[k] as f64 / 255.0) as f32;
                    image.dolp[k] = o.dolp[k] as f32 / 255.0;
                }
                let n = image.intensity.len();
                Ok(Reconstruction { image, tiles: (n, n) })
            }
        }
    }
}
