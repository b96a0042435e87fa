//! Every writer round-trips through its reader; RPG text folders and AEDAT 3.1 bytes read back exactly.

mod common;

use polfuse_io::format::aedat2::Aedat2Writer;
use polfuse_io::format::aedat4::{Aedat4Writer, Compression, WriterOptions};
use polfuse_io::format::e2pd::E2pdWriter;
use polfuse_io::format::{aedat3, open_bytes, read_all};
use polfuse_io::polarization::{unit_to_aolp, PolarizationImage};
use polfuse_io::testing::pattern;
use polfuse_io::{EventBatch, Format, Item, MosaicLayout, ReaderOptions, SensorGeometry, Truth};

const G: SensorGeometry = SensorGeometry::DAVIS346;

fn opts() -> ReaderOptions {
    ReaderOptions::default()
}

/// A writer may store each stream whole, one after the other (dv-processing's does, in the caller's
/// order): the packet table puts them back in time order, beyond any reorder window.
#[test]
fn aedat4_streams_stored_apart_read_in_time_order() {
    let dir = tempfile::tempdir().unwrap();
    let (ev, frames) = pattern(G, 1_600_000_000_000_000, 3_000_000, 60_000, 30, 8, 5_000, 2);
    for c in [Compression::None, Compression::Zstd] {
        let path = dir.path().join(format!("{c:?}.aedat4"));
        let wo = WriterOptions {
            compression: c,
            events_per_packet: 1000,
            ..Default::default()
        };
        let mut w = Aedat4Writer::create(&path, G, wo).unwrap();
        w.write_events(&ev).unwrap();
        for f in &frames {
            w.write_frame(f).unwrap();
        }
        w.finish().unwrap();
        let o = ReaderOptions {
            max_frame_lag_us: 10_000,
            max_batch_events: 777,
            ..opts()
        };
        let mut r = polfuse_io::open(&path, &o).unwrap();
        // The span from the packet table, before reading anything.
        let first = ev.t[0].min(frames[0].timestamp_us);
        let last = ev.t[ev.len() - 1].max(frames[frames.len() - 1].timestamp_us);
        assert_eq!(r.indexed_span(), Some((first, last)), "{c:?}");
        let items = read_all(r.as_mut()).unwrap();
        common::assert_time_ordered(&items);
        let (ev2, fr2, _) = common::collect(&items);
        assert_eq!(ev2, ev, "{c:?}");
        assert_eq!(fr2, frames, "{c:?}");
    }
}

#[test]
fn aedat4_round_trip_every_codec() {
    let dir = tempfile::tempdir().unwrap();
    let (ev, frames) = pattern(G, 1_600_000_000_000_000, 2_000_000, 50_000, 5, 8, 5_000, 1);
    for c in [Compression::None, Compression::Lz4, Compression::Zstd] {
        let path = dir.path().join(format!("{c:?}.aedat4"));
        let wo = WriterOptions {
            compression: c,
            events_per_packet: 4096,
            mosaic: Some(MosaicLayout::E2P),
            ..Default::default()
        };
        let mut w = Aedat4Writer::create(&path, G, wo).unwrap();
        let mut i = 0;
        for f in &frames {
            let j = ev.t.partition_point(|&t| t < f.exposure_end_us + 20_000);
            let mut part = polfuse_io::EventBatch::new();
            part.extend_from_range(&ev, i..j);
            w.write_events(&part).unwrap();
            w.write_frame(f).unwrap();
            i = j;
        }
        let mut rest = polfuse_io::EventBatch::new();
        rest.extend_from_range(&ev, i..ev.len());
        w.write_events(&rest).unwrap();
        assert!(!path.exists(), "nothing appears before finish");
        w.finish().unwrap();
        let mut r = polfuse_io::open(&path, &opts()).unwrap();
        assert_eq!(r.info().format, Format::Aedat4);
        assert_eq!(r.info().mosaic, MosaicLayout::E2P);
        let items = read_all(r.as_mut()).unwrap();
        common::assert_time_ordered(&items);
        let (ev2, fr2, _) = common::collect(&items);
        assert_eq!(ev2, ev, "{c:?}");
        assert_eq!(fr2, frames, "{c:?}");
        // The `aedat` crate (flatbuffers-verified decoding) reads our files too.
        let dec = aedat::base::Decoder::new_from_file(&path).unwrap();
        let (mut n_ev, mut n_fr) = (0, 0);
        for p in dec {
            let p = p.unwrap();
            match p.stream_id {
                0 => {
                    n_ev += aedat::events_generated::size_prefixed_root_as_event_packet(&p.buffer)
                        .unwrap()
                        .elements()
                        .unwrap()
                        .len()
                }
                1 => n_fr += 1,
                _ => unreachable!(),
            }
        }
        assert_eq!(
            (n_ev, n_fr),
            (ev.len(), frames.len()),
            "{c:?} as seen by the aedat crate"
        );
    }
}

#[test]
fn aedat4_16_bit_frames_and_seek_on_own_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.aedat4");
    let (ev, frames) = pattern(G, 0, 1_000_000, 20_000, 4, 10, 1_000, 2);
    let mut w = Aedat4Writer::create(&path, G, WriterOptions::default()).unwrap();
    w.write_events(&ev).unwrap();
    for f in &frames {
        w.write_frame(f).unwrap();
    }
    w.finish().unwrap();
    let mut r = polfuse_io::open(&path, &opts()).unwrap();
    let (_, fr2, _) = common::collect(&read_all(r.as_mut()).unwrap());
    assert_eq!(fr2.len(), 4);
    assert_eq!(fr2[1].pixels, frames[1].pixels);
    assert_eq!(fr2[1].bit_depth, 16, "16-bit container from a non-jAER writer");
    // With the bit depth recorded, 10-bit frames come back as 10-bit.
    let p10 = dir.path().join("x10.aedat4");
    let mut w = Aedat4Writer::create(
        &p10,
        G,
        WriterOptions {
            frame_bit_depth: Some(10),
            ..Default::default()
        },
    )
    .unwrap();
    w.write_frame(&frames[0]).unwrap();
    w.finish().unwrap();
    let mut r = polfuse_io::open(&p10, &opts()).unwrap();
    let (_, fr3, _) = common::collect(&read_all(r.as_mut()).unwrap());
    assert_eq!(fr3[0], frames[0]);
    let mut rec = polfuse_io::Recording::open(&path, &opts()).unwrap();
    rec.seek(500_000).unwrap();
    let (ev3, _, _) = common::collect(&rec.collect::<Result<Vec<_>, _>>().unwrap());
    assert_eq!(ev3.len(), ev.t.iter().filter(|&&t| t >= 500_000).count());
}

#[test]
fn aedat2_round_trip_with_flips_and_timestamp_wrap() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.aedat");
    // Starts just before the i32 wrap at 2^31 µs.
    let t0 = (1i64 << 31) - 300_000;
    let (ev, frames) = pattern(G, t0, 600_000, 30_000, 3, 10, 2_000, 3);
    let mut w = Aedat2Writer::new(&path, G, "eu.seebetter.ini.chips.davis.Davis346B");
    w.write_events(&ev).unwrap();
    for f in &frames {
        w.write_frame(f).unwrap();
    }
    w.finish().unwrap();
    let mut r = polfuse_io::open(&path, &opts()).unwrap();
    assert_eq!(r.info().format, Format::Aedat2);
    let items = read_all(r.as_mut()).unwrap();
    common::assert_time_ordered(&items);
    let (ev2, fr2, _) = common::collect(&items);
    assert_eq!(ev2, ev);
    assert_eq!(fr2.len(), 3);
    for (a, b) in fr2.iter().zip(&frames) {
        assert_eq!(a.pixels, b.pixels);
        assert_eq!(
            (a.exposure_start_us, a.exposure_end_us, a.timestamp_us),
            (b.exposure_start_us, b.exposure_end_us, b.timestamp_us)
        );
    }
    // Without the default flips the DVS coordinates come out mirrored, as stored in the file.
    let raw = ReaderOptions {
        event_orientation: Some(polfuse_io::Orientation::IDENTITY),
        ..opts()
    };
    let mut r = polfuse_io::open(&path, &raw).unwrap();
    let (ev3, _, _) = common::collect(&read_all(r.as_mut()).unwrap());
    assert_eq!(ev3.x[0], G.width - 1 - ev.x[0]);
    assert_eq!(ev3.y[0], G.height - 1 - ev.y[0]);
}

#[test]
fn aedat3_reads_polarity_and_frames() {
    let (ev, frames) = pattern(G, (1i64 << 31) - 100_000, 400_000, 10_000, 2, 10, 3_000, 4);
    let bytes = aedat3::encode("DAVIS346B", &ev, &frames).unwrap();
    let mut r = open_bytes("x.aedat3", bytes, &opts()).unwrap();
    assert_eq!(r.info().format, Format::Aedat3);
    let items = read_all(r.as_mut()).unwrap();
    common::assert_time_ordered(&items);
    let (ev2, fr2, _) = common::collect(&items);
    assert_eq!(ev2, ev);
    assert_eq!(fr2.len(), 2);
    assert_eq!(fr2[0].bit_depth, 16);
    assert_eq!(fr2[0].pixels[7], frames[0].pixels[7] << 6);
    assert_eq!(fr2[1].timestamp_us, frames[1].timestamp_us);
}

fn truth_image(seed: u32) -> PolarizationImage {
    let (w, h) = G.macro_size();
    let mut img = PolarizationImage::zeros(w, h);
    for i in 0..w * h {
        let k = (i as u32).wrapping_mul(2654435761).wrapping_add(seed);
        img.intensity[i] = (k % 256) as f32 / 255.0;
        img.aolp[i] = unit_to_aolp(((k >> 8) % 256) as f64 / 255.0) as f32;
        img.dolp[i] = ((k >> 16) % 256) as f32 / 255.0;
    }
    img
}

#[test]
fn e2pd_round_trip_with_truth_and_absolute_times() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.h5");
    let t0 = 1_700_000_000_000_000;
    let (ev, frames) = pattern(G, t0, 300_000, 20_000, 3, 8, 4_000, 5);
    let mut w = E2pdWriter::new(&path, G, None, "test");
    w.write_events(&ev).unwrap();
    for (k, f) in frames.iter().enumerate() {
        w.write_frame(f).unwrap();
        w.write_truth(&Truth {
            timestamp_us: f.timestamp_us,
            image: truth_image(k as u32),
        })
        .unwrap();
    }
    w.finish().unwrap();
    let mut r = polfuse_io::open(&path, &opts()).unwrap();
    assert_eq!(r.info().format, Format::E2pd);
    assert!(r.has_truth());
    // The span from the first and last event rows and the frame times, before any item is read.
    let first = ev.t[0].min(frames[0].timestamp_us);
    let last = ev.t[ev.len() - 1].max(frames[2].timestamp_us);
    assert_eq!(r.indexed_span(), Some((first, last)));
    let items = read_all(r.as_mut()).unwrap();
    common::assert_time_ordered(&items);
    let (ev2, fr2, nt) = common::collect(&items);
    assert_eq!(ev2, ev);
    assert_eq!(nt, 3);
    for (a, b) in fr2.iter().zip(&frames) {
        assert_eq!(
            (a.pixels.clone(), a.timestamp_us, a.exposure_us()),
            (b.pixels.clone(), b.timestamp_us, b.exposure_us())
        );
    }
    let truths: Vec<&Truth> = items
        .iter()
        .filter_map(|i| if let Item::Truth(t) = i { Some(t) } else { None })
        .collect();
    for (k, t) in truths.iter().enumerate() {
        let want = truth_image(k as u32);
        assert_eq!(t.timestamp_us, frames[k].timestamp_us);
        for i in (0..want.intensity.len()).step_by(97) {
            assert!((t.image.intensity[i] - want.intensity[i]).abs() < 1e-6);
            assert!((t.image.dolp[i] - want.dolp[i]).abs() < 1e-6);
            // The E2PD AoLP byte truncates (conventions.md), so a value on the grid may come back 1 LSB low.
            let d = want.aolp[i] - t.image.aolp[i];
            assert!(
                (-1e-5..=std::f32::consts::PI / 255.0 + 1e-5).contains(&d),
                "aolp {} vs {}",
                t.image.aolp[i],
                want.aolp[i]
            );
        }
    }
    // What was read writes back to the same truth bytes, however often (it lost 1 LSB per pass).
    let again = dir.path().join("again.h5");
    let mut w = E2pdWriter::new(&again, G, None, "test");
    w.write_events(&ev2).unwrap();
    for i in &items {
        match i {
            Item::Frame(f) => w.write_frame(f).unwrap(),
            Item::Truth(t) => w.write_truth(t).unwrap(),
            Item::Events(_) => {}
        }
    }
    w.finish().unwrap();
    for name in ["intensity", "aolp", "dolp"] {
        assert_eq!(
            h5_u8(&path, name),
            h5_u8(&again, name),
            "{name} truth after a read-write pass"
        );
    }
    // `source` is a variable-length string, as h5py writes it (upstream's loader needs a str).
    let f = hdf5_pure::File::open(&again).unwrap();
    let attrs = f.root().attrs().unwrap();
    assert!(
        matches!(attrs.get("source"), Some(hdf5_pure::AttrValue::VarLenString(s)) if s == "test"),
        "{:?}",
        attrs.get("source")
    );
    // Missing truth for a frame is an error, not a silent gap.
    let mut w = E2pdWriter::new(&dir.path().join("y.h5"), G, None, "");
    w.write_frame(&frames[0]).unwrap();
    w.write_frame(&frames[1]).unwrap();
    w.write_truth(&Truth {
        timestamp_us: frames[0].timestamp_us,
        image: truth_image(0),
    })
    .unwrap();
    assert!(w.finish().is_err());
    assert!(!dir.path().join("y.h5").exists());
}

#[test]
fn e2pd_event_labels_are_kept_beside_the_events_and_checked() {
    let dir = tempfile::tempdir().unwrap();
    let (ev, frames) = pattern(G, 0, 200_000, 5_000, 2, 8, 4_000, 7);
    let labels: Vec<u8> = (0..ev.len()).map(|i| (i * 7 % 4) as u8).collect();
    let path = dir.path().join("labelled.h5");
    let mut w = E2pdWriter::new(&path, G, None, "test");
    let half = ev.len() / 2;
    let (mut a, mut b) = (EventBatch::new(), EventBatch::new());
    a.extend_from_range(&ev, 0..half);
    b.extend_from_range(&ev, half..ev.len());
    w.write_events(&a).unwrap();
    w.write_event_labels(&labels[..half]);
    w.write_frame(&frames[0]).unwrap();
    w.write_events(&b).unwrap();
    w.write_event_labels(&labels[half..]);
    w.finish().unwrap();
    assert_eq!(
        polfuse_io::format::e2pd::read_event_labels(&path).unwrap(),
        Some(labels.clone())
    );
    // The events read as before: the labels are a column beside them, not in them.
    let items = read_all(polfuse_io::open(&path, &opts()).unwrap().as_mut()).unwrap();
    assert_eq!(common::collect(&items).0, ev);
    // A file without labels has none; labels for some events only are refused, naming the file.
    let plain = dir.path().join("plain.h5");
    let mut w = E2pdWriter::new(&plain, G, None, "");
    w.write_events(&ev).unwrap();
    w.finish().unwrap();
    assert_eq!(polfuse_io::format::e2pd::read_event_labels(&plain).unwrap(), None);
    let short = dir.path().join("short.h5");
    let mut w = E2pdWriter::new(&short, G, None, "");
    w.write_events(&ev).unwrap();
    w.write_event_labels(&labels[1..]);
    let e = w.finish().unwrap_err().to_string();
    assert!(e.contains("short.h5") && e.contains("event labels"), "{e}");
    assert!(!short.exists());
}

#[test]
fn rpg_text_folder_reads_events_and_images() {
    let dir = tempfile::tempdir().unwrap();
    let g = SensorGeometry { width: 40, height: 30 };
    let (ev, frames) = pattern(g, 1_403_636_579_000_000, 200_000, 500, 2, 8, 0, 6);
    let txt = polfuse_io::format::rpg_text::events_txt(g, &ev);
    std::fs::write(dir.path().join("events.txt"), txt).unwrap();
    std::fs::create_dir(dir.path().join("images")).unwrap();
    let mut list = String::new();
    for (k, f) in frames.iter().enumerate() {
        let name = format!("images/frame_{k:08}.png");
        let file = std::fs::File::create(dir.path().join(&name)).unwrap();
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), 40, 30);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header().unwrap().write_image_data(&f.to_u8()).unwrap();
        list += &format!(
            "{}.{:09} {name}\n",
            f.timestamp_us / 1_000_000,
            (f.timestamp_us % 1_000_000) * 1000
        );
    }
    std::fs::write(dir.path().join("images.txt"), list).unwrap();
    for p in [dir.path().to_path_buf(), dir.path().join("events.txt")] {
        let mut r = polfuse_io::open(&p, &opts()).unwrap();
        assert_eq!(r.info().format, Format::RpgText);
        assert_eq!(r.info().geometry, g);
        let items = read_all(r.as_mut()).unwrap();
        common::assert_time_ordered(&items);
        let (ev2, fr2, _) = common::collect(&items);
        assert_eq!(ev2, ev);
        assert_eq!(fr2.len(), 2);
        assert_eq!(fr2[1].pixels, frames[1].pixels);
        assert_eq!(fr2[1].timestamp_us, frames[1].timestamp_us);
    }
}

#[test]
fn jaer_written_aedat4_is_bottom_left_with_10_bit_frames() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("jaer.aedat4");
    let (ev, frames) = pattern(G, 0, 200_000, 1_000, 2, 10, 1_000, 31);
    // Store the data as jAER does: rows counted from the bottom.
    let mut stored = ev.clone();
    stored.y.iter_mut().for_each(|y| *y = G.height - 1 - *y);
    let mut w = Aedat4Writer::create(
        &path,
        G,
        WriterOptions {
            module: "jAER".into(),
            ..Default::default()
        },
    )
    .unwrap();
    w.write_events(&stored).unwrap();
    for f in &frames {
        let mut flipped = f.clone();
        for y in 0..G.height as usize {
            let src = (G.height as usize - 1 - y) * G.width as usize;
            flipped.pixels[y * G.width as usize..(y + 1) * G.width as usize]
                .copy_from_slice(&f.pixels[src..src + G.width as usize]);
        }
        w.write_frame(&flipped).unwrap();
    }
    w.finish().unwrap();
    let mut r = polfuse_io::open(&path, &opts()).unwrap();
    assert_eq!(
        r.info().event_orientation,
        polfuse_io::Orientation {
            flip_x: false,
            flip_y: true
        }
    );
    let (ev2, fr2, _) = common::collect(&read_all(r.as_mut()).unwrap());
    assert_eq!(ev2, ev);
    assert_eq!(fr2[1].pixels, frames[1].pixels);
    assert_eq!(fr2[1].bit_depth, 10);
}

#[test]
fn aedat2_skips_imu_words_and_external_events() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.aedat");
    let (ev, _) = pattern(G, 1_000, 10_000, 200, 0, 8, 0, 32);
    let mut w = Aedat2Writer::new(&path, G, "eu.seebetter.ini.chips.davis.Davis346B");
    w.write_events(&ev).unwrap();
    w.finish().unwrap();
    let data = std::fs::read(&path).unwrap();
    let body = data.len() - 200 * 8;
    let (head, records) = data.split_at(body);
    let mut out = head.to_vec();
    for (k, rec) in records.chunks_exact(8).enumerate() {
        out.extend_from_slice(rec);
        if k % 10 == 0 {
            let t = &rec[4..8];
            // Seven IMU words (type 11 with bit 31) and one external DVS event (bit 10), same timestamp.
            for i in 0..7u32 {
                out.extend_from_slice(&(0x8000_0C00u32 | (i << 28) | (0x1234 << 12)).to_be_bytes());
                out.extend_from_slice(t);
            }
            out.extend_from_slice(&((3u32 << 22) | (5u32 << 12) | (1 << 10)).to_be_bytes());
            out.extend_from_slice(t);
        }
    }
    let mut r = open_bytes("x.aedat", out, &opts()).unwrap();
    let (ev2, fr2, _) = common::collect(&read_all(r.as_mut()).unwrap());
    assert_eq!(ev2, ev);
    assert!(fr2.is_empty());
}

/// The bytes of a u8 dataset of an HDF5 file.
fn h5_u8(path: &std::path::Path, name: &str) -> Vec<u8> {
    let f = hdf5_pure::File::open(path).unwrap();
    f.dataset(name).unwrap().read_u8().unwrap()
}
