//! # veer — on-line obstacle avoidance for redundant robot arms
//!
//! The `veer` command's library: what the command composes from the crates below it —
//! parsing, dispatch and printing. [`up`] runs every service in one process over Zenoh, and
//! the `*_cmd` modules implement `veer model`, `veer scenario`, `veer suite` and `veer
//! bench`; the engines they drive (the in-process cell, the suite's pipeline, child
//! processes) are the `cell` crate's. `main.rs` parses the command
//! line and dispatches; the services themselves live in `services/<name>`, the viewer bridge
//! in `viewer`. See `ARCHITECTURE.md` for the layers.

mod bench_bridge;
pub mod bench_camera;
mod bench_cells;
mod bench_clock;
pub mod bench_cmd;
mod bench_floor;
mod bench_loop;
mod bench_plot;
mod bench_proc;
mod bench_ros2;
mod bench_throughput;
pub mod calibrate_cmd;
pub mod certs_cmd;
pub mod model_cmd;
pub mod param_cmd;
pub mod relay_cmd;
pub mod scenario_cmd;
pub mod soak_cmd;
pub mod status_cmd;
pub mod suite_cmd;
pub mod up;

use anyhow::Context;

/// The scenario of `veer bench` and `veer soak` unless told: the lab arm's EX (Fig. 4a), one
/// arm at the control rate given.
pub const BENCH_SCENARIO: &str = "fig4a-ex";

/// How the commands log to stderr (`--log-format`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    /// One line per event; coloured on a terminal, plain text to a file or a pipe.
    #[default]
    Text,
    /// One JSON object per line (timestamp, level, target, fields), for a supervisor or a
    /// log collector.
    Json,
}

static LOGS: std::sync::OnceLock<(LogFormat, bool)> = std::sync::OnceLock::new();

/// Set how the logs look, once, before any command runs: `format`, and `quiet` (warnings
/// and errors only, whatever `RUST_LOG` says; without it `RUST_LOG` sets the levels).
pub fn set_logs(format: LogFormat, quiet: bool) {
    let _ = LOGS.set((format, quiet));
}

fn init_logs() {
    let (format, quiet) = LOGS.get().copied().unwrap_or_default();
    // `--quiet` wins over RUST_LOG: the flag is the more specific wish.
    let filter = if quiet {
        tracing_subscriber::EnvFilter::new("warn")
    } else {
        tracing_subscriber::EnvFilter::try_from_default_env()
            .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,zenoh=warn"))
    };
    // Through the live console's writer: a line goes above its status lines, if shown.
    let logs = tracing_subscriber::fmt().with_env_filter(filter).with_writer(|| panel::LogOut);
    let _ = match format {
        // Colours only for a person at a terminal: a file or a pipe gets plain text.
        LogFormat::Text => logs.with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr())).try_init(),
        LogFormat::Json => logs.json().try_init(),
    };
}

/// Whether the live console is for a person: stderr is a terminal and the logs are text,
/// not `--quiet`.
fn console_for_a_person() -> bool {
    let (format, quiet) = LOGS.get().copied().unwrap_or_default();
    format == LogFormat::Text && !quiet && std::io::IsTerminal::is_terminal(&std::io::stderr())
}

/// Run services with the live console ([`panel`]): `run` gets the board its services write
/// to; while it runs, a terminal shows a status line per arm (logs above them); when it
/// ends, the summary is logged (also to a file, a pipe or as JSON; not with `--quiet`).
pub async fn with_console<F, Fut>(run: F) -> anyhow::Result<()>
where
    F: FnOnce(std::sync::Arc<panel::Board>) -> Fut,
    Fut: std::future::Future<Output = anyhow::Result<()>>,
{
    let board = panel::Board::new();
    let live = panel::Live::start(board.clone(), console_for_a_person());
    let result = run(board.clone()).await;
    live.finish();
    for line in panel::summary(&board) {
        tracing::info!("{line}");
    }
    result
}

/// Run `cmd` on a fresh multi-threaded runtime with logging set up.
pub fn runtime_anyhow<T>(cmd: impl std::future::Future<Output = anyhow::Result<T>>) -> anyhow::Result<T> {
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
    let stop = bus::on_signals();
    let bus = bus::open(&bus_args).await?;
    let result = run(bus.clone(), stop).await;
    let _ = bus.close().await;
    result
}

/// The bus of a service that talks to ROS 2: without `--mode` or `--zenoh-config`, a client
/// of the router it connects to — rmw_zenoh's router (`rmw_zenohd`) does not forward between
/// peers that are not linked to each other, and ROS nodes listen on localhost only.
pub fn ros2_bus(args: &bus::BusArgs) -> bus::BusArgs {
    let mut b = args.clone();
    if b.mode.is_none() && b.zenoh_config.is_none() && !b.connect.is_empty() {
        b.mode = Some(bus::Mode::Client);
    }
    b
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
    /// `{:#}`: the error and its causes, `a: b: c` — a cause that the message before it
    /// already quotes (a library error that names its source) is not said twice.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if !f.alternate() {
            return write!(f, "{}", self.inner);
        }
        let mut said = String::new();
        for cause in self.inner.chain() {
            let text = cause.to_string();
            if said.is_empty() {
                said = text;
            } else if !said.contains(&text) {
                said = format!("{said}: {text}");
            }
        }
        f.write_str(&said)
    }
}

#[cfg(test)]
mod tests {
    use super::CliError;

    #[derive(Debug, thiserror::Error)]
    #[error("{path}: {source}")]
    struct Quoting {
        path: String,
        #[source]
        source: std::io::Error,
    }

    #[test]
    fn a_cause_already_quoted_is_said_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let e = anyhow::Error::new(Quoting { path: "cal.toml".into(), source: io }).context("--calibration cal.toml");
        assert_eq!(format!("{:#}", CliError::from(e)), "--calibration cal.toml: cal.toml: no such file");
        let plain = anyhow::anyhow!("inner").context("outer");
        assert_eq!(format!("{:#}", CliError::from(plain)), "outer: inner");
    }
}
