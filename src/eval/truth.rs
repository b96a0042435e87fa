//! Scoring against exact ground truth on simulated data: the complementary filter and the frame-only
//! baseline (polarization of the latest frame) are compared with the simulator's truth every
//! `truth_every_us` after the first frame (not at the extra samples the simulator gives at frame times,
//! where the frames would be favoured). The grid itself knows nothing of the frames, but on the presets
//! (frames at 20 + 40k ms) the default 5 ms grid includes every frame time, 1 sample in 8, where the
//! frame baseline holds a fresh frame that the filter has not yet absorbed; this favours the frames a
//! little and is kept so that figures stay comparable. With a network, E2P and the
//! arbiter are scored at the samples where E2P steps, beside the filter and the frames at those samples. Metrics follow `metrics.md`:
//! intensity as mean |ln(I + 1/255) − ln(I_gt + 1/255)| (full-scale units, robust across HDR), AoLP as the
//! DoLP-weighted circular π-periodic mean absolute error in degrees, DoLP as mean absolute error.

use crate::fuse::{Fuser, Method};
use crate::settings::FilterSettings;
use polfuse_fusion::calibration::{Calibration, CalibrationOptions, Calibrator};
use polfuse_fusion::{CfConfig, Thresholds};
use polfuse_io::{Item, PolarizationImage};
use polfuse_sim::{preset, Preset, SimConfig, Simulator};
use serde::Serialize;
use std::f64::consts::PI;

/// Errors of one method, averaged over the truth samples.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Errors {
    pub intensity_log_mae: f64,
    pub aolp_weighted_mae_deg: f64,
    pub dolp_mae: f64,
}

/// Result of the truth protocol.
#[derive(Debug, Clone, Serialize)]
pub struct TruthResult {
    pub scene: String,
    pub seconds: f64,
    pub seed: u64,
    pub samples: usize,
    pub events: u64,
    /// The filter's settings, so that a result says what produced it.
    pub filter: FilterSettings,
    pub cf: Errors,
    pub frames: Errors,
    /// Compute time per second of recording, ms, of each method scored (the arbiter's includes the
    /// filter and the network it needs; `arbiter_own` is its own work alone).
    pub compute_ms_per_s: std::collections::BTreeMap<String, f64>,
    /// With a network: the truth samples at its steps, and E2P and the arbiter scored there (with the
    /// filter and the frames at the same samples, for a fair comparison).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub network: Option<NetworkResult>,
    /// The calibration the filter's thresholds came from, when they were calibrated ([`calibrate`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration: Option<Calibration>,
}

/// The scores at the network's steps.
#[derive(Debug, Clone, Serialize)]
pub struct NetworkResult {
    pub samples: usize,
    pub every_us: i64,
    pub e2p: Errors,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub firenet: Option<Errors>,
    pub arbiter: Errors,
    pub cf: Errors,
    pub frames: Errors,
}

/// A network to score beside the filter: E2P steps every `every_us` (on the events since its last
/// step), and the arbiter blends it with the filter; Polarization FireNet runs on the same windows
/// when given.
pub struct NetworkSetup {
    pub net: polfuse_e2p::nets::e2p::E2p,
    pub firenet: Option<polfuse_e2p::nets::firenet::PolarizationFireNet>,
    pub every_us: i64,
    pub arbiter: polfuse_fusion::ArbiterConfig,
    /// Background-activity filter window for the networks' and the arbiter's events, µs (None: off).
    pub noise_filter_us: Option<i64>,
}

/// The per-sample errors of `est` against `gt`.
pub fn errors(est: &PolarizationImage, gt: &PolarizationImage) -> Errors {
    let eps = 1.0 / 255.0;
    let n = gt.intensity.len() as f64;
    let (mut ei, mut ed, mut ea, mut wsum) = (0.0, 0.0, 0.0, 0.0);
    for i in 0..gt.intensity.len() {
        // Negative intensities (not physical) score as 0.
        let lg = |v: f32| ((v as f64).max(0.0) + eps).ln();
        ei += (lg(est.intensity[i]) - lg(gt.intensity[i])).abs();
        ed += (est.dolp[i] as f64 - gt.dolp[i] as f64).abs();
        let d = (est.aolp[i] as f64 - gt.aolp[i] as f64 + PI / 2.0).rem_euclid(PI) - PI / 2.0;
        let w = gt.dolp[i] as f64;
        ea += w * d.abs();
        wsum += w;
    }
    Errors {
        intensity_log_mae: ei / n,
        aolp_weighted_mae_deg: if wsum > 0.0 { (ea / wsum).to_degrees() } else { 0.0 },
        dolp_mae: ed / n,
    }
}

/// Thresholds calibrated on `scene` as simulated for `seconds` (the same seed, so the same pixels): a
/// first run of the simulator feeds its frames and events, never its truth, to a [`Calibrator`].
/// Channels without enough samples keep `fallback`'s values.
pub fn calibrate(
    scene: &str,
    seconds: f64,
    seed: u64,
    opts: CalibrationOptions,
    fallback: &Thresholds,
) -> anyhow::Result<(Thresholds, Calibration)> {
    let g = polfuse_io::SensorGeometry::DAVIS346;
    let p = preset(scene, seed, g)?;
    let cfg = p.sim_config(seed);
    let mut cal = Calibrator::new(g, polfuse_io::MosaicLayout::E2P, opts);
    let mut sim = Simulator::new(p.scene.as_ref(), cfg)?;
    sim.run((seconds * 1e6).round() as i64, &mut |item| {
        cal.feed(&item);
        Ok(())
    })?;
    let c = cal.finish();
    anyhow::ensure!(
        c.frame_pairs > 0,
        "calibrating on {scene}: {seconds} s of simulation hold fewer than two frames; simulate longer"
    );
    Ok((c.thresholds(fallback), c))
}

/// Simulates `scene` for `seconds` and scores the methods every `truth_every_us`.
pub fn run(
    scene: &str,
    seconds: f64,
    seed: u64,
    filter: &CfConfig,
    truth_every_us: i64,
    network: Option<NetworkSetup>,
) -> anyhow::Result<TruthResult> {
    let p = preset(scene, seed, polfuse_io::SensorGeometry::DAVIS346)?;
    run_preset(p, seconds, seed, filter, truth_every_us, network)
}

#[derive(Default)]
struct Sums {
    sum: Errors,
    n: usize,
}

impl Sums {
    fn add(&mut self, e: Errors) {
        self.sum.intensity_log_mae += e.intensity_log_mae;
        self.sum.aolp_weighted_mae_deg += e.aolp_weighted_mae_deg;
        self.sum.dolp_mae += e.dolp_mae;
        self.n += 1;
    }

    fn mean(&self) -> Errors {
        let n = self.n.max(1) as f64;
        Errors {
            intensity_log_mae: self.sum.intensity_log_mae / n,
            aolp_weighted_mae_deg: self.sum.aolp_weighted_mae_deg / n,
            dolp_mae: self.sum.dolp_mae / n,
        }
    }
}

/// [`run`] on a preset built by the caller (for example with other sensor settings).
pub fn run_preset(
    p: Preset,
    seconds: f64,
    seed: u64,
    filter: &CfConfig,
    truth_every_us: i64,
    network: Option<NetworkSetup>,
) -> anyhow::Result<TruthResult> {
    let g = polfuse_io::SensorGeometry::DAVIS346;
    let scene = p.name.clone();
    let cfg = SimConfig {
        truth_every_us: Some(truth_every_us),
        ..p.sim_config(seed)
    };
    let mut sim = Simulator::new(p.scene.as_ref(), cfg)?;
    let every = network.as_ref().map(|n| n.every_us);
    let mut methods = vec![Method::Frames, Method::Cf];
    if let Some(n) = &network {
        methods.extend([Method::E2p, Method::Arbiter]);
        if n.firenet.is_some() {
            methods.push(Method::FireNet);
        }
    }
    let (net, firenet, arbiter, noise) = match network {
        Some(n) => (Some(n.net), n.firenet, n.arbiter, n.noise_filter_us),
        None => (None, None, Default::default(), None),
    };
    let mut fuser = Fuser::new(g, filter.mosaic, &methods, filter.clone(), net, firenet, arbiter)?;
    if let Some(us) = noise {
        fuser = fuser.with_noise_filter(us);
    }
    // All samples: [frames, cf]; network samples: [frames, cf, e2p, arbiter, (firenet)].
    let (mut all, mut at_net) = ([Sums::default(), Sums::default()], [(); 5].map(|_| Sums::default()));
    let (mut events, mut next_step) = (0u64, None::<i64>);
    let mut failure: Option<anyhow::Error> = None;
    let run = sim.run((seconds * 1e6).round() as i64, &mut |item| {
        let step = (|| -> anyhow::Result<()> {
            match item {
                Item::Events(b) => {
                    events += b.len() as u64;
                    fuser.events(&b)?;
                }
                Item::Frame(f) => fuser.frame(f)?,
                // The simulator also gives truth at every frame time, where the frame baseline is at its
                // best; only the regular grid, which knows nothing of the frames, is scored.
                Item::Truth(t) if t.timestamp_us % truth_every_us != 0 => {}
                Item::Truth(t) => {
                    let ts = t.timestamp_us;
                    let step = every.is_some_and(|e| ts >= *next_step.get_or_insert(ts + e));
                    if step {
                        next_step = next_step.map(|n| n + every.unwrap_or(0));
                    }
                    let r = fuser.readout(ts, step)?;
                    if r.images.is_empty() {
                        return Ok(());
                    }
                    for (k, (_, img)) in r.images.iter().enumerate() {
                        let e = errors(img, &t.image);
                        if k < 2 {
                            all[k].add(e);
                        }
                        if step {
                            at_net[k].add(e);
                        }
                    }
                }
            }
            Ok(())
        })();
        // Stop simulating at the first failure; the failure itself is reported below.
        step.map_err(|e| {
            let msg = e.to_string();
            failure.get_or_insert(e);
            polfuse_sim::Error::Sink(msg)
        })
    });
    if let Some(e) = failure {
        return Err(e);
    }
    run?;
    let samples = all[1].n;
    anyhow::ensure!(samples > 0, "no truth sample after the first frame; simulate longer");
    let costs = fuser.costs();
    let mut compute_ms_per_s: std::collections::BTreeMap<String, f64> = methods
        .iter()
        .map(|&m| (m.name().to_string(), costs.of(m).as_secs_f64() * 1e3 / seconds))
        .collect();
    if methods.contains(&Method::Arbiter) {
        // Its own work alone: scoring the candidates at each frame and blending at each readout.
        compute_ms_per_s.insert("arbiter_own".into(), costs.arbiter.as_secs_f64() * 1e3 / seconds);
    }
    Ok(TruthResult {
        scene,
        seconds,
        seed,
        samples,
        events,
        filter: filter.into(),
        frames: all[0].mean(),
        cf: all[1].mean(),
        compute_ms_per_s,
        network: every.map(|every_us| NetworkResult {
            samples: at_net[0].n,
            every_us,
            frames: at_net[0].mean(),
            cf: at_net[1].mean(),
            e2p: at_net[2].mean(),
            firenet: (at_net[4].n > 0).then(|| at_net[4].mean()),
            arbiter: at_net[3].mean(),
        }),
        calibration: None,
    })
}
