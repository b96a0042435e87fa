//! The registry: [`detect`] a recording's format from its first bytes and name, [`open`] it with the
//! matching reader, and [`Recording`], a reader with a seek that always works forward.

use super::reader::{Format, ReaderOptions, RecordingReader, MAGIC};
use super::{aedat2, aedat3, aedat4, hdf5_util, rpg_text};
use crate::error::{Error, Result};
use crate::recording::{Item, RecordingInfo};
use std::path::{Path, PathBuf};

/// Detects the format of `head` (the first bytes of a file) and its path.
pub fn detect(path: &Path, head: &[u8]) -> Result<Format> {
    for (magic, format) in MAGIC {
        if head.starts_with(magic) {
            if *format == Format::E2pd {
                return Ok(Format::E2pd); // refined by hdf5 layout probing in `open`
            }
            return Ok(*format);
        }
    }
    if path.is_dir() && path.join("events.txt").is_file() {
        return Ok(Format::RpgText);
    }
    if rpg_text::looks_like_events_txt(head) {
        return Ok(Format::RpgText);
    }
    if let Some(f) = Format::from_extension(path) {
        if f != Format::RpgText {
            return Ok(f);
        }
    }
    if path.is_dir() {
        return Err(Error::IsFolder {
            path: path.to_path_buf(),
        });
    }
    let hex: Vec<String> = head.iter().take(16).map(|b| format!("{b:02x}")).collect();
    Err(Error::UnknownFormat {
        path: path.to_path_buf(),
        head: if hex.is_empty() {
            "(none: the file is empty)".into()
        } else {
            hex.join(" ")
        },
    })
}

/// Opens a recording file (or RPG folder), detecting its format from the content.
pub fn open(path: impl AsRef<Path>, options: &ReaderOptions) -> Result<Box<dyn RecordingReader>> {
    let path = path.as_ref();
    let head = if path.is_dir() { Vec::new() } else { read_head(path)? };
    match detect(path, &head)? {
        Format::Aedat4 => Ok(Box::new(aedat4::Aedat4Reader::open(path, options)?)),
        Format::Aedat3 => Ok(Box::new(aedat3::Aedat3Reader::open(path, options)?)),
        Format::Aedat2 => Ok(Box::new(aedat2::Aedat2Reader::open(path, options)?)),
        Format::E2pd | Format::EventCnn => hdf5_util::open_hdf5(path, None, options),
        Format::RpgText => Ok(Box::new(rpg_text::RpgTextReader::open(path, options)?)),
    }
}

/// Opens in-memory bytes (fuzzing, tests, embedded samples). RPG text is read as a bare events.txt.
pub fn open_bytes(
    name: impl Into<PathBuf>,
    bytes: Vec<u8>,
    options: &ReaderOptions,
) -> Result<Box<dyn RecordingReader>> {
    let name = name.into();
    match detect(&name, &bytes)? {
        Format::Aedat4 => Ok(Box::new(aedat4::Aedat4Reader::from_bytes(name, bytes, options)?)),
        Format::Aedat3 => Ok(Box::new(aedat3::Aedat3Reader::from_bytes(name, bytes, options)?)),
        Format::Aedat2 => Ok(Box::new(aedat2::Aedat2Reader::from_bytes(name, bytes, options)?)),
        Format::E2pd | Format::EventCnn => hdf5_util::open_hdf5(&name, Some(bytes), options),
        Format::RpgText => Ok(Box::new(rpg_text::RpgTextReader::from_events_bytes(
            name, bytes, options,
        )?)),
    }
}

fn read_head(path: &Path) -> Result<Vec<u8>> {
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, "open", e))?;
    let mut head = vec![0u8; 256];
    let mut n = 0;
    while n < head.len() {
        let k = f.read(&mut head[n..]).map_err(|e| Error::io(path, "read", e))?;
        if k == 0 {
            break;
        }
        n += k;
    }
    head.truncate(n);
    Ok(head)
}

/// A reader plus a seek that always works forward: the file's index when it has one, skipping otherwise.
pub struct Recording {
    reader: Box<dyn RecordingReader>,
    skip_before: Option<i64>,
    pending: Option<Item>,
}

impl Recording {
    /// Opens `path` (see [`open`]).
    pub fn open(path: impl AsRef<Path>, options: &ReaderOptions) -> Result<Self> {
        Ok(Self::new(open(path, options)?))
    }

    /// Wraps an opened reader.
    pub fn new(reader: Box<dyn RecordingReader>) -> Self {
        Self {
            reader,
            skip_before: None,
            pending: None,
        }
    }

    /// What the source is.
    pub fn info(&self) -> &RecordingInfo {
        self.reader.info()
    }

    /// Seeks to `t_us`: exact with an index (the reader then drops what lies before `t_us` itself);
    /// otherwise later reads skip forward to it.
    pub fn seek(&mut self, t_us: i64) -> Result<()> {
        self.pending = None;
        self.skip_before = None;
        match self.reader.seek(t_us) {
            Ok(()) => Ok(()),
            Err(Error::Unsupported { .. }) => {
                self.skip_before = Some(t_us);
                Ok(())
            }
            Err(e) => Err(e),
        }
    }

    /// Puts an item back so that the next call returns it.
    pub fn unread(&mut self, item: Item) {
        self.pending = Some(item);
    }

    /// The next item at or after the seek position.
    pub fn next_item(&mut self) -> Result<Option<Item>> {
        if let Some(item) = self.pending.take() {
            return Ok(Some(item));
        }
        loop {
            let Some(item) = self.reader.next_item()? else {
                return Ok(None);
            };
            let Some(t0) = self.skip_before else {
                return Ok(Some(item));
            };
            match item {
                Item::Events(mut b) => {
                    let _ = b.split_before(t0);
                    if !b.is_empty() {
                        self.skip_before = None;
                        return Ok(Some(Item::Events(b)));
                    }
                }
                other => {
                    if other.first_t().is_some_and(|t| t >= t0) {
                        self.skip_before = None;
                        return Ok(Some(other));
                    }
                }
            }
        }
    }
}

impl Iterator for Recording {
    type Item = Result<Item>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_item().transpose()
    }
}

/// Reads every item of a recording into memory (tests and small files).
pub fn read_all(reader: &mut dyn RecordingReader) -> Result<Vec<Item>> {
    let mut v = Vec::new();
    while let Some(i) = reader.next_item()? {
        v.push(i);
    }
    Ok(v)
}

/// Reads items until the first error; returns what was delivered and the error, if any.
pub fn read_until_error(reader: &mut dyn RecordingReader) -> (Vec<Item>, Option<Error>) {
    let mut v = Vec::new();
    loop {
        match reader.next_item() {
            Ok(Some(i)) => v.push(i),
            Ok(None) => return (v, None),
            Err(e) => return (v, Some(e)),
        }
    }
}
