//! # veer — on-line obstacle avoidance for redundant robot arms
//!
//! The `veer` command's library: what the command composes from the crates below it.
//! [`inprocess`] runs a scenario's whole cell in this process (deterministic, the one
//! stepper), [`up`] runs every service in one process over Zenoh, and the `*_cmd` modules
//! implement `veer model`, `veer scenario` and `veer bench`. `main.rs` parses the command
//! line and dispatches; the services themselves live in `services/<name>`, the viewer bridge
//! in `viewer`. See `ARCHITECTURE.md` for the layers.

pub mod bench_cmd;
pub mod calibrate_cmd;
pub mod inprocess;
pub mod model_cmd;
pub mod scenario_cmd;
pub mod up;

use anyhow::Context;

fn init_logs() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,zenoh=warn"));
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init();
}

/// Run `cmd` on a fresh multi-threaded runtime with logging set up.
pub fn runtime_anyhow(cmd: impl std::future::Future<Output = anyhow::Result<()>>) -> anyhow::Result<()> {
    init_logs();
    let rt =
        tokio::runtime::Builder::new_multi_thread().enable_all().build().context("cannot start the async runtime")?;
    rt.block_on(cmd)
}

/// [`runtime_anyhow`], with the error for the user.
pub fn runtime(cmd: impl std::future::Future<Output = anyhow::Result<()>>) -> Result<(), CliError> {
    runtime_anyhow(cmd).map_err(CliError::from)
}

/// Run a bus node: open its session as `bus_args` say, run it until Ctrl-C (or its end),
/// close the session.
pub async fn service<F, Fut>(bus_args: bus::BusArgs, run: F) -> anyhow::Result<()>
where
    F: FnOnce(bus::Bus, bus::Stop) -> Fut,
    Fut: std::future::Future<Output = anyhow::Result<()>>,
{
    let stop = bus::ctrl_c();
    let bus = bus::open(&bus_args).await?;
    let result = run(bus.clone(), stop).await;
    let _ = bus.close().await;
    result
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

    /// The process exit code.
    pub fn exit_code(&self) -> u8 {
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
