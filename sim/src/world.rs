//! The simulated cell: arms under their rigid-body dynamics, rigid obstacles on scripted
//! paths, and a compliant contact model.
//!
//! Contact is a spring–damper on the penetration depth `δ` of a link capsule into an
//! obstacle (or another arm's link): `F = max(0, k δ + c δ̇) n_o`, acting on the link at the
//! contact point as the external force `τ_F` of eq. (3) — what CF and TF rely on. The
//! reaction on obstacles flagged `force_sensor` is summed into the force-sensor reading
//! (the rod on a force sensor of the paper's Fig. 13). Each link carries two bumpers (left
//! and right of the link in the x–y plane, section 6.4) that switch when the normal force
//! on that side exceeds a threshold.
//!
//! Velocity-controlled arms track the commanded joint velocities through a computed-torque
//! joint loop `τ = H K (q̇_cmd − q̇) + h + g`; torque-controlled arms take torques. Torques
//! are clipped to the joint torque limits.

use nalgebra::{DVector, Vector3};

use crate::distance::{
    ArmGeometry, GeometryError, Obstacle, ObstacleSet, Other, Proximity, arm_arm_proximities, arm_obstacle_proximities,
};
use crate::integrator::{ArmState, Integrator, Method};
use crate::kinematics::ArmData;
use crate::linalg::NotPositiveDefinite;
use crate::model::ArmModel;
use crate::spatial::{Force, Pose};

/// How an arm is commanded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControlMode {
    /// Joint velocities (rad/s) tracked by the joint-level loop.
    Velocity,
    /// Joint torques (N·m), added to nothing else.
    Torque,
    /// Hold: zero velocity command with gravity compensation (used when commands stop).
    Hold,
}

/// Contact and sensor parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactParams {
    /// Contact stiffness (N/m). Default 5000, a link covered with soft material.
    pub stiffness_n_m: f64,
    /// Contact damping (N·s/m). Default 20.
    pub damping_n_s_m: f64,
    /// Force at which a bumper switches (N). Default 2, as in section 6.4.
    pub bumper_threshold_n: f64,
    /// Gain of the joint velocity loop of velocity-controlled arms (1/s). Default 200.
    pub velocity_gain_1_s: f64,
}

impl Default for ContactParams {
    fn default() -> Self {
        Self { stiffness_n_m: 5000.0, damping_n_s_m: 20.0, bumper_threshold_n: 2.0, velocity_gain_1_s: 200.0 }
    }
}

/// A pose trajectory sampled at a fixed period (a person's limb from a motion capture):
/// positions interpolated linearly, orientations spherically, between samples.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledPath {
    /// Time between samples (s).
    pub dt_s: f64,
    /// The poses, from t = 0.
    pub poses: Vec<Pose>,
    /// Start again after the last sample (else the last pose is held).
    pub looping: bool,
}

impl SampledPath {
    /// Pose and velocity at `t_s`.
    pub fn at(&self, t_s: f64) -> (Pose, Vector3<f64>) {
        let n = self.poses.len();
        if n == 0 || self.dt_s.is_nan() || self.dt_s <= 0.0 {
            return (Pose::IDENTITY, Vector3::zeros());
        }
        let f = (t_s.max(0.0) / self.dt_s).max(0.0);
        let (k, alpha, moving) = if self.looping {
            let f = f % n as f64;
            (f.floor() as usize % n, f.fract(), true)
        } else if f >= (n - 1) as f64 {
            (n - 1, 0.0, false)
        } else {
            (f.floor() as usize, f.fract(), true)
        };
        let next = if self.looping { (k + 1) % n } else { (k + 1).min(n - 1) };
        let (a, b) = (&self.poses[k], &self.poses[next]);
        let p = a.p * (1.0 - alpha) + b.p * alpha;
        let qa = nalgebra::UnitQuaternion::from_matrix(&a.r);
        let qb = nalgebra::UnitQuaternion::from_matrix(&b.r);
        let r = qa.try_slerp(&qb, alpha, 1e-9).unwrap_or(qa).to_rotation_matrix().into_inner();
        let v = if moving { (b.p - a.p) / self.dt_s } else { Vector3::zeros() };
        (Pose { r, p }, v)
    }
}

/// A scripted obstacle trajectory (the obstacle frame's origin moves, orientation fixed;
/// a sampled path turns the obstacle too).
#[derive(Debug, Clone, PartialEq)]
pub enum ObstaclePath {
    /// Does not move.
    Static,
    /// Constant velocity (m/s) from the initial pose.
    Linear {
        /// Velocity (m/s).
        velocity_m_s: Vector3<f64>,
    },
    /// `p(t) = p0 + a sin(2π t / T)`.
    Oscillate {
        /// Amplitude (m).
        amplitude_m: Vector3<f64>,
        /// Period (s).
        period_s: f64,
    },
    /// Circle in the x–y plane about `p0 + (0, 0, 0)`: `p(t) = c + r (cos ωt, sin ωt, 0)`,
    /// with `c = p0 − (r, 0, 0)` so the path starts at the initial pose.
    Circle {
        /// Radius (m).
        radius_m: f64,
        /// Period (s).
        period_s: f64,
    },
    /// Poses sampled over time (the initial pose is ignored).
    Sampled(std::sync::Arc<SampledPath>),
}

impl ObstaclePath {
    /// World pose and velocity at `t_s` of an obstacle that starts at `initial`.
    pub fn pose(&self, initial: &Pose, t_s: f64) -> (Pose, Vector3<f64>) {
        match self {
            ObstaclePath::Sampled(s) => s.at(t_s),
            _ => {
                let (off, vel) = self.offset(t_s);
                (Pose { r: initial.r, p: initial.p + off }, vel)
            }
        }
    }

    /// Offset from the initial position and velocity at time `t_s` (a sampled path: from
    /// its first sample).
    pub fn offset(&self, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        use std::f64::consts::TAU;
        match *self {
            ObstaclePath::Sampled(ref s) => {
                let (p, v) = s.at(t_s);
                (p.p - s.poses.first().map_or(p.p, |f| f.p), v)
            }
            ObstaclePath::Static => (Vector3::zeros(), Vector3::zeros()),
            ObstaclePath::Linear { velocity_m_s } => (velocity_m_s * t_s, velocity_m_s),
            ObstaclePath::Oscillate { amplitude_m, period_s } => {
                let w = TAU / period_s;
                (amplitude_m * (w * t_s).sin(), amplitude_m * (w * (w * t_s).cos()))
            }
            ObstaclePath::Circle { radius_m, period_s } => {
                let w = TAU / period_s;
                let (s, c) = (w * t_s).sin_cos();
                (
                    Vector3::new(radius_m * (c - 1.0), radius_m * s, 0.0),
                    Vector3::new(-radius_m * w * s, radius_m * w * c, 0.0),
                )
            }
        }
    }
}

/// An obstacle of the world.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldObstacle {
    /// Geometry and initial pose.
    pub obstacle: Obstacle,
    /// How it moves.
    pub path: ObstaclePath,
    /// Whether it stands on the force sensor.
    pub force_sensor: bool,
}

/// One arm of the world.
#[derive(Debug, Clone)]
pub struct WorldArm {
    /// The model.
    pub model: ArmModel,
    /// Joint state.
    pub state: ArmState,
    /// Command mode.
    pub mode: ControlMode,
    /// Last command: joint velocities or torques, by `mode`.
    pub command: DVector<f64>,
    /// Torques applied in the last step (after limits), N·m.
    pub applied_torque: DVector<f64>,
    /// External spatial force on each link in the last step (contacts).
    pub link_force: Vec<Force>,
    /// Bumper state per link: `[left, right]` of the link in the x–y plane.
    pub bumpers: Vec<[bool; 2]>,
    /// Contact normal force magnitude per link (N), last step.
    pub link_contact_n: Vec<f64>,
    /// Where the largest contact of each link acts (world), last step.
    pub link_contact_point: Vec<Vector3<f64>>,
    data: ArmData,
    geometry: ArmGeometry,
    integrator: Integrator,
    tau: DVector<f64>,
}

impl WorldArm {
    /// An arm at rest at `q0`.
    pub fn new(model: ArmModel, q0: &[f64], mode: ControlMode) -> Self {
        let n = model.dof();
        let mut state = ArmState::zeros(n);
        state.q.copy_from_slice(q0);
        let mut data = ArmData::new(&model);
        model.forward_kinematics(&mut data, q0);
        let mut geometry = ArmGeometry::new(&model);
        geometry.update(&data);
        Self {
            state,
            mode,
            command: DVector::zeros(n),
            applied_torque: DVector::zeros(n),
            link_force: vec![Force::ZERO; n],
            bumpers: vec![[false; 2]; n],
            link_contact_n: vec![0.0; n],
            link_contact_point: vec![Vector3::zeros(); n],
            integrator: Integrator::new(Method::Rk4, n),
            tau: DVector::zeros(n),
            data,
            geometry,
            model,
        }
    }

    /// World capsules of the links at the current state.
    pub fn geometry(&self) -> &ArmGeometry {
        &self.geometry
    }

    /// Kinematic data at the current state (link poses, end effector).
    pub fn data(&self) -> &ArmData {
        &self.data
    }
}

/// A contact found in the last step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactInfo {
    /// Arm index.
    pub arm: usize,
    /// Link index.
    pub link: usize,
    /// What the link touches.
    pub other: Other,
    /// World contact point (m).
    pub point: Vector3<f64>,
    /// Force on the link (N, world).
    pub force_n: Vector3<f64>,
    /// Penetration depth (m).
    pub depth_m: f64,
}

/// The simulated cell.
#[derive(Debug, Clone)]
pub struct World {
    /// Arms.
    pub arms: Vec<WorldArm>,
    /// Obstacles.
    pub obstacles: Vec<WorldObstacle>,
    /// Contact parameters.
    pub params: ContactParams,
    /// Simulated time (s).
    pub t_s: f64,
    /// Contacts of the last step.
    pub contacts: Vec<ContactInfo>,
    /// Force-sensor reading: total force on the sensor obstacles (N, world).
    pub sensor_force_n: Vector3<f64>,
    set: ObstacleSet,
    prox: Vec<Proximity>,
}

/// Why the world cannot step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldError {
    /// An obstacle is invalid.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// The mass matrix lost positive definiteness (the state blew up).
    #[error("arm {arm}: {source}")]
    Dynamics {
        /// Arm index.
        arm: usize,
        /// Cause.
        source: NotPositiveDefinite,
    },
    /// A command holds NaN or infinity.
    #[error("arm {arm}: command value {index} is not finite ({value})")]
    NonFiniteCommand {
        /// Arm index.
        arm: usize,
        /// Joint index.
        index: usize,
        /// The value.
        value: f64,
    },
    /// The state became non-finite.
    #[error("arm {arm}: the simulated state is no longer finite")]
    NonFiniteState {
        /// Arm index.
        arm: usize,
    },
}

impl World {
    /// A world of `arms` and `obstacles` at time zero.
    pub fn new(arms: Vec<WorldArm>, obstacles: Vec<WorldObstacle>, params: ContactParams) -> Result<Self, WorldError> {
        let list: Vec<Obstacle> = obstacles.iter().map(|o| o.obstacle.clone()).collect();
        let set = ObstacleSet::new(&list)?;
        let links: usize = arms.iter().map(|a| a.model.dof()).sum();
        Ok(Self {
            arms,
            obstacles,
            params,
            t_s: 0.0,
            contacts: Vec::with_capacity(4 * links + 16),
            sensor_force_n: Vector3::zeros(),
            set,
            prox: Vec::with_capacity(64 * links + 64),
        })
    }

    /// World pose and velocity of obstacle `i` at the current time.
    pub fn obstacle_state(&self, i: usize) -> (Pose, Vector3<f64>) {
        let o = &self.obstacles[i];
        o.path.pose(&o.obstacle.pose, self.t_s)
    }

    /// The obstacles at the current time, prepared for distance queries.
    pub fn obstacle_set(&self) -> &ObstacleSet {
        &self.set
    }

    /// Move the prepared obstacles to their poses at the current time.
    pub fn sync_obstacles(&mut self) -> Result<(), WorldError> {
        for i in 0..self.obstacles.len() {
            let (pose, velocity_m_s) = self.obstacle_state(i);
            self.set.set_pose(i, &pose)?;
            self.set.set_velocity(i, &velocity_m_s)?;
        }
        self.set.refit();
        Ok(())
    }

    /// Advance by `dt_s` with the arms' current commands.
    pub fn step(&mut self, dt_s: f64) -> Result<(), WorldError> {
        self.sync_obstacles()?;
        self.compute_contacts();
        for (a, arm) in self.arms.iter_mut().enumerate() {
            let n = arm.model.dof();
            if let Some((index, value)) = arm.command.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(WorldError::NonFiniteCommand { arm: a, index, value: *value });
            }
            let model = &arm.model;
            let data = &mut arm.data;
            match arm.mode {
                ControlMode::Torque => arm.tau.copy_from(&arm.command),
                ControlMode::Velocity | ControlMode::Hold => {
                    // τ = H K (q̇_cmd − q̇) + h + g
                    model.forward_kinematics(data, arm.state.q.as_slice());
                    model.update_inertias(data);
                    model.crba(data);
                    let zeros = [0.0; crate::model::MAX_DOF];
                    model.rnea(data, arm.state.qd.as_slice(), &zeros[..n], crate::dynamics::Gravity::On, None);
                    let k = self.params.velocity_gain_1_s;
                    let hold = arm.mode == ControlMode::Hold;
                    for i in 0..n {
                        arm.tau[i] = data.tau[i];
                        for j in 0..n {
                            let target = if hold { 0.0 } else { arm.command[j] };
                            arm.tau[i] += data.mass_matrix[(i, j)] * k * (target - arm.state.qd[j]);
                        }
                    }
                }
            }
            for (i, j) in model.joints.iter().enumerate() {
                let lim = j.limits.tau_max_nm;
                arm.tau[i] = arm.tau[i].clamp(-lim, lim);
            }
            arm.applied_torque.copy_from(&arm.tau);
            arm.integrator
                .step(model, data, &mut arm.state, arm.tau.as_slice(), Some(&arm.link_force), dt_s)
                .map_err(|source| WorldError::Dynamics { arm: a, source })?;
            if !arm.state.q.iter().chain(arm.state.qd.iter()).all(|x| x.is_finite()) {
                return Err(WorldError::NonFiniteState { arm: a });
            }
            model.forward_kinematics(data, arm.state.q.as_slice());
            arm.geometry.update(data);
        }
        self.t_s += dt_s;
        self.sync_obstacles()
    }

    /// Contact forces from the current geometry (held over the next step).
    fn compute_contacts(&mut self) {
        self.contacts.clear();
        self.sensor_force_n = Vector3::zeros();
        let p = self.params;
        for a in 0..self.arms.len() {
            let arm = &mut self.arms[a];
            arm.link_force.iter_mut().for_each(|f| *f = Force::ZERO);
            arm.bumpers.iter_mut().for_each(|b| *b = [false; 2]);
            arm.link_contact_n.iter_mut().for_each(|f| *f = 0.0);
        }
        for a in 0..self.arms.len() {
            self.prox.clear();
            arm_obstacle_proximities(&self.arms[a].geometry, &self.set, 0.0, &mut self.prox);
            for b in 0..self.arms.len() {
                if b != a {
                    arm_arm_proximities(&self.arms[a].geometry, &self.arms[b].geometry, 0.0, &mut self.prox);
                }
            }
            for k in 0..self.prox.len() {
                let pr = self.prox[k];
                if pr.distance_m >= 0.0 {
                    continue;
                }
                let depth = -pr.distance_m;
                let point = (pr.point_robot + pr.point_other) * 0.5;
                // Relative normal velocity (other minus robot) along n: δ̇.
                let (v_other, sensor) = match pr.other {
                    Other::Obstacle(i) => {
                        let (_, v) = self.obstacle_state(i);
                        (v, self.obstacles[i].force_sensor)
                    }
                    Other::Link(_) => (Vector3::zeros(), false),
                };
                let arm = &self.arms[a];
                let v_robot = arm.model.velocity_at(&arm.data, pr.link, &point, arm.state.qd.as_slice());
                let depth_rate = (v_other - v_robot).dot(&pr.normal);
                let f = (p.stiffness_n_m * depth + p.damping_n_s_m * depth_rate).max(0.0);
                if f <= 0.0 {
                    continue;
                }
                let force = pr.normal * f;
                let arm = &mut self.arms[a];
                arm.link_force[pr.link] = arm.link_force[pr.link].add(&Force::at_point(&force, &point));
                if f > arm.link_contact_n[pr.link] {
                    arm.link_contact_n[pr.link] = f;
                    arm.link_contact_point[pr.link] = point;
                }
                if f >= p.bumper_threshold_n {
                    let side = link_side(&arm.geometry, pr.link, &pr.normal);
                    arm.bumpers[pr.link][side] = true;
                }
                if sensor {
                    self.sensor_force_n -= force;
                }
                if self.contacts.len() < self.contacts.capacity() {
                    self.contacts.push(ContactInfo {
                        arm: a,
                        link: pr.link,
                        other: pr.other,
                        point,
                        force_n: force,
                        depth_m: depth,
                    });
                }
            }
        }
    }
}

/// Which bumper a contact with normal `n` (pointing at the robot) presses: 0 = the left
/// side of the link (seen along the link in the x–y plane), 1 = the right side.
pub fn link_side(geometry: &ArmGeometry, link: usize, normal: &Vector3<f64>) -> usize {
    let (a, b) = geometry.link_segment(link);
    let u = b - a;
    let left = Vector3::z().cross(&u);
    // The obstacle is on the left when the force on the robot points to the right.
    if normal.dot(&left) < 0.0 { 0 } else { 1 }
}
