//! # controller — the controller service
//!
//! [`ControlCore`] (in [`core`]) runs one [`avoidance::Controller`] behind `protocol`
//! messages: obstacles, targets and the other arms' states in; command and status out; the
//! stale-perception rule. Pure: no I/O and no clock. [`run`] is the bus node
//! (`veer control`).

pub mod core;
pub mod run;

pub use crate::core::{ControlCore, CoreError, cores};
pub use run::{ControlArgs, ControlConfig, run};
