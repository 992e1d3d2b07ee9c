//! What the benches share: child services (`cell::process`, stopped with Ctrl-C first, so
//! they end cleanly), the figures of processes (CPU time of this process and thread from
//! `getrusage`, of another from `/proc`, resident memory) and percentiles.

use anyhow::Context;
use cell::process::{Child, Output};

/// Start `veer ARGS` (this binary) quietly as a child service (`cell::process`: Ctrl-C, then
/// killed, when dropped).
pub(crate) fn child(args: &[&str]) -> anyhow::Result<Child> {
    Ok(Child::veer(args, Output::Quiet)?)
}

/// CPU time of this process so far (s): user + system, all threads (those that ended
/// included), from `getrusage`.
pub(crate) fn cpu_s() -> anyhow::Result<f64> {
    cpu_of(nix::sys::resource::UsageWho::RUSAGE_SELF)
}

/// CPU time of the calling thread so far (s).
pub(crate) fn thread_cpu_s() -> anyhow::Result<f64> {
    cpu_of(nix::sys::resource::UsageWho::RUSAGE_THREAD)
}

fn cpu_of(who: nix::sys::resource::UsageWho) -> anyhow::Result<f64> {
    let u = nix::sys::resource::getrusage(who).context("getrusage")?;
    let s = |t: nix::sys::time::TimeVal| t.tv_sec() as f64 + t.tv_usec() as f64 * 1e-6;
    Ok(s(u.user_time()) + s(u.system_time()))
}

/// Resident memory of process `pid` (MB), from /proc.
pub(crate) fn rss_mb(pid: u32) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// CPU time (user + system, s) process `pid` has used so far, from `/proc/<pid>/stat`
/// (clock ticks of 10 ms); `None` when it cannot be read.
pub(crate) fn cpu_of_pid(pid: u32) -> Option<f64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // After the command name in parentheses: state is field 3, utime 14, stime 15.
    let rest = text.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok());
    Some((ticks(11)? + ticks(12)?) / 100.0)
}

/// p50, p99 and max of `v` (NaN when empty).
pub(crate) fn stats(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let p = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (p(0.5), p(0.99), v[v.len() - 1])
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    #[test]
    fn process_figures_are_read_and_grow() {
        // Spin until this thread has used 30 ms of CPU (not 30 ms of wall time: on a loaded
        // machine the thread may get a fraction of a core), 10 s at most.
        let (a, ta) = (cpu_s().unwrap(), thread_cpu_s().unwrap());
        let t = Instant::now();
        let mut x = 0u64;
        while thread_cpu_s().unwrap() < ta + 0.03 && t.elapsed().as_secs() < 10 {
            for _ in 0..10_000 {
                x = x.wrapping_add(std::hint::black_box(1));
            }
        }
        let (b, tb) = (cpu_s().unwrap(), thread_cpu_s().unwrap());
        assert!(tb >= ta + 0.03, "thread {ta} → {tb} after {:?} of spinning ({x})", t.elapsed());
        assert!(b >= a + (tb - ta) - 1e-3, "the process's {a} → {b} grew less than its thread's {ta} → {tb}");
        let me = std::process::id();
        assert!(cpu_of_pid(me).is_some_and(|c| c >= 0.0));
        assert!(rss_mb(me).is_some_and(|m| m > 1.0), "{:?}", rss_mb(me));
        assert_eq!(rss_mb(u32::MAX), None);
    }
}
