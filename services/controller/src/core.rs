//! The controller service's pure core: `protocol` messages in, command and status out.
//! No I/O and no clock: [`crate::run`] wires it to the bus, `veer scenario run` calls it
//! in process, so both compute the same numbers.
//!
//! Safety: perception older than [`ControllerParams::max_perception_age_s`] (default
//! 100 ms, measured in message time) stops the task; avoidance goes on with the last obstacles, and
//! the status says so.

use nalgebra::{Matrix3, Vector3};
use protocol::{
    ArmCommand, ArmState, ControllerStatus, CriticalPointMsg, DropCount, ObstacleSet as ObstacleMsgSet, ShapeMsg,
    TargetKind, TaskTargetMsg,
};
use sim::distance::{ArmGeometry, GeometryError, Obstacle, ObstacleSet, Shape};
use sim::model::MAX_DOF;
use sim::{ArmData, ArmModel, Pose};

use avoidance::{Avoided, ControlError, Controller, ControllerParams, ParamError, StepInput, StepOutput, TaskTarget};

#[derive(Debug, Clone)]
struct OtherArm {
    model: ArmModel,
    data: ArmData,
    seen: bool,
}

/// Why a message was refused by the core.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CoreError {
    /// Obstacle geometry invalid.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// Joint count of a message does not match the arm.
    #[error("{what}: {got} joints, the arm has {expected}")]
    Joints {
        /// Which message.
        what: &'static str,
        /// Its count.
        got: usize,
        /// The arm's.
        expected: usize,
    },
    /// The step failed.
    #[error(transparent)]
    Control(#[from] ControlError),
}

/// The controller of one arm behind `protocol` messages.
#[derive(Debug, Clone)]
pub struct ControlCore {
    controller: Controller,
    obstacles: ObstacleSet,
    shapes: Vec<(u32, ShapeMsg)>,
    obstacles_stamp_ns: Option<u64>,
    /// Stamp of the first state stepped (perception's age counts from it until it arrives).
    first_state_ns: Option<u64>,
    target: TaskTarget,
    target_stamp_ns: Option<u64>,
    others: Vec<OtherArm>,
    other_geometry: Vec<ArmGeometry>,
    out: StepOutput,
    /// Dropped-message counts to report in the status.
    pub dropped: Vec<DropCount>,
    params_rev: u32,
}

fn rotation(q: &[f64; 4]) -> Matrix3<f64> {
    *protocol::orientation::unit_quaternion(q).to_rotation_matrix().matrix()
}

impl ControlCore {
    /// A core for `model` with `params`; `other_models` are the other arms of the cell.
    pub fn new(model: ArmModel, params: ControllerParams, other_models: Vec<ArmModel>) -> Result<Self, ParamError> {
        Ok(Self {
            controller: Controller::new(model, params)?,
            obstacles: ObstacleSet::default(),
            shapes: Vec::new(),
            obstacles_stamp_ns: None,
            first_state_ns: None,
            target: TaskTarget::None,
            target_stamp_ns: None,
            other_geometry: other_models.iter().map(ArmGeometry::new).collect(),
            others: other_models
                .into_iter()
                .map(|m| OtherArm { data: ArmData::new(&m), model: m, seen: false })
                .collect(),
            out: StepOutput::with_capacity(avoidance::MAX_CRITICAL),
            dropped: Vec::new(),
            params_rev: 0,
        })
    }

    /// The controller (parameters live here).
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The controller, to change parameters.
    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.controller
    }

    /// Replace the parameters from the next step on. Accepted changes bump the revision
    /// reported in every status ([`ControllerStatus::params_rev`]); a refused change leaves
    /// parameters and revision as they were.
    pub fn set_params(&mut self, params: ControllerParams) -> Result<u32, ParamError> {
        self.controller.set_params(params)?;
        self.params_rev = self.params_rev.wrapping_add(1);
        Ok(self.params_rev)
    }

    /// Revision of the parameters in force (0 as built).
    pub fn params_rev(&self) -> u32 {
        self.params_rev
    }

    /// The output of the last step.
    pub fn output(&self) -> &StepOutput {
        &self.out
    }

    /// New obstacles. Same ids and shapes as before: poses update without allocation.
    pub fn on_obstacles(&mut self, msg: &ObstacleMsgSet) -> Result<(), CoreError> {
        let same = msg.obstacles.len() == self.shapes.len()
            && msg.obstacles.iter().zip(&self.shapes).all(|(o, (id, s))| o.id == *id && o.shape == *s);
        if !same {
            let list: Vec<Obstacle> = msg
                .obstacles
                .iter()
                .map(|o| Obstacle {
                    id: o.id,
                    shape: Shape::from(&o.shape),
                    pose: Pose { r: rotation(&o.orientation_xyzw), p: Vector3::from(o.position_m) },
                })
                .collect();
            self.obstacles = ObstacleSet::new(&list)?;
            self.shapes = msg.obstacles.iter().map(|o| (o.id, o.shape.clone())).collect();
        } else {
            for (i, o) in msg.obstacles.iter().enumerate() {
                self.obstacles
                    .set_pose(i, &Pose { r: rotation(&o.orientation_xyzw), p: Vector3::from(o.position_m) })?;
            }
            self.obstacles.refit();
        }
        // The velocities perception sent (the script's paths; a camera's tracks): the
        // controller's distance rates are relative to them.
        for (i, o) in msg.obstacles.iter().enumerate() {
            self.obstacles.set_velocity(i, &Vector3::from(o.velocity_m_s))?;
        }
        self.obstacles_stamp_ns = Some(msg.stamp_ns);
        Ok(())
    }

    /// A new task target.
    pub fn on_target(&mut self, msg: &TaskTargetMsg) -> Result<(), CoreError> {
        let n = self.controller.model().dof();
        self.target = match &msg.target {
            TargetKind::Cartesian { x_m, xd_m_s, xdd_m_s2 } => TaskTarget::Cartesian {
                x_m: Vector3::from(*x_m),
                xd_m_s: Vector3::from(*xd_m_s),
                xdd_m_s2: Vector3::from(*xdd_m_s2),
            },
            TargetKind::Joint { q_rad, qd_rad_s } => {
                if q_rad.len() != n {
                    return Err(CoreError::Joints { what: "target", got: q_rad.len(), expected: n });
                }
                let mut q = [0.0; MAX_DOF];
                let mut qd = [0.0; MAX_DOF];
                q[..n].copy_from_slice(q_rad);
                qd[..n].copy_from_slice(qd_rad_s);
                TaskTarget::Joint { q_rad: q, qd_rad_s: qd }
            }
            TargetKind::None => TaskTarget::None,
        };
        self.target_stamp_ns = Some(msg.stamp_ns);
        Ok(())
    }

    /// The state of another arm of the cell (index into `other_models`), for self-collision.
    pub fn on_other_state(&mut self, index: usize, msg: &ArmState) -> Result<(), CoreError> {
        let Some(o) = self.others.get_mut(index) else { return Ok(()) };
        if msg.q_rad.len() != o.model.dof() {
            return Err(CoreError::Joints { what: "other arm state", got: msg.q_rad.len(), expected: o.model.dof() });
        }
        o.model.forward_kinematics(&mut o.data, &msg.q_rad);
        self.other_geometry[index].update(&o.data);
        o.seen = true;
        Ok(())
    }

    /// Whether perception is older than allowed at state time `stamp_ns`. Before the first
    /// obstacles or target arrived, perception is judged from the first state on: it is
    /// stale only once that long has passed without it (at start-up the first states come
    /// before perception's first answer; the task waits, but nothing is reported stale).
    pub fn perception_stale(&self, stamp_ns: u64) -> bool {
        let max_age_ns = protocol::ns_of_s(self.controller.params().max_perception_age_s);
        let first = self.first_state_ns.unwrap_or(stamp_ns);
        let old = |s: Option<u64>| stamp_ns.saturating_sub(s.unwrap_or(first)) > max_age_ns;
        old(self.obstacles_stamp_ns) || old(self.target_stamp_ns)
    }

    /// One control step for `state`: the command answering it, and the status.
    pub fn step(&mut self, state: &ArmState) -> Result<(ArmCommand, ControllerStatus), CoreError> {
        let n = self.controller.model().dof();
        if state.q_rad.len() != n {
            return Err(CoreError::Joints { what: "state", got: state.q_rad.len(), expected: n });
        }
        self.first_state_ns.get_or_insert(state.stamp_ns);
        let stale = self.perception_stale(state.stamp_ns);
        // No task before perception has been heard from (its obstacles may not be known).
        let waiting = self.obstacles_stamp_ns.is_none() || self.target_stamp_ns.is_none();
        let target = if stale || waiting { TaskTarget::None } else { self.target };
        // Other arms count once every one of them has reported a state.
        let others: &[ArmGeometry] = if self.others.iter().all(|o| o.seen) { &self.other_geometry } else { &[] };
        let bumpers: &[[bool; 2]] = &state.bumpers;
        let points = &state.contact_points_m;
        let mut cp = [Vector3::zeros(); MAX_DOF];
        for (k, p) in points.iter().enumerate().take(MAX_DOF) {
            cp[k] = Vector3::from(*p);
        }
        let input = StepInput {
            t_s: protocol::s_of_ns(state.stamp_ns),
            q: &state.q_rad,
            qd: &state.qd_rad_s,
            obstacles: &self.obstacles,
            other_arms: others,
            bumpers,
            contact_points: &cp[..points.len().min(MAX_DOF)],
            target,
        };
        self.controller.step(&input, &mut self.out)?;
        let out = &self.out;
        let cmd = ArmCommand {
            version: protocol::SCHEMA_VERSION,
            seq: state.seq,
            stamp_ns: state.stamp_ns,
            mode: out.mode,
            values: out.command[..n].to_vec(),
        };
        let s = &out.status;
        let status = ControllerStatus {
            version: protocol::SCHEMA_VERSION,
            seq: state.seq,
            stamp_ns: state.stamp_ns,
            method: s.method,
            params_rev: self.params_rev,
            critical: s
                .critical
                .iter()
                .map(|c| CriticalPointMsg {
                    link: c.link as u16,
                    avoided: match c.avoided {
                        Avoided::Obstacle(k) => protocol::Avoided::Obstacle { id: self.obstacles.id(k) },
                        Avoided::ArmLink(a, l) => protocol::Avoided::ArmLink { arm: a as u16, link: l as u16 },
                        Avoided::Bumper(_, side) => protocol::Avoided::Bumper { side: side as u8 },
                    },
                    distance_m: c.distance_m,
                    point_robot_m: c.point_robot.into(),
                    point_other_m: c.point_other.into(),
                    activation: c.activation,
                    alpha_h: c.alpha_h,
                    virtual_force_n: c.virtual_force_n.into(),
                })
                .collect(),
            min_distance_m: if s.min_distance_m.is_finite() { s.min_distance_m } else { f64::MAX },
            tracking_error: s.tracking_error,
            aborted: s.aborted,
            stale_perception: stale,
            compute_time_ns: 0,
            dropped: self.dropped.clone(),
            obstacles: self.obstacles.len() as u32,
            obstacles_stamp_ns: self.obstacles_stamp_ns.unwrap_or(0),
            solver_failures: u32::try_from(self.controller.qp_failures()).unwrap_or(u32::MAX),
        };
        Ok((cmd, status))
    }
}

/// One core per arm of a scenario's cell, each seeing the other arms as obstacles.
pub fn cores(setup: &scenario::Setup, params: &ControllerParams) -> Result<Vec<ControlCore>, ParamError> {
    let models = &setup.models;
    let mut cores = Vec::with_capacity(models.len());
    for (a, model) in models.iter().enumerate() {
        let others: Vec<ArmModel> =
            models.iter().enumerate().filter(|(b, _)| *b != a).map(|(_, m)| m.clone()).collect();
        cores.push(ControlCore::new(model.clone(), params.clone(), others)?);
    }
    Ok(cores)
}
