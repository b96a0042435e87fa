//! The real DAVIS346 recording fixtures/real/davis346_street.aedat4: counts, registration of events with
//! frame content, seeking and windows.

mod common;

use polfuse_io::format::{read_all, Recording};
use polfuse_io::window::{WindowSpec, Windows};
use polfuse_io::{MosaicLayout, ReaderOptions};

fn options() -> ReaderOptions {
    ReaderOptions {
        mosaic: Some(MosaicLayout::None),
        ..Default::default()
    }
}

#[test]
fn street_counts_match_the_recording() {
    let Some(fx) = common::fixtures() else { return };
    let path = fx.join("real/davis346_street.aedat4");
    let mut r = polfuse_io::open(&path, &options()).unwrap();
    assert_eq!((r.info().geometry.width, r.info().geometry.height), (346, 260));
    let items = read_all(r.as_mut()).unwrap();
    common::assert_time_ordered(&items);
    let (ev, frames, _) = common::collect(&items);
    assert_eq!(ev.len(), 78_830);
    assert_eq!(frames.len(), 59);
    assert_eq!(ev.on_count(), 41_257);
    for f in &frames {
        assert_eq!(f.exposure_us(), 500);
        assert_eq!((f.width, f.height, f.bit_depth), (346, 260, 8));
    }
    let d: Vec<i64> = frames
        .windows(2)
        .map(|w| w[1].timestamp_us - w[0].timestamp_us)
        .collect();
    assert!(d.iter().all(|&x| (39_000..=41_000).contains(&x)), "25 Hz frames: {d:?}");
    let (min_y, max_y) = (ev.y.iter().min().unwrap(), ev.y.iter().max().unwrap());
    assert_eq!((*min_y, *max_y), (2, 259));
}

/// Pearson correlation of two maps.
fn corr(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut s, mut sa, mut sb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        s += (x - ma) * (y - mb);
        sa += (x - ma).powi(2);
        sb += (y - mb).powi(2);
    }
    s / (sa * sb).sqrt()
}

#[test]
fn events_fall_where_frames_change_not_mirrored_or_shifted() {
    let Some(fx) = common::fixtures() else { return };
    let mut r = polfuse_io::open(fx.join("real/davis346_street.aedat4"), &options()).unwrap();
    let items = read_all(r.as_mut()).unwrap();
    let (ev, frames, _) = common::collect(&items);
    let (w, h) = (346usize, 260usize);
    // Frame-change map: |Δ ln(DN + 10)| between consecutive frames, and event counts between them.
    let mut change = vec![0f64; w * h];
    let mut counts = vec![0f64; w * h];
    for p in frames.windows(2) {
        for (c, (&a, &b)) in change.iter_mut().zip(p[0].pixels.iter().zip(&p[1].pixels)) {
            *c += ((b as f64 + 10.0).ln() - (a as f64 + 10.0).ln()).abs();
        }
        let (a, b) = (p[0].timestamp_us, p[1].timestamp_us);
        for e in ev.iter().filter(|e| e.t >= a && e.t < b) {
            counts[e.y as usize * w + e.x as usize] += 1.0;
        }
    }
    let transformed = |fx: bool, fy: bool, dx: i64, dy: i64| -> Vec<f64> {
        let mut m = vec![0f64; w * h];
        for y in 0..h {
            for x in 0..w {
                let (sx, sy) = (
                    if fx { w - 1 - x } else { x } as i64 + dx,
                    if fy { h - 1 - y } else { y } as i64 + dy,
                );
                if sx >= 0 && sy >= 0 && (sx as usize) < w && (sy as usize) < h {
                    m[y * w + x] = counts[sy as usize * w + sx as usize];
                }
            }
        }
        m
    };
    let good = corr(&transformed(false, false, 0, 0), &change);
    assert!(good > 0.3, "events should correlate with frame changes, r = {good:.3}");
    for (fx, fy) in [(true, false), (false, true), (true, true)] {
        let bad = corr(&transformed(fx, fy, 0, 0), &change);
        assert!(
            good > 3.0 * bad.max(0.01),
            "flip x={fx} y={fy}: r = {bad:.3} vs {good:.3}"
        );
    }
    // Registration: the correlation peaks at zero shift.
    let mut best = (0i64, 0i64, f64::MIN);
    for dy in -4..=4 {
        for dx in -4..=4 {
            let r = corr(&transformed(false, false, dx, dy), &change);
            if r > best.2 {
                best = (dx, dy, r);
            }
        }
    }
    assert_eq!(
        (best.0, best.1),
        (0, 0),
        "best alignment at shift ({}, {}), r = {:.3} vs {good:.3} at (0, 0)",
        best.0,
        best.1,
        best.2
    );
}

#[test]
fn seek_uses_the_data_table() {
    let Some(fx) = common::fixtures() else { return };
    let path = fx.join("real/davis346_street.aedat4");
    let mut all = polfuse_io::open(&path, &options()).unwrap();
    let (ev, frames, _) = common::collect(&read_all(all.as_mut()).unwrap());
    let t = frames[30].timestamp_us;
    let mut rec = Recording::open(&path, &options()).unwrap();
    rec.seek(t).unwrap();
    let items: Vec<_> = rec.by_ref().collect::<Result<_, _>>().unwrap();
    let (ev2, frames2, _) = common::collect(&items);
    assert_eq!(frames2.len(), 29);
    assert_eq!(frames2[0].timestamp_us, t);
    let expected = ev.t.iter().filter(|&&x| x >= t).count();
    assert_eq!(ev2.len(), expected);
    assert!(ev2.t.iter().all(|&x| x >= t));
}

#[test]
fn windows_partition_the_recording() {
    let Some(fx) = common::fixtures() else { return };
    let path = fx.join("real/davis346_street.aedat4");
    let mut rec = Recording::open(&path, &options()).unwrap();
    let ws: Vec<_> = Windows::new(&mut rec, WindowSpec::BetweenFrames)
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(ws.iter().filter(|w| !w.frames.is_empty()).count(), 59);
    assert_eq!(ws.iter().map(|w| w.events.len()).sum::<usize>(), 78_830);
    for w in &ws {
        assert!(
            w.events.t.iter().all(|&t| t >= w.t_start && t < w.t_end),
            "window {}",
            w.index
        );
    }
    let mut rec = Recording::open(&path, &options()).unwrap();
    let ws: Vec<_> = Windows::new(&mut rec, WindowSpec::Duration(50_000))
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(ws.iter().map(|w| w.events.len()).sum::<usize>(), 78_830);
    assert_eq!(ws.iter().map(|w| w.frames.len()).sum::<usize>(), 59);
    assert!(ws
        .windows(2)
        .all(|p| p[1].t_start == p[0].t_end && p[0].t_end - p[0].t_start == 50_000));
    let mut rec = Recording::open(&path, &options()).unwrap();
    let ws: Vec<_> = Windows::new(&mut rec, WindowSpec::EventCount(10_000))
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(ws.len(), 8);
    assert!(ws[..7].iter().all(|w| w.events.len() == 10_000));
    assert_eq!(ws[7].events.len(), 8_830);
}

#[test]
fn frames_can_be_skipped() {
    let Some(fx) = common::fixtures() else { return };
    let opts = ReaderOptions {
        frames: false,
        ..options()
    };
    let mut r = polfuse_io::open(fx.join("real/davis346_street.aedat4"), &opts).unwrap();
    let (ev, frames, _) = common::collect(&read_all(r.as_mut()).unwrap());
    assert_eq!((ev.len(), frames.len()), (78_830, 0));
}
