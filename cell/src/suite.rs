//! The randomized suite's pipeline (`scenario::suite`, issue 14): draw the cases of each
//! family from their seeds (runs without avoidance decide which are kept), run every
//! applicable method on every case in this process ([`crate::inprocess`]) on `jobs`
//! threads — with, after an abort, the same case braked from it (the reference of the rule
//! "no link closer after the abort") — and write the cases as scenario files, the outcomes,
//! the tables and the minimum-distance plots. `veer suite run` parses the flags, shows the
//! progress and prints the table.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{Context, anyhow};
use avoidance::Method;
use scenario::suite::stats::{Outcome, markdown, summarize};
use scenario::suite::{Case, Family, Trace, for_method, generate};
use scenario::{RunError, RunResult, Scenario};

/// What to run.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The families.
    pub families: Vec<Family>,
    /// Cases per family.
    pub seeds: u64,
    /// The first case's seed (the cases are `first_seed … first_seed + seeds − 1`).
    pub first_seed: u64,
    /// Runs at once.
    pub jobs: usize,
}

impl Plan {
    /// The steps of [`run`]: a case drawn per seed and family, a run per case and method.
    pub fn steps(&self) -> usize {
        let runs_per_case: usize = self.families.iter().map(|f| f.methods().len()).sum();
        self.seeds as usize * (self.families.len() + runs_per_case)
    }
}

/// What [`run`] is doing, for a progress display.
#[derive(Debug, Clone)]
pub enum Progress {
    /// Drawing a case.
    Drawing(Family, u64),
    /// A case drawn (or not).
    Drawn,
    /// No case for this seed: why, and the runs it would have had (counted as done).
    NoCase(Family, u64, String, usize),
    /// Running a method on a case.
    Running(Family, u64, Method),
    /// A run done.
    Ran,
}

/// The suite's results.
#[derive(Debug)]
pub struct Results {
    /// The cases kept.
    pub cases: Vec<Case>,
    /// Every run's outcome, with its case (an index into `cases`) and scenario.
    pub runs: Vec<(usize, Scenario, Outcome)>,
}

impl Results {
    /// The outcomes.
    pub fn outcomes(&self) -> Vec<Outcome> {
        self.runs.iter().map(|(_, _, o)| o.clone()).collect()
    }
}

/// Run `plan`, telling `progress` what is done.
pub fn run(plan: &Plan, progress: &(dyn Fn(Progress) + Sync)) -> anyhow::Result<Results> {
    let todo: Vec<(Family, u64)> = plan
        .families
        .iter()
        .flat_map(|&f| (plan.first_seed..plan.first_seed + plan.seeds).map(move |s| (f, s)))
        .collect();
    let drawn = parallel(&todo, plan.jobs, |&(family, seed)| {
        progress(Progress::Drawing(family, seed));
        let case = generate(family, seed, &mut trace_run);
        progress(Progress::Drawn);
        case
    });
    let mut cases = Vec::new();
    for ((family, seed), c) in todo.iter().zip(drawn) {
        match c {
            Ok(c) => cases.push(c),
            Err(e) => progress(Progress::NoCase(*family, *seed, e.to_string(), family.methods().len())),
        }
    }
    let work: Vec<(usize, Method)> =
        cases.iter().enumerate().flat_map(|(i, c)| c.family.methods().iter().map(move |&m| (i, m))).collect();
    let results = parallel(&work, plan.jobs, |&(i, method)| {
        let case = &cases[i];
        progress(Progress::Running(case.family, case.seed, method));
        let r = for_method(case, method).map_err(|e| RunError::from(scenario::SetupError::from(e))).and_then(|s| {
            let run = crate::inprocess::run(&s, |_| {})?;
            // After an abort, the same case with the arms stopped at it: the reference of
            // the rule "no link closer after the abort" (`Outcome::closer_after_abort_m`).
            let braked = run.metrics.abort_time_s.map(|t| crate::inprocess::run_braking_from(&s, t)).transpose()?;
            Ok((s, run, braked))
        });
        progress(Progress::Ran);
        r
    });
    let mut runs = Vec::new();
    for ((i, method), r) in work.iter().zip(results) {
        let case = &cases[*i];
        let (s, run, braked) =
            r.with_context(|| format!("{} seed {} with {}", case.family.label(), case.seed, method.label()))?;
        let outcome = Outcome::of(case, &run, braked.as_ref());
        runs.push((*i, s, outcome));
    }
    Ok(Results { cases, runs })
}

/// Write `results` into `out`: every case as a scenario file per method
/// (`OUT/<family>/cases/<name>.toml`), `OUT/summary.{json,md}`, `OUT/<family>/outcomes.json`
/// and, with `plots`, `OUT/<family>/min-distance.png`.
pub fn write(out: &Path, families: &[Family], results: &Results, plots: bool) -> anyhow::Result<()> {
    for (i, s, _) in &results.runs {
        save_case(out, &results.cases[*i], s)?;
    }
    write_results(out, families, &results.cases, &results.outcomes(), plots)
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

/// `OUT/<family>/cases/<name>.toml`: the case with the method, as `veer scenario run` takes it.
fn save_case(out: &Path, case: &Case, s: &Scenario) -> anyhow::Result<()> {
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
) -> anyhow::Result<()> {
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
