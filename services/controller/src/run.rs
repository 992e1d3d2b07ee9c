//! The controller on the bus (`veer control`): one [`ControlCore`] per arm of the
//! scenario's cell.
//!
//! Real time: each state is answered inside its subscription callback (no queue, no task
//! wake-up between the network and the step) with the newest obstacles, target and other
//! arms' states, and the command is published at once. Lockstep: each state is answered
//! when perception stamped at or after it and the other arms at the same `seq` have
//! arrived (or after 2 s). Parameters changed at `veer/<cell>/params/control` apply from
//! the next step; the status carries the revision in force (`params_rev`).

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use avoidance::ControllerParams;
use bus::{Bus, Drops, Pub, ServiceArgs, Stop, Sub, Throttled, latest, stopped, wait_stop};
use clap::Args;
use protocol::{ArmCommand, ArmState, ControllerStatus, ObstacleSet, TaskTargetMsg, arm, cell};

use crate::ControlCore;

/// `veer control`: the flags, mapped onto a [`ControlConfig`] by [`ControlArgs::config`].
#[derive(Debug, Clone, Args)]
pub struct ControlArgs {
    /// The flags every scenario-driven service takes.
    #[command(flatten)]
    pub common: ServiceArgs,
    /// Oldest perception data (ms, message time) before the task stops. Default: the
    /// scenario's `max_perception_age_s` (100 ms unless it says otherwise).
    #[arg(long)]
    pub max_perception_age_ms: Option<f64>,
}

impl ControlArgs {
    /// The configuration these flags give.
    pub fn config(&self) -> ControlConfig {
        ControlConfig { max_perception_age_ms: self.max_perception_age_ms }
    }
}

/// What the controller service runs with besides its scenario (whose `[controller]`
/// parameters it takes); `Default` is `veer control` without flags.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ControlConfig {
    /// Oldest perception data (ms, message time) before the task stops. Default `None`: the
    /// scenario's `max_perception_age_s`.
    pub max_perception_age_ms: Option<f64>,
}

/// The controller service: one core per arm of the scenario's cell; each arm's figures go
/// to `board` (the live console's, [`panel`]).
pub async fn run(
    common: ServiceArgs,
    config: ControlConfig,
    bus: Bus,
    stop: Stop,
    board: Arc<panel::Board>,
) -> anyhow::Result<()> {
    let mut s = scenario::catalog::load(&common.scenario)?;
    if let Some(ms) = config.max_perception_age_ms {
        s.controller.max_perception_age_s = ms / 1e3;
    }
    // A cell holds the safety floor: no value that switches avoidance off, from the scenario
    // or from a change.
    s.controller.validate_for_cell().with_context(|| format!("the controller parameters of {}", s.name))?;
    let setup = scenario::build(&s)?;
    let names = setup.arm_names();
    let cores = crate::cores(&setup, &s.controller)?;
    let params = Arc::new(Mutex::new(s.controller.clone()));
    let _params_task = bus::serve_params(&bus, protocol::Service::Control, params.clone(), |p: &ControllerParams| {
        p.validate_for_cell().map_err(|e| e.to_string())
    })
    .await?;
    let c = bus.cell().to_string();
    let mut loops = Vec::new();
    for (a, core) in cores.into_iter().enumerate() {
        let mut lp = ArmLoop::new(a, core, &names, &bus, &c, params.clone()).await?;
        lp.figures.slot = Some((board.arm(&names[a]), s.control_rate_hz));
        loops.push(lp);
    }
    let lockstep = common.lockstep;
    let mut tasks = Vec::new();
    let mut handlers = Vec::new();
    for mut lp in loops {
        let topic = arm::STATE.topic(&c, &names[lp.arm]);
        if lockstep {
            let sub = bus.queue_subscriber(&topic, 256).await?;
            tasks.push(tokio::spawn(control_lockstep(lp, sub, stop.clone())));
        } else {
            // Real time: each state is answered inside its subscription callback (the local
            // path's thread when the simulator runs on this host).
            handlers
                .push(bus.on_control(&topic, move |state: ArmState, drops: &Drops| lp.answer(&state, drops)).await?);
        }
    }
    // Alive once every subscription is declared: whoever waits for the token (`veer up`)
    // may publish the first state.
    let _token = bus.liveliness(protocol::Service::Control).await?;
    tracing::info!(scenario = %s.name, arms = ?names, lockstep, method = s.controller.method.label(), "controller running");
    for t in tasks {
        t.await.context("controller task")??;
    }
    if !lockstep {
        wait_stop(stop).await;
        drop(handlers);
    }
    tracing::info!("controller stopped");
    Ok(())
}

/// One arm's controller on the bus: the newest inputs, the parameters in force, and the
/// publishers of its command and status.
struct ArmLoop {
    arm: usize,
    name: String,
    core: ControlCore,
    obstacles: Sub<ObstacleSet>,
    target: Sub<TaskTargetMsg>,
    others: Vec<Sub<ArmState>>,
    /// When perception sent the newest obstacles (`ObstacleSet::sent_ns`).
    obstacles_sent_ns: Option<u64>,
    target_stamp_ns: Option<u64>,
    others_seq: Vec<Option<u64>>,
    params: Arc<Mutex<ControllerParams>>,
    requested: ControllerParams,
    stale_logged: bool,
    refused: Throttled,
    /// The QP baseline's unsolved steps reported so far, and their warnings' throttle.
    unsolved_logged: u32,
    unsolved: Throttled,
    drop_counts: [u64; 3],
    figures: Figures,
    cmd_pub: Pub<ArmCommand>,
    /// The commands again, batched for watchers (off the control path).
    cmd_batch: bus::Batcher<ArmCommand>,
    status_pub: Pub<ControllerStatus>,
    /// The statuses again, batched for watchers.
    status_batch: bus::Batcher<ControllerStatus>,
}

impl ArmLoop {
    async fn new(
        arm: usize,
        core: ControlCore,
        names: &[String],
        bus: &Bus,
        c: &str,
        params: Arc<Mutex<ControllerParams>>,
    ) -> anyhow::Result<Self> {
        let name = names[arm].clone();
        let mut others = Vec::new();
        for (b, n) in names.iter().enumerate() {
            if b != arm {
                // On the control path too: with the simulator on this host, the states then
                // come by the local path only, none through the router.
                others.push(bus.control_subscriber(&arm::STATE.topic(c, n)).await?);
            }
        }
        Ok(Self {
            arm,
            obstacles: bus.subscriber(&cell::OBSTACLES.topic(c)).await?,
            target: bus.control_subscriber(&arm::TARGET.topic(c, &name)).await?,
            others_seq: vec![None; others.len()],
            others,
            obstacles_sent_ns: None,
            target_stamp_ns: None,
            requested: core.controller().params().clone(),
            core,
            params,
            stale_logged: false,
            refused: Throttled::new(),
            unsolved_logged: 0,
            unsolved: Throttled::new(),
            drop_counts: [0; 3],
            figures: Figures::default(),
            cmd_pub: bus.publisher(&arm::COMMAND.topic(c, &name)).await?,
            cmd_batch: bus::Batcher::new(bus, &arm::COMMAND_BATCH.topic(c, &name), bus::WATCH_PERIOD).await?,
            status_pub: bus.publisher(&arm::STATUS.topic(c, &name)).await?,
            status_batch: bus::Batcher::new(bus, &arm::STATUS_BATCH.topic(c, &name), bus::WATCH_PERIOD).await?,
            name,
        })
    }

    /// Take the newest obstacles, target and other arms' states into the core.
    fn pull(&mut self) {
        let name = &self.name;
        if let Some(m) = self.obstacles.try_next() {
            self.obstacles_sent_ns = Some(m.sent_ns);
            if let Err(e) = self.core.on_obstacles(&m) {
                self.refused.warn(|n| tracing::warn!(arm = %name, suppressed = n, "obstacles refused: {e}"));
            }
        }
        if let Some(m) = self.target.try_next() {
            self.target_stamp_ns = Some(m.stamp_ns);
            if let Err(e) = self.core.on_target(&m) {
                self.refused.warn(|n| tracing::warn!(arm = %name, suppressed = n, "target refused: {e}"));
            }
        }
        for (i, sub) in self.others.iter_mut().enumerate() {
            if let Some(m) = sub.try_next() {
                self.others_seq[i] = Some(m.seq);
                if let Err(e) = self.core.on_other_state(i, &m) {
                    self.refused
                        .warn(|n| tracing::warn!(arm = %name, suppressed = n, "other arm's state refused: {e}"));
                }
            }
        }
    }

    /// Lockstep: every input answers this state (perception stamped at or after it, the
    /// other arms at the same `seq`).
    fn ready(&self, state: &ArmState) -> bool {
        let fresh = |s: Option<u64>| s.is_some_and(|s| s >= state.stamp_ns);
        fresh(self.obstacles_sent_ns)
            && fresh(self.target_stamp_ns)
            && self.others_seq.iter().all(|s| s.is_some_and(|s| s >= state.seq))
    }

    /// Parameters changed over the queryable apply from this step.
    fn apply_params(&mut self) {
        let wanted = latest(&self.params);
        if wanted != self.requested {
            match self.core.set_params(wanted.clone()) {
                Ok(rev) => {
                    tracing::info!(arm = %self.name, params_rev = rev, method = wanted.method.label(), "parameters applied")
                }
                Err(e) => tracing::warn!(arm = %self.name, "parameters refused: {e}"),
            }
            self.requested = wanted;
        }
    }

    /// Step on `state` and publish the command, then the status.
    fn step(&mut self, state: &ArmState, state_drops: &Drops) -> anyhow::Result<()> {
        self.apply_params();
        // The status's drop list is rebuilt only when a count changed (no copies per step).
        let counts = [state_drops.count, self.obstacles.drop_count(), self.target.drop_count()];
        if counts != self.drop_counts {
            self.drop_counts = counts;
            self.core.dropped.clear();
            for d in [state_drops, &self.obstacles.drops(), &self.target.drops()] {
                if d.count > 0 {
                    self.core.dropped.push(protocol::DropCount {
                        topic: d.topic.clone(),
                        count: d.count,
                        last_reason: d.last_reason.clone(),
                    });
                }
            }
        }
        let started = Instant::now();
        let (cmd, mut status) = self.core.step(state).with_context(|| format!("step failed at seq {}", state.seq))?;
        status.compute_time_ns = started.elapsed().as_nanos() as u64;
        self.cmd_pub.put_blocking(&cmd)?;
        self.status_pub.put_blocking(&status)?;
        self.cmd_batch.push(cmd);
        self.figures.write(&status, self.drop_counts.iter().sum());
        if status.stale_perception != self.stale_logged {
            if status.stale_perception {
                tracing::warn!(arm = %self.name, "perception is stale: task stopped, avoidance goes on");
            } else {
                tracing::info!(arm = %self.name, "perception fresh again: task resumed");
            }
            self.stale_logged = status.stale_perception;
        }
        if status.solver_failures > self.unsolved_logged {
            let (name, total) = (&self.name, status.solver_failures);
            self.unsolved.warn(|n| {
                tracing::warn!(arm = %name, suppressed = n, "the QP did not solve: the arm held this step ({total} such steps so far)");
            });
            self.unsolved_logged = status.solver_failures;
        }
        self.status_batch.push(status);
        Ok(())
    }

    /// Real time: answer `state` with the newest inputs.
    fn answer(&mut self, state: &ArmState, state_drops: &Drops) {
        self.pull();
        if let Err(e) = self.step(state, state_drops) {
            let name = &self.name;
            self.refused.warn(|n| tracing::warn!(arm = %name, suppressed = n, "{e:#}"));
        }
    }
}

/// What the arm's loop tells the live console ([`panel`]): the figures of each step, and
/// the states it never saw.
#[derive(Default)]
struct Figures {
    /// The board's slot and the nominal rate (Hz), once the service is wired to a board.
    slot: Option<(panel::Slot, f64)>,
    answered: u64,
    last_seq: Option<u64>,
    lost_states: u64,
    /// The nearest distance of the run (m) and its link; the distance means nothing
    /// while the link is `None`.
    closest: (f64, Option<u16>),
}

impl Figures {
    fn write(&mut self, status: &ControllerStatus, drops: u64) {
        let Some((slot, nominal_hz)) = &self.slot else { return };
        self.answered += 1;
        if let Some(last) = self.last_seq
            && status.seq > last + 1
        {
            self.lost_states += status.seq - last - 1;
        }
        self.last_seq = Some(status.seq);
        let nearest = status.critical.iter().min_by(|a, b| a.distance_m.total_cmp(&b.distance_m));
        let activation = status.critical.iter().map(|c| c.activation).fold(0.0, f64::max);
        if let Some(n) = nearest
            && (self.closest.1.is_none() || n.distance_m < self.closest.0)
        {
            self.closest = (n.distance_m, Some(n.link));
        }
        let f = panel::ControlFigures {
            answered: self.answered,
            nominal_hz: *nominal_hz,
            method: status.method.label(),
            min_distance_m: nearest.map_or(f64::INFINITY, |n| n.distance_m),
            link: nearest.map(|n| n.link),
            avoided: match nearest.map(|n| n.avoided) {
                Some(protocol::Avoided::Obstacle { .. }) => "obstacle",
                Some(protocol::Avoided::ArmLink { .. }) => "other arm",
                Some(protocol::Avoided::Bumper { .. }) => "bumper",
                None => "",
            },
            activation,
            closest_m: if self.closest.1.is_some() { self.closest.0 } else { f64::INFINITY },
            closest_link: self.closest.1,
            stale: status.stale_perception,
            aborted: status.aborted,
            drops,
            lost_states: self.lost_states,
            compute_ns: status.compute_time_ns,
        };
        slot.control(|c| *c = f);
    }
}

async fn control_lockstep(mut lp: ArmLoop, mut states: Sub<ArmState>, stop: Stop) -> anyhow::Result<()> {
    loop {
        let state = tokio::select! {
            s = states.next() => match s { Some(s) => s, None => break },
            _ = wait_stop(stop.clone()) => break,
        };
        let deadline = Instant::now() + Duration::from_secs(2);
        loop {
            lp.pull();
            if lp.ready(&state) || Instant::now() >= deadline || stopped(&stop) {
                break;
            }
            tokio::time::sleep(Duration::from_micros(50)).await;
        }
        if let Err(e) = lp.step(&state, &states.drops()) {
            tracing::warn!(arm = %lp.name, "{e:#}");
        }
    }
    Ok(())
}
