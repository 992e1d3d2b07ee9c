//! The messages of the topic table (DESIGN.md). Field order is the wire format.

use serde::{Deserialize, Serialize};

use crate::{Avoided, BodyJoint, Message, Method, SCHEMA_VERSION, ShapeMsg, ValidationError};

/// Most joints an arm message may carry.
pub const MAX_JOINTS: usize = 16;
/// Most obstacles, contacts, critical points or human joints in one message.
pub const MAX_ITEMS: usize = 256;

fn finite(field: &str, v: &[f64]) -> Result<(), ValidationError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(k) => Err(ValidationError::new(format!("{field}[{k}]"), format!("{} is not finite", v[k]))),
        None => Ok(()),
    }
}

fn count(field: &str, len: usize, max: usize) -> Result<(), ValidationError> {
    if len > max { Err(ValidationError::new(field, format!("{len} entries, at most {max}"))) } else { Ok(()) }
}

fn same_len(field: &str, len: usize, expected: usize) -> Result<(), ValidationError> {
    if len != expected {
        Err(ValidationError::new(field, format!("{len} values, expected {expected} (one per joint)")))
    } else {
        Ok(())
    }
}

macro_rules! message {
    ($t:ty, $name:literal) => {
        impl Message for $t {
            const TYPE_NAME: &'static str = $name;
            fn version(&self) -> u16 {
                self.version
            }
            fn validate(&self) -> Result<(), ValidationError> {
                self.check()
            }
        }
    };
}
pub(crate) use message;

/// One obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObstacleMsg {
    /// Identifier, stable over time.
    pub id: u32,
    /// Geometry.
    pub shape: ShapeMsg,
    /// Position (m, world).
    pub position_m: [f64; 3],
    /// Orientation quaternion (x, y, z, w).
    pub orientation_xyzw: [f64; 4],
    /// Velocity (m/s, world).
    pub velocity_m_s: [f64; 3],
}

/// `perception/obstacles`: the obstacles perception sees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObstacleSet {
    /// Schema version.
    pub version: u16,
    /// Time of the observation (ns): the frame's for a camera. The controller's
    /// stale-perception rule measures its age.
    pub stamp_ns: u64,
    /// Cell time perception sent the set (ns): the stamp of the state it answered (equal to
    /// `stamp_ns` for the script, later for a camera between frames). Lockstep waits for it.
    pub sent_ns: u64,
    /// Which source produced it (e.g. `scenario`, `camera-table`).
    pub source: String,
    /// The obstacles.
    pub obstacles: Vec<ObstacleMsg>,
}

impl ObstacleSet {
    /// A set observed and sent at `stamp_ns`.
    pub fn new(stamp_ns: u64, source: &str, obstacles: Vec<ObstacleMsg>) -> Self {
        Self { version: SCHEMA_VERSION, stamp_ns, sent_ns: stamp_ns, source: source.into(), obstacles }
    }

    fn check(&self) -> Result<(), ValidationError> {
        count("obstacles", self.obstacles.len(), MAX_ITEMS)?;
        for (i, o) in self.obstacles.iter().enumerate() {
            finite(&format!("obstacles[{i}].position_m"), &o.position_m)?;
            finite(&format!("obstacles[{i}].velocity_m_s"), &o.velocity_m_s)?;
            finite(&format!("obstacles[{i}].orientation_xyzw"), &o.orientation_xyzw)?;
            let n: f64 = o.orientation_xyzw.iter().map(|x| x * x).sum::<f64>().sqrt();
            if (n - 1.0).abs() > 1e-6 {
                return Err(ValidationError::new(
                    format!("obstacles[{i}].orientation_xyzw"),
                    format!("norm {n}, expected 1"),
                ));
            }
            let dims: Vec<f64> = match &o.shape {
                ShapeMsg::Sphere { radius_m } => vec![*radius_m],
                ShapeMsg::Capsule { half_length_m, radius_m } => vec![*half_length_m + f64::MIN_POSITIVE, *radius_m],
                ShapeMsg::Box { half_extents_m } => half_extents_m.to_vec(),
                ShapeMsg::Hull { points_m } => {
                    count(&format!("obstacles[{i}].points_m"), points_m.len(), MAX_ITEMS)?;
                    if points_m.len() < 4 {
                        return Err(ValidationError::new(
                            format!("obstacles[{i}].points_m"),
                            format!("{} points, need at least 4", points_m.len()),
                        ));
                    }
                    for (k, p) in points_m.iter().enumerate() {
                        finite(&format!("obstacles[{i}].points_m[{k}]"), p)?;
                    }
                    vec![1.0]
                }
            };
            if let Some(d) = dims.iter().find(|d| !(d.is_finite() && **d > 0.0)) {
                return Err(ValidationError::new(
                    format!("obstacles[{i}].shape"),
                    format!("dimension {d} must be positive and finite"),
                ));
            }
        }
        Ok(())
    }
}
message!(ObstacleSet, "veer.ObstacleSet");

/// One joint of a tracked human.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SkeletonJoint {
    /// Which joint.
    pub joint: BodyJoint,
    /// Position (m, cell frame).
    pub position_m: [f64; 3],
    /// Tracking confidence in [0, 1] (1 for motion capture).
    pub confidence: f32,
}

/// Longest `Skeleton::source` (bytes).
pub const MAX_SOURCE_LEN: usize = 64;

/// `perception/skeleton`: one tracked person, as a motion capture, a body tracker or a
/// camera's pose estimator saw them. Joints a source did not see are absent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Skeleton {
    /// Schema version.
    pub version: u16,
    /// Time of the observation (ns, cell clock).
    pub stamp_ns: u64,
    /// Who produced it (`"bvh"`, `"skeleton-json"`, `"camera"`, `"mcap"`).
    pub source: String,
    /// The tracked person (stable while the tracker keeps them).
    pub person_id: u32,
    /// The joints seen, each at most once.
    pub joints: Vec<SkeletonJoint>,
}

impl Skeleton {
    /// A skeleton of the current schema version.
    pub fn new(stamp_ns: u64, source: &str, person_id: u32, joints: Vec<SkeletonJoint>) -> Self {
        Self { version: SCHEMA_VERSION, stamp_ns, source: source.into(), person_id, joints }
    }

    /// The joint `j`, when seen.
    pub fn joint(&self, j: BodyJoint) -> Option<&SkeletonJoint> {
        self.joints.iter().find(|s| s.joint == j)
    }

    fn check(&self) -> Result<(), ValidationError> {
        if self.source.len() > MAX_SOURCE_LEN {
            return Err(ValidationError::new(
                "source",
                format!("{} bytes, at most {MAX_SOURCE_LEN}", self.source.len()),
            ));
        }
        count("joints", self.joints.len(), BodyJoint::ALL.len())?;
        let mut seen = [false; BodyJoint::ALL.len()];
        for (i, j) in self.joints.iter().enumerate() {
            if std::mem::replace(&mut seen[j.joint.index()], true) {
                return Err(ValidationError::new(format!("joints[{i}].joint"), format!("{} given twice", j.joint)));
            }
            finite(&format!("joints[{i}].position_m"), &j.position_m)?;
            if !(0.0..=1.0).contains(&j.confidence) {
                return Err(ValidationError::new(
                    format!("joints[{i}].confidence"),
                    format!("{} outside [0, 1]", j.confidence),
                ));
            }
        }
        Ok(())
    }
}
message!(Skeleton, "veer.Skeleton");

/// A task reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum TargetKind {
    /// End-effector position, velocity, acceleration (m, m/s, m/s², world).
    Cartesian {
        /// Position.
        x_m: [f64; 3],
        /// Velocity.
        xd_m_s: [f64; 3],
        /// Acceleration.
        xdd_m_s2: [f64; 3],
    },
    /// Joint-space reference (rad, rad/s).
    Joint {
        /// Positions.
        q_rad: Vec<f64>,
        /// Velocities.
        qd_rad_s: Vec<f64>,
    },
    /// No task.
    None,
}

/// `arm/<a>/target`: what the task should do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskTargetMsg {
    /// Schema version.
    pub version: u16,
    /// Time the reference holds for (ns).
    pub stamp_ns: u64,
    /// The reference.
    pub target: TargetKind,
}

impl TaskTargetMsg {
    /// A target at `stamp_ns`.
    pub fn new(stamp_ns: u64, target: TargetKind) -> Self {
        Self { version: SCHEMA_VERSION, stamp_ns, target }
    }

    fn check(&self) -> Result<(), ValidationError> {
        match &self.target {
            TargetKind::Cartesian { x_m, xd_m_s, xdd_m_s2 } => {
                finite("target.x_m", x_m)?;
                finite("target.xd_m_s", xd_m_s)?;
                finite("target.xdd_m_s2", xdd_m_s2)
            }
            TargetKind::Joint { q_rad, qd_rad_s } => {
                count("target.q_rad", q_rad.len(), MAX_JOINTS)?;
                same_len("target.qd_rad_s", qd_rad_s.len(), q_rad.len())?;
                finite("target.q_rad", q_rad)?;
                finite("target.qd_rad_s", qd_rad_s)
            }
            TargetKind::None => Ok(()),
        }
    }
}
message!(TaskTargetMsg, "veer.TaskTarget");

/// `arm/<a>/state`: the measured state of an arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmState {
    /// Schema version.
    pub version: u16,
    /// Sequence number, +1 per control period.
    pub seq: u64,
    /// Simulated or hardware time (ns).
    pub stamp_ns: u64,
    /// Joint positions (rad).
    pub q_rad: Vec<f64>,
    /// Joint velocities (rad/s).
    pub qd_rad_s: Vec<f64>,
    /// Measured joint torques (N·m).
    pub tau_nm: Vec<f64>,
    /// Bumper switches per link, `[left, right]`.
    pub bumpers: Vec<[bool; 2]>,
    /// Point of the largest contact per link (m, world), for tactile skins.
    pub contact_points_m: Vec<[f64; 3]>,
    /// Held: the simulator has no fresh command and holds the arm.
    pub held: bool,
}

impl ArmState {
    fn check(&self) -> Result<(), ValidationError> {
        let n = self.q_rad.len();
        if n == 0 || n > MAX_JOINTS {
            return Err(ValidationError::new("q_rad", format!("{n} joints, expected 1 to {MAX_JOINTS}")));
        }
        same_len("qd_rad_s", self.qd_rad_s.len(), n)?;
        same_len("tau_nm", self.tau_nm.len(), n)?;
        if !self.bumpers.is_empty() {
            same_len("bumpers", self.bumpers.len(), n)?;
        }
        if !self.contact_points_m.is_empty() {
            same_len("contact_points_m", self.contact_points_m.len(), n)?;
        }
        finite("q_rad", &self.q_rad)?;
        finite("qd_rad_s", &self.qd_rad_s)?;
        finite("tau_nm", &self.tau_nm)?;
        for (k, p) in self.contact_points_m.iter().enumerate() {
            finite(&format!("contact_points_m[{k}]"), p)?;
        }
        Ok(())
    }

    /// Check the joint count against the arm's.
    pub fn validate_for(&self, dof: usize) -> Result<(), ValidationError> {
        same_len("q_rad", self.q_rad.len(), dof)
    }
}
message!(ArmState, "veer.ArmState");

/// How to read [`ArmCommand::values`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum CommandMode {
    /// Joint velocities (rad/s).
    Velocity,
    /// Joint torques (N·m).
    Torque,
}

/// `arm/<a>/command`: the controller's answer to one state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmCommand {
    /// Schema version.
    pub version: u16,
    /// The `seq` of the state this answers.
    pub seq: u64,
    /// Stamp of that state (ns).
    pub stamp_ns: u64,
    /// Velocity or torque.
    pub mode: CommandMode,
    /// One value per joint.
    pub values: Vec<f64>,
}

impl ArmCommand {
    fn check(&self) -> Result<(), ValidationError> {
        let n = self.values.len();
        if n == 0 || n > MAX_JOINTS {
            return Err(ValidationError::new("values", format!("{n} values, expected 1 to {MAX_JOINTS}")));
        }
        finite("values", &self.values)
    }

    /// Check the joint count against the arm's.
    pub fn validate_for(&self, dof: usize) -> Result<(), ValidationError> {
        same_len("values", self.values.len(), dof)
    }
}
message!(ArmCommand, "veer.ArmCommand");

/// One critical point in a status.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CriticalPointMsg {
    /// Link index.
    pub link: u16,
    /// What it avoids.
    pub avoided: Avoided,
    /// Signed distance (m).
    pub distance_m: f64,
    /// Point on the robot (m).
    pub point_robot_m: [f64; 3],
    /// Point on the other body (m).
    pub point_other_m: [f64; 3],
    /// Activation of the method at the point: α_v (EX, AP), λ (PT), α_f (VF), α_t (TF),
    /// 0 (CF).
    pub activation: f64,
    /// α_h of eq. (20) (EX), else 0.
    pub alpha_h: f64,
    /// Virtual force (N).
    pub virtual_force_n: [f64; 3],
}

/// Dropped messages of one topic.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DropCount {
    /// Topic key suffix.
    pub topic: String,
    /// Messages dropped since start.
    pub count: u64,
    /// The last reason.
    pub last_reason: String,
}

/// `arm/<a>/status`: what the controller did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerStatus {
    /// Schema version.
    pub version: u16,
    /// State `seq` answered.
    pub seq: u64,
    /// Stamp of that state (ns).
    pub stamp_ns: u64,
    /// The method that ran.
    pub method: Method,
    /// Revision of the parameters in force: 0 as loaded, +1 for every change accepted over
    /// the parameters queryable (applied from this step on).
    pub params_rev: u32,
    /// Critical points.
    pub critical: Vec<CriticalPointMsg>,
    /// Smallest distance (m; infinity encoded as f64::MAX).
    pub min_distance_m: f64,
    /// Tracking error.
    pub tracking_error: f64,
    /// Task aborted.
    pub aborted: bool,
    /// Perception data older than the allowed age: the task is stopped, avoidance goes on.
    pub stale_perception: bool,
    /// Controller compute time of the step (ns).
    pub compute_time_ns: u64,
    /// Bad messages dropped, per topic.
    pub dropped: Vec<DropCount>,
    /// Obstacles in the set the step avoided (as perception last reported them).
    pub obstacles: u32,
    /// That set's stamp (ns, cell clock): for a camera, the time of the frame it was seen
    /// in; 0 before perception reported anything. (Frame-to-command latency is measured
    /// from it: `veer bench camera`.)
    pub obstacles_stamp_ns: u64,
    /// Steps since the controller started whose optimisation did not solve (the QP
    /// baseline: each such step commanded zero velocity, a hold); 0 for the paper's methods.
    pub solver_failures: u32,
}

impl ControllerStatus {
    fn check(&self) -> Result<(), ValidationError> {
        count("critical", self.critical.len(), MAX_ITEMS)?;
        for (i, c) in self.critical.iter().enumerate() {
            finite(&format!("critical[{i}]"), &[c.distance_m, c.activation, c.alpha_h])?;
            finite(&format!("critical[{i}].point_robot_m"), &c.point_robot_m)?;
            finite(&format!("critical[{i}].point_other_m"), &c.point_other_m)?;
            finite(&format!("critical[{i}].virtual_force_n"), &c.virtual_force_n)?;
        }
        finite("min_distance_m", &[self.min_distance_m])?;
        finite("tracking_error", &[self.tracking_error])
    }
}
message!(ControllerStatus, "veer.ControllerStatus");

/// One true contact of the simulation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContactMsg {
    /// Arm index.
    pub arm: u16,
    /// Link index.
    pub link: u16,
    /// Contact point (m).
    pub point_m: [f64; 3],
    /// Force on the link (N).
    pub force_n: [f64; 3],
}

/// `sim/contacts`: true contacts and the force-sensor reading.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Contacts {
    /// Schema version.
    pub version: u16,
    /// Time (ns).
    pub stamp_ns: u64,
    /// Contacts.
    pub contacts: Vec<ContactMsg>,
    /// Force-sensor reading (N).
    pub sensor_force_n: [f64; 3],
}

impl Contacts {
    fn check(&self) -> Result<(), ValidationError> {
        count("contacts", self.contacts.len(), MAX_ITEMS)?;
        for (i, c) in self.contacts.iter().enumerate() {
            finite(&format!("contacts[{i}].point_m"), &c.point_m)?;
            finite(&format!("contacts[{i}].force_n"), &c.force_n)?;
        }
        finite("sensor_force_n", &self.sensor_force_n)
    }
}
message!(Contacts, "veer.Contacts");
