//! # perception — where obstacles and task targets come from
//!
//! [`PerceptionCore`] is perception's pure core: the arms' states in, one state's messages
//! out, in one order, for the service and the in-process cell alike. Its [`Scene`] holds
//! what is perceived: a scenario's obstacles and task paths, the person ([`HumanCell`]:
//! skeletons, imitation targets, limbs) and the camera ([`CameraCell`], its frames from a
//! [`FrameSource`]: the [`Renderer`], a folder, a recording, a device). `feed` brings a live
//! person (another capture, a tracker's JSON lines). [`run`] is the bus node (`veer
//! perceive`); [`PerceiveParams`] its tunables.

mod ahead;
pub mod args;
pub mod camera_cell;
mod camera_view;
pub mod core;
mod feed;
pub mod frame_source;
pub mod frames;
pub mod human_cell;
pub mod live;
mod out;
pub mod params;
pub mod render;
mod ros_camera;
pub mod run;
pub mod scene;
mod setup;

pub use crate::core::{FrameDrops, FramesEnded, Outputs, PerceptionCore};
pub use args::{PerceiveArgs, SourceKind};
pub use camera_cell::{CameraCell, Frame};
pub use frame_source::{FrameSource, Polled, Sight};
pub use human_cell::HumanCell;
pub use params::{FramesFrom, PerceiveConfig, PerceiveParams, PersonSource};
pub use render::Renderer;
pub use run::run;
pub use scene::{Scene, quaternion_xyzw};
