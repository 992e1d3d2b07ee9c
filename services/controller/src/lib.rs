//! # controller — the obstacle-avoidance methods of Žlajpah & Petrič
//!
//! A pure library: no I/O, no wall clock. [`Controller`] runs one of six methods
//! ([`MethodKind`]) behind the [`AvoidanceController`] trait: robot state + obstacles or
//! contacts + task target + time → command + [`Status`]. See [`controller`] for the
//! equations each method implements, [`gains`] for α_v, α_h, λ, α_f, α_t, and [`params`]
//! for every tunable and its default.

pub mod controller;
pub mod gains;
pub mod io;
pub mod params;
pub mod service;

pub use controller::{AvoidanceController, ControlError, Controller, MAX_CRITICAL};
pub use io::{Avoided, CommandMode, CriticalPoint, Status, StepInput, StepOutput, TaskTarget};
pub use params::{ContactPointModel, ControllerParams, MethodKind, MultiObstacle, TaskSpaceKind};
pub use service::{ControlCore, CoreError};
