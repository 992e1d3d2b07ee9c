//! The simulator on the bus (`veer sim`).
//!
//! Real time: the simulator steps on its own thread against the wall clock (absolute
//! deadlines, so periods do not drift), applies the latest command (zero-order hold; held
//! after 3 periods without one), and publishes state every period. After a stall of the
//! machine it slips its schedule instead of stepping in a burst.
//!
//! Lockstep (`--lockstep`): [`scenario::Stepper`] runs the schedule; each state `seq` N is
//! published and the simulator waits for every arm's command and status answering N
//! (republishing every 200 ms so that a controller started late still gets it). Such a run
//! writes the same metrics as `veer scenario run`.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use bus::{Bus, Pub, ServiceArgs, Stop, Sub, Throttled, latest, stopped};
use clap::Args;
use protocol::{ArmCommand, ArmState, ControllerStatus, arm, cell};
use scenario::{Answer, BoxError, Exchange, Stepper};

use crate::pacer::{AfterStall, Pacer};
use crate::{SimConfig, SimCore, SimParams};

/// `veer sim`: the flags, mapped onto a [`SimConfig`] by [`SimArgs::config`].
#[derive(Debug, Clone, Args)]
pub struct SimArgs {
    /// The flags every scenario-driven service takes.
    #[command(flatten)]
    pub common: ServiceArgs,
    /// Stop after this much simulated time (s). Default: the scenario's duration in
    /// lockstep, forever in real time.
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Write metrics.json here when the run ends (lockstep), or realtime.json in real time
    /// (answered periods, the loop's times per arm: state published → command received, CPU).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Step at this rate (Hz) instead of the scenario's `control_rate_hz`.
    #[arg(long, value_name = "HZ")]
    pub rate_hz: Option<f64>,
    /// Real time: drop a command answering a state more than this many periods before the
    /// current one (a link slower than this round trip holds the arm; see the guide, docs/guide/
    /// deployment.md).
    #[arg(long, default_value_t = SimConfig::DEFAULT.max_command_age_periods, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub max_command_age_periods: u32,
}

impl SimArgs {
    /// The configuration these flags give.
    pub fn config(&self) -> SimConfig {
        SimConfig {
            duration_s: self.duration_s,
            out: self.out.clone(),
            rate_hz: self.rate_hz,
            max_command_age_periods: self.max_command_age_periods,
        }
    }
}

/// Logs watchdog holds and resumes, storms aggregated ([`crate::holds`]), and writes each
/// arm's figures to the console's board.
struct HoldLog {
    names: Vec<String>,
    holds: crate::holds::Holds,
    slots: Vec<panel::Slot>,
}

impl HoldLog {
    fn new(names: &[String], board: &panel::Board) -> Self {
        let slots = names.iter().map(|n| board.arm(n)).collect();
        Self { names: names.to_vec(), holds: crate::holds::Holds::new(names.len()), slots }
    }

    /// Holds since start.
    fn total(&self) -> u64 {
        self.holds.total
    }

    fn update(&mut self, core: &SimCore) {
        use crate::holds::HoldEvent;
        let names = &self.names;
        let t_s = core.t_s();
        self.holds.update(
            t_s,
            |a| core.held(a),
            |e| match e {
                HoldEvent::Held { arm } => {
                    tracing::warn!(arm = %names[arm], t_s, "no command for {} periods: holding the arm", core.hold_after_periods)
                }
                HoldEvent::Resumed { arm } => tracing::info!(arm = %names[arm], t_s, "commands back: resuming"),
                HoldEvent::Long { arm, held_s } => tracing::warn!(
                    arm = %names[arm],
                    t_s,
                    held_s,
                    "no command for {:.0} ms: holding the arm",
                    held_s * 1e3
                ),
                HoldEvent::Storm { arm, holds, window_s, held_now } => tracing::warn!(
                    arm = %names[arm],
                    t_s,
                    "watchdog held {holds} times in the last {window_s:.1} s ({})",
                    if held_now { "held now" } else { "moving now" }
                ),
            },
        );
        let nominal_hz = 1.0 / core.dt_s();
        for (a, slot) in self.slots.iter().enumerate() {
            slot.sim(|f| {
                *f = panel::SimFigures {
                    steps: core.seq(),
                    t_s,
                    nominal_hz,
                    holds: self.holds.of(a),
                    held: core.held(a),
                    stale_commands: core.stale_commands(a),
                }
            });
        }
    }
}

/// The state and contact publishers, and the states' batches for watchers.
/// How many of each arm's last states the real-time loop remembers the send time of, to time
/// the commands answering them.
const SENT_KEPT: usize = 8;

/// Seq and send time of an arm's last [`SENT_KEPT`] states, at `seq % SENT_KEPT`.
type Sent = [(u64, Instant); SENT_KEPT];

struct SimIo {
    names: Vec<String>,
    state_pubs: Vec<Pub<ArmState>>,
    state_batches: Vec<bus::Batcher<ArmState>>,
    contacts_pub: Pub<protocol::Contacts>,
    contacts_batch: bus::Batcher<protocol::Contacts>,
}

impl SimIo {
    /// Publish the state of every arm (batched too) and the contacts.
    fn publish(&self, core: &SimCore) -> Result<(), bus::BusError> {
        self.put(core, true, &mut [])
    }

    /// [`SimIo::publish`], noting in `sent[arm]` each state's seq and the time it went (the
    /// last [`SENT_KEPT`] of them, by seq).
    fn publish_timed(&self, core: &SimCore, sent: &mut [Sent]) -> Result<(), bus::BusError> {
        self.put(core, true, sent)
    }

    /// Publish the same state again (lockstep, for a controller started late): watchers
    /// have it already, the batches do not take it twice.
    fn republish(&self, core: &SimCore) -> Result<(), bus::BusError> {
        self.put(core, false, &mut [])
    }

    fn put(&self, core: &SimCore, batch: bool, sent: &mut [Sent]) -> Result<(), bus::BusError> {
        for (a, p) in self.state_pubs.iter().enumerate() {
            let s = core.state(a);
            if let Some(ring) = sent.get_mut(a) {
                ring[(s.seq % SENT_KEPT as u64) as usize] = (s.seq, Instant::now());
            }
            p.put_blocking(&s)?;
            if batch {
                self.state_batches[a].push(s);
            }
        }
        let contacts = core.contacts();
        self.contacts_pub.put_blocking(&contacts)?;
        if batch {
            self.contacts_batch.push(contacts);
        }
        Ok(())
    }

    /// Send the states still batched (the run's end).
    fn flush(&self) {
        for b in &self.state_batches {
            b.flush();
        }
        self.contacts_batch.flush();
    }
}

/// The simulator service: the scenario's world on the bus until `stop` (or the duration);
/// each arm's figures go to `board` (the live console's, [`panel`]).
pub async fn run(
    common: ServiceArgs,
    config: SimConfig,
    bus: Bus,
    stop: Stop,
    board: Arc<panel::Board>,
) -> anyhow::Result<()> {
    let mut s = scenario::catalog::load(&common.scenario)?;
    if let Some(hz) = config.rate_hz {
        SimCore::check_rate_hz(hz).with_context(|| format!("--rate-hz {hz}"))?;
        s.at_rate(hz);
    }
    let setup = scenario::build(&s)?;
    let names = setup.arm_names();
    let c = bus.cell().to_string();
    let mut state_pubs = Vec::new();
    let mut state_batches = Vec::new();
    for n in &names {
        state_pubs.push(bus.publisher(&arm::STATE.topic(&c, n)).await?);
        state_batches.push(bus::Batcher::new(&bus, &arm::STATE_BATCH.topic(&c, n), bus::WATCH_PERIOD).await?);
    }
    let contacts_pub = bus.publisher(&cell::CONTACTS.topic(&c)).await?;
    let contacts_batch = bus::Batcher::new(&bus, &cell::CONTACTS_BATCH.topic(&c), bus::WATCH_PERIOD).await?;
    let _token = bus.liveliness(protocol::Service::Sim).await?;
    let params = Arc::new(Mutex::new(SimParams { control_rate_hz: s.control_rate_hz }));
    let _params_task = bus::serve_params(&bus, protocol::Service::Sim, params.clone(), SimParams::validate).await?;
    let duration = config.duration_s.or(if common.lockstep { Some(s.duration_s) } else { None });
    let steps = duration.map(|d| (d * s.control_rate_hz).round() as u64);
    tracing::info!(scenario = %s.name, arms = ?names, lockstep = common.lockstep, rate_hz = s.control_rate_hz, "simulator running");
    let mut core = SimCore::new(setup.world, s.control_rate_hz, s.substeps);
    core.max_command_age_periods = config.max_command_age_periods;
    let io = SimIo { names, state_pubs, state_batches, contacts_pub, contacts_batch };
    if !common.lockstep {
        let mut cmd_subs = Vec::new();
        for n in &io.names {
            cmd_subs.push(bus.control_subscriber(&arm::COMMAND.topic(&c, n)).await?);
        }
        let out = config.out.clone();
        tokio::task::spawn_blocking(move || realtime(core, &io, cmd_subs, &stop, steps, &params, &board, out))
            .await
            .context("simulator thread")??;
        return Ok(());
    }
    let mut cmd_subs = Vec::new();
    let mut status_subs = Vec::new();
    for n in &io.names {
        cmd_subs.push(bus.queue_subscriber(&arm::COMMAND.topic(&c, n), 256).await?);
        status_subs.push(bus.queue_subscriber(&arm::STATUS.topic(&c, n), 256).await?);
    }
    let rt = tokio::runtime::Handle::current();
    let steps = steps.unwrap_or(u64::MAX);
    let (core, metrics) = tokio::task::spawn_blocking(move || -> anyhow::Result<_> {
        let holds = HoldLog::new(&io.names, &board);
        let mut ex = Lockstep { io: &io, cmd_subs, status_subs, stop: &stop, holds, rt };
        let mut stepper = Stepper::new(&s, setup.tasks, core);
        stepper.run(steps, &mut ex, |_| {})?;
        io.flush();
        let (core, metrics, _) = stepper.finish();
        Ok((core, metrics))
    })
    .await
    .context("simulator thread")??;
    if let Some(dir) = &config.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join("metrics.json");
        std::fs::write(&path, serde_json::to_string_pretty(&metrics)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
        tracing::info!("wrote {}", path.display());
    }
    tracing::info!(steps = core.seq(), "simulator stopped");
    Ok(())
}

/// Real time, on a thread of its own: publish the state, sleep to the next absolute
/// deadline, apply the newest command of each arm, step. A wake-up more than a period late
/// slips the schedule (no burst of catch-up steps); such periods and the time slipped are
/// reported at the end.
#[allow(clippy::too_many_arguments)] // the run's parts, each used once
fn realtime(
    mut core: SimCore,
    io: &SimIo,
    mut cmd_subs: Vec<Sub<ArmCommand>>,
    stop: &Stop,
    steps: Option<u64>,
    params: &Mutex<SimParams>,
    board: &panel::Board,
    out: Option<std::path::PathBuf>,
) -> anyhow::Result<()> {
    let cpu0 = crate::loop_times::cpu_s();
    let mut sent: Vec<Sent> = vec![[(u64::MAX, Instant::now()); SENT_KEPT]; io.names.len()];
    let mut loops = vec![crate::loop_times::LatencyHistogram::default(); io.names.len()];
    let mut holds = HoldLog::new(&io.names, board);
    let mut refused: Vec<Throttled> = io.names.iter().map(|_| Throttled::new()).collect();
    let mut behind = Throttled::new();
    let mut rate_hz = 1.0 / core.dt_s();
    let started = Instant::now();
    // Woken more than a period late (the machine stalled): the schedule slips instead of
    // stepping in a burst to catch up. Simulated time then lags the wall clock by the stall.
    let mut pacer = Pacer::new(AfterStall::Slip);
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
        io.publish_timed(&core, &mut sent)?;
        let dt = Duration::from_secs_f64(core.dt_s());
        let late = pacer.wait(dt);
        if late > dt {
            board.late_period();
            if late > dt * 5 {
                behind.warn(|n| {
                    tracing::warn!(
                        late_ms = late.as_secs_f64() * 1e3,
                        suppressed = n,
                        "simulator woke late (machine stalled): simulated time slips"
                    )
                });
            }
        }
        for (a, sub) in cmd_subs.iter_mut().enumerate() {
            let Some((cmd, at)) = sub.try_next_at() else { continue };
            // Timed against its own state's send, also when it comes a period or more late.
            let (seq, sent_at) = sent[a][(cmd.seq % SENT_KEPT as u64) as usize];
            if seq == cmd.seq {
                loops[a].record(at.saturating_duration_since(sent_at));
            }
            if let Err(e) = core.command(a, &cmd) {
                refused[a].warn(|n| tracing::warn!(arm = %io.names[a], suppressed = n, "command refused: {e}"));
            }
        }
        let t = core.t_s();
        core.step().map_err(|e| anyhow!(e).context(format!("simulation failed at t = {t:.4} s")))?;
        holds.update(&core);
    }
    io.flush();
    let q = |a: usize, p: f64| loops[a].quantile_us(p).map_or_else(|| "-".to_string(), |v| format!("{v:.0}"));
    tracing::info!(
        steps = core.seq(),
        wall_s = started.elapsed().as_secs_f64(),
        late_periods = pacer.late_periods(),
        slipped_s = pacer.slipped().as_secs_f64(),
        watchdog_holds = holds.total(),
        stale_commands = (0..io.names.len()).map(|a| core.stale_commands(a)).sum::<u64>(),
        answered = %answered(&core, io.names.len()),
        loop_us = %(0..io.names.len()).map(|a| format!("{}: p50 {} p99 {}", io.names[a], q(a, 0.5), q(a, 0.99))).collect::<Vec<_>>().join(", "),
        "simulator stopped"
    );
    if let Some(dir) = out {
        let report = crate::loop_times::RealtimeReport {
            steps: core.seq(),
            wall_s: started.elapsed().as_secs_f64(),
            late_periods: pacer.late_periods(),
            watchdog_holds: holds.total(),
            cpu_s: crate::loop_times::cpu_s().zip(cpu0).map(|(b, a)| b - a),
            arms: (0..io.names.len())
                .map(|a| {
                    let (n, of) = core.answered_periods(a);
                    crate::loop_times::ArmLoop {
                        arm: io.names[a].clone(),
                        answered: [n, of],
                        timed: loops[a].len(),
                        loop_p50_us: loops[a].quantile_us(0.5),
                        loop_p99_us: loops[a].quantile_us(0.99),
                        loop_max_us: loops[a].quantile_us(1.0),
                    }
                })
                .collect(),
        };
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join("realtime.json");
        std::fs::write(&path, serde_json::to_string_pretty(&report)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
        tracing::info!("wrote {}", path.display());
    }
    Ok(())
}

/// The share of periods answered by a fresh command since each arm's first, the worst arm's:
/// `answered/periods`.
fn answered(core: &SimCore, arms: usize) -> String {
    let worst = (0..arms).map(|a| core.answered_periods(a)).min_by(|x, y| {
        let share = |(n, of): (u64, u64)| if of == 0 { 0.0 } else { n as f64 / of as f64 };
        share(*x).total_cmp(&share(*y))
    });
    let (n, of) = worst.unwrap_or((0, 0));
    format!("{n}/{of}")
}

/// Lockstep over the bus: the states are answered by the controller service.
struct Lockstep<'a> {
    io: &'a SimIo,
    cmd_subs: Vec<Sub<ArmCommand>>,
    status_subs: Vec<Sub<ControllerStatus>>,
    stop: &'a Stop,
    holds: HoldLog,
    rt: tokio::runtime::Handle,
}

impl Exchange<SimCore> for Lockstep<'_> {
    fn answer(&mut self, core: &SimCore, answers: &mut Vec<Answer>) -> Result<bool, BoxError> {
        if stopped(self.stop) {
            return Ok(false);
        }
        self.io.publish(core)?;
        let seq = core.seq();
        for a in 0..self.io.names.len() {
            let name = &self.io.names[a];
            let (io, stop) = (self.io, self.stop);
            let Some(cmd) =
                self.rt.block_on(wait_seq(&mut self.cmd_subs[a], seq, stop, name, "command", |m| m.seq, io, core))
            else {
                return Ok(false);
            };
            let Some(status) =
                self.rt.block_on(wait_seq(&mut self.status_subs[a], seq, stop, name, "status", |m| m.seq, io, core))
            else {
                return Ok(false);
            };
            answers.push(Answer { cmd, status });
        }
        Ok(true)
    }

    fn refused(&mut self, arm: usize, error: BoxError) -> Result<(), BoxError> {
        tracing::warn!(arm = %self.io.names[arm], "command refused: {error}");
        Ok(())
    }

    fn stepped(&mut self, core: &SimCore) {
        self.holds.update(core);
    }
}

/// Wait for the message answering state `seq`. While waiting, the states are published
/// again every 200 ms, so a controller that starts (or restarts) late still gets them.
#[allow(clippy::too_many_arguments)]
async fn wait_seq<M: protocol::Message>(
    sub: &mut Sub<M>,
    seq: u64,
    stop: &Stop,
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
                if let Err(e) = io.republish(core) {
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
