//! `polfuse convert IN OUT`: a recording in any format polfuse reads, written as AEDAT 4 (`.aedat4`,
//! streamed), AEDAT 2.0 (`.aedat`, jAER's DAVIS346 layout) or E2PD HDF5 (`.h5`), as OUT's extension
//! says. Events and frames go through in top-left coordinates, and each writer lays them out as its
//! format expects, so reading OUT gives back the same events and frames. Ground truth (from E2PD
//! input) is kept in E2PD output. AEDAT 4 and AEDAT 2.0 stream (the latter through a reorder window of
//! about a second); E2PD is held in memory until the input ends. Every output is atomic: nothing
//! appears at OUT unless the whole input converted.

use super::reader_args::ReaderArgs;
use anyhow::Context;
use clap::Args;
use polfuse_io::format::aedat2::Aedat2Writer;
use polfuse_io::format::aedat4::{Aedat4Writer, WriterOptions};
use polfuse_io::format::e2pd::E2pdWriter;
use polfuse_io::format::RecordingWriter;
use polfuse_io::{Item, MosaicLayout, RecordingReader, SensorGeometry};
use std::path::PathBuf;

/// Arguments of `polfuse convert`.
#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// Recording to convert (any format polfuse reads).
    pub input: PathBuf,
    /// Output; the extension picks the format: .aedat4, .aedat (AEDAT 2.0) or .h5 (E2PD).
    pub output: PathBuf,
    /// AEDAT 4 packet compression: lz4, zstd or none.
    #[arg(long, default_value = "lz4")]
    pub compression: String,
    #[command(flatten)]
    pub reader: ReaderArgs,
}

/// Events held back at most while looking for the first frame (whose bit depth AEDAT 4 states first).
const PEEK_EVENTS: usize = 1 << 22;

/// One of the writers.
/// Runs `polfuse convert`.
pub fn run(args: &ConvertArgs) -> anyhow::Result<()> {
    let same = match (args.input.canonicalize(), args.output.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    anyhow::ensure!(!same, "{}: the output must not be the input", args.output.display());
    let mut r: Box<dyn RecordingReader> = args.reader.open(Some(&args.input))?;
    let info = r.info().clone();
    let g = info.geometry;
    let ext = args
        .output
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    // Items up to the first frame (or a bounded number of events), whose bit depth AEDAT 4 declares.
    let mut held = Vec::new();
    let mut held_events = 0usize;
    let mut bits = None;
    while held_events < PEEK_EVENTS {
        let Some(item) = r.next_item()? else { break };
        match &item {
            Item::Events(b) => held_events += b.len(),
            Item::Frame(f) => bits = Some(f.bit_depth),
            Item::Truth(_) => {}
        }
        held.push(item);
        if bits.is_some() {
            break;
        }
    }
    // The recording's own origin (a camera, the simulator) carries over, so that converting a file
    // back to its format gives the same bytes; a recording that names none is named by its path.
    let source = if info.source.is_empty() {
        format!("polfuse convert {}", info.path.display())
    } else {
        info.source.clone()
    };
    let mut out: Box<dyn RecordingWriter> = match ext.as_str() {
        "aedat4" => {
            let compression = super::compression_flag(&args.compression)?;
            let opts = WriterOptions {
                source,
                mosaic: Some(info.mosaic),
                frame_bit_depth: bits,
                compression,
                ..Default::default()
            };
            Box::new(Aedat4Writer::create(&args.output, g, opts)?)
        }
        "aedat" => {
            anyhow::ensure!(
                g == SensorGeometry::DAVIS346,
                "{}: AEDAT 2.0 is written in the DAVIS346 layout (346x260); this recording is {}x{}",
                args.output.display(),
                g.width,
                g.height
            );
            Box::new(Aedat2Writer::new(
                &args.output,
                g,
                "eu.seebetter.ini.chips.davis.Davis346B",
            ))
        }
        "h5" | "hdf5" => {
            anyhow::ensure!(
                matches!(info.mosaic, MosaicLayout::E2P | MosaicLayout::None),
                "{}: E2PD files are read with the E2P mosaic [[90,45],[135,0]], and this recording's is {} \
                 (pass --mosaic if the input's layout was read wrong)",
                args.output.display(),
                info.mosaic
            );
            Box::new(E2pdWriter::new(&args.output, g, None, &source))
        }
        other => anyhow::bail!(
            "{}: the output must end in .aedat4, .aedat or .h5, not '.{other}'",
            args.output.display()
        ),
    };
    // A simulated E2PD file's event labels go along, where the output keeps them.
    let labels = match info.format {
        polfuse_io::Format::E2pd if info.path.is_file() => polfuse_io::format::e2pd::read_event_labels(&info.path)?,
        _ => None,
    };
    let mut labelled = labels.is_some();
    let bar = super::spinner("converting");
    let (mut events, mut frames) = (0u64, 0u64);
    let mut held = held.into_iter();
    loop {
        let item = match held.next() {
            Some(item) => item,
            None => match r.next_item()? {
                Some(item) => item,
                None => break,
            },
        };
        let before = events as usize;
        match &item {
            Item::Events(b) => events += b.len() as u64,
            Item::Frame(_) => {
                frames += 1;
                bar.set_message(format!("converting: {events} events, {frames} frames"));
            }
            Item::Truth(_) => {}
        }
        out.write_item(&item)
            .with_context(|| format!("writing {}", args.output.display()))?;
        if let (Item::Events(b), Some(l), true) = (&item, &labels, labelled) {
            let part = l.get(before..before + b.len()).with_context(|| {
                format!(
                    "{}: more events than /event_label rows ({})",
                    info.path.display(),
                    l.len()
                )
            })?;
            labelled = out.write_event_labels(part);
        }
    }
    if labels.is_some() && !labelled {
        eprintln!(
            "note: {} keeps no event labels; the simulator's /event_label is left out",
            args.output.display()
        );
    }
    bar.set_message("writing");
    out.finish()
        .with_context(|| format!("writing {}", args.output.display()))?;
    bar.finish_and_clear();
    println!(
        "{} ({}) -> {}: {events} events, {frames} frames",
        info.path.display(),
        info.format.name(),
        args.output.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use polfuse_io::Frame;

    /// The frame read back from an AEDAT 4 file whose header declares `declared`.
    fn through_aedat4(declared: Option<u8>, f: &Frame) -> Frame {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.aedat4");
        let g = SensorGeometry { width: 2, height: 1 };
        let opts = WriterOptions {
            frame_bit_depth: declared,
            ..Default::default()
        };
        let mut out: Box<dyn RecordingWriter> = Box::new(Aedat4Writer::create(&p, g, opts).unwrap());
        out.write_item(&Item::Frame(f.clone())).unwrap();
        out.finish().unwrap();
        let mut r = polfuse_io::open(&p, &Default::default()).unwrap();
        let items = polfuse_io::format::read_all(r.as_mut()).unwrap();
        items
            .into_iter()
            .find_map(|i| match i {
                Item::Frame(f) => Some(f),
                _ => None,
            })
            .unwrap()
    }

    #[test]
    fn frames_keep_their_brightness_with_or_without_a_declared_depth() {
        let f = Frame::new(2, 1, 10, 1000, 2000, vec![1023, 512]).unwrap();
        assert_eq!(through_aedat4(Some(10), &f), f);
        // A 10-bit frame after an undeclared header becomes a 16-bit frame of the same brightness.
        let wide = through_aedat4(None, &f);
        assert_eq!((wide.bit_depth, wide.timestamp_us), (16, f.timestamp_us));
        assert_eq!(wide.pixels, vec![1023 << 6, 512 << 6]);
    }
}
