//! Bad input never panics: the committed fuzz corpus replays cleanly, and truncated, bit-flipped,
//! length-lying and out-of-range variants give errors that name the file and the position, after
//! delivering the good data before the damage.

mod common;

use polfuse_io::format::aedat4::{Aedat4Writer, Compression, WriterOptions};
use polfuse_io::format::{open_bytes, read_until_error};
use polfuse_io::fuzzing::decode_all;
use polfuse_io::testing::pattern;
use polfuse_io::{Error, Position, ReaderOptions, SensorGeometry};
use std::path::{Path, PathBuf};

fn corpus() -> Vec<(String, PathBuf)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus");
    let mut v = Vec::new();
    for dir in std::fs::read_dir(&root).expect("fuzz/corpus is committed") {
        let dir = dir.unwrap().path();
        // The weight loaders' seeds are polfuse-e2p's (replayed by its hostile_checkpoints test), the
        // snapshot and thresholds seeds polfuse-pipeline's (its hostile_state test), the stack seed
        // hostile_npy's.
        if dir.file_name().is_some_and(|n| {
            ["checkpoint", "checkpoint_state", "thresholds", "npy"]
                .iter()
                .any(|t| n == *t)
        }) {
            continue;
        }
        for f in std::fs::read_dir(&dir).unwrap() {
            let f = f.unwrap().path();
            v.push((dir.file_name().unwrap().to_string_lossy().into_owned(), f));
        }
    }
    v.sort();
    assert!(v.len() >= 9, "corpus has a seed for every reader");
    v
}

/// The fuzz harness name each corpus folder is decoded under.
fn file_name(target: &str) -> &'static str {
    match target {
        "aedat4" => "x.aedat4",
        "aedat2" => "x.aedat",
        "aedat3" => "x.aedat3",
        "e2pd" | "event_cnn" => "x.h5",
        "rpg_text" => "events.txt",
        other => panic!("unknown corpus folder {other}"),
    }
}

fn assert_good_message(msg: &str) {
    assert!(
        msg.contains("x.") || msg.contains("events.txt"),
        "error names the file: {msg}"
    );
}

#[test]
fn corpus_seeds_are_valid_and_decode() {
    for (target, f) in corpus() {
        let data = std::fs::read(&f).unwrap();
        let res = decode_all(file_name(&target), &data);
        let valid = res.iter().any(|(n, e)| *n > 0 && e.is_none());
        assert!(
            valid,
            "{} decodes cleanly under at least one setting: {res:?}",
            f.display()
        );
    }
}

#[test]
fn every_truncation_and_every_flipped_byte_is_handled() {
    for (target, f) in corpus() {
        let data = std::fs::read(&f).unwrap();
        let name = file_name(&target);
        let step = (data.len() / 1500).max(1);
        for cut in (0..data.len()).step_by(step) {
            for (_, e) in decode_all(name, &data[..cut]) {
                if let Some(m) = e {
                    assert_good_message(&m);
                }
            }
        }
        for pos in (0..data.len()).step_by(step) {
            let mut d = data.clone();
            d[pos] ^= 0xFF;
            for (_, e) in decode_all(name, &d) {
                if let Some(m) = e {
                    assert_good_message(&m);
                }
            }
        }
    }
}

fn small_aedat4(compression: Compression) -> (Vec<u8>, polfuse_io::EventBatch) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.aedat4");
    let g = SensorGeometry { width: 16, height: 12 };
    let (ev, _) = pattern(g, 0, 100_000, 300, 0, 8, 0, 21);
    let mut w = Aedat4Writer::create(
        &path,
        g,
        WriterOptions {
            compression,
            events_per_packet: 100,
            ..Default::default()
        },
    )
    .unwrap();
    w.write_events(&ev).unwrap();
    w.finish().unwrap();
    (std::fs::read(&path).unwrap(), ev)
}

/// Offsets of the packet headers of an AEDAT 4 file.
fn packet_offsets(data: &[u8]) -> Vec<usize> {
    let hl = u32::from_le_bytes(data[14..18].try_into().unwrap()) as usize;
    let mut p = 18 + hl;
    let mut v = Vec::new();
    while p + 8 <= data.len() {
        let sid = i32::from_le_bytes(data[p..p + 4].try_into().unwrap());
        let size = i32::from_le_bytes(data[p + 4..p + 8].try_into().unwrap());
        if sid != 0 || size <= 0 {
            break;
        }
        v.push(p);
        p += 8 + size as usize;
    }
    v
}

#[test]
fn aedat4_truncated_at_each_packet_boundary_keeps_earlier_packets() {
    let (data, ev) = small_aedat4(Compression::Lz4);
    let offs = packet_offsets(&data);
    assert_eq!(offs.len(), 3);
    for (k, &cut) in offs.iter().enumerate() {
        let mut r = open_bytes("x.aedat4", data[..cut].to_vec(), &ReaderOptions::default()).unwrap();
        let (items, err) = read_until_error(r.as_mut());
        let (got, _, _) = common::collect(&items);
        assert_eq!(got.len(), (100 * k).min(300), "cut at packet {k}");
        assert_eq!(got.t[..], ev.t[..got.len()]);
        let err = err.expect("a truncated file is reported");
        assert!(matches!(err, Error::Truncated { .. }), "{err}");
        let msg = err.to_string();
        assert!(msg.contains("x.aedat4") && msg.contains("byte offset"), "{msg}");
    }
    // Cut inside the trailing data table: every packet is intact, so everything is delivered, and
    // seeking rebuilds the index by walking the packets.
    let cut = data[..data.len() - 10].to_vec();
    let mut r = open_bytes("x.aedat4", cut.clone(), &ReaderOptions::default()).unwrap();
    let (items, err) = read_until_error(r.as_mut());
    assert!(err.is_none());
    assert_eq!(common::collect(&items).0, ev);
    let mut rec = polfuse_io::Recording::new(open_bytes("x.aedat4", cut, &ReaderOptions::default()).unwrap());
    rec.seek(ev.t[150]).unwrap();
    let rest = common::collect(&rec.collect::<Result<Vec<_>, _>>().unwrap()).0;
    assert_eq!(rest.len(), ev.t.iter().filter(|&&t| t >= ev.t[150]).count());
}

#[test]
fn aedat4_lying_length_fields() {
    let (data, _) = small_aedat4(Compression::Lz4);
    let offs = packet_offsets(&data);
    // A packet size larger than the rest of the file.
    let mut d = data.clone();
    d[offs[1] + 4..offs[1] + 8].copy_from_slice(&i32::MAX.to_le_bytes());
    let mut r = open_bytes("x.aedat4", d, &ReaderOptions::default()).unwrap();
    let (items, err) = read_until_error(r.as_mut());
    assert_eq!(common::collect(&items).0.len(), 100);
    let err = err.unwrap();
    assert_eq!(err.position(), Some(Position::Byte(offs[1] as u64)), "{err}");
    // A negative size.
    let mut d = data.clone();
    d[offs[0] + 4..offs[0] + 8].copy_from_slice(&(-5i32).to_le_bytes());
    let mut r = open_bytes("x.aedat4", d, &ReaderOptions::default()).unwrap();
    let err = read_until_error(r.as_mut()).1.unwrap();
    assert_eq!(err.position(), Some(Position::Byte(offs[0] as u64 + 4)), "{err}");
    // An IOHeader length beyond the file.
    let mut d = data.clone();
    d[14..18].copy_from_slice(&u32::MAX.to_le_bytes());
    let err = open_bytes("x.aedat4", d, &ReaderOptions::default()).err().unwrap();
    assert!(
        matches!(
            err,
            Error::Truncated {
                position: Position::Byte(18),
                ..
            }
        ),
        "{err}"
    );
    // An unknown stream id.
    let mut d = data;
    d[offs[2]..offs[2] + 4].copy_from_slice(&7i32.to_le_bytes());
    let mut r = open_bytes("x.aedat4", d, &ReaderOptions::default()).unwrap();
    let (items, err) = read_until_error(r.as_mut());
    assert_eq!(common::collect(&items).0.len(), 200);
    assert!(err.unwrap().to_string().contains("stream id"));
}

#[test]
fn aedat4_out_of_range_coordinates() {
    let (data, _) = small_aedat4(Compression::None);
    let offs = packet_offsets(&data);
    // Uncompressed payload: find the events vector (its u32 length, 100, precedes the 16-byte structs).
    let payload = offs[1] + 8;
    let len_at = (payload..payload + 64)
        .find(|&p| u32::from_le_bytes(data[p..p + 4].try_into().unwrap()) == 100)
        .unwrap();
    let start = len_at + 4;
    let mut d = data.clone();
    d[start + 8..start + 10].copy_from_slice(&500i16.to_le_bytes());
    let mut r = open_bytes("x.aedat4", d, &ReaderOptions::default()).unwrap();
    let (items, err) = read_until_error(r.as_mut());
    assert_eq!(common::collect(&items).0.len(), 100, "the first packet is delivered");
    let msg = err.unwrap().to_string();
    assert!(
        msg.contains("inside the 16x12 sensor") && msg.contains(&format!("byte offset {}", offs[1])),
        "{msg}"
    );
}

#[test]
fn aedat2_bad_records() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.aedat");
    let g = SensorGeometry::DAVIS346;
    let (ev, _) = pattern(g, 0, 10_000, 100, 0, 8, 0, 22);
    let mut w = polfuse_io::format::aedat2::Aedat2Writer::new(&path, g, "eu.seebetter.ini.chips.davis.Davis346B");
    w.write_events(&ev).unwrap();
    w.finish().unwrap();
    let data = std::fs::read(&path).unwrap();
    let body = data.len() - 800;
    // A record with x = 1000 (outside 346) after 50 good ones.
    let mut d = data.clone();
    let rec = body + 50 * 8;
    d[rec..rec + 4].copy_from_slice(&((5u32 << 22) | (1000u32 << 12)).to_be_bytes());
    let mut r = open_bytes("x.aedat", d, &ReaderOptions::default()).unwrap();
    let (items, err) = read_until_error(r.as_mut());
    assert_eq!(common::collect(&items).0.len(), 50);
    let err = err.unwrap();
    assert_eq!(err.position(), Some(Position::Byte(rec as u64)), "{err}");
    // Time going backwards (not a wrap).
    let mut d = data.clone();
    let rec = body + 30 * 8;
    d[rec + 4..rec + 8].copy_from_slice(&0i32.to_be_bytes());
    d[rec - 4..rec].copy_from_slice(&5000i32.to_be_bytes());
    let mut r = open_bytes("x.aedat", d, &ReaderOptions::default()).unwrap();
    let (items, err) = read_until_error(r.as_mut());
    assert_eq!(common::collect(&items).0.len(), 30);
    assert!(err.unwrap().to_string().contains("timestamps not decreasing"));
    // A record cut in half.
    let mut r = open_bytes("x.aedat", data[..data.len() - 3].to_vec(), &ReaderOptions::default()).unwrap();
    let (items, err) = read_until_error(r.as_mut());
    assert_eq!(common::collect(&items).0.len(), 99);
    assert!(matches!(err, Some(Error::Truncated { .. })));
}

#[test]
fn aedat3_lying_capacity_is_a_truncation_not_an_allocation() {
    let g = SensorGeometry::DAVIS346;
    let (ev, _) = pattern(g, 0, 10_000, 100, 0, 8, 0, 23);
    let mut data = polfuse_io::format::aedat3::encode("DAVIS346B", &ev, &[]).unwrap();
    let hdr = data.windows(14).position(|w| w == b"#!END-HEADER\r\n").unwrap() + 14;
    data[hdr + 16..hdr + 20].copy_from_slice(&i32::MAX.to_le_bytes());
    data[hdr + 20..hdr + 24].copy_from_slice(&i32::MAX.to_le_bytes());
    let mut r = open_bytes("x.aedat3", data, &ReaderOptions::default()).unwrap();
    let err = read_until_error(r.as_mut()).1.unwrap();
    assert!(
        matches!(err, Error::Truncated { position: Position::Byte(p), .. } if p == hdr as u64),
        "{err}"
    );
}

#[test]
fn rpg_text_bad_lines_name_the_line() {
    let txt = b"8 6\n0.000001 1 2 1\n0.000002 3 4 0\n0.000003 9 4 0\n".to_vec();
    let mut r = open_bytes("events.txt", txt, &ReaderOptions::default()).unwrap();
    let (items, err) = read_until_error(r.as_mut());
    assert_eq!(common::collect(&items).0.len(), 2);
    assert_eq!(err.unwrap().position(), Some(Position::Line(4)));
    let txt = b"8 6\n0.000002 1 2 1\n0.000001 3 4 0\n".to_vec();
    let mut r = open_bytes("events.txt", txt, &ReaderOptions::default()).unwrap();
    let (items, err) = read_until_error(r.as_mut());
    assert_eq!(common::collect(&items).0.len(), 1);
    assert!(err.unwrap().to_string().contains("line 3"));
    let txt = b"8 6\n0.000002 1 2 1\nnot an event\n".to_vec();
    let mut r = open_bytes("events.txt", txt, &ReaderOptions::default()).unwrap();
    assert!(read_until_error(r.as_mut()).1.unwrap().to_string().contains("line 3"));
}

#[test]
fn unknown_content_is_an_error_not_a_guess() {
    let err = open_bytes(
        "mystery.bin",
        b"hello, not a recording".to_vec(),
        &ReaderOptions::default(),
    )
    .err()
    .unwrap();
    assert!(matches!(err, Error::UnknownFormat { .. }), "{err}");
    // Content wins over a misleading extension.
    let (data, _) = small_aedat4(Compression::Lz4);
    let r = open_bytes("really_aedat4.h5", data, &ReaderOptions::default()).unwrap();
    assert_eq!(r.info().format, polfuse_io::Format::Aedat4);
}
