//! # simulator — the simulator service
//!
//! [`SimCore`] (in [`core`]) steps a `sim::World` behind `protocol` messages with a command
//! watchdog; pure, no I/O, no clock. [`run`] is the bus node (`veer sim`): real time on a
//! thread of its own with absolute deadlines ([`pacer`], which the benchmarks pace with too),
//! or lockstep through [`scenario::Stepper`]; in real time it times its loop per arm
//! ([`loop_times`]).
//! [`SimParams`] are its tunables.

pub mod core;
pub mod holds;
pub mod loop_times;
pub mod pacer;
pub mod params;
pub mod run;

pub use crate::core::{CommandError, RateError, SimCore};
pub use params::{SimConfig, SimParams};
pub use run::{SimArgs, run};
