//! `veer bench scenarios`: the scenario runner's throughput, simulated seconds per wall
//! second, of every built-in scenario (or those named), in this process with no recording
//! and no plots — what `veer scenario run` costs besides writing its files.

use std::time::Instant;

/// Run each of `names` (every built-in when empty) `repeat` times; print the median
/// throughput of each.
pub fn bench_scenarios(names: &[String], repeat: usize) -> anyhow::Result<()> {
    let all: Vec<String> = if names.is_empty() {
        scenario::catalog::BUILTIN.iter().map(|(n, _)| n.to_string()).collect()
    } else {
        names.to_vec()
    };
    println!(
        "{:26} {:>9} {:>7} {:>6} {:>11} {:>16}",
        "scenario", "simulated", "rate", "arms", "wall (med)", "sim s per wall s"
    );
    for (k, name) in all.iter().enumerate() {
        let s = scenario::catalog::load(name)?;
        let arms = scenario::build(&s)?.models.len();
        let mut walls = Vec::with_capacity(repeat);
        for _ in 0..repeat {
            let t = Instant::now();
            cell::inprocess::run(&s, |_| {})?;
            walls.push(t.elapsed().as_secs_f64());
        }
        walls.sort_by(f64::total_cmp);
        let wall = walls[walls.len() / 2];
        eprint!("\r[{}/{}] ", k + 1, all.len());
        println!(
            "{:26} {:>8.1}s {:>5.0}Hz {:>6} {:>10.3}s {:>16.1}",
            s.name,
            s.duration_s,
            s.control_rate_hz,
            arms,
            wall,
            s.duration_s / wall
        );
    }
    eprintln!();
    Ok(())
}
