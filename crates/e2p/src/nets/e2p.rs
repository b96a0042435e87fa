//! E2P, class `V16` of Mei et al., "Deep Polarization Reconstruction with PDAVIS Events" (CVPR 2023),
//! and its E2PSC sin/cos variant, exactly as published (`e2p.md` §2): per branch (i, a, d) an RPPP head,
//! ConvGRU, residual block, a second ConvGRU and residual block, joined twice by Fusion_Weight_IAD, then
//! a 3x3 prediction conv with no activation. Field names follow the state_dict keys.

use crate::checkpoint::StateDict;
use crate::engine::ops::{add, cat, max_pool, mul, relu, sigmoid, tanh, upsample_bilinear};
use crate::engine::{Conv2d, Tensor};
use crate::error::{Error, Result};

const C: usize = 32;
const BINS: usize = 5;

/// The RPPP head: five receptive-field patterns of one macro-pixel, concatenated, then 1x1.
struct Rppp {
    patterns: [Conv2d; 5],
    conv: Conv2d,
}

impl Rppp {
    fn new(sd: &StateDict, p: &str) -> Result<Self> {
        let pads = [(1, 0, 1, 0), (0, 1, 1, 0), (1, 0, 0, 1), (0, 1, 0, 1)];
        let pat = |i: usize| -> Result<Conv2d> {
            if i == 0 {
                Conv2d::load(sd, &format!("{p}.pattern0.0"), BINS, 8, 2, 2, (0, 0, 0, 0))
            } else {
                Conv2d::load(sd, &format!("{p}.pattern{i}.0"), BINS, 8, 3, 2, pads[i - 1])
            }
        };
        Ok(Self {
            patterns: [pat(0)?, pat(1)?, pat(2)?, pat(3)?, pat(4)?],
            conv: Conv2d::load_sym(sd, &format!("{p}.conv.0"), 40, C, 1, 1, 0)?,
        })
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        let outs: Vec<Tensor> = self.patterns.iter().map(|c| relu(c.forward(x))).collect();
        let refs: Vec<&Tensor> = outs.iter().collect();
        relu(self.conv.forward(&cat(&refs)))
    }
}

/// ConvGRU: z = σ(update[x, h]), r = σ(reset[x, h]), n = tanh(out[x, h⊙r]), h' = h⊙(1 − z) + n⊙z. The
/// update and reset gates see the same input, so they run as one convolution with both weight sets.
pub(crate) struct ConvGru {
    update_reset: Conv2d,
    out: Conv2d,
    c: usize,
}

impl ConvGru {
    pub(crate) fn new(sd: &StateDict, p: &str, c: usize) -> Result<Self> {
        let g = |n: &str| Conv2d::load_sym(sd, &format!("{p}.{n}"), 2 * c, c, 3, 1, 1);
        let (u, r) = (g("update_gate")?, g("reset_gate")?);
        Ok(Self {
            update_reset: u.stacked(&r),
            out: g("out_gate")?,
            c,
        })
    }

    pub(crate) fn forward(&self, x: &Tensor, h: Option<&Tensor>) -> Tensor {
        let zeros;
        let h = match h {
            Some(h) => h,
            None => {
                zeros = Tensor::zeros(x.c, x.h, x.w);
                &zeros
            }
        };
        let zr = sigmoid(self.update_reset.forward_cat(&[x, h]));
        let plane = x.h * x.w * self.c;
        let (z, r) = zr.data.split_at(plane);
        let hr = Tensor::from_vec(x.c, x.h, x.w, h.data.iter().zip(r).map(|(h, r)| h * r).collect());
        let n = tanh(self.out.forward_cat(&[x, &hr]));
        let data = h
            .data
            .iter()
            .zip(z)
            .zip(&n.data)
            .map(|((h, z), n)| h * (1.0 - z) + n * z)
            .collect();
        Tensor::from_vec(x.c, x.h, x.w, data)
    }
}

/// out = ReLU(conv2(ReLU(conv1(x))) + x).
pub(crate) struct ResidualBlock {
    conv1: Conv2d,
    conv2: Conv2d,
}

impl ResidualBlock {
    pub(crate) fn new(sd: &StateDict, p: &str, c: usize) -> Result<Self> {
        Ok(Self {
            conv1: Conv2d::load_sym(sd, &format!("{p}.conv1"), c, c, 3, 1, 1)?,
            conv2: Conv2d::load_sym(sd, &format!("{p}.conv2"), c, c, 3, 1, 1)?,
        })
    }

    pub(crate) fn forward(&self, x: &Tensor) -> Tensor {
        relu(add(&self.conv2.forward(&relu(self.conv1.forward(x))), x))
    }
}

/// Fusion_Weight_IAD: a per-channel, per-pixel sigmoid gate on the 96 concatenated channels.
struct FusionWeight {
    conv1: Conv2d,
    conv2: Conv2d,
    conv3: Conv2d,
    conv4: Conv2d,
}

impl FusionWeight {
    fn new(sd: &StateDict, p: &str) -> Result<Self> {
        Ok(Self {
            conv1: Conv2d::load_sym(sd, &format!("{p}.conv1.0"), 3 * C, C, 1, 1, 0)?,
            conv2: Conv2d::load_sym(sd, &format!("{p}.conv2.0"), C, C, 4, 2, 1)?,
            conv3: Conv2d::load_sym(sd, &format!("{p}.conv3.0"), C, C, 3, 1, 1)?,
            conv4: Conv2d::load_sym(sd, &format!("{p}.conv4"), C, 3 * C, 1, 1, 0)?,
        })
    }

    fn weights(&self, x: &Tensor) -> Tensor {
        let c1 = relu(self.conv1.forward(x));
        let c2 = relu(self.conv2.forward(&c1));
        let c3 = relu(self.conv3.forward(&max_pool(&c2, 4)));
        let up = upsample_bilinear(&c3, c1.h, c1.w);
        sigmoid(self.conv4.forward(&add(&c1, &up)))
    }
}

struct Branch {
    head: Rppp,
    g1: ConvGru,
    r1: ResidualBlock,
    g2: ConvGru,
    r2: ResidualBlock,
    pred: Conv2d,
}

/// Recurrent state: [G1, G2] per branch, None before the first step and after a reset.
#[derive(Debug, Clone, Default)]
pub struct E2pState {
    pub i: [Option<Tensor>; 2],
    pub a: [Option<Tensor>; 2],
    pub d: [Option<Tensor>; 2],
}

/// Raw network outputs (no activation): i, a (1 channel; 2 [sin, cos] for E2PSC) and d, at half
/// resolution.
#[derive(Debug, Clone)]
pub struct E2pOutput {
    pub i: Tensor,
    pub a: Tensor,
    pub d: Tensor,
}

/// Named sub-module outputs of one step, for parity checks.
#[derive(Debug, Clone, Default)]
pub struct E2pDebug {
    pub tensors: Vec<(String, Tensor)>,
}

/// The E2P network.
pub struct E2p {
    branches: [Branch; 3],
    fusion1: FusionWeight,
    fusion2: FusionWeight,
    /// True for the E2PSC variant (2-channel AoLP head).
    pub sin_cos: bool,
}

impl E2p {
    /// Builds the network from a V16 or E2PSC state dict (told apart by `pred_a`'s shape).
    pub fn new(sd: &StateDict) -> Result<Self> {
        let sin_cos = sd.get("pred_a.weight").is_some_and(|t| t.shape.first() == Some(&2));
        let branch = |b: &str| -> Result<Branch> {
            let out = if b == "a" && sin_cos { 2 } else { 1 };
            Ok(Branch {
                head: Rppp::new(sd, &format!("head_{b}"))?,
                g1: ConvGru::new(sd, &format!("G1_{b}"), C)?,
                r1: ResidualBlock::new(sd, &format!("R1_{b}"), C)?,
                g2: ConvGru::new(sd, &format!("G2_{b}"), C)?,
                r2: ResidualBlock::new(sd, &format!("R2_{b}"), C)?,
                pred: Conv2d::load_sym(sd, &format!("pred_{b}"), C, out, 3, 1, 1)?,
            })
        };
        Ok(Self {
            branches: [branch("i")?, branch("a")?, branch("d")?],
            fusion1: FusionWeight::new(sd, "fusion_weight1")?,
            fusion2: FusionWeight::new(sd, "fusion_weight2")?,
            sin_cos,
        })
    }

    /// One recurrent step on a 5×H×W voxel grid (H, W ≥ 16); updates `state`.
    pub fn step(&self, x: &Tensor, state: &mut E2pState, mut debug: Option<&mut E2pDebug>) -> Result<E2pOutput> {
        if x.c != BINS || x.h < 16 || x.w < 16 {
            return Err(Error::Input(format!(
                "E2P needs a 5xHxW voxel grid with H, W >= 16, got {}x{}x{}",
                x.c, x.h, x.w
            )));
        }
        let mut record = |name: String, t: &Tensor| {
            if let Some(d) = debug.as_deref_mut() {
                d.tensors.push((name, t.clone()));
            }
        };
        let names = ["i", "a", "d"];
        let states = [&mut state.i, &mut state.a, &mut state.d];
        let mut f: Vec<Tensor> = Vec::with_capacity(3);
        let st_refs = states;
        for (k, b) in self.branches.iter().enumerate() {
            let head = b.head.forward(x);
            record(format!("head_{}", names[k]), &head);
            let g1 = b.g1.forward(&head, st_refs[k][0].as_ref());
            record(format!("G1_{}", names[k]), &g1);
            st_refs[k][0] = Some(g1.clone());
            let r1 = b.r1.forward(&g1);
            record(format!("R1_{}", names[k]), &r1);
            f.push(r1);
        }
        let x1 = cat(&[&f[0], &f[1], &f[2]]);
        let w1 = self.fusion1.weights(&x1);
        record("fusion_weight1".into(), &w1);
        let x1 = mul(&x1, &w1);
        let mut g: Vec<Tensor> = Vec::with_capacity(3);
        for (k, b) in self.branches.iter().enumerate() {
            let fk = x1.channels(k * C..(k + 1) * C);
            let g2 = b.g2.forward(&fk, st_refs[k][1].as_ref());
            record(format!("G2_{}", names[k]), &g2);
            st_refs[k][1] = Some(g2.clone());
            let r2 = b.r2.forward(&g2);
            record(format!("R2_{}", names[k]), &r2);
            g.push(r2);
        }
        let x2 = cat(&[&g[0], &g[1], &g[2]]);
        let w2 = self.fusion2.weights(&x2);
        record("fusion_weight2".into(), &w2);
        let x2 = mul(&x2, &w2);
        let out: Vec<Tensor> = self
            .branches
            .iter()
            .enumerate()
            .map(|(k, b)| b.pred.forward(&x2.channels(k * C..(k + 1) * C)))
            .collect();
        let mut it = out.into_iter();
        Ok(E2pOutput {
            i: it.next().expect("i"),
            a: it.next().expect("a"),
            d: it.next().expect("d"),
        })
    }
}

impl E2pOutput {
    /// The AoLP output in the [0, 1] encoding: `a` itself for V16, atan2(s, c + 1e-6)/(2π) + 0.5 (in f32)
    /// for E2PSC's [sin, cos] pair.
    pub fn aolp_unit(&self) -> Tensor {
        if self.a.c == 2 {
            let plane = self.a.h * self.a.w;
            let (s, c) = self.a.data.split_at(plane);
            let data = s
                .iter()
                .zip(c)
                .map(|(&s, &c)| s.atan2(c + 1e-6) / (2.0 * std::f32::consts::PI) + 0.5)
                .collect();
            Tensor::from_vec(1, self.a.h, self.a.w, data)
        } else {
            self.a.clone()
        }
    }

    /// Physical units on the macro-pixel grid: intensity = i, AoLP = π·(a − ½) radians folded into
    /// (−π/2, π/2], DoLP = d clamped to [0, 1]; non-finite values become 0.
    pub fn to_polarization(&self) -> polfuse_io::PolarizationImage {
        let a = self.aolp_unit();
        let (w, h) = (self.i.w, self.i.h);
        let mut img = polfuse_io::PolarizationImage::zeros(w, h);
        let finite = |v: f32| if v.is_finite() { v } else { 0.0 };
        for k in 0..w * h {
            img.intensity[k] = finite(self.i.data[k]);
            let mut phi = polfuse_io::polarization::unit_to_aolp(finite(a.data[k]) as f64);
            phi = polfuse_io::polarization::aolp_of((2.0 * phi).cos(), (2.0 * phi).sin());
            img.aolp[k] = phi as f32;
            img.dolp[k] = finite(self.d.data[k]).clamp(0.0, 1.0);
        }
        img
    }
}
