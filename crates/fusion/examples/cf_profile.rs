//! Runs the filter over a recording's events N times (for profiling):
//! `cargo run --release -p polfuse-fusion --example cf_profile -- FILE N`.
use polfuse_fusion::{CfConfig, ComplementaryFilter};
use polfuse_io::{EventBatch, Item, MosaicLayout, ReaderOptions};
fn main() {
    let mut a = std::env::args().skip(1);
    let path = a.next().expect("FILE");
    let n: usize = a.next().map_or(40, |s| s.parse().expect("N"));
    let mut r = polfuse_io::open(
        &path,
        &ReaderOptions {
            mosaic: Some(MosaicLayout::None),
            ..Default::default()
        },
    )
    .expect("open");
    let g = r.info().geometry;
    let mut batches: Vec<EventBatch> = Vec::new();
    while let Some(i) = r.next_item().expect("read") {
        if let Item::Events(b) = i {
            batches.push(b);
        }
    }
    let span = batches.last().and_then(|b| b.last_t()).unwrap() + 1;
    let shifted: Vec<Vec<EventBatch>> = (0..n)
        .map(|k| {
            batches
                .iter()
                .map(|b| {
                    let mut s = b.clone();
                    s.t.iter_mut().for_each(|t| *t += k as i64 * span);
                    s
                })
                .collect()
        })
        .collect();
    let mut cf = ComplementaryFilter::new(
        g,
        CfConfig {
            mosaic: MosaicLayout::None,
            ..Default::default()
        },
    )
    .expect("filter");
    let t = std::time::Instant::now();
    let mut total = 0;
    for rep in &shifted {
        for b in rep {
            cf.events(b).expect("events");
            total += b.len();
        }
    }
    let secs = t.elapsed().as_secs_f64();
    println!("{total} events in {secs:.3} s: {:.1} Mev/s", total as f64 / secs / 1e6);
}
