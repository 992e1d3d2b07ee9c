//! # viewer — the Rerun bridge
//!
//! Turns veer's `protocol` messages into Rerun archetypes: [`Bridge`] takes the messages of
//! a cell (arm states, controller statuses, commands, task targets, obstacles, human poses,
//! contacts) and logs
//!
//! - a **3D scene** under `world/`: each arm's links as capsules at their true poses, joint
//!   frames, the end effector with its trail and the target with its path; obstacles with
//!   their shapes, coloured by how close the nearest arm is (inside `d_i`, inside `d_m`,
//!   below `d_b`); the human skeleton; critical points with their distance vectors and
//!   virtual forces, coloured by activation; true contact forces and the force-sensor
//!   reading as scaled arrows; bumpers lit when switched;
//! - **time series** under `plots/`: per-link minimum distance beside `d_m` and `d_b`,
//!   tracking error, activations (α_v, α_h, α_f, α_t, λ), contact and sensor force, joint
//!   positions and velocities as fractions of their limits, torques, commands, controller
//!   compute time, message rates and dropped-message counts;
//! - **events** at `events` as a text log: task abort, watchdog hold and resume, stale
//!   perception, bad messages, parameter changes.
//!
//! Time is the message stamps' (simulated time, timeline [`TIMELINE`]); Rerun's wall-clock
//! `log_time` is switched off, so a replay and a live run look the same. The scene is
//! decimated to [`BridgeParams::scene_rate_hz`] (default 50 Hz of simulated time), the
//! scalars are logged at the full rate. [`blueprint`] lays the views out, one tab per arm.
//!
//! The bridge itself does no I/O besides the Rerun stream ([`sink`] opens it): [`run`] feeds
//! it from the bus (`veer view`, `veer up --viewer`), [`run::RunObserver`] from an
//! in-process scenario run.

mod bridge;
mod feed;
pub mod layout;
mod merge;
pub mod run;
pub mod sink;

pub use bridge::{ArmView, Bridge, BridgeParams, CellView, Thresholds};
pub use layout::blueprint;

/// The timeline every message is logged on: simulated time from the message stamps.
pub const TIMELINE: &str = "sim_time";

/// Rerun version this bridge writes; the viewer and CLI must match it.
pub const RERUN_VERSION: &str = "0.36.3";

/// How to install the matching viewer and CLI.
pub const INSTALL_HINT: &str = "install the matching Rerun viewer: `pip install rerun-sdk==0.36.3` \
     (or `cargo install rerun-cli@0.36.3 --locked`), then run `rerun`";

/// Errors of the bridge.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    /// Rerun refused to log.
    #[error("rerun: {0}")]
    Rerun(String),
    /// A sink could not be opened.
    #[error("{what}: {reason}")]
    Sink {
        /// Which sink.
        what: String,
        /// Why.
        reason: String,
    },
    /// A message does not fit the cell (arm index, joint count).
    #[error("{0}")]
    Mismatch(String),
    /// A parameter out of range.
    #[error("viewer parameter `{name}` = {value} is invalid: {expected}")]
    Param {
        /// Name.
        name: &'static str,
        /// Offending value.
        value: f64,
        /// What is valid.
        expected: &'static str,
    },
}

impl From<rerun::RecordingStreamError> for ViewerError {
    fn from(e: rerun::RecordingStreamError) -> Self {
        ViewerError::Rerun(e.to_string())
    }
}
