//! What a control step takes and returns.

use nalgebra::Vector3;
use sim::distance::{ArmGeometry, ObstacleSet};
use sim::model::MAX_DOF;

pub use protocol::CommandMode;

use crate::params::Method;

/// The reference the task follows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TaskTarget {
    /// End-effector position, velocity and acceleration (world, m, m/s, m/s²). For a
    /// planar task only x and y are used.
    Cartesian {
        /// Desired position `x_d`.
        x_m: Vector3<f64>,
        /// Desired velocity `ẋ_d`.
        xd_m_s: Vector3<f64>,
        /// Desired acceleration `ẍ_d`.
        xdd_m_s2: Vector3<f64>,
    },
    /// Joint-space reference (the LWR imitation of section 6.2): `q_ref`, `q̇_ref`.
    Joint {
        /// Reference positions (rad), first `n` used.
        q_rad: [f64; MAX_DOF],
        /// Reference velocities (rad/s).
        qd_rad_s: [f64; MAX_DOF],
    },
    /// No task: only avoidance (and damping) acts.
    None,
}

/// Everything one control step reads.
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a> {
    /// Time of the state (s).
    pub t_s: f64,
    /// Joint positions (rad).
    pub q: &'a [f64],
    /// Joint velocities (rad/s).
    pub qd: &'a [f64],
    /// Obstacles at this time.
    pub obstacles: &'a ObstacleSet,
    /// Other arms of the cell, for self-collision avoidance.
    pub other_arms: &'a [ArmGeometry],
    /// Bumper switches per link, `[left, right]` (empty when the arm has none).
    pub bumpers: &'a [[bool; 2]],
    /// Measured contact point per link (used by TF with the measured contact model).
    pub contact_points: &'a [Vector3<f64>],
    /// The task reference.
    pub target: TaskTarget,
}

/// Which body a critical point avoids.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Avoided {
    /// Obstacle, by index in the obstacle set.
    Obstacle(usize),
    /// A link of another arm: (index in `other_arms`, link).
    ArmLink(usize, usize),
    /// A bumper of this arm: (link, side 0 = left, 1 = right).
    Bumper(usize, usize),
}

/// One critical point `A_o` and what the method made of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CriticalPoint {
    /// Link carrying the point.
    pub link: usize,
    /// What it avoids.
    pub avoided: Avoided,
    /// Signed distance (m).
    pub distance_m: f64,
    /// The point on the robot (world).
    pub point_robot: Vector3<f64>,
    /// The closest point on the other body (world).
    pub point_other: Vector3<f64>,
    /// Unit avoiding direction `n_o`.
    pub normal: Vector3<f64>,
    /// Velocity of the other body's closest point (world, m/s): the obstacle's (as
    /// perception sent it); zero for another arm's link and a bumper. The distance's rate
    /// is `n_oᵀ (J_o q̇ − v)`.
    pub other_velocity_m_s: Vector3<f64>,
    /// The method's gain at this point: α_v (EX, AP), λ (PT), α_f (VF), α_t (TF), 0 (CF).
    pub activation: f64,
    /// α_h of eq. (20) (EX), else 0.
    pub alpha_h: f64,
    /// Weight `w_i` of eq. (22) (EX), else 0.
    pub weight: f64,
    /// Virtual force applied at the point (N, world; TF and VF).
    pub virtual_force_n: Vector3<f64>,
}

impl CriticalPoint {
    /// How fast the other body closes on the point (m/s along `−n_o`; negative when it
    /// recedes): `n_oᵀ v`. The point keeps its distance when `J_do q̇` equals it.
    pub fn other_approach_m_s(&self) -> f64 {
        self.normal.dot(&self.other_velocity_m_s)
    }
}

/// Status of one step, for the viewer and the metrics.
#[derive(Debug, Clone, PartialEq)]
pub struct Status {
    /// The method that ran.
    pub method: Method,
    /// Critical points considered this step (capacity reserved; no allocation per step).
    pub critical: Vec<CriticalPoint>,
    /// Smallest signed distance to any obstacle or other arm within the influence
    /// distance (m); infinity when none is within it.
    pub min_distance_m: f64,
    /// Task tracking error `‖x_d − x‖` (m) or `‖q_ref − q‖` (rad) for joint targets.
    pub tracking_error: f64,
    /// The task has been aborted (latched) and only avoidance acts.
    pub aborted: bool,
    /// Largest activation over the critical points.
    pub max_activation: f64,
    /// End-effector position (m).
    pub ee_m: Vector3<f64>,
}

/// The result of one step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutput {
    /// Velocity or torque.
    pub mode: CommandMode,
    /// Command values; the first `n` are used.
    pub command: [f64; MAX_DOF],
    /// Status.
    pub status: Status,
}

impl StepOutput {
    /// An output with room for `critical_capacity` critical points.
    pub fn with_capacity(critical_capacity: usize) -> Self {
        Self {
            mode: CommandMode::Velocity,
            command: [0.0; MAX_DOF],
            status: Status {
                method: Method::Ex,
                critical: Vec::with_capacity(critical_capacity),
                min_distance_m: f64::INFINITY,
                tracking_error: 0.0,
                aborted: false,
                max_activation: 0.0,
                ee_m: Vector3::zeros(),
            },
        }
    }
}
