//! The bridge on the bus (`veer view`), and the same bridge for `veer up` and in-process
//! scenario runs. The bridge has its own session; obstacles come through
//! latest-value subscriptions (the scene needs only the newest), the streams plotted at the
//! full rate and the skeletons through bounded FIFO queues, all decoded in their callbacks, so a slow viewer
//! only ever drops the bridge's oldest messages and never holds back the control loop; the
//! logging runs on a thread of its own.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use bus::{Bus, Stop};
use clap::Args;
use protocol::{ArmCommand, ArmState, ControllerStatus, TaskTargetMsg, arm, cell};
use scenario::Scenario;

use crate::feed::Feed;
use crate::merge::{Item, Merge};
use crate::sink::{DEFAULT_URL, Sinks};
use crate::{ArmView, Bridge, BridgeParams, CellView, Thresholds, ViewerError};

/// Where the bridge's Rerun stream goes, and how it draws.
#[derive(Debug, Clone, Default, Args)]
pub struct SinkArgs {
    /// Stream to a running Rerun viewer at this URL; `--viewer` alone means the viewer on
    /// this machine (rerun+http://127.0.0.1:9876/proxy).
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = DEFAULT_URL)]
    pub viewer: Option<String>,
    /// Write the recording to this .rrd file.
    #[arg(long, value_name = "FILE.rrd")]
    pub save: Option<PathBuf>,
    /// Start the Rerun viewer (`rerun` on PATH) and stream to it.
    #[arg(long)]
    pub spawn: bool,
    /// Rate of the 3D scene (Hz of simulated time); scalars go at the full rate. Default 50.
    #[arg(long)]
    pub scene_rate_hz: Option<f64>,
    /// Bridge parameters (TOML: scene_rate_hz, trail_points, force_scale_m_per_n,
    /// max_arrow_m, frame_axis_m).
    #[arg(long, value_name = "FILE.toml")]
    pub viewer_config: Option<PathBuf>,
}

impl SinkArgs {
    /// The sinks these flags name.
    pub fn sinks(&self) -> Sinks {
        Sinks { connect: self.viewer.clone(), save: self.save.clone(), spawn: self.spawn }
    }

    /// The bridge parameters: the file's, then the flags'.
    pub fn params(&self) -> anyhow::Result<BridgeParams> {
        let mut p = match &self.viewer_config {
            Some(path) => {
                let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
                toml::from_str(&text).with_context(|| format!("{}", path.display()))?
            }
            None => BridgeParams::default(),
        };
        if let Some(r) = self.scene_rate_hz {
            p.scene_rate_hz = r;
        }
        p.validate()?;
        Ok(p)
    }
}

/// `veer view`.
#[derive(Debug, Clone, Args)]
pub struct ViewArgs {
    /// Scenario (built-in name or .toml file) that defines the cell to draw.
    #[arg(long, default_value = "dual-lwr-imitation")]
    pub scenario: String,
    /// Where the recording goes.
    #[command(flatten)]
    pub sinks: SinkArgs,
    /// How the bridge process is scheduled: `idle` (Linux SCHED_IDLE: it runs only on CPU
    /// time nothing else wants, so the control loop's processes on the same machine are
    /// never held up by it; on a saturated machine the bridge falls behind and drops its
    /// oldest messages) or `normal` (at `--nice`).
    #[arg(long, value_enum, default_value_t = Sched::Idle)]
    pub sched: Sched,
    /// Scheduling niceness with `--sched normal` (0 to 19; higher yields the CPU to the
    /// control loop's processes). Default 10.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u8).range(0..=19))]
    pub nice: u8,
    /// Take the streams published with every state (states, commands, controller statuses,
    /// targets, contacts) message by message (as the controller and the simulator receive
    /// them) instead of from their batches (`arm/<arm>/batch/…`, `sim/batch/contacts`, ten a
    /// second, off the control path). For a replayed recording (recordings keep the
    /// messages, not the batches) or a cell whose publishers do not batch.
    #[arg(long)]
    pub every_message: bool,
    /// The bus flags.
    #[command(flatten)]
    pub bus: bus::BusArgs,
}

/// How `veer view` is scheduled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Sched {
    /// SCHED_IDLE: only CPU time nothing else wants.
    Idle,
    /// The normal scheduler, at `--nice`.
    Normal,
}

/// Lower this process's scheduling priority: SCHED_IDLE (`chrt --idle`) or niceness `nice`
/// (`renice`); threads started afterwards inherit it. Says why when it cannot.
pub fn lower_priority(sched: Sched, nice: u8) {
    let (pid, nice_s) = (std::process::id().to_string(), nice.to_string());
    let (tool, args): (&str, Vec<&str>) = match sched {
        Sched::Idle => ("chrt", vec!["--idle", "-p", "0", &pid]),
        Sched::Normal if nice == 0 => return,
        Sched::Normal => ("renice", vec!["-n", &nice_s, "-p", &pid]),
    };
    match std::process::Command::new(tool).args(&args).output() {
        Ok(o) if o.status.success() => {}
        Ok(o) => eprintln!(
            "veer view: `{tool} {}` failed, running at normal priority: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr).trim()
        ),
        Err(e) => eprintln!("veer view: no `{tool}` ({e}), running at normal priority"),
    }
}

/// The cell of a scenario as the bridge draws it.
pub fn cell_view(s: &Scenario) -> anyhow::Result<CellView> {
    let setup = scenario::build(s)?;
    let c = &s.controller;
    let thresholds = Thresholds { d_i_m: c.d_i_m, d_m_m: c.d_m_m, d_b_m: c.d_b_m };
    Ok(CellView {
        arms: setup
            .models
            .iter()
            .map(|model| ArmView { name: model.name.clone(), model: model.clone(), thresholds })
            .collect(),
        sensor_obstacles: setup.obstacles.iter().filter(|o| o.force_sensor).map(|o| o.obstacle.id).collect(),
        camera: s.camera.as_ref().map(|c| c.kind),
    })
}

/// Open the bridge of scenario `s` into `sinks`.
pub fn open_bridge(s: &Scenario, sinks: &Sinks, params: BridgeParams) -> anyhow::Result<Bridge> {
    let cell = cell_view(s)?;
    let rec = crate::sink::open("veer", Some(&format!("veer-{}", s.name)), sinks)?;
    Ok(Bridge::new(rec, &cell, params)?)
}

/// Feeds an in-process scenario run to the bridge; the first error is kept, the run goes
/// on.
pub struct RunObserver {
    /// The bridge.
    pub bridge: Bridge,
    /// The first logging error, if any.
    pub error: Option<ViewerError>,
}

impl RunObserver {
    fn keep(&mut self, r: Result<(), ViewerError>) {
        if let Err(e) = r
            && self.error.is_none()
        {
            self.error = Some(e);
        }
    }
}

impl scenario::Observer for RunObserver {
    fn skeleton(&mut self, msg: &protocol::Skeleton) {
        let r = self.bridge.skeleton(msg);
        self.keep(r);
    }
    fn obstacles(&mut self, msg: &protocol::ObstacleSet) {
        let r = self.bridge.obstacles(msg);
        self.keep(r);
    }
    fn target(&mut self, a: usize, msg: &TaskTargetMsg) {
        let r = self.bridge.target(a, msg);
        self.keep(r);
    }
    fn state(&mut self, a: usize, msg: &ArmState) {
        let r = self.bridge.state(a, msg);
        self.keep(r);
    }
    fn status(&mut self, a: usize, msg: &ControllerStatus) {
        let r = self.bridge.status(a, msg);
        self.keep(r);
    }
    fn command(&mut self, a: usize, msg: &ArmCommand) {
        let r = self.bridge.command(a, msg);
        self.keep(r);
    }
    fn contacts(&mut self, msg: &protocol::Contacts) {
        let r = self.bridge.contacts(msg);
        self.keep(r);
    }
    fn camera(&mut self, detections: &protocol::CameraDetections, image: Option<&protocol::CameraImage>) {
        if let Some(img) = image {
            let r = self.bridge.camera_image(img);
            self.keep(r);
        }
        let r = self.bridge.camera_detections(detections);
        self.keep(r);
    }
    fn camera_image_gap_ns(&self) -> Option<u64> {
        Some(self.bridge.camera_image_gap_ns())
    }
}

struct ArmSubs {
    state: Feed<ArmState>,
    status: Feed<ControllerStatus>,
    command: Feed<ArmCommand>,
    target: Feed<TaskTargetMsg>,
}

/// Capacity of each of the bridge's FIFO subscriptions: about 2 s of a 1 kHz stream.
const QUEUE: usize = 2048;

/// `veer view`: open the sinks, then bridge until `stop`.
pub async fn run(args: ViewArgs, bus: Bus, stop: Stop) -> anyhow::Result<()> {
    let s = scenario::catalog::load(&args.scenario)?;
    let sinks = args.sinks.sinks();
    let bridge = open_bridge(&s, &sinks, args.sinks.params()?)?;
    tracing::info!(?sinks, "viewer sinks open");
    run_bridge(&s, bus, bridge, stop, args.every_message).await
}

/// The bridge on the bus: subscribe to every topic of the cell and log to Rerun until
/// `stop`. The streams published with every state (states, commands, statuses, targets,
/// contacts) come from their batches ([`Feed`]), or message by message with
/// `every_message`.
pub async fn run_bridge(
    s: &Scenario,
    bus: Bus,
    mut bridge: Bridge,
    stop: Stop,
    every_message: bool,
) -> anyhow::Result<()> {
    let names = scenario::build(s)?.arm_names();
    let c = bus.cell().to_string();
    let mut arms = Vec::new();
    for n in &names {
        let (state, command) = (arm::STATE.topic(&c, n), arm::COMMAND.topic(&c, n));
        let (state_batch, command_batch) = (arm::STATE_BATCH.topic(&c, n), arm::COMMAND_BATCH.topic(&c, n));
        let (status, status_batch) = (arm::STATUS.topic(&c, n), arm::STATUS_BATCH.topic(&c, n));
        arms.push(ArmSubs {
            state: Feed::new(&bus, &state, &state_batch, every_message, QUEUE).await?,
            status: Feed::new(&bus, &status, &status_batch, every_message, QUEUE).await?,
            command: Feed::new(&bus, &command, &command_batch, every_message, QUEUE).await?,
            target: Feed::new(&bus, &arm::TARGET.topic(&c, n), &arm::TARGET_BATCH.topic(&c, n), every_message, QUEUE)
                .await?,
        });
    }
    // The scene needs only the newest obstacles; the streams plotted at the
    // full rate and the skeletons (one message per person) go through bounded queues.
    let mut obstacles = bus.subscriber(&cell::OBSTACLES.topic(&c)).await?;
    let mut human = bus.queue_subscriber(&cell::SKELETON.topic(&c), QUEUE).await?;
    let mut contacts =
        Feed::new(&bus, &cell::CONTACTS.topic(&c), &cell::CONTACTS_BATCH.topic(&c), every_message, QUEUE).await?;
    // The camera: the newest frame and what was found in it are enough.
    let mut camera_image = bus.subscriber(&cell::CAMERA_IMAGE.topic(&c)).await?;
    let mut camera_found = bus.subscriber(&cell::CAMERA_DETECTIONS.topic(&c)).await?;
    let _token = bus.liveliness(protocol::Service::View).await?;
    tracing::info!(scenario = %s.name, arms = ?names, "viewer bridge running");
    let result = tokio::task::spawn_blocking(move || -> anyhow::Result<u64> {
        let mut logged = 0u64;
        let mut failed = 0u64;
        let mut last_stamp = 0u64;
        let mut bad: Vec<u64> = Vec::new();
        let mut revs: Vec<Option<u32>> = vec![None; names.len()];
        let mut last_warn: Option<Instant> = None;
        let mut note = |r: Result<(), ViewerError>, logged: &mut u64| match r {
            Ok(()) => *logged += 1,
            Err(e) => {
                failed += 1;
                if last_warn.is_none_or(|t| t.elapsed() > Duration::from_secs(5)) {
                    tracing::warn!(failed, "viewer: {e}");
                    last_warn = Some(Instant::now());
                }
            }
        };
        // The streams published with every state, put in stamp order (`merge`): per arm
        // state, target, command, status; then the contacts.
        let mut merge = Merge::new(4 * arms.len() + 1);
        let contacts_stream = 4 * arms.len();
        loop {
            let stopping = *stop.borrow();
            let mut any = false;
            while let Some(m) = obstacles.try_next() {
                last_stamp = last_stamp.max(m.stamp_ns);
                note(bridge.obstacles(&m), &mut logged);
                any = true;
            }
            while let Some(m) = human.try_next() {
                note(bridge.skeleton(&m), &mut logged);
                any = true;
            }
            let now = Instant::now();
            {
                let mut out = |item: Item| match item {
                    Item::State(a, m) => {
                        last_stamp = last_stamp.max(m.stamp_ns);
                        note(bridge.state(a, &m), &mut logged);
                    }
                    Item::Contacts(m) => note(bridge.contacts(&m), &mut logged),
                    Item::Target(a, m) => note(bridge.target(a, &m), &mut logged),
                    Item::Command(a, m) => note(bridge.command(a, &m), &mut logged),
                    Item::Status(a, m) => {
                        if revs[a].is_some_and(|r| r != m.params_rev) {
                            // Parameters changed: the distances of the plots and colours follow.
                            match fetch_thresholds(&bus) {
                                Ok(t) => note(bridge.set_thresholds(a, t), &mut logged),
                                Err(e) => tracing::warn!("viewer: cannot read the controller's parameters: {e:#}"),
                            }
                        }
                        revs[a] = Some(m.params_rev);
                        note(bridge.status(a, &m), &mut logged);
                    }
                };
                for (a, subs) in arms.iter_mut().enumerate() {
                    let k = 4 * a;
                    any |= subs.state.drain(|m| merge.push(k, Item::State(a, m), now, &mut out));
                    any |= subs.target.drain(|m| merge.push(k + 1, Item::Target(a, m), now, &mut out));
                    any |= subs.command.drain(|m| merge.push(k + 2, Item::Command(a, m), now, &mut out));
                    any |= subs.status.drain(|m| merge.push(k + 3, Item::Status(a, m), now, &mut out));
                }
                any |= contacts.drain(|m| merge.push(contacts_stream, Item::Contacts(m), now, &mut out));
                if stopping {
                    merge.drain(&mut out);
                } else {
                    merge.release(now, &mut out);
                }
            }
            while let Some(m) = camera_image.try_next() {
                note(bridge.camera_image(&m), &mut logged);
                any = true;
            }
            while let Some(m) = camera_found.try_next() {
                note(bridge.camera_detections(&m), &mut logged);
                any = true;
            }
            // Bad messages the bridge itself received: the counts are cheap to read, the
            // reasons are copied only when a count grew.
            bad.resize(5 + 4 * arms.len(), 0);
            let cell_counts = [
                obstacles.drop_count(),
                human.drop_count(),
                contacts.drop_count(),
                camera_image.drop_count(),
                camera_found.drop_count(),
            ];
            for (i, c) in cell_counts.into_iter().enumerate() {
                if c > bad[i] {
                    bad[i] = c;
                    let d = match i {
                        0 => obstacles.drops(),
                        1 => human.drops(),
                        2 => contacts.drops(),
                        3 => camera_image.drops(),
                        _ => camera_found.drops(),
                    };
                    note(bridge.drops(last_stamp, &d.topic, d.count, &d.last_reason), &mut logged);
                }
            }
            for (a, subs) in arms.iter().enumerate() {
                let counts = [
                    subs.state.drop_count(),
                    subs.status.drop_count(),
                    subs.command.drop_count(),
                    subs.target.drop_count(),
                ];
                for (j, c) in counts.into_iter().enumerate() {
                    let i = 5 + 4 * a + j;
                    if c > bad[i] {
                        bad[i] = c;
                        let d = match j {
                            0 => subs.state.drops(),
                            1 => subs.status.drops(),
                            2 => subs.command.drops(),
                            _ => subs.target.drops(),
                        };
                        note(bridge.drops(last_stamp, &d.topic, d.count, &d.last_reason), &mut logged);
                    }
                }
            }
            if stopping {
                break;
            }
            if !any {
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        if let Err(e) = bridge.flush() {
            tracing::warn!("viewer: flushing the recording: {e}");
        }
        Ok(logged)
    })
    .await
    .context("viewer thread")??;
    tracing::info!(messages = result, "viewer bridge stopped");
    Ok(())
}

/// The controller's distances from its parameters queryable.
fn fetch_thresholds(bus: &Bus) -> anyhow::Result<Thresholds> {
    let v = bus.params_blocking(protocol::Service::Control, Duration::from_millis(500))?;
    let get = |k: &str| v[k].as_f64().ok_or_else(|| anyhow!("parameter `{k}` missing in {v}"));
    Ok(Thresholds { d_i_m: get("d_i_m")?, d_m_m: get("d_m_m")?, d_b_m: get("d_b_m")? })
}
