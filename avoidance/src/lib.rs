//! # avoidance — the obstacle-avoidance methods of Žlajpah & Petrič
//!
//! A pure library: no I/O, no wall clock, no messages. A [`Controller`] runs one of the six
//! methods ([`Method`], listed once in [`Method::ALL`]) for one arm: robot state +
//! obstacles or contacts + task target + time → command + [`Status`]
//! ([`Controller::step`], allocation-free). One file per method family under
//! [`controller`]: EX/AP, PT, CF (the torque controller), TF, VF, beside the shared
//! critical-point and limit code; [`gains`] holds α_v, α_h, λ, α_f, α_t and [`params`] every
//! tunable with its default.

pub mod controller;
pub mod gains;
pub mod io;
pub mod params;

pub use controller::{ControlError, Controller, MAX_CRITICAL};
pub use io::{Avoided, CommandMode, CriticalPoint, Status, StepInput, StepOutput, TaskTarget};
pub use params::{ContactPointModel, ControllerParams, Method, MultiObstacle, ParamError, TaskSpaceKind};
