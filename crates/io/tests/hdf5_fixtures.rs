//! The HDF5 fixtures written by h5py (an independent writer): both layouts, and the tiny E2PD file of
//! the parity set with its ground truth compared to the upstream dataset loader's output.

mod common;

use polfuse_io::format::read_all;
use polfuse_io::polarization::aolp_to_unit;
use polfuse_io::testing::events_before_frames;
use polfuse_io::{Format, Item, ReaderOptions};

#[test]
fn e2pd_layout_sample() {
    let Some(fx) = common::fixtures() else { return };
    let mut r = polfuse_io::open(fx.join("h5/e2pd_layout_sample.h5"), &ReaderOptions::default()).unwrap();
    assert_eq!(r.info().format, Format::E2pd);
    assert_eq!((r.info().geometry.width, r.info().geometry.height), (346, 260));
    let items = read_all(r.as_mut()).unwrap();
    common::assert_time_ordered(&items);
    let (ev, frames, truth) = common::collect(&items);
    assert_eq!(ev.len(), 5000);
    assert_eq!(frames.len(), 3);
    assert_eq!(truth, 0, "intensity alone is not a full ground truth");
    assert_eq!((ev.t[0], ev.x[0], ev.y[0], ev.polarity[0]), (5, 116, 120, true));
    assert_eq!(
        frames.iter().map(|f| f.timestamp_us).collect::<Vec<_>>(),
        vec![0, 33_333, 66_666]
    );
    // frame_idx in the file: [0, 1598, 3324] = events before each frame.
    assert_eq!(ev.t.iter().filter(|&&t| t < 33_333).count(), 1598);
    assert_eq!(ev.t.iter().filter(|&&t| t < 66_666).count(), 3324);
}

#[test]
fn event_cnn_layout_sample() {
    let Some(fx) = common::fixtures() else { return };
    let mut r = polfuse_io::open(
        fx.join("h5/event_cnn_minimal_layout_sample.h5"),
        &ReaderOptions::default(),
    )
    .unwrap();
    assert_eq!(r.info().format, Format::EventCnn);
    assert_eq!(
        (r.info().geometry.width, r.info().geometry.height),
        (346, 260),
        "sensor_resolution is (H, W) here"
    );
    let span = r.indexed_span();
    let items = read_all(r.as_mut()).unwrap();
    common::assert_time_ordered(&items);
    let (ev, frames, _) = common::collect(&items);
    assert_eq!(ev.len(), 5000);
    // The span from the first and last event rows and the image times, before any item was read.
    let last = ev.t[ev.len() - 1].max(frames.last().unwrap().timestamp_us);
    assert_eq!(span, Some((ev.t[0].min(frames[0].timestamp_us), last)));
    // h5py reads 2454 ON events from events/ps; the file's num_pos attribute (2500) disagrees with its own data.
    assert_eq!(ev.on_count(), 2454);
    assert_eq!(
        (ev.t[0], ev.x[0], ev.polarity[0], ev.polarity[1]),
        (19, 235, false, true)
    );
    assert_eq!(
        frames.iter().map(|f| f.timestamp_us).collect::<Vec<_>>(),
        vec![0, 30_000, 60_000]
    );
    assert!(ev.x.iter().all(|&x| x < 346) && ev.y.iter().all(|&y| y < 260));
}

#[test]
fn tiny_e2pd_truth_matches_the_upstream_loader() {
    let Some(fx) = common::fixtures() else { return };
    let dir = fx.join("parity/small");
    let mut r = polfuse_io::open(dir.join("e2pd_style_tiny.h5"), &ReaderOptions::default()).unwrap();
    assert_eq!((r.info().geometry.width, r.info().geometry.height), (80, 64));
    let items = read_all(r.as_mut()).unwrap();
    let truths: Vec<_> = items
        .iter()
        .filter_map(|i| if let Item::Truth(t) = i { Some(t.clone()) } else { None })
        .collect();
    assert_eq!(truths.len(), 3);
    let (ev, _, _) = common::collect(&items);
    assert_eq!(ev.len(), 3150);
    for (k, t) in truths.iter().enumerate() {
        let (shape, gi) = common::read_npy(&dir.join(format!("gt_intensity_step{k}.npy")));
        assert_eq!(shape, vec![1, 32, 40]);
        let (_, ga) = common::read_npy(&dir.join(format!("gt_aolp_step{k}.npy")));
        let (_, gd) = common::read_npy(&dir.join(format!("gt_dolp_step{k}.npy")));
        for i in 0..32 * 40 {
            assert!((t.image.intensity[i] as f64 - gi[i]).abs() < 1e-6);
            assert!((aolp_to_unit(t.image.aolp[i] as f64) - ga[i]).abs() < 1e-6);
            assert!((t.image.dolp[i] as f64 - gd[i]).abs() < 1e-6);
        }
        // The window of step k is exactly the events of e2p_events_step{k}.npy.
        let (eshape, e) = common::read_npy(&dir.join(format!("e2p_events_step{k}.npy")));
        let lo = [0, 900, 1950][k];
        assert_eq!(eshape[0], [900, 1050, 1200][k]);
        assert_eq!(ev.t[lo] as f64, e[0]);
        assert_eq!(ev.x[lo] as f64, e[1]);
    }
}

/// A file laid out as upstream's my_merge_h5.py writes it (tests/data/e2pd_frame_idx_fixture.py), with
/// runs of events at the frame times and `/frame_idx` inside them: each frame comes after exactly the
/// events its index counts, in any batch size, so between-frames windows are upstream's. An index no
/// timestamp agrees with is not followed from that frame on.
#[test]
fn e2pd_frames_come_where_the_stored_frame_idx_puts_them() {
    let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data");
    for batch in [1 << 16, 100, 7] {
        assert_eq!(
            events_before_frames(&data.join("e2pd_frame_idx.h5"), batch),
            vec![344, 1392, 2388, 3504],
            "batches of {batch}"
        );
    }
    // Frame 2's index is 300 events past its time: frames 0 and 1 follow the indices, then the
    // timestamps (the first event at or after 70 ms is row 2388 − 0, the run's start).
    let bad = events_before_frames(&data.join("e2pd_frame_idx_bad.h5"), 1 << 16);
    assert_eq!(bad[..2], [344, 1392]);
    assert_eq!(bad[2], 2388, "frame 2 by its time");
    assert_eq!(bad[3], 3464, "frame 3 by its time: the first event of its run");
    // Time order holds for both (a frame at T after every event before T, before every event after T,
    // and among those at T where the index says).
    for f in ["e2pd_frame_idx.h5", "e2pd_frame_idx_bad.h5"] {
        let mut r = polfuse_io::open(data.join(f), &ReaderOptions::default()).unwrap();
        let items = read_all(r.as_mut()).unwrap();
        common::assert_time_ordered_with_ties(&items);
    }
}
