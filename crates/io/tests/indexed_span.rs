//! Spans found at opening, without reading the data, for the bars with a total: AEDAT 3.1 from a walk
//! over its packet headers (its timestamps carry the packet's overflow, so spans beyond 2^31 µs are
//! right), RPG text from its first and last lines; a damaged file gives none rather than a wrong one.

use polfuse_io::format::aedat3::{self, Aedat3Reader};
use polfuse_io::format::rpg_text::RpgTextReader;
use polfuse_io::format::{ReaderOptions, RecordingReader};
use polfuse_io::{Event, EventBatch};

fn events(times: &[i64]) -> EventBatch {
    let mut b = EventBatch::new();
    for (k, &t) in times.iter().enumerate() {
        b.push(Event {
            t,
            x: (k % 300) as u16,
            y: (k % 200) as u16,
            polarity: k % 2 == 0,
        });
    }
    b
}

#[test]
fn aedat3_states_its_span_from_the_packet_headers() {
    // 3 h of events, across several timestamp overflows, in many packets.
    let times: Vec<i64> = (0..20_000).map(|k| 1_000 + k * 540_000).collect();
    let bytes = aedat3::encode("DAVIS346", &events(&times), &[]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("long.aedat");
    std::fs::write(&path, &bytes).unwrap();
    let mut r = Aedat3Reader::open(&path, &ReaderOptions::default()).unwrap();
    assert_eq!(r.indexed_span(), Some((1_000, *times.last().unwrap())));
    // The walk left the reader at the first packet: every event is still read, in order.
    let mut n = 0;
    while let Some(item) = r.next_item().unwrap() {
        if let polfuse_io::Item::Events(b) = item {
            n += b.len();
        }
    }
    assert_eq!(n, times.len());
    // Cut inside a packet: no span (the reader says where it is cut when it gets there).
    let cut = dir.path().join("cut.aedat");
    std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
    let r = Aedat3Reader::open(&cut, &ReaderOptions::default()).unwrap();
    assert_eq!(r.indexed_span(), None);
}

#[test]
fn rpg_text_states_its_span_from_its_first_and_last_lines() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("events.txt");
    let mut text = String::from("346 260\n");
    for k in 0..5000 {
        text.push_str(&format!(
            "{}.{:06} {} {} {}\n",
            12 + k / 1000,
            (k % 1000) * 1000,
            k % 346,
            k % 260,
            k % 2
        ));
    }
    std::fs::write(&path, &text).unwrap();
    let r = RpgTextReader::open(&path, &ReaderOptions::default()).unwrap();
    assert_eq!(r.indexed_span(), Some((12_000_000, 16_999_000)));
    // A last line that does not parse: no span.
    text.push_str("16.9995 12 x 1\n");
    std::fs::write(&path, &text).unwrap();
    let r = RpgTextReader::open(&path, &ReaderOptions::default()).unwrap();
    assert_eq!(r.indexed_span(), None);
}
