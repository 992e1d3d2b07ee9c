//! What a run produces: summary [`Metrics`] (`metrics.json`), the time [`Series`] the plots
//! draw, and the [`RunResult`] that holds both.

use nalgebra::Vector3;
use serde::Serialize;
use sim::distance::Obstacle;

use crate::spec::Scenario;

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
    /// Steps whose quadratic program did not solve (each held its arm), all arms: the QP
    /// baseline's every step, and the escape after an abort of EX, AP, PT and VF (absent for
    /// CF and TF, which solve none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub solver_failures: Option<u64>,
    /// Smallest distance between the two arms of the dual cell (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_inter_arm_distance_m: Option<f64>,
    /// Imitation (arms whose task is `imitate`): RMS of the joint error ‖q_d − q‖ (rad) over
    /// the arm-steps at which that arm's avoidance is inactive (every activation 0).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub imitation_error_rms_rad: Option<f64>,
    /// Imitation: the largest joint error ‖q_d − q‖ (rad), avoidance active or not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub imitation_error_max_rad: Option<f64>,
    /// Imitation: the fraction of control steps at which some arm's avoidance is active.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub avoidance_active_fraction: Option<f64>,
    /// With a `[camera]`: the fewest obstacles a controller avoided at once (from 0.1 s on,
    /// after the camera's first frames).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub perceived_obstacles_min: Option<u32>,
    /// With a `[camera]`: the most obstacles a controller avoided at once.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub perceived_obstacles_max: Option<u32>,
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
