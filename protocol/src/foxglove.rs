//! Camera frames in the Foxglove schemas (Protobuf), so that recordings open in Foxglove and
//! Rerun (whose MCAP importer turns `foxglove.CompressedImage` into an `EncodedImage` and
//! `foxglove.RawImage` into an `Image`). [`CameraImage`] ↔ Foxglove, both ways, and the
//! schemas as the `FileDescriptorSet` an MCAP channel of encoding `protobuf` carries.
//!
//! The schemas (github.com/foxglove/foxglove-sdk, `schemas/proto/foxglove`, MIT):
//!
//! ```text
//! message CompressedImage { google.protobuf.Timestamp timestamp = 1; string frame_id = 4;
//!                           bytes data = 2; string format = 3; }          // jpeg, png, webp
//! message RawImage { google.protobuf.Timestamp timestamp = 1; string frame_id = 7;
//!                    fixed32 width = 2; fixed32 height = 3; string encoding = 4;
//!                    fixed32 step = 5; bytes data = 6; }       // rgb8, mono16 (little endian)
//! ```
//!
//! The mapping: `stamp_ns` ↔ `timestamp` (the cell clock), `camera` ↔ `frame_id`, JPEG/PNG ↔
//! `CompressedImage` (the size read back from the JPEG or PNG header, which the schema does
//! not carry), [`ImageEncoding::Rgb8`] ↔ `RawImage` `rgb8`, [`ImageEncoding::Mono16`] ↔
//! `RawImage` `mono16` (or `16UC1`). A few lines of Protobuf wire format are written here
//! rather than pulling in a Protobuf code generator for two messages.

use crate::{CameraImage, ImageEncoding, Message};

/// The schema name of a compressed image.
pub const COMPRESSED_IMAGE: &str = "foxglove.CompressedImage";
/// The schema name of a raw image.
pub const RAW_IMAGE: &str = "foxglove.RawImage";
/// The MCAP schema and message encoding of Protobuf.
pub const ENCODING: &str = "protobuf";

/// A Foxglove message that is not a camera frame veer can use.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FoxgloveError {
    /// Not Protobuf, or cut short.
    #[error("{schema}: malformed Protobuf at byte {at}: {reason}")]
    Malformed {
        /// Schema name.
        schema: String,
        /// Byte offset.
        at: usize,
        /// What is wrong.
        reason: &'static str,
    },
    /// A schema veer does not read.
    #[error("schema {0:?}: veer reads {COMPRESSED_IMAGE} and {RAW_IMAGE}")]
    Schema(String),
    /// A format or encoding veer does not read.
    #[error("{schema}: {what} {value:?}, veer reads {expected}")]
    Format {
        /// Schema name.
        schema: &'static str,
        /// `format` or `encoding`.
        what: &'static str,
        /// The value found.
        value: String,
        /// What is read.
        expected: &'static str,
    },
    /// A compressed image whose size cannot be read from its header.
    #[error("{COMPRESSED_IMAGE}: {0}")]
    Header(&'static str),
    /// The image does not make a valid [`CameraImage`].
    #[error("{schema}: {problem}")]
    Invalid {
        /// Schema name.
        schema: &'static str,
        /// Why.
        problem: String,
    },
}

/// The schema a frame is written in.
pub fn schema_of(encoding: ImageEncoding) -> &'static str {
    match encoding {
        ImageEncoding::Jpeg | ImageEncoding::Png => COMPRESSED_IMAGE,
        ImageEncoding::Rgb8 | ImageEncoding::Mono16 => RAW_IMAGE,
    }
}

/// A frame as its Foxglove schema's name and Protobuf bytes.
pub fn encode_image(img: &CameraImage) -> (&'static str, Vec<u8>) {
    let mut w = Writer::default();
    w.message(1, &timestamp(img.stamp_ns));
    match img.encoding {
        ImageEncoding::Jpeg | ImageEncoding::Png => {
            w.bytes(2, &img.data);
            w.bytes(3, if img.encoding == ImageEncoding::Jpeg { b"jpeg" } else { b"png" });
            w.bytes(4, img.camera.as_bytes());
            (COMPRESSED_IMAGE, w.0)
        }
        ImageEncoding::Rgb8 | ImageEncoding::Mono16 => {
            let (name, px_bytes): (&[u8], u32) =
                if img.encoding == ImageEncoding::Rgb8 { (b"rgb8", 3) } else { (b"mono16", 2) };
            w.fixed32(2, img.width_px);
            w.fixed32(3, img.height_px);
            w.bytes(4, name);
            w.fixed32(5, img.width_px * px_bytes);
            w.bytes(6, &img.data);
            w.bytes(7, img.camera.as_bytes());
            (RAW_IMAGE, w.0)
        }
    }
}

/// A Foxglove frame of `schema` back as a validated [`CameraImage`] (unknown fields skipped,
/// as Protobuf wants; rows padded beyond `step` repacked).
pub fn decode_image(schema: &str, bytes: &[u8]) -> Result<CameraImage, FoxgloveError> {
    let schema: &'static str = match schema {
        COMPRESSED_IMAGE => COMPRESSED_IMAGE,
        RAW_IMAGE => RAW_IMAGE,
        other => return Err(FoxgloveError::Schema(other.to_string())),
    };
    let (mut stamp_ns, mut camera, mut data, mut text) = (0u64, String::new(), Vec::new(), String::new());
    let (mut width, mut height, mut step) = (0u32, 0u32, 0u32);
    let raw = schema == RAW_IMAGE;
    for field in Reader::new(schema, bytes) {
        let (number, value) = field?;
        let string =
            |v: &Value| match v {
                Value::Bytes(b, at) => std::str::from_utf8(b).map(str::to_string).map_err(|_| {
                    FoxgloveError::Malformed { schema: schema.into(), at: *at, reason: "a string that is not UTF-8" }
                }),
                _ => Err(wire_type(schema)),
            };
        match (raw, number, &value) {
            (_, 1, Value::Bytes(b, _)) => stamp_ns = read_timestamp(schema, b)?,
            (false, 2, Value::Bytes(b, _)) | (true, 6, Value::Bytes(b, _)) => data = b.to_vec(),
            (false, 3, _) | (true, 4, _) => text = string(&value)?,
            (false, 4, _) | (true, 7, _) => camera = string(&value)?,
            (true, 2, Value::Fixed32(v)) => width = *v,
            (true, 3, Value::Fixed32(v)) => height = *v,
            (true, 5, Value::Fixed32(v)) => step = *v,
            (false, 1..=4, _) | (true, 1..=7, _) => return Err(wire_type(schema)),
            _ => {}
        }
    }
    let (encoding, size) = if raw {
        let (encoding, px_bytes) = match text.as_str() {
            "rgb8" => (ImageEncoding::Rgb8, 3),
            "mono16" | "16UC1" => (ImageEncoding::Mono16, 2),
            _ => {
                return Err(FoxgloveError::Format {
                    schema,
                    what: "encoding",
                    value: text,
                    expected: "rgb8, mono16, 16UC1",
                });
            }
        };
        let row = width as usize * px_bytes;
        if step as usize > row && data.len() == step as usize * height as usize {
            data = data.chunks(step as usize).flat_map(|r| r[..row].to_vec()).collect();
        }
        (encoding, [width, height])
    } else {
        match text.as_str() {
            "jpeg" | "jpg" => (ImageEncoding::Jpeg, jpeg_size(&data)?),
            "png" => (ImageEncoding::Png, png_size(&data)?),
            _ => return Err(FoxgloveError::Format { schema, what: "format", value: text, expected: "jpeg, png" }),
        }
    };
    let img = CameraImage::new(stamp_ns, &camera, encoding, size, data);
    img.validate().map_err(|e| FoxgloveError::Invalid { schema, problem: format!("{}: {}", e.field, e.problem) })?;
    Ok(img)
}

fn wire_type(schema: &str) -> FoxgloveError {
    FoxgloveError::Malformed { schema: schema.into(), at: 0, reason: "a field of the wrong wire type" }
}

/// The `FileDescriptorSet` of `schema` (with `google/protobuf/timestamp.proto`), `None` for a
/// schema veer does not write.
pub fn descriptor_set(schema: &str) -> Option<Vec<u8>> {
    const OPTIONAL: u64 = 1;
    const INT64: u64 = 3;
    const INT32: u64 = 5;
    const FIXED32: u64 = 7;
    const STRING: u64 = 9;
    const MESSAGE: u64 = 11;
    const BYTES: u64 = 12;
    let fields: &[(&str, u64, u64)] = match schema {
        COMPRESSED_IMAGE => {
            &[("timestamp", 1, MESSAGE), ("frame_id", 4, STRING), ("data", 2, BYTES), ("format", 3, STRING)]
        }
        RAW_IMAGE => &[
            ("timestamp", 1, MESSAGE),
            ("frame_id", 7, STRING),
            ("width", 2, FIXED32),
            ("height", 3, FIXED32),
            ("encoding", 4, STRING),
            ("step", 5, FIXED32),
            ("data", 6, BYTES),
        ],
        _ => return None,
    };
    let field = |name: &str, number: u64, ty: u64| {
        let mut f = Writer::default();
        f.bytes(1, name.as_bytes());
        f.varint_field(3, number);
        f.varint_field(4, OPTIONAL);
        f.varint_field(5, ty);
        if ty == MESSAGE {
            f.bytes(6, b".google.protobuf.Timestamp");
        }
        f.bytes(10, name.as_bytes());
        f
    };
    let file = |name: &str, package: &str, deps: &[&str], message: &str, fields: &[Writer]| {
        let mut m = Writer::default();
        m.bytes(1, message.as_bytes());
        for f in fields {
            m.message(2, f);
        }
        let mut file = Writer::default();
        file.bytes(1, name.as_bytes());
        file.bytes(2, package.as_bytes());
        for d in deps {
            file.bytes(3, d.as_bytes());
        }
        file.message(4, &m);
        file.bytes(12, b"proto3");
        file
    };
    let timestamp = file(
        "google/protobuf/timestamp.proto",
        "google.protobuf",
        &[],
        "Timestamp",
        &[field("seconds", 1, INT64), field("nanos", 2, INT32)],
    );
    let short = schema.trim_start_matches("foxglove.");
    let image = file(
        &format!("foxglove/{short}.proto"),
        "foxglove",
        &["google/protobuf/timestamp.proto"],
        short,
        &fields.iter().map(|&(n, k, t)| field(n, k, t)).collect::<Vec<_>>(),
    );
    let mut set = Writer::default();
    set.message(1, &timestamp);
    set.message(1, &image);
    Some(set.0)
}

fn timestamp(ns: u64) -> Writer {
    let mut t = Writer::default();
    t.varint_field(1, ns / 1_000_000_000);
    t.varint_field(2, ns % 1_000_000_000);
    t
}

fn read_timestamp(schema: &str, b: &[u8]) -> Result<u64, FoxgloveError> {
    let (mut s, mut n) = (0u64, 0u64);
    for field in Reader::new(schema, b) {
        match field? {
            (1, Value::Varint(v)) => s = v,
            (2, Value::Varint(v)) => n = v,
            _ => {}
        }
    }
    // Negative seconds (int64 as a ten-byte varint) or nanos out of range: not a cell time.
    if s > u64::MAX / 1_000_000_000 - 1 || n >= 1_000_000_000 {
        return Err(FoxgloveError::Invalid {
            schema: if schema == RAW_IMAGE { RAW_IMAGE } else { COMPRESSED_IMAGE },
            problem: format!("timestamp {s} s {n} ns is not a time since the start"),
        });
    }
    Ok(s * 1_000_000_000 + n)
}

/// Width and height of a PNG (its IHDR chunk).
fn png_size(data: &[u8]) -> Result<[u32; 2], FoxgloveError> {
    if data.len() < 24 || &data[..8] != b"\x89PNG\r\n\x1a\n" || &data[12..16] != b"IHDR" {
        return Err(FoxgloveError::Header("format png, but the data does not start with a PNG header"));
    }
    let be = |i: usize| u32::from_be_bytes([data[i], data[i + 1], data[i + 2], data[i + 3]]);
    Ok([be(16), be(20)])
}

/// Width and height of a JPEG (its first start-of-frame segment).
fn jpeg_size(data: &[u8]) -> Result<[u32; 2], FoxgloveError> {
    if data.len() < 4 || data[..2] != [0xFF, 0xD8] {
        return Err(FoxgloveError::Header("format jpeg, but the data does not start with a JPEG marker"));
    }
    let mut i = 2;
    while i + 4 <= data.len() {
        if data[i] != 0xFF {
            return Err(FoxgloveError::Header("a JPEG segment that does not start with a marker"));
        }
        let marker = data[i + 1];
        if marker == 0xFF {
            i += 1; // fill byte
            continue;
        }
        let len = u16::from_be_bytes([data[i + 2], data[i + 3]]) as usize;
        let sof = (0xC0..=0xCF).contains(&marker) && !matches!(marker, 0xC4 | 0xC8 | 0xCC);
        if sof && i + 9 <= data.len() {
            let h = u16::from_be_bytes([data[i + 5], data[i + 6]]) as u32;
            let w = u16::from_be_bytes([data[i + 7], data[i + 8]]) as u32;
            return Ok([w, h]);
        }
        if marker == 0xDA || len < 2 {
            break;
        }
        i += 2 + len;
    }
    Err(FoxgloveError::Header("a JPEG without a start-of-frame segment before its data"))
}

/// Protobuf wire format, writing.
#[derive(Debug, Default)]
struct Writer(Vec<u8>);

impl Writer {
    fn varint(&mut self, mut v: u64) {
        while v >= 0x80 {
            self.0.push(v as u8 | 0x80);
            v >>= 7;
        }
        self.0.push(v as u8);
    }

    fn key(&mut self, number: u32, wire: u8) {
        self.varint(u64::from(number) << 3 | u64::from(wire));
    }

    /// A varint field (omitted at its default, 0, as proto3 does).
    fn varint_field(&mut self, number: u32, v: u64) {
        if v != 0 {
            self.key(number, 0);
            self.varint(v);
        }
    }

    fn fixed32(&mut self, number: u32, v: u32) {
        self.key(number, 5);
        self.0.extend_from_slice(&v.to_le_bytes());
    }

    fn bytes(&mut self, number: u32, b: &[u8]) {
        self.key(number, 2);
        self.varint(b.len() as u64);
        self.0.extend_from_slice(b);
    }

    fn message(&mut self, number: u32, m: &Writer) {
        self.bytes(number, &m.0);
    }
}

/// A field's value.
enum Value<'a> {
    Varint(u64),
    Fixed32(u32),
    Fixed64,
    /// Bytes and where they start.
    Bytes(&'a [u8], usize),
}

/// Protobuf wire format, reading: the fields in order.
struct Reader<'a> {
    schema: &'a str,
    b: &'a [u8],
    at: usize,
    failed: bool,
}

impl<'a> Reader<'a> {
    fn new(schema: &'a str, b: &'a [u8]) -> Self {
        Self { schema, b, at: 0, failed: false }
    }

    fn err(&mut self, reason: &'static str) -> FoxgloveError {
        self.failed = true;
        FoxgloveError::Malformed { schema: self.schema.into(), at: self.at, reason }
    }

    fn varint(&mut self) -> Result<u64, FoxgloveError> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let Some(&byte) = self.b.get(self.at) else { return Err(self.err("cut short inside a varint")) };
            self.at += 1;
            v |= u64::from(byte & 0x7F) << shift;
            if byte < 0x80 {
                return Ok(v);
            }
        }
        Err(self.err("a varint longer than ten bytes"))
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], FoxgloveError> {
        match self.at.checked_add(n).filter(|&end| end <= self.b.len()) {
            Some(end) => {
                let s = &self.b[self.at..end];
                self.at = end;
                Ok(s)
            }
            None => Err(self.err("cut short inside a field")),
        }
    }

    fn field(&mut self) -> Result<(u32, Value<'a>), FoxgloveError> {
        let key = self.varint()?;
        let number = u32::try_from(key >> 3).map_err(|_| self.err("a field number out of range"))?;
        if number == 0 {
            return Err(self.err("field number 0"));
        }
        let value = match key & 7 {
            0 => Value::Varint(self.varint()?),
            1 => {
                self.take(8)?;
                Value::Fixed64
            }
            2 => {
                let n = self.varint()?;
                let n = usize::try_from(n).map_err(|_| self.err("a length out of range"))?;
                let at = self.at;
                Value::Bytes(self.take(n)?, at)
            }
            5 => {
                let b = self.take(4)?;
                Value::Fixed32(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            }
            _ => return Err(self.err("an unknown wire type (groups are not read)")),
        };
        Ok((number, value))
    }
}

impl<'a> Iterator for Reader<'a> {
    type Item = Result<(u32, Value<'a>), FoxgloveError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed || self.at >= self.b.len() {
            return None;
        }
        Some(self.field())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png_1x2() -> Vec<u8> {
        // Signature, IHDR length and type, width 1, height 2 (the rest does not matter here).
        let mut b = b"\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR".to_vec();
        b.extend_from_slice(&1u32.to_be_bytes());
        b.extend_from_slice(&2u32.to_be_bytes());
        b.extend_from_slice(&[16, 0, 0, 0, 0]);
        b
    }

    #[test]
    fn every_encoding_round_trips() {
        let jpeg = vec![0xFF, 0xD8, 0xFF, 0xC0, 0, 11, 8, 0, 3, 0, 4, 1, 1, 0x11, 0, 0xFF, 0xD9];
        for img in [
            CameraImage::new(1_500_000_007, "table", ImageEncoding::Jpeg, [4, 3], jpeg),
            CameraImage::new(2, "kinect", ImageEncoding::Png, [1, 2], png_1x2()),
            CameraImage::new(3_000_000_000, "c", ImageEncoding::Rgb8, [2, 1], vec![1, 2, 3, 4, 5, 6]),
            CameraImage::new(0, "", ImageEncoding::Mono16, [1, 2], vec![0, 1, 0xFF, 0xFF]),
        ] {
            let (schema, bytes) = encode_image(&img);
            assert_eq!(schema, schema_of(img.encoding));
            assert_eq!(decode_image(schema, &bytes).unwrap(), img);
        }
    }

    #[test]
    fn compressed_image_bytes_are_protobuf() {
        // Field 1 (timestamp: seconds 1, nanos 5), 2 (data), 3 (format), 4 (frame_id).
        let img = CameraImage::new(1_000_000_005, "c", ImageEncoding::Png, [1, 2], png_1x2());
        let (_, b) = encode_image(&img);
        assert_eq!(&b[..6], &[0x0A, 4, 0x08, 1, 0x10, 5]);
        assert_eq!(&b[6..8], &[0x12, 29]);
        assert_eq!(&b[37..], b"\x1a\x03png\x22\x01c");
    }

    #[test]
    fn padded_rows_and_unknown_fields_are_read() {
        let mut w = Writer::default();
        w.fixed32(2, 1);
        w.fixed32(3, 2);
        w.bytes(4, b"rgb8");
        w.fixed32(5, 4);
        w.bytes(6, &[1, 2, 3, 0, 4, 5, 6, 0]);
        w.varint_field(99, 7);
        let img = decode_image(RAW_IMAGE, &w.0).unwrap();
        assert_eq!(img.data, [1, 2, 3, 4, 5, 6]);
    }

    #[test]
    fn bad_frames_are_refused_with_the_reason() {
        let img = CameraImage::new(1, "c", ImageEncoding::Rgb8, [2, 1], vec![1, 2, 3, 4, 5, 6]);
        let (schema, bytes) = encode_image(&img);
        let cut = decode_image(schema, &bytes[..bytes.len() - 2]).unwrap_err().to_string();
        assert!(cut.contains("cut short"), "{cut}");
        let other = decode_image("foxglove.PointCloud", &bytes).unwrap_err().to_string();
        assert!(other.contains("\"foxglove.PointCloud\""), "{other}");
        let mut w = Writer::default();
        w.bytes(3, b"webp");
        w.bytes(2, b"RIFF");
        let webp = decode_image(COMPRESSED_IMAGE, &w.0).unwrap_err().to_string();
        assert!(webp.contains("format \"webp\""), "{webp}");
        let mut w = Writer::default();
        w.bytes(3, b"jpeg");
        w.bytes(2, b"not a jpeg");
        assert!(decode_image(COMPRESSED_IMAGE, &w.0).unwrap_err().to_string().contains("JPEG marker"));
        let mut w = Writer::default();
        w.fixed32(2, 3);
        w.fixed32(3, 1);
        w.bytes(4, b"rgb8");
        w.bytes(6, &[0; 5]);
        let short = decode_image(RAW_IMAGE, &w.0).unwrap_err().to_string();
        assert!(short.contains("5 bytes for a 3 × 1 Rgb8 image, expected 9"), "{short}");
    }

    #[test]
    fn descriptor_sets_name_both_files() {
        for schema in [COMPRESSED_IMAGE, RAW_IMAGE] {
            let set = descriptor_set(schema).unwrap();
            let text = String::from_utf8_lossy(&set);
            assert!(text.contains("google/protobuf/timestamp.proto") && text.contains(".google.protobuf.Timestamp"));
            assert!(text.contains(&format!("foxglove/{}.proto", &schema[9..])), "{text}");
        }
        assert!(descriptor_set("veer.ArmState").is_none());
    }
}
