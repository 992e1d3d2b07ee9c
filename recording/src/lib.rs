//! # recording — a cell's messages in MCAP files, and back
//!
//! The project's one MCAP writer and one MCAP reader. `veer record` writes with
//! [`McapRecorder`]; `veer replay`, `veer recover` and `veer perceive --frames FILE.mcap` read
//! with [`scan`] (every complete chunk of any MCAP file, saying whether its end is there),
//! [`read`] (a veer recording: every channel and message checked) and [`camera_frames`] (the
//! camera frames of any MCAP, other channels ignored).
//!
//! The layout ([`write`]): one channel per key expression (its topic is the key), message
//! encoding `postcard`, a schema per message type named as the type (`veer.ArmState`, …) with
//! encoding `veer-postcard` and the schema version in its data and in the channel's metadata
//! (`schema_version`); log time = when the recorder received the message (ns since the Unix
//! epoch), publish time = the message's own stamp (ns of the cell's clock). Camera frames
//! ([`protocol::CameraImage`]) are written in the Foxglove schemas instead
//! (`foxglove.CompressedImage` / `foxglove.RawImage`, Protobuf, with their
//! `FileDescriptorSet`; [`protocol::foxglove`]), so Foxglove and Rerun show them, and read back
//! as `CameraImage`s.
//!
//! **Surviving the recorder** ([`write::WriteOptions`]): messages go into LZ4 chunks that are
//! closed (and handed to the kernel, and synced to the disk) after at most
//! `chunk_period_s` (1 s) of messages or `chunk_size_bytes` (1 MiB) of them, whichever comes
//! first, so a recorder killed by SIGKILL or a power cut loses at most its open chunk. A file
//! cut short lacks its summary and end magic; [`scan`] reads every chunk before the cut and
//! says the end is missing ([`End::CutShort`]); [`read`] with [`Strictness::Strict`] refuses
//! such a file.

pub mod read;
mod records;
pub mod write;

pub use read::{
    Channel, End, Raw, Recorded, Recording, Scan, Strictness, camera_frames, read, read_bytes, scan, scan_bytes,
};
pub use write::{McapRecorder, WriteOptions};

use std::path::PathBuf;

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
    /// Not MCAP at all (no MCAP start), or the writer's own failure.
    #[error("{path}: not a readable MCAP file ({reason})")]
    Mcap {
        /// File.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A file cut short, read strictly.
    #[error(
        "{path}: the recording is cut short ({reason}); {messages} messages in its complete chunks could be read (replay without --strict replays them, `veer recover` writes a complete file)"
    )]
    CutShort {
        /// File.
        path: PathBuf,
        /// What the reader found where the end should be.
        reason: String,
        /// Messages in the complete chunks.
        messages: usize,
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
