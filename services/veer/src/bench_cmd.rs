//! `veer bench loop`: the control loop's latency across processes, beside a raw Zenoh
//! ping-pong of the same payload size measured in the same run.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use clap::{Args, Subcommand};
use protocol::arm;
use zenoh::Wait;

/// `veer bench …`
#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(subcommand)]
    command: BenchCommand,
}

#[derive(Subcommand, Debug)]
enum BenchCommand {
    /// Simulator here, controller and perception as separate processes on loopback: time
    /// from state published to command received, and a raw Zenoh round trip for scale.
    Loop {
        /// Control rate (Hz).
        #[arg(long, default_value_t = 1000.0)]
        rate_hz: f64,
        /// Duration (s).
        #[arg(long, default_value_t = 10.0)]
        duration_s: f64,
        /// Scenario whose arm and controller are used.
        #[arg(long, default_value = "fig4a-ex")]
        scenario: String,
    },
    /// (internal) Echo `veer/<cell>/bench/ping` to `veer/<cell>/bench/pong`.
    #[command(hide = true)]
    Echo {
        #[command(flatten)]
        bus: bus::BusArgs,
    },
}

struct Kill(Child);

impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn child(args: &[&str]) -> anyhow::Result<Kill> {
    let exe = std::env::current_exe().context("locating the veer binary")?;
    Ok(Kill(
        Command::new(exe)
            .args(args)
            .env("RUST_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("starting a child service")?,
    ))
}

fn stats(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let p = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (p(0.5), p(0.99), v[v.len() - 1])
}

/// Run `veer bench`.
pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    match args.command {
        BenchCommand::Echo { bus } => crate::runtime_anyhow(async move {
            let b = bus::open(&bus).await?;
            let pong = b
                .session()
                .declare_publisher(format!("veer/{}/bench/pong", b.cell()))
                .await
                .map_err(|e| anyhow!("{e}"))?;
            let sub = b
                .session()
                .declare_subscriber(format!("veer/{}/bench/ping", b.cell()))
                .await
                .map_err(|e| anyhow!("{e}"))?;
            while let Ok(s) = sub.recv_async().await {
                let _ = pong.put(s.payload().clone()).await;
            }
            Ok(())
        }),
        BenchCommand::Loop { rate_hz, duration_s, scenario } => bench_loop(rate_hz, duration_s, &scenario),
    }
}

fn bench_loop(rate_hz: f64, duration_s: f64, scenario_name: &str) -> anyhow::Result<()> {
    let s = scenario::catalog::load(scenario_name).map_err(|e| anyhow!("{e}"))?;
    let names = crate::serve::arm_names(&s)?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let cell = format!("bench{port}");
    crate::runtime_anyhow(async move {
        let hub = bus::open(&bus::BusArgs { listen: vec![ep.clone()], cell: cell.clone(), ..bus::BusArgs::default() })
            .await?;
        let _control = child(&["control", "--scenario", scenario_name, "--connect", &ep, "--cell", &cell])?;
        let _perceive = child(&["perceive", "--scenario", scenario_name, "--connect", &ep, "--cell", &cell])?;
        let _echo = child(&["bench", "echo", "--connect", &ep, "--cell", &cell])?;
        let (world, _, _) = scenario::build(&s).map_err(|e| anyhow!("{e}"))?;
        let mut core = simulator::SimCore::new(world, rate_hz, s.substeps);
        let state_pub = hub.publisher(&arm::STATE.topic(&cell, &names[0])).await?;
        let mut cmd_sub = hub.queue_subscriber(&arm::COMMAND.topic(&cell, &names[0]), 64).await?;
        eprintln!("waiting for the controller process …");
        let warm = Instant::now();
        loop {
            state_pub.put(&core.state(0)).await?;
            if cmd_sub.next_timeout(Duration::from_millis(100)).await.is_some() {
                break;
            }
            if warm.elapsed() > Duration::from_secs(20) {
                return Err(anyhow!("the controller process did not answer within 20 s"));
            }
        }
        while cmd_sub.try_next().is_some() {}
        let steps = (duration_s * rate_hz).round() as u64;
        let period = Duration::from_secs_f64(1.0 / rate_hz);
        let mut loop_us = Vec::with_capacity(steps as usize);
        let mut missed = 0u64;
        let payload_len = protocol::encode(&core.state(0)).len();
        eprintln!("loop: {steps} steps at {rate_hz} Hz, state payload {payload_len} bytes");
        let start = Instant::now();
        for k in 0..steps {
            let due = start + period.mul_f64(k as f64);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                tokio::time::sleep(wait).await;
            }
            let st = core.state(0);
            let sent = Instant::now();
            state_pub.put(&st).await?;
            let deadline = sent + Duration::from_millis(50);
            let mut got = None;
            while Instant::now() < deadline {
                match cmd_sub.next_timeout(deadline.saturating_duration_since(Instant::now())).await {
                    Some(c) if c.seq == st.seq => {
                        got = Some(c);
                        break;
                    }
                    Some(_) => {}
                    None => break,
                }
            }
            match got {
                Some(c) => {
                    loop_us.push(sent.elapsed().as_secs_f64() * 1e6);
                    let _ = core.command(0, &c);
                }
                None => missed += 1,
            }
            core.step().map_err(|e| anyhow!("{e}"))?;
        }
        // Raw ping-pong with the same payload size.
        let ping =
            hub.session().declare_publisher(format!("veer/{cell}/bench/ping")).await.map_err(|e| anyhow!("{e}"))?;
        let pong =
            hub.session().declare_subscriber(format!("veer/{cell}/bench/pong")).await.map_err(|e| anyhow!("{e}"))?;
        let payload = vec![0u8; payload_len];
        let mut raw_us = Vec::with_capacity(steps as usize);
        for _ in 0..200 {
            ping.put(payload.clone()).wait().map_err(|e| anyhow!("{e}"))?;
            let _ = tokio::time::timeout(Duration::from_millis(200), pong.recv_async()).await;
        }
        let start = Instant::now();
        for k in 0..steps {
            let due = start + period.mul_f64(k as f64);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                tokio::time::sleep(wait).await;
            }
            let sent = Instant::now();
            ping.put(payload.clone()).await.map_err(|e| anyhow!("{e}"))?;
            if tokio::time::timeout(Duration::from_millis(50), pong.recv_async()).await.is_ok() {
                raw_us.push(sent.elapsed().as_secs_f64() * 1e6);
            }
        }
        let (lp50, lp99, lmax) = stats(loop_us.clone());
        let (rp50, rp99, rmax) = stats(raw_us.clone());
        println!("{:44} {:>9} {:>9} {:>9} {:>8}", "", "p50 µs", "p99 µs", "max µs", "samples");
        println!(
            "{:44} {:>9.1} {:>9.1} {:>9.1} {:>8}",
            "loop: state published → command received",
            lp50,
            lp99,
            lmax,
            loop_us.len()
        );
        println!(
            "{:44} {:>9.1} {:>9.1} {:>9.1} {:>8}",
            format!("raw Zenoh round trip ({payload_len} bytes)"),
            rp50,
            rp99,
            rmax,
            raw_us.len()
        );
        println!("missed commands: {missed} of {steps}; loop p50 / raw p50 = {:.2}", lp50 / rp50);
        println!(
            "targets: loop p99 < 1000 µs: {}; loop p50 within 2× raw: {}",
            if lp99 < 1000.0 { "met" } else { "NOT met" },
            if lp50 <= 2.0 * rp50 { "met" } else { "NOT met" }
        );
        Ok(())
    })
}
