//! The AEDAT 4 IOHeader flatbuffer and the stream descriptions in its infoNode XML.

use super::compression::Compression;
use super::flatbuffer::{Builder, Field, Table};

/// `#!AER-DAT4.0\r\n`.
pub const MAGIC: &[u8; 14] = b"#!AER-DAT4.0\r\n";

/// What a stream carries, from its `typeIdentifier`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StreamKind {
    Events,
    Frames,
    Imu,
    Triggers,
    Other,
}

impl StreamKind {
    pub fn from_identifier(s: &str) -> Self {
        match s {
            "EVTS" => Self::Events,
            "FRME" => Self::Frames,
            "IMUS" => Self::Imu,
            "TRIG" => Self::Triggers,
            _ => Self::Other,
        }
    }
}

/// One `<node name="<id>">` of `outInfo`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StreamDesc {
    pub id: i32,
    pub kind: StreamKind,
    pub identifier: String,
    pub size_x: Option<u16>,
    pub size_y: Option<u16>,
    pub source: String,
    pub original_module: String,
    /// polfuse extension: the polarizer layout of a PDAVIS stream (`polarizerMosaic`).
    pub mosaic: Option<String>,
    /// polfuse extension: significant bits of 16-bit frame samples (`frameBitDepth`).
    pub frame_bits: Option<u8>,
}

/// The decoded IOHeader.
#[derive(Debug, Clone)]
pub struct IoHeader {
    pub compression: Compression,
    /// Byte offset of the file data table, `None` for −1 (interrupted recording).
    pub data_table_pos: Option<u64>,
    pub streams: Vec<StreamDesc>,
}

/// Decodes the IOHeader flatbuffer (without the length prefix). Errors are plain messages.
pub fn decode(buf: &[u8]) -> Result<IoHeader, String> {
    let fb = |e: super::flatbuffer::FbError| format!("a valid IOHeader flatbuffer ({} at byte {})", e.what, e.offset);
    let t = Table::root(buf, false, b"IOHE").map_err(fb)?;
    let code = t.i32(0, 0).map_err(fb)?;
    let compression = Compression::from_code(code).ok_or_else(|| format!("a compression code 0..=4, found {code}"))?;
    let dtp = t.i64(1, -1).map_err(fb)?;
    let data_table_pos = if dtp < 0 { None } else { Some(dtp as u64) };
    let xml = t.string(2).map_err(fb)?.ok_or("an infoNode XML string")?;
    let streams = parse_info_node(xml)?;
    Ok(IoHeader {
        compression,
        data_table_pos,
        streams,
    })
}

fn attr<'a>(node: roxmltree::Node<'a, 'a>, key: &str) -> Option<&'a str> {
    node.children()
        .find(|n| n.has_tag_name("attr") && n.attribute("key") == Some(key))
        .and_then(|n| n.text())
}

/// Parses `<dv><node name="outInfo">` into stream descriptions.
pub fn parse_info_node(xml: &str) -> Result<Vec<StreamDesc>, String> {
    let doc = roxmltree::Document::parse(xml).map_err(|e| format!("well-formed infoNode XML ({e})"))?;
    let out_info = doc
        .descendants()
        .find(|n| n.has_tag_name("node") && n.attribute("name") == Some("outInfo"))
        .ok_or("an infoNode with a node named outInfo")?;
    let mut streams = Vec::new();
    for node in out_info.children().filter(|n| n.has_tag_name("node")) {
        let name = node.attribute("name").unwrap_or("");
        let id: i32 = name
            .parse()
            .map_err(|_| format!("a numeric stream id in outInfo, found '{name}'"))?;
        let identifier = attr(node, "typeIdentifier").unwrap_or("").to_string();
        let info = node
            .children()
            .find(|n| n.has_tag_name("node") && n.attribute("name") == Some("info"));
        let size = |k: &str| -> Result<Option<u16>, String> {
            match info.and_then(|i| attr(i, k)) {
                None => Ok(None),
                Some(v) => v
                    .trim()
                    .parse::<u16>()
                    .ok()
                    .filter(|&s| s > 0)
                    .map(Some)
                    .ok_or_else(|| format!("{k} of stream {id} as a positive integer, found '{v}'")),
            }
        };
        if streams.iter().any(|s: &StreamDesc| s.id == id) {
            return Err(format!("unique stream ids, found {id} twice"));
        }
        streams.push(StreamDesc {
            id,
            kind: StreamKind::from_identifier(&identifier),
            size_x: size("sizeX")?,
            size_y: size("sizeY")?,
            source: info.and_then(|i| attr(i, "source")).unwrap_or("").to_string(),
            original_module: attr(node, "originalModuleName").unwrap_or("").to_string(),
            mosaic: info.and_then(|i| attr(i, "polarizerMosaic")).map(str::to_string),
            frame_bits: info
                .and_then(|i| attr(i, "frameBitDepth"))
                .and_then(|v| v.trim().parse().ok())
                .filter(|b| (1..=16).contains(b)),
            identifier,
        });
    }
    if streams.is_empty() {
        return Err("at least one stream in outInfo".into());
    }
    Ok(streams)
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Builds the infoNode XML for an events stream (id 0) and a frames stream (id 1).
pub fn info_node_xml(
    width: u16,
    height: u16,
    compression: Compression,
    source: &str,
    module: &str,
    mosaic: Option<&str>,
    frame_bits: Option<u8>,
) -> String {
    let mut x =
        String::from("<dv version=\"2.0\">\n    <node name=\"outInfo\" path=\"/mainloop/Recorder/outInfo/\">\n");
    for (id, ident, out, desc) in [
        (0, "EVTS", "events", "Array of events (polarity ON/OFF)."),
        (1, "FRME", "frames", "Standard frame (8-bit image)."),
    ] {
        x += &format!("        <node name=\"{id}\" path=\"/mainloop/Recorder/outInfo/{id}/\">\n");
        for (k, v) in [
            ("compression", compression.name()),
            ("originalModuleName", module),
            ("originalOutputName", out),
            ("typeDescription", desc),
            ("typeIdentifier", ident),
        ] {
            x += &format!("            <attr key=\"{k}\" type=\"string\">{}</attr>\n", escape(v));
        }
        x += &format!("            <node name=\"info\" path=\"/mainloop/Recorder/outInfo/{id}/info/\">\n");
        x += &format!("                <attr key=\"sizeX\" type=\"int\">{width}</attr>\n");
        x += &format!("                <attr key=\"sizeY\" type=\"int\">{height}</attr>\n");
        x += &format!(
            "                <attr key=\"source\" type=\"string\">{}</attr>\n",
            escape(source)
        );
        if let Some(m) = mosaic {
            x += &format!(
                "                <attr key=\"polarizerMosaic\" type=\"string\">{}</attr>\n",
                escape(m)
            );
        }
        if let (1, Some(b)) = (id, frame_bits) {
            x += &format!("                <attr key=\"frameBitDepth\" type=\"int\">{b}</attr>\n");
        }
        x += "                <attr key=\"tsOffset\" type=\"long\">0</attr>\n            </node>\n        </node>\n";
    }
    x += "    </node>\n</dv>\n";
    x
}

/// Encodes the IOHeader; returns the bytes and the offset of the 8-byte dataTablePosition field in them.
pub fn encode(compression: Compression, data_table_pos: i64, xml: &str) -> (Vec<u8>, usize) {
    let mut b = Builder::new(false, b"IOHE", xml.len() + 64);
    let (t, pos) = b.table(&[
        (0, Field::I32(compression as i32)),
        (1, Field::I64(data_table_pos)),
        (2, Field::Offset),
    ]);
    let s = b.string(xml);
    b.patch_offset(pos[2], s);
    let buf = b.finish(t);
    (buf, pos[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_round_trip() {
        let xml = info_node_xml(
            346,
            260,
            Compression::Lz4,
            "test & <sim>",
            "polfuse",
            Some("90,45,135,0"),
            Some(10),
        );
        let (buf, field) = encode(Compression::Lz4, 12345, &xml);
        assert_eq!(i64::from_le_bytes(buf[field..field + 8].try_into().unwrap()), 12345);
        let h = decode(&buf).unwrap();
        assert_eq!(h.compression, Compression::Lz4);
        assert_eq!(h.data_table_pos, Some(12345));
        assert_eq!(h.streams.len(), 2);
        assert_eq!(h.streams[0].kind, StreamKind::Events);
        assert_eq!(h.streams[1].size_y, Some(260));
        assert_eq!(h.streams[0].source, "test & <sim>");
        assert_eq!(h.streams[0].mosaic.as_deref(), Some("90,45,135,0"));
        assert_eq!((h.streams[0].frame_bits, h.streams[1].frame_bits), (None, Some(10)));
    }
}
