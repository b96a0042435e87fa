//! How the polarization deadband of the filter's readout trades off: one preset scored against exact
//! truth (`polfuse eval --protocol truth`, nominal thresholds 0.2, readouts every 5 ms) for each
//! crossover α and deadband k (in contrast thresholds; 0 is the filter without it), beside the frames.
//!
//! `cargo run --release --example polarization_deadband -- [SCENE] [SECONDS]` (default fast-motion,
//! 0.5 s); `ALPHAS=a,b,..` and `DEADBANDS=k,..` set the values swept.

use polfuse::eval::truth::{run, Errors};
use polfuse_fusion::{CfConfig, Thresholds};

fn list(var: &str, default: &[f64]) -> anyhow::Result<Vec<f64>> {
    match std::env::var(var) {
        Ok(v) => Ok(v.split(',').map(str::parse).collect::<Result<_, _>>()?),
        Err(_) => Ok(default.to_vec()),
    }
}

fn show(e: &Errors) -> String {
    format!(
        "{:.4} / {:5.2} / {:.4}",
        e.intensity_log_mae, e.aolp_weighted_mae_deg, e.dolp_mae
    )
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let scene = args.next().unwrap_or_else(|| "fast-motion".into());
    let seconds: f64 = args.next().map_or(Ok(0.5), |s| s.parse())?;
    let alphas = list("ALPHAS", &[2.0 * std::f64::consts::PI, 20.0])?;
    let deadbands = list("DEADBANDS", &[0.0, 0.5, 1.0, 1.5, 2.0])?;
    println!("{scene}, {seconds} s (intensity |Δln| / weighted AoLP ° / DoLP MAE)");
    let mut frames = None;
    for &alpha in &alphas {
        for &k in &deadbands {
            let cfg = CfConfig {
                alpha_rad_s: alpha,
                thresholds: Thresholds::uniform(0.2, 0.2),
                polarization_deadband: k,
                ..CfConfig::default()
            };
            let r = run(&scene, seconds, 0, &cfg, 5000, None)?;
            if frames.is_none() {
                println!("frames                     {}", show(&r.frames));
                frames = Some(r.frames);
            }
            println!("α {alpha:6.2}  deadband {k:3.1}    {}", show(&r.cf));
        }
    }
    Ok(())
}
