//! Metrics and time series of a run, fed step by step. The in-process runner and the
//! simulator service feed it the same observations in the same order, so a lockstep run
//! over the bus writes the same `metrics.json` as `veer scenario run`.

use nalgebra::Vector3;
use protocol::{ArmCommand, ControllerStatus};
use sim::ArmData;
use sim::ArmModel;
use sim::distance::{ArmGeometry, Obstacle, Other, Proximity, arm_arm_proximities, arm_obstacle_proximities};
use sim::world::{World, WorldArm};

use crate::metrics::{Metrics, Series, Snapshot, StepTime};
use crate::spec::Scenario;

/// What one arm's controller did in one control step.
#[derive(Debug, Clone, Copy)]
pub struct ArmObservation<'a> {
    /// Arm index.
    pub arm: usize,
    /// The controller's status.
    pub status: &'a ControllerStatus,
    /// Its command.
    pub cmd: &'a ArmCommand,
    /// End-effector position (m).
    pub ee_m: Vector3<f64>,
    /// Desired end-effector position (Cartesian tasks).
    pub target_m: Option<Vector3<f64>>,
    /// Controller compute time (µs, wall clock).
    pub step_us: f64,
}

/// Accumulates [`Metrics`] and [`Series`].
#[derive(Debug, Clone)]
pub struct Recorder {
    scenario: Scenario,
    series: Series,
    per_link: Vec<f64>,
    min_inter: f64,
    max_err: f64,
    sum_err2: f64,
    max_force: f64,
    max_sensor: f64,
    contact_time: f64,
    impulse: f64,
    abort_time: Option<f64>,
    /// Per arm, the last status's `solver_failures` (a count since the start).
    solver_failures: Vec<u64>,
    step_times: Vec<f64>,
    prev_cmd: Option<Vec<f64>>,
    max_jump: f64,
    jumps_over: usize,
    next_snapshot: f64,
    prox: Vec<Proximity>,
    // Per step, filled by `control`, flushed by `end_step`.
    step_min: f64,
    force: f64,
    sensor: f64,
    step_err: f64,
    step_act: f64,
    step_us: f64,
    steps: usize,
    arms: usize,
    /// Per arm, whether its task is to imitate a person.
    imitating: Vec<bool>,
    imitation: Imitation,
    /// Fewest and most obstacles a controller avoided at once, from `PERCEIVED_AFTER_S` on.
    perceived: Option<(u32, u32)>,
}

/// A camera reports its first obstacles after two frames: the perceived counts start here.
const PERCEIVED_AFTER_S: f64 = 0.1;

/// The imitation metrics' sums.
#[derive(Debug, Clone, Copy, Default)]
struct Imitation {
    sum_err2_free: f64,
    samples_free: usize,
    max_err: f64,
    active_steps: usize,
}

fn chain_points(model: &ArmModel, d: &ArmData) -> Vec<Vector3<f64>> {
    let mut pts = vec![model.base.p];
    pts.extend(d.link_pose.iter().map(|p| p.p));
    pts.push(d.ee_pose.p);
    pts
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let k = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[k.min(sorted.len() - 1)]
}

impl Recorder {
    /// A recorder for `scenario` on `world`.
    pub fn new(scenario: &Scenario, world: &World) -> Self {
        let steps = scenario.steps();
        let arms = world.arms.len();
        let links = world.arms.iter().map(|a| a.model.dof()).sum();
        Self {
            scenario: scenario.clone(),
            series: Series {
                ee_path: vec![Vec::with_capacity(steps); arms],
                target_path: vec![Vec::with_capacity(steps); arms],
                ..Series::default()
            },
            per_link: vec![f64::INFINITY; links],
            min_inter: f64::INFINITY,
            max_err: 0.0,
            sum_err2: 0.0,
            max_force: 0.0,
            max_sensor: 0.0,
            contact_time: 0.0,
            impulse: 0.0,
            abort_time: None,
            solver_failures: vec![0; arms],
            step_times: Vec::with_capacity(steps),
            prev_cmd: None,
            max_jump: 0.0,
            jumps_over: 0,
            next_snapshot: 0.0,
            prox: Vec::with_capacity(1024),
            step_min: f64::INFINITY,
            force: 0.0,
            sensor: 0.0,
            step_err: 0.0,
            step_act: 0.0,
            step_us: 0.0,
            steps: 0,
            arms,
            imitating: scenario.arms.iter().map(|a| matches!(a.task, crate::TaskPath::Imitate { .. })).collect(),
            imitation: Imitation::default(),
            perceived: None,
        }
    }

    /// Observe the world at control step `k` (time `t_s`), before the controllers act.
    pub fn measure(&mut self, k: usize, t_s: f64, world: &World) {
        let dt = self.scenario.dt_s();
        let geoms: Vec<&ArmGeometry> = world.arms.iter().map(WorldArm::geometry).collect();
        self.step_min = f64::INFINITY;
        let mut offset = 0;
        for (a, g) in geoms.iter().enumerate() {
            self.prox.clear();
            arm_obstacle_proximities(g, world.obstacle_set(), 1e3, &mut self.prox);
            for p in &self.prox {
                if let Other::Obstacle(_) = p.other {
                    self.per_link[offset + p.link] = self.per_link[offset + p.link].min(p.distance_m);
                    self.step_min = self.step_min.min(p.distance_m);
                }
            }
            offset += world.arms[a].model.dof();
        }
        if geoms.len() == 2 {
            self.prox.clear();
            arm_arm_proximities(geoms[0], geoms[1], 1e3, &mut self.prox);
            let d = self.prox.iter().map(|p| p.distance_m).fold(f64::INFINITY, f64::min);
            self.min_inter = self.min_inter.min(d);
            self.series.inter_arm_m.push(d);
        }
        self.force = world.contacts.iter().map(|c| c.force_n.norm()).sum();
        self.sensor = world.sensor_force_n.norm();
        if k > 0 {
            self.max_force = self.max_force.max(self.force);
            self.max_sensor = self.max_sensor.max(self.sensor);
            if !world.contacts.is_empty() {
                self.contact_time += dt;
            }
            self.impulse += self.force * dt;
        }
        if t_s + 1e-12 >= self.next_snapshot {
            self.next_snapshot += self.scenario.plot.snapshot_every_s;
            self.series.snapshots.push(Snapshot {
                t_s,
                arms: world.arms.iter().map(|a| chain_points(&a.model, a.data())).collect(),
                obstacles: (0..world.obstacles.len())
                    .map(|i| Obstacle { pose: world.obstacle_state(i).0, ..world.obstacles[i].obstacle.clone() })
                    .collect(),
            });
        }
        self.step_err = 0.0;
        self.step_act = 0.0;
        self.step_us = 0.0;
    }

    /// Observe what the controller of one arm did at time `t_s`.
    pub fn control(&mut self, t_s: f64, o: &ArmObservation<'_>) {
        let ArmObservation { arm, status, cmd, ee_m, target_m, step_us } = *o;
        if let Some(x) = target_m {
            self.series.target_path[arm].push(x);
        }
        self.series.ee_path[arm].push(ee_m);
        self.step_err = self.step_err.max(status.tracking_error);
        let act = status.critical.iter().map(|c| c.activation).fold(0.0, f64::max);
        self.step_act = self.step_act.max(act);
        if self.imitating.get(arm).copied().unwrap_or(false) {
            let im = &mut self.imitation;
            im.max_err = im.max_err.max(status.tracking_error);
            if act <= 0.0 {
                im.sum_err2_free += status.tracking_error * status.tracking_error;
                im.samples_free += 1;
            }
        }
        self.step_us += step_us;
        if self.scenario.camera.is_some() && t_s >= PERCEIVED_AFTER_S {
            let n = status.obstacles;
            self.perceived = Some(self.perceived.map_or((n, n), |(lo, hi)| (lo.min(n), hi.max(n))));
        }
        if status.aborted && self.abort_time.is_none() {
            self.abort_time = Some(t_s);
        }
        if let Some(f) = self.solver_failures.get_mut(arm) {
            *f = (*f).max(u64::from(status.solver_failures));
        }
        if arm == 0 && !self.scenario.controller.method.is_torque_level() {
            let v = cmd.values.clone();
            if let Some(prev) = &self.prev_cmd {
                let jump = prev.iter().zip(&v).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                self.max_jump = self.max_jump.max(jump);
                if jump > 1.0 {
                    self.jumps_over += 1;
                }
            }
            self.series.command_arm0.push(v.clone());
            self.prev_cmd = Some(v);
        }
    }

    /// Close control step at `t_s` (after every arm's [`Recorder::control`]).
    pub fn end_step(&mut self, t_s: f64) {
        self.step_times.push(self.step_us);
        self.max_err = self.max_err.max(self.step_err);
        self.sum_err2 += self.step_err * self.step_err;
        let s = &mut self.series;
        s.t_s.push(t_s);
        s.min_distance_m.push(self.step_min);
        s.tracking_error.push(self.step_err);
        s.contact_force_n.push(self.force);
        s.sensor_force_n.push(self.sensor);
        s.activation.push(self.step_act);
        if self.step_act > 0.0 {
            self.imitation.active_steps += 1;
        }
        self.steps += 1;
    }

    /// The metrics and series.
    pub fn finish(mut self) -> (Metrics, Series) {
        self.step_times.sort_by(f64::total_cmp);
        let finite = |v: f64| if v.is_finite() { Some(v) } else { None };
        let overall = self.per_link.iter().copied().fold(f64::INFINITY, f64::min);
        let method = self.scenario.controller.method;
        let metrics = Metrics {
            scenario: self.scenario.name.clone(),
            method: method.label().into(),
            steps: self.steps,
            duration_s: self.scenario.duration_s,
            min_distance_m: finite(overall),
            min_distance_per_link_m: self.per_link.iter().map(|v| finite(*v)).collect(),
            max_tracking_error_m: self.max_err,
            rms_tracking_error_m: (self.sum_err2 / self.steps.max(1) as f64).sqrt(),
            max_contact_force_n: self.max_force,
            max_sensor_force_n: self.max_sensor,
            contact_time_s: self.contact_time,
            contact_impulse_n_s: self.impulse,
            mean_contact_force_n: if self.contact_time > 0.0 { self.impulse / self.contact_time } else { 0.0 },
            aborted: self.abort_time.is_some(),
            abort_time_s: self.abort_time,
            max_command_jump_rad_s: if method.is_torque_level() { None } else { Some(self.max_jump) },
            command_jumps_over_1_rad_s: if method.is_torque_level() { None } else { Some(self.jumps_over) },
            step_time_us: StepTime {
                p50: percentile(&self.step_times, 0.5),
                p99: percentile(&self.step_times, 0.99),
                max: self.step_times.last().copied().unwrap_or(0.0),
            },
            // CF and TF solve no QP (no escape: they sense no distance); the others may.
            solver_failures: (!matches!(method, avoidance::Method::Cf | avoidance::Method::Tf))
                .then(|| self.solver_failures.iter().sum()),
            min_inter_arm_distance_m: if self.arms == 2 { finite(self.min_inter) } else { None },
            imitation_error_rms_rad: None,
            imitation_error_max_rad: None,
            avoidance_active_fraction: None,
            perceived_obstacles_min: self.perceived.map(|p| p.0),
            perceived_obstacles_max: self.perceived.map(|p| p.1),
        };
        let metrics = if self.imitating.iter().any(|&b| b) {
            let im = self.imitation;
            Metrics {
                imitation_error_rms_rad: Some((im.sum_err2_free / im.samples_free.max(1) as f64).sqrt()),
                imitation_error_max_rad: Some(im.max_err),
                avoidance_active_fraction: Some(im.active_steps as f64 / self.steps.max(1) as f64),
                ..metrics
            }
        } else {
            metrics
        };
        (metrics, self.series)
    }
}
