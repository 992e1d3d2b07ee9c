//! # human — the person in the cell
//!
//! Where skeletons come from and what a robot does with them, as pure functions and small
//! state machines (the perception service publishes them; scenarios replay them):
//!
//! - [`bvh`]: a BVH motion-capture parser and its forward kinematics;
//! - [`player`]: a capture played at a speed, from an offset, looping, as skeletons;
//! - [`json`]: the `skeleton-json` line format of external body trackers;
//! - [`names`]: every source's joint names in veer's vocabulary (`protocol::BodyJoint`);
//! - [`placement`]: a source's units, axes and place in the cell frame;
//! - [`angles`]: the four arm angles of section 6.2 (shoulder flexion, abduction, external
//!   rotation; elbow);
//! - [`imitation`]: those angles mapped to an LWR's joints, with confidence, age, velocity and
//!   acceleration limits;
//! - [`limbs`]: the person's limbs as capsule obstacles.

pub mod angles;
pub mod bvh;
pub mod imitation;
pub mod json;
pub mod limbs;
pub mod names;
pub mod placement;
pub mod player;

pub use angles::{ArmAngles, Side, arm_angles};
pub use bvh::{Bvh, BvhError};
pub use imitation::{ArmMapping, ImitationParams, Imitator};
pub use placement::{Placement, UpAxis};
pub use player::{BvhPlayer, Playback, PlayerError};

/// The CMU capture shipped with veer (`data/mocap/cmu_131_01_scaled.bvh`: subject 131,
/// trial 01, metres, 120 fps; see `data/README.md` for its credit), compiled in so the
/// built-in imitation scenario runs from any directory.
pub const CMU_131_01: &str = include_str!("../../data/mocap/cmu_131_01_scaled.bvh");
