//! NumPy `.npy` stacks of float32 images (F × H × W, little-endian, C order). The writer streams:
//! frames are appended as they come, so memory stays bounded, and the header, written with room for
//! any frame count, gets the final count at `finish`. The file is atomic: it appears only when
//! finished. [`read_stack`] reads such a stack back (what `polfuse fuse` and `reconstruct` write), and
//! [`StackReader`] reads it frame by frame.

use super::atomic::AtomicFile;
use crate::error::{Error, Position, Result};
use std::path::Path;

/// Header length including magic and length fields: a multiple of 64 as the format recommends.
const HEADER: usize = 128;

/// Appends H×W float32 images to one `.npy` file.
pub struct NpyWriter {
    file: AtomicFile,
    h: usize,
    w: usize,
    frames: u64,
}

impl NpyWriter {
    /// Starts `path` for images of `h`×`w`.
    pub fn create(path: &Path, h: usize, w: usize) -> Result<Self> {
        let mut file = AtomicFile::create(path)?;
        file.write_all(&header(0, h, w))?;
        Ok(Self { file, h, w, frames: 0 })
    }

    /// Like [`NpyWriter::create`], resumable: see [`AtomicFile::create_resumable`].
    pub fn create_resumable(path: &Path, h: usize, w: usize) -> Result<Self> {
        let mut file = AtomicFile::create_resumable(path)?;
        file.write_all(&header(0, h, w))?;
        Ok(Self { file, h, w, frames: 0 })
    }

    /// Continues the partial stack of `path` after its first `frames` images (a checkpoint's count).
    pub fn resume(path: &Path, h: usize, w: usize, frames: u64) -> Result<Self> {
        let keep = HEADER as u64 + frames * (h * w * 4) as u64;
        Ok(Self {
            file: AtomicFile::reopen(path, keep)?,
            h,
            w,
            frames,
        })
    }

    /// A resumable stack: [`NpyWriter::resume`] after `resume_after` images when a checkpoint gave
    /// that count, else [`NpyWriter::create_resumable`].
    pub fn resumable(path: &Path, h: usize, w: usize, resume_after: Option<u64>) -> Result<Self> {
        match resume_after {
            Some(frames) => Self::resume(path, h, w, frames),
            None => Self::create_resumable(path, h, w),
        }
    }

    /// Makes the images pushed so far durable; returns how many there are.
    pub fn sync(&mut self) -> Result<u64> {
        self.file.sync()?;
        Ok(self.frames)
    }

    /// Appends one image (h·w values, row-major).
    pub fn push(&mut self, image: &[f32]) -> Result<()> {
        if image.len() != self.h * self.w {
            return Err(Error::InvalidSetting(format!(
                "{}: image of {} values, expected {}x{}",
                self.file.target().display(),
                image.len(),
                self.h,
                self.w
            )));
        }
        let bytes: Vec<u8> = image.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.file.write_all(&bytes)?;
        self.frames += 1;
        Ok(())
    }

    /// Writes the final shape and moves the file into place.
    /// Abandons the stack: its partial file is removed, nothing is written.
    pub fn discard(self) {
        self.file.discard();
    }

    /// Writes the final header and gives the stack its name (atomically).
    pub fn finish(mut self) -> Result<()> {
        self.file.patch(0, &header(self.frames, self.h, self.w))?;
        self.file.commit()
    }
}

/// A float32 F × H × W stack read from disk.
#[derive(Debug, Clone, PartialEq)]
pub struct Stack {
    /// Frames (the first dimension).
    pub frames: usize,
    /// Rows.
    pub h: usize,
    /// Columns.
    pub w: usize,
    /// The values, frame-major then row-major.
    pub data: Vec<f32>,
}

impl Stack {
    /// Frame `k` (h·w values).
    pub fn frame(&self, k: usize) -> &[f32] {
        &self.data[k * self.h * self.w..(k + 1) * self.h * self.w]
    }
}

/// Reads a little-endian float32 C-order `.npy` of 3 dimensions (format versions 1 to 3), whole.
pub fn read_stack(path: &Path) -> Result<Stack> {
    let mut r = StackReader::open(path)?;
    let (frames, h, w) = (r.frames, r.h, r.w);
    let mut data = Vec::with_capacity(frames * h * w);
    let mut frame = Vec::new();
    while r.next_frame(&mut frame)? {
        data.extend_from_slice(&frame);
    }
    Ok(Stack { frames, h, w, data })
}

/// Reads such a stack frame by frame, so that memory stays bounded however long it is. The shape is
/// checked against the file's length when it is opened.
pub struct StackReader {
    path: std::path::PathBuf,
    file: std::io::BufReader<std::fs::File>,
    /// Frames (the first dimension).
    pub frames: usize,
    /// Rows.
    pub h: usize,
    /// Columns.
    pub w: usize,
    next: usize,
    bytes: Vec<u8>,
}

impl StackReader {
    /// Opens `path` and checks its header against its length.
    pub fn open(path: &Path) -> Result<Self> {
        use std::io::Read;
        let f = std::fs::File::open(path).map_err(|e| Error::io(path, "read", e))?;
        let size = f.metadata().map_err(|e| Error::io(path, "read", e))?.len();
        let mut file = std::io::BufReader::new(f);
        let at = |o: usize| Position::Byte(o as u64);
        // Magic, version and the header length field (2 bytes in version 1, 4 in versions 2 and 3).
        let mut lead = Vec::with_capacity(12);
        file.by_ref()
            .take(12)
            .read_to_end(&mut lead)
            .map_err(|e| Error::io(path, "read", e))?;
        if lead.len() < 10 || &lead[..6] != b"\x93NUMPY" {
            return Err(Error::corrupt(
                path,
                at(0),
                "the .npy magic \\x93NUMPY",
                format!("{:?}", &lead[..lead.len().min(6)]),
            ));
        }
        let (len, start): (usize, usize) = match lead[6] {
            1 => (u16::from_le_bytes([lead[8], lead[9]]) as usize, 10),
            2 | 3 if lead.len() >= 12 => (u32::from_le_bytes([lead[8], lead[9], lead[10], lead[11]]) as usize, 12),
            v => {
                return Err(Error::Unsupported {
                    path: path.into(),
                    what: format!(".npy format version {v}"),
                })
            }
        };
        let end = start
            .checked_add(len)
            .filter(|&e| e as u64 <= size)
            .ok_or_else(|| Error::truncated(path, at(start), format!("a header of {len} bytes")))?;
        // The part of the header already read with the lead (version 1 reads two bytes of it).
        let mut head = lead[start..].to_vec();
        if head.len() > len {
            return Err(Error::corrupt(path, at(start), "a header dict", format!("{len} bytes")));
        }
        file.by_ref()
            .take((end - start - head.len()) as u64)
            .read_to_end(&mut head)
            .map_err(|e| Error::io(path, "read", e))?;
        let head = String::from_utf8_lossy(&head).into_owned();
        let field = |key: &str| -> Option<String> {
            let i = head.find(&format!("'{key}'"))? + key.len() + 2;
            let rest = head[i..].trim_start().strip_prefix(':')?.trim_start();
            Some(rest.to_string())
        };
        let descr = field("descr").unwrap_or_default();
        if !descr.starts_with("'<f4'") {
            return Err(Error::corrupt(
                path,
                at(start),
                "descr '<f4' (little-endian float32)",
                descr.chars().take(12).collect::<String>(),
            ));
        }
        if field("fortran_order").is_none_or(|f| !f.starts_with("False")) {
            return Err(Error::Unsupported {
                path: path.into(),
                what: "Fortran-order arrays".into(),
            });
        }
        let shape = field("shape").unwrap_or_default();
        // Every dimension must parse: one that does not is damage, not a dimension to skip.
        let dims: Vec<usize> = shape
            .strip_prefix('(')
            .and_then(|s| s.split(')').next())
            .and_then(|s| {
                s.split(',')
                    .filter(|d| !d.trim().is_empty())
                    .map(|d| d.trim().parse().ok())
                    .collect::<Option<Vec<usize>>>()
            })
            .unwrap_or_default();
        // Frames of no pixels would let a header claim any number of them from an empty body.
        let (frames, h, w) = match dims[..] {
            [frames, h, w] if h > 0 && w > 0 => (frames, h, w),
            _ => {
                return Err(Error::corrupt(
                    path,
                    at(start),
                    "a shape of 3 dimensions (F, H, W) with H, W > 0",
                    shape.chars().take(40).collect::<String>(),
                ))
            }
        };
        let n = frames
            .checked_mul(h)
            .and_then(|v| v.checked_mul(w))
            .filter(|n| n.checked_mul(4).is_some())
            .ok_or_else(|| {
                Error::corrupt(
                    path,
                    at(start),
                    "a shape that fits in memory",
                    format!("({frames}, {h}, {w})"),
                )
            })?;
        let body = size - end as u64;
        if body / 4 < n as u64 {
            return Err(Error::truncated(
                path,
                at(end + body as usize / 4 * 4),
                format!("{n} float32 values ({frames}x{h}x{w}), found {}", body / 4),
            ));
        }
        Ok(Self {
            path: path.into(),
            file,
            frames,
            h,
            w,
            next: 0,
            bytes: Vec::new(),
        })
    }

    /// The next frame (h·w values) into `out`; false after the last one.
    pub fn next_frame(&mut self, out: &mut Vec<f32>) -> Result<bool> {
        use std::io::Read;
        if self.next == self.frames {
            return Ok(false);
        }
        self.bytes.resize(self.h * self.w * 4, 0);
        self.file
            .read_exact(&mut self.bytes)
            .map_err(|e| Error::io(&self.path, "read", e))?;
        out.clear();
        out.extend(
            self.bytes
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])),
        );
        self.next += 1;
        Ok(true)
    }
}

fn header(frames: u64, h: usize, w: usize) -> Vec<u8> {
    let dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({frames}, {h}, {w}), }}");
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    let len = HEADER - 10;
    b.extend_from_slice(&(len as u16).to_le_bytes());
    b.extend_from_slice(dict.as_bytes());
    b.resize(HEADER - 1, b' ');
    b.push(b'\n');
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_through_the_reader() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.npy");
        let mut w = NpyWriter::create(&p, 2, 3).unwrap();
        assert!(!p.exists(), "nothing at the target before finish");
        w.push(&[0.0, 1.0, 2.0, 3.0, 4.0, 5.5]).unwrap();
        w.push(&[-1.0; 6]).unwrap();
        assert!(w.push(&[0.0; 5]).is_err());
        w.finish().unwrap();
        let (shape, v) = crate::testing::read_npy(&p);
        assert_eq!(shape, vec![2, 2, 3]);
        assert_eq!(
            v,
            vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.5, -1.0, -1.0, -1.0, -1.0, -1.0, -1.0]
        );
        assert_eq!(std::fs::read(&p).unwrap().len(), HEADER + 12 * 4);
        let s = read_stack(&p).unwrap();
        assert_eq!((s.frames, s.h, s.w), (2, 2, 3));
        assert_eq!(s.frame(1), &[-1.0; 6]);
    }

    #[test]
    fn a_resumed_stack_continues_after_the_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.npy");
        let mut w = NpyWriter::create_resumable(&p, 1, 2).unwrap();
        w.push(&[1.0, 2.0]).unwrap();
        assert_eq!(w.sync().unwrap(), 1);
        w.push(&[9.0, 9.0]).unwrap(); // after the checkpoint: dropped on resume
        drop(w); // an interrupted run
        assert!(!p.exists() && AtomicFile::partial_path(&p).exists());
        let mut w = NpyWriter::resume(&p, 1, 2, 1).unwrap();
        w.push(&[3.0, 4.0]).unwrap();
        w.finish().unwrap();
        let s = read_stack(&p).unwrap();
        assert_eq!((s.frames, s.data), (2, vec![1.0, 2.0, 3.0, 4.0]));
        assert!(!AtomicFile::partial_path(&p).exists());
        let e = NpyWriter::resume(&p, 1, 2, 1).err().unwrap().to_string();
        assert!(e.contains("r.npy.partial"), "{e}");
    }

    #[test]
    fn bad_stacks_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.npy");
        let mut w = NpyWriter::create(&p, 2, 2).unwrap();
        w.push(&[1.0; 4]).unwrap();
        w.finish().unwrap();
        let good = std::fs::read(&p).unwrap();
        let cut = dir.path().join("cut.npy");
        std::fs::write(&cut, &good[..good.len() - 3]).unwrap();
        let e = read_stack(&cut).unwrap_err().to_string();
        assert!(
            e.contains("cut.npy") && e.contains("truncated") && e.contains("4 float32"),
            "{e}"
        );
        let f8 = dir.path().join("f8.npy");
        let mut bad = good.clone();
        let at = bad.windows(3).position(|w| w == b"<f4").unwrap();
        bad[at + 2] = b'8';
        std::fs::write(&f8, &bad).unwrap();
        assert!(read_stack(&f8).unwrap_err().to_string().contains("float32"));
        std::fs::write(&f8, b"not numpy").unwrap();
        assert!(read_stack(&f8).unwrap_err().to_string().contains("magic"));
        // Every cut of a good stack is an error, never a panic; the header alone has no dict.
        for n in 0..good.len() {
            std::fs::write(&cut, &good[..n]).unwrap();
            assert!(read_stack(&cut).is_err(), "cut at {n}");
        }
        let mut tiny = good[..10].to_vec();
        tiny[8] = 1;
        tiny.extend_from_slice(b"{}");
        std::fs::write(&cut, &tiny).unwrap();
        assert!(read_stack(&cut).is_err());
    }

    #[test]
    fn stacks_stream_frame_by_frame() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.npy");
        let mut w = NpyWriter::create(&p, 2, 1).unwrap();
        for k in 0..5 {
            w.push(&[k as f32, -(k as f32)]).unwrap();
        }
        w.finish().unwrap();
        let mut r = StackReader::open(&p).unwrap();
        assert_eq!((r.frames, r.h, r.w), (5, 2, 1));
        let mut f = Vec::new();
        for k in 0..5 {
            assert!(r.next_frame(&mut f).unwrap());
            assert_eq!(f, vec![k as f32, -(k as f32)]);
        }
        assert!(!r.next_frame(&mut f).unwrap());
    }
}
