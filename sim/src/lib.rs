//! # sim — robot models, kinematics, dynamics and distances for veer
//!
//! The numerical core every veer method and service stands on:
//!
//! * [`model`]: robots as data (joints, limits, inertials, collision capsules) and cells of
//!   several arms; [`robots`]: the paper's lab arm, the KUKA LWR4, the dual-LWR cell;
//!   [`urdf`]: import and export.
//! * [`kinematics`]: frames, point Jacobians `J_o`, `J̇q̇`, the reduced `J_do` of eq. (15).
//! * [`dynamics`]: `H` (CRBA), `h`, `g`, inverse and forward dynamics (eq. (3)), `J̄` of
//!   eq. (36), `N̄` and `N̄̇` of eq. (37).
//! * [`distance`]: distance vectors `d_o` between links and obstacles or other arms.
//! * [`integrator`]: fixed-step integration of the arm dynamics.
//! * [`ik`]: damped least-squares inverse kinematics of the end-effector position.
//!
//! * [`wire`]: the obstacle shape to and from `protocol`'s.
//!
//! Units are SI and radians throughout.

pub mod distance;
pub mod dynamics;
pub mod ik;
pub mod integrator;
pub mod kinematics;
pub mod linalg;
pub mod model;
pub mod report;
pub mod robots;
pub mod spatial;
pub mod urdf;
pub mod wire;
pub mod world;

pub use kinematics::ArmData;
pub use model::{ArmModel, Cell};
pub use spatial::Pose;
