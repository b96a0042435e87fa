//! Just enough of the ZIP format for torch ≥ 1.6 checkpoints: the central directory and stored
//! (uncompressed) entries, bounds-checked.

use std::ops::Range;

/// A problem at a byte offset: (offset, what was expected).
pub type ZipError = (u64, String);

/// Name → byte range of every stored entry.
pub fn entries(data: &[u8]) -> Result<Vec<(String, Range<usize>)>, ZipError> {
    let u16_at = |p: usize| data.get(p..p + 2).map(|b| u16::from_le_bytes([b[0], b[1]]) as usize);
    let u32_at = |p: usize| {
        data.get(p..p + 4)
            .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize)
    };
    let search_from = data.len().saturating_sub(22 + 65_535);
    let eocd = (search_from..data.len().saturating_sub(21))
        .rev()
        .find(|&p| u32_at(p) == Some(0x0605_4b50))
        .ok_or((data.len() as u64, "a ZIP end-of-central-directory record".to_string()))?;
    let n = u16_at(eocd + 10).ok_or((eocd as u64, "an entry count".to_string()))?;
    let mut p = u32_at(eocd + 16).ok_or((eocd as u64, "a central directory offset".to_string()))?;
    if p == 0xFFFF_FFFF {
        return Err((
            eocd as u64,
            "a ZIP without 64-bit extensions (files under 4 GiB)".into(),
        ));
    }
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let bad = |what: &str| (p as u64, what.to_string());
        if u32_at(p) != Some(0x0201_4b50) {
            return Err(bad("a central directory entry"));
        }
        let method = u16_at(p + 10).ok_or(bad("a compression method"))?;
        let size = u32_at(p + 20).ok_or(bad("a compressed size"))?;
        let (nl, el, cl) = (
            u16_at(p + 28).ok_or(bad("a name length"))?,
            u16_at(p + 30).ok_or(bad("an extra length"))?,
            u16_at(p + 32).ok_or(bad("a comment length"))?,
        );
        let local = u32_at(p + 42).ok_or(bad("a local header offset"))?;
        let name = data.get(p + 46..p + 46 + nl).ok_or(bad("an entry name"))?;
        let name = String::from_utf8_lossy(name).into_owned();
        if method != 0 {
            return Err(bad(&format!(
                "stored (uncompressed) entries as torch writes them, found method {method} for {name}"
            )));
        }
        if u32_at(local) != Some(0x0403_4b50) {
            return Err((local as u64, format!("the local header of {name}")));
        }
        let (lnl, lel) = (
            u16_at(local + 26).ok_or((local as u64, "a name length".to_string()))?,
            u16_at(local + 28).ok_or((local as u64, "an extra length".to_string()))?,
        );
        let start = local + 30 + lnl + lel;
        if start + size > data.len() {
            return Err((start as u64, format!("{size} bytes of {name} inside the file")));
        }
        out.push((name, start..start + size));
        p += 46 + nl + el + cl;
    }
    Ok(out)
}
