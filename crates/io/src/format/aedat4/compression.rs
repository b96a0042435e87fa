//! AEDAT 4 packet compression: none, LZ4 frames (lz4_flex) and Zstandard frames (ruzstd).

use std::io::{Read, Write};

/// The IOHeader compression codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    None = 0,
    Lz4 = 1,
    Lz4High = 2,
    Zstd = 3,
    ZstdHigh = 4,
}

impl Compression {
    /// From the IOHeader code.
    pub fn from_code(c: i32) -> Option<Self> {
        Some(match c {
            0 => Self::None,
            1 => Self::Lz4,
            2 => Self::Lz4High,
            3 => Self::Zstd,
            4 => Self::ZstdHigh,
            _ => return None,
        })
    }

    /// Name used in the infoNode (`LZ4`, `ZSTD`, `NONE`).
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "NONE",
            Self::Lz4 => "LZ4",
            Self::Lz4High => "LZ4_HIGH",
            Self::Zstd => "ZSTD",
            Self::ZstdHigh => "ZSTD_HIGH",
        }
    }
}

/// Largest decoded payload accepted (a guard against decompression bombs).
pub const MAX_DECODED: u64 = 1 << 30;

/// Decodes one packet payload into `out` (cleared first). Errors are plain messages; the caller adds
/// the file and offset.
pub fn decode(c: Compression, input: &[u8], out: &mut Vec<u8>) -> Result<(), String> {
    out.clear();
    match c {
        Compression::None => {
            out.extend_from_slice(input);
            Ok(())
        }
        Compression::Lz4 | Compression::Lz4High => {
            let mut d = lz4_flex::frame::FrameDecoder::new(input).take(MAX_DECODED + 1);
            d.read_to_end(out).map_err(|e| format!("a valid LZ4 frame: {e}"))?;
            check_size(out)
        }
        Compression::Zstd | Compression::ZstdHigh => {
            let mut src = input;
            let d = ruzstd::decoding::StreamingDecoder::new(&mut src).map_err(|e| format!("a valid Zstandard frame: {e}"))?;
            d.take(MAX_DECODED + 1)
                .read_to_end(out)
                .map_err(|e| format!("a valid Zstandard frame: {e}"))?;
            check_size(out)
        }
    }
}

fn check_size(out: &[u8]) -> Result<(), String> {
    if out.len() as u64 > MAX_DECODED {
        return Err(format!("a decoded packet of at most {MAX_DECODED} bytes"));
    }
    Ok(())
}

/// Encodes one payload.
pub fn encode(c: Compression, input: &[u8]) -> Vec<u8> {
    match c {
        Compression::None => input.to_vec(),
        Compression::Lz4 | Compression::Lz4High => {
            let mut e = lz4_flex::frame::FrameEncoder::new(Vec::with_capacity(input.len() / 2 + 64));
            e.write_all(input).expect("writing to a Vec cannot fail");
            e.finish().expect("writing to a Vec cannot fail")
        }
        Compression::Zstd | Compression::ZstdHigh => {
            ruzstd::encoding::compress_to_vec(input, ruzstd::encoding::CompressionLevel::Fastest)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_each_codec() {
        let data: Vec<u8> = (0..10_000u32).flat_map(|i| (i / 7).to_le_bytes()).collect();
        for c in [Compression::None, Compression::Lz4, Compression::Zstd] {
            let enc = encode(c, &data);
            let mut out = Vec::new();
            decode(c, &enc, &mut out).unwrap();
            assert_eq!(out, data, "{c:?}");
            if c != Compression::None {
                assert!(decode(c, &enc[..enc.len() / 2], &mut out).is_err(), "{c:?} truncated");
            }
        }
    }
}
