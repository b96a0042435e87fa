//! Shared HDF5 plumbing (hdf5-pure, pinned behind this module): opening, layout probing, attribute
//! access and error mapping.

use crate::error::{Error, Position, Result};
use crate::format::reader::{ReaderOptions, RecordingReader};
use crate::format::{e2pd, event_cnn};
use hdf5_pure::{AttrValue, File};
use std::collections::HashMap;
use std::path::Path;

pub(crate) fn h5err(path: &Path, object: &str, e: impl std::fmt::Display) -> Error {
    Error::Hdf5 {
        path: path.to_path_buf(),
        object: object.to_string(),
        message: e.to_string(),
    }
}

/// Opens from disk (streaming, bounded memory) or from bytes.
pub(crate) fn open_file(path: &Path, bytes: Option<Vec<u8>>) -> Result<File> {
    let r = match bytes {
        Some(b) => File::from_bytes(b),
        None => File::open_streaming(path),
    };
    r.map_err(|e| h5err(path, "file", e))
}

/// Opens an HDF5 recording, telling the E2PD layout (`/events` N×4) from event_cnn_minimal
/// (`/events/xs`, ...).
pub(crate) fn open_hdf5(
    path: &Path,
    bytes: Option<Vec<u8>>,
    options: &ReaderOptions,
) -> Result<Box<dyn RecordingReader>> {
    let size = bytes.as_ref().map(|b| b.len() as u64);
    let file = open_file(path, bytes)?;
    let size = size.unwrap_or_else(|| std::fs::metadata(path).map(|m| m.len()).unwrap_or(0));
    if file.dataset("events").is_ok() {
        return Ok(Box::new(e2pd::E2pdReader::from_file(path, file, size, options)?));
    }
    if file.dataset("events/xs").is_ok() {
        return Ok(Box::new(event_cnn::EventCnnReader::from_file(
            path, file, size, options,
        )?));
    }
    Err(Error::UnknownFormat {
        path: path.to_path_buf(),
        head: "HDF5 without /events (E2PD) or /events/xs (event_cnn_minimal)".into(),
    })
}

/// The sensor size from the root attribute `sensor_resolution`, stored (W, H) by E2PD (`width_first`)
/// and (H, W) by event_cnn_minimal; an explicit `ReaderOptions::geometry` wins.
pub(crate) fn sensor_resolution(
    path: &Path,
    attrs: &HashMap<String, AttrValue>,
    options: &ReaderOptions,
    width_first: bool,
) -> Result<crate::geometry::SensorGeometry> {
    if let Some(g) = options.geometry {
        return Ok(g);
    }
    let found = attr_ints(attrs, "sensor_resolution");
    let ok = |v: i64| (1..=u16::MAX as i64).contains(&v);
    match found.as_deref() {
        Some(&[a, b]) if ok(a) && ok(b) => {
            let (w, h) = if width_first { (a, b) } else { (b, a) };
            Ok(crate::geometry::SensorGeometry {
                width: w as u16,
                height: h as u16,
            })
        }
        other => Err(Error::corrupt(
            path,
            Position::Whole,
            if width_first {
                "attribute sensor_resolution = (W, H)"
            } else {
                "attribute sensor_resolution = (H, W)"
            },
            format!("{other:?}"),
        )),
    }
}

/// Integer values of an attribute (scalar or array, any integer or float type).
pub(crate) fn attr_ints(attrs: &HashMap<String, AttrValue>, key: &str) -> Option<Vec<i64>> {
    Some(match attrs.get(key)? {
        AttrValue::I8(v) => vec![*v as i64],
        AttrValue::I16(v) => vec![*v as i64],
        AttrValue::I32(v) => vec![*v as i64],
        AttrValue::I64(v) => vec![*v],
        AttrValue::U8(v) => vec![*v as i64],
        AttrValue::U16(v) => vec![*v as i64],
        AttrValue::U32(v) => vec![*v as i64],
        AttrValue::U64(v) => vec![*v as i64],
        AttrValue::I8Array(v) => v.iter().map(|&x| x as i64).collect(),
        AttrValue::I16Array(v) => v.iter().map(|&x| x as i64).collect(),
        AttrValue::I32Array(v) => v.iter().map(|&x| x as i64).collect(),
        AttrValue::I64Array(v) => v.clone(),
        AttrValue::U8Array(v) => v.iter().map(|&x| x as i64).collect(),
        AttrValue::U16Array(v) => v.iter().map(|&x| x as i64).collect(),
        AttrValue::U32Array(v) => v.iter().map(|&x| x as i64).collect(),
        AttrValue::U64Array(v) => v.iter().map(|&x| x as i64).collect(),
        AttrValue::F64(v) => vec![*v as i64],
        AttrValue::F64Array(v) => v.iter().map(|&x| x as i64).collect(),
        AttrValue::F32(v) => vec![*v as i64],
        _ => return None,
    })
}

/// A float attribute (scalar or first element).
pub(crate) fn attr_f64(attrs: &HashMap<String, AttrValue>, key: &str) -> Option<f64> {
    match attrs.get(key)? {
        AttrValue::F64(v) => Some(*v),
        AttrValue::F32(v) => Some(*v as f64),
        AttrValue::F64Array(v) => v.first().copied(),
        AttrValue::F32Array(v) => v.first().map(|&x| x as f64),
        _ => attr_ints(attrs, key).and_then(|v| v.first().map(|&x| x as f64)),
    }
}

/// A string attribute.
pub(crate) fn attr_string(attrs: &HashMap<String, AttrValue>, key: &str) -> Option<String> {
    match attrs.get(key)? {
        AttrValue::String(s)
        | AttrValue::AsciiString(s)
        | AttrValue::VarLenString(s)
        | AttrValue::VarLenAsciiString(s) => Some(s.clone()),
        AttrValue::StringArray(v) => v.first().cloned(),
        _ => None,
    }
}

/// Seconds (float) to the nearest µs.
pub(crate) fn seconds_to_us(path: &Path, object: &str, row: u64, s: f64) -> Result<i64> {
    let us = (s * 1e6).round();
    if !us.is_finite() || us.abs() > 9.0e18 {
        return Err(Error::corrupt(
            path,
            Position::Row(row),
            format!("a finite time in seconds in {object}"),
            s.to_string(),
        ));
    }
    Ok(us as i64)
}
