//! `veer bench plot-scaling`: the scaling curves of `cargo bench -p avoidance --bench
//! scaling`, read back from criterion's estimates (`<dir>/<group>/<method>/<n>/new/
//! estimates.json`, the median), drawn log–log with the project's plotting code
//! (`scenario::plot::log_log`) and printed as markdown tables.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, anyhow};

/// Median time (µs) of every benchmark of `group`: by function, by obstacle count.
fn group(dir: &Path, group: &str) -> anyhow::Result<BTreeMap<String, BTreeMap<u64, f64>>> {
    let root = dir.join(group);
    let mut out: BTreeMap<String, BTreeMap<u64, f64>> = BTreeMap::new();
    let entries = std::fs::read_dir(&root).with_context(|| {
        format!("reading {} (run `cargo bench -p avoidance --bench scaling` first)", root.display())
    })?;
    for f in entries {
        let f = f?;
        if !f.file_type()?.is_dir() || f.file_name() == "report" {
            continue;
        }
        let name = f.file_name().to_string_lossy().to_string();
        // A group of one function per parameter (`scaling_distance_lwr/<n>`), or of
        // functions with a parameter each (`scaling_step_planar/EX/<n>`).
        if let Ok(n) = name.parse::<u64>() {
            out.entry(String::new()).or_default().insert(n, median_us(&f.path())?);
            continue;
        }
        for p in std::fs::read_dir(f.path())? {
            let p = p?;
            if let Ok(n) = p.file_name().to_string_lossy().parse::<u64>() {
                out.entry(name.clone()).or_default().insert(n, median_us(&p.path())?);
            }
        }
    }
    if out.is_empty() {
        return Err(anyhow!("{}: no benchmarks in it", root.display()));
    }
    Ok(out)
}

fn median_us(dir: &Path) -> anyhow::Result<f64> {
    let path = dir.join("new").join("estimates.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}", path.display()))?;
    let ns = v["median"]["point_estimate"]
        .as_f64()
        .filter(|x| x.is_finite() && *x > 0.0)
        .ok_or_else(|| anyhow!("{}: no positive median.point_estimate", path.display()))?;
    Ok(ns / 1e3)
}

fn series(g: &BTreeMap<String, BTreeMap<u64, f64>>, label: &dyn Fn(&str) -> String) -> Vec<(String, Vec<(f64, f64)>)> {
    g.iter().map(|(name, pts)| (label(name), pts.iter().map(|(n, us)| (*n as f64, *us)).collect())).collect()
}

fn table(title: &str, g: &BTreeMap<String, BTreeMap<u64, f64>>) {
    let counts: Vec<u64> =
        g.values().flat_map(|p| p.keys().copied()).collect::<std::collections::BTreeSet<_>>().into_iter().collect();
    println!("\n{title}\n");
    println!("| | {} |", counts.iter().map(|n| format!("{n} obstacles")).collect::<Vec<_>>().join(" | "));
    println!("|{}", " --- |".repeat(counts.len() + 1));
    for (name, pts) in g {
        let cells: Vec<String> =
            counts.iter().map(|n| pts.get(n).map_or("—".into(), |us| format!("{us:.2} µs"))).collect();
        println!("| {} | {} |", if name.is_empty() { "query" } else { name }, cells.join(" | "));
    }
}

/// Plot the scaling groups found in `dir` (criterion's output) into `out` (a directory):
/// `scaling-dual-lwr.png`, `scaling-planar.png`.
pub fn plot_scaling(dir: &Path, out: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let dual = group(dir, "scaling_step_dual_lwr")?;
    let planar = group(dir, "scaling_step_planar")?;
    let dist = group(dir, "scaling_distance_lwr")?;
    let mut s = series(&dual, &|m| format!("{m}: step of both arms"));
    s.extend(series(&dist, &|_| "distance query, one LWR".into()));
    let p = out.join("scaling-dual-lwr.png");
    scenario::plot::log_log(
        &p,
        "Dual LWR: control step (both arms, self-collision) vs obstacles, a tenth within d_i",
        "obstacles",
        "time [µs]",
        &s,
        &[("target with 1000 obstacles: 50 µs".into(), 50.0), ("target with 100 obstacles: 20 µs".into(), 20.0)],
    )
    .map_err(|e| anyhow!("{}: {e}", p.display()))?;
    println!("wrote {}", p.display());
    let p = out.join("scaling-planar.png");
    scenario::plot::log_log(
        &p,
        "Planar lab arm: control step vs obstacles, a tenth within d_i",
        "obstacles",
        "time [µs]",
        &series(&planar, &|m| m.to_string()),
        &[],
    )
    .map_err(|e| anyhow!("{}: {e}", p.display()))?;
    println!("wrote {}", p.display());
    table("Dual LWR, both arms (median of criterion):", &dual);
    table("Planar lab arm:", &planar);
    table("Distance query, one LWR (`arm_obstacle_proximities`):", &dist);
    Ok(())
}
