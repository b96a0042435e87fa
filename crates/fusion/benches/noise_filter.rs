//! Background-activity filter throughput on one core, beside the complementary filter's event path on
//! the same events in the same run: the real street fixture (repeated to 2 M events) and a uniform
//! random stream over the whole sensor. Prints events per second of each and their ratio.
//!
//! `cargo bench -p polfuse-fusion --bench noise_filter`

mod common;

use common::time_best;
use polfuse_fusion::background_activity::BackgroundActivityFilter;
use polfuse_fusion::{CfConfig, ComplementaryFilter};
use polfuse_io::testing::XorShift;
use polfuse_io::{Event, EventBatch, Frame, Item, MosaicLayout, ReaderOptions, SensorGeometry};
use std::hint::black_box;

const G: SensorGeometry = SensorGeometry::DAVIS346;

fn street() -> Option<EventBatch> {
    let p =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/real/davis346_street.aedat4");
    if !p.is_file() {
        eprintln!("NOTE: shared fixtures absent: the street case is skipped");
        return None;
    }
    let o = ReaderOptions {
        mosaic: Some(MosaicLayout::None),
        frames: false,
        ..Default::default()
    };
    let mut r = polfuse_io::open(&p, &o).unwrap();
    let mut ev = EventBatch::new();
    while let Some(i) = r.next_item().unwrap() {
        if let Item::Events(b) = i {
            ev.extend_from(&b);
        }
    }
    // Repeated, shifted in time, to 2 M events.
    let span = ev.last_t()? - ev.first_t()? + 1;
    let mut out = EventBatch::new();
    for k in 0..(2_000_000 / ev.len().max(1)).max(1) {
        for e in ev.iter() {
            out.push(Event {
                t: e.t + k as i64 * span,
                ..e
            });
        }
    }
    Some(out)
}

fn random(n: usize) -> EventBatch {
    let mut r = XorShift::new(9);
    (0..n)
        .map(|i| Event {
            t: i as i64,
            x: r.below(G.width as u64) as u16,
            y: r.below(G.height as u64) as u16,
            polarity: r.below(2) == 1,
        })
        .collect()
}

fn main() {
    let mut cases = vec![("random 2M", random(2_000_000))];
    if let Some(s) = street() {
        cases.insert(0, ("street x25", s));
    }
    for (name, ev) in cases {
        let n = ev.len() as f64;
        let mut out = EventBatch::with_capacity(ev.len());
        let t_baf = time_best(&mut || {
            let mut f = BackgroundActivityFilter::new(G, 5_000);
            out.clear();
            f.filter_into(&ev, &mut out);
            black_box(&out);
        });
        let kept = out.len() as f64 / n;
        let frame = Frame::new(G.width, G.height, 8, ev.t[0] - 2, ev.t[0] - 2, vec![128; G.pixels()]).unwrap();
        let t_cf = time_best(&mut || {
            let cfg = CfConfig {
                mosaic: MosaicLayout::None,
                ..Default::default()
            };
            let mut cf = ComplementaryFilter::new(G, cfg).unwrap();
            cf.frame(&frame).unwrap();
            cf.events(&ev).unwrap();
            black_box(&cf);
        });
        println!(
            "{name}: background-activity filter {:.0} M events/s ({:.1} % kept), complementary filter {:.0} M events/s \
             (with its frame update), ratio {:.2}",
            n / t_baf / 1e6,
            100.0 * kept,
            n / t_cf / 1e6,
            t_cf / t_baf
        );
    }
}
