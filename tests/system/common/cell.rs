//! A cell on a [`Lan`]: a router host and service hosts, the services as clients of the
//! router, and what the tests read back from the services' logs (hold times, counts,
//! wall-clock times).

use std::path::Path;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use super::netns::Lan;

/// The cell's LAN — hosts router, robot, control, percept — with `veer router` running on
/// its router host (as process 0, with `router_args`); the router's address.
pub fn lan(dir: &Path, router_args: &[&str]) -> (Lan, String) {
    let mut lan = Lan::new(&["router", "robot", "control", "percept"]);
    let ip = lan.host("router").ip.clone();
    let mut args = vec!["router"];
    args.extend_from_slice(router_args);
    lan.spawn("router", &args, &dir.join("router.log"));
    (lan, ip)
}

/// `veer ARGS` on host `host` to its end, which must be a success (else its log is shown).
pub fn run_ok(lan: &Lan, host: &str, args: &[String], log: &Path) {
    let st = lan.run(host, &strs(args), log);
    assert!(st.success(), "veer {}: {}", args.join(" "), super::plain(log));
}

/// The real-time controller (host control, a client of `control_router`) and perception
/// (host percept, of `router`) of scenario `name`, waited for from the robot host; their
/// process indices.
pub fn start_services(lan: &mut Lan, router: &str, control_router: &str, name: &str, dir: &Path) -> (usize, usize) {
    let c = lan.spawn(
        "control",
        &strs(&client_of(control_router, &["control", "--scenario", name])),
        &dir.join("control.log"),
    );
    let p =
        lan.spawn("percept", &strs(&client_of(router, &["perceive", "--scenario", name])), &dir.join("perceive.log"));
    run_ok(lan, "robot", &client_of(router, &["status", "--wait", "control,perceive"]), &dir.join("status.log"));
    (c, p)
}

/// `args` with the flags of a client of `router` (an endpoint).
pub fn client_of(router: &str, args: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    v.extend(["--mode", "client", "--connect", router].map(String::from));
    v
}

/// The words of `args` as the `&str`s a command takes.
pub fn strs(args: &[String]) -> Vec<&str> {
    args.iter().map(String::as_str).collect()
}

/// Wait (`within` at most) for process `index` of the LAN to end; its status.
pub fn wait_end(lan: &mut Lan, index: usize, within: Duration) -> std::process::ExitStatus {
    lan.proc(index).wait_within(within).unwrap_or_else(|| panic!("process {index} did not end within {within:?}"))
}

/// Lines of `log` containing `what`.
pub fn count(log: &str, what: &str) -> usize {
    log.lines().filter(|l| l.contains(what)).count()
}

/// Times (`t_s=`, sim time) of the simulator log lines containing `what`.
pub fn times(log: &str, what: &str) -> Vec<f64> {
    log.lines()
        .filter(|l| l.contains(what))
        .filter_map(|l| l.split("t_s=").nth(1).and_then(|t| t.split_whitespace().next()).and_then(|t| t.parse().ok()))
        .collect()
}

/// Times (`t_s=`, sim time) at which the simulator's log shows an arm held: a hold reported
/// as it happened ("holding the arm"), or a hold still on at the end of a storm window
/// ("watchdog held N times … (held now)", stamped at the window's end, at most
/// `simulator::holds::STORM_WINDOW_S` after the hold began; the hold aggregation reports a
/// hold inside a window that way only).
pub fn hold_times(log: &str) -> Vec<f64> {
    reported_or_storm(log, "holding the arm", "(held now)")
}

/// Times of the lines with `reported`, and of the storm lines ending with the arm `storm`
/// (`(held now)` or `(moving now)`), in order.
fn reported_or_storm(log: &str, reported: &str, storm: &str) -> Vec<f64> {
    let mut t = times(log, reported);
    t.extend(
        log.lines()
            .filter(|l| l.contains("watchdog held") && l.contains(storm))
            .flat_map(|l| times(l, "watchdog held")),
    );
    t.sort_by(f64::total_cmp);
    t
}

/// Times (`t_s=`, sim time) at which the simulator's log shows an arm moving again after a
/// hold: a release reported as it happened ("commands back: resuming"), or the end of a
/// storm window with the arm moving ("watchdog held N times … (moving now)", stamped at the
/// window's end): inside a window whose holds were not all reported one by one, the hold
/// aggregation reports the release that way only.
pub fn resume_times(log: &str) -> Vec<f64> {
    reported_or_storm(log, "commands back: resuming", "(moving now)")
}

/// Wall-clock times (s since midnight UTC) at which the simulator's log shows a hold
/// beginning: a hold reported as it began ("holding the arm"), or a long hold reported once
/// it had lasted `held_s` (its stamp less `held_s`).
pub fn hold_wall_starts(log: &str) -> Vec<f64> {
    log.lines()
        .filter(|l| l.contains("holding the arm"))
        .filter_map(|l| {
            let held_s = l.split("held_s=").nth(1).and_then(|t| t.split_whitespace().next()?.parse::<f64>().ok());
            Some(day_s(l.split_whitespace().next()?)? - held_s.unwrap_or(0.0))
        })
        .collect()
}

/// Wall-clock times (s since midnight UTC, from the log's own stamps) of the lines of `log`
/// containing `what`.
pub fn wall_times(log: &str, what: &str) -> Vec<f64> {
    log.lines().filter(|l| l.contains(what)).filter_map(|l| day_s(l.split_whitespace().next()?)).collect()
}

/// `2026-12-16T13:40:00.123456Z` → seconds since that day's midnight.
pub fn day_s(stamp: &str) -> Option<f64> {
    let t = stamp.split_once('T')?.1.trim_end_matches('Z');
    let mut f = t.split(':');
    let (h, m, s): (f64, f64, f64) = (f.next()?.parse().ok()?, f.next()?.parse().ok()?, f.next()?.parse().ok()?);
    Some(h * 3600.0 + m * 60.0 + s)
}

/// Now, in seconds since midnight UTC (as [`wall_times`]).
pub fn now_day_s() -> f64 {
    let t = SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_secs_f64();
    t % 86400.0
}

/// `(applied, periods)` of the simulator's final `answered=n/of`.
pub fn answered(log: &str) -> (u64, u64) {
    let a = log.split("answered=").nth(1).and_then(|r| r.split_whitespace().next()).unwrap_or_else(|| panic!("{log}"));
    let (n, of) = a.split_once('/').unwrap();
    (n.parse().unwrap(), of.parse().unwrap())
}

/// The number after `key=` on the simulator's final line (`steps`, `watchdog_holds`,
/// `stale_commands`, `late_periods`).
pub fn field(log: &str, key: &str) -> u64 {
    let line =
        log.lines().rev().find(|l| l.contains("simulator stopped")).unwrap_or_else(|| panic!("no final line: {log}"));
    let v = line.split(&format!(" {key}=")).nth(1).and_then(|r| r.split_whitespace().next());
    v.and_then(|v| v.parse().ok()).unwrap_or_else(|| panic!("no {key}= in {line}"))
}

/// `p50 µs, p99 µs, samples` of the loop line of `veer bench loop`'s report.
pub fn loop_line(report: &str) -> (f64, f64, usize) {
    let line = report.lines().find(|l| l.starts_with("loop: state published")).unwrap_or_else(|| panic!("{report}"));
    let f: Vec<&str> = line.split_whitespace().collect();
    // … p50 p99 max samples p50/floor p99/floor
    let n = f.len();
    (f[n - 6].parse().unwrap(), f[n - 5].parse().unwrap(), f[n - 3].parse().unwrap())
}

/// `veer bench loop ARGS` on host `host`: `(p50 µs, p99 µs, samples)`.
pub fn bench_loop(lan: &Lan, host: &str, args: &[&str]) -> (f64, f64, usize) {
    let out = lan.command(host, env!("CARGO_BIN_EXE_veer")).args(["bench", "loop"]).args(args).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    loop_line(&text)
}

/// Times (s since midnight UTC) at which `veer status --watch-s`'s output `out` saw
/// `service` become `what` (`alive` or `gone`).
pub fn watched(out: &str, what: &str, service: &str) -> Vec<f64> {
    out.lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            match f[..] {
                [ms, w, s] if w == what && s == service => ms.parse::<f64>().ok().map(|ms| (ms / 1000.0) % 86400.0),
                _ => None,
            }
        })
        .collect()
}

/// The first of `times` after `t` (s since midnight), as the delay from `t`.
pub fn first_after(times: &[f64], t: f64) -> Option<f64> {
    times.iter().map(|x| x - t).filter(|d| *d >= 0.0).reduce(f64::min)
}
