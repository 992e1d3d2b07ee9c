//! veer's recordings as MCAP files: one channel per key expression (its topic is the key),
//! message encoding `postcard`, a schema per message type named as the type
//! (`veer.ArmState`, …) with encoding `veer-postcard` and the schema version in its data and
//! in the channel's metadata (`schema_version`); log time = when the recorder received the
//! message (ns since the Unix epoch), publish time = the message's own stamp (ns of the
//! cell's clock). Camera frames ([`protocol::CameraImage`]) are written in the Foxglove
//! schemas instead (`foxglove.CompressedImage` / `foxglove.RawImage`, Protobuf, with their
//! `FileDescriptorSet`; [`protocol::foxglove`]), so Foxglove and Rerun show them, and read
//! back as `CameraImage`s. Nothing but validated messages of veer's types is written, and a
//! file is read whole and checked before anything is replayed.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use protocol::any::{TYPE_NAMES, check_named};
use protocol::{CameraImage, Message, SCHEMA_VERSION, foxglove};

/// The MCAP schema encoding of veer's messages.
pub const SCHEMA_ENCODING: &str = "veer-postcard";
/// The MCAP message encoding.
pub const MESSAGE_ENCODING: &str = "postcard";
/// The channel metadata key holding the schema version.
pub const VERSION_KEY: &str = "schema_version";

/// A recording that cannot be written or read.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// File system.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// Not MCAP, or cut short.
    #[error("{path}: not a readable MCAP file ({reason}); a recording cut short (the recorder killed) lacks its end")]
    Mcap {
        /// File.
        path: PathBuf,
        /// The MCAP library's reason.
        reason: String,
    },
    /// A channel veer cannot replay.
    #[error("{path}: channel {topic:?}: {problem}")]
    Channel {
        /// File.
        path: PathBuf,
        /// The channel's topic.
        topic: String,
        /// What is wrong.
        problem: String,
    },
    /// A message that does not decode as its channel's type.
    #[error("{path}: message {index} on {topic:?}: {reason}")]
    Message {
        /// File.
        path: PathBuf,
        /// Its index in the file.
        index: usize,
        /// Its topic.
        topic: String,
        /// Why.
        reason: String,
    },
}

/// One recorded message.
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

/// Writes a recording.
pub struct McapRecorder {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    schemas: BTreeMap<&'static str, u16>,
    channels: BTreeMap<String, u16>,
    sequence: u32,
}

impl McapRecorder {
    /// A new recording at `path` (replaced if it exists).
    pub fn create(path: &Path) -> Result<Self, RecordingError> {
        let io = |source| RecordingError::Io { path: path.to_path_buf(), source };
        let file = File::create(path).map_err(io)?;
        let writer = mcap::WriteOptions::new()
            .profile("veer")
            .library(concat!("veer ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Lz4))
            .create(BufWriter::new(file))
            .map_err(|e| RecordingError::Mcap { path: path.to_path_buf(), reason: e.to_string() })?;
        Ok(Self { path: path.to_path_buf(), writer, schemas: BTreeMap::new(), channels: BTreeMap::new(), sequence: 0 })
    }

    fn mcap_err(&self, e: mcap::McapError) -> RecordingError {
        RecordingError::Mcap { path: self.path.clone(), reason: e.to_string() }
    }

    /// Write a message of `type_name` received on `key` at `log_time_ns`, stamped `stamp_ns`.
    pub fn write(
        &mut self,
        key: &str,
        type_name: &'static str,
        log_time_ns: u64,
        stamp_ns: u64,
        bytes: &[u8],
    ) -> Result<(), RecordingError> {
        if type_name == CameraImage::TYPE_NAME {
            // A camera frame in Foxglove's schema (the recorder got it validated).
            let img: CameraImage = protocol::decode(bytes).map_err(|e| RecordingError::Message {
                path: self.path.clone(),
                index: self.sequence as usize,
                topic: key.to_string(),
                reason: e.to_string(),
            })?;
            let (schema, pb) = foxglove::encode_image(&img);
            let channel = self.channel(key, schema)?;
            return self.put(channel, log_time_ns, stamp_ns, &pb);
        }
        let channel = self.channel(key, type_name)?;
        self.put(channel, log_time_ns, stamp_ns, bytes)
    }

    /// The channel of `key` with messages of `schema` (a veer type or a Foxglove schema).
    fn channel(&mut self, key: &str, schema: &'static str) -> Result<u16, RecordingError> {
        let id = format!("{key}\0{schema}");
        if let Some(&c) = self.channels.get(&id) {
            return Ok(c);
        }
        let fox = foxglove::descriptor_set(schema);
        let schema_id = match self.schemas.get(schema) {
            Some(&s) => s,
            None => {
                let s = match &fox {
                    Some(set) => self.writer.add_schema(schema, foxglove::ENCODING, set),
                    None => {
                        let data = format!(
                            "{schema}, schema version {SCHEMA_VERSION}: the postcard encoding of veer's protocol type (protocol/src/messages.rs)"
                        );
                        self.writer.add_schema(schema, SCHEMA_ENCODING, data.as_bytes())
                    }
                }
                .map_err(|e| self.mcap_err(e))?;
                self.schemas.insert(schema, s);
                s
            }
        };
        let (encoding, meta) = match fox {
            Some(_) => (foxglove::ENCODING, BTreeMap::new()),
            None => (MESSAGE_ENCODING, BTreeMap::from([(VERSION_KEY.to_string(), SCHEMA_VERSION.to_string())])),
        };
        let c = self.writer.add_channel(schema_id, key, encoding, &meta).map_err(|e| self.mcap_err(e))?;
        self.channels.insert(id, c);
        Ok(c)
    }

    fn put(&mut self, channel: u16, log_time_ns: u64, stamp_ns: u64, bytes: &[u8]) -> Result<(), RecordingError> {
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: log_time_ns,
            publish_time: stamp_ns,
        };
        self.writer.write_to_known_channel(&header, bytes).map_err(|e| self.mcap_err(e))
    }

    /// Close the file (its summary and end magic: a recording is readable only once closed).
    pub fn finish(mut self) -> Result<(), RecordingError> {
        self.writer.finish().map_err(|e| RecordingError::Mcap { path: self.path.clone(), reason: e.to_string() })?;
        Ok(())
    }
}

/// Read a recording whole and check every channel and message: veer's types only, this
/// build's schema version, every message valid. The messages in file order.
pub fn read(path: &Path) -> Result<Vec<Recorded>, RecordingError> {
    let buf = std::fs::read(path).map_err(|source| RecordingError::Io { path: path.to_path_buf(), source })?;
    let mcap_err = |e: mcap::McapError| RecordingError::Mcap { path: path.to_path_buf(), reason: e.to_string() };
    // The summary at the end is what a recording cut short lacks: ask for it first.
    mcap::Summary::read(&buf)
        .map_err(mcap_err)?
        .ok_or_else(|| RecordingError::Mcap { path: path.to_path_buf(), reason: "no summary section".into() })?;
    let mut out = Vec::new();
    for (index, m) in mcap::MessageStream::new(&buf).map_err(mcap_err)?.enumerate() {
        let m = m.map_err(mcap_err)?;
        let topic = m.channel.topic.clone();
        let channel_problem =
            |problem: String| RecordingError::Channel { path: path.to_path_buf(), topic: topic.clone(), problem };
        let Some(schema) = &m.channel.schema else {
            return Err(channel_problem("no schema".into()));
        };
        if m.channel.message_encoding == foxglove::ENCODING {
            // A camera frame in a Foxglove schema (veer's recorder writes them so), back as
            // veer's message.
            let img = foxglove::decode_image(&schema.name, &m.data).map_err(|e| RecordingError::Message {
                path: path.to_path_buf(),
                index,
                topic: topic.clone(),
                reason: e.to_string(),
            })?;
            let stamp_ns = img.stamp_ns;
            let bytes = protocol::encode(&img);
            out.push(Recorded {
                key: topic,
                type_name: CameraImage::TYPE_NAME,
                log_time_ns: m.log_time,
                stamp_ns,
                bytes,
            });
            continue;
        }
        if m.channel.message_encoding != MESSAGE_ENCODING {
            return Err(channel_problem(format!(
                "message encoding {:?}, veer writes {MESSAGE_ENCODING:?} (and {:?} for camera frames)",
                m.channel.message_encoding,
                foxglove::ENCODING
            )));
        }
        let Some(&type_name) = TYPE_NAMES.iter().find(|t| **t == schema.name) else {
            return Err(channel_problem(format!(
                "schema {:?} is not one of veer's types ({})",
                schema.name,
                TYPE_NAMES.join(", ")
            )));
        };
        let version = m.channel.metadata.get(VERSION_KEY).map(String::as_str).unwrap_or("none");
        if version != SCHEMA_VERSION.to_string() {
            return Err(channel_problem(format!(
                "schema version {version}, this build reads version {SCHEMA_VERSION}"
            )));
        }
        let stamp_ns = check_named(type_name, &m.data).map_err(|e| RecordingError::Message {
            path: path.to_path_buf(),
            index,
            topic: topic.clone(),
            reason: e.to_string(),
        })?;
        out.push(Recorded { key: topic, type_name, log_time_ns: m.log_time, stamp_ns, bytes: m.data.into_owned() });
    }
    Ok(out)
}
