//! Snapshots: the state of a long job saved at a checkpoint so that an interrupted run can resume
//! exactly. A snapshot is a little-endian byte string: a magic and format version, then values in the
//! order their owner writes them (each owner reads them back in the same order). Reading checks every
//! length, so a truncated or foreign file is a clear error naming the file and the byte offset.

use crate::error::{Error, Position, Result};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 16] = b"polfuse-snap-v2\n";

/// Builds a snapshot in memory.
#[derive(Debug, Default)]
pub struct SnapshotWriter {
    buf: Vec<u8>,
}

impl SnapshotWriter {
    /// An empty snapshot (its magic only).
    pub fn new() -> Self {
        Self { buf: MAGIC.to_vec() }
    }

    /// The snapshot's bytes.
    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }

    /// Appends a u64.
    pub fn u64(&mut self, v: u64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// Appends an i64.
    pub fn i64(&mut self, v: i64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// Appends an f64.
    pub fn f64(&mut self, v: f64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// Appends a bool (one byte).
    pub fn bool(&mut self, v: bool) {
        self.buf.push(v as u8);
    }

    /// Appends bytes, length-prefixed.
    pub fn bytes(&mut self, v: &[u8]) {
        self.u64(v.len() as u64);
        self.buf.extend_from_slice(v);
    }

    /// Appends a string, as length-prefixed UTF-8.
    pub fn str(&mut self, v: &str) {
        self.bytes(v.as_bytes());
    }

    /// A length-prefixed array of `N`-byte little-endian values (what `SnapshotReader::array` reads).
    fn array<T: Copy, const N: usize>(&mut self, v: &[T], f: fn(T) -> [u8; N]) {
        self.u64(v.len() as u64);
        self.buf.reserve(v.len() * N);
        v.iter().for_each(|&x| self.buf.extend_from_slice(&f(x)));
    }

    /// Appends f32 values, length-prefixed.
    pub fn f32s(&mut self, v: &[f32]) {
        self.array(v, f32::to_le_bytes)
    }

    /// Appends f64 values, length-prefixed.
    pub fn f64s(&mut self, v: &[f64]) {
        self.array(v, f64::to_le_bytes)
    }

    /// Appends i64 values, length-prefixed.
    pub fn i64s(&mut self, v: &[i64]) {
        self.array(v, i64::to_le_bytes)
    }

    /// Appends u16 values, length-prefixed.
    pub fn u16s(&mut self, v: &[u16]) {
        self.array(v, u16::to_le_bytes)
    }
}

/// Reads a snapshot back, value by value.
pub struct SnapshotReader<'a> {
    path: PathBuf,
    b: &'a [u8],
    pos: usize,
}

impl<'a> SnapshotReader<'a> {
    /// Checks the magic of `bytes` (read from `path`, named in errors).
    pub fn new(path: &Path, bytes: &'a [u8]) -> Result<Self> {
        if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
            return Err(Error::corrupt(
                path,
                Position::Byte(0),
                "a polfuse snapshot (version 2)",
                format!("{:?}", String::from_utf8_lossy(&bytes[..bytes.len().min(16)])),
            ));
        }
        Ok(Self {
            path: path.into(),
            b: bytes,
            pos: MAGIC.len(),
        })
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8]> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.b.len());
        let Some(end) = end else {
            return Err(Error::truncated(
                &self.path,
                Position::Byte(self.pos as u64),
                what.to_string(),
            ));
        };
        let s = &self.b[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn arr<const N: usize>(&mut self, what: &str) -> Result<[u8; N]> {
        Ok(self.take(N, what)?.try_into().expect("length checked"))
    }

    /// A corruption error at the current position.
    pub fn error(&self, expected: &str, found: impl Into<String>) -> Error {
        Error::corrupt(&self.path, Position::Byte(self.pos as u64), expected, found)
    }

    /// Reads a u64.
    pub fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.arr("a u64")?))
    }

    /// Reads an i64.
    pub fn i64(&mut self) -> Result<i64> {
        Ok(i64::from_le_bytes(self.arr("an i64")?))
    }

    /// Reads an f64.
    pub fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_le_bytes(self.arr("an f64")?))
    }

    /// Reads a bool (a byte; any value but 0 is true).
    pub fn bool(&mut self) -> Result<bool> {
        Ok(self.take(1, "a flag")?[0] != 0)
    }

    fn len(&mut self, size: usize, what: &str) -> Result<usize> {
        let n = self.u64()?;
        let left = (self.b.len() - self.pos) / size.max(1);
        if n > left as u64 {
            return Err(Error::truncated(
                &self.path,
                Position::Byte(self.pos as u64),
                format!("{n} {what}"),
            ));
        }
        Ok(n as usize)
    }

    /// Reads length-prefixed bytes (checked against what is left).
    pub fn bytes(&mut self) -> Result<&'a [u8]> {
        let n = self.len(1, "bytes")?;
        self.take(n, "bytes")
    }

    /// Reads a length-prefixed string (invalid UTF-8 replaced).
    pub fn str(&mut self) -> Result<String> {
        Ok(String::from_utf8_lossy(self.bytes()?).into_owned())
    }

    /// A length-prefixed array of `N`-byte little-endian values.
    fn array<T, const N: usize>(&mut self, what: &str, f: fn([u8; N]) -> T) -> Result<Vec<T>> {
        let n = self.len(N, what)?;
        let b = self.take(n * N, what)?;
        Ok(b.chunks_exact(N).map(|c| f(c.try_into().expect("N bytes"))).collect())
    }

    /// Reads length-prefixed f32 values.
    pub fn f32s(&mut self) -> Result<Vec<f32>> {
        self.array("f32 values", f32::from_le_bytes)
    }

    /// Reads length-prefixed f64 values.
    pub fn f64s(&mut self) -> Result<Vec<f64>> {
        self.array("f64 values", f64::from_le_bytes)
    }

    /// Reads length-prefixed i64 values.
    pub fn i64s(&mut self) -> Result<Vec<i64>> {
        self.array("i64 values", i64::from_le_bytes)
    }

    /// Reads length-prefixed u16 values.
    pub fn u16s(&mut self) -> Result<Vec<u16>> {
        self.array("u16 values", u16::from_le_bytes)
    }

    /// A length that must equal `want` (sizes of restored state).
    pub fn expect_len(&self, what: &str, got: usize, want: usize) -> Result<()> {
        if got == want {
            Ok(())
        } else {
            Err(self.error(&format!("{want} values of {what}"), format!("{got}")))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_clear_errors() {
        let mut w = SnapshotWriter::new();
        w.u64(7);
        w.i64(-3);
        w.f64(0.5);
        w.bool(true);
        w.str("cf");
        w.f32s(&[1.0, -2.0]);
        w.f64s(&[3.0]);
        w.i64s(&[i64::MIN, 5]);
        w.u16s(&[65535]);
        let b = w.into_bytes();
        let p = Path::new("x.snap");
        let mut r = SnapshotReader::new(p, &b).unwrap();
        assert_eq!((r.u64().unwrap(), r.i64().unwrap(), r.f64().unwrap()), (7, -3, 0.5));
        assert!(r.bool().unwrap());
        assert_eq!(r.str().unwrap(), "cf");
        assert_eq!(r.f32s().unwrap(), vec![1.0, -2.0]);
        assert_eq!(r.f64s().unwrap(), vec![3.0]);
        assert_eq!(r.i64s().unwrap(), vec![i64::MIN, 5]);
        assert_eq!(r.u16s().unwrap(), vec![65535]);
        let e = r.u64().unwrap_err().to_string();
        assert!(e.contains("x.snap") && e.contains("truncated"), "{e}");
        let cut = &b[..b.len() - 3];
        let mut r = SnapshotReader::new(p, cut).unwrap();
        for _ in 0..4 {
            r.u64().ok();
        }
        assert!(SnapshotReader::new(p, b"nonsense").is_err());
    }
}
