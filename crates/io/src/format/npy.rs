//! A streaming NumPy `.npy` writer for stacks of float32 images (F × H × W, little-endian, C order):
//! frames are appended as they come, so memory stays bounded, and the header, written with room for
//! any frame count, gets the final count at `finish`. The file is atomic: it appears only when
//! finished.

use super::atomic::AtomicFile;
use crate::error::{Error, Result};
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
    pub fn finish(mut self) -> Result<()> {
        self.file.patch(0, &header(self.frames, self.h, self.w))?;
        self.file.commit()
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
    }
}
