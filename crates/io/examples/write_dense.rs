//! Writes a dense synthetic AEDAT 4 file for profiling: `cargo run --release -p polfuse-io --example write_dense -- OUT N`.
fn main() {
    let mut args = std::env::args().skip(1);
    let out = args.next().expect("OUT");
    let n: usize = args.next().map_or(2_000_000, |s| s.parse().expect("N"));
    let g = polfuse_io::SensorGeometry::DAVIS346;
    let (ev, _) = polfuse_io::testing::pattern(g, 1_600_000_000_000_000, 1_000_000, n, 0, 8, 0, 42);
    let mut w = polfuse_io::format::aedat4::Aedat4Writer::create(std::path::Path::new(&out), g, Default::default())
        .expect("create");
    w.write_events(&ev).expect("write");
    w.finish().expect("finish");
}
