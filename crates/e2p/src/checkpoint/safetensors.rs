//! The safetensors format (our shipped weight format): a u64 LE header length, a JSON header mapping
//! names to dtype, shape and byte offsets, then the raw little-endian data. F32 only here.

use super::{StateDict, WeightTensor};
use crate::error::{Error, Result};
use std::path::Path;

/// Reads safetensors bytes.
pub fn read(path: &Path, data: &[u8]) -> Result<StateDict> {
    let bad = |offset: u64, e: String| Error::Checkpoint {
        path: path.into(),
        offset,
        expected: e,
    };
    let n = data
        .get(..8)
        .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
        .ok_or_else(|| bad(0, "an 8-byte header length".into()))? as usize;
    let header = data
        .get(8..8 + n)
        .ok_or_else(|| bad(0, format!("a {n}-byte JSON header")))?;
    let json: serde_json::Value = serde_json::from_slice(header).map_err(|e| bad(8, format!("a JSON header: {e}")))?;
    let obj = json.as_object().ok_or_else(|| bad(8, "a JSON object header".into()))?;
    let body = &data[8 + n..];
    let mut items: Vec<(usize, String, WeightTensor)> = Vec::new();
    for (name, v) in obj {
        if name == "__metadata__" {
            continue;
        }
        let dtype = v["dtype"].as_str().unwrap_or("");
        if dtype != "F32" {
            return Err(bad(8, format!("F32 tensors, found {dtype} for {name}")));
        }
        let shape: Vec<usize> = v["shape"]
            .as_array()
            .map(|a| a.iter().filter_map(|x| x.as_u64().map(|u| u as usize)).collect())
            .ok_or_else(|| bad(8, format!("a shape for {name}")))?;
        let off = v["data_offsets"]
            .as_array()
            .filter(|a| a.len() == 2)
            .ok_or_else(|| bad(8, format!("data_offsets for {name}")))?;
        let (a, b) = (
            off[0].as_u64().unwrap_or(u64::MAX) as usize,
            off[1].as_u64().unwrap_or(0) as usize,
        );
        let numel: usize = shape.iter().product();
        if b < a || b - a != 4 * numel || b > body.len() {
            return Err(bad(
                8 + n as u64 + a as u64,
                format!("{} bytes for {name} {shape:?} inside the data", 4 * numel),
            ));
        }
        let data = body[a..b]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect();
        items.push((a, name.clone(), WeightTensor { shape, data }));
    }
    items.sort_by_key(|x| x.0);
    Ok(StateDict {
        tensors: items.into_iter().map(|(_, n, t)| (n, t)).collect(),
    })
}

/// Encodes a state dict as safetensors bytes (tensors in their order).
pub fn encode(sd: &StateDict) -> Vec<u8> {
    let mut header = serde_json::Map::new();
    let mut off = 0usize;
    for (name, t) in &sd.tensors {
        let end = off + 4 * t.data.len();
        header.insert(
            name.clone(),
            serde_json::json!({ "dtype": "F32", "shape": t.shape, "data_offsets": [off, end] }),
        );
        off = end;
    }
    header.insert(
        "__metadata__".into(),
        serde_json::json!({ "format": "pt", "writer": "polfuse" }),
    );
    let mut h = serde_json::to_vec(&serde_json::Value::Object(header)).expect("JSON of plain values");
    while !(8 + h.len()).is_multiple_of(8) {
        h.push(b' ');
    }
    let mut out = Vec::with_capacity(8 + h.len() + off);
    out.extend_from_slice(&(h.len() as u64).to_le_bytes());
    out.extend_from_slice(&h);
    for (_, t) in &sd.tensors {
        for v in &t.data {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}
