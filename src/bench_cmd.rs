//! `veer bench`: its flags, checked before anything starts, and the dispatch to each bench
//! (`loop` in [`crate::bench_loop`], `camera` in [`crate::bench_camera`], …).

use anyhow::anyhow;
use clap::{Args, Subcommand};

/// `veer bench …`
#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(subcommand)]
    command: BenchCommand,
}

#[derive(Subcommand, Debug)]
enum BenchCommand {
    /// Simulator here, controller and perception as separate processes on loopback: time
    /// from state published to command received, beside a raw Zenoh round trip and the
    /// machine's floor (a Unix-socket ping-pong between two processes) in the same run, each
    /// also as a ratio to the floor. `--zenoh-cfg KEY:VALUE` goes to every session of the run.
    Loop {
        /// Control rate (Hz).
        #[arg(long, default_value_t = 1000.0)]
        rate_hz: f64,
        /// Duration (s).
        #[arg(long, default_value_t = 10.0)]
        duration_s: f64,
        /// Scenario whose arm and controller are used.
        #[arg(long, default_value = crate::BENCH_SCENARIO)]
        scenario: String,
        /// Also measure the loop with the Rerun bridge (`veer view --save FILE.rrd`) on the
        /// same bus: three phases of --duration-s each (without, with, without again) and
        /// the p99 ratio against the two phases without.
        #[arg(long, value_name = "FILE.rrd")]
        view: Option<std::path::PathBuf>,
        /// Also record every topic of the cell (`veer record -o FILE.mcap`) on the same bus,
        /// to see what recording costs the loop.
        #[arg(long, value_name = "FILE.mcap")]
        record: Option<std::path::PathBuf>,
        /// With `--connect` (or `--zenoh-config`): measure a cell whose controller, perception and `veer bench
        /// echo` already run elsewhere (other hosts), through that router or peer, instead of
        /// starting them here on loopback.
        #[command(flatten)]
        bus: bus::BusArgs,
    },
    /// How late this machine wakes a thread that sleeps to a periodic deadline, as the
    /// real-time simulator does: if this is often more than a period, expect watchdog holds
    /// in real time (use --lockstep, or a lower rate).
    Clock {
        /// Rate (Hz).
        #[arg(long, default_value_t = 500.0)]
        rate_hz: f64,
        /// Duration (s).
        #[arg(long, default_value_t = 10.0)]
        duration_s: f64,
    },
    /// What the ROS 2 gateway adds: this process plays a ros2_control arm on rmw_zenoh
    /// (JointState at the scenario's rate), `veer ros2`, the controller and perception run
    /// as separate processes on loopback; per answered state, joint state received → ROS
    /// command published in the gateway, veer's loop within it, and their difference.
    Ros2 {
        /// Duration (s) after a 5-s warm-up.
        #[arg(long, default_value_t = 10.0)]
        duration_s: f64,
        /// A one-arm, velocity-level scenario.
        #[arg(long, default_value = "fig4a-ex")]
        scenario: String,
    },
    /// Frame-to-command latency: the simulator here, perception (its camera playing frames
    /// of the scenario's camera, made beforehand) and the controller as separate processes
    /// on loopback; from the state on which perception takes a frame to the command that
    /// avoids what the frame showed.
    Camera {
        /// Control rate (Hz).
        #[arg(long, default_value_t = 500.0)]
        rate_hz: f64,
        /// Duration (s).
        #[arg(long, default_value_t = 10.0)]
        duration_s: f64,
        /// A scenario with a [camera]: fig15-camera, fig19-vf-3-camera (table) or
        /// dual-lwr-depth (depth).
        #[arg(long, default_value = "fig15-camera")]
        scenario: String,
        /// How perception sends its frames to this process (a watcher on the same host, as
        /// the viewer and the recorder are): `compressed` (JPEG, PNG) or `raw` (RGB8, 16-bit
        /// depth); both through Zenoh's shared memory when the session has it.
        #[arg(long, value_enum, default_value = "compressed")]
        image_encoding: perception::params::ImageCoding,
        /// How the camera hands its frames over: `compressed` (JPEG files, as a webcam's
        /// MJPEG; 16-bit PNG depth files) or `raw` (RGB8, as a webcam's uncompressed mode
        /// once converted; 16-bit depth, as a Kinect's: in an MCAP recording). Default: JPEG
        /// for a colour camera, raw for a depth camera.
        #[arg(long, value_enum)]
        frames_encoding: Option<perception::params::ImageCoding>,
    },
    /// How many cells one host and one router carry: for each count, a router on loopback
    /// and that many cells (`--cell` each: simulator, controller and perception as separate
    /// processes, clients of the router) in real time; per count the periods answered (the
    /// worst arm's and the mean), the loop's p50 / p99 (from each simulator's realtime.json)
    /// and the CPU time per cell; a table and three PNGs (missed periods, the loop, CPU
    /// time). Stops after the first count whose worst arm answers fewer than 99 % of its
    /// periods.
    Cells {
        /// Counts of cells to try, increasing.
        #[arg(long, default_value = "1,2,4,6,8,10,12")]
        cells: String,
        /// Real-time run of each count (s).
        #[arg(long, default_value_t = 10.0)]
        duration_s: f64,
        /// The cells' scenario (the dual-LWR demo: two 7-DOF arms at 500 Hz).
        #[arg(long, default_value = "demo-dual-lwr")]
        scenario: String,
        /// Where the logs, the simulators' reports and the PNGs go.
        #[arg(long, value_name = "DIR", default_value = crate::bench_cells::DEFAULT_OUT)]
        out: std::path::PathBuf,
        /// Try every count, also after one missed the target.
        #[arg(long)]
        keep_going: bool,
    },
    /// What the Rerun bridge costs: the scenario in this process without and with the
    /// bridge (recording to an .rrd file), alternately, then the bridge alone fed the
    /// messages of one run: wall and CPU time, their ratio, CPU per arm and step.
    Bridge {
        /// Scenario (built-in name or .toml file).
        #[arg(long, default_value = "demo-dual-lwr")]
        scenario: String,
        /// Runs of each kind (the medians are reported).
        #[arg(long, default_value_t = 5)]
        repeat: usize,
        /// Where the .rrd goes.
        #[arg(long, value_name = "DIR", default_value = "out/bench-bridge")]
        out: std::path::PathBuf,
        /// Scalars sent as one chunk per entity every this much simulated time (s); the
        /// bridge's default when not given.
        #[arg(long)]
        batch_period_s: Option<f64>,
        /// Rate of the 3D scene (Hz of simulated time); the bridge's default when not given.
        #[arg(long)]
        scene_rate_hz: Option<f64>,
    },
    /// Draw the scaling curves of `cargo bench -p avoidance --bench scaling` (control step
    /// and distance query against the number of obstacles) from criterion's results, and
    /// print them as markdown tables.
    PlotScaling {
        /// Criterion's output directory.
        #[arg(long, value_name = "DIR", default_value = "target/criterion")]
        criterion: std::path::PathBuf,
        /// Where the PNGs go.
        #[arg(long, value_name = "DIR", default_value = "docs")]
        out: std::path::PathBuf,
    },
    /// The scenario runner's throughput: each built-in scenario (or those named) in this
    /// process, no recording, no plots; simulated seconds per wall second (median).
    Scenarios {
        /// Scenarios (built-in names or .toml files); default every built-in one.
        names: Vec<String>,
        /// Runs of each (the median is reported).
        #[arg(long, default_value_t = 3)]
        repeat: usize,
    },
    /// (internal) Echo `veer/<cell>/bench/ping` to `veer/<cell>/bench/pong`; with `--unix
    /// PATH`, every byte of the Unix socket PATH back to it instead (the loop bench's floor).
    #[command(hide = true)]
    Echo {
        #[arg(long, value_name = "PATH")]
        unix: Option<std::path::PathBuf>,
        #[command(flatten)]
        bus: bus::BusArgs,
    },
}

/// Run `veer bench`.
pub fn run(args: BenchArgs) -> Result<(), crate::CliError> {
    match &args.command {
        BenchCommand::Loop { rate_hz, duration_s, bus, .. } => {
            check_run(*rate_hz, *duration_s).map_err(crate::CliError::input)?;
            bus.config().map_err(crate::CliError::input)?;
        }
        BenchCommand::Clock { rate_hz, duration_s } | BenchCommand::Camera { rate_hz, duration_s, .. } => {
            check_run(*rate_hz, *duration_s).map_err(crate::CliError::input)?
        }
        BenchCommand::Ros2 { duration_s, scenario } => {
            check_run(500.0, *duration_s).map_err(crate::CliError::input)?;
            scenario::catalog::load(scenario).map_err(crate::CliError::input)?;
        }
        BenchCommand::Bridge { scenario, repeat, batch_period_s, scene_rate_hz, .. } => {
            check_repeat(*repeat).map_err(crate::CliError::input)?;
            bridge_params(*batch_period_s, *scene_rate_hz).map_err(crate::CliError::input)?;
            scenario::catalog::load(scenario).map_err(crate::CliError::input)?;
        }
        BenchCommand::Cells { cells, duration_s, scenario, .. } => {
            check_run(500.0, *duration_s).map_err(crate::CliError::input)?;
            crate::bench_cells::parse_counts(cells).map_err(|e| crate::CliError::input(anyhow!(e)))?;
            scenario::catalog::load(scenario).map_err(crate::CliError::input)?;
        }
        BenchCommand::Scenarios { names, repeat } => {
            check_repeat(*repeat).map_err(crate::CliError::input)?;
            for n in names {
                scenario::catalog::load(n).map_err(crate::CliError::input)?;
            }
        }
        BenchCommand::Echo { .. } | BenchCommand::PlotScaling { .. } => {}
    }
    Ok(match args.command {
        BenchCommand::Echo { unix: Some(path), .. } => crate::bench_floor::echo(&path),
        BenchCommand::Echo { unix: None, bus } => crate::bench_loop::zenoh_echo(&bus),
        BenchCommand::Loop { rate_hz, duration_s, scenario, view, record, bus } => {
            if (!bus.connect.is_empty() || bus.zenoh_config.is_some()) && (view.is_some() || record.is_some()) {
                return Err(crate::CliError::input(anyhow!(
                    "--view and --record start services here; with --connect the cell's services run elsewhere"
                )));
            }
            crate::bench_loop::bench_loop(rate_hz, duration_s, &scenario, view.as_deref(), record.as_deref(), &bus)
        }
        BenchCommand::Clock { rate_hz, duration_s } => crate::bench_clock::bench_clock(rate_hz, duration_s),
        BenchCommand::Cells { cells, duration_s, scenario, out, keep_going } => {
            let counts = crate::bench_cells::parse_counts(&cells).map_err(|e| crate::CliError::input(anyhow!(e)))?;
            crate::bench_cells::bench_cells(&counts, duration_s, &scenario, &out, keep_going)
        }
        BenchCommand::Scenarios { names, repeat } => crate::bench_throughput::bench_scenarios(&names, repeat),
        BenchCommand::PlotScaling { criterion, out } => {
            return crate::bench_plot::plot_scaling(&criterion, &out).map_err(crate::CliError::input);
        }
        BenchCommand::Bridge { scenario, repeat, out, batch_period_s, scene_rate_hz } => {
            let p = bridge_params(batch_period_s, scene_rate_hz)?;
            crate::bench_bridge::bench_bridge(&scenario, repeat, &out, &p)
        }
        BenchCommand::Camera { rate_hz, duration_s, scenario, image_encoding, frames_encoding } => {
            crate::bench_camera::bench_camera(rate_hz, duration_s, &scenario, image_encoding, frames_encoding)
        }
        BenchCommand::Ros2 { duration_s, scenario } => crate::bench_ros2::bench_ros2(duration_s, &scenario),
    }?)
}

fn check_repeat(repeat: usize) -> anyhow::Result<()> {
    if !(1..=100).contains(&repeat) {
        return Err(anyhow!("--repeat {repeat} is invalid: from 1 to 100"));
    }
    Ok(())
}

/// The bridge's default parameters with the flags given, checked.
fn bridge_params(batch_period_s: Option<f64>, scene_rate_hz: Option<f64>) -> anyhow::Result<viewer::BridgeParams> {
    let mut p = viewer::BridgeParams::default();
    p.batch_period_s = batch_period_s.unwrap_or(p.batch_period_s);
    p.scene_rate_hz = scene_rate_hz.unwrap_or(p.scene_rate_hz);
    p.validate()?;
    Ok(p)
}

fn check_run(rate_hz: f64, duration_s: f64) -> anyhow::Result<()> {
    if !(rate_hz.is_finite() && (1.0..=10_000.0).contains(&rate_hz)) {
        return Err(anyhow!("--rate-hz {rate_hz} is invalid: finite, from 1 to 10000"));
    }
    if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= 3600.0) {
        return Err(anyhow!("--duration-s {duration_s} is invalid: finite, above 0 and at most 3600"));
    }
    Ok(())
}
