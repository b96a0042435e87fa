//! Decodes a recording N times (for profiling the readers): `cargo run --release -p polfuse-io --example decode_profile -- FILE N`.
fn main() {
    let mut args = std::env::args().skip(1);
    let path = args.next().expect("FILE");
    let n: usize = args.next().map_or(10, |s| s.parse().expect("N"));
    let opts = polfuse_io::ReaderOptions::default();
    let mut total = 0;
    let t = std::time::Instant::now();
    for _ in 0..n {
        let mut r = polfuse_io::open(&path, &opts).expect("open");
        while let Some(item) = r.next_item().expect("decode") {
            if let polfuse_io::Item::Events(b) = item {
                total += b.len();
            }
        }
    }
    let s = t.elapsed().as_secs_f64();
    println!("{total} events in {s:.3} s: {:.1} Mev/s", total as f64 / s / 1e6);
}
