//! The services on the bus: `veer sim`, `veer control`, `veer perceive`, `veer router`,
//! and `veer up` (all of them in one process). Each wires a pure core (`simulator`,
//! `controller::service`, `perception`) to typed topics; the cores do the work.
//!
//! Timing. Real time: the simulator steps on the wall clock, applies the latest command
//! (zero-order hold; held after 3 periods without one), and publishes state every period.
//! Lockstep (`--lockstep`): the simulator publishes state `seq` N and waits for every arm's
//! command answering N; perception answers each state with obstacles and targets stamped
//! with its time; the controller waits for those. Deterministic: a lockstep run writes the
//! same metrics as `veer scenario run`.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow, bail};
use bus::{Bus, BusArgs};
use clap::Args;
use controller::ControlCore;
use protocol::{ArmState, arm, cell};
use scenario::Scenario;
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
    /// Oldest perception data (ms, message time) before the task stops.
    #[arg(long, default_value_t = 100.0)]
    pub max_perception_age_ms: f64,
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

/// Arm names (key chunks) of a scenario's cell.
pub fn arm_names(s: &Scenario) -> anyhow::Result<Vec<String>> {
    let cell = scenario::run::cell_of(s).map_err(|e| anyhow!("{e}"))?;
    Ok(cell.arms.iter().map(|a| a.name.clone()).collect())
}

fn load(name: &str) -> anyhow::Result<Scenario> {
    scenario::catalog::load(name).map_err(|e| anyhow!("{e}"))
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

/// The simulator service.
pub async fn sim(args: SimArgs, bus: Bus, stop: watch::Receiver<bool>) -> anyhow::Result<()> {
    let s = load(&args.common.scenario)?;
    let names = arm_names(&s)?;
    let (world, _, source) = scenario::build(&s).map_err(|e| anyhow!("{e}"))?;
    let mut rec = scenario::record::Recorder::new(&s, &world);
    let mut core = SimCore::new(world, s.control_rate_hz, s.substeps);
    let c = bus.cell().to_string();
    let mut state_pubs = Vec::new();
    let mut cmd_subs = Vec::new();
    let mut status_subs = Vec::new();
    for n in &names {
        state_pubs.push(bus.publisher(&arm::STATE.topic(&c, n)).await?);
        if args.common.lockstep {
            cmd_subs.push(bus.queue_subscriber(&arm::COMMAND.topic(&c, n), 256).await?);
            status_subs.push(bus.queue_subscriber(&arm::STATUS.topic(&c, n), 256).await?);
        } else {
            cmd_subs.push(bus.subscriber(&arm::COMMAND.topic(&c, n)).await?);
        }
    }
    let contacts_pub = bus.publisher(&cell::CONTACTS.topic(&c)).await?;
    let _token = bus.liveliness("sim").await?;
    let duration = args.duration_s.or(if args.common.lockstep { Some(s.duration_s) } else { None });
    let steps = duration.map(|d| (d * s.control_rate_hz).round() as u64);
    tracing::info!(scenario = %s.name, arms = ?names, lockstep = args.common.lockstep, rate_hz = s.control_rate_hz, "simulator running");
    let dt = Duration::from_secs_f64(core.dt_s());
    let mut ticker = tokio::time::interval(dt);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut held_logged = vec![false; names.len()];
    loop {
        if stopped(&stop) || steps.is_some_and(|n| core.seq() >= n) {
            break;
        }
        let k = core.seq();
        let t = core.t_s();
        if args.common.lockstep {
            rec.measure(k as usize, t, core.world());
        }
        for (a, p) in state_pubs.iter().enumerate() {
            p.put(&core.state(a)).await?;
        }
        contacts_pub.put(&core.contacts()).await?;
        if args.common.lockstep {
            for a in 0..names.len() {
                let states: Vec<ArmState> = (0..names.len()).map(|b| core.state(b)).collect();
                let cmd =
                    wait_seq(&mut cmd_subs[a], k, &stop, &names[a], "command", |m| m.seq, &state_pubs, &states).await;
                let Some(cmd) = cmd else { break };
                let status =
                    wait_seq(&mut status_subs[a], k, &stop, &names[a], "status", |m| m.seq, &state_pubs, &states).await;
                let Some(status) = status else { break };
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
                    tracing::warn!(arm = %names[a], "command refused: {e}");
                }
            }
            if stopped(&stop) {
                break;
            }
            rec.end_step(t);
        } else {
            ticker.tick().await;
            for (a, sub) in cmd_subs.iter_mut().enumerate() {
                let mut latest = None;
                while let Some(cmd) = sub.try_next() {
                    latest = Some(cmd);
                }
                if let Some(cmd) = latest
                    && let Err(e) = core.command(a, &cmd)
                {
                    tracing::warn!(arm = %names[a], "command refused: {e}");
                }
            }
        }
        core.step().map_err(|e| anyhow!("simulation failed at t = {t:.4} s: {e}"))?;
        for (a, logged) in held_logged.iter_mut().enumerate() {
            let held = core.held(a);
            if held != *logged {
                if held {
                    tracing::warn!(arm = %names[a], t_s = core.t_s(), "no command for 3 periods: holding the arm");
                } else {
                    tracing::info!(arm = %names[a], t_s = core.t_s(), "commands back: resuming");
                }
                *logged = held;
            }
        }
    }
    if args.common.lockstep
        && let Some(dir) = &args.out
    {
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

/// Wait for the message answering state `seq`. While waiting, the states are published
/// again every 200 ms, so a controller that starts (or restarts) late still gets them.
#[allow(clippy::too_many_arguments)]
async fn wait_seq<M: protocol::Message>(
    sub: &mut bus::Sub<M>,
    seq: u64,
    stop: &watch::Receiver<bool>,
    arm: &str,
    what: &str,
    seq_of: impl Fn(&M) -> u64,
    state_pubs: &[bus::Pub<ArmState>],
    states: &[ArmState],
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
                for (p, st) in state_pubs.iter().zip(states) {
                    if let Err(e) = p.put(st).await {
                        tracing::warn!("cannot publish state: {e}");
                    }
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
    let s = load(&args.common.scenario)?;
    let names = arm_names(&s)?;
    let (_, cores, _) = scenario::build(&s).map_err(|e| anyhow!("{e}"))?;
    let _token = bus.liveliness("control").await?;
    let params = Arc::new(Mutex::new(s.controller.clone()));
    let _params_task = bus::serve_params(&bus, "control", params.clone(), |p: &controller::ControllerParams| {
        p.validate().map_err(|e| e.to_string())
    })
    .await?;
    let c = bus.cell().to_string();
    let mut tasks = Vec::new();
    for (a, mut core) in cores.into_iter().enumerate() {
        core.max_perception_age_ns = (args.max_perception_age_ms * 1e6).round() as u64;
        let bus = bus.clone();
        let names = names.clone();
        let c = c.clone();
        let stop = stop.clone();
        let params = params.clone();
        let lockstep = args.common.lockstep;
        tasks.push(tokio::spawn(
            async move { control_arm(a, &mut core, &names, &bus, &c, lockstep, stop, params).await },
        ));
    }
    tracing::info!(scenario = %s.name, arms = ?names, lockstep = args.common.lockstep, method = s.controller.method.label(), "controller running");
    for t in tasks {
        t.await.map_err(|e| anyhow!("controller task: {e}"))??;
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
async fn control_arm(
    a: usize,
    core: &mut ControlCore,
    names: &[String],
    bus: &Bus,
    c: &str,
    lockstep: bool,
    stop: watch::Receiver<bool>,
    params: Arc<Mutex<controller::ControllerParams>>,
) -> anyhow::Result<()> {
    let name = &names[a];
    let mut state_sub = if lockstep {
        bus.queue_subscriber(&arm::STATE.topic(c, name), 256).await?
    } else {
        bus.subscriber(&arm::STATE.topic(c, name)).await?
    };
    let mut obstacles_sub = bus.subscriber(&cell::OBSTACLES.topic(c)).await?;
    let mut target_sub = bus.subscriber(&arm::TARGET.topic(c, name)).await?;
    let mut other_subs = Vec::new();
    for (b, n) in names.iter().enumerate() {
        if b != a {
            other_subs.push(bus.subscriber(&arm::STATE.topic(c, n)).await?);
        }
    }
    let cmd_pub = bus.publisher(&arm::COMMAND.topic(c, name)).await?;
    let status_pub = bus.publisher(&arm::STATUS.topic(c, name)).await?;
    let mut last_obstacles: Option<protocol::ObstacleSet> = None;
    let mut last_target: Option<protocol::TaskTargetMsg> = None;
    let mut last_others: Vec<Option<ArmState>> = vec![None; other_subs.len()];
    let mut applied = core.controller().params().clone();
    let mut stale_logged = false;
    loop {
        let state = tokio::select! {
            s = state_sub.next() => match s { Some(s) => s, None => break },
            _ = wait_stop(stop.clone()) => break,
        };
        // Parameters changed over the queryable apply from this step.
        let wanted = params.lock().map(|p| p.clone()).unwrap_or_else(|p| p.into_inner().clone());
        if wanted != applied {
            match core.controller_mut().set_params(wanted.clone()) {
                Ok(()) => tracing::info!(arm = %name, method = wanted.method.label(), "parameters applied"),
                Err(e) => tracing::warn!(arm = %name, "parameters refused: {e}"),
            }
            applied = wanted;
        }
        let deadline = Instant::now() + Duration::from_millis(if lockstep { 2000 } else { 0 });
        loop {
            while let Some(m) = obstacles_sub.try_next() {
                last_obstacles = Some(m);
            }
            while let Some(m) = target_sub.try_next() {
                last_target = Some(m);
            }
            for (i, sub) in other_subs.iter_mut().enumerate() {
                while let Some(m) = sub.try_next() {
                    last_others[i] = Some(m);
                }
            }
            let fresh = |stamp: Option<u64>| stamp.is_some_and(|s| s >= state.stamp_ns);
            let ready = !lockstep
                || (fresh(last_obstacles.as_ref().map(|m| m.stamp_ns))
                    && fresh(last_target.as_ref().map(|m| m.stamp_ns))
                    && last_others.iter().all(|o| o.as_ref().is_some_and(|o| o.seq >= state.seq)));
            if ready || Instant::now() >= deadline || stopped(&stop) {
                break;
            }
            tokio::time::sleep(Duration::from_micros(50)).await;
        }
        if let Some(m) = &last_obstacles
            && let Err(e) = core.on_obstacles(m)
        {
            tracing::warn!(arm = %name, "obstacles refused: {e}");
        }
        if let Some(m) = &last_target
            && let Err(e) = core.on_target(m)
        {
            tracing::warn!(arm = %name, "target refused: {e}");
        }
        for (i, o) in last_others.iter().enumerate() {
            if let Some(o) = o {
                let _ = core.on_other_state(i, o);
            }
        }
        core.dropped = [state_sub.drops(), obstacles_sub.drops(), target_sub.drops()]
            .into_iter()
            .filter(|d| d.count > 0)
            .map(|d| protocol::DropCount { topic: d.topic, count: d.count, last_reason: d.last_reason })
            .collect();
        let started = Instant::now();
        match core.step(&state) {
            Ok((cmd, mut status)) => {
                status.compute_time_ns = started.elapsed().as_nanos() as u64;
                if status.stale_perception != stale_logged {
                    if status.stale_perception {
                        tracing::warn!(arm = %name, "perception is stale: task stopped, avoidance goes on");
                    } else {
                        tracing::info!(arm = %name, "perception fresh again: task resumed");
                    }
                    stale_logged = status.stale_perception;
                }
                cmd_pub.put(&cmd).await?;
                status_pub.put(&status).await?;
            }
            Err(e) => tracing::warn!(arm = %name, seq = state.seq, "step failed: {e}"),
        }
    }
    Ok(())
}

async fn wait_stop(mut stop: watch::Receiver<bool>) {
    while !*stop.borrow() {
        if stop.changed().await.is_err() {
            std::future::pending::<()>().await;
        }
    }
}

/// The perception service (scenario source).
pub async fn perceive(args: PerceiveArgs, bus: Bus, stop: watch::Receiver<bool>) -> anyhow::Result<()> {
    let s = load(&args.common.scenario)?;
    let names = arm_names(&s)?;
    let (_, _, source) = scenario::build(&s).map_err(|e| anyhow!("{e}"))?;
    let c = bus.cell().to_string();
    let _token = bus.liveliness("perceive").await?;
    let obstacles_pub = bus.publisher(&cell::OBSTACLES.topic(&c)).await?;
    let mut target_pubs = Vec::new();
    for n in &names {
        target_pubs.push(bus.publisher(&arm::TARGET.topic(&c, n)).await?);
    }
    // The clock is the simulator's: perception answers each state of the first arm.
    let mut clock = if args.common.lockstep {
        bus.queue_subscriber(&arm::STATE.topic(&c, &names[0]), 256).await?
    } else {
        bus.subscriber(&arm::STATE.topic(&c, &names[0])).await?
    };
    tracing::info!(scenario = %s.name, source = "scenario", lockstep = args.common.lockstep, "perception running");
    let min_gap_ns = if args.common.lockstep { 0 } else { (1e9 / args.obstacle_rate_hz.max(0.1)) as u64 };
    let mut last_obstacles: Option<u64> = None;
    loop {
        let state = tokio::select! {
            s = clock.next() => match s { Some(s) => s, None => break },
            _ = wait_stop(stop.clone()) => break,
        };
        let t = state.stamp_ns as f64 / 1e9;
        if last_obstacles.is_none_or(|l| state.stamp_ns.saturating_sub(l) >= min_gap_ns)
            || state.stamp_ns < last_obstacles.unwrap_or(0)
        {
            obstacles_pub.put(&source.obstacles(t)).await?;
            last_obstacles = Some(state.stamp_ns);
        }
        for (a, p) in target_pubs.iter().enumerate() {
            p.put(&source.target(a, t)).await?;
        }
    }
    Ok(())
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
    Ok(())
}

/// `veer up`: every service in this process, each with its own session. The simulator's
/// session listens (on `--listen`, default a free loopback port) and the others connect
/// to it, so no multicast and no router are needed.
pub async fn up(args: SimArgs, bus_args: BusArgs, stop: watch::Receiver<bool>) -> anyhow::Result<()> {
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
    let common = ServiceArgs { bus: bus_args, ..args.common.clone() };
    let c = tokio::spawn(control(
        ControlArgs { common: common.clone(), max_perception_age_ms: 100.0 },
        control_bus,
        stop.clone(),
    ));
    let p = tokio::spawn(perceive(
        PerceiveArgs { common: common.clone(), obstacle_rate_hz: 30.0 },
        perceive_bus,
        stop.clone(),
    ));
    // Let the controller and perception subscribe before the first state.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let result = sim(SimArgs { common, ..args }, sim_bus, stop).await;
    c.abort();
    p.abort();
    if let Err(e) = &result {
        bail!("simulator: {e:#}");
    }
    Ok(())
}
