//! The services on the bus: `veer sim`, `veer control`, `veer perceive`, `veer router`,
//! and `veer up` (all of them in one process). Each wires a pure core (`simulator`,
//! `controller::service`, `perception`) to typed topics; the cores do the work.
//!
//! Timing. Real time: the simulator steps on its own thread against the wall clock
//! (absolute deadlines, so periods do not drift), applies the latest command (zero-order
//! hold; held after 3 periods without one), and publishes state every period. The
//! controller steps inside the subscription callback of each state (no queue, no task
//! wake-up between the network and the step) and publishes the command at once.
//! Lockstep (`--lockstep`): the simulator publishes state `seq` N and waits for every arm's
//! command answering N; perception answers each state with obstacles and targets stamped
//! with its time; the controller waits for those. Deterministic: a lockstep run writes the
//! same metrics as `veer scenario run`.
//!
//! Parameters. Each service serves its tunables at `veer/<cell>/params/<service>`
//! (`bus::serve_params`): `control` every [`controller::ControllerParams`] field, `sim` the
//! control rate, `perceive` the obstacle rate. A change is validated, logged, applied at the
//! next step, and the controller's status carries the revision in force (`params_rev`).

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow, bail};
use bus::{Bus, BusArgs, Drops, Pub, Sub};
use clap::Args;
use controller::{ControlCore, ControllerParams};
use protocol::{ArmCommand, ArmState, ControllerStatus, ObstacleSet, TaskTargetMsg, arm, cell};
use scenario::Scenario;
use serde::{Deserialize, Serialize};
use simulator::SimCore;
use tokio::sync::watch;

/// Options shared by the scenario-driven services.
#[derive(Debug, Clone, Args)]
pub struct ServiceArgs {
    /// Scenario (built-in name or .toml file) that defines the cell, the obstacles, the
    /// tasks and the controller parameters.
    #[arg(long, default_value = "demo-dual-lwr")]
    pub scenario: String,
    /// Lockstep: the simulator waits for the command answering each state (deterministic).
    #[arg(long)]
    pub lockstep: bool,
    #[command(flatten)]
    pub bus: BusArgs,
}

/// `veer sim`.
#[derive(Debug, Clone, Args)]
pub struct SimArgs {
    #[command(flatten)]
    pub common: ServiceArgs,
    /// Stop after this much simulated time (s). Default: the scenario's duration in
    /// lockstep, forever in real time.
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Write metrics.json here when the run ends.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// `veer control`.
#[derive(Debug, Clone, Args)]
pub struct ControlArgs {
    #[command(flatten)]
    pub common: ServiceArgs,
    /// Oldest perception data (ms, message time) before the task stops. Default: the
    /// scenario's `max_perception_age_s` (100 ms unless it says otherwise).
    #[arg(long)]
    pub max_perception_age_ms: Option<f64>,
}

/// `veer perceive`.
#[derive(Debug, Clone, Args)]
pub struct PerceiveArgs {
    #[command(flatten)]
    pub common: ServiceArgs,
    /// Obstacle publication rate in real time (Hz); targets follow every state.
    #[arg(long, default_value_t = 30.0)]
    pub obstacle_rate_hz: f64,
}

/// `veer router`.
#[derive(Debug, Clone, Args)]
pub struct RouterArgs {
    /// Endpoint to listen on (repeatable).
    #[arg(long, default_value = "tcp/0.0.0.0:7447")]
    pub listen: Vec<String>,
    /// Zenoh JSON5 configuration file.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

/// Tunables of the simulator service (`veer/<cell>/params/sim`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimParams {
    /// Control rate: the simulator steps and publishes state at this rate (Hz); from
    /// [`SimCore::MIN_RATE_HZ`] to [`SimCore::MAX_RATE_HZ`]. Default: the scenario's.
    pub control_rate_hz: f64,
}

/// Tunables of the perception service (`veer/<cell>/params/perceive`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerceiveParams {
    /// Obstacle publication rate in real time (Hz), from 0.1 to 10 000. Default 30.
    pub obstacle_rate_hz: f64,
}

impl PerceiveParams {
    fn validate(&self) -> Result<(), String> {
        let r = self.obstacle_rate_hz;
        if r.is_finite() && (0.1..=10_000.0).contains(&r) {
            Ok(())
        } else {
            Err(format!("obstacle_rate_hz = {r} is invalid: finite, from 0.1 to 10000 Hz"))
        }
    }
}

/// Arm names (key chunks) of a scenario's cell.
pub fn arm_names(s: &Scenario) -> anyhow::Result<Vec<String>> {
    let cell = scenario::run::cell_of(s).map_err(|e| anyhow!("{e}"))?;
    Ok(cell.arms.iter().map(|a| a.name.clone()).collect())
}

fn load(name: &str) -> anyhow::Result<Scenario> {
    scenario::catalog::load(name).map_err(|e| anyhow!("{e}"))
}

fn latest<T: Clone>(m: &Mutex<T>) -> T {
    m.lock().map(|p| p.clone()).unwrap_or_else(|p| p.into_inner().clone())
}

/// A watch channel flipped on Ctrl-C.
pub fn ctrl_c() -> watch::Receiver<bool> {
    let (tx, rx) = watch::channel(false);
    tokio::spawn(async move {
        if tokio::signal::ctrl_c().await.is_ok() {
            tracing::info!("Ctrl-C: stopping");
            let _ = tx.send(true);
        }
    });
    rx
}

fn stopped(stop: &watch::Receiver<bool>) -> bool {
    *stop.borrow()
}

/// Wait until `stop` is set.
pub async fn wait_stop(mut stop: watch::Receiver<bool>) {
    while !*stop.borrow() {
        if stop.changed().await.is_err() {
            std::future::pending::<()>().await;
        }
    }
}

/// A warning logged at most once a second, with the count of those suppressed.
struct Throttled {
    last: Option<Instant>,
    suppressed: u64,
}

impl Throttled {
    fn new() -> Self {
        Self { last: None, suppressed: 0 }
    }

    fn warn(&mut self, what: impl FnOnce(u64)) {
        let now = Instant::now();
        if self.last.is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1)) {
            what(self.suppressed);
            self.last = Some(now);
            self.suppressed = 0;
        } else {
            self.suppressed += 1;
        }
    }
}

/// Logs watchdog holds and resumes as they change.
struct HoldLog {
    names: Vec<String>,
    held: Vec<bool>,
    holds: u64,
}

impl HoldLog {
    fn new(names: &[String]) -> Self {
        Self { names: names.to_vec(), held: vec![false; names.len()], holds: 0 }
    }

    fn update(&mut self, core: &SimCore) {
        for (a, logged) in self.held.iter_mut().enumerate() {
            let held = core.held(a);
            if held != *logged {
                if held {
                    self.holds += 1;
                    tracing::warn!(arm = %self.names[a], t_s = core.t_s(), "no command for 3 periods: holding the arm");
                } else {
                    tracing::info!(arm = %self.names[a], t_s = core.t_s(), "commands back: resuming");
                }
                *logged = held;
            }
        }
    }
}

/// The simulator service.
pub async fn sim(args: SimArgs, bus: Bus, stop: watch::Receiver<bool>) -> anyhow::Result<()> {
    let s = load(&args.common.scenario)?;
    let names = arm_names(&s)?;
    let (world, _, source) = scenario::build(&s).map_err(|e| anyhow!("{e}"))?;
    let c = bus.cell().to_string();
    let mut state_pubs = Vec::new();
    for n in &names {
        state_pubs.push(bus.publisher(&arm::STATE.topic(&c, n)).await?);
    }
    let contacts_pub = bus.publisher(&cell::CONTACTS.topic(&c)).await?;
    let _token = bus.liveliness("sim").await?;
    let params = Arc::new(Mutex::new(SimParams { control_rate_hz: s.control_rate_hz }));
    let _params_task = bus::serve_params(&bus, "sim", params.clone(), |p: &SimParams| {
        SimCore::check_rate_hz(p.control_rate_hz).map_err(|e| e.to_string())
    })
    .await?;
    let duration = args.duration_s.or(if args.common.lockstep { Some(s.duration_s) } else { None });
    let steps = duration.map(|d| (d * s.control_rate_hz).round() as u64);
    tracing::info!(scenario = %s.name, arms = ?names, lockstep = args.common.lockstep, rate_hz = s.control_rate_hz, "simulator running");
    let core = SimCore::new(world, s.control_rate_hz, s.substeps);
    let io = SimIo { names, state_pubs, contacts_pub };
    if !args.common.lockstep {
        let mut cmd_subs = Vec::new();
        for n in &io.names {
            cmd_subs.push(bus.subscriber(&arm::COMMAND.topic(&c, n)).await?);
        }
        tokio::task::spawn_blocking(move || sim_realtime(core, &io, cmd_subs, &stop, steps, &params))
            .await
            .map_err(|e| anyhow!("simulator thread: {e}"))??;
        return Ok(());
    }
    let mut cmd_subs = Vec::new();
    let mut status_subs = Vec::new();
    for n in &io.names {
        cmd_subs.push(bus.queue_subscriber(&arm::COMMAND.topic(&c, n), 256).await?);
        status_subs.push(bus.queue_subscriber(&arm::STATUS.topic(&c, n), 256).await?);
    }
    let mut rec = scenario::record::Recorder::new(&s, core.world());
    let core = sim_lockstep(core, &io, cmd_subs, status_subs, &source, &mut rec, &stop, steps).await?;
    if let Some(dir) = &args.out {
        rec.measure(core.seq() as usize, core.t_s(), core.world());
        let (metrics, _) = rec.finish();
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join("metrics.json");
        std::fs::write(&path, serde_json::to_string_pretty(&metrics)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
        tracing::info!("wrote {}", path.display());
    }
    tracing::info!(steps = core.seq(), "simulator stopped");
    Ok(())
}

struct SimIo {
    names: Vec<String>,
    state_pubs: Vec<Pub<ArmState>>,
    contacts_pub: Pub<protocol::Contacts>,
}

impl SimIo {
    fn publish(&self, core: &SimCore) -> anyhow::Result<()> {
        for (a, p) in self.state_pubs.iter().enumerate() {
            p.put_blocking(&core.state(a))?;
        }
        self.contacts_pub.put_blocking(&core.contacts())?;
        Ok(())
    }
}

/// Real time, on a thread of its own: publish the state, sleep to the next absolute
/// deadline, apply the newest command of each arm, step. A wake-up more than a period late
/// slips the schedule (no burst of catch-up steps); such periods and the time slipped are
/// reported at the end.
fn sim_realtime(
    mut core: SimCore,
    io: &SimIo,
    mut cmd_subs: Vec<Sub<ArmCommand>>,
    stop: &watch::Receiver<bool>,
    steps: Option<u64>,
    params: &Mutex<SimParams>,
) -> anyhow::Result<()> {
    let mut holds = HoldLog::new(&io.names);
    let mut refused: Vec<Throttled> = io.names.iter().map(|_| Throttled::new()).collect();
    let mut behind = Throttled::new();
    let mut late_periods = 0u64;
    let mut slipped = Duration::ZERO;
    let mut rate_hz = 1.0 / core.dt_s();
    let started = Instant::now();
    let mut next = started;
    loop {
        if stopped(stop) || steps.is_some_and(|n| core.seq() >= n) {
            break;
        }
        let wanted = latest(params).control_rate_hz;
        if wanted != rate_hz {
            match core.set_rate_hz(wanted) {
                Ok(()) => tracing::info!(from_hz = rate_hz, to_hz = wanted, "control rate changed"),
                Err(e) => tracing::warn!("control rate refused: {e}"),
            }
            rate_hz = wanted;
        }
        io.publish(&core)?;
        let dt = Duration::from_secs_f64(core.dt_s());
        next += dt;
        if let Some(wait) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        // Woken more than a period late (the machine stalled): slip the schedule instead of
        // stepping in a burst to catch up, which would leave the controller no time to answer
        // and trip the watchdog. Simulated time then lags the wall clock by the stall.
        let late = Instant::now().saturating_duration_since(next);
        if late > dt {
            late_periods += 1;
            slipped += late;
            if late > dt * 5 {
                behind.warn(|n| {
                    tracing::warn!(
                        late_ms = late.as_secs_f64() * 1e3,
                        suppressed = n,
                        "simulator woke late (machine stalled): simulated time slips"
                    )
                });
            }
            next = Instant::now();
        }
        for (a, sub) in cmd_subs.iter_mut().enumerate() {
            if let Some(cmd) = sub.try_next()
                && let Err(e) = core.command(a, &cmd)
            {
                refused[a].warn(|n| tracing::warn!(arm = %io.names[a], suppressed = n, "command refused: {e}"));
            }
        }
        let t = core.t_s();
        core.step().map_err(|e| anyhow!("simulation failed at t = {t:.4} s: {e}"))?;
        holds.update(&core);
    }
    tracing::info!(
        steps = core.seq(),
        wall_s = started.elapsed().as_secs_f64(),
        late_periods,
        slipped_s = slipped.as_secs_f64(),
        watchdog_holds = holds.holds,
        "simulator stopped"
    );
    Ok(())
}

#[allow(clippy::too_many_arguments)]
async fn sim_lockstep(
    mut core: SimCore,
    io: &SimIo,
    mut cmd_subs: Vec<Sub<ArmCommand>>,
    mut status_subs: Vec<Sub<ControllerStatus>>,
    source: &perception::ScenarioSource,
    rec: &mut scenario::record::Recorder,
    stop: &watch::Receiver<bool>,
    steps: Option<u64>,
) -> anyhow::Result<SimCore> {
    let mut holds = HoldLog::new(&io.names);
    loop {
        if stopped(stop) || steps.is_some_and(|n| core.seq() >= n) {
            break;
        }
        let k = core.seq();
        let t = core.t_s();
        rec.measure(k as usize, t, core.world());
        io.publish(&core)?;
        for a in 0..io.names.len() {
            let Some(cmd) = wait_seq(&mut cmd_subs[a], k, stop, &io.names[a], "command", |m| m.seq, io, &core).await
            else {
                break;
            };
            let Some(status) =
                wait_seq(&mut status_subs[a], k, stop, &io.names[a], "status", |m| m.seq, io, &core).await
            else {
                break;
            };
            let target = match source.target(a, t).target {
                protocol::TargetKind::Cartesian { x_m, .. } => Some(nalgebra::Vector3::from(x_m)),
                _ => None,
            };
            let ee_m = core.world().arms[a].data().ee_pose.p;
            rec.control(
                t,
                &scenario::record::ArmObservation {
                    arm: a,
                    status: &status,
                    cmd: &cmd,
                    ee_m,
                    target_m: target,
                    step_us: status.compute_time_ns as f64 / 1e3,
                },
            );
            if let Err(e) = core.command(a, &cmd) {
                tracing::warn!(arm = %io.names[a], "command refused: {e}");
            }
        }
        if stopped(stop) {
            break;
        }
        rec.end_step(t);
        core.step().map_err(|e| anyhow!("simulation failed at t = {t:.4} s: {e}"))?;
        holds.update(&core);
    }
    Ok(core)
}

/// Wait for the message answering state `seq`. While waiting, the states are published
/// again every 200 ms, so a controller that starts (or restarts) late still gets them.
#[allow(clippy::too_many_arguments)]
async fn wait_seq<M: protocol::Message>(
    sub: &mut Sub<M>,
    seq: u64,
    stop: &watch::Receiver<bool>,
    arm: &str,
    what: &str,
    seq_of: impl Fn(&M) -> u64,
    io: &SimIo,
    core: &SimCore,
) -> Option<M> {
    let started = Instant::now();
    let mut warned = false;
    loop {
        if stopped(stop) {
            return None;
        }
        match sub.next_timeout(Duration::from_millis(200)).await {
            Some(m) if seq_of(&m) == seq => return Some(m),
            Some(_) => {}
            None => {
                if let Err(e) = io.publish(core) {
                    tracing::warn!("cannot publish state: {e}");
                }
                if !warned && started.elapsed() > Duration::from_secs(2) {
                    tracing::warn!(%arm, seq, "lockstep: waiting for the {what} answering this state");
                    warned = true;
                }
            }
        }
    }
}

/// The controller service: one core per arm of the scenario's cell.
pub async fn control(args: ControlArgs, bus: Bus, stop: watch::Receiver<bool>) -> anyhow::Result<()> {
    let mut s = load(&args.common.scenario)?;
    if let Some(ms) = args.max_perception_age_ms {
        s.controller.max_perception_age_s = ms / 1e3;
    }
    s.controller.validate().map_err(|e| anyhow!("{e}"))?;
    let names = arm_names(&s)?;
    let (_, cores, _) = scenario::build(&s).map_err(|e| anyhow!("{e}"))?;
    let _token = bus.liveliness("control").await?;
    let params = Arc::new(Mutex::new(s.controller.clone()));
    let _params_task = bus::serve_params(&bus, "control", params.clone(), |p: &ControllerParams| {
        p.validate().map_err(|e| e.to_string())
    })
    .await?;
    let c = bus.cell().to_string();
    let mut loops = Vec::new();
    for (a, core) in cores.into_iter().enumerate() {
        loops.push(ArmLoop::new(a, core, &names, &bus, &c, params.clone()).await?);
    }
    tracing::info!(scenario = %s.name, arms = ?names, lockstep = args.common.lockstep, method = s.controller.method.label(), "controller running");
    if args.common.lockstep {
        let mut tasks = Vec::new();
        for lp in loops {
            let sub = bus.queue_subscriber(&arm::STATE.topic(&c, &names[lp.arm]), 256).await?;
            tasks.push(tokio::spawn(control_lockstep(lp, sub, stop.clone())));
        }
        for t in tasks {
            t.await.map_err(|e| anyhow!("controller task: {e}"))??;
        }
    } else {
        // Real time: each state is answered inside its subscription callback.
        let mut handlers = Vec::new();
        for mut lp in loops {
            let topic = arm::STATE.topic(&c, &names[lp.arm]);
            handlers
                .push(bus.on_message(&topic, move |state: ArmState, drops: &Drops| lp.answer(&state, drops)).await?);
        }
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
    obstacles_stamp_ns: Option<u64>,
    target_stamp_ns: Option<u64>,
    others_seq: Vec<Option<u64>>,
    params: Arc<Mutex<ControllerParams>>,
    requested: ControllerParams,
    stale_logged: bool,
    refused: Throttled,
    drop_counts: [u64; 3],
    cmd_pub: Pub<ArmCommand>,
    status_pub: Pub<ControllerStatus>,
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
                others.push(bus.subscriber(&arm::STATE.topic(c, n)).await?);
            }
        }
        Ok(Self {
            arm,
            obstacles: bus.subscriber(&cell::OBSTACLES.topic(c)).await?,
            target: bus.subscriber(&arm::TARGET.topic(c, &name)).await?,
            others_seq: vec![None; others.len()],
            others,
            obstacles_stamp_ns: None,
            target_stamp_ns: None,
            requested: core.controller().params().clone(),
            core,
            params,
            stale_logged: false,
            refused: Throttled::new(),
            drop_counts: [0; 3],
            cmd_pub: bus.publisher(&arm::COMMAND.topic(c, &name)).await?,
            status_pub: bus.publisher(&arm::STATUS.topic(c, &name)).await?,
            name,
        })
    }

    /// Take the newest obstacles, target and other arms' states into the core.
    fn pull(&mut self) {
        let name = &self.name;
        if let Some(m) = self.obstacles.try_next() {
            self.obstacles_stamp_ns = Some(m.stamp_ns);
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
        fresh(self.obstacles_stamp_ns)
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
        let (cmd, mut status) = self.core.step(state).map_err(|e| anyhow!("step failed at seq {}: {e}", state.seq))?;
        status.compute_time_ns = started.elapsed().as_nanos() as u64;
        self.cmd_pub.put_blocking(&cmd)?;
        self.status_pub.put_blocking(&status)?;
        if status.stale_perception != self.stale_logged {
            if status.stale_perception {
                tracing::warn!(arm = %self.name, "perception is stale: task stopped, avoidance goes on");
            } else {
                tracing::info!(arm = %self.name, "perception fresh again: task resumed");
            }
            self.stale_logged = status.stale_perception;
        }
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

async fn control_lockstep(
    mut lp: ArmLoop,
    mut states: Sub<ArmState>,
    stop: watch::Receiver<bool>,
) -> anyhow::Result<()> {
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

/// The perception service (scenario source).
pub async fn perceive(args: PerceiveArgs, bus: Bus, stop: watch::Receiver<bool>) -> anyhow::Result<()> {
    let s = load(&args.common.scenario)?;
    let names = arm_names(&s)?;
    let (_, _, source) = scenario::build(&s).map_err(|e| anyhow!("{e}"))?;
    let c = bus.cell().to_string();
    let initial = PerceiveParams { obstacle_rate_hz: args.obstacle_rate_hz };
    initial.validate().map_err(|e| anyhow!("--obstacle-rate-hz: {e}"))?;
    let params = Arc::new(Mutex::new(initial));
    let _params_task = bus::serve_params(&bus, "perceive", params.clone(), PerceiveParams::validate).await?;
    let _token = bus.liveliness("perceive").await?;
    let obstacles_pub = bus.publisher(&cell::OBSTACLES.topic(&c)).await?;
    let mut target_pubs = Vec::new();
    for n in &names {
        target_pubs.push(bus.publisher(&arm::TARGET.topic(&c, n)).await?);
    }
    let mut out = PerceiveOut { source, obstacles_pub, target_pubs, last_obstacles_ns: None, failed: Throttled::new() };
    tracing::info!(scenario = %s.name, source = "scenario", lockstep = args.common.lockstep, "perception running");
    // The clock is the simulator's: perception answers the states of the first arm.
    let clock = arm::STATE.topic(&c, &names[0]);
    if args.common.lockstep {
        let mut states = bus.queue_subscriber(&clock, 256).await?;
        loop {
            let state = tokio::select! {
                s = states.next() => match s { Some(s) => s, None => break },
                _ = wait_stop(stop.clone()) => break,
            };
            out.answer(&state, 0);
        }
    } else {
        let handler = bus
            .on_message(&clock, move |state: ArmState, _: &Drops| {
                let gap_ns = (1e9 / latest(&params).obstacle_rate_hz) as u64;
                out.answer(&state, gap_ns);
            })
            .await?;
        wait_stop(stop).await;
        drop(handler);
    }
    tracing::info!("perception stopped");
    Ok(())
}

struct PerceiveOut {
    source: perception::ScenarioSource,
    obstacles_pub: Pub<ObstacleSet>,
    target_pubs: Vec<Pub<TaskTargetMsg>>,
    last_obstacles_ns: Option<u64>,
    failed: Throttled,
}

impl PerceiveOut {
    /// Obstacles when `min_gap_ns` passed since the last (or time went back), targets always.
    fn answer(&mut self, state: &ArmState, min_gap_ns: u64) {
        let t = state.stamp_ns as f64 / 1e9;
        let due =
            self.last_obstacles_ns.is_none_or(|l| state.stamp_ns < l || state.stamp_ns.saturating_sub(l) >= min_gap_ns);
        let mut result = Ok(());
        if due {
            result = self.obstacles_pub.put_blocking(&self.source.obstacles(t));
            self.last_obstacles_ns = Some(state.stamp_ns);
        }
        for (a, p) in self.target_pubs.iter().enumerate() {
            result = result.and(p.put_blocking(&self.source.target(a, t)));
        }
        if let Err(e) = result {
            self.failed.warn(|n| tracing::warn!(suppressed = n, "cannot publish: {e}"));
        }
    }
}

/// A Zenoh router.
pub async fn router(args: RouterArgs, stop: watch::Receiver<bool>) -> anyhow::Result<()> {
    let bus_args = BusArgs {
        zenoh_config: args.zenoh_config.clone(),
        mode: Some(bus::Mode::Router),
        listen: args.listen.clone(),
        ..BusArgs::default()
    };
    let config = bus_args.config()?;
    let session = zenoh::open(config).await.map_err(|e| anyhow!("cannot start the router: {e}"))?;
    tracing::info!(listen = ?args.listen, zid = %session.zid(), "router running");
    wait_stop(stop).await;
    session.close().await.map_err(|e| anyhow!("{e}"))?;
    tracing::info!("router stopped");
    Ok(())
}

/// `veer up`: every service in this process, each with its own session. The simulator's
/// session listens (on `--listen`, default a free loopback port) and the others connect
/// to it, so no multicast and no router are needed. When the simulator ends (duration or
/// Ctrl-C) the others are stopped and their sessions closed.
pub async fn up(
    args: SimArgs,
    bus_args: BusArgs,
    viewer: Option<(viewer::sink::Sinks, viewer::BridgeParams)>,
    stop: watch::Receiver<bool>,
) -> anyhow::Result<()> {
    // The viewer's sinks first: a missing viewer is reported before anything runs.
    let bridge = match &viewer {
        Some((sinks, params)) => {
            let s = load(&args.common.scenario)?;
            let b = crate::view::open_bridge(&s, sinks, params.clone())?;
            tracing::info!(?sinks, "viewer sinks open");
            Some((s, b))
        }
        None => None,
    };
    let hub = if bus_args.listen.is_empty() {
        let port = std::net::TcpListener::bind("127.0.0.1:0").context("finding a free port")?.local_addr()?.port();
        BusArgs { listen: vec![format!("tcp/127.0.0.1:{port}")], ..bus_args.clone() }
    } else {
        bus_args.clone()
    };
    let connect: Vec<String> = hub.listen.iter().map(|e| e.replace("0.0.0.0", "127.0.0.1")).collect();
    let peer = BusArgs { listen: vec![], connect: [connect, bus_args.connect.clone()].concat(), ..bus_args.clone() };
    let sim_bus = bus::open(&hub).await.context("opening the simulator's session")?;
    let control_bus = bus::open(&peer).await.context("opening the controller's session")?;
    let perceive_bus = bus::open(&peer).await.context("opening the perception session")?;
    tracing::info!(listen = ?hub.listen, "veer up: simulator, controller and perception in one process");
    // One stop for the three: Ctrl-C, or the simulator's end.
    let (end_tx, end) = watch::channel(false);
    let forward = end_tx.clone();
    tokio::spawn(async move {
        wait_stop(stop).await;
        let _ = forward.send(true);
    });
    let common = ServiceArgs { bus: bus_args, ..args.common.clone() };
    let c = tokio::spawn(control(
        ControlArgs { common: common.clone(), max_perception_age_ms: None },
        control_bus.clone(),
        end.clone(),
    ));
    let p = tokio::spawn(perceive(
        PerceiveArgs { common: common.clone(), obstacle_rate_hz: 30.0 },
        perceive_bus.clone(),
        end.clone(),
    ));
    let v = match bridge {
        Some((s, b)) => {
            let view_bus = bus::open(&peer).await.context("opening the viewer's session")?;
            let end = end.clone();
            Some(tokio::spawn(async move {
                let r = crate::view::run_bridge(&s, view_bus.clone(), b, end).await;
                let _ = view_bus.close().await;
                r
            }))
        }
        None => None,
    };
    // Let the controller, perception and the viewer subscribe before the first state.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let result = sim(SimArgs { common, ..args }, sim_bus.clone(), end).await;
    let _ = end_tx.send(true);
    for (what, task) in [("controller", Some(c)), ("perception", Some(p)), ("viewer", v)] {
        let Some(task) = task else { continue };
        match tokio::time::timeout(Duration::from_secs(5), task).await {
            Ok(Ok(Ok(()))) => {}
            Ok(Ok(Err(e))) => tracing::warn!("{what}: {e:#}"),
            Ok(Err(e)) => tracing::warn!("{what} task: {e}"),
            Err(_) => tracing::warn!("{what} did not stop within 5 s"),
        }
    }
    for b in [control_bus, perceive_bus, sim_bus] {
        let _ = b.close().await;
    }
    if let Err(e) = &result {
        bail!("simulator: {e:#}");
    }
    Ok(())
}
