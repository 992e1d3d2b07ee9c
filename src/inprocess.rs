//! A scenario's whole cell in this process, deterministic: the simulator core as the
//! plant of [`scenario::Stepper`], and an exchange that answers each state as the services
//! would over the bus — perception's obstacles and targets, then each arm's controller core
//! — showing every message to an [`Observer`] (the viewer bridge). `veer scenario run` and
//! the findings use it; the lockstep services reproduce its metrics bit for bit.

use std::time::Instant;

use controller::ControlCore;
use perception::ScenarioSource;
use protocol::{ArmState, TaskTargetMsg};
use scenario::{Answer, BoxError, Exchange, Observer, RunError, RunResult, Scenario, Stepper};
use simulator::SimCore;

/// A controller core refused an input or failed a step.
#[derive(Debug, thiserror::Error)]
#[error("arm {arm}: {source}")]
struct ArmError {
    arm: usize,
    #[source]
    source: controller::CoreError,
}

/// Perception and the controllers, called directly.
struct InProcess<'a> {
    cores: Vec<ControlCore>,
    source: ScenarioSource,
    observer: &'a mut dyn Observer,
    states: Vec<ArmState>,
    targets: Vec<TaskTargetMsg>,
    /// Camera frames shown to the observer (used and dropped).
    camera_frames: u64,
    last_image_ns: Option<u64>,
    /// From this time on (s) every arm is commanded to stop ([`run_braking_from`]).
    brake_from_s: Option<f64>,
}

impl Exchange<SimCore> for InProcess<'_> {
    fn answer(&mut self, sim: &SimCore, answers: &mut Vec<Answer>) -> Result<bool, BoxError> {
        let arms = self.cores.len();
        let t = sim.t_s();
        // Perception, then control: the messages the services exchange over the bus.
        if let Some(sk) = self.source.play(t) {
            self.observer.skeleton(sk);
        }
        self.states.clear();
        self.targets.clear();
        for a in 0..arms {
            self.states.push(sim.state(a));
            self.source.set_state(a, &self.states[a].q_rad);
        }
        let obstacles = self.source.obstacles(t);
        for a in 0..arms {
            self.targets.push(self.source.target(a, t));
        }
        self.observer.obstacles(&obstacles);
        self.show_camera();
        for a in 0..arms {
            self.observer.target(a, &self.targets[a]);
            self.observer.state(a, &self.states[a]);
        }
        for a in 0..arms {
            let core = &mut self.cores[a];
            let arm_err = |source| ArmError { arm: a, source };
            core.on_obstacles(&obstacles).map_err(arm_err)?;
            core.on_target(&self.targets[a]).map_err(arm_err)?;
            for (i, b) in (0..arms).filter(|&b| b != a).enumerate() {
                core.on_other_state(i, &self.states[b]).map_err(arm_err)?;
            }
            let started = Instant::now();
            let (mut cmd, mut status) = core.step(&self.states[a]).map_err(arm_err)?;
            status.compute_time_ns = started.elapsed().as_nanos() as u64;
            if self.brake_from_s.is_some_and(|from| t >= from - 1e-9) {
                cmd.mode = protocol::CommandMode::Velocity;
                cmd.values.fill(0.0);
            }
            self.observer.status(a, &status);
            self.observer.command(a, &cmd);
            answers.push(Answer { cmd, status });
        }
        self.observer.contacts(&sim.contacts());
        Ok(true)
    }
}

impl InProcess<'_> {
    /// Show the observer what the camera found in a new frame, and the frame when one is due.
    fn show_camera(&mut self) {
        let Some(cam) = self.source.camera() else { return };
        let (frames, dropped, _) = cam.counts();
        if frames + dropped == self.camera_frames {
            return;
        }
        self.camera_frames = frames + dropped;
        let stamp = cam.detections().stamp_ns;
        let due = self
            .observer
            .camera_image_gap_ns()
            .is_some_and(|gap| self.last_image_ns.is_none_or(|l| stamp < l || stamp.saturating_sub(l) >= gap));
        let image = if due { cam.image().and_then(Result::ok) } else { None };
        if image.is_some() {
            self.last_image_ns = Some(stamp);
        }
        let detections = cam.detections().clone();
        self.observer.camera(&detections, image.as_ref());
    }
}

/// Run `scenario` to the end in this process; `progress` gets the completed fraction now and
/// then.
pub fn run(scenario: &Scenario, progress: impl FnMut(f64)) -> Result<RunResult, RunError> {
    run_observed(scenario, progress, &mut ())
}

/// [`run`], showing every message to `observer`.
pub fn run_observed(
    scenario: &Scenario,
    progress: impl FnMut(f64),
    observer: &mut dyn Observer,
) -> Result<RunResult, RunError> {
    run_with(scenario, progress, observer, None)
}

/// [`run`], but from `from_s` on every arm is commanded to stop: zero joint velocities,
/// which the simulator's velocity loop follows at its gain (`velocity_gain_1_s`), the torques
/// clamped at the limits. Run from an abort's time, it is what stopping the arm at once
/// would have done: the reference the suite holds a method's motion after an abort to
/// (issue 14; `scenario::suite::stats::closer_after_abort`).
pub fn run_braking_from(scenario: &Scenario, from_s: f64) -> Result<RunResult, RunError> {
    run_with(scenario, |_| {}, &mut (), Some(from_s))
}

fn run_with(
    scenario: &Scenario,
    progress: impl FnMut(f64),
    observer: &mut dyn Observer,
    brake_from_s: Option<f64>,
) -> Result<RunResult, RunError> {
    let setup = scenario::build(scenario)?;
    let invalid = |e: avoidance::ParamError| scenario::ScenarioError::Invalid {
        scenario: scenario.name.clone(),
        message: format!("[controller] {e}"),
    };
    let cores = controller::cores(&setup, &scenario.controller).map_err(|e| scenario::SetupError::from(invalid(e)))?;
    let arms = cores.len();
    let mut ex = InProcess {
        cores,
        source: ScenarioSource::of(scenario, &setup).map_err(|message| {
            scenario::SetupError::from(scenario::ScenarioError::Invalid { scenario: scenario.name.clone(), message })
        })?,
        observer,
        states: Vec::with_capacity(arms),
        targets: Vec::with_capacity(arms),
        camera_frames: 0,
        last_image_ns: None,
        brake_from_s,
    };
    let plant = SimCore::new(setup.world, scenario.control_rate_hz, scenario.substeps);
    let mut stepper = Stepper::new(scenario, setup.tasks, plant);
    stepper.run(scenario.steps() as u64, &mut ex, progress)?;
    let (_, metrics, series) = stepper.finish();
    Ok(RunResult { scenario: scenario.clone(), metrics, series })
}
