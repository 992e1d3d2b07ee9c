//! `veer up`: every service of the cell in this process, each with its own Zenoh session.
//! The simulator's session listens (on `--listen`, default a free loopback port) and the
//! others connect to it, so no multicast and no router are needed. The simulator starts
//! once the controller, perception (and the viewer bridge, when asked for) have declared
//! their liveliness tokens — each does so after its subscriptions — or fails after a
//! timeout naming the ones missing. When the simulator ends (duration or Ctrl-C) the others
//! are stopped and their sessions closed.

use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use bus::{Bus, BusArgs, Stop, wait_stop};
use controller::ControlConfig;
use perception::PerceiveConfig;
use protocol::Service;
use simulator::SimConfig;
use tokio::sync::watch;

/// How long `veer up` waits for its services to be alive.
pub const READY_TIMEOUT: Duration = Duration::from_secs(20);

/// Wait until every service in `names` has a liveliness token in the cell of `bus`;
/// `gone` names a service that ended before (its error is reported by whoever joins it).
pub async fn wait_alive(
    bus: &Bus,
    names: &[&str],
    timeout: Duration,
    gone: impl Fn() -> Option<&'static str>,
) -> anyhow::Result<()> {
    let started = Instant::now();
    loop {
        if let Some(service) = gone() {
            bail!("the {service} stopped before it was ready");
        }
        let alive = bus.alive().await?;
        let missing: Vec<&str> = names.iter().copied().filter(|n| !alive.iter().any(|a| a == n)).collect();
        if missing.is_empty() {
            return Ok(());
        }
        if started.elapsed() > timeout {
            bail!(
                "the {} service(s) did not declare their liveliness tokens (veer/{}/health/…) within {:.0} s; \
                 alive: {alive:?}",
                missing.join(", "),
                bus.cell(),
                timeout.as_secs_f64()
            );
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// Run the cell: scenario and lockstep from `common`, its bus flags for every session, `sim`
/// for the simulator (duration, metrics), `viewer` the bridge's sinks and parameters when
/// it is to run too; the controller and perception with their defaults. The simulator and
/// the controller write their figures to `board`.
pub async fn run(
    common: bus::ServiceArgs,
    sim: SimConfig,
    viewer: Option<(viewer::sink::Sinks, viewer::BridgeParams)>,
    stop: Stop,
    board: std::sync::Arc<panel::Board>,
) -> anyhow::Result<()> {
    let bus_args = common.bus.clone();
    // The viewer's sinks first: a missing viewer is reported before anything runs.
    let bridge = match &viewer {
        Some((sinks, params)) => {
            let s = scenario::catalog::load(&common.scenario)?;
            let b = viewer::run::open_bridge(&s, sinks, params.clone())?;
            tracing::info!(?sinks, "viewer sinks open");
            Some((s, b))
        }
        None => None,
    };
    // The simulator's session is the hub the others join: on the --listen endpoints, or on a
    // free loopback port (another tried if the kernel's pick is taken before Zenoh binds it).
    let (sim_bus, listen) = if bus_args.listen.is_empty() {
        let (b, ep) = bus::open_on_free_port(&bus_args).await.context("opening the simulator's session")?;
        (b, vec![ep])
    } else {
        (bus::open(&bus_args).await.context("opening the simulator's session")?, bus_args.listen.clone())
    };
    let connect: Vec<String> = listen.iter().map(|e| e.replace("0.0.0.0", "127.0.0.1")).collect();
    let peer = BusArgs { listen: vec![], connect: [connect, bus_args.connect.clone()].concat(), ..bus_args.clone() };
    let control_bus = bus::open(&peer).await.context("opening the controller's session")?;
    let perceive_bus = bus::open(&peer).await.context("opening the perception session")?;
    tracing::info!(?listen, "veer up: simulator, controller and perception in one process");
    // One stop for all: Ctrl-C, or the simulator's end; the viewer stops a little later,
    // once the last batches of states and commands have reached it.
    let (end_tx, end) = watch::channel(false);
    let (view_end_tx, view_end) = watch::channel(false);
    let forward = end_tx.clone();
    tokio::spawn(async move {
        wait_stop(stop).await;
        let _ = forward.send(true);
    });
    let c = tokio::spawn(controller::run(
        common.clone(),
        ControlConfig::default(),
        control_bus.clone(),
        end.clone(),
        board.clone(),
    ));
    let p = tokio::spawn(perception::run(common.clone(), PerceiveConfig::default(), perceive_bus.clone(), end.clone()));
    let mut needed = vec![Service::Control.name(), Service::Perceive.name()];
    let v = match bridge {
        Some((s, b)) => {
            needed.push(Service::View.name());
            let view_bus = bus::open(&peer).await.context("opening the viewer's session")?;
            Some(tokio::spawn(async move {
                let r = viewer::run::run_bridge(&s, view_bus.clone(), b, view_end, false).await;
                let _ = view_bus.close().await;
                r
            }))
        }
        None => None,
    };
    // The first state goes out once everyone listens.
    let gone = || {
        if c.is_finished() {
            Some("controller")
        } else if p.is_finished() {
            Some("perception")
        } else if v.as_ref().is_some_and(|v| v.is_finished()) {
            Some("viewer bridge")
        } else {
            None
        }
    };
    let result = match wait_alive(&sim_bus, &needed, READY_TIMEOUT, gone).await {
        Ok(()) => simulator::run(common, sim, sim_bus.clone(), end, board).await.context("simulator"),
        Err(e) => Err(e),
    };
    let _ = end_tx.send(true);
    if v.is_some() {
        tokio::time::sleep(bus::WATCH_PERIOD * 3).await;
    }
    let _ = view_end_tx.send(true);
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
    result
}
