//! A small, bounds-checked FlatBuffers table reader and a forward builder, covering what the AEDAT 4
//! schemas (IOHeader, EventPacket, Frame, FileDataTable) use: scalar fields, inline structs, vectors of
//! bytes, structs and tables, and strings. Every read is checked against the buffer, so a corrupt payload
//! gives an error, never a panic or an out-of-bounds read.

/// A decoding problem at `offset` inside a flatbuffer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FbError {
    pub offset: usize,
    pub what: String,
}

pub type FbResult<T> = Result<T, FbError>;

fn err<T>(offset: usize, what: impl Into<String>) -> FbResult<T> {
    Err(FbError {
        offset,
        what: what.into(),
    })
}

#[inline]
fn bytes<const N: usize>(buf: &[u8], pos: usize) -> FbResult<[u8; N]> {
    match buf.get(pos..pos.wrapping_add(N)) {
        Some(s) if pos.checked_add(N).is_some() => Ok(s.try_into().expect("length checked")),
        _ => err(pos, format!("{N} bytes inside the {}-byte buffer", buf.len())),
    }
}

#[inline]
pub fn read_u32(buf: &[u8], pos: usize) -> FbResult<u32> {
    bytes::<4>(buf, pos).map(u32::from_le_bytes)
}

/// A table inside a buffer.
#[derive(Clone, Copy)]
pub struct Table<'a> {
    buf: &'a [u8],
    pos: usize,
    vtable: usize,
    vt_len: usize,
    inline_len: usize,
}

impl<'a> Table<'a> {
    /// The root table of a buffer (optionally size-prefixed), checking the 4-byte identifier.
    pub fn root(buf: &'a [u8], size_prefixed: bool, identifier: &[u8; 4]) -> FbResult<Table<'a>> {
        let base = if size_prefixed {
            let size = read_u32(buf, 0)? as usize;
            if size.checked_add(4).is_none_or(|n| n > buf.len()) {
                return err(
                    0,
                    format!("a size prefix of at most {} bytes, found {size}", buf.len() - 4),
                );
            }
            4
        } else {
            0
        };
        let id: [u8; 4] = bytes(buf, base + 4)?;
        if &id != identifier {
            return err(
                base + 4,
                format!(
                    "file identifier {:?}, found {:?}",
                    String::from_utf8_lossy(identifier),
                    String::from_utf8_lossy(&id)
                ),
            );
        }
        let root = base + read_u32(buf, base)? as usize;
        Table::at(buf, root)
    }

    /// The table at absolute position `pos`.
    pub fn at(buf: &'a [u8], pos: usize) -> FbResult<Table<'a>> {
        let soff = i32::from_le_bytes(bytes::<4>(buf, pos)?) as i64;
        let vtable = pos as i64 - soff;
        if vtable < 0 || vtable as usize + 4 > buf.len() {
            return err(pos, format!("a vtable inside the buffer, found one at {vtable}"));
        }
        let vtable = vtable as usize;
        let vt_len = u16::from_le_bytes(bytes::<2>(buf, vtable)?) as usize;
        let inline_len = u16::from_le_bytes(bytes::<2>(buf, vtable + 2)?) as usize;
        if vt_len < 4 || !vt_len.is_multiple_of(2) || vtable + vt_len > buf.len() || pos + inline_len > buf.len() {
            return err(
                vtable,
                format!("a valid vtable (length {vt_len}, table length {inline_len})"),
            );
        }
        Ok(Table {
            buf,
            pos,
            vtable,
            vt_len,
            inline_len,
        })
    }

    /// Absolute position of field `id` with `size` inline bytes, if present.
    fn field(&self, id: u16, size: usize) -> FbResult<Option<usize>> {
        let entry = 4 + 2 * id as usize;
        if entry + 2 > self.vt_len {
            return Ok(None);
        }
        let off = u16::from_le_bytes(bytes::<2>(self.buf, self.vtable + entry)?) as usize;
        if off == 0 {
            return Ok(None);
        }
        if off + size > self.inline_len {
            return err(self.pos + off, format!("field {id} inside its table"));
        }
        Ok(Some(self.pos + off))
    }

    pub fn i64(&self, id: u16, default: i64) -> FbResult<i64> {
        Ok(match self.field(id, 8)? {
            Some(p) => i64::from_le_bytes(bytes(self.buf, p)?),
            None => default,
        })
    }

    pub fn i32(&self, id: u16, default: i32) -> FbResult<i32> {
        Ok(match self.field(id, 4)? {
            Some(p) => i32::from_le_bytes(bytes(self.buf, p)?),
            None => default,
        })
    }

    pub fn i16(&self, id: u16, default: i16) -> FbResult<i16> {
        Ok(match self.field(id, 2)? {
            Some(p) => i16::from_le_bytes(bytes(self.buf, p)?),
            None => default,
        })
    }

    pub fn i8(&self, id: u16, default: i8) -> FbResult<i8> {
        Ok(match self.field(id, 1)? {
            Some(p) => bytes::<1>(self.buf, p)?[0] as i8,
            None => default,
        })
    }

    /// Inline struct bytes of field `id`.
    pub fn struct_bytes(&self, id: u16, size: usize) -> FbResult<Option<&'a [u8]>> {
        Ok(self.field(id, size)?.map(|p| &self.buf[p..p + size]))
    }

    /// Position and element count of a vector field with `elem_size`-byte elements.
    pub fn vector(&self, id: u16, elem_size: usize) -> FbResult<Option<(usize, usize)>> {
        let Some(p) = self.field(id, 4)? else {
            return Ok(None);
        };
        let start = p + read_u32(self.buf, p)? as usize;
        let count = read_u32(self.buf, start)? as usize;
        let data = start + 4;
        match count.checked_mul(elem_size).and_then(|n| n.checked_add(data)) {
            Some(end) if end <= self.buf.len() => Ok(Some((data, count))),
            _ => err(
                start,
                format!(
                    "a vector of {count} x {elem_size} bytes inside the {}-byte buffer",
                    self.buf.len()
                ),
            ),
        }
    }

    /// Byte-vector field as a slice.
    pub fn byte_vector(&self, id: u16) -> FbResult<Option<&'a [u8]>> {
        Ok(self.vector(id, 1)?.map(|(s, n)| &self.buf[s..s + n]))
    }

    /// String field.
    pub fn string(&self, id: u16) -> FbResult<Option<&'a str>> {
        match self.byte_vector(id)? {
            None => Ok(None),
            Some(b) => match std::str::from_utf8(b) {
                Ok(s) => Ok(Some(s)),
                Err(e) => err(self.pos, format!("a UTF-8 string: {e}")),
            },
        }
    }

    /// Vector-of-tables field.
    pub fn tables(&self, id: u16) -> FbResult<Vec<Table<'a>>> {
        let Some((start, n)) = self.vector(id, 4)? else {
            return Ok(Vec::new());
        };
        (0..n)
            .map(|i| {
                let p = start + 4 * i;
                Table::at(self.buf, p + read_u32(self.buf, p)? as usize)
            })
            .collect()
    }
}

/// Inline field of a table being built.
pub enum Field<'b> {
    I64(i64),
    I32(i32),
    I16(i16),
    I8(i8),
    /// Inline struct bytes with their alignment.
    Struct(&'b [u8], usize),
    /// A forward offset patched later by [`Builder::patch_offset`].
    Offset,
}

impl Field<'_> {
    fn size_align(&self) -> (usize, usize) {
        match self {
            Field::I64(_) => (8, 8),
            Field::I32(_) | Field::Offset => (4, 4),
            Field::I16(_) => (2, 2),
            Field::I8(_) => (1, 1),
            Field::Struct(b, a) => (b.len(), *a),
        }
    }
}

/// Writes a flatbuffer front to back: vtables precede their tables, children follow their parents.
/// Positions are absolute in the output, which includes the size prefix when there is one.
pub struct Builder {
    pub buf: Vec<u8>,
    size_prefixed: bool,
}

impl Builder {
    /// Starts a buffer with its identifier; the root offset is patched by [`Builder::finish`].
    pub fn new(size_prefixed: bool, identifier: &[u8; 4], capacity: usize) -> Self {
        let mut buf = Vec::with_capacity(capacity + 64);
        if size_prefixed {
            buf.extend_from_slice(&[0; 4]);
        }
        buf.extend_from_slice(&[0; 4]);
        buf.extend_from_slice(identifier);
        Builder { buf, size_prefixed }
    }

    fn base(&self) -> usize {
        if self.size_prefixed {
            4
        } else {
            0
        }
    }

    /// Pads with zeros until `(pos + extra) % align == 0`.
    pub fn align(&mut self, align: usize, extra: usize) {
        while !(self.buf.len() + extra).is_multiple_of(align) {
            self.buf.push(0);
        }
    }

    /// Writes a table; returns its position and the positions of each field in `fields` order.
    pub fn table(&mut self, fields: &[(u16, Field<'_>)]) -> (usize, Vec<usize>) {
        let max_id = fields.iter().map(|f| f.0).max().map_or(0, |m| m as usize + 1);
        self.align(4, 0);
        let vt = self.buf.len();
        let vt_len = 4 + 2 * max_id;
        self.buf.resize(vt + vt_len, 0);
        // Table start ≡ 4 (mod 8) so that 8-byte fields right after the soffset are aligned.
        self.align(8, 4);
        let tpos = self.buf.len();
        self.buf.extend_from_slice(&((tpos - vt) as i32).to_le_bytes());
        let mut order: Vec<usize> = (0..fields.len()).collect();
        order.sort_by_key(|&i| std::cmp::Reverse(fields[i].1.size_align().1));
        let mut positions = vec![0; fields.len()];
        for i in order {
            let (size, align) = fields[i].1.size_align();
            self.align(align, 0);
            let p = self.buf.len();
            match &fields[i].1 {
                Field::I64(v) => self.buf.extend_from_slice(&v.to_le_bytes()),
                Field::I32(v) => self.buf.extend_from_slice(&v.to_le_bytes()),
                Field::I16(v) => self.buf.extend_from_slice(&v.to_le_bytes()),
                Field::I8(v) => self.buf.push(*v as u8),
                Field::Struct(b, _) => self.buf.extend_from_slice(b),
                Field::Offset => self.buf.extend_from_slice(&[0; 4]),
            }
            debug_assert_eq!(self.buf.len() - p, size);
            positions[i] = p;
            let entry = vt + 4 + 2 * fields[i].0 as usize;
            self.buf[entry..entry + 2].copy_from_slice(&((p - tpos) as u16).to_le_bytes());
        }
        let inline_len = self.buf.len() - tpos;
        self.buf[vt..vt + 2].copy_from_slice(&(vt_len as u16).to_le_bytes());
        self.buf[vt + 2..vt + 4].copy_from_slice(&(inline_len as u16).to_le_bytes());
        (tpos, positions)
    }

    /// Starts a vector of `count` elements aligned to `elem_align`; returns its position. Append the
    /// elements to `buf` right after.
    pub fn vector_header(&mut self, count: usize, elem_align: usize) -> usize {
        self.align(elem_align.max(4), 4);
        let p = self.buf.len();
        self.buf.extend_from_slice(&(count as u32).to_le_bytes());
        p
    }

    /// Writes a string (NUL-terminated); returns its position.
    pub fn string(&mut self, s: &str) -> usize {
        let p = self.vector_header(s.len(), 4);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        p
    }

    /// Points the offset at `field_pos` to `target`.
    pub fn patch_offset(&mut self, field_pos: usize, target: usize) {
        let v = (target - field_pos) as u32;
        self.buf[field_pos..field_pos + 4].copy_from_slice(&v.to_le_bytes());
    }

    /// Sets the root table and the size prefix; returns the finished buffer.
    pub fn finish(mut self, root: usize) -> Vec<u8> {
        let base = self.base();
        self.patch_offset(base, root);
        self.align(4, 0);
        if self.size_prefixed {
            let n = (self.buf.len() - 4) as u32;
            self.buf[0..4].copy_from_slice(&n.to_le_bytes());
        }
        self.buf
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builder_and_reader_agree() {
        let mut b = Builder::new(true, b"TEST", 0);
        let (t, pos) = b.table(&[
            (0, Field::I64(-7)),
            (2, Field::I16(300)),
            (3, Field::Offset),
            (5, Field::I8(-2)),
        ]);
        let s = b.string("hello");
        b.patch_offset(pos[2], s);
        let buf = b.finish(t);
        let tab = Table::root(&buf, true, b"TEST").unwrap();
        assert_eq!(tab.i64(0, 0).unwrap(), -7);
        assert_eq!(tab.i32(1, 42).unwrap(), 42);
        assert_eq!(tab.i16(2, 0).unwrap(), 300);
        assert_eq!(tab.string(3).unwrap(), Some("hello"));
        assert_eq!(tab.i8(5, 0).unwrap(), -2);
        assert_eq!(tab.i8(9, 1).unwrap(), 1);
        assert!(Table::root(&buf, true, b"NOPE").is_err());
    }

    #[test]
    fn reader_never_panics_on_garbage() {
        for len in 0..64usize {
            let buf: Vec<u8> = (0..len).map(|i| (i * 37 + 11) as u8).collect();
            let _ = Table::root(&buf, true, b"EVTS").map(|t| (t.vector(0, 16), t.string(1), t.tables(2)));
            let _ = Table::root(&buf, false, b"IOHE").map(|t| t.i64(1, 0));
        }
    }
}
