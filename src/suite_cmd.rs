//! `veer suite run`: the randomized benchmark suite of `scenario::suite` (issue 14) — draw
//! the cases of each family, run every applicable method on every case in process, write
//! the cases as scenario files, the outcomes and tables (JSON, markdown) and a plot of the
//! minimum-distance distributions.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{Context, anyhow};
use clap::{Args, Subcommand};
use scenario::suite::stats::{Outcome, markdown, summarize};
use scenario::suite::{Case, Family, Trace, for_method, generate};
use scenario::{RunError, RunResult, Scenario};

use crate::CliError;

/// `veer suite …`
#[derive(Args, Debug)]
pub struct SuiteArgs {
    #[command(subcommand)]
    command: SuiteCommand,
}

#[derive(Subcommand, Debug)]
enum SuiteCommand {
    /// Draw randomized cases and run every applicable method on each.
    ///
    /// Families: `planar` (the lab arm on a line, a circle or the path of section 6.1
    /// past 1–5 static or moving spheres and capsules), `lwr` (one LWR on a Cartesian line
    /// among spheres and boxes), `dual-lwr` (the two LWRs on joint-space motions that bring
    /// them together). A case is kept only if the arm without avoidance hits something
    /// (checked by running it) and starts clear; Cartesian cases are labelled feasible (the
    /// end-effector path clears every obstacle by 5 cm) or conflicting (it passes within
    /// 1 cm). Each case is drawn from its seed alone, and saved as a scenario file per
    /// method (`OUT/<family>/cases/`) that `veer scenario run FILE` reruns.
    ///
    /// Writes OUT/summary.md and OUT/summary.json (per family, method and class: success,
    /// collision and abort shares, minimum-distance percentiles, tracking error, step time),
    /// OUT/<family>/outcomes.json (every run) and OUT/<family>/min-distance.png.
    Run {
        /// Families to run (default: all).
        #[arg(value_name = "FAMILY")]
        families: Vec<String>,
        /// Cases per family.
        #[arg(long, default_value_t = 20)]
        seeds: u64,
        /// Seed of the first case (cases are seeds first-seed … first-seed + seeds − 1).
        #[arg(long, default_value_t = 0)]
        first_seed: u64,
        /// Output directory.
        #[arg(long, value_name = "DIR", default_value = "out/suite")]
        out: PathBuf,
        /// Runs at once (default: the cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Skip the PNG plots.
        #[arg(long)]
        no_plots: bool,
    },
}

/// Run `veer suite`.
pub fn run(args: SuiteArgs) -> Result<(), CliError> {
    let SuiteCommand::Run { families, seeds, first_seed, out, jobs, no_plots } = args.command;
    let families: Vec<Family> = if families.is_empty() {
        Family::ALL.to_vec()
    } else {
        families
            .iter()
            .map(|f| {
                Family::parse(f).ok_or_else(|| {
                    let known: Vec<&str> = Family::ALL.iter().map(|f| f.label()).collect();
                    CliError::input(anyhow!("no suite family `{f}`; the families are {}", known.join(", ")))
                })
            })
            .collect::<Result<_, _>>()?
    };
    if seeds == 0 {
        return Err(CliError::input(anyhow!("--seeds 0: give at least one case per family")));
    }
    let jobs = match jobs {
        Some(0) => return Err(CliError::input(anyhow!("--jobs 0: give at least one"))),
        Some(j) => j,
        None => std::thread::available_parallelism().map_or(1, usize::from),
    };
    let runs_per_case: usize = families.iter().map(|f| f.methods().len()).sum();
    let total = seeds as usize * (families.len() + runs_per_case);
    let bar = progress(total as u64);
    let done = AtomicUsize::new(0);
    let tick = |what: &str| {
        let k = done.fetch_add(1, Ordering::Relaxed) + 1;
        bar.inc(1);
        if bar.is_hidden() && (k.is_multiple_of(50) || k == total) {
            eprintln!("[{k}/{total}] {what}");
        }
    };

    // The cases: each drawn from its seed (runs without avoidance decide which are kept).
    let todo: Vec<(Family, u64)> =
        families.iter().flat_map(|&f| (first_seed..first_seed + seeds).map(move |s| (f, s))).collect();
    let drawn = parallel(&todo, jobs, |&(family, seed)| {
        bar.set_message(format!("drawing {} {seed}", family.label()));
        let case = generate(family, seed, &mut trace_run);
        tick("cases");
        case
    });
    let mut cases = Vec::new();
    for ((family, seed), c) in todo.iter().zip(drawn) {
        match c {
            Ok(c) => cases.push(c),
            Err(e) => {
                bar.suspend(|| eprintln!("{} seed {seed}: no case: {e}", family.label()));
                // The runs it would have had.
                bar.inc(family.methods().len() as u64);
            }
        }
    }

    // Every applicable method on every case.
    let work: Vec<(usize, avoidance::Method)> =
        cases.iter().enumerate().flat_map(|(i, c)| c.family.methods().iter().map(move |&m| (i, m))).collect();
    let results = parallel(&work, jobs, |&(i, method)| {
        let case = &cases[i];
        bar.set_message(format!("{} {} {}", case.family.label(), case.seed, method.label()));
        let r = for_method(case, method).map_err(|e| RunError::from(scenario::SetupError::from(e))).and_then(|s| {
            let run = crate::inprocess::run(&s, |_| {})?;
            // After an abort, the same case with the arms stopped at it: the reference of
            // the rule "no link closer after the abort" (`Outcome::closer_after_abort_m`).
            let braked = run.metrics.abort_time_s.map(|t| crate::inprocess::run_braking_from(&s, t)).transpose()?;
            Ok((s, run, braked))
        });
        tick("runs");
        r
    });
    bar.finish_and_clear();

    let mut outcomes = Vec::new();
    for ((i, method), r) in work.iter().zip(results) {
        let case = &cases[*i];
        let (s, run, braked) =
            r.with_context(|| format!("{} seed {} with {}", case.family.label(), case.seed, method.label()))?;
        save_case(&out, case, &s)?;
        outcomes.push(Outcome::of(case, &run, braked.as_ref()));
    }
    write_results(&out, &families, &cases, &outcomes, !no_plots)?;
    let rows = summarize(&outcomes);
    println!("{}", markdown(&rows));
    let kept: Vec<String> = families
        .iter()
        .map(|f| {
            let of: Vec<&Case> = cases.iter().filter(|c| c.family == *f).collect();
            let rejected: u32 = of.iter().map(|c| c.rejected).sum();
            format!("{} {} of {seeds} ({rejected} candidates rejected)", f.label(), of.len())
        })
        .collect();
    println!("cases kept: {}; results in {}", kept.join(", "), out.display());
    Ok(())
}

/// Run a scenario in process, keeping arm 0's joint positions at every step.
fn trace_run(s: &Scenario) -> Result<(RunResult, Trace), RunError> {
    struct Record(Trace);
    impl scenario::Observer for Record {
        fn state(&mut self, arm: usize, msg: &protocol::ArmState) {
            if arm == 0 {
                self.0.t_s.push(msg.stamp_ns as f64 * 1e-9);
                self.0.q.push(msg.q_rad.clone());
            }
        }
    }
    let mut rec = Record(Trace::default());
    let r = crate::inprocess::run_observed(s, |_| {}, &mut rec)?;
    Ok((r, rec.0))
}

/// `f` over `items` on `jobs` threads, results in the order of `items`.
fn parallel<T: Sync, R: Send>(items: &[T], jobs: usize, f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let slots: Mutex<Vec<Option<R>>> = Mutex::new((0..items.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(items.len()).max(1) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(item) = items.get(i) else { break };
                    let r = f(item);
                    if let Ok(mut s) = slots.lock() {
                        s[i] = Some(r);
                    }
                }
            });
        }
    });
    slots.into_inner().unwrap_or_default().into_iter().flatten().collect()
}

fn progress(total: u64) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30.cyan/blue} {pos}/{len} {msg:28} {elapsed} (ETA {eta})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

/// `OUT/<family>/cases/<name>.toml`: the case with the method, as `veer scenario run` takes it.
fn save_case(out: &Path, case: &Case, s: &Scenario) -> Result<(), CliError> {
    let dir = out.join(case.family.label()).join("cases");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let text = toml::to_string(s).with_context(|| format!("writing {} as TOML", s.name))?;
    let path = dir.join(format!("{}.toml", s.name));
    let header = format!(
        "# veer suite case: {} seed {}, {} ({} candidates rejected before it); without avoidance the\n\
         # arm went {:.1} mm into an obstacle. Rerun: veer scenario run {}\n",
        case.family.label(),
        case.seed,
        case.class.label(),
        case.rejected,
        case.penetration_m * 1e3,
        path.display()
    );
    std::fs::write(&path, header + &text).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

fn write_results(
    out: &Path,
    families: &[Family],
    cases: &[Case],
    outcomes: &[Outcome],
    plots: bool,
) -> Result<(), CliError> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let rows = summarize(outcomes);
    let write = |path: PathBuf, text: String| {
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
    };
    write(out.join("summary.json"), serde_json::to_string_pretty(&rows).context("summary as JSON")?)?;
    write(out.join("summary.md"), markdown(&rows))?;
    for &f in families {
        let dir = out.join(f.label());
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let of: Vec<&Outcome> = outcomes.iter().filter(|o| o.family == f).collect();
        write(dir.join("outcomes.json"), serde_json::to_string_pretty(&of).context("outcomes as JSON")?)?;
        if plots && !of.is_empty() {
            let mut series: Vec<(String, Vec<f64>)> = Vec::new();
            for m in f.methods() {
                let d: Vec<f64> = of.iter().filter(|o| o.method == m.label()).map(|o| o.min_distance_m * 1e3).collect();
                series.push((m.label().to_string(), d));
            }
            let n = cases.iter().filter(|c| c.family == f).count();
            scenario::plot::cdf(
                &dir.join("min-distance.png"),
                &format!("veer suite, {}: minimum distance over {n} cases", f.label()),
                "minimum distance to an obstacle or the other arm (mm)",
                &series,
                &[("contact".to_string(), 0.0)],
            )
            .map_err(|e| anyhow!("plot: {e}"))?;
        }
    }
    Ok(())
}
