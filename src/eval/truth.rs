//! Scoring against exact ground truth on simulated data: the complementary filter and the frame-only
//! baseline (polarization of the latest frame) are compared with the simulator's truth at every truth
//! sample after the first frame (frame times and every `truth_every_us`). Metrics follow `metrics.md`:
//! intensity as mean |ln(I + 1/255) − ln(I_gt + 1/255)| (full-scale units, robust across HDR), AoLP as the
//! DoLP-weighted circular π-periodic mean absolute error in degrees, DoLP as mean absolute error.

use polfuse_fusion::polarization_readout::{filter_polarization, frame_polarization};
use polfuse_fusion::{CfConfig, ComplementaryFilter};
use polfuse_io::{Frame, Item, PolarizationImage, StokesConvention};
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
    pub cf: Errors,
    pub frames: Errors,
}

/// The per-sample errors of `est` against `gt`.
pub fn errors(est: &PolarizationImage, gt: &PolarizationImage) -> Errors {
    let eps = 1.0 / 255.0;
    let n = gt.intensity.len() as f64;
    let (mut ei, mut ed, mut ea, mut wsum) = (0.0, 0.0, 0.0, 0.0);
    for i in 0..gt.intensity.len() {
        ei += ((est.intensity[i] as f64 + eps).ln() - (gt.intensity[i] as f64 + eps).ln()).abs();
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

/// Simulates `scene` for `seconds` and scores both methods every `truth_every_us`.
pub fn run(
    scene: &str,
    seconds: f64,
    seed: u64,
    filter: &CfConfig,
    truth_every_us: i64,
) -> anyhow::Result<TruthResult> {
    let p = preset(scene, seed, polfuse_io::SensorGeometry::DAVIS346)?;
    run_preset(p, seconds, seed, filter, truth_every_us)
}

/// [`run`] on a preset built by the caller (for example with other sensor settings).
pub fn run_preset(
    p: Preset,
    seconds: f64,
    seed: u64,
    filter: &CfConfig,
    truth_every_us: i64,
) -> anyhow::Result<TruthResult> {
    let g = polfuse_io::SensorGeometry::DAVIS346;
    let scene = p.name.clone();
    let cfg = SimConfig {
        dvs: p.dvs,
        aps: p.aps,
        seed,
        truth_every_us: Some(truth_every_us),
        ..SimConfig::default()
    };
    let mut sim = Simulator::new(p.scene.as_ref(), cfg)?;
    let mut cf = ComplementaryFilter::new(g, filter.clone())?;
    let mut latest: Option<Frame> = None;
    let (mut sum_cf, mut sum_fr, mut samples, mut events) = (Errors::default(), Errors::default(), 0usize, 0u64);
    let mut scratch = Vec::new();
    let mut failure: Option<anyhow::Error> = None;
    let add = |s: &mut Errors, e: Errors| {
        s.intensity_log_mae += e.intensity_log_mae;
        s.aolp_weighted_mae_deg += e.aolp_weighted_mae_deg;
        s.dolp_mae += e.dolp_mae;
    };
    let run = sim.run((seconds * 1e6).round() as i64, &mut |item| {
        let step = (|| -> anyhow::Result<()> {
            match item {
                Item::Events(b) => {
                    events += b.len() as u64;
                    if cf.has_frame() {
                        cf.events(&b)?;
                    }
                }
                Item::Frame(f) => {
                    cf.frame(&f)?;
                    latest = Some(f);
                }
                Item::Truth(t) => {
                    let Some(f) = &latest else { return Ok(()) };
                    let est = filter_polarization(&cf, t.timestamp_us, StokesConvention::E2p, &mut scratch)?;
                    let base = frame_polarization(f, filter.mosaic, StokesConvention::E2p)?;
                    add(&mut sum_cf, errors(&est, &t.image));
                    add(&mut sum_fr, errors(&base, &t.image));
                    samples += 1;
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
    anyhow::ensure!(samples > 0, "no truth sample after the first frame; simulate longer");
    let avg = |s: Errors| Errors {
        intensity_log_mae: s.intensity_log_mae / samples as f64,
        aolp_weighted_mae_deg: s.aolp_weighted_mae_deg / samples as f64,
        dolp_mae: s.dolp_mae / samples as f64,
    };
    Ok(TruthResult {
        scene,
        seconds,
        seed,
        samples,
        events,
        cf: avg(sum_cf),
        frames: avg(sum_fr),
    })
}
