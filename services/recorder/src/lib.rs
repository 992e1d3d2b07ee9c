//! # recorder — a cell's topics to an MCAP file and back
//!
//! `veer record [KEYEXPR…] -o FILE.mcap` writes any topics of a cell ([`file`]: one channel per
//! key, postcard messages under schemas named after veer's types, with their version;
//! log time = reception, publish time = the message's stamp); `veer replay FILE.mcap`
//! republishes them with the recorded timing (`--speed`, `--loop`) or in lockstep with the
//! simulator ([`replay`]), after checking the whole file ([`file::read`]: a truncated or
//! foreign file, another schema version or an invalid message is an error before anything is
//! published). [`run`] holds both bus loops.

pub mod file;
pub mod replay;
pub mod run;

pub use file::{McapRecorder, Recorded, RecordingError, read};
pub use run::{RecordArgs, ReplayArgs, load, record, replay};
