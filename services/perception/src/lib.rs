//! # perception — where obstacles and task targets come from
//!
//! Sources turn time into `protocol` messages: [`ScenarioSource`] replays a scenario's
//! obstacles, task paths and person ([`HumanCell`]: skeletons, imitation targets, limbs);
//! `feed` brings a live person (another capture, a tracker's JSON lines). [`run`] is the bus
//! node (`veer perceive`); [`PerceiveParams`] its tunables.

pub mod args;
pub mod camera_cell;
mod camera_view;
mod feed;
pub mod frames;
pub mod human_cell;
pub mod live;
mod out;
pub mod params;
pub mod run;
pub mod scenario_source;

pub use args::{PerceiveArgs, SourceKind};
pub use camera_cell::{CameraCell, Frame};
pub use human_cell::HumanCell;
pub use params::PerceiveParams;
pub use run::run;
pub use scenario_source::{NS_PER_S, ScenarioSource, ns, quaternion_xyzw};
