//! The one stepper: the schedule of a deterministic run, written once. Each control period
//! it measures the world, has every arm's state answered (perception, then control), records
//! the answers, applies the commands and steps the plant. `veer scenario run` answers in
//! process (the cores called directly); the lockstep simulator service answers over the bus
//! (publish the states, wait for the commands answering them). Both feed the same
//! [`Recorder`] in the same order, so both write the same `metrics.json`, bit for bit.
//!
//! The plant ([`Plant`], the simulator's core) and the answering side ([`Exchange`]) are
//! traits so that this layer does not depend on the services above it.

use protocol::{ArmCommand, ControllerStatus};
use sim::world::{World, WorldError};

use crate::metrics::{Metrics, Series};
use crate::path::{Reference, TaskPath};
use crate::record::{ArmObservation, Recorder};
use crate::spec::Scenario;

/// An error from a plant or an exchange, with its source chain.
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// What the stepper steps: the simulated cell behind messages (`simulator::SimCore`).
pub trait Plant {
    /// The world (measured every step).
    fn world(&self) -> &World;
    /// Sequence number of the current state.
    fn seq(&self) -> u64;
    /// Time of the current state (s), from its stamp.
    fn t_s(&self) -> f64;
    /// Apply arm `arm`'s command (held until the next).
    fn command(&mut self, arm: usize, cmd: &ArmCommand) -> Result<(), BoxError>;
    /// Advance one control period.
    fn step(&mut self) -> Result<(), WorldError>;
}

/// One arm's answer to the current state: its controller's command and status.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    /// The command.
    pub cmd: ArmCommand,
    /// The status, with the controller's compute time.
    pub status: ControllerStatus,
}

/// Who answers the states: the controllers in this process, or the services on the bus.
pub trait Exchange<P: Plant> {
    /// Answer the current state of every arm of `plant`: push one [`Answer`] per arm, in arm
    /// order, into `answers` (empty on entry). `Ok(false)` stops the run here (interrupted).
    fn answer(&mut self, plant: &P, answers: &mut Vec<Answer>) -> Result<bool, BoxError>;

    /// The plant refused arm `arm`'s command. By default the run stops with the error; a
    /// service logs it and goes on (bad input never stops a service).
    fn refused(&mut self, arm: usize, error: BoxError) -> Result<(), BoxError> {
        let _ = arm;
        Err(error)
    }

    /// The plant stepped (a service logs watchdog holds here).
    fn stepped(&mut self, plant: &P) {
        let _ = plant;
    }
}

/// Why a run stopped early.
#[derive(Debug, thiserror::Error)]
pub enum StepError {
    /// The answering side failed (a controller step, a transport).
    #[error("{scenario} at t = {t_s:.4} s: {source}")]
    Exchange {
        /// Scenario.
        scenario: String,
        /// Time.
        t_s: f64,
        /// Cause.
        #[source]
        source: BoxError,
    },
    /// The answers do not match the arms.
    #[error("{scenario} at t = {t_s:.4} s: {got} answers for {arms} arms")]
    Answers {
        /// Scenario.
        scenario: String,
        /// Time.
        t_s: f64,
        /// Answers given.
        got: usize,
        /// Arms.
        arms: usize,
    },
    /// The plant refused a command and the exchange did not go on.
    #[error("{scenario} at t = {t_s:.4} s: arm {arm}: {source}")]
    Command {
        /// Scenario.
        scenario: String,
        /// Time.
        t_s: f64,
        /// Arm.
        arm: usize,
        /// Cause.
        #[source]
        source: BoxError,
    },
    /// The world failed (the state blew up).
    #[error("{scenario} at t = {t_s:.4} s: {source}")]
    World {
        /// Scenario.
        scenario: String,
        /// Time.
        t_s: f64,
        /// Cause.
        #[source]
        source: WorldError,
    },
}

/// Steps a plant through a scenario and records it.
#[derive(Debug)]
pub struct Stepper<P> {
    plant: P,
    name: String,
    tasks: Vec<TaskPath>,
    rec: Recorder,
    answers: Vec<Answer>,
    measured_seq: Option<u64>,
}

impl<P: Plant> Stepper<P> {
    /// A stepper for `scenario` on `plant`; `tasks` are the arms' task paths (for the
    /// recorded target path).
    pub fn new(scenario: &Scenario, tasks: Vec<TaskPath>, plant: P) -> Self {
        let rec = Recorder::new(scenario, plant.world());
        let arms = plant.world().arms.len();
        Self { plant, name: scenario.name.clone(), tasks, rec, answers: Vec::with_capacity(arms), measured_seq: None }
    }

    /// The plant.
    pub fn plant(&self) -> &P {
        &self.plant
    }

    /// Run until the plant's `seq` reaches `steps` or the exchange stops; `progress` gets the
    /// completed fraction now and then.
    pub fn run(
        &mut self,
        steps: u64,
        ex: &mut impl Exchange<P>,
        mut progress: impl FnMut(f64),
    ) -> Result<(), StepError> {
        let arms = self.plant.world().arms.len();
        loop {
            let (k, t) = (self.plant.seq(), self.plant.t_s());
            self.rec.measure(k as usize, t, self.plant.world());
            self.measured_seq = Some(k);
            if k >= steps {
                break;
            }
            self.answers.clear();
            let go_on = ex.answer(&self.plant, &mut self.answers).map_err(|source| StepError::Exchange {
                scenario: self.name.clone(),
                t_s: t,
                source,
            })?;
            if !go_on {
                return Ok(());
            }
            if self.answers.len() != arms {
                return Err(StepError::Answers { scenario: self.name.clone(), t_s: t, got: self.answers.len(), arms });
            }
            for (a, ans) in self.answers.iter().enumerate() {
                let target_m = match self.tasks.get(a).map(|p| p.sample(t)) {
                    Some(Reference::Cartesian(x, _, _)) => Some(x),
                    _ => None,
                };
                let ee_m = self.plant.world().arms[a].data().ee_pose.p;
                let step_us = ans.status.compute_time_ns as f64 / 1e3;
                let obs = ArmObservation { arm: a, status: &ans.status, cmd: &ans.cmd, ee_m, target_m, step_us };
                self.rec.control(t, &obs);
            }
            self.rec.end_step(t);
            for (a, ans) in self.answers.iter().enumerate() {
                if let Err(e) = self.plant.command(a, &ans.cmd) {
                    ex.refused(a, e).map_err(|source| StepError::Command {
                        scenario: self.name.clone(),
                        t_s: t,
                        arm: a,
                        source,
                    })?;
                }
            }
            self.plant.step().map_err(|source| StepError::World { scenario: self.name.clone(), t_s: t, source })?;
            ex.stepped(&self.plant);
            if k % 200 == 0 {
                progress(k as f64 / steps.max(1) as f64);
            }
        }
        progress(1.0);
        Ok(())
    }

    /// The plant, the metrics and the series (the final state measured if it was not yet).
    pub fn finish(mut self) -> (P, Metrics, Series) {
        let k = self.plant.seq();
        if self.measured_seq != Some(k) {
            self.rec.measure(k as usize, self.plant.t_s(), self.plant.world());
        }
        let (metrics, series) = self.rec.finish();
        (self.plant, metrics, series)
    }
}
