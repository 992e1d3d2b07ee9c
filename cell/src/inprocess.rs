//! A scenario's whole cell in this process, deterministic: the simulator core as the
//! plant of [`scenario::Stepper`], and an exchange that answers each state as the services
//! would over the bus — perception's obstacles and targets, then each arm's controller core
//! — showing every message to an [`Observer`] (the viewer bridge). `veer scenario run` and
//! the findings use it; the lockstep services reproduce its metrics bit for bit.

use std::time::Instant;

use controller::ControlCore;
use perception::{Outputs, PerceptionCore, Scene};
use protocol::{ArmState, ObstacleSet};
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
    perception: PerceptionCore,
    outputs: Outputs,
    observer: &'a mut dyn Observer,
    states: Vec<ArmState>,
    /// The newest obstacles (perception sends them at every state here: lockstep's gap, 0).
    obstacles: ObstacleSet,
    /// From this time on (s) every arm is commanded to stop ([`run_braking_from`]).
    brake_from_s: Option<f64>,
}

impl Exchange<SimCore> for InProcess<'_> {
    fn answer(&mut self, sim: &SimCore, answers: &mut Vec<Answer>) -> Result<bool, BoxError> {
        let arms = self.cores.len();
        let t = sim.t_s();
        // Perception, then control: the messages the services exchange over the bus.
        self.states.clear();
        for a in 0..arms {
            self.states.push(sim.state(a));
        }
        for a in 1..arms {
            self.perception.set_state(a, &self.states[a].q_rad);
        }
        self.perception.step(&self.states[0], 0, &mut self.outputs);
        let out = &mut self.outputs;
        if let Some(sk) = &out.skeleton {
            self.observer.skeleton(sk);
        }
        if let Some(set) = out.obstacles.take() {
            self.obstacles = set;
        }
        self.observer.obstacles(&self.obstacles);
        if let Some(d) = &out.detections {
            let image = if out.image_due { self.perception.take_image().and_then(Result::ok) } else { None };
            self.observer.camera(d, image.as_ref());
        }
        for a in 0..arms {
            self.observer.target(a, &out.targets[a]);
            self.observer.state(a, &self.states[a]);
        }
        for a in 0..arms {
            let core = &mut self.cores[a];
            let arm_err = |source| ArmError { arm: a, source };
            core.on_obstacles(&self.obstacles).map_err(arm_err)?;
            core.on_target(&out.targets[a]).map_err(arm_err)?;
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
    let scene = Scene::of(scenario, &setup).map_err(|message| {
        scenario::SetupError::from(scenario::ScenarioError::Invalid { scenario: scenario.name.clone(), message })
    })?;
    let image_gap_ns = observer.camera_image_gap_ns();
    let mut ex = InProcess {
        cores,
        perception: PerceptionCore::new(scene, image_gap_ns),
        outputs: Outputs::default(),
        observer,
        states: Vec::with_capacity(arms),
        obstacles: ObstacleSet::new(0, "scenario", Vec::new()),
        brake_from_s,
    };
    let plant = SimCore::new(setup.world, scenario.control_rate_hz, scenario.substeps);
    let mut stepper = Stepper::new(scenario, setup.tasks, plant);
    stepper.run(scenario.steps() as u64, &mut ex, progress)?;
    let (_, metrics, series) = stepper.finish();
    Ok(RunResult { scenario: scenario.clone(), metrics, series })
}
