//! # recorder — a cell's topics to an MCAP file and back
//!
//! `veer record [KEYEXPR…] -o FILE.mcap` writes any topics of a cell (the file layout and the
//! chunks a killed recorder does not lose are the `recording` crate's); `veer replay
//! FILE.mcap` republishes them with the recorded timing (`--speed`, `--loop`) or in lockstep
//! with the simulator ([`replay`]), after checking the whole file (`recording::read`: a foreign
//! file, another schema version or an invalid message is an error before anything is
//! published; a file cut short replays its complete chunks, or is refused with `--strict`);
//! `veer recover IN -o OUT` writes a complete file from one cut short. [`run`] holds the bus
//! loops.

pub mod replay;
pub mod run;

pub use recording::{McapRecorder, Recorded, RecordingError};
pub use run::{Loaded, RecordArgs, RecoverArgs, Recovered, ReplayArgs, load, record, recover, replay};
