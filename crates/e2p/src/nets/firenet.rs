//! FireNet (Scheerlinck et al., "Fast Image Reconstruction with an Event Camera", WACV 2020) in the
//! `FireNet_legacy` layout of `firenet_1000.pth.tar` (keys prefixed `net.`), and the Polarization
//! FireNet baseline of the E2P paper: FireNet run per polarizer channel at quarter resolution, each
//! channel its own sequence, then Stokes on the uint8 outputs (`e2p.md` §7).

use super::blocks::{Active, ConvGru, GruWork, ResidualBlock};
use crate::checkpoint::StateDict;
use crate::engine::{tiles, Act, Conv2d, Kernels, Tensor};
use crate::error::{Error, Result};
use crate::voxel::{legacy_norm, voxel_into};
use polfuse_io::polarization::{aolp_u8_from_stokes, unit_to_u8};
use polfuse_io::{EventBatch, MosaicLayout, PolarizerAngle, SensorGeometry};

const C: usize = 16;

/// The network: head conv + ConvGRU, residual block + ConvGRU, residual block, 1x1 prediction.
pub struct FireNet {
    head: Conv2d,
    head_gru: ConvGru,
    res0: ResidualBlock,
    res0_gru: ConvGru,
    res1: ResidualBlock,
    pred: Conv2d,
}

/// A FireNet sequence: the two ConvGRU states and the intermediates kept between steps, so that a
/// step allocates nothing once they exist. `Default` is a fresh sequence (zero states).
#[derive(Debug, Clone, Default)]
pub struct FireNetState {
    /// Head ConvGRU state (empty before the first step).
    pub head: Tensor,
    /// Residual-block-0 ConvGRU state (empty before the first step).
    pub res0: Tensor,
    x: Tensor,
    gru: GruWork,
    t: Tensor,
    r: Tensor,
    pred: Tensor,
}

impl FireNet {
    /// FireNet with the weights of `sd` (upstream key names), with the best kernels of this CPU.
    pub fn new(sd: &StateDict) -> Result<Self> {
        Self::with_kernels(sd, Kernels::best())
    }

    /// As [`FireNet::new`], running `k`.
    pub fn with_kernels(sd: &StateDict, k: Kernels) -> Result<Self> {
        Ok(Self {
            head: Conv2d::load_sym(sd, "net.head.conv.conv2d", 5, C, 3, 1, 1)?.with_kernels(k),
            head_gru: ConvGru::new(sd, "net.head.recurrent_block", C, k)?,
            res0: ResidualBlock::new(sd, "net.resblocks.0.conv", C, k)?,
            res0_gru: ConvGru::new(sd, "net.resblocks.0.recurrent_block", C, k)?,
            res1: ResidualBlock::new(sd, "net.resblocks.1", C, k)?,
            pred: Conv2d::load_sym(sd, "net.pred.conv2d", C, 1, 1, 1, 0)?.with_kernels(k),
        })
    }

    /// One step on a LegacyNorm-ed 5×H×W voxel grid; returns the raw image (1×H×W, no activation). A
    /// state of another size starts a fresh sequence. The same signature as [`E2p::step`](super::e2p::E2p::step).
    pub fn step(&self, x: &Tensor, state: &mut FireNetState) -> Result<Tensor> {
        self.step_in_place(x, state).cloned()
    }

    /// As [`FireNet::step`], leaving the image in `state` (no allocation once the state exists).
    fn step_in_place<'s>(&self, x: &Tensor, state: &'s mut FireNetState) -> Result<&'s Tensor> {
        if x.c != 5 {
            return Err(Error::Input(format!("FireNet needs 5 bins, got {}", x.c)));
        }
        let s = state;
        s.head.ensure(C, x.h, x.w);
        s.res0.ensure(C, x.h, x.w);
        let all = tiles::all(x.h, x.w);
        let act = Active {
            tiles: &all,
            rects: None,
            track: false,
        };
        self.head.forward_into(&[x.into()], &mut s.x, None, None, Act::Relu);
        self.head_gru.step((&s.x).into(), &mut s.head, &mut s.gru, &act);
        self.res0.step(&s.head, &mut s.r, &mut s.t, None);
        self.res0_gru.step((&s.r).into(), &mut s.res0, &mut s.gru, &act);
        self.res1.step(&s.res0, &mut s.r, &mut s.t, None);
        self.pred
            .forward_into(&[(&s.r).into()], &mut s.pred, None, None, Act::None);
        Ok(&s.pred)
    }
}

/// Polarization FireNet: four FireNet sequences, one per polarizer channel (channel order 0°, 45°,
/// 90°, 135°), for one sensor size and mosaic.
pub struct PolarizationFireNet {
    net: FireNet,
    mosaic: MosaicLayout,
    geometry: SensorGeometry,
}

/// Polarization FireNet's recurrent state: its four sequences, and one channel's events and voxel grid
/// kept between steps. `Default` is a fresh sequence.
#[derive(Debug, Clone, Default)]
pub struct PolarizationFireNetState {
    channels: [FireNetState; 4],
    events: EventBatch,
    voxel: Tensor,
}

impl PolarizationFireNetState {
    /// Writes the four sequences' recurrent states for a checkpoint.
    pub fn save(&self, w: &mut polfuse_io::output::snapshot::SnapshotWriter) {
        for s in &self.channels {
            s.head.save(w);
            s.res0.save(w);
        }
    }

    /// Reads what [`PolarizationFireNetState::save`] wrote.
    pub fn restore(r: &mut polfuse_io::output::snapshot::SnapshotReader) -> polfuse_io::Result<Self> {
        let mut s = Self::default();
        for c in &mut s.channels {
            *c = FireNetState {
                head: Tensor::load(r)?,
                res0: Tensor::load(r)?,
                ..Default::default()
            };
        }
        Ok(s)
    }
}

/// The baseline's uint8 intensity, AoLP and DoLP images and the four raw channel outputs.
pub struct PolarizationFireNetOutput {
    /// Intensity, trunc((I0 + I90)/2) of the channels' uint8 images, per macro-pixel.
    pub intensity: Vec<u8>,
    /// AoLP, the uint8 code trunc((AoLP + π/2)·255/π).
    pub aolp: Vec<u8>,
    /// DoLP, trunc(DoLP·255).
    pub dolp: Vec<u8>,
    /// The four polarizer channels' FireNet outputs (0°, 45°, 90°, 135°).
    pub channels: [Tensor; 4],
}

impl PolarizationFireNet {
    /// Polarization FireNet with FireNet's weights `sd` for a `geometry` sensor behind `mosaic`, with
    /// the best kernels of this CPU.
    pub fn new(sd: &StateDict, mosaic: MosaicLayout, geometry: SensorGeometry) -> Result<Self> {
        Self::with_kernels(sd, mosaic, geometry, Kernels::best())
    }

    /// As [`PolarizationFireNet::new`], running `k`.
    pub fn with_kernels(sd: &StateDict, mosaic: MosaicLayout, geometry: SensorGeometry, k: Kernels) -> Result<Self> {
        if !matches!(mosaic, MosaicLayout::Polarized(_)) {
            return Err(Error::Input("Polarization FireNet needs a polarized mosaic".into()));
        }
        if geometry.width < 2 || geometry.height < 2 {
            return Err(Error::Input(format!(
                "Polarization FireNet needs a sensor of at least 2x2 pixels, got {}x{}",
                geometry.width, geometry.height
            )));
        }
        Ok(Self {
            net: FireNet::with_kernels(sd, k)?,
            mosaic,
            geometry,
        })
    }

    /// The sensor it was built for.
    pub fn geometry(&self) -> SensorGeometry {
        self.geometry
    }

    /// One window of full-sensor events; events outside the sensor are left out. The same signature
    /// as [`E2p::step`](super::e2p::E2p::step).
    pub fn step(&self, events: &EventBatch, state: &mut PolarizationFireNetState) -> Result<PolarizationFireNetOutput> {
        let (w, h) = (self.geometry.width as usize / 2, self.geometry.height as usize / 2);
        let mut outs: Vec<Tensor> = Vec::with_capacity(4);
        for (k, angle) in PolarizerAngle::ALL.iter().enumerate() {
            let (dx, dy) = self.mosaic.offset_of(*angle).expect("polarized");
            let ch = &mut state.events;
            ch.clear();
            for e in events.iter() {
                let (x, y) = (e.x as usize, e.y as usize);
                if x % 2 == dx && y % 2 == dy && x / 2 < w && y / 2 < h {
                    ch.push(polfuse_io::Event {
                        x: e.x / 2,
                        y: e.y / 2,
                        ..e
                    });
                }
            }
            let v = &mut state.voxel;
            voxel_into(ch, 5, h, w, &mut v.data)?;
            (v.c, v.h, v.w) = (5, h, w);
            legacy_norm(&mut v.data);
            outs.push(self.net.step_in_place(v, &mut state.channels[k])?.clone());
        }
        let u: Vec<Vec<u8>> = outs
            .iter()
            .map(|t| t.data.iter().map(|&v| unit_to_u8(v as f64)).collect())
            .collect();
        let n = w * h;
        let (mut intensity, mut aolp, mut dolp) = (vec![0u8; n], vec![0u8; n], vec![0u8; n]);
        for i in 0..n {
            // As upstream (numpy on the uint8 values as floats).
            let (u0, u45, u90, u135) = (u[0][i] as f64, u[1][i] as f64, u[2][i] as f64, u[3][i] as f64);
            let (s0, s1, s2) = (u0 + u90, u0 - u90, u45 - u135);
            intensity[i] = (s0 / 2.0) as u8;
            // In the E2PD order: half-angle, + π/2, then × the constant 255/π (bit-exact with upstream).
            aolp[i] = aolp_u8_from_stokes(s1, s2);
            dolp[i] = if s0 == 0.0 {
                0
            } else {
                (((s1 * s1 + s2 * s2).sqrt() / s0).clamp(0.0, 1.0) * 255.0) as u8
            };
        }
        let mut it = outs.into_iter();
        let channels = [
            it.next().expect("0"),
            it.next().expect("45"),
            it.next().expect("90"),
            it.next().expect("135"),
        ];
        Ok(PolarizationFireNetOutput {
            intensity,
            aolp,
            dolp,
            channels,
        })
    }
}
