//! # bus — veer's Zenoh adapter
//!
//! The only crate that knows Zenoh: a session from a Zenoh JSON5 file or from flags
//! ([`BusArgs`]), typed publishers and latest-value subscribers over `protocol` topics
//! ([`Bus::publisher`], [`Bus::subscriber`]) that decode, validate and count bad messages
//! instead of passing them on ([`Drops`]), liveliness tokens at `veer/<cell>/health/<service>`,
//! a parameters queryable at `veer/<cell>/params/<service>` ([`serve_params`]), and batches
//! of a topic's messages for watchers ([`Batcher`]).
//!
//! Also the plumbing every bus node shares: a stop signal flipped by Ctrl-C ([`stop`]),
//! warnings logged at most once a second ([`Throttled`]), and a Zenoh router ([`router`]).

mod args;
mod batch;
mod params;
mod pubsub;
mod raw;
mod session;
pub mod stop;
mod throttle;

pub use args::{BusArgs, LEASE_MS, Mode, ServiceArgs};
pub use batch::{Batcher, WATCH_PERIOD};
pub use params::{latest, serve_params};
pub use pubsub::{Drops, Handler, Pub, Sub};
pub use raw::{RawPub, RawSample, RawSub};
pub use session::{AliveWatch, Bus, open};
pub use stop::{Stop, ctrl_c, router, stopped, wait_stop};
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
    /// A cell name that cannot be a key expression chunk.
    #[error("cell name `{0}` must be a non-empty key chunk without `/`, `*`, `$`, `?`, `#`")]
    Cell(String),
}

fn zerr(e: impl std::fmt::Display) -> BusError {
    BusError::Zenoh(e.to_string())
}
