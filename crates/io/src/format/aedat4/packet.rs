//! AEDAT 4 packet payloads: `EventPacket` (EVTS), `Frame` (FRME) and the `FileDataTable` (FTAB).

use super::flatbuffer::{read_u32, Builder, FbError, FbResult, Field, Table};
use crate::event::EventBatch;
use crate::frame::{midpoint, Frame};
use crate::geometry::{Orientation, SensorGeometry};

/// Bytes per `Event` struct {t: i64, x: i16, y: i16, on: bool} with padding.
pub const EVENT_STRIDE: usize = 16;

fn fail<T>(offset: usize, what: impl Into<String>) -> FbResult<T> {
    Err(FbError {
        offset,
        what: what.into(),
    })
}

/// Appends the events of an EVTS payload to `out`, mapped through `orientation`. Checks that coordinates
/// lie on `geometry` and that time never decreases (also against `prev_t`, the last event before).
pub fn decode_events(
    payload: &[u8],
    geometry: SensorGeometry,
    orientation: Orientation,
    prev_t: Option<i64>,
    out: &mut EventBatch,
) -> FbResult<()> {
    let t = Table::root(payload, true, b"EVTS")?;
    let Some((start, n)) = t.vector(0, EVENT_STRIDE)? else {
        return Ok(());
    };
    let data = &payload[start..start + n * EVENT_STRIDE];
    let base = out.len();
    // Column by column: simple strided loops that the compiler vectorises; validation follows.
    out.t.extend(
        data.chunks_exact(EVENT_STRIDE)
            .map(|e| i64::from_le_bytes(e[0..8].try_into().expect("16-byte chunk"))),
    );
    out.x.extend(
        data.chunks_exact(EVENT_STRIDE)
            .map(|e| u16::from_le_bytes([e[8], e[9]])),
    );
    out.y.extend(
        data.chunks_exact(EVENT_STRIDE)
            .map(|e| u16::from_le_bytes([e[10], e[11]])),
    );
    out.polarity.extend(data.chunks_exact(EVENT_STRIDE).map(|e| e[12] != 0));
    let (w, h) = (geometry.width, geometry.height);
    // Negative i16 coordinates read as u16 are >= 32768, so one unsigned comparison covers both ends.
    let xs = &out.x[base..];
    let ys = &out.y[base..];
    let in_range = xs.iter().zip(ys).fold(true, |ok, (&x, &y)| ok & (x < w) & (y < h));
    let ts = &out.t[base..];
    let ordered = ts.windows(2).fold(true, |ok, p| ok & (p[0] <= p[1]))
        && prev_t.is_none_or(|p| ts.first().is_none_or(|&t| t >= p));
    if !in_range || !ordered {
        let last = prev_t.unwrap_or(i64::MIN);
        for i in 0..n {
            let (x, y) = (xs[i] as i16, ys[i] as i16);
            if xs[i] >= w || ys[i] >= h {
                let at = start + i * EVENT_STRIDE;
                truncate(out, base);
                return fail(at, format!("event {i} inside the {w}x{h} sensor, found x={x} y={y}"));
            }
            let before = if i == 0 { last } else { ts[i - 1] };
            if ts[i] < before {
                let at = start + i * EVENT_STRIDE;
                let t = ts[i];
                truncate(out, base);
                return fail(
                    at,
                    format!("event {i} timestamps not decreasing, found {t} after {before}"),
                );
            }
        }
    }
    if orientation != Orientation::IDENTITY {
        for i in base..out.len() {
            let (x, y) = orientation.apply(out.x[i], out.y[i], geometry);
            out.x[i] = x;
            out.y[i] = y;
        }
    }
    Ok(())
}

fn truncate(out: &mut EventBatch, n: usize) {
    out.t.truncate(n);
    out.x.truncate(n);
    out.y.truncate(n);
    out.polarity.truncate(n);
}

/// Number of events in an EVTS payload and its first/last timestamps, without decoding it all.
pub fn event_span(payload: &[u8]) -> FbResult<Option<(usize, i64, i64)>> {
    let t = Table::root(payload, true, b"EVTS")?;
    let Some((start, n)) = t.vector(0, EVENT_STRIDE)? else {
        return Ok(None);
    };
    if n == 0 {
        return Ok(None);
    }
    let ts = |i: usize| {
        i64::from_le_bytes(
            payload[start + i * 16..start + i * 16 + 8]
                .try_into()
                .expect("in bounds"),
        )
    };
    Ok(Some((n, ts(0), ts(n - 1))))
}

/// Encodes events `range` of `batch` as an EVTS payload (coordinates as given).
pub fn encode_events(batch: &EventBatch, range: std::ops::Range<usize>) -> Vec<u8> {
    let n = range.len();
    let mut b = Builder::new(true, b"EVTS", n * EVENT_STRIDE);
    let (t, pos) = b.table(&[(0, Field::Offset)]);
    let v = b.vector_header(n, 8);
    for i in range {
        b.buf.extend_from_slice(&batch.t[i].to_le_bytes());
        b.buf.extend_from_slice(&(batch.x[i] as i16).to_le_bytes());
        b.buf.extend_from_slice(&(batch.y[i] as i16).to_le_bytes());
        b.buf.extend_from_slice(&[batch.polarity[i] as u8, 0, 0, 0]);
    }
    b.patch_offset(pos[0], v);
    b.finish(t)
}

/// OpenCV type codes of the frame formats polfuse reads.
pub const FORMAT_GRAY8: i8 = 0;
pub const FORMAT_GRAY16: i8 = 2;

/// Decodes a FRME payload. `gray16_bits` is the significant bit depth of 16-bit frames.
pub fn decode_frame(payload: &[u8], orientation: Orientation, gray16_bits: u8) -> FbResult<Frame> {
    let t = Table::root(payload, true, b"FRME")?;
    let ts = t.i64(0, 0)?;
    let exp_start = t.i64(3, i64::MIN)?;
    let exp_end = t.i64(4, i64::MIN)?;
    let format = t.i8(5, FORMAT_GRAY8)?;
    let w = t.i16(6, 0)?;
    let h = t.i16(7, 0)?;
    let (px, py) = (t.i16(8, 0)?, t.i16(9, 0)?);
    if w <= 0 || h <= 0 {
        return fail(0, format!("a frame of positive size, found {w}x{h}"));
    }
    if px != 0 || py != 0 {
        return fail(
            0,
            format!("a full-sensor frame at position (0, 0), found a region at ({px}, {py})"),
        );
    }
    let bytes_per = match format {
        FORMAT_GRAY8 => 1,
        FORMAT_GRAY16 => 2,
        other => {
            return fail(
                0,
                format!("a grey 8- or 16-bit frame (format 0 or 2), found format {other}"),
            )
        }
    };
    let pixels = t.byte_vector(10)?.unwrap_or(&[]);
    let n = w as usize * h as usize;
    if pixels.len() != n * bytes_per {
        return fail(
            0,
            format!("{} pixel bytes for {w}x{h}, found {}", n * bytes_per, pixels.len()),
        );
    }
    let (exposure_start_us, exposure_end_us, timestamp_us) = if exp_start != i64::MIN && exp_end >= exp_start {
        (exp_start, exp_end, midpoint(exp_start, exp_end))
    } else {
        (ts, ts, ts)
    };
    let geometry = SensorGeometry {
        width: w as u16,
        height: h as u16,
    };
    let max = ((1u32 << gray16_bits) - 1) as u16;
    let mut out: Vec<u16> = if bytes_per == 1 {
        pixels.iter().map(|&v| v as u16).collect()
    } else {
        pixels
            .chunks_exact(2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]))
            .collect()
    };
    if let Some(i) = (bytes_per == 2).then(|| out.iter().position(|&v| v > max)).flatten() {
        return fail(
            0,
            format!(
                "{gray16_bits}-bit samples, found {} at pixel ({}, {})",
                out[i],
                i % w as usize,
                i / w as usize
            ),
        );
    }
    if orientation != Orientation::IDENTITY {
        let src = std::mem::take(&mut out);
        out = vec![0u16; n];
        for y in 0..h as u16 {
            for x in 0..w as u16 {
                let (tx, ty) = orientation.apply(x, y, geometry);
                out[ty as usize * w as usize + tx as usize] = src[y as usize * w as usize + x as usize];
            }
        }
    }
    Ok(Frame {
        width: w as u16,
        height: h as u16,
        bit_depth: if bytes_per == 1 { 8 } else { gray16_bits },
        exposure_start_us,
        exposure_end_us,
        timestamp_us,
        pixels: out,
    })
}

/// Encodes a frame: 8-bit grey when its bit depth is at most 8, else 16-bit grey (samples as stored).
pub fn encode_frame(frame: &Frame) -> Vec<u8> {
    let gray8 = frame.bit_depth <= 8;
    let n = frame.pixels.len() * if gray8 { 1 } else { 2 };
    let mut b = Builder::new(true, b"FRME", n);
    let (t, pos) = b.table(&[
        (0, Field::I64(frame.timestamp_us)),
        (1, Field::I64(frame.exposure_start_us)),
        (2, Field::I64(frame.exposure_end_us)),
        (3, Field::I64(frame.exposure_start_us)),
        (4, Field::I64(frame.exposure_end_us)),
        (5, Field::I8(if gray8 { FORMAT_GRAY8 } else { FORMAT_GRAY16 })),
        (6, Field::I16(frame.width as i16)),
        (7, Field::I16(frame.height as i16)),
        (10, Field::Offset),
        (11, Field::I64(frame.exposure_us())),
    ]);
    let v = b.vector_header(n, 1);
    if gray8 {
        b.buf.extend(frame.pixels.iter().map(|&p| p as u8));
    } else {
        for p in &frame.pixels {
            b.buf.extend_from_slice(&p.to_le_bytes());
        }
    }
    b.patch_offset(pos[8], v);
    b.finish(t)
}

/// One `FileDataDefinition` of the data table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TableEntry {
    /// Byte offset of the packet payload in the file (just after its 8-byte header), as DV writes it.
    pub byte_offset: u64,
    pub stream_id: i32,
    /// Compressed payload size.
    pub size: i32,
    pub num_elements: i64,
    pub t_start: i64,
    pub t_end: i64,
}

/// Decodes an FTAB payload.
pub fn decode_table(payload: &[u8]) -> FbResult<Vec<TableEntry>> {
    let t = Table::root(payload, true, b"FTAB")?;
    let mut out = Vec::new();
    for e in t.tables(0)? {
        let ph = e.struct_bytes(1, 8)?.unwrap_or(&[0; 8]);
        let off = e.i64(0, 0)?;
        if off < 0 {
            return fail(0, format!("a non-negative packet offset, found {off}"));
        }
        out.push(TableEntry {
            byte_offset: off as u64,
            stream_id: read_u32(ph, 0)? as i32,
            size: read_u32(ph, 4)? as i32,
            num_elements: e.i64(2, 0)?,
            t_start: e.i64(3, 0)?,
            t_end: e.i64(4, 0)?,
        });
    }
    Ok(out)
}

/// Encodes an FTAB payload.
pub fn encode_table(entries: &[TableEntry]) -> Vec<u8> {
    let mut b = Builder::new(true, b"FTAB", entries.len() * 64);
    let (t, pos) = b.table(&[(0, Field::Offset)]);
    let v = b.vector_header(entries.len(), 4);
    let slots = v + 4;
    b.buf.resize(slots + 4 * entries.len(), 0);
    b.patch_offset(pos[0], v);
    for (i, e) in entries.iter().enumerate() {
        let mut ph = [0u8; 8];
        ph[..4].copy_from_slice(&e.stream_id.to_le_bytes());
        ph[4..].copy_from_slice(&e.size.to_le_bytes());
        let (et, _) = b.table(&[
            (0, Field::I64(e.byte_offset as i64)),
            (1, Field::Struct(&ph, 4)),
            (2, Field::I64(e.num_elements)),
            (3, Field::I64(e.t_start)),
            (4, Field::I64(e.t_end)),
        ]);
        b.patch_offset(slots + 4 * i, et);
    }
    b.finish(t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Event;

    #[test]
    fn events_round_trip_and_checks() {
        let g = SensorGeometry::DAVIS346;
        let batch: EventBatch = (0..100)
            .map(|i| Event {
                t: 1_600_000_000_000_000 + i,
                x: (i * 3 % 346) as u16,
                y: (i % 260) as u16,
                polarity: i % 3 == 0,
            })
            .collect();
        let p = encode_events(&batch, 0..100);
        let mut out = EventBatch::new();
        decode_events(&p, g, Orientation::IDENTITY, None, &mut out).unwrap();
        assert_eq!(out, batch);
        assert_eq!(event_span(&p).unwrap(), Some((100, batch.t[0], batch.t[99])));
        let small = SensorGeometry {
            width: 100,
            height: 260,
        };
        assert!(decode_events(&p, small, Orientation::IDENTITY, None, &mut out).is_err());
        assert!(decode_events(&p, g, Orientation::IDENTITY, Some(i64::MAX), &mut out).is_err());
    }

    #[test]
    fn frame_round_trip_8_and_16_bit() {
        for bits in [8u8, 10] {
            let px: Vec<u16> = (0..12).map(|i| (i * 37) as u16 % (1 << bits)).collect();
            let f = Frame::new(4, 3, bits, 100, 600, px).unwrap();
            let g = decode_frame(&encode_frame(&f), Orientation::IDENTITY, bits.max(9)).unwrap();
            assert_eq!(g, f);
        }
        let f = Frame::new(2, 2, 8, 0, 10, vec![1, 2, 3, 4]).unwrap();
        let flipped = decode_frame(
            &encode_frame(&f),
            Orientation {
                flip_x: false,
                flip_y: true,
            },
            16,
        )
        .unwrap();
        assert_eq!(flipped.pixels, vec![3, 4, 1, 2]);
    }

    #[test]
    fn table_round_trip() {
        let e = vec![
            TableEntry {
                byte_offset: 3126,
                stream_id: 0,
                size: 3403,
                num_elements: 402,
                t_start: 5,
                t_end: 9,
            },
            TableEntry {
                byte_offset: 6537,
                stream_id: 3,
                size: 77,
                num_elements: 1,
                t_start: 10,
                t_end: 10,
            },
        ];
        assert_eq!(decode_table(&encode_table(&e)).unwrap(), e);
    }
}
