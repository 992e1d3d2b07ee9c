//! `veer suite run`: the flags of the randomized benchmark suite (issue 14), its progress
//! bar and its table; the pipeline — draw the cases of each family, run every applicable
//! method on every case in process, write the cases as scenario files, the outcomes and
//! tables (JSON, markdown) and a plot of the minimum-distance distributions — is
//! `cell::suite`'s.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::anyhow;
use cell::suite::{Plan, Progress};
use clap::{Args, Subcommand};
use scenario::suite::stats::{markdown, summarize};
use scenario::suite::{Case, Family};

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
    let plan = Plan { families, seeds, first_seed, jobs };
    let total = plan.steps();
    let bar = progress(total as u64);
    let done = AtomicUsize::new(0);
    let tick = |what: &str| {
        let k = done.fetch_add(1, Ordering::Relaxed) + 1;
        bar.inc(1);
        if bar.is_hidden() && (k.is_multiple_of(50) || k == total) {
            eprintln!("[{k}/{total}] {what}");
        }
    };
    let results = cell::suite::run(&plan, &|p| match p {
        Progress::Drawing(family, seed) => bar.set_message(format!("drawing {} {seed}", family.label())),
        Progress::Drawn => tick("cases"),
        Progress::NoCase(family, seed, why, runs) => {
            bar.suspend(|| eprintln!("{} seed {seed}: no case: {why}", family.label()));
            // The runs it would have had.
            bar.inc(runs as u64);
        }
        Progress::Running(family, seed, method) => {
            bar.set_message(format!("{} {seed} {}", family.label(), method.label()))
        }
        Progress::Ran => tick("runs"),
    });
    bar.finish_and_clear();
    let results = results?;
    cell::suite::write(&out, &plan.families, &results, !no_plots)?;
    let rows = summarize(&results.outcomes());
    println!("{}", markdown(&rows));
    let kept: Vec<String> = plan
        .families
        .iter()
        .map(|f| {
            let of: Vec<&Case> = results.cases.iter().filter(|c| c.family == *f).collect();
            let rejected: u32 = of.iter().map(|c| c.rejected).sum();
            format!("{} {} of {seeds} ({rejected} candidates rejected)", f.label(), of.len())
        })
        .collect();
    println!("cases kept: {}; results in {}", kept.join(", "), out.display());
    Ok(())
}

fn progress(total: u64) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30.cyan/blue} {pos}/{len} {msg:28} {elapsed} (ETA {eta})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}
