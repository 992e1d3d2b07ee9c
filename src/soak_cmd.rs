//! `veer soak`: the whole cell — a router, the simulator, the controller and perception, each
//! its own process, clients of the router on loopback — in real time for a long while,
//! watched from a session of its own. Every `--report-s` and at the end it prints, per arm,
//! the states seen (steps), the watchdog holds, the periods missed (sim time behind wall
//! time: the simulator slipped its schedule), states lost on the bus (gaps in `seq`), bad
//! messages dropped (here and in the controller's status), each process's resident memory,
//! and the drift of sim time against wall time. The end says how much each process grew
//! after the warm-up.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow, bail};
use clap::Args;
use protocol::{ArmState, ControllerStatus, arm};

use cell::process::{Child, Output};

/// `veer soak`.
#[derive(Args, Debug)]
pub struct SoakArgs {
    /// How long the cell runs (s).
    #[arg(long, default_value_t = 1800.0)]
    pub duration_s: f64,
    /// Control rate (Hz) of the simulator.
    #[arg(long, default_value_t = 1000.0)]
    pub rate_hz: f64,
    /// Scenario of the cell.
    #[arg(long, default_value = crate::BENCH_SCENARIO)]
    pub scenario: String,
    /// A report line every this many seconds.
    #[arg(long, default_value_t = 60.0)]
    pub report_s: f64,
    /// Memory growth is counted from the first report at or after this time (s).
    #[arg(long, default_value_t = 60.0)]
    pub warm_up_s: f64,
    /// Keep the services' logs here (default: a temporary folder, removed at the end).
    #[arg(long, value_name = "DIR")]
    pub logs: Option<PathBuf>,
}

/// What the watching session counted for one arm.
#[derive(Debug, Default, Clone)]
struct ArmCount {
    states: u64,
    first: Option<(Instant, u64, u64)>,
    last_seq: u64,
    last_stamp_ns: u64,
    last_at: Option<Instant>,
    lost: u64,
    held_states: u64,
    holds: u64,
    held: bool,
    controller_drops: u64,
}

impl ArmCount {
    fn state(&mut self, s: &ArmState, at: Instant) {
        if self.first.is_none() {
            self.first = Some((at, s.seq, s.stamp_ns));
        } else if s.seq > self.last_seq + 1 {
            self.lost += s.seq - self.last_seq - 1;
        }
        self.states += 1;
        self.last_seq = self.last_seq.max(s.seq);
        self.last_stamp_ns = s.stamp_ns;
        self.last_at = Some(at);
        if s.held {
            self.held_states += 1;
            if !self.held {
                self.holds += 1;
            }
        }
        self.held = s.held;
    }

    /// Sim time minus wall time since the first state (s): negative when the simulator
    /// fell behind.
    fn drift_s(&self) -> f64 {
        match (self.first, self.last_at) {
            (Some((t0, _, ns0)), Some(t)) => {
                (self.last_stamp_ns.saturating_sub(ns0)) as f64 * 1e-9 - t.duration_since(t0).as_secs_f64()
            }
            _ => 0.0,
        }
    }
}

/// Start `veer ARGS` as a child service logging (info) to `log`.
fn service<S: AsRef<std::ffi::OsStr>>(args: &[S], log: &std::path::Path) -> anyhow::Result<Child> {
    Ok(Child::veer(args, Output::Log(log))?)
}

/// The soak's router on a free loopback port: started, and watched until it accepts
/// connections; a port taken between the kernel's answer and the router's bind (its log says
/// so) is replaced by another ([`bus::FREE_PORT_TRIES`] at most). The router and its
/// endpoint.
async fn start_router(log: &std::path::Path) -> anyhow::Result<(Child, String)> {
    for _ in 0..bus::FREE_PORT_TRIES {
        let ep = bus::free_loopback_endpoint()?;
        let addr = ep.trim_start_matches("tcp/").to_string();
        let mut router = service(&["router", "--listen", &ep], log)?;
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            if let Some(st) = router.try_wait() {
                let text = std::fs::read_to_string(log).unwrap_or_default();
                if bus::is_address_in_use(&text) {
                    tracing::debug!(%ep, "taken before the router bound it: trying another port");
                    break;
                }
                return Err(anyhow!("the router ended at once ({st}): {}", text.trim()));
            }
            if std::net::TcpStream::connect(&addr).is_ok() {
                return Ok((router, ep));
            }
            if Instant::now() > deadline {
                return Err(anyhow!("the router did not listen on {ep} within 10 s (log: {})", log.display()));
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
    Err(anyhow!("no free port for the router after {} tries", bus::FREE_PORT_TRIES))
}

/// Run `veer soak`.
pub fn run(args: SoakArgs) -> Result<(), crate::CliError> {
    let bad = |what: &str, v: f64, rule: &str| crate::CliError::input(anyhow!("{what} {v} is invalid: {rule}"));
    if !(args.duration_s.is_finite() && args.duration_s > 0.0 && args.duration_s <= 7.0 * 86400.0) {
        return Err(bad("--duration-s", args.duration_s, "finite, above 0 and at most a week (604800)"));
    }
    if simulator::SimCore::check_rate_hz(args.rate_hz).is_err() {
        return Err(bad("--rate-hz", args.rate_hz, "finite, within the simulator's rates"));
    }
    if !(args.report_s.is_finite() && args.report_s >= 1.0) {
        return Err(bad("--report-s", args.report_s, "finite, at least 1"));
    }
    if !(args.warm_up_s.is_finite() && args.warm_up_s >= 0.0 && args.warm_up_s < args.duration_s) {
        return Err(bad("--warm-up-s", args.warm_up_s, "finite, from 0 to below --duration-s"));
    }
    crate::runtime(soak(args))
}

async fn soak(args: SoakArgs) -> anyhow::Result<()> {
    let s = scenario::catalog::load(&args.scenario)?;
    let names = scenario::build(&s)?.arm_names();
    let (logs, keep) = match &args.logs {
        Some(d) => (d.clone(), true),
        None => (std::env::temp_dir().join(format!("veer-soak-{}", std::process::id())), false),
    };
    std::fs::create_dir_all(&logs).with_context(|| format!("making {}", logs.display()))?;
    let (router, ep) = start_router(&logs.join("router.log")).await?;
    let cell = format!("soak{}", std::process::id());
    let client = |v: &[&str]| -> Vec<String> {
        let mut a: Vec<String> = v.iter().map(|s| s.to_string()).collect();
        a.extend(["--mode", "client", "--connect", &ep, "--cell", &cell].map(String::from));
        a
    };
    let mut procs: Vec<(&str, Child)> = Vec::new();
    procs.push(("router", router));
    let watch = bus::open(&bus::BusArgs {
        mode: Some(bus::Mode::Client),
        connect: vec![ep.clone()],
        cell: cell.clone(),
        ..bus::BusArgs::default()
    })
    .await?;
    for (name, verb) in [("control", "control"), ("perceive", "perceive")] {
        let a = client(&[verb, "--scenario", &args.scenario]);
        procs.push((name, service(&a, &logs.join(format!("{name}.log")))?));
    }
    let services = [protocol::Service::Control.name(), protocol::Service::Perceive.name()];
    crate::up::wait_alive(&watch, &services, crate::up::READY_TIMEOUT, || None).await?;
    let counts: Arc<Mutex<Vec<ArmCount>>> = Arc::new(Mutex::new(vec![ArmCount::default(); names.len()]));
    let mut handlers = Vec::new();
    for (a, n) in names.iter().enumerate() {
        let c = counts.clone();
        handlers.push(
            watch
                .on_message(&arm::STATE.topic(&cell, n), move |st: ArmState, _: &bus::Drops| {
                    let at = Instant::now();
                    if let Ok(mut c) = c.lock() {
                        c[a].state(&st, at);
                    }
                })
                .await?,
        );
        let c = counts.clone();
        handlers.push(
            watch
                .on_message(&arm::STATUS.topic(&cell, n), move |st: ControllerStatus, _: &bus::Drops| {
                    if let Ok(mut c) = c.lock() {
                        c[a].controller_drops = st.dropped.iter().map(|d| d.count).sum();
                    }
                })
                .await?,
        );
    }
    let rate = format!("{}", args.rate_hz);
    let a = client(&["sim", "--scenario", &args.scenario, "--rate-hz", &rate]);
    procs.insert(1, ("sim", service(&a, &logs.join("sim.log"))?));
    eprintln!(
        "soak: {} at {} Hz for {:.0} s, a report every {:.0} s (logs in {})",
        args.scenario,
        args.rate_hz,
        args.duration_s,
        args.report_s,
        logs.display()
    );
    let pids: Vec<(&str, u32)> = procs.iter().map(|(n, k)| (*n, k.id())).collect();
    print_header(&pids);
    let start = Instant::now();
    let mut baseline: Option<Vec<f64>> = None;
    let mut last_rss = Vec::new();
    let mut k = 1u64;
    let stop = bus::on_signals();
    loop {
        let due = Duration::from_secs_f64((args.report_s * k as f64).min(args.duration_s));
        tokio::select! {
            () = tokio::time::sleep_until((start + due).into()) => {}
            () = bus::wait_stop(stop.clone()) => { eprintln!("soak: Ctrl-C, stopping at {:.0} s", start.elapsed().as_secs_f64()); break; }
        }
        for (name, kill) in &mut procs {
            if let Some(st) = kill.try_wait() {
                bail!(
                    "the {name} process ended during the soak ({st}); its log: {}",
                    logs.join(format!("{name}.log")).display()
                );
            }
        }
        let t = start.elapsed().as_secs_f64();
        let rss: Vec<f64> = pids.iter().map(|(_, p)| crate::bench_proc::rss_mb(*p).unwrap_or(f64::NAN)).collect();
        let snapshot = counts.lock().map_err(|_| anyhow!("the counters' lock is poisoned"))?.clone();
        let drops: u64 = handlers.iter().map(|h| h.drops().count).sum();
        print_row(t, &snapshot, args.rate_hz, drops, &rss);
        if baseline.is_none() && t >= args.warm_up_s {
            baseline = Some(rss.clone());
        }
        last_rss = rss;
        if due.as_secs_f64() >= args.duration_s {
            break;
        }
        k += 1;
    }
    let snapshot = counts.lock().map_err(|_| anyhow!("the counters' lock is poisoned"))?.clone();
    if snapshot.iter().any(|c| c.states == 0) {
        bail!("the watching session saw no state of some arm: the cell did not run (logs in {})", logs.display());
    }
    // The end: each process's growth after the warm-up.
    if let Some(b) = baseline {
        let growth: Vec<String> =
            pids.iter().zip(b.iter().zip(&last_rss)).map(|((n, _), (b, l))| format!("{n} {:+.2} MB", l - b)).collect();
        println!("rss growth after the warm-up ({:.0} s): {}", args.warm_up_s, growth.join(", "));
    }
    let total: u64 = snapshot.iter().map(|c| c.holds).sum();
    println!(
        "end: {:.0} s, steps {}, holds {total}, missed periods {}, lost states {}",
        start.elapsed().as_secs_f64(),
        snapshot.iter().map(|c| c.states.to_string()).collect::<Vec<_>>().join("/"),
        snapshot.iter().map(|c| missed(c, args.rate_hz).to_string()).collect::<Vec<_>>().join("/"),
        snapshot.iter().map(|c| c.lost.to_string()).collect::<Vec<_>>().join("/"),
    );
    drop(handlers);
    // The simulator first (its last line counts the commands it took), then the rest.
    let sim = procs.remove(1);
    drop(sim);
    let last = std::fs::read_to_string(logs.join("sim.log")).unwrap_or_default();
    if let Some(line) = last.lines().rev().find(|l| l.contains("answered=")) {
        println!("simulator: {}", line.split_once("INFO").map_or(line, |(_, r)| r).trim());
    }
    drop(procs);
    let _ = watch.close().await;
    if !keep {
        let _ = std::fs::remove_dir_all(&logs);
    }
    Ok(())
}

/// Periods the simulator fell behind wall time (its schedule slipped).
fn missed(c: &ArmCount, rate_hz: f64) -> u64 {
    (-c.drift_s() * rate_hz).round().max(0.0) as u64
}

fn print_header(pids: &[(&str, u32)]) {
    let rss: Vec<String> = pids.iter().map(|(n, p)| format!("{n}({p})")).collect();
    println!(
        "{:>7} {:>9} {:>6} {:>7} {:>6} {:>6} {:>9}  rss MB: {}",
        "t s",
        "steps",
        "holds",
        "missed",
        "lost",
        "drops",
        "drift ms",
        rss.join(" ")
    );
}

fn print_row(t: f64, counts: &[ArmCount], rate_hz: f64, drops: u64, rss: &[f64]) {
    let sum = |f: &dyn Fn(&ArmCount) -> u64| counts.iter().map(f).sum::<u64>();
    let drift_ms =
        counts.iter().map(ArmCount::drift_s).fold(0.0f64, |m, d| if d.abs() > m.abs() { d } else { m }) * 1e3;
    let rss: Vec<String> = rss.iter().map(|r| format!("{r:.1}")).collect();
    println!(
        "{t:>7.0} {:>9} {:>6} {:>7} {:>6} {:>6} {drift_ms:>+9.2}  {}",
        sum(&|c| c.states),
        sum(&|c| c.holds),
        sum(&|c| missed(c, rate_hz)),
        sum(&|c| c.lost),
        drops + sum(&|c| c.controller_drops),
        rss.join(" ")
    );
    use std::io::Write;
    let _ = std::io::stdout().flush();
}
