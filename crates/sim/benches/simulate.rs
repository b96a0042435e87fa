//! Simulation speed as a multiple of real time at 346x260, per preset, on all threads of this machine
//! (2 here). Items are consumed in memory (no file writing). Prints one line per preset.
//!
//! `cargo bench -p polfuse-sim --bench simulate [-- SECONDS]`

use polfuse_io::{Item, SensorGeometry};
use polfuse_sim::{preset, Simulator, PRESETS};
use std::time::Instant;

fn main() {
    let seconds: f64 = std::env::args().skip(1).find_map(|a| a.parse().ok()).unwrap_or(1.0);
    let g = SensorGeometry::DAVIS346;
    println!(
        "simulating {seconds} s per preset on {} threads",
        rayon::current_num_threads()
    );
    println!(
        "{:<18} {:>10} {:>12} {:>14} {:>14}",
        "preset", "wall s", "x real time", "events/s", "evals/pixel/s"
    );
    for (name, _) in PRESETS {
        let p = preset(name, 0, g).unwrap();
        let cfg = p.sim_config(0);
        let mut sim = Simulator::new(p.scene.as_ref(), cfg).unwrap();
        let mut events = 0u64;
        let t = Instant::now();
        sim.run((seconds * 1e6) as i64, &mut |i| {
            if let Item::Events(b) = i {
                events += b.len() as u64;
            }
            Ok(())
        })
        .unwrap();
        let wall = t.elapsed().as_secs_f64();
        println!(
            "{name:<18} {wall:>10.2} {:>12.2} {:>14.0} {:>14.1}",
            seconds / wall,
            events as f64 / seconds,
            sim.stats.pixel_evaluations as f64 / g.pixels() as f64 / seconds
        );
    }
}
