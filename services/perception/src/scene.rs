//! The scene perception reports: a scenario's obstacles (static or on scripted paths), its
//! task paths ([`scenario::path`]), its person ([`HumanCell`]: a capture or a live source,
//! imitation targets, limbs as obstacles) and, with a `[camera]` or a device, what a camera
//! sees of the obstacles ([`CameraCell`]: rendered, recorded or live frames). Pure: time and
//! states in, `protocol` messages out. The order of one state's calls is
//! [`crate::PerceptionCore`]'s, the one both the service and the in-process cell run.

use nalgebra::{Matrix3, UnitQuaternion};
use protocol::{ObstacleMsg, ObstacleSet, ShapeMsg, Skeleton, TargetKind, TaskTargetMsg, ns_of_s};
use sim::world::WorldObstacle;

use scenario::{Reference, TaskPath};

use crate::{CameraCell, HumanCell};

/// The obstacles, task paths, person and camera perception reports from.
#[derive(Debug)]
pub struct Scene {
    obstacles: Vec<WorldObstacle>,
    tasks: Vec<TaskPath>,
    human: Option<HumanCell>,
    camera: Option<CameraCell>,
}

/// Quaternion (x, y, z, w) of a rotation matrix.
pub fn quaternion_xyzw(r: &Matrix3<f64>) -> [f64; 4] {
    protocol::orientation::xyzw(&UnitQuaternion::from_matrix(r))
}

impl Scene {
    /// A scene of `obstacles` and one task path per arm.
    pub fn new(obstacles: Vec<WorldObstacle>, tasks: Vec<TaskPath>) -> Self {
        Self { obstacles, tasks, human: None, camera: None }
    }

    /// The camera the obstacles are seen through, if any.
    pub fn camera(&mut self) -> Option<&mut CameraCell> {
        self.camera.as_mut()
    }

    /// See the obstacles through `camera` from now on (`None`: report the script).
    pub fn set_camera(&mut self, camera: Option<CameraCell>) {
        self.camera = camera;
    }

    /// The state of arm `arm` (the camera's robot self-filter and occlusion follow it).
    pub fn set_state(&mut self, arm: usize, q_rad: &[f64]) {
        if let Some(c) = &mut self.camera {
            c.set_state(arm, q_rad);
        }
    }

    /// The person, if the scenario has one (or an arm imitates).
    pub fn human(&mut self) -> Option<&mut HumanCell> {
        self.human.as_mut()
    }

    /// The person comes from a live source (another capture, a tracker, a camera): the
    /// scenario capture's limbs (the obstacles on sampled paths) are no longer reported, the
    /// live person's are, with `limbs` (the scenario's `[human.limbs]`), if any.
    pub fn go_live(&mut self, limbs: Option<human::limbs::LimbParams>) {
        self.obstacles.retain(|o| !matches!(o.path, sim::world::ObstaclePath::Sampled(_)));
        self.human_or_insert().set_limbs(limbs);
    }

    /// The person, made bare ([`HumanCell::bare`]) when there was none.
    pub fn human_or_insert(&mut self) -> &mut HumanCell {
        self.human.get_or_insert_with(HumanCell::bare)
    }

    /// Play the scenario's capture at `t_s`: the person's skeleton then, for publication.
    pub fn play(&mut self, t_s: f64) -> Option<&Skeleton> {
        self.human.as_mut()?.play(t_s)
    }

    /// The scripted obstacles at `t_s` (the truth a camera sees), without the person's limbs.
    pub fn script(&self, t_s: f64) -> Vec<ObstacleMsg> {
        self.obstacles
            .iter()
            .map(|o| {
                let (pose, vel) = o.path.pose(&o.obstacle.pose, t_s);
                ObstacleMsg {
                    id: o.obstacle.id,
                    shape: ShapeMsg::from(&o.obstacle.shape),
                    position_m: pose.p.into(),
                    orientation_xyzw: quaternion_xyzw(&pose.r),
                    velocity_m_s: vel.into(),
                }
            })
            .collect()
    }

    /// The obstacles at `t_s` (the person's limbs among them when the scenario asks), as
    /// the camera sees them when there is one.
    pub fn obstacles(&mut self, t_s: f64) -> ObstacleSet {
        let mut list = self.script(t_s);
        if let Some(h) = &self.human {
            h.limbs(&mut list);
        }
        if let Some(c) = &mut self.camera {
            return c.observe(t_s, &list).clone();
        }
        ObstacleSet::new(ns_of_s(t_s), "scenario", list)
    }

    /// The task target of arm `arm` at `t_s` (an imitating arm's from the person).
    pub fn target(&mut self, arm: usize, t_s: f64) -> TaskTargetMsg {
        if let Some(t) = self.human.as_mut().and_then(|h| h.target(arm, t_s)) {
            return t;
        }
        let target = match self.tasks.get(arm).map(|p| p.sample(t_s)) {
            Some(Reference::Cartesian(x, v, a)) => {
                TargetKind::Cartesian { x_m: x.into(), xd_m_s: v.into(), xdd_m_s2: a.into() }
            }
            Some(Reference::Joint(q, qd, n)) => {
                TargetKind::Joint { q_rad: q[..n].to_vec(), qd_rad_s: qd[..n].to_vec() }
            }
            Some(Reference::None) | None => TargetKind::None,
        };
        TaskTargetMsg::new(ns_of_s(t_s), target)
    }

    /// The scene of a scenario's set-up (its `[camera]`, if any, watching its arms).
    pub fn of(scenario: &scenario::Scenario, setup: &scenario::Setup) -> Result<Self, String> {
        let camera = match &scenario.camera {
            Some(spec) => {
                Some(CameraCell::of(spec, &setup.models).map_err(|e| format!("{}: [camera] {e}", scenario.name))?)
            }
            None => None,
        };
        Ok(Self { human: HumanCell::of(setup), camera, ..Self::new(setup.obstacles.clone(), setup.tasks.clone()) })
    }

    /// Number of arms with a task.
    pub fn arms(&self) -> usize {
        self.tasks.len()
    }
}
