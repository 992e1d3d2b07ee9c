//! # bus — veer's Zenoh adapter
//!
//! The only crate that knows Zenoh: a session from a Zenoh JSON5 file or from flags
//! ([`BusArgs`]), typed publishers and latest-value subscribers over `protocol` topics
//! ([`Bus::publisher`], [`Bus::subscriber`]) that decode, validate and count bad messages
//! instead of passing them on ([`Drops`]), liveliness tokens at `veer/<cell>/health/<service>`,
//! the parameters queryables at `veer/<cell>/params/<service>` (read) and
//! `…/params/<service>/set/<identity>` (changed) ([`serve_params`]), and batches of a topic's
//! messages for watchers ([`Batcher`]).
//!
//! Also the plumbing every bus node shares: a stop signal flipped by Ctrl-C, SIGTERM or
//! SIGHUP ([`stop`]), another middleware's samples and tokens on the same session
//! ([`Bus::on_foreign`], [`Bus::foreign_publisher`], [`Bus::foreign_token`]: the ROS 2 gateway's), sessions on a free loopback port ([`open_on_free_port`]),
//! warnings logged at most once a second ([`Throttled`]), and a Zenoh router ([`router`]).

mod args;
mod batch;
mod copies;
mod foreign;
mod local;
mod params;
mod pubsub;
mod raw;
mod session;
pub mod stop;
mod throttle;

pub use args::{
    BusArgs, DEFAULT_CELL, DEFAULT_SCENARIO, LEASE_MS, LocalPath, MAX_CONTROL_COPIES, Mode, ServiceArgs,
    zenoh_config_from_json5,
};
pub use batch::{Batcher, WATCH_PERIOD};
pub use foreign::{ForeignPub, ForeignSample, ForeignSub, ForeignToken};
pub use params::{apply_change, latest, serve_params};
pub use pubsub::{Drops, Handler, Pub, SHM_MIN_BYTES, Sub};
pub use raw::{RawPub, RawSample, RawSub};
pub use session::{
    AliveWatch, Bus, FREE_PORT_TRIES, free_loopback_endpoint, is_address_in_use, open, open_on_free_port,
};
pub use stop::{Stop, on_signals, router, stopped, wait_stop};
pub use throttle::Throttled;

/// Bus errors.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The Zenoh configuration is invalid.
    #[error("zenoh configuration: {0}")]
    Config(String),
    /// Zenoh failed.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A query answered with a refusal.
    #[error("{key} refused: {reason}")]
    Refused {
        /// The key queried.
        key: String,
        /// The answer's text.
        reason: String,
    },
    /// A query nobody answered.
    #[error(
        "no answer from {key} within {timeout_s} s: the service is not running in this cell, or the cell's access control does not let this identity query that key"
    )]
    NoAnswer {
        /// The key queried.
        key: String,
        /// How long it waited.
        timeout_s: f64,
    },
    /// A cell name that cannot be a key expression chunk.
    #[error("cell name `{0}` must be a non-empty key chunk without `/`, `*`, `$`, `?`, `#`")]
    Cell(String),
}

fn zerr(e: impl std::fmt::Display) -> BusError {
    BusError::Zenoh(e.to_string())
}
