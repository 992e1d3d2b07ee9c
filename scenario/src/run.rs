//! Headless scenario runs in simulated time: the `sim` world as the plant, one
//! `controller::Controller` per arm, metrics and time series for the plots.

use std::time::Instant;

use controller::ControlCore;
use nalgebra::{Matrix6xX, Vector3};
use perception::{Reference, ScenarioSource};
use serde::Serialize;
use sim::distance::{Obstacle, Shape};
use sim::world::{ContactParams, ControlMode, ObstaclePath, World, WorldArm, WorldObstacle};
use sim::{ArmData, ArmModel, Cell};
use simulator::SimCore;

use crate::record::{ArmObservation, Recorder};
use crate::spec::{PathSpec, Scenario, ScenarioError, ShapeSpec};

/// Step-time percentiles (µs of wall clock for all arms' controller steps of one period).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct StepTime {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

/// What `metrics.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    /// Scenario name.
    pub scenario: String,
    /// Method label (EX, AP, PT, CF, TF, VF).
    pub method: String,
    /// Control steps run.
    pub steps: usize,
    /// Simulated duration (s).
    pub duration_s: f64,
    /// Smallest signed distance between any link and any obstacle (m); negative when
    /// penetrating; null without obstacles.
    pub min_distance_m: Option<f64>,
    /// Per link (arm 0 first), the smallest distance to any obstacle (m).
    pub min_distance_per_link_m: Vec<Option<f64>>,
    /// Largest task tracking error (m; rad for joint-space tasks) over all arms.
    pub max_tracking_error_m: f64,
    /// RMS task tracking error.
    pub rms_tracking_error_m: f64,
    /// Largest total contact force on the arms (N).
    pub max_contact_force_n: f64,
    /// Largest force-sensor reading (N).
    pub max_sensor_force_n: f64,
    /// Time with any contact (s).
    pub contact_time_s: f64,
    /// Time integral of the total contact force (N·s).
    pub contact_impulse_n_s: f64,
    /// Mean total contact force while in contact (N).
    pub mean_contact_force_n: f64,
    /// Whether any arm's task was aborted.
    pub aborted: bool,
    /// Time of the first abort (s).
    pub abort_time_s: Option<f64>,
    /// Largest jump of a commanded joint velocity between two control steps (rad/s);
    /// velocity-level methods only.
    pub max_command_jump_rad_s: Option<f64>,
    /// Control steps at which some commanded joint velocity jumps by more than 1 rad/s
    /// (velocity-level methods only): a count of discontinuities.
    pub command_jumps_over_1_rad_s: Option<usize>,
    /// Controller compute time per control period (µs, wall clock).
    pub step_time_us: StepTime,
    /// Smallest distance between the two arms of the dual cell (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_inter_arm_distance_m: Option<f64>,
}

/// One sampled configuration for the plots.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// Time (s).
    pub t_s: f64,
    /// Per arm, the chain of points base → joints → end effector (m).
    pub arms: Vec<Vec<Vector3<f64>>>,
    /// Obstacles at that time.
    pub obstacles: Vec<Obstacle>,
}

/// Time series of a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Series {
    /// Time of each control step (s).
    pub t_s: Vec<f64>,
    /// Per step, the smallest link–obstacle distance (m).
    pub min_distance_m: Vec<f64>,
    /// Per step, the inter-arm distance (m) (dual cell).
    pub inter_arm_m: Vec<f64>,
    /// Per step, the largest tracking error over the arms.
    pub tracking_error: Vec<f64>,
    /// Per step, total contact force (N).
    pub contact_force_n: Vec<f64>,
    /// Per step, force-sensor reading (N).
    pub sensor_force_n: Vec<f64>,
    /// Per step, largest activation.
    pub activation: Vec<f64>,
    /// Per arm, end-effector path (m).
    pub ee_path: Vec<Vec<Vector3<f64>>>,
    /// Per arm, desired path (m) (Cartesian tasks).
    pub target_path: Vec<Vec<Vector3<f64>>>,
    /// Configurations sampled every `plot.snapshot_every_s`.
    pub snapshots: Vec<Snapshot>,
    /// Commanded joint velocities of arm 0 per step (velocity methods).
    pub command_arm0: Vec<Vec<f64>>,
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The scenario.
    pub scenario: Scenario,
    /// Summary numbers.
    pub metrics: Metrics,
    /// Time series.
    pub series: Series,
}

/// Why a run stopped.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Bad scenario.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The world failed (state blew up, bad command).
    #[error("{scenario} at t = {t_s:.4} s: {source}")]
    World {
        /// Scenario.
        scenario: String,
        /// Time.
        t_s: f64,
        /// Cause.
        source: sim::world::WorldError,
    },
    /// A controller step failed.
    #[error("{scenario} at t = {t_s:.4} s, arm {arm}: {source}")]
    Control {
        /// Scenario.
        scenario: String,
        /// Time.
        t_s: f64,
        /// Arm.
        arm: usize,
        /// Cause.
        source: controller::CoreError,
    },
    /// The simulator refused a command.
    #[error("{scenario}: {source}")]
    Command {
        /// Scenario.
        scenario: String,
        /// Cause.
        source: simulator::CommandError,
    },
}

fn shape_of(s: &ShapeSpec) -> Shape {
    match s {
        ShapeSpec::Sphere { radius_m } => Shape::Sphere { radius_m: *radius_m },
        ShapeSpec::Capsule { half_length_m, radius_m } => {
            Shape::Capsule { half_length_m: *half_length_m, radius_m: *radius_m }
        }
        ShapeSpec::Box { half_extents_m } => Shape::Box { half_extents_m: Vector3::from(*half_extents_m) },
        ShapeSpec::Hull { points_m } => {
            Shape::ConvexHull { points_m: points_m.iter().map(|p| Vector3::from(*p)).collect() }
        }
    }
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

/// The robot cell of a scenario (with its base poses).
pub fn cell_of(s: &Scenario) -> Result<Cell, ScenarioError> {
    let cell = if s.robot == "dual-lwr" {
        let bases = match &s.bases {
            Some([l, r]) => sim::robots::DualLwrBases { left: l.pose(), right: r.pose() },
            None => sim::robots::DualLwrBases::default(),
        };
        sim::robots::dual_lwr(&bases)
    } else {
        sim::robots::builtin(&s.robot).ok_or_else(|| ScenarioError::Unknown(s.robot.clone()))?
    };
    Ok(cell)
}

/// Damped least-squares IK of the end-effector position onto `x` (rows `m`), from `q`.
pub fn solve_ik(model: &ArmModel, q: &mut [f64], x: &Vector3<f64>, m: usize) -> f64 {
    let n = model.dof();
    let mut d = ArmData::new(model);
    let mut j = Matrix6xX::zeros(n);
    let mut err = f64::INFINITY;
    for _ in 0..500 {
        model.forward_kinematics(&mut d, q);
        let e = x - d.ee_pose.p;
        err = e.rows(0, m).norm();
        if err < 1e-10 {
            break;
        }
        model.ee_jacobian(&d, &mut j);
        let jm = j.rows(0, m).into_owned();
        let jjt = &jm * jm.transpose() + nalgebra::DMatrix::identity(m, m) * 1e-4;
        let Some(inv) = jjt.try_inverse() else { break };
        let dq = jm.transpose() * inv * e.rows(0, m);
        for i in 0..n {
            let lim = &model.joints[i].limits;
            q[i] = (q[i] + 0.5 * dq[i]).clamp(lim.q_min_rad, lim.q_max_rad);
        }
    }
    err
}

/// The pieces of a scenario: the simulated world, one controller core per arm, and the
/// perception source of obstacles and task targets. `veer scenario run` steps them
/// in-process; the services (`veer sim`, `veer control`, `veer perceive`) take one each.
pub fn build(scenario: &Scenario) -> Result<(World, Vec<ControlCore>, ScenarioSource), RunError> {
    scenario.validate()?;
    let cell = cell_of(scenario)?;
    let params = scenario.controller.clone();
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
        let task_dim = controller::Controller::new(model.clone(), params.clone())
            .map_err(|e| ScenarioError::Invalid {
                scenario: scenario.name.clone(),
                message: format!("[controller] {e}"),
            })?
            .task_dim();
        let mut q0 = spec.q0_rad.clone();
        if spec.solve_ik
            && let Reference::Cartesian(x, _, _) = spec.task.sample(0.0)
        {
            let err = solve_ik(&model, &mut q0, &x, task_dim);
            if err > 1e-6 {
                return Err(ScenarioError::Invalid {
                    scenario: scenario.name.clone(),
                    message: format!("the path start {x:?} is out of reach (IK error {err:.3e} m)"),
                }
                .into());
            }
        }
        world_arms.push(WorldArm::new(model.clone(), &q0, mode));
        models.push(model);
    }
    let mut cores = Vec::new();
    for (a, model) in models.iter().enumerate() {
        let others: Vec<ArmModel> =
            models.iter().enumerate().filter(|(b, _)| *b != a).map(|(_, m)| m.clone()).collect();
        let core = ControlCore::new(model.clone(), params.clone(), others).map_err(|e| ScenarioError::Invalid {
            scenario: scenario.name.clone(),
            message: format!("[controller] {e}"),
        })?;
        cores.push(core);
    }
    let obstacles: Vec<WorldObstacle> = scenario
        .obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| WorldObstacle {
            obstacle: Obstacle {
                id: o.id.unwrap_or(i as u32),
                shape: shape_of(&o.shape),
                pose: sim::Pose {
                    r: sim::Pose::rotation_rpy(o.rpy_rad[0], o.rpy_rad[1], o.rpy_rad[2]),
                    p: Vector3::from(o.position_m),
                },
            },
            path: path_of(&o.path),
            force_sensor: o.force_sensor,
        })
        .collect();
    let c = &scenario.contact;
    let contact = ContactParams {
        stiffness_n_m: c.stiffness_n_m,
        damping_n_s_m: c.damping_n_s_m,
        bumper_threshold_n: c.bumper_threshold_n,
        velocity_gain_1_s: c.velocity_gain_1_s,
    };
    let source = ScenarioSource::new(obstacles.clone(), scenario.arms.iter().map(|a| a.task.clone()).collect());
    let world = World::new(world_arms, obstacles, contact).map_err(|source| RunError::World {
        scenario: scenario.name.clone(),
        t_s: 0.0,
        source,
    })?;
    Ok((world, cores, source))
}

/// What a run shows an observer (the viewer bridge): the messages the services would
/// exchange on the bus: obstacles, every arm's target and state, then per arm the
/// controller's status and command, then the contacts.
pub trait Observer {
    /// Perception's obstacles.
    fn obstacles(&mut self, _msg: &protocol::ObstacleSet) {}
    /// An arm's task target.
    fn target(&mut self, _arm: usize, _msg: &protocol::TaskTargetMsg) {}
    /// An arm's state.
    fn state(&mut self, _arm: usize, _msg: &protocol::ArmState) {}
    /// A controller's status (with its compute time).
    fn status(&mut self, _arm: usize, _msg: &protocol::ControllerStatus) {}
    /// A controller's command.
    fn command(&mut self, _arm: usize, _msg: &protocol::ArmCommand) {}
    /// The simulator's contacts and force-sensor reading.
    fn contacts(&mut self, _msg: &protocol::Contacts) {}
}

/// Observes nothing.
impl Observer for () {}

/// Run `scenario` to the end; `progress` is called with the completed fraction now and
/// then.
pub fn run(scenario: &Scenario, progress: impl FnMut(f64)) -> Result<RunResult, RunError> {
    run_observed(scenario, progress, &mut ())
}

/// [`run`], showing every message to `observer`.
pub fn run_observed(
    scenario: &Scenario,
    mut progress: impl FnMut(f64),
    observer: &mut dyn Observer,
) -> Result<RunResult, RunError> {
    let (world, mut cores, source) = build(scenario)?;
    let arms_n = world.arms.len();
    let mut rec = Recorder::new(scenario, &world);
    let mut sim = SimCore::new(world, scenario.control_rate_hz, scenario.substeps);
    let steps = scenario.steps();
    let control_err = |t_s: f64, arm: usize| {
        let name = scenario.name.clone();
        move |source| RunError::Control { scenario: name, t_s, arm, source }
    };
    for k in 0..=steps {
        // Time comes from the state stamp, as it does for the services on the bus.
        let t = sim.t_s();
        rec.measure(k, t, sim.world());
        if k == steps {
            break;
        }
        // Perception, then control: the same messages the services exchange over the bus.
        let obstacles = source.obstacles(t);
        let states: Vec<protocol::ArmState> = (0..arms_n).map(|a| sim.state(a)).collect();
        let targets: Vec<protocol::TaskTargetMsg> = (0..arms_n).map(|a| source.target(a, t)).collect();
        observer.obstacles(&obstacles);
        for a in 0..arms_n {
            observer.target(a, &targets[a]);
            observer.state(a, &states[a]);
        }
        let mut commands = Vec::with_capacity(arms_n);
        for a in 0..arms_n {
            let core = &mut cores[a];
            let target = &targets[a];
            core.on_obstacles(&obstacles).map_err(control_err(t, a))?;
            core.on_target(target).map_err(control_err(t, a))?;
            for (i, b) in (0..arms_n).filter(|&b| b != a).enumerate() {
                core.on_other_state(i, &states[b]).map_err(control_err(t, a))?;
            }
            let started = Instant::now();
            let (cmd, mut status) = core.step(&states[a]).map_err(control_err(t, a))?;
            let elapsed = started.elapsed();
            let step_us = elapsed.as_secs_f64() * 1e6;
            status.compute_time_ns = elapsed.as_nanos() as u64;
            observer.status(a, &status);
            observer.command(a, &cmd);
            let target_m = match target.target {
                protocol::TargetKind::Cartesian { x_m, .. } => Some(Vector3::from(x_m)),
                _ => None,
            };
            let ee_m = sim.world().arms[a].data().ee_pose.p;
            rec.control(t, &ArmObservation { arm: a, status: &status, cmd: &cmd, ee_m, target_m, step_us });
            commands.push(cmd);
        }
        rec.end_step(t);
        observer.contacts(&sim.contacts());
        for (a, cmd) in commands.iter().enumerate() {
            sim.command(a, cmd).map_err(|source| RunError::Command { scenario: scenario.name.clone(), source })?;
        }
        let t_now = sim.world().t_s;
        sim.step().map_err(|source| RunError::World { scenario: scenario.name.clone(), t_s: t_now, source })?;
        if k % 200 == 0 {
            progress(k as f64 / steps as f64);
        }
    }
    progress(1.0);
    let (metrics, series) = rec.finish();
    Ok(RunResult { scenario: scenario.clone(), metrics, series })
}
