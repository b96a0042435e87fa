//! polfuse as a library: fuse a recording (the embedded sample without an argument) with the frames,
//! the complementary filter, E2P and the arbiter, every 50 ms, print each method's mean DoLP at the last
//! readout and write the arbiter's image there as a PNG (intensity, AoLP, DoLP side by side).
//!
//!     cargo run --release -p polfuse-pipeline --example embed [RECORDING|-] [OUT.png]
use polfuse_io::format::{open, ReaderOptions, Recording};
use polfuse_pipeline::fuse::{run_grid, Fuser, FuserConfig, Method, Readout};
use polfuse_pipeline::{reconstruct, sample};

fn main() {
    if let Err(e) = run() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let options = ReaderOptions::default();
    let reader = match args.first().map(String::as_str) {
        None | Some("-") => sample::open(&options)?,
        Some(path) => open(path, &options)?,
    };
    let info = reader.info().clone();
    let config = FuserConfig {
        methods: Method::DEFAULT.to_vec(),
        e2p: Some(reconstruct::shipped_e2p()?),
        ..FuserConfig::default()
    };
    let mut fuser = Fuser::new(info.geometry, info.mosaic, config)?;
    let mut last: Option<Readout> = None;
    let n = run_grid(
        &mut Recording::new(reader),
        &mut fuser,
        50_000,
        None,
        None,
        None,
        |r, _, _| {
            last = Some(r);
            Ok::<(), polfuse_pipeline::Error>(())
        },
    )?;
    let last = last.ok_or("no readout")?;
    println!("{}: {n} readouts, the last at {} µs", info.path.display(), last.t_us);
    for (method, img) in &last.images {
        let mean = img.dolp.iter().map(|&d| d as f64).sum::<f64>() / img.dolp.len() as f64;
        println!("  {:<8} mean DoLP {mean:.4}", method.name());
    }
    let arbiter = &last
        .images
        .iter()
        .find(|(m, _)| *m == Method::Arbiter)
        .ok_or("no arbiter")?
        .1;
    let out = args.get(1).map_or("arbiter.png", String::as_str);
    let png = polfuse_io::display::panels_png(arbiter, 1.0, polfuse_io::display::AOLP_MASK, None)?;
    std::fs::write(out, png)?;
    println!("wrote {out}");
    Ok(())
}
