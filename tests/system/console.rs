//! What a person (or a supervisor) reads from the services: with the output redirected to a
//! file there are no ANSI escapes, a storm of watchdog holds is aggregated into a line a
//! second instead of a pair of lines per hold, and at start-up the controller does not call
//! perception stale before perception could answer (issue 13, point 3).

use crate::common;
use crate::common::shared;
use std::process::Command;
use std::time::{Duration, Instant};

use crate::common::{free_port, spawn};

#[test]
fn redirected_logs_are_plain_and_hold_storms_come_aggregated() {
    let _machine = shared();
    let dir = common::tmp("console", "storm");
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let cellname = format!("c{port}");
    let scen = "fig4a-ex";
    let sim_log = dir.join("sim.log");
    let mut sim =
        spawn(&["sim", "--scenario", scen, "--listen", &ep, "--cell", &cellname, "--duration-s", "600"], &sim_log);
    let _p = spawn(&["perceive", "--scenario", scen, "--connect", &ep, "--cell", &cellname], &dir.join("perceive.log"));
    let control_log = dir.join("control.log");
    let control = spawn(&["control", "--scenario", scen, "--connect", &ep, "--cell", &cellname], &control_log);
    // The loop runs once the controller's commands are applied.
    let deadline = Instant::now() + Duration::from_secs(30);
    while !std::fs::read_to_string(&sim_log).unwrap_or_default().contains("commands back: resuming") {
        assert!(Instant::now() < deadline, "the loop never ran: {}", common::plain(&sim_log));
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(500));
    // A storm: the controller stopped for 30 ms every 80 ms, for 3 s (each stop is more
    // than 3 periods at 400 Hz: a hold).
    let before = std::fs::read_to_string(&sim_log).unwrap();
    let pid = control.id().to_string();
    let t0 = Instant::now();
    let mut stops = 0;
    while t0.elapsed() < Duration::from_secs(3) {
        assert!(Command::new("kill").args(["-STOP", &pid]).status().unwrap().success());
        std::thread::sleep(Duration::from_millis(30));
        assert!(Command::new("kill").args(["-CONT", &pid]).status().unwrap().success());
        stops += 1;
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1500));
    let status = common::interrupt(&mut sim, Duration::from_secs(10));
    assert!(status.success(), "{}", common::plain(&sim_log));
    let raw = std::fs::read_to_string(&sim_log).unwrap();
    assert!(!raw.contains('\u{1b}'), "ANSI escapes in a redirected log:\n{raw}");
    let storm = &raw[before.len()..];
    let hold_lines = storm.lines().filter(|l| l.contains("holding the arm")).count();
    let storm_lines: Vec<&str> = storm.lines().filter(|l| l.contains("watchdog held")).collect();
    let resume_lines = storm.lines().filter(|l| l.contains("commands back: resuming")).count();
    // The total the simulator counted at the end, over its whole run.
    let total: u64 = raw
        .lines()
        .find_map(|l| l.split("watchdog_holds=").nth(1))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no watchdog_holds in the final line: {raw}"));
    let reported: u64 = storm_lines
        .iter()
        .filter_map(|l| l.split("watchdog held ").nth(1)?.split(' ').next()?.parse::<u64>().ok())
        .sum();
    eprintln!(
        "{stops} stops: {total} holds in all, {hold_lines} hold lines, {resume_lines} resume lines, storm lines: \
         {storm_lines:?}"
    );
    assert!(total as usize >= stops / 2, "only {total} holds for {stops} stops of the controller");
    assert!(!storm_lines.is_empty(), "no aggregated line for {total} holds:\n{storm}");
    assert!(reported >= total / 2, "the storm lines account for {reported} of {total} holds");
    // A line a second at most per kind, not one per hold: 3 s of storm and its end.
    assert!(hold_lines <= 6 && resume_lines <= 6 && storm_lines.len() <= 6, "{storm}");
    let control = std::fs::read_to_string(&control_log).unwrap();
    assert!(!control.contains('\u{1b}'), "{control}");
}

/// `veer up fig4a-ex` for `duration_s` of simulated time with `extra` flags, its output
/// (stdout and stderr) in `dir/name`; the log, once it succeeded.
fn up_to_log(dir: &std::path::Path, name: &str, duration_s: &str, extra: &[&str]) -> String {
    let port = free_port();
    let log = dir.join(name);
    let f = std::fs::File::create(&log).unwrap();
    let st = common::veer()
        .args(["up", "fig4a-ex", "--duration-s", duration_s, "--listen", &format!("tcp/127.0.0.1:{port}")])
        .args(["--cell", &format!("u{port}")])
        .args(extra)
        .stdout(f.try_clone().unwrap())
        .stderr(f)
        .status()
        .unwrap();
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(st.success(), "{text}");
    text
}

#[test]
fn veer_up_does_not_call_perception_stale_at_start_up() {
    let _machine = shared();
    // The simulator starts once the others are up; its first states still reach the
    // controller before perception's first answer, which used to be reported as stale
    // perception (and fresh again 2 ms later).
    let dir = common::tmp("console", "up");
    let text = up_to_log(&dir, "up.log", "1.5", &[]);
    assert!(!text.contains('\u{1b}'), "ANSI escapes in a redirected log:\n{text}");
    assert!(text.contains("controller running"), "{text}");
    assert!(!text.contains("perception is stale"), "stale at start-up:\n{text}");
    // Redirected: no status lines, but the summary at the end.
    assert!(!text.contains("/400 Hz"), "status lines in a redirected log:\n{text}");
    assert!(summary_of_one_arm(&text) >= 590, "{text}");
}

/// The steps of the summary's arm line (`<arm>: N steps, …`), checked for its parts.
fn summary_of_one_arm(text: &str) -> u64 {
    let head = text.lines().find(|l| l.contains("summary: ")).unwrap_or_else(|| panic!("no summary:\n{text}"));
    assert!(head.contains("s simulated in") && head.contains("late periods"), "{head}");
    let arm = text.lines().find(|l| l.contains(" steps, ")).unwrap_or_else(|| panic!("no arm line:\n{text}"));
    for part in ["watchdog holds", "states answered", "lost", "bad messages dropped", "closest"] {
        assert!(arm.contains(part), "`{part}` missing: {arm}");
    }
    let steps = arm.split(" steps, ").next().and_then(|s| s.rsplit(' ').next()).and_then(|n| n.parse().ok());
    steps.unwrap_or_else(|| panic!("no step count: {arm}"))
}

#[test]
fn a_terminal_shows_a_status_line_per_arm_and_the_summary() {
    let _machine = shared();
    // `script` gives the command a pseudo-terminal (made 200 columns wide: the lines are cut
    // to the terminal's width) and keeps what it drew.
    let dir = common::tmp("console", "tty");
    let port = free_port();
    let typescript = dir.join("typescript");
    let cmd = format!(
        "stty cols 200 rows 40; {} up fig4a-ex --duration-s 2 --listen tcp/127.0.0.1:{port} --cell t{port}",
        env!("CARGO_BIN_EXE_veer")
    );
    let st = Command::new("script")
        .args(["-qfec", &cmd])
        .arg(&typescript)
        .env("RUST_LOG", "info,zenoh=warn")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .status()
        .expect("`script` (util-linux) runs the command on a pseudo-terminal");
    let raw = std::fs::read_to_string(&typescript).unwrap();
    assert!(st.success(), "{raw}");
    // Redrawn every 0.25 s for 2 s: several frames of the arm's line (the first may be
    // empty of controller figures).
    let frames: Vec<&str> = raw.split(['\r', '\n']).filter(|l| l.contains("/400 Hz")).collect();
    assert!(frames.len() >= 4, "{} status frames:\n{raw}", frames.len());
    let full =
        frames.iter().filter(|l| l.contains(" EX ") && l.contains("perception ok") && l.contains("holds ")).count();
    assert!(full >= 3, "frames lack the method, perception or holds:\n{frames:#?}");
    // Logs still come, coloured (a terminal), and the summary after the lines are cleared.
    assert!(raw.contains("controller running") && raw.contains('\u{1b}'), "{raw}");
    assert!(summary_of_one_arm(&raw) >= 790, "{raw}");
}

#[test]
fn json_logs_are_one_object_per_line_and_quiet_keeps_only_warnings() {
    let _machine = shared();
    let dir = common::tmp("console", "json");
    let run = |extra: &[&str], name: &str| up_to_log(&dir, name, "0.5", extra);
    let json = run(&["--log-format", "json"], "json.log");
    let mut messages = Vec::new();
    for line in json.lines().filter(|l| !l.trim().is_empty()) {
        let v: serde_json::Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON ({e}): {line}"));
        assert!(v["level"].is_string() && v["timestamp"].is_string(), "{line}");
        messages.push(v["fields"]["message"].as_str().unwrap_or_default().to_string());
    }
    assert!(messages.iter().any(|m| m == "controller running"), "{json}");
    assert!(messages.iter().any(|m| m.starts_with("summary: ")), "no summary event:\n{json}");
    let quiet = run(&["--quiet"], "quiet.log");
    assert!(!quiet.contains(" INFO "), "info lines with --quiet:\n{quiet}");
    assert!(!quiet.contains("controller running"), "{quiet}");
}
