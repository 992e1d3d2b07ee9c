//! `veer bench cells`: how many cells one host and one router carry. For each count N, a
//! router (`veer router`) on loopback and N cells of their own name (`--cell`), each its
//! simulator, controller and perception as separate processes, every one a client of the
//! router, the scenario (default the dual-LWR demo) at its rate (500 Hz) for `--duration-s`
//! in real time. Each simulator reports its own figures (`--out`: `realtime.json`, from
//! [`simulator::loop_times`]): periods answered by a fresh command, the loop's times (state
//! published → command received, per arm), its CPU time; the bench adds the CPU time of the
//! router and the other services (from /proc, over a window while every simulator steps).
//! Counts are tried in order until one misses the target (the worst arm of any cell answers
//! fewer than 99 % of its periods), unless `--keep-going`; the rows are printed as a markdown
//! table and drawn.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use cell::process::{Child, Output};

use crate::bench_proc::cpu_of_pid;

/// The share of periods the worst arm of any cell must answer.
pub const ANSWERED_TARGET: f64 = 0.99;

/// One count's figures.
#[derive(Debug, Clone)]
struct Row {
    cells: usize,
    /// The worst arm's share of answered periods, and the mean over every arm.
    worst: f64,
    mean: f64,
    /// Median over the arms of their loop p50, and the largest of their p99 (µs).
    p50_us: f64,
    p99_us: f64,
    /// CPU time of every process of the run over its wall time, per cell (% of one core),
    /// and of the router alone.
    cpu_per_cell_pct: f64,
    router_pct: f64,
    /// Per cell (% of a core): its simulator's loop, its controller, its perception.
    sim_pct: f64,
    control_pct: f64,
    perceive_pct: f64,
    /// Wake-ups more than a period late, summed over the simulators.
    late: u64,
}

/// Run `veer bench cells`.
pub(crate) fn bench_cells(
    counts: &[usize],
    duration_s: f64,
    scenario_name: &str,
    out: &Path,
    keep_going: bool,
) -> anyhow::Result<()> {
    let s = scenario::catalog::load(scenario_name)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    eprintln!(
        "cells of {scenario_name} ({} arm(s) at {} Hz), {duration_s} s each, on one router; counts {counts:?}, {cores} cores",
        scenario::build(&s)?.arm_names().len(),
        s.control_rate_hz
    );
    let mut rows = Vec::new();
    for &n in counts {
        let row = crate::runtime_anyhow(one_count(n, duration_s, scenario_name, &out.join(format!("n{n}"))))?;
        eprintln!(
            "{n} cell(s): worst arm answered {:.2} %, loop p50 {:.0} µs p99 {:.0} µs, {:.1} % of a core per cell",
            100.0 * row.worst,
            row.p50_us,
            row.p99_us,
            row.cpu_per_cell_pct
        );
        let missed = row.worst < ANSWERED_TARGET;
        rows.push(row);
        if missed && !keep_going {
            eprintln!(
                "{n} cells missed {:.0} % of periods answered: stopping (--keep-going tries the rest)",
                100.0 * ANSWERED_TARGET
            );
            break;
        }
    }
    print_table(&rows, cores);
    plot(&rows, scenario_name, out, cores)?;
    Ok(())
}

fn print_table(rows: &[Row], cores: usize) {
    println!(
        "| cells | worst arm answered | mean answered | loop p50 (median of arms) | loop p99 (worst arm) | CPU per cell (% of a core): sim + control + perceive + router's share | router | all ({cores} cores) | late wake-ups |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for r in rows {
        println!(
            "| {} | {:.2} % | {:.2} % | {:.0} µs | {:.0} µs | {:.1} %: {:.1} + {:.1} + {:.1} + {:.1} | {:.1} % | {:.0} % | {} |",
            r.cells,
            100.0 * r.worst,
            100.0 * r.mean,
            r.p50_us,
            r.p99_us,
            r.cpu_per_cell_pct,
            r.sim_pct,
            r.control_pct,
            r.perceive_pct,
            r.router_pct / r.cells as f64,
            r.router_pct,
            r.cpu_per_cell_pct * r.cells as f64 / cores as f64,
            r.late
        );
    }
    let ok: Vec<usize> = rows.iter().filter(|r| r.worst >= ANSWERED_TARGET).map(|r| r.cells).collect();
    println!(
        "target: ≥ 8 cells with ≥ {:.0} % of periods answered: {} (most cells that met it: {})",
        100.0 * ANSWERED_TARGET,
        if ok.iter().any(|&n| n >= 8) { "met" } else { "NOT met" },
        ok.iter().max().map_or("none".to_string(), |n| n.to_string())
    );
}

fn plot(rows: &[Row], scenario_name: &str, out: &Path, cores: usize) -> anyhow::Result<()> {
    let pts = |f: &dyn Fn(&Row) -> f64| rows.iter().map(|r| (r.cells as f64, f(r))).collect::<Vec<_>>();
    let missed = out.join("cells-missed.png");
    scenario::plot::lines(
        &missed,
        &format!("{scenario_name} cells on one router and host: periods without a fresh command"),
        "cells",
        "periods missed [%]",
        &[
            ("worst arm".into(), pts(&|r| 100.0 * (1.0 - r.worst))),
            ("mean of the arms".into(), pts(&|r| 100.0 * (1.0 - r.mean))),
        ],
        &[("target: at most 1 %".into(), 100.0 * (1.0 - ANSWERED_TARGET))],
    )
    .map_err(|e| anyhow!("{}: {e}", missed.display()))?;
    let cpu = out.join("cells-cpu.png");
    scenario::plot::lines(
        &cpu,
        &format!("{scenario_name} cells on one router and host: CPU time"),
        "cells",
        "CPU [% of one core]",
        &[
            (
                "per cell (simulator, controller, perception, its share of the router)".into(),
                pts(&|r| r.cpu_per_cell_pct),
            ),
            ("every process together".into(), pts(&|r| r.cpu_per_cell_pct * r.cells as f64)),
        ],
        &[("the machine".into(), 100.0 * cores as f64)],
    )
    .map_err(|e| anyhow!("{}: {e}", cpu.display()))?;
    let latency = out.join("cells-loop.png");
    scenario::plot::lines(
        &latency,
        &format!("{scenario_name} cells on one router and host: state published → command received"),
        "cells",
        "loop [µs]",
        &[("p50 (median of the arms)".into(), pts(&|r| r.p50_us)), ("p99 (worst arm)".into(), pts(&|r| r.p99_us))],
        &[],
    )
    .map_err(|e| anyhow!("{}: {e}", latency.display()))?;
    println!("wrote {}, {} and {}", missed.display(), latency.display(), cpu.display());
    Ok(())
}

/// Start `veer ARGS` logging into `log`.
fn service(args: &[String], log: &Path) -> anyhow::Result<Child> {
    Ok(Child::veer(args, Output::Log(log))?)
}

async fn one_count(n: usize, duration_s: f64, scenario_name: &str, dir: &Path) -> anyhow::Result<Row> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let ep = bus::free_loopback_endpoint()?;
    let router = service(&["router".to_string(), "--listen".into(), ep.clone()], &dir.join("router.log"))?;
    let cells: Vec<String> = (0..n).map(|i| format!("bench{}n{n}c{i}", std::process::id())).collect();
    let client = |verb: &[&str], cell: &str| -> Vec<String> {
        let mut v: Vec<String> = verb.iter().map(|s| s.to_string()).collect();
        v.extend(["--scenario", scenario_name, "--cell", cell, "--mode", "client", "--connect", &ep].map(String::from));
        v
    };
    let mut services = Vec::new();
    for c in &cells {
        let d = dir.join(c);
        std::fs::create_dir_all(&d)?;
        services.push(service(&client(&["control"], c), &d.join("control.log"))?);
        services.push(service(&client(&["perceive"], c), &d.join("perceive.log"))?);
    }
    eprintln!("{n} cell(s): waiting for {} services …", services.len());
    for c in &cells {
        let args = bus::BusArgs {
            mode: Some(bus::Mode::Client),
            connect: vec![ep.clone()],
            cell: c.clone(),
            ..bus::BusArgs::default()
        };
        let b = bus::open(&args).await?;
        crate::up::wait_alive(&b, &["control", "perceive"], Duration::from_secs(120), || None)
            .await
            .with_context(|| format!("cell {c}"))?;
        b.close().await.map_err(anyhow::Error::from)?;
    }
    let watched: Vec<u32> = std::iter::once(router.id()).chain(services.iter().map(Child::id)).collect();
    let cpu = |pids: &[u32]| pids.iter().filter_map(|p| cpu_of_pid(*p)).sum::<f64>();
    let roles = |k: usize| services.iter().skip(k).step_by(2).map(Child::id).collect::<Vec<_>>();
    let (controls, perceptions) = (roles(0), roles(1));
    let sample = || (cpu(&watched), cpu_of_pid(router.id()).unwrap_or(0.0), cpu(&controls), cpu(&perceptions));
    let started = Instant::now();
    let secs = duration_s.to_string();
    let mut sims = Vec::new();
    for c in &cells {
        let d = dir.join(c);
        let a = client(&["sim", "--duration-s", &secs, "--out", &d.to_string_lossy()], c);
        sims.push(service(&a, &d.join("sim.log"))?);
    }
    // The other services' CPU time over a window while every simulator steps: after their
    // start-up (2 s and 0.2 s a cell), up to half a second before the end; the whole run when
    // it is too short for that.
    let startup_s = 2.0 + 0.2 * n as f64;
    let window_s = duration_s - startup_s - 0.5;
    let (from, to) = if window_s >= 1.0 { (startup_s, startup_s + window_s) } else { (0.0, duration_s) };
    tokio::time::sleep(Duration::from_secs_f64(from)).await;
    let (t0, c0) = (Instant::now(), sample());
    tokio::time::sleep(Duration::from_secs_f64(to - from)).await;
    let (window, c1) = (t0.elapsed().as_secs_f64(), sample());
    let rate = |a: f64, b: f64| 100.0 * (b - a) / window;
    let (services_pct, router_pct, control_pct, perceive_pct) =
        (rate(c0.0, c1.0), rate(c0.1, c1.1), rate(c0.2, c1.2), rate(c0.3, c1.3));
    let within = Duration::from_secs_f64(duration_s + 60.0);
    for (c, sim) in cells.iter().zip(&mut sims) {
        let left = within.saturating_sub(started.elapsed());
        match sim.wait_within(left) {
            Some(st) if st.success() => {}
            Some(st) => {
                return Err(anyhow!(
                    "the simulator of cell {c} failed ({st}): {}",
                    dir.join(c).join("sim.log").display()
                ));
            }
            None => return Err(anyhow!("the simulator of cell {c} did not end within {within:?}")),
        }
    }
    drop(services);
    drop(router);
    let mut shares = Vec::new();
    // Each simulator's CPU time over its own real-time loop.
    let (mut p50s, mut p99, mut sims_pct, mut late) = (Vec::new(), 0.0f64, 0.0, 0);
    for c in &cells {
        let path = dir.join(c).join("realtime.json");
        let r: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?,
        )
        .with_context(|| format!("{}", path.display()))?;
        sims_pct +=
            100.0 * r["cpu_s"].as_f64().unwrap_or(0.0) / r["wall_s"].as_f64().filter(|w| *w > 0.0).unwrap_or(1.0);
        late += r["late_periods"].as_u64().unwrap_or(0);
        for arm in r["arms"].as_array().into_iter().flatten() {
            let (got, of) = (arm["answered"][0].as_f64().unwrap_or(0.0), arm["answered"][1].as_f64().unwrap_or(0.0));
            shares.push(if of > 0.0 { got / of } else { 0.0 });
            p50s.extend(arm["loop_p50_us"].as_f64());
            p99 = p99.max(arm["loop_p99_us"].as_f64().unwrap_or(f64::NAN));
        }
    }
    if shares.is_empty() {
        return Err(anyhow!("no arm in the simulators' reports under {}", dir.display()));
    }
    p50s.sort_by(f64::total_cmp);
    Ok(Row {
        cells: n,
        worst: shares.iter().copied().fold(f64::INFINITY, f64::min),
        mean: shares.iter().sum::<f64>() / shares.len() as f64,
        p50_us: p50s.get(p50s.len() / 2).copied().unwrap_or(f64::NAN),
        p99_us: p99,
        cpu_per_cell_pct: (services_pct + sims_pct) / n as f64,
        router_pct,
        sim_pct: sims_pct / n as f64,
        control_pct: control_pct / n as f64,
        perceive_pct: perceive_pct / n as f64,
        late,
    })
}

/// `--cells 1,2,4`: counts from 1 to 64, increasing.
pub(crate) fn parse_counts(text: &str) -> Result<Vec<usize>, String> {
    let counts: Vec<usize> = text
        .split(',')
        .map(|t| t.trim().parse::<usize>().map_err(|_| format!("--cells {text:?}: {t:?} is not a count")))
        .collect::<Result<_, _>>()?;
    if counts.is_empty() || counts.iter().any(|&n| !(1..=64).contains(&n)) || counts.windows(2).any(|w| w[0] >= w[1]) {
        return Err(format!("--cells {text:?}: counts from 1 to 64, increasing, e.g. 1,2,4,8"));
    }
    Ok(counts)
}

/// Where the bench writes unless told.
pub(crate) const DEFAULT_OUT: &str = "out/bench-cells";
