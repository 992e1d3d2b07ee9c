//! The `veer` command: robot models, scenarios, and the services on the bus.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod bench_cmd;
mod model_cmd;
mod scenario_cmd;
mod serve;
mod view;

/// On-line obstacle avoidance for redundant robot arms (Žlajpah & Petrič).
#[derive(Parser, Debug)]
#[command(name = "veer", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// `veer up`.
#[derive(clap::Args, Debug)]
struct UpArgs {
    /// Scenario (built-in name or .toml file). Default: the dual-LWR demo.
    scenario: Option<String>,
    /// Lockstep instead of real time.
    #[arg(long)]
    lockstep: bool,
    /// Stop after this much simulated time (s); default: run until Ctrl-C (real time) or
    /// the scenario's duration (lockstep).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Write metrics.json here at the end (lockstep).
    #[arg(long, value_name = "DIR")]
    out: Option<std::path::PathBuf>,
    #[command(flatten)]
    sinks: view::SinkArgs,
    #[command(flatten)]
    bus: bus::BusArgs,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the whole cell in one process: simulator, controller and perception, each with
    /// its own Zenoh session. Other processes and languages can join with --listen/--connect.
    Up(UpArgs),
    /// The simulator service: steps the scenario's world against the bus.
    Sim(serve::SimArgs),
    /// The controller service: one avoidance controller per arm.
    Control(serve::ControlArgs),
    /// The perception service: publishes the scenario's obstacles and task targets.
    Perceive(serve::PerceiveArgs),
    /// A Zenoh router for services on several machines.
    Router(serve::RouterArgs),
    /// The Rerun bridge: every topic of the cell to a viewer (--connect [URL], --spawn) or
    /// a file (--save FILE.rrd).
    View(view::ViewArgs),
    /// Robot models: export as URDF, evaluate kinematics and dynamics.
    Model(model_cmd::ModelArgs),
    /// Benchmarks: the control loop across processes (`veer bench loop`), this machine's
    /// timer wake-up lateness (`veer bench clock`).
    Bench(bench_cmd::BenchArgs),
    /// Scenarios: the paper's figures and experiments, run headless in simulated time.
    Scenario(scenario_cmd::ScenarioArgs),
}

fn init_logs() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,zenoh=warn"));
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init();
}

/// Run `cmd` on a fresh multi-threaded runtime with logging set up.
pub fn runtime_anyhow(cmd: impl std::future::Future<Output = anyhow::Result<()>>) -> anyhow::Result<()> {
    init_logs();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| anyhow::anyhow!("cannot start the async runtime: {e}"))?;
    rt.block_on(cmd)
}

fn runtime(cmd: impl std::future::Future<Output = anyhow::Result<()>>) -> Result<(), CliError> {
    init_logs();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::from(anyhow::anyhow!("cannot start the async runtime: {e}")))?;
    rt.block_on(cmd).map_err(CliError::from)
}

async fn service<F, Fut>(bus_args: bus::BusArgs, run: F) -> anyhow::Result<()>
where
    F: FnOnce(bus::Bus, tokio::sync::watch::Receiver<bool>) -> Fut,
    Fut: std::future::Future<Output = anyhow::Result<()>>,
{
    let stop = serve::ctrl_c();
    let bus = bus::open(&bus_args).await?;
    let result = run(bus.clone(), stop).await;
    let _ = bus.close().await;
    result
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Model(args) => model_cmd::run(args),
        Command::Bench(args) => bench_cmd::run(args),
        Command::Scenario(args) => scenario_cmd::run(args),
        Command::Sim(args) => runtime(service(args.common.bus.clone(), |b, s| serve::sim(args, b, s))),
        Command::Control(args) => runtime(service(args.common.bus.clone(), |b, s| serve::control(args, b, s))),
        Command::Perceive(args) => runtime(service(args.common.bus.clone(), |b, s| serve::perceive(args, b, s))),
        Command::Router(args) => runtime(async move { serve::router(args, serve::ctrl_c()).await }),
        Command::View(mut args) => {
            // Before any thread starts, so that every thread of the bridge inherits it.
            view::lower_priority(args.nice);
            let urls = args.bus.take_viewer_urls();
            runtime(service(args.bus.clone(), |b, s| view::view(args, b, urls, s)))
        }
        Command::Up(mut up) => runtime(async move {
            let stop = serve::ctrl_c();
            let urls = up.bus.take_viewer_urls();
            let sinks = up.sinks.sinks(&urls);
            let viewer = if sinks.any() { Some((sinks, up.sinks.params()?)) } else { None };
            let common = serve::ServiceArgs {
                scenario: up.scenario.unwrap_or_else(|| "demo-dual-lwr".into()),
                lockstep: up.lockstep,
                bus: up.bus.clone(),
            };
            serve::up(serve::SimArgs { common, duration_s: up.duration_s, out: up.out }, up.bus, viewer, stop).await
        }),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// An error for the user, with the exit code it maps to: 2 for bad input, 1 otherwise.
#[derive(Debug)]
pub struct CliError {
    inner: anyhow::Error,
    code: u8,
}

impl CliError {
    /// Bad input from the user (file, flag, value): exit code 2.
    pub fn input(e: impl Into<anyhow::Error>) -> Self {
        Self { inner: e.into(), code: 2 }
    }

    fn exit_code(&self) -> u8 {
        self.code
    }
}

impl From<anyhow::Error> for CliError {
    fn from(inner: anyhow::Error) -> Self {
        Self { inner, code: 1 }
    }
}

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if f.alternate() { write!(f, "{:#}", self.inner) } else { write!(f, "{}", self.inner) }
    }
}
