//! A byte source that knows its name and position, so that every decoding error can say where it happened.

use crate::error::{Error, Position, Result};
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// Anything seekable that bytes can be read from.
pub trait ReadSeek: Read + Seek + Send {}
impl<T: Read + Seek + Send> ReadSeek for T {}

/// A positioned, named byte stream.
pub struct ByteSource {
    name: PathBuf,
    inner: BufReader<Box<dyn ReadSeek>>,
    pos: u64,
    len: u64,
}

impl ByteSource {
    /// Opens a file.
    pub fn open(path: &Path) -> Result<Self> {
        let file = std::fs::File::open(path).map_err(|e| Error::io(path, "open", e))?;
        let len = file.metadata().map_err(|e| Error::io(path, "stat", e))?.len();
        Ok(Self::from_reader(path.to_path_buf(), Box::new(file), len))
    }

    /// Wraps in-memory bytes under a display name.
    pub fn from_bytes(name: PathBuf, bytes: Vec<u8>) -> Self {
        let len = bytes.len() as u64;
        Self::from_reader(name, Box::new(std::io::Cursor::new(bytes)), len)
    }

    fn from_reader(name: PathBuf, r: Box<dyn ReadSeek>, len: u64) -> Self {
        Self {
            name,
            inner: BufReader::with_capacity(1 << 16, r),
            pos: 0,
            len,
        }
    }

    /// Display name used in errors.
    pub fn name(&self) -> &Path {
        &self.name
    }

    /// Current byte offset.
    #[inline]
    pub fn pos(&self) -> u64 {
        self.pos
    }

    /// Total length in bytes.
    #[inline]
    pub fn len(&self) -> u64 {
        self.len
    }

    /// Bytes left after the current position.
    #[inline]
    pub fn remaining(&self) -> u64 {
        self.len.saturating_sub(self.pos)
    }

    /// True when no byte is left.
    #[inline]
    pub fn at_end(&self) -> bool {
        self.pos >= self.len
    }

    /// Reads exactly `buf.len()` bytes or fails with a truncation error describing `what`.
    pub fn read_exact(&mut self, buf: &mut [u8], what: &str) -> Result<()> {
        if (buf.len() as u64) > self.remaining() {
            return Err(Error::truncated(
                &self.name,
                Position::Byte(self.pos),
                format!("{} ({} bytes, {} left)", what, buf.len(), self.remaining()),
            ));
        }
        self.inner
            .read_exact(buf)
            .map_err(|e| Error::io(&self.name, "read", e))?;
        self.pos += buf.len() as u64;
        Ok(())
    }

    /// Reads `n` bytes into a new vector, checking `n` against the bytes left before allocating.
    pub fn read_vec(&mut self, n: u64, what: &str) -> Result<Vec<u8>> {
        if n > self.remaining() {
            return Err(Error::truncated(
                &self.name,
                Position::Byte(self.pos),
                format!("{what} ({n} bytes, {} left)", self.remaining()),
            ));
        }
        let mut v = vec![0u8; n as usize];
        self.read_exact(&mut v, what)?;
        Ok(v)
    }

    /// Reads into `buf` (resized to `n`), reusing its allocation.
    pub fn read_into(&mut self, buf: &mut Vec<u8>, n: u64, what: &str) -> Result<()> {
        if n > self.remaining() {
            return Err(Error::truncated(
                &self.name,
                Position::Byte(self.pos),
                format!("{what} ({n} bytes, {} left)", self.remaining()),
            ));
        }
        use std::io::Read;
        buf.clear();
        buf.reserve(n as usize);
        let got = self
            .inner
            .by_ref()
            .take(n)
            .read_to_end(buf)
            .map_err(|e| Error::io(&self.name, "read", e))?;
        if got as u64 != n {
            return Err(Error::truncated(
                &self.name,
                Position::Byte(self.pos + got as u64),
                format!("{what} ({n} bytes)"),
            ));
        }
        self.pos += n;
        Ok(())
    }

    /// Reads a little-endian u32.
    pub fn read_u32_le(&mut self, what: &str) -> Result<u32> {
        let mut b = [0u8; 4];
        self.read_exact(&mut b, what)?;
        Ok(u32::from_le_bytes(b))
    }

    /// Reads one line ending in `\n` (kept out of the result, `\r` stripped); None at end of file.
    pub fn read_line(&mut self, max_len: usize) -> Result<Option<Vec<u8>>> {
        if self.at_end() {
            return Ok(None);
        }
        let mut line = Vec::new();
        let mut b = [0u8; 1];
        while !self.at_end() {
            self.read_exact(&mut b, "a header line")?;
            if b[0] == b'\n' {
                break;
            }
            line.push(b[0]);
            if line.len() > max_len {
                return Err(Error::corrupt(
                    &self.name,
                    Position::Byte(self.pos),
                    format!("a header line of at most {max_len} bytes"),
                    "a longer line",
                ));
            }
        }
        if line.last() == Some(&b'\r') {
            line.pop();
        }
        Ok(Some(line))
    }

    /// Peeks at the next byte without consuming it.
    pub fn peek_byte(&mut self) -> Result<Option<u8>> {
        use std::io::BufRead;
        if self.at_end() {
            return Ok(None);
        }
        let buf = self.inner.fill_buf().map_err(|e| Error::io(&self.name, "read", e))?;
        Ok(buf.first().copied())
    }

    /// Skips `n` bytes, failing like a read if fewer are left.
    pub fn skip(&mut self, n: u64, what: &str) -> Result<()> {
        if n > self.remaining() {
            return Err(Error::truncated(
                &self.name,
                Position::Byte(self.pos),
                format!("{what} ({n} bytes, {} left)", self.remaining()),
            ));
        }
        self.inner
            .seek_relative(n as i64)
            .map_err(|e| Error::io(&self.name, "seek", e))?;
        self.pos += n;
        Ok(())
    }

    /// Moves to an absolute offset, keeping the buffered bytes when the offset lies among them (a reader
    /// that visits packets out of file order then costs no more than one reading them in order).
    pub fn seek_to(&mut self, pos: u64) -> Result<()> {
        let delta = i64::try_from(pos as i128 - self.pos as i128);
        match delta {
            Ok(d) => self.inner.seek_relative(d),
            Err(_) => self.inner.seek(SeekFrom::Start(pos)).map(|_| ()),
        }
        .map_err(|e| Error::io(&self.name, "seek", e))?;
        self.pos = pos;
        Ok(())
    }
}
