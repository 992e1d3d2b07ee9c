//! `veer scenario`: list the built-in scenarios, run one or all headless.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use clap::{Args, Subcommand};
use scenario::{Metrics, Scenario};

use crate::CliError;

/// `veer scenario …`
#[derive(Args, Debug)]
pub struct ScenarioArgs {
    #[command(subcommand)]
    command: ScenarioCommand,
}

#[derive(Subcommand, Debug)]
enum ScenarioCommand {
    /// List the built-in scenarios (the paper's figures and experiments).
    List,
    /// Run a scenario headless in simulated time, as fast as the CPU allows.
    ///
    /// Writes metrics.json, recording.rrd (open it with the Rerun viewer 0.36.3) and PNG
    /// plots (configurations.png, distance.png, tracking.png, force.png) into --out. With --all, runs every built-in scenario into OUT/<name>/ and
    /// prints one table.
    Run {
        /// Built-in scenario name or a path to a scenario .toml file.
        #[arg(required_unless_present = "all")]
        scenario: Option<String>,
        /// Run every built-in scenario.
        #[arg(long, conflicts_with = "scenario")]
        all: bool,
        /// Output directory.
        #[arg(long, value_name = "DIR", default_value = "out")]
        out: PathBuf,
        /// Skip the PNG plots.
        #[arg(long)]
        no_plots: bool,
        /// Skip recording.rrd (the Rerun recording of the run).
        #[arg(long)]
        no_recording: bool,
        /// Also stream the run to a running Rerun viewer at this URL (`--viewer` alone:
        /// rerun+http://127.0.0.1:9876/proxy).
        #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = viewer::sink::DEFAULT_URL)]
        viewer: Option<String>,
        /// Also start the Rerun viewer and stream the run to it.
        #[arg(long)]
        spawn: bool,
        /// Play this BVH motion capture as the scenario's person (imitation scenarios:
        /// `veer scenario run dual-lwr-imitation --bvh my.bvh`).
        #[arg(long, value_name = "FILE", conflicts_with = "all")]
        bvh: Option<PathBuf>,
    },
}

/// Run `veer scenario`.
pub fn run(args: ScenarioArgs) -> Result<(), CliError> {
    match args.command {
        ScenarioCommand::List => {
            for (name, _) in scenario::catalog::BUILTIN {
                let s = scenario::catalog::load(name).with_context(|| format!("built-in {name}"))?;
                println!("{name:26} {:4} {:9} {}", s.controller.method.label(), s.robot, s.description);
            }
            Ok(())
        }
        ScenarioCommand::Run { scenario: Some(name), all: false, out, no_plots, no_recording, viewer, spawn, bvh } => {
            let mut s = scenario::catalog::load(&name).map_err(CliError::input)?;
            if let Some(file) = bvh {
                let human = s.human.as_mut().ok_or_else(|| {
                    CliError::input(anyhow!("--bvh: scenario {} has no [human] section to play it in", s.name))
                })?;
                // Relative to where the command runs, not to the scenario file.
                let file = std::path::absolute(&file).with_context(|| format!("--bvh {}", file.display()))?;
                human.bvh = file.display().to_string();
                scenario::build(&s).map_err(CliError::input)?;
            }
            let live = Live { record: !no_recording, viewer, spawn };
            let r = run_one(&s, &out, !no_plots, &live, true)?;
            print_table(&[r.metrics]);
            println!("wrote {}", out.display());
            Ok(())
        }
        ScenarioCommand::Run { all: true, out, no_plots, no_recording, viewer, spawn, .. } => {
            let live = Live { record: !no_recording, viewer, spawn };
            let mut runs = std::collections::BTreeMap::new();
            let mut rows = Vec::new();
            let total = scenario::catalog::BUILTIN.len();
            // A bar on a terminal; a line per scenario to a file or a pipe.
            let bar = indicatif::ProgressBar::new(total as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:30.cyan/blue} {pos}/{len} {msg:26} {elapsed} (ETA {eta})",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            for (k, (name, _)) in scenario::catalog::BUILTIN.iter().enumerate() {
                let s = scenario::catalog::load(name).with_context(|| format!("built-in {name}"))?;
                bar.set_message(name.to_string());
                if bar.is_hidden() {
                    eprintln!("[{}/{total}] {name}", k + 1);
                }
                let r = run_one(&s, &out.join(name), !no_plots, &live, false)?;
                rows.push(r.metrics.clone());
                runs.insert(name.to_string(), r);
                bar.inc(1);
            }
            bar.finish_and_clear();
            print_table(&rows);
            eprintln!("checking the paper's findings (their variants run too) …");
            let findings = scenario::findings::evaluate(&runs, &mut |s| cell::inprocess::run(s, |_| {}))
                .context("running the findings' variants")?;
            println!("\nThe paper's findings:");
            for f in &findings {
                println!("  [{}] {:18} {}", if f.holds { "ok" } else { "NO" }, f.figure, f.statement);
            }
            let held = findings.iter().filter(|f| f.holds).count();
            println!("{held} of {} findings reproduced; results in {}", findings.len(), out.display());
            Ok(())
        }
        ScenarioCommand::Run { .. } => Err(CliError::input(anyhow!("give a scenario name or --all"))),
    }
}

/// Where a run goes besides metrics.json.
struct Live {
    record: bool,
    viewer: Option<String>,
    spawn: bool,
}

fn run_one(s: &Scenario, out: &Path, plots: bool, live: &Live, verbose: bool) -> Result<scenario::RunResult, CliError> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let started = std::time::Instant::now();
    let mut last = -1.0;
    let progress = |f: f64| {
        if verbose && f - last >= 0.1 {
            last = f;
            eprint!("\r{}: {:3.0} % of {:.1} s simulated", s.name, f * 100.0, s.duration_s);
            let _ = std::io::stderr().flush();
        }
    };
    let sinks = viewer::sink::Sinks {
        connect: live.viewer.clone(),
        save: live.record.then(|| out.join("recording.rrd")),
        spawn: live.spawn,
    };
    let result = if sinks.any() {
        let bridge = viewer::run::open_bridge(s, &sinks, viewer::BridgeParams::default())?;
        let mut obs = viewer::run::RunObserver { bridge, error: None };
        let r = cell::inprocess::run_observed(s, progress, &mut obs).map_err(anyhow::Error::from)?;
        if let Some(e) = obs.error {
            return Err(anyhow::Error::new(e).context("recording the run for Rerun").into());
        }
        obs.bridge.flush().context("writing the Rerun recording")?;
        r
    } else {
        cell::inprocess::run(s, progress).map_err(anyhow::Error::from)?
    };
    if verbose {
        eprintln!("\r{}: done in {:.2} s wall clock              ", s.name, started.elapsed().as_secs_f64());
    }
    let path = out.join("metrics.json");
    let text = serde_json::to_string_pretty(&result.metrics).context("encoding metrics")?;
    std::fs::write(&path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
    if plots {
        scenario::plot::write_all(&result, out).map_err(|e| anyhow!("plotting into {}: {e}", out.display()))?;
    }
    Ok(result)
}

fn fmt_opt(v: Option<f64>, scale: f64) -> String {
    v.map(|x| format!("{:.1}", x * scale)).unwrap_or_else(|| "-".into())
}

fn print_table(rows: &[Metrics]) {
    println!(
        "{:26} {:4} {:>9} {:>9} {:>9} {:>9} {:>8} {:>7} {:>8}",
        "scenario", "meth", "d_min mm", "arms mm", "e_max mm", "e_rms mm", "F_max N", "abort", "p99 µs"
    );
    for m in rows {
        println!(
            "{:26} {:4} {:>9} {:>9} {:>9.1} {:>9.1} {:>8.1} {:>7} {:>8.1}",
            m.scenario,
            m.method,
            fmt_opt(m.min_distance_m, 1e3),
            fmt_opt(m.min_inter_arm_distance_m, 1e3),
            m.max_tracking_error_m * 1e3,
            m.rms_tracking_error_m * 1e3,
            m.max_contact_force_n.max(m.max_sensor_force_n),
            if m.aborted { format!("{:.2}s", m.abort_time_s.unwrap_or(0.0)) } else { "no".into() },
            m.step_time_us.p99
        );
    }
}
