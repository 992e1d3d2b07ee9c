//! From a scenario to what the services step: the robot cell, the simulated world (arms at
//! their start configurations, obstacles on their paths, contact model), the arm models the
//! controllers use (with the scenario's mass and torque-limit scaling), the obstacles
//! perception reports and the task paths.

use nalgebra::Vector3;
use sim::ArmModel;
use sim::distance::{Obstacle, Shape};
use sim::ik::{IkParams, solve_ik};
use sim::world::{ContactParams, ControlMode, ObstaclePath, SampledPath, World, WorldArm, WorldError, WorldObstacle};

use crate::path::{Reference, TaskPath};
use crate::spec::{PathSpec, Scenario, ScenarioError};

/// The pieces of a scenario, ready to be stepped.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The simulated world at t = 0.
    pub world: World,
    /// Per arm, the model as simulated and controlled (scaled masses and torque limits).
    pub models: Vec<ArmModel>,
    /// The obstacles with their scripted paths (what scenario perception reports).
    pub obstacles: Vec<WorldObstacle>,
    /// Per arm, the task path.
    pub tasks: Vec<TaskPath>,
    /// The person: the capture's player and the mapping's parameters.
    pub human: Option<HumanSetup>,
}

/// The person of a scenario, ready to play.
#[derive(Debug, Clone)]
pub struct HumanSetup {
    /// The capture.
    pub player: human::BvhPlayer,
    /// Robustness of the imitation.
    pub imitation: human::ImitationParams,
    /// Limbs as obstacles.
    pub limbs: Option<human::limbs::LimbParams>,
}

impl Setup {
    /// Arm names (key chunks of the topics).
    pub fn arm_names(&self) -> Vec<String> {
        self.models.iter().map(|m| m.name.clone()).collect()
    }
}

/// Why a scenario cannot be set up.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// Bad scenario.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The world refused the scenario (e.g. a bad obstacle).
    #[error("{scenario}: {source}")]
    World {
        /// Scenario.
        scenario: String,
        /// Cause.
        #[source]
        source: WorldError,
    },
}

fn path_of(p: &PathSpec) -> ObstaclePath {
    match *p {
        PathSpec::Static => ObstaclePath::Static,
        PathSpec::Linear { velocity_m_s } => ObstaclePath::Linear { velocity_m_s: Vector3::from(velocity_m_s) },
        PathSpec::Oscillate { amplitude_m, period_s } => {
            ObstaclePath::Oscillate { amplitude_m: Vector3::from(amplitude_m), period_s }
        }
        PathSpec::Circle { radius_m, period_s } => ObstaclePath::Circle { radius_m, period_s },
    }
}

/// The person's limbs over `duration_s` of the capture, as world obstacles on sampled paths
/// (one sample per capture frame): the simulator's contacts and the recorded distances see
/// the person like any scripted obstacle, and perception reports them.
fn limb_obstacles(mut player: human::BvhPlayer, p: &human::limbs::LimbParams, duration_s: f64) -> Vec<WorldObstacle> {
    let dt = player.frame_period_s();
    let n = (duration_s / dt).ceil() as usize + 1;
    let mut samples: Vec<Vec<human::limbs::Limb>> = Vec::with_capacity(n);
    for k in 0..n {
        let Some(sk) = player.skeleton(k as f64 * dt, 0) else { break };
        samples.push(human::limbs::limbs(&sk, p));
    }
    let Some(first) = samples.first() else { return Vec::new() };
    first
        .iter()
        .enumerate()
        .map(|(j, l)| {
            let pose =
                |l: &human::limbs::Limb| sim::Pose { r: l.rotation.to_rotation_matrix().into_inner(), p: l.center_m };
            let poses: Vec<sim::Pose> = samples.iter().filter_map(|s| s.get(j)).map(pose).collect();
            WorldObstacle {
                obstacle: Obstacle {
                    id: l.id,
                    shape: Shape::Capsule { half_length_m: l.half_length_m, radius_m: l.radius_m },
                    pose: pose(l),
                },
                path: ObstaclePath::Sampled(std::sync::Arc::new(SampledPath { dt_s: dt, poses, looping: false })),
                force_sensor: false,
            }
        })
        .collect()
}

/// Set `scenario` up: validate it, scale the models, put every arm on the start of its
/// path (IK for Cartesian tasks with `solve_ik`), place the obstacles.
pub fn build(scenario: &Scenario) -> Result<Setup, SetupError> {
    scenario.validate()?;
    let cell = scenario.cell()?;
    let params = &scenario.controller;
    let invalid = |message: String| ScenarioError::Invalid { scenario: scenario.name.clone(), message };
    let mode = if params.method.is_torque_level() { ControlMode::Torque } else { ControlMode::Velocity };
    let mut models = Vec::new();
    let mut world_arms = Vec::new();
    for (spec, model) in scenario.arms.iter().zip(&cell.arms) {
        let mut model = model.clone();
        for j in &mut model.joints {
            j.limits.tau_max_nm *= spec.torque_limit_scale;
        }
        for l in &mut model.links {
            l.inertial.mass_kg *= spec.mass_scale;
            l.inertial.inertia_kgm2 *= spec.mass_scale;
        }
        let task_dim = avoidance::Controller::new(model.clone(), params.clone())
            .map_err(|e| invalid(format!("[controller] {e}")))?
            .task_dim();
        let mut q0 = spec.q0_rad.clone();
        if spec.solve_ik
            && let Reference::Cartesian(x, _, _) = spec.task.sample(0.0)
        {
            let err = solve_ik(&model, &mut q0, &x, task_dim, &IkParams::default());
            if err > 1e-6 {
                return Err(invalid(format!("the path start {x:?} is out of reach (IK error {err:.3e} m)")).into());
            }
        }
        world_arms.push(WorldArm::new(model.clone(), &q0, mode));
        models.push(model);
    }
    let human = match &scenario.human {
        None => None,
        Some(h) => Some(HumanSetup {
            player: h.player(scenario.dir.as_deref()).map_err(|e| invalid(format!("[human] {e}")))?,
            imitation: h.imitation,
            limbs: h.limbs,
        }),
    };
    let mut obstacles: Vec<WorldObstacle> = scenario
        .obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| WorldObstacle {
            obstacle: Obstacle {
                id: o.id.unwrap_or(i as u32),
                shape: Shape::from(&o.shape),
                pose: sim::Pose {
                    r: sim::Pose::rotation_rpy(o.rpy_rad[0], o.rpy_rad[1], o.rpy_rad[2]),
                    p: Vector3::from(o.position_m),
                },
            },
            path: path_of(&o.path),
            force_sensor: o.force_sensor,
        })
        .collect();
    if let Some(h) = &human
        && let Some(p) = &h.limbs
    {
        obstacles.extend(limb_obstacles(h.player.clone(), p, scenario.duration_s));
    }
    let c = &scenario.contact;
    let contact = ContactParams {
        stiffness_n_m: c.stiffness_n_m,
        damping_n_s_m: c.damping_n_s_m,
        bumper_threshold_n: c.bumper_threshold_n,
        velocity_gain_1_s: c.velocity_gain_1_s,
    };
    let world = World::new(world_arms, obstacles.clone(), contact)
        .map_err(|source| SetupError::World { scenario: scenario.name.clone(), source })?;
    let tasks = scenario.arms.iter().map(|a| a.task.clone()).collect();
    Ok(Setup { world, models, obstacles, tasks, human })
}
