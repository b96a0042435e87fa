//! AEDAT 4 packet compression: none, LZ4 frames (lz4_flex) and Zstandard frames (ruzstd).

use std::io::{Read, Write};

/// The IOHeader compression codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    /// Uncompressed packets.
    None = 0,
    /// LZ4 frames.
    Lz4 = 1,
    /// LZ4 frames, high compression.
    Lz4High = 2,
    /// Zstandard frames.
    Zstd = 3,
    /// Zstandard frames, high compression.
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

    /// The choices a writer offers by name: `lz4`, `zstd` or `none`.
    pub fn from_flag(name: &str) -> Option<Self> {
        Some(match name {
            "lz4" => Self::Lz4,
            "zstd" => Self::Zstd,
            "none" => Self::None,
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

/// Decodes one packet payload into the scratch buffer `out` and returns the decoded length: the payload
/// is `&out[..len]`. `out` only grows, so steady-state decoding neither allocates nor zero-fills. Errors
/// are plain messages; the caller adds the file and offset.
pub fn decode(c: Compression, input: &[u8], out: &mut Vec<u8>) -> Result<usize, String> {
    match c {
        Compression::None => {
            if out.len() < input.len() {
                out.resize(input.len(), 0);
            }
            out[..input.len()].copy_from_slice(input);
            Ok(input.len())
        }
        Compression::Lz4 | Compression::Lz4High => lz4_frames(input, out),
        Compression::Zstd | Compression::ZstdHigh => {
            let mut src = input;
            let d = ruzstd::decoding::StreamingDecoder::new(&mut src)
                .map_err(|e| format!("a valid Zstandard frame: {e}"))?;
            out.clear();
            d.take(MAX_DECODED + 1)
                .read_to_end(out)
                .map_err(|e| format!("a valid Zstandard frame: {e}"))?;
            check_size(out)?;
            Ok(out.len())
        }
    }
}

const LZ4_MAGIC: u32 = 0x184D_2204;

/// Decodes concatenated LZ4 frames (lz4_flex block decoder, linked or independent blocks, optional
/// block and content checksums, skippable frames) into `out`.
fn lz4_frames(input: &[u8], out: &mut Vec<u8>) -> Result<usize, String> {
    let u32_at = |p: usize| -> Result<u32, String> {
        input
            .get(p..p + 4)
            .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")))
            .ok_or_else(|| format!("an LZ4 frame field at byte {p} of the {}-byte payload", input.len()))
    };
    let mut p = 0;
    let mut used = 0;
    while p < input.len() {
        let magic = u32_at(p)?;
        if magic & 0xFFFF_FFF0 == 0x184D_2A50 {
            p += 8 + u32_at(p + 4)? as usize;
            continue;
        }
        if magic != LZ4_MAGIC {
            return Err(format!(
                "the LZ4 frame magic 04 22 4D 18 at byte {p}, found {magic:#010x}"
            ));
        }
        let (flg, bd) = match input.get(p + 4..p + 6) {
            Some(b) => (b[0], b[1]),
            None => return Err("a complete LZ4 frame descriptor".into()),
        };
        if flg >> 6 != 1 || flg & 0x02 != 0 || bd & 0x8F != 0 {
            return Err(format!(
                "an LZ4 frame descriptor of version 01, found FLG {flg:#04x} BD {bd:#04x}"
            ));
        }
        let independent = flg & 0x20 != 0;
        let block_checksum = flg & 0x10 != 0;
        let content_checksum = flg & 0x04 != 0;
        let max_block = match (bd >> 4) & 7 {
            4 => 64 << 10,
            5 => 256 << 10,
            6 => 1 << 20,
            7 => 4 << 20,
            other => return Err(format!("an LZ4 block size code 4..=7, found {other}")),
        };
        p += 6 + if flg & 0x08 != 0 { 8 } else { 0 } + if flg & 0x01 != 0 { 4 } else { 0 } + 1;
        let frame_start = used;
        loop {
            let word = u32_at(p)?;
            p += 4;
            if word == 0 {
                break;
            }
            let n = (word & 0x7FFF_FFFF) as usize;
            if n > max_block {
                return Err(format!("an LZ4 block of at most {max_block} bytes, found {n}"));
            }
            let block = input
                .get(p..p + n)
                .ok_or_else(|| format!("an LZ4 block of {n} bytes at byte {p} of the payload"))?;
            if used + max_block > MAX_DECODED as usize {
                return Err(format!("a decoded packet of at most {MAX_DECODED} bytes"));
            }
            if out.len() < used + max_block {
                out.resize(used + max_block, 0);
            }
            if word & 0x8000_0000 != 0 {
                out[used..used + n].copy_from_slice(block);
                used += n;
            } else {
                let (prev, rest) = out.split_at_mut(used);
                let dict = if independent {
                    &[][..]
                } else {
                    &prev[frame_start.max(used.saturating_sub(64 << 10))..]
                };
                used += lz4_flex::block::decompress_into_with_dict(block, &mut rest[..max_block], dict)
                    .map_err(|e| format!("a valid LZ4 block at byte {p} of the payload: {e}"))?;
            }
            p += n + if block_checksum { 4 } else { 0 };
        }
        if content_checksum {
            let want = u32_at(p)?;
            let got = twox_hash::XxHash32::oneshot(0, &out[frame_start..used]);
            if got != want {
                return Err(format!("LZ4 content checksum {want:#010x}, computed {got:#010x}"));
            }
            p += 4;
        }
    }
    Ok(used)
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
        Compression::Zstd | Compression::ZstdHigh => with_content_size(
            ruzstd::encoding::compress_to_vec(input, ruzstd::encoding::CompressionLevel::Fastest),
            input.len() as u64,
        ),
    }
}

const ZSTD_MAGIC: [u8; 4] = [0x28, 0xB5, 0x2F, 0xFD];

/// Writes the decoded size into a Zstandard frame header that lacks it (ruzstd's encoder leaves
/// `Frame_Content_Size` out). DV's reader, like `ZSTD_decompress` with a buffer sized from
/// `ZSTD_getFrameContentSize`, refuses frames of unknown content size ("unknown content size"). The
/// blocks do not depend on the header, so only the descriptor byte changes and the field is inserted
/// after the window descriptor and dictionary id (RFC 8878, section 3.1.1.1).
fn with_content_size(mut frame: Vec<u8>, size: u64) -> Vec<u8> {
    if frame.len() < 6 || frame[..4] != ZSTD_MAGIC {
        return frame;
    }
    let fhd = frame[4];
    let single_segment = fhd & 0x20 != 0;
    if fhd >> 6 != 0 || single_segment {
        return frame; // the size is already there
    }
    let dict_len = [0usize, 1, 2, 4][(fhd & 0x03) as usize];
    let at = 4 + 1 + 1 + dict_len; // magic, descriptor, window descriptor, dictionary id
    if frame.len() < at {
        return frame;
    }
    let (flag, field): (u8, Vec<u8>) = match u32::try_from(size) {
        Ok(s) => (2, s.to_le_bytes().to_vec()),
        Err(_) => (3, size.to_le_bytes().to_vec()),
    };
    frame[4] = fhd | (flag << 6);
    frame.splice(at..at, field);
    frame
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lz4_linked_blocks_and_checksums_match_the_reference_decoder() {
        let data: Vec<u8> = (0..300_000u32)
            .flat_map(|i| ((i / 3) ^ (i >> 9)).to_le_bytes())
            .collect();
        for (linked, checksum) in [(true, true), (true, false), (false, true)] {
            let info = lz4_flex::frame::FrameInfo::new()
                .block_mode(if linked {
                    lz4_flex::frame::BlockMode::Linked
                } else {
                    lz4_flex::frame::BlockMode::Independent
                })
                .content_checksum(checksum);
            let mut e = lz4_flex::frame::FrameEncoder::with_frame_info(info, Vec::new());
            e.write_all(&data).unwrap();
            let mut enc = e.finish().unwrap();
            let mut out = Vec::new();
            let n = decode(Compression::Lz4, &enc, &mut out).unwrap();
            assert_eq!(out[..n], data[..], "linked {linked} checksum {checksum}");
            if checksum {
                let k = enc.len() - 2;
                enc[k] ^= 1;
                assert!(decode(Compression::Lz4, &enc, &mut out).is_err());
            }
        }
    }

    /// The reference decoder (libzstd, through the `zstd` crate that `aedat` links) finds the content
    /// size in every frame we write, and decodes it to the input, for sizes around each field width.
    #[test]
    fn zstd_frames_state_their_content_size_to_libzstd() {
        for n in [0usize, 1, 255, 256, 65_791, 65_792, 300_000, 2_000_000] {
            let data: Vec<u8> = (0..n).map(|i| ((i / 5) ^ (i >> 11)) as u8).collect();
            let enc = encode(Compression::Zstd, &data);
            assert_eq!(
                zstd::zstd_safe::get_frame_content_size(&enc).unwrap(),
                Some(n as u64),
                "{n} bytes"
            );
            assert_eq!(zstd::bulk::decompress(&enc, n).unwrap(), data, "{n} bytes, libzstd");
            let mut out = Vec::new();
            let got = decode(Compression::Zstd, &enc, &mut out).unwrap();
            assert_eq!(out[..got], data[..], "{n} bytes, ruzstd");
        }
    }

    #[test]
    fn round_trip_each_codec() {
        let data: Vec<u8> = (0..10_000u32).flat_map(|i| (i / 7).to_le_bytes()).collect();
        for c in [Compression::None, Compression::Lz4, Compression::Zstd] {
            let enc = encode(c, &data);
            let mut out = Vec::new();
            let n = decode(c, &enc, &mut out).unwrap();
            assert_eq!(out[..n], data[..], "{c:?}");
            if c != Compression::None {
                assert!(decode(c, &enc[..enc.len() / 2], &mut out).is_err(), "{c:?} truncated");
            }
        }
    }
}
