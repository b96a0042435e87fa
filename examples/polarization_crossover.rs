//! Can a blend of frames and events per macro-pixel beat the frames on DoLP? Two filters with
//! crossovers α_I and α_P run side by side; each macro-pixel takes the common mode of its four channel
//! deviations (L̂ − L^F) from the first and the differential modes (the polarization) from the second.
//! With a constant α this is exactly the filter whose crossover is α_I for intensity and α_P for
//! polarization, because the filter is linear in L̂ − L^F between frames. Scored like
//! `polfuse eval --protocol truth` (nominal thresholds, every 5 ms), beside the frame baseline.
//!
//! `cargo run --release --example polarization_crossover -- [SCENE] [SECONDS] [LOG_OFFSET]`
//! (default fast-motion, 0.5 s, 10); `ALPHAS=a,b,..` sets the crossovers in rad/s.

use polfuse::eval::truth::{errors, Errors};
use polfuse_fusion::polarization_readout::frame_polarization;
use polfuse_fusion::{CfConfig, ComplementaryFilter, Thresholds};
use polfuse_io::{Frame, Item, MosaicLayout, PolarizationImage, SensorGeometry, StokesConvention};
use polfuse_sim::{preset, SimConfig, Simulator};

#[derive(Default, Clone, Copy)]
struct Mean(f64, f64, f64, usize);

impl Mean {
    fn add(&mut self, e: Errors) {
        *self = Mean(
            self.0 + e.intensity_log_mae,
            self.1 + e.aolp_weighted_mae_deg,
            self.2 + e.dolp_mae,
            self.3 + 1,
        );
    }
    fn show(&self) -> String {
        let n = self.3.max(1) as f64;
        format!("{:.4} / {:5.2} / {:.4}", self.0 / n, self.1 / n, self.2 / n)
    }
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let scene = args.next().unwrap_or_else(|| "fast-motion".into());
    let seconds: f64 = args.next().map_or(Ok(0.5), |s| s.parse())?;
    let offset: f64 = args.next().map_or(Ok(10.0), |s| s.parse())?;
    let alphas: Vec<f64> = match std::env::var("ALPHAS") {
        Ok(v) => v.split(',').map(str::parse).collect::<Result<_, _>>()?,
        Err(_) => vec![2.0 * std::f64::consts::PI, 20.0, 60.0, 200.0, 1000.0, 1e7],
    };
    let g = SensorGeometry::DAVIS346;
    let (mosaic, conv) = (MosaicLayout::E2P, StokesConvention::default());
    let p = preset(&scene, 0, g)?;
    let cfg = SimConfig {
        truth_every_us: Some(5000),
        ..p.sim_config(0)
    };
    let mut thresholds = Thresholds::uniform(0.2, 0.2);
    thresholds.domain.offset = offset;
    let domain = thresholds.domain;
    let mut filters = Vec::new();
    for &a in &alphas {
        let c = CfConfig {
            alpha_rad_s: a,
            adaptive: None,
            thresholds: thresholds.clone(),
            mosaic,
            ..CfConfig::default()
        };
        filters.push(ComplementaryFilter::new(g, c)?);
    }
    let n = alphas.len();
    let (mut frames, mut blends) = (Mean::default(), vec![Mean::default(); n * n]);
    let (mut last, mut lf): (Option<Frame>, Vec<f32>) = (None, Vec::new());
    let mut logs = vec![Vec::new(); n];
    let w = g.width as usize;
    let mut linear = vec![0f32; g.pixels()];
    let mut sim = Simulator::new(p.scene.as_ref(), cfg)?;
    sim.run((seconds * 1e6) as i64, &mut |item| {
        let fail = |e: polfuse_fusion::Error| polfuse_sim::Error::Sink(e.to_string());
        match item {
            Item::Events(b) => {
                for f in &mut filters {
                    f.events(&b).map_err(fail)?;
                }
            }
            Item::Frame(frame) => {
                for f in &mut filters {
                    f.frame(&frame).map_err(fail)?;
                }
                domain.log_frame(&frame, &mut lf);
                last = Some(frame);
            }
            // Only the regular grid is scored, as in the truth protocol.
            Item::Truth(t) if t.timestamp_us % 5000 != 0 => {}
            Item::Truth(t) => {
                let Some(frame) = &last else { return Ok(()) };
                frames.add(errors(
                    &frame_polarization(frame, mosaic, conv).map_err(fail)?,
                    &t.image,
                ));
                for (f, log) in filters.iter().zip(&mut logs) {
                    f.readout_log(t.timestamp_us, log).map_err(fail)?;
                }
                let e = filters[0].exposure_term();
                for i in 0..n {
                    for j in 0..n {
                        for v in 0..g.height as usize / 2 {
                            for u in 0..w / 2 {
                                let px = [0, 1, w, w + 1].map(|d| 2 * v * w + 2 * u + d);
                                let dev = |k: usize, q: usize| logs[k][q] as f64 - lf[q] as f64;
                                let common_i = px.iter().map(|&q| dev(i, q)).sum::<f64>() / 4.0;
                                let common_p = px.iter().map(|&q| dev(j, q)).sum::<f64>() / 4.0;
                                for &q in &px {
                                    let l = lf[q] as f64 + common_i + dev(j, q) - common_p;
                                    linear[q] = (domain.dn8_of(l, e) / 255.0) as f32;
                                }
                            }
                        }
                        let img = PolarizationImage::from_mosaic(&linear, g, mosaic, conv)
                            .map_err(|e| polfuse_sim::Error::Sink(e.to_string()))?;
                        blends[i * n + j].add(errors(&img, &t.image));
                    }
                }
            }
        }
        Ok(())
    })?;
    println!("{scene}, {seconds} s, ln(DN8 + {offset}), constant α (intensity |Δln| / weighted AoLP ° / DoLP MAE)");
    println!("frames                     {}", frames.show());
    for i in 0..n {
        for j in 0..n {
            println!(
                "α_I {:9.1}  α_P {:9.1}  {}",
                alphas[i],
                alphas[j],
                blends[i * n + j].show()
            );
        }
    }
    Ok(())
}
