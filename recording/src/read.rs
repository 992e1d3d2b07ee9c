//! Reading recordings — the project's one MCAP reader.
//!
//! [`scan`] reads any MCAP file from its start, chunk by chunk, and keeps every message of
//! every complete chunk (a chunk cut short is lost whole: its CRC cannot be checked); where the file stops without its end (a recorder killed, a disk full, a
//! copy cut short) or a record does not parse, it stops and says so ([`End::CutShort`])
//! instead of failing. [`read`] checks a veer recording on top of that
//! (veer's types only, this build's schema version, every message valid) and, with
//! [`Strictness::Strict`], refuses a file cut short; [`camera_frames`] takes the camera frames
//! of any MCAP file and ignores its other channels.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use protocol::any::{TYPE_NAMES, check_named};
use protocol::{CameraImage, Message, SCHEMA_VERSION, foxglove};

use crate::records::{self, MAGIC};
use crate::{MESSAGE_ENCODING, RecordingError};

pub use crate::records::{Channel, Raw};

/// Whether a file was read to its end.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum End {
    /// The file has its end (the data section's end, the summary, the end magic).
    Complete,
    /// The file stops early or is damaged from some point on: what was read before is kept.
    CutShort {
        /// What the reader found where the rest should be.
        reason: String,
    },
}

impl End {
    /// Whether the end is there.
    pub fn is_complete(&self) -> bool {
        matches!(self, End::Complete)
    }
}

/// What [`scan`] found.
#[derive(Debug, Clone)]
pub struct Scan {
    /// Every message of the complete chunks, in file order.
    pub messages: Vec<Raw>,
    /// Whether the file ends as it should.
    pub end: End,
}

/// Scan the MCAP file at `path` ([`scan_bytes`]).
pub fn scan(path: &Path) -> Result<Scan, RecordingError> {
    let buf = std::fs::read(path).map_err(|source| RecordingError::Io { path: path.to_path_buf(), source })?;
    scan_bytes(path, &buf)
}

/// Scan the MCAP bytes `buf` (`path` names them in errors): every message up to the first
/// record that is missing or damaged ([`crate::records`]: no length in the file is trusted).
/// An error only for bytes that are not MCAP at all (no MCAP start).
pub fn scan_bytes(path: &Path, buf: &[u8]) -> Result<Scan, RecordingError> {
    if !buf.starts_with(MAGIC) {
        let reason = if buf.len() < MAGIC.len() {
            format!("{} bytes, shorter than the MCAP magic", buf.len())
        } else {
            "no MCAP magic at its start".to_string()
        };
        return Err(RecordingError::Mcap { path: path.to_path_buf(), reason });
    }
    let walk = records::walk(buf);
    let end = match walk.stopped {
        Some(reason) => End::CutShort { reason },
        // Data End read: only a footer and the end magic make the file complete.
        None => match records::has_footer(buf) {
            Ok(()) => End::Complete,
            Err(e) => End::CutShort { reason: format!("no footer ({e})") },
        },
    };
    Ok(Scan { messages: walk.messages, end })
}

/// One recorded message of veer's, checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Recorded {
    /// Key expression it was published on.
    pub key: String,
    /// Its type (`Message::TYPE_NAME`).
    pub type_name: &'static str,
    /// When it was received (ns since the Unix epoch).
    pub log_time_ns: u64,
    /// Its stamp (ns, cell clock).
    pub stamp_ns: u64,
    /// The postcard bytes.
    pub bytes: Vec<u8>,
}

/// How [`read`] takes a file cut short.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Strictness {
    /// Keep every complete chunk and say the end is missing ([`Recording::end`]).
    #[default]
    Recover,
    /// Refuse it ([`RecordingError::CutShort`]).
    Strict,
}

/// A veer recording, read.
#[derive(Debug, Clone)]
pub struct Recording {
    /// Its messages, checked, in file order.
    pub messages: Vec<Recorded>,
    /// Whether the file has its end.
    pub end: End,
}

impl Recording {
    /// The span of the messages' log times (s).
    pub fn span_s(&self) -> f64 {
        let lo = self.messages.iter().map(|m| m.log_time_ns).min().unwrap_or(0);
        let hi = self.messages.iter().map(|m| m.log_time_ns).max().unwrap_or(0);
        (hi - lo) as f64 * 1e-9
    }
}

/// Read a veer recording and check every channel and message: veer's types only, this
/// build's schema version, every message valid (a bad one is an error, wherever it is). A
/// file cut short gives the messages of its complete chunks ([`Strictness::Recover`]) or an
/// error ([`Strictness::Strict`]).
pub fn read(path: &Path, strictness: Strictness) -> Result<Recording, RecordingError> {
    let buf = std::fs::read(path).map_err(|source| RecordingError::Io { path: path.to_path_buf(), source })?;
    read_bytes(path, &buf, strictness)
}

/// [`read`] of the bytes `buf` (`path` names them in errors).
pub fn read_bytes(path: &Path, buf: &[u8], strictness: Strictness) -> Result<Recording, RecordingError> {
    let scan = scan_bytes(path, buf)?;
    if let (Strictness::Strict, End::CutShort { reason }) = (strictness, &scan.end) {
        return Err(RecordingError::CutShort {
            path: path.to_path_buf(),
            reason: reason.clone(),
            messages: scan.messages.len(),
        });
    }
    let mut out = Vec::with_capacity(scan.messages.len());
    for (index, m) in scan.messages.into_iter().enumerate() {
        out.push(check(path, index, m)?);
    }
    Ok(Recording { messages: out, end: scan.end })
}

fn check(path: &Path, index: usize, m: Raw) -> Result<Recorded, RecordingError> {
    let c = &m.channel;
    let problem =
        |problem: String| RecordingError::Channel { path: path.to_path_buf(), topic: c.topic.clone(), problem };
    let bad =
        |reason: String| RecordingError::Message { path: path.to_path_buf(), index, topic: c.topic.clone(), reason };
    if c.schema.is_empty() {
        return Err(problem("no schema".into()));
    }
    if c.message_encoding == foxglove::ENCODING {
        // A camera frame in a Foxglove schema (veer's recorder writes them so), back as
        // veer's message.
        let img = foxglove::decode_image(&c.schema, &m.data).map_err(|e| bad(e.to_string()))?;
        return Ok(Recorded {
            key: c.topic.clone(),
            type_name: CameraImage::TYPE_NAME,
            log_time_ns: m.log_time_ns,
            stamp_ns: img.stamp_ns,
            bytes: protocol::encode(&img),
        });
    }
    if c.message_encoding != MESSAGE_ENCODING {
        return Err(problem(format!(
            "message encoding {:?}, veer writes {MESSAGE_ENCODING:?} (and {:?} for camera frames)",
            c.message_encoding,
            foxglove::ENCODING
        )));
    }
    let Some(&type_name) = TYPE_NAMES.iter().find(|t| **t == c.schema) else {
        return Err(problem(format!("schema {:?} is not one of veer's types ({})", c.schema, TYPE_NAMES.join(", "))));
    };
    let version = c.schema_version.as_deref().unwrap_or("none");
    if version != SCHEMA_VERSION.to_string() {
        return Err(problem(format!("schema version {version}, this build reads version {SCHEMA_VERSION}")));
    }
    let stamp_ns = check_named(type_name, &m.data).map_err(|e| bad(e.to_string()))?;
    Ok(Recorded { key: c.topic.clone(), type_name, log_time_ns: m.log_time_ns, stamp_ns, bytes: m.data })
}

/// The camera frame in `m`, if its channel carries camera frames (a Foxglove image schema,
/// or veer's `CameraImage`); `Some(Err)` for one that does not decode.
pub fn camera_image(m: &Raw) -> Option<Result<CameraImage, String>> {
    let c = &m.channel;
    if c.message_encoding == foxglove::ENCODING
        && [foxglove::COMPRESSED_IMAGE, foxglove::RAW_IMAGE].contains(&c.schema.as_str())
    {
        Some(foxglove::decode_image(&c.schema, &m.data).map_err(|e| e.to_string()))
    } else if c.schema == CameraImage::TYPE_NAME {
        Some(protocol::decode::<CameraImage>(&m.data).map_err(|e| e.to_string()))
    } else {
        None
    }
}

/// A camera frame of a recording, with its channel.
pub type Frame = (Arc<Channel>, CameraImage);

/// The camera frames of the MCAP file at `path` with their topics, in file order, and
/// whether the file has its end; other channels are ignored, a frame that does not decode is
/// an error naming its index and topic.
pub fn camera_frames(path: &Path) -> Result<(Vec<Frame>, End), RecordingError> {
    let scan = scan(path)?;
    let mut frames = Vec::new();
    for (index, m) in scan.messages.iter().enumerate() {
        match camera_image(m) {
            Some(Ok(img)) => frames.push((m.channel.clone(), img)),
            Some(Err(reason)) => {
                return Err(RecordingError::Message {
                    path: PathBuf::from(path),
                    index,
                    topic: m.channel.topic.clone(),
                    reason,
                });
            }
            None => {}
        }
    }
    Ok((frames, scan.end))
}
