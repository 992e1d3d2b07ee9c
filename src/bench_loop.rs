//! `veer bench loop`: the control loop's latency across processes, beside a raw Zenoh
//! ping-pong of the same payload size and the machine's floor for the same exchange (a Unix
//! socket ping-pong between two processes, [`crate::bench_floor`]), all three measured in the
//! same run, interleaved period by period so all see the same load, and read as ratios to the
//! floor. The Zenoh replies are stamped in their subscription callback (the moment the
//! session hands them over), with the same QoS (drop on congestion, express); the floor's when
//! its blocking read returns.

use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use protocol::arm;
use simulator::pacer::{AfterStall, Pacer, sleep_until};
use zenoh::Wait;

use crate::bench_floor::Floor;
use crate::bench_proc::{child, stats};

/// QoS of the raw round trip: the same as the typed control-path publishers
/// (`bus::Bus::publisher`: drop on congestion, express).
async fn raw_publisher(bus: &bus::Bus, key: String) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    bus.session()
        .declare_publisher(key)
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .express(true)
        .await
        .map_err(anyhow::Error::from_boxed)
}

/// `veer bench echo`: every ping of the cell back as a pong, from inside the subscription
/// callback, as the controller answers states inside its own.
pub(crate) fn zenoh_echo(bus: &bus::BusArgs) -> anyhow::Result<()> {
    crate::runtime_anyhow(async move {
        let b = bus::open(bus).await?;
        let pong = raw_publisher(&b, format!("veer/{}/{}", b.cell(), protocol::cell::BENCH_PONG)).await?;
        // Echo inside the callback, as the controller answers states inside its own.
        let _sub = b
            .session()
            .declare_subscriber(format!("veer/{}/{}", b.cell(), protocol::cell::BENCH_PING))
            .callback(move |s| {
                let _ = pong.put(s.payload().clone()).wait();
            })
            .await
            .map_err(anyhow::Error::from_boxed)?;
        let mut stop = bus::on_signals();
        while !*stop.borrow() {
            if stop.changed().await.is_err() {
                break;
            }
        }
        Ok(())
    })
}

/// The bus flags a local bench passes on to its children: `--zenoh-cfg`, `--local-path` and
/// `--control-copies`.
fn child_bus_flags(bus: &bus::BusArgs) -> Vec<String> {
    let mut v: Vec<String> = bus.zenoh_cfg.iter().flat_map(|kv| ["--zenoh-cfg".to_string(), kv.clone()]).collect();
    v.extend(["--local-path".to_string(), bus.local_path.as_str().to_string()]);
    v.extend(["--control-copies".to_string(), bus.control_copies.to_string()]);
    v
}

/// Wait for the reply tagged `id` (older replies are skipped), up to `timeout`; the time it
/// was received, stamped in the subscription callback.
fn wait_reply(rx: &mpsc::Receiver<(u64, Instant)>, id: u64, timeout: Duration) -> Option<Instant> {
    let deadline = Instant::now() + timeout;
    loop {
        let left = deadline.checked_duration_since(Instant::now())?;
        match rx.recv_timeout(left) {
            Ok((got, at)) if got == id => return Some(at),
            Ok(_) => {}
            Err(_) => return None,
        }
    }
}

pub(crate) fn bench_loop(
    rate_hz: f64,
    duration_s: f64,
    scenario_name: &str,
    view: Option<&std::path::Path>,
    record: Option<&std::path::Path>,
    remote: &bus::BusArgs,
) -> anyhow::Result<()> {
    let mut s = scenario::catalog::load(scenario_name)?;
    s.at_rate(rate_hz);
    let setup = scenario::build(&s)?;
    let names = setup.arm_names();
    let local = remote.connect.is_empty() && remote.zenoh_config.is_none();
    crate::runtime_anyhow(async move {
        // A local cell's hub listens on a free loopback port (another tried if the kernel's
        // pick is taken before Zenoh binds it); its cell is named after this process.
        let (hub, ep, cell) = if local {
            let cell = format!("bench{}", std::process::id());
            let args = bus::BusArgs {
                cell: cell.clone(),
                zenoh_cfg: remote.zenoh_cfg.clone(),
                local_path: remote.local_path,
                control_copies: remote.control_copies,
                ..bus::BusArgs::default()
            };
            // `--listen EP` (one endpoint, e.g. unixsock-stream//tmp/hub.sock): the hub there.
            let (hub, ep) = match &remote.listen[..] {
                [] => bus::open_on_free_port(&args).await?,
                [ep] => (bus::open(&bus::BusArgs { listen: vec![ep.clone()], ..args }).await?, ep.clone()),
                more => return Err(anyhow!("--listen {more:?}: the local bench's hub takes one endpoint")),
            };
            (hub, ep, cell)
        } else {
            (bus::open(remote).await?, String::new(), remote.cell.clone())
        };
        // Every local child gets the same `--zenoh-cfg` keys, `--local-path` and
        // `--control-copies` as this process's session.
        let cfg = child_bus_flags(remote);
        let cfg: Vec<&str> = cfg.iter().map(String::as_str).collect();
        let svc = |args: &[&str]| child(&[args, &["--connect", &ep, "--cell", &cell], &cfg[..]].concat());
        let mut children = Vec::new();
        if local {
            children.push(svc(&["control", "--scenario", scenario_name])?);
            children.push(svc(&["perceive", "--scenario", scenario_name])?);
            children.push(svc(&["bench", "echo"])?);
            if let Some(path) = record {
                children.push(svc(&["record", "-o", &path.to_string_lossy()])?);
            }
        }
        let mut core = simulator::SimCore::new(setup.world, rate_hz, s.substeps);
        let state_pub = hub.publisher(&arm::STATE.topic(&cell, &names[0])).await?;
        // As the simulator does: the states batched for watchers too (the bridge reads them).
        let state_batch = bus::Batcher::new(&hub, &arm::STATE_BATCH.topic(&cell, &names[0]), bus::WATCH_PERIOD).await?;
        let (cmd_tx, cmd_rx) = mpsc::channel();
        let cmds: Arc<Mutex<Option<protocol::ArmCommand>>> = Arc::default();
        let latest = cmds.clone();
        let _cmd_sub = hub
            .on_control(&arm::COMMAND.topic(&cell, &names[0]), move |c: protocol::ArmCommand, _: &bus::Drops| {
                let at = Instant::now();
                let seq = c.seq;
                if let Ok(mut l) = latest.lock() {
                    *l = Some(c);
                }
                let _ = cmd_tx.send((seq, at));
            })
            .await?;
        let ping = raw_publisher(&hub, format!("veer/{cell}/{}", protocol::cell::BENCH_PING)).await?;
        let (pong_tx, pong_rx) = mpsc::channel();
        let _pong = hub
            .session()
            .declare_subscriber(format!("veer/{cell}/{}", protocol::cell::BENCH_PONG))
            .callback(move |s| {
                let at = Instant::now();
                let b = s.payload().to_bytes();
                if b.len() >= 8 {
                    let mut id = [0u8; 8];
                    id.copy_from_slice(&b[..8]);
                    let _ = pong_tx.send((u64::from_le_bytes(id), at));
                }
            })
            .await
            .map_err(anyhow::Error::from_boxed)?;
        let payload_len = protocol::encode(&core.state(0)).len();
        let mut floor = Floor::start(payload_len)?;
        let steps = (duration_s * rate_hz).round() as u64;
        let (view, scenario_name, ep, cell, zenoh_cfg) = (
            view.map(std::path::Path::to_path_buf),
            scenario_name.to_string(),
            ep.clone(),
            cell.clone(),
            child_bus_flags(remote),
        );
        tokio::task::spawn_blocking(move || -> anyhow::Result<()> {
            eprintln!("waiting for the controller and echo processes …");
            let warm = Instant::now();
            let mut id = u64::MAX / 2;
            loop {
                state_pub.put_blocking(&core.state(0))?;
                let mut p = vec![0u8; payload_len];
                id += 1;
                p[..8].copy_from_slice(&id.to_le_bytes());
                ping.put(p).wait().map_err(anyhow::Error::from_boxed)?;
                let cmd = wait_reply(&cmd_rx, 0, Duration::from_millis(100));
                let pong = wait_reply(&pong_rx, id, Duration::from_millis(100));
                if cmd.is_some() && pong.is_some() {
                    break;
                }
                if warm.elapsed() > Duration::from_secs(20) {
                    return Err(anyhow!("the controller or echo process did not answer within 20 s"));
                }
            }
            while cmd_rx.try_recv().is_ok() {}
            let period = Duration::from_secs_f64(1.0 / rate_hz);
            let timeout = Duration::from_millis(50);
            eprintln!(
                "loop: {steps} steps at {rate_hz} Hz, state payload {payload_len} bytes; after each state, the \
                 floor's round trip of the same size at 0.45 of the period and a raw Zenoh one at 0.55"
            );
            let mut phase = |core: &mut simulator::SimCore, first: u64| -> anyhow::Result<Phase> {
                let mut p = Phase::with_capacity(steps as usize);
                // The simulator's pacer, keeping its schedule: a stall shows in the figures.
                let mut pacer = Pacer::new(AfterStall::Keep);
                for k in first..first + steps {
                    pacer.wait(period);
                    let due = pacer.deadline();
                    let st = core.state(0);
                    let sent = Instant::now();
                    state_pub.put_blocking(&st)?;
                    match wait_reply(&cmd_rx, st.seq, timeout) {
                        Some(at) => {
                            p.loop_us.push(at.duration_since(sent).as_secs_f64() * 1e6);
                            let cmd = cmds.lock().ok().and_then(|c| c.clone());
                            if let Some(c) = cmd.filter(|c| c.seq == st.seq) {
                                let _ = core.command(0, &c);
                            }
                        }
                        None => p.missed += 1,
                    }
                    state_batch.push(st);
                    core.step()?;
                    // The floor and the raw round trip, in the same conditions (controller and
                    // perception busy with the same stream), after the loop's traffic of this
                    // period: the floor at 0.45 of the period, the raw one at 0.55.
                    sleep_until(due + period.mul_f64(0.45));
                    match floor.round_trip(k, timeout)? {
                        Some(d) => p.floor_us.push(d.as_secs_f64() * 1e6),
                        None => p.floor_missed += 1,
                    }
                    sleep_until(due + period.mul_f64(0.55));
                    let mut b = vec![0u8; payload_len];
                    b[..8].copy_from_slice(&k.to_le_bytes());
                    let sent = Instant::now();
                    ping.put(b).wait().map_err(anyhow::Error::from_boxed)?;
                    match wait_reply(&pong_rx, k, timeout) {
                        Some(at) => p.raw_us.push(at.duration_since(sent).as_secs_f64() * 1e6),
                        None => p.raw_missed += 1,
                    }
                }
                Ok(p)
            };
            let base = phase(&mut core, 0)?;
            let Some(rrd) = view else {
                report(&base, steps, payload_len);
                return Ok(());
            };
            // The same loop with the bridge beside it, then without it again: the ratio is
            // against the two baseline phases of this run.
            let p = rrd.to_string_lossy();
            eprintln!("starting `veer view --save {p}` and waiting 3 s for it …");
            let cfg: Vec<&str> = zenoh_cfg.iter().map(String::as_str).collect();
            let view_args = ["view", "--scenario", &scenario_name, "--save", &p, "--connect", &ep, "--cell", &cell];
            let mut viewer = child(&[&view_args[..], &cfg[..]].concat())?;
            std::thread::sleep(Duration::from_secs(3));
            if let Some(st) = viewer.try_wait() {
                return Err(anyhow!("`veer view` ended at once ({st})"));
            }
            let cpu0 = crate::bench_proc::cpu_of_pid(viewer.id());
            let with = phase(&mut core, steps)?;
            let view_cpu_s = crate::bench_proc::cpu_of_pid(viewer.id()).zip(cpu0).map(|(b, a)| b - a);
            drop(viewer);
            let again = phase(&mut core, 2 * steps)?;
            let both = base.and(&again);
            println!("without the bridge (the phases before and after):");
            report(&both, 2 * steps, payload_len);
            println!("with `veer view --save {p}` beside it:");
            report(&with, steps, payload_len);
            let (_, b99, _) = stats(both.loop_us.clone());
            let (_, w99, _) = stats(with.loop_us.clone());
            let (_, a99, _) = stats(base.loop_us);
            let (_, c99, _) = stats(again.loop_us);
            if let Some(c) = view_cpu_s {
                println!(
                    "`veer view` used {:.1} % of a core: {:.1} µs per step (all of its threads: Zenoh, decoding, \
                     the bridge, Rerun)",
                    100.0 * c / duration_s,
                    c / steps as f64 * 1e6
                );
            }
            println!(
                "loop p99 with / without the bridge: {:.2} (without: {a99:.1} µs before, {c99:.1} µs after; target \
                 ≤ 1.2: {})",
                w99 / b99,
                if w99 <= 1.2 * b99 { "met" } else { "NOT met" }
            );
            Ok(())
        })
        .await
        .context("benchmark thread")?
    })
}

/// One measured phase of `veer bench loop`: the samples (µs) and the periods without an
/// answer within 50 ms, of each exchange.
struct Phase {
    loop_us: Vec<f64>,
    raw_us: Vec<f64>,
    floor_us: Vec<f64>,
    missed: u64,
    raw_missed: u64,
    floor_missed: u64,
}

impl Phase {
    fn with_capacity(n: usize) -> Phase {
        let v = || Vec::with_capacity(n);
        Phase { loop_us: v(), raw_us: v(), floor_us: v(), missed: 0, raw_missed: 0, floor_missed: 0 }
    }

    /// Both phases' samples together.
    fn and(&self, other: &Phase) -> Phase {
        let cat = |a: &[f64], b: &[f64]| [a, b].concat();
        Phase {
            loop_us: cat(&self.loop_us, &other.loop_us),
            raw_us: cat(&self.raw_us, &other.raw_us),
            floor_us: cat(&self.floor_us, &other.floor_us),
            missed: self.missed + other.missed,
            raw_missed: self.raw_missed + other.raw_missed,
            floor_missed: self.floor_missed + other.floor_missed,
        }
    }
}

/// The targets of issue 28 against the floor: loop p50 within 3× the floor's, p99 within 5×.
pub const FLOOR_P50_RATIO: f64 = 3.0;
/// See [`FLOOR_P50_RATIO`].
pub const FLOOR_P99_RATIO: f64 = 5.0;

/// The table of a phase: each exchange's p50, p99 and max, and p50 and p99 as ratios to the
/// floor's.
fn report(p: &Phase, steps: u64, payload_len: usize) {
    let (fp50, fp99, _) = stats(p.floor_us.clone());
    println!(
        "{:44} {:>9} {:>9} {:>9} {:>8} {:>9} {:>9}",
        "", "p50 µs", "p99 µs", "max µs", "samples", "p50/floor", "p99/floor"
    );
    let row = |label: &str, v: &[f64]| {
        let (p50, p99, max) = stats(v.to_vec());
        println!("{label:44} {p50:>9.1} {p99:>9.1} {max:>9.1} {:>8} {:>9.2} {:>9.2}", v.len(), p50 / fp50, p99 / fp99);
        (p50, p99)
    };
    row(&format!("floor: Unix socket ping-pong ({payload_len} B)"), &p.floor_us);
    let (rp50, _) = row(&format!("raw Zenoh round trip ({payload_len} B)"), &p.raw_us);
    let (lp50, lp99) = row("loop: state published → command received", &p.loop_us);
    println!(
        "missed (no answer within 50 ms): commands {} of {steps}, raw {} of {steps}, floor {} of {steps}; \
         loop p50 / raw p50 = {:.2}",
        p.missed,
        p.raw_missed,
        p.floor_missed,
        lp50 / rp50
    );
    let met = |ok: bool| if ok { "met" } else { "NOT met" };
    println!(
        "targets: loop p50 ≤ {FLOOR_P50_RATIO}× the floor's: {}; loop p99 ≤ {FLOOR_P99_RATIO}× the floor's: {}; \
         loop p99 < 1000 µs: {}; loop p50 within 2× raw: {}",
        met(lp50 <= FLOOR_P50_RATIO * fp50),
        met(lp99 <= FLOOR_P99_RATIO * fp99),
        met(lp99 < 1000.0),
        met(lp50 <= 2.0 * rp50)
    );
}
