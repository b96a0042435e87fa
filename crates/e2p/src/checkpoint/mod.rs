//! Loading network weights: upstream torch checkpoints in the zip format (torch ≥ 1.6, pickle with opaque
//! ConfigParser/PosixPath objects, optional `module.`/`_orig_mod.` prefixes, `{'state_dict': ...}` or a
//! bare state dict), the legacy pre-1.6 stream format (`firenet_1000.pth.tar`), and safetensors, our
//! shipped format. See `e2p.md` §4. Only float32 tensors are needed by the networks; other storages
//! (optimizer step counters, ...) are skipped.

pub mod pickle;
pub mod safetensors;
mod zip;

use crate::error::{Error, Result};
use pickle::Value;
use std::collections::HashMap;
use std::path::Path;

/// A float32 tensor of a weights file, row-major, of any rank (the engine computes on
/// [`crate::engine::Tensor`]).
#[derive(Debug, Clone, PartialEq)]
pub struct WeightTensor {
    /// Dimensions, outermost first.
    pub shape: Vec<usize>,
    /// The values, row-major.
    pub data: Vec<f32>,
}

impl WeightTensor {
    /// Number of elements (the product of the shape).
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }
}

/// Named tensors in file order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StateDict {
    /// (name, tensor) pairs.
    pub tensors: Vec<(String, WeightTensor)>,
}

impl StateDict {
    /// The tensor called `key`.
    pub fn get(&self, key: &str) -> Option<&WeightTensor> {
        self.tensors.iter().find(|(k, _)| k == key).map(|(_, t)| t)
    }

    /// The tensor called `key`, checking its shape: a clear error names the key and both shapes.
    pub fn expect(&self, key: &str, shape: &[usize]) -> Result<&WeightTensor> {
        let t = self.get(key).ok_or_else(|| Error::MissingTensor {
            key: key.into(),
            expected: shape.to_vec(),
        })?;
        if t.shape != shape {
            return Err(Error::ShapeMismatch {
                key: key.into(),
                expected: shape.to_vec(),
                found: t.shape.clone(),
            });
        }
        Ok(t)
    }

    /// Total number of parameters.
    pub fn parameters(&self) -> usize {
        self.tensors.iter().map(|(_, t)| t.numel()).sum()
    }
}

fn ck(path: &Path, offset: u64, expected: impl Into<String>) -> Error {
    Error::Checkpoint {
        path: path.into(),
        offset,
        expected: expected.into(),
    }
}

/// Loads a checkpoint of any supported kind.
pub fn load(path: &Path) -> Result<StateDict> {
    let data = std::fs::read(path).map_err(|e| Error::Io {
        path: path.into(),
        op: "read",
        error: e,
    })?;
    load_bytes(path, &data)
}

/// Loads checkpoint bytes; `path` names them in errors.
pub fn load_bytes(path: &Path, data: &[u8]) -> Result<StateDict> {
    if data.starts_with(b"PK\x03\x04") {
        return load_zip(path, data);
    }
    if data.len() >= 9 && data[8] == b'{' {
        return safetensors::read(path, data);
    }
    if data.first() == Some(&0x80) {
        return load_legacy(path, data);
    }
    Err(ck(
        path,
        0,
        "a torch zip checkpoint, a legacy torch checkpoint or a safetensors file",
    ))
}

fn load_zip(path: &Path, data: &[u8]) -> Result<StateDict> {
    let entries = zip::entries(data).map_err(|(o, e)| ck(path, o, e))?;
    let (pkl_name, pkl) = entries
        .iter()
        .find(|(n, _)| n.ends_with("/data.pkl") || n == "data.pkl")
        .ok_or_else(|| ck(path, 0, "a data.pkl entry"))?;
    let prefix = &pkl_name[..pkl_name.len() - "data.pkl".len()];
    let index: HashMap<&str, &std::ops::Range<usize>> = entries.iter().map(|(n, r)| (n.as_str(), r)).collect();
    let (root, _) = pickle::load(&data[pkl.clone()], 0).map_err(|(o, e)| ck(path, pkl.start as u64 + o, e))?;
    let storage = |key: &str| -> Option<&[u8]> {
        index
            .get(format!("{prefix}data/{key}").as_str())
            .map(|r| &data[(*r).clone()])
    };
    collect(path, &root, &storage)
}

fn load_legacy(path: &Path, data: &[u8]) -> Result<StateDict> {
    let mut pos = 0;
    for what in [
        "the magic number pickle",
        "the protocol version pickle",
        "the sys_info pickle",
    ] {
        let (_, p) = pickle::load(data, pos).map_err(|(o, e)| ck(path, o, format!("{what}: {e}")))?;
        pos = p;
    }
    let (root, p) = pickle::load(data, pos).map_err(|(o, e)| ck(path, o, e))?;
    let (keys, mut p) = pickle::load(data, p).map_err(|(o, e)| ck(path, o, format!("the storage key list: {e}")))?;
    let Value::List(keys) = keys else {
        return Err(ck(path, p as u64, "a list of storage keys"));
    };
    // Storage element sizes come from the tensors' persistent ids.
    let mut sizes: HashMap<String, usize> = HashMap::new();
    fn walk(v: &Value, out: &mut HashMap<String, usize>) {
        match v {
            Value::Storage { dtype, key, .. } => {
                out.insert(key.clone(), elem_size(dtype));
            }
            Value::Tensor { storage, .. } => walk(storage, out),
            Value::Dict(d) => d.iter().for_each(|(k, v)| {
                walk(k, out);
                walk(v, out)
            }),
            Value::List(l) | Value::Tuple(l) => l.iter().for_each(|x| walk(x, out)),
            _ => {}
        }
    }
    walk(&root, &mut sizes);
    let mut blobs: HashMap<String, std::ops::Range<usize>> = HashMap::new();
    for k in keys {
        let key = match k {
            Value::Str(s) => s,
            Value::Int(i) => i.to_string(),
            _ => return Err(ck(path, p as u64, "string storage keys")),
        };
        let n = data
            .get(p..p + 8)
            .map(|b| i64::from_le_bytes(b.try_into().expect("8 bytes")))
            .ok_or_else(|| ck(path, p as u64, format!("the element count of storage {key}")))?;
        let size = sizes.get(&key).copied().unwrap_or(4);
        let bytes = usize::try_from(n)
            .ok()
            .and_then(|n| n.checked_mul(size))
            .ok_or_else(|| ck(path, p as u64, "a non-negative element count"))?;
        let start = p + 8;
        if start + bytes > data.len() {
            return Err(ck(path, start as u64, format!("{bytes} bytes of storage {key}")));
        }
        blobs.insert(key, start..start + bytes);
        p = start + bytes;
    }
    let storage = |key: &str| -> Option<&[u8]> { blobs.get(key).map(|r| &data[r.clone()]) };
    collect(path, &root, &storage)
}

/// IEEE 754 half precision to single.
fn half_to_f32(h: u16) -> f32 {
    let sign = ((h >> 15) as u32) << 31;
    let exp = ((h >> 10) & 0x1f) as u32;
    let frac = (h & 0x3ff) as u32;
    let bits = match (exp, frac) {
        (0, 0) => sign,
        // Subnormal: frac · 2^-24.
        (0, f) => {
            let v = f as f32 * (-24f32).exp2();
            return if sign != 0 { -v } else { v };
        }
        (31, 0) => sign | 0x7f80_0000,
        (31, f) => sign | 0x7fc0_0000 | (f << 13),
        (e, f) => sign | ((e + 112) << 23) | (f << 13),
    };
    f32::from_bits(bits)
}

fn elem_size(dtype: &str) -> usize {
    match dtype {
        "DoubleStorage" | "LongStorage" => 8,
        "HalfStorage" | "ShortStorage" | "BFloat16Storage" => 2,
        "CharStorage" | "ByteStorage" | "BoolStorage" => 1,
        _ => 4,
    }
}

/// Finds the state dict (`state_dict` entry or the root) and materialises its float tensors.
fn collect<'a>(path: &Path, root: &Value, storage: &dyn Fn(&str) -> Option<&'a [u8]>) -> Result<StateDict> {
    let sd = root.get("state_dict").unwrap_or(root);
    let Value::Dict(items) = sd else {
        return Err(ck(path, 0, "a state dict (a dict of tensors)"));
    };
    let mut out = StateDict::default();
    for (k, v) in items {
        let (
            Value::Str(name),
            Value::Tensor {
                storage: st,
                offset,
                size,
                stride,
            },
        ) = (k, v)
        else {
            continue;
        };
        let Value::Storage { dtype, key, numel } = st.as_ref() else {
            continue;
        };
        // Floating-point tensors become float32; integer ones (step counters, masks) are not weights.
        let decode: fn(&[u8]) -> f32 = match dtype.as_str() {
            "FloatStorage" => |b| f32::from_le_bytes(b.try_into().expect("4 bytes")),
            "DoubleStorage" => |b| f64::from_le_bytes(b.try_into().expect("8 bytes")) as f32,
            "HalfStorage" => |b| half_to_f32(u16::from_le_bytes(b.try_into().expect("2 bytes"))),
            "BFloat16Storage" => |b| f32::from_bits((u16::from_le_bytes(b.try_into().expect("2 bytes")) as u32) << 16),
            _ => continue,
        };
        let width = elem_size(dtype);
        let bytes = storage(key).ok_or_else(|| ck(path, 0, format!("the storage '{key}' of tensor '{name}'")))?;
        if numel.checked_mul(width).is_none_or(|b| bytes.len() < b) {
            return Err(ck(
                path,
                0,
                format!(
                    "{numel} elements of {width} bytes in storage '{key}' of '{name}', found {} bytes",
                    bytes.len()
                ),
            ));
        }
        // A tensor has no more elements than its storage (checked before anything is allocated for it).
        let n = size
            .iter()
            .try_fold(1usize, |a, &d| a.checked_mul(d))
            .filter(|&n| n <= *numel)
            .ok_or_else(|| {
                ck(
                    path,
                    0,
                    format!("tensor '{name}' of shape {size:?}: at most the {numel} elements of its storage"),
                )
            })?;
        let mut data = Vec::with_capacity(n);
        // Materialise with the stride (checkpoints are contiguous, but views are legal).
        let mut idx = vec![0usize; size.len()];
        for _ in 0..n {
            let lin = idx
                .iter()
                .zip(stride)
                .try_fold(*offset, |a, (i, s)| a.checked_add(i.checked_mul(*s)?));
            let at = lin.and_then(|l| l.checked_mul(width));
            let b = at
                .and_then(|a| bytes.get(a..a.checked_add(width)?))
                .ok_or_else(|| ck(path, 0, format!("element {lin:?} of storage '{key}' for '{name}'")))?;
            data.push(decode(b));
            for d in (0..idx.len()).rev() {
                idx[d] += 1;
                if idx[d] < size[d] {
                    break;
                }
                idx[d] = 0;
            }
        }
        let name = name.strip_prefix("module.").unwrap_or(name);
        let name = name.strip_prefix("_orig_mod.").unwrap_or(name);
        out.tensors.push((
            name.to_string(),
            WeightTensor {
                shape: size.clone(),
                data,
            },
        ));
    }
    if out.tensors.is_empty() {
        return Err(ck(path, 0, "at least one floating-point tensor in the state dict"));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    #[test]
    fn half_precision_values_convert_exactly() {
        for (h, want) in [
            (0x3c00u16, 1.0f32),
            (0xc000, -2.0),
            (0x7bff, 65504.0),
            (0x0001, (-24f32).exp2()),
            (0x8001, -(-24f32).exp2()),
            (0x3555, 0.333_251_95),
            (0x0000, 0.0),
            (0x7c00, f32::INFINITY),
            (0xfc00, f32::NEG_INFINITY),
        ] {
            assert_eq!(super::half_to_f32(h), want, "{h:#06x}");
        }
        assert!(super::half_to_f32(0x7e00).is_nan());
    }
}
