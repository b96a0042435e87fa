//! Writes the committed fuzz seed corpus (`fuzz/corpus/<target>/`) with polfuse's own writers:
//! `cargo run -p polfuse-io --example make_fuzz_corpus`. Seeds are small, valid files of each format.

use polfuse_io::format::aedat2::Aedat2Writer;
use polfuse_io::format::aedat3;
use polfuse_io::format::aedat4::{Aedat4Writer, Compression, WriterOptions};
use polfuse_io::format::e2pd::E2pdWriter;
use polfuse_io::polarization::PolarizationImage;
use polfuse_io::testing::pattern;
use polfuse_io::{SensorGeometry, Truth};
use std::path::Path;

fn main() -> polfuse_io::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus");
    let g = SensorGeometry { width: 16, height: 12 };
    let (ev, frames) = pattern(g, 1_000, 100_000, 200, 2, 8, 2_000, 7);
    for (name, c) in [
        ("lz4", Compression::Lz4),
        ("zstd", Compression::Zstd),
        ("none", Compression::None),
    ] {
        let dir = root.join("aedat4");
        std::fs::create_dir_all(&dir).expect("corpus folder");
        let opts = WriterOptions {
            compression: c,
            events_per_packet: 64,
            ..Default::default()
        };
        let mut w = Aedat4Writer::create(&dir.join(format!("seed_{name}.aedat4")), g, opts)?;
        w.write_events(&ev)?;
        for f in &frames {
            w.write_frame(f)?;
        }
        w.finish()?;
    }
    let g2 = SensorGeometry::DAVIS346;
    let (ev2, _) = pattern(g2, (1i64 << 31) - 500, 1_000, 100, 0, 8, 0, 8);
    let dir = root.join("aedat2");
    std::fs::create_dir_all(&dir).expect("corpus folder");
    let mut w = Aedat2Writer::new(
        &dir.join("seed_events.aedat"),
        g2,
        "eu.seebetter.ini.chips.davis.Davis346B",
    );
    w.write_events(&ev2)?;
    w.finish()?;
    // An 8x6 sensor keeps the frame seed small; the fuzz targets also decode with that geometry.
    let g86 = SensorGeometry { width: 8, height: 6 };
    let (ev3, fr3) = pattern(g86, 0, 10_000, 50, 1, 10, 500, 9);
    let mut w = Aedat2Writer::new(
        &dir.join("seed_frame.aedat"),
        g86,
        "eu.seebetter.ini.chips.davis.Davis346B",
    );
    w.write_events(&ev3)?;
    w.write_frame(&fr3[0])?;
    w.finish()?;
    let dir = root.join("aedat3");
    std::fs::create_dir_all(&dir).expect("corpus folder");
    let g128 = SensorGeometry {
        width: 128,
        height: 128,
    };
    let (ev4, fr4) = pattern(g128, 0, 10_000, 100, 1, 8, 500, 10);
    let small: Vec<_> = fr4
        .into_iter()
        .map(|f| {
            polfuse_io::Frame::new(8, 4, 8, f.exposure_start_us, f.exposure_end_us, f.pixels[..32].to_vec())
                .expect("frame")
        })
        .collect();
    aedat3::write(&dir.join("seed.aedat3"), "DVS128", &ev4, &small)?;
    let dir = root.join("e2pd");
    std::fs::create_dir_all(&dir).expect("corpus folder");
    let g8 = SensorGeometry { width: 8, height: 6 };
    let (ev5, fr5) = pattern(g8, 0, 10_000, 60, 2, 8, 100, 11);
    let mut w = E2pdWriter::new(&dir.join("seed.h5"), g8, Some(0), "corpus");
    w.write_events(&ev5)?;
    for f in &fr5 {
        w.write_frame(f)?;
        w.write_truth(&Truth {
            timestamp_us: f.timestamp_us,
            image: PolarizationImage::zeros(4, 3),
        })?;
    }
    w.finish()?;
    let dir = root.join("event_cnn");
    std::fs::create_dir_all(&dir).expect("corpus folder");
    write_event_cnn(&dir.join("seed.h5"), &ev5, &fr5, g8);
    let dir = root.join("rpg_text");
    std::fs::create_dir_all(&dir).expect("corpus folder");
    let txt = polfuse_io::format::rpg_text::events_txt(g8, &ev5);
    std::fs::write(dir.join("events.txt"), txt).expect("write seed");
    println!("corpus written to {}", root.display());
    Ok(())
}

/// A minimal event_cnn_minimal layout file (the project has no writer for it; this seed is built with
/// hdf5-pure directly).
fn write_event_cnn(path: &Path, ev: &polfuse_io::EventBatch, frames: &[polfuse_io::Frame], g: SensorGeometry) {
    use hdf5_pure::{AttrValue, FileBuilder};
    let mut fb = FileBuilder::new();
    let mut events = fb.create_group("events");
    events
        .create_dataset("xs")
        .with_i16_data(&ev.x.iter().map(|&x| x as i16).collect::<Vec<_>>());
    events
        .create_dataset("ys")
        .with_i16_data(&ev.y.iter().map(|&y| y as i16).collect::<Vec<_>>());
    events
        .create_dataset("ts")
        .with_f64_data(&ev.t.iter().map(|&t| t as f64 / 1e6).collect::<Vec<_>>());
    events
        .create_dataset("ps")
        .with_u8_data(&ev.polarity.iter().map(|&p| p as u8).collect::<Vec<_>>());
    fb.add_group(events.finish());
    let mut images = fb.create_group("images");
    for (k, f) in frames.iter().enumerate() {
        images
            .create_dataset(&format!("image{k:09}"))
            .with_u8_data(&f.to_u8())
            .with_shape(&[g.height as u64, g.width as u64])
            .set_attr("timestamp", AttrValue::F64(f.timestamp_us as f64 / 1e6));
    }
    fb.add_group(images.finish());
    fb.set_attr(
        "sensor_resolution",
        AttrValue::I64Array(vec![g.height as i64, g.width as i64]),
    );
    std::fs::write(path, fb.finish().expect("hdf5 build")).expect("write seed");
}
