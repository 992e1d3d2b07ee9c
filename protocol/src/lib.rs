//! # protocol — veer's messages on the bus
//!
//! Serde types for every topic of the cell, the [`Topic`] keys that bind a key expression
//! to its message type, and one codec pair, [`encode`] / [`decode`] (postcard). This crate
//! knows nothing of Zenoh.
//!
//! Postcard is positional: field order and enum variant order are the wire contract. Every
//! message starts with its schema version ([`SCHEMA_VERSION`]); `decode` rejects another
//! version, trailing bytes and (via [`Message::validate`]) non-finite numbers, so a bad
//! message never reaches a controller. Golden-byte tests pin the format.

pub mod any;
mod batch;
mod body;
mod bytes;
mod camera;
pub mod foxglove;
mod messages;
#[cfg(feature = "nalgebra")]
pub mod orientation;
mod shape;
mod stamp;
mod topic;
mod vocabulary;

pub use batch::{Batch, MAX_BATCH};
pub use body::BodyJoint;
pub use camera::{
    BlobMsg, CameraDetections, CameraImage, ImageEncoding, MAX_BLOBS, MAX_CAMERA_NAME, MAX_CLOUD_POINTS,
    MAX_IMAGE_BYTES, PointLabel,
};
pub use messages::*;
pub use shape::ShapeMsg;
pub use stamp::{NS_PER_S, ns_of_s, s_of_ns};
pub use topic::{ArmTopic, CellTopic, Scope, Service, TOPICS, Topic, TopicInfo, arm, cell, of_key};
pub use vocabulary::{Avoided, Method};

use serde::Serialize;
use serde::de::DeserializeOwned;

/// The schema version every message carries first. Version 6:
/// [`ControllerStatus::solver_failures`]. Version 5:
/// [`ControllerStatus::obstacles_stamp_ns`]. Version 4: cameras
/// ([`CameraImage`], [`CameraDetections`]), [`ControllerStatus::obstacles`] and
/// [`ObstacleSet::sent_ns`]. Version 3: the human is a [`Skeleton`]
/// of [`BodyJoint`]s with source and person id (version 2 had `HumanPose` with free joint
/// names). Version 2: `ControllerStatus::method` is a [`Method`] and
/// `CriticalPointMsg::avoided` an [`Avoided`] (version 1 carried a string and an integer).
pub const SCHEMA_VERSION: u16 = 6;

/// A message type of the protocol.
pub trait Message: Serialize + DeserializeOwned {
    /// Stable type name (the MCAP schema name).
    const TYPE_NAME: &'static str;
    /// The schema version the message carries.
    fn version(&self) -> u16;
    /// Check values: finite numbers, consistent lengths, sane ranges.
    fn validate(&self) -> Result<(), ValidationError>;
}

/// Why bytes could not become a message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// Postcard could not read the bytes.
    #[error("{type_name}: malformed payload of {len} bytes: {reason}")]
    Malformed {
        /// Message type.
        type_name: &'static str,
        /// Payload length.
        len: usize,
        /// Postcard's reason.
        reason: String,
    },
    /// Bytes left after the message.
    #[error("{type_name}: {extra} trailing bytes after the message")]
    Trailing {
        /// Message type.
        type_name: &'static str,
        /// How many.
        extra: usize,
    },
    /// Another schema version.
    #[error("{type_name}: schema version {got}, this build speaks {expected}")]
    Version {
        /// Message type.
        type_name: &'static str,
        /// Version found.
        got: u16,
        /// Version expected.
        expected: u16,
    },
    /// A type name this build does not know (a recording from another program).
    #[error("unknown message type {0:?}: veer's types are {types}", types = any::TYPE_NAMES.join(", "))]
    UnknownType(String),
    /// The values are not valid.
    #[error("{type_name}: {source}")]
    Invalid {
        /// Message type.
        type_name: &'static str,
        /// What is wrong.
        source: ValidationError,
    },
}

/// A value of a message is out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {problem}")]
pub struct ValidationError {
    /// Which field (path).
    pub field: String,
    /// What is wrong, with the value.
    pub problem: String,
}

impl ValidationError {
    /// A new error.
    pub fn new(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self { field: field.into(), problem: problem.into() }
    }
}

/// Encode a message (postcard).
pub fn encode<M: Message>(msg: &M) -> Vec<u8> {
    // Serialising plain data into a growable vector cannot fail.
    postcard::to_allocvec(msg).unwrap_or_default()
}

/// How many bytes [`encode`] makes of `msg` (counted, nothing written): to encode straight
/// into a buffer of that size ([`encode_into`]), e.g. a shared-memory one.
pub fn encoded_len<M: Message>(msg: &M) -> usize {
    postcard::serialize_with_flavor(msg, postcard::ser_flavors::Size::default()).unwrap_or(0)
}

/// Encode `msg` into `buf` (the same bytes as [`encode`]); the bytes written, or `None` when
/// `buf` is too short ([`encoded_len`] says how long it must be).
pub fn encode_into<M: Message>(msg: &M, buf: &mut [u8]) -> Option<usize> {
    postcard::to_slice(msg, buf).ok().map(|b| b.len())
}

/// Decode and validate a message: the one entry point for bytes from the bus.
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, DecodeError> {
    let (msg, rest): (M, &[u8]) = postcard::take_from_bytes(bytes).map_err(|e| DecodeError::Malformed {
        type_name: M::TYPE_NAME,
        len: bytes.len(),
        reason: e.to_string(),
    })?;
    if !rest.is_empty() {
        return Err(DecodeError::Trailing { type_name: M::TYPE_NAME, extra: rest.len() });
    }
    if msg.version() != SCHEMA_VERSION {
        return Err(DecodeError::Version { type_name: M::TYPE_NAME, got: msg.version(), expected: SCHEMA_VERSION });
    }
    msg.validate().map_err(|source| DecodeError::Invalid { type_name: M::TYPE_NAME, source })?;
    Ok(msg)
}
