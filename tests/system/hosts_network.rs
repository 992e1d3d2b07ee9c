//! The cell across hosts (`common::netns`, root only, as CI runs) on a network that
//! misbehaves: 5 % of the controller's packets lost (nftables `numgen random`), its link cut
//! for longer than the Zenoh lease, and a slow link (5 and 20 ms one-way, `veer relay`).
//! What each fault must do to the robot is asserted: the arm is held while commands are
//! missing or late, no late command is applied, liveliness shows a lost service within 2 s,
//! and the loop comes back by itself.

use crate::common;
use crate::common::alone;
use std::time::Duration;

use crate::common::cell::{
    answered, bench_loop, client_of, field, first_after, hold_wall_starts, now_day_s, start_services, strs, times,
    wall_times, watched,
};
use crate::common::netns::{Lan, ready};

const SCENARIO: &str = "fig4a-ex";

/// The cell's LAN (plain TCP router); the router's endpoint.
fn cell_lan(dir: &std::path::Path) -> (Lan, String) {
    let (lan, ip) = common::cell::lan(dir, &["--listen", "tcp/0.0.0.0:7447"]);
    (lan, format!("tcp/{ip}:7447"))
}

/// `nft` with `script` on host `host`.
fn nft(lan: &Lan, host: &str, script: &str) -> String {
    use std::io::Write;
    let mut child = lan
        .command(host, "nft")
        .args(["-f", "-"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("nft (Debian: apt-get install nftables; .ci/run installs it)");
    child.stdin.take().unwrap().write_all(script.as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "nft: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).to_string()
}

#[test]
fn five_percent_loss_on_the_controllers_link_holds_the_arm_at_times_and_the_loop_goes_on() {
    let _machine = alone();
    if !ready() {
        return;
    }
    let dir = common::tmp("hosts_network", "loss");
    let (mut lan, router) = cell_lan(&dir);
    start_services(&mut lan, &router, &router, SCENARIO, &dir);
    // 5 % of the packets in and out of the controller's host dropped, counted.
    nft(
        &lan,
        "control",
        "table inet veerloss {\n chain in { type filter hook input priority 0; policy accept; numgen random mod 100 < 5 counter drop; }\n \
         chain out { type filter hook output priority 0; policy accept; numgen random mod 100 < 5 counter drop; }\n}\n",
    );
    let args = client_of(&router, &["sim", "--scenario", SCENARIO, "--duration-s", "6"]);
    let st = lan.run("robot", &strs(&args), &dir.join("sim.log"));
    let log = common::plain(&dir.join("sim.log"));
    assert!(st.success(), "the simulator did not survive the loss: {log}");
    let rules = nft(&lan, "control", "list table inet veerloss\n");
    let dropped: u64 = rules
        .split("packets ")
        .skip(1)
        .filter_map(|r| r.split_whitespace().next().and_then(|n| n.parse::<u64>().ok()))
        .sum();
    assert!(dropped > 50, "the loss rule dropped only {dropped} packets: {rules}");
    let (n, of) = answered(&log);
    let holds = field(&log, "watchdog_holds");
    let stale = field(&log, "stale_commands");
    eprintln!(
        "5 % loss: {dropped} packets dropped, {n}/{of} periods answered ({:.1} %), {holds} watchdog holds, {stale} late commands dropped",
        100.0 * n as f64 / of as f64
    );
    // The loop goes on (TCP resends what was lost), the arm held while a resend is awaited.
    // The share answered is random (which packets are lost, TCP's retransmission timers):
    // 62–65 % alone, 49 % once with the whole test suite loading the machine; a third is the
    // bar for "goes on".
    assert!(of > 2000 && n as f64 >= of as f64 / 3.0, "answered {n} of {of}: {log}");
    // Every hold is in the total; the log reports a storm's holds as one line per second.
    let lines = times(&log, "holding the arm").len() + times(&log, "watchdog held").len();
    assert!(holds >= 1 && holds as usize >= times(&log, "holding the arm").len() && lines >= 1, "holds {holds}: {log}");
}

#[test]
fn a_cut_longer_than_the_lease_holds_the_arm_shows_in_liveliness_and_the_loop_comes_back() {
    let _machine = alone();
    if !ready() {
        return;
    }
    let dir = common::tmp("hosts_network", "long_cut");
    let (mut lan, router) = cell_lan(&dir);
    start_services(&mut lan, &router, &router, SCENARIO, &dir);
    let watch = client_of(&router, &["status", "--watch-s", "30"]);
    lan.spawn("percept", &strs(&watch), &dir.join("watch.log"));
    let args = client_of(&router, &["sim", "--scenario", SCENARIO, "--duration-s", "22"]);
    let sim = lan.spawn("robot", &strs(&args), &dir.join("sim.log"));
    let link = |state: &str| {
        let h = lan.host("control");
        let st = std::process::Command::new("ip").args(["-n", &h.ns, "link", "set", &h.dev, state]).status().unwrap();
        assert!(st.success(), "ip link set {} {state}", h.dev);
    };
    // At about 3 s the controller's link is cut for 15 s (ten times the lease, 1.5 s).
    std::thread::sleep(Duration::from_secs(3));
    let cut_at = now_day_s();
    link("down");
    std::thread::sleep(Duration::from_secs(15));
    let up_at = now_day_s();
    link("up");
    let st = common::cell::wait_end(&mut lan, sim, Duration::from_secs(40));
    let log = common::plain(&dir.join("sim.log"));
    assert!(st.success(), "the simulator did not survive the cut: {log}");
    // Held within 3 periods (7.5 ms at 400 Hz) of the last command before the cut: the log
    // line is stamped by the simulator's host clock, the cut by this one (the same clock). A
    // stall just before the cut opens a storm window: the cut's hold is then reported once it
    // has lasted 0.1 s, with how long (`held_s`).
    let held = first_after(&hold_wall_starts(&log), cut_at);
    let held = held.unwrap_or_else(|| panic!("no hold after the cut: {log}"));
    // Liveliness showed the loss within 2 s (the lease), and the controller back.
    let watch = common::plain(&dir.join("watch.log"));
    let gone = first_after(&watched(&watch, "gone", "control"), cut_at);
    let gone = gone.unwrap_or_else(|| panic!("the cut never showed in liveliness: {watch}"));
    let alive = first_after(&watched(&watch, "alive", "control"), up_at);
    let alive = alive.unwrap_or_else(|| panic!("the controller never came back in liveliness: {watch}"));
    // The loop came back by itself: the session was closed at the lease, so nothing queued
    // during the cut is delivered; the clients reconnect within a second of the link.
    let resumed = first_after(&wall_times(&log, "commands back: resuming"), up_at);
    let resumed = resumed.unwrap_or_else(|| panic!("the loop did not come back: {log}"));
    let (n, of) = answered(&log);
    eprintln!(
        "15 s cut: held {:.0} ms after the cut, gone in liveliness after {gone:.2} s, back {alive:.2} s and the loop \
         {resumed:.2} s after the link; {n}/{of} periods answered, {} late commands dropped",
        held * 1e3,
        field(&log, "stale_commands")
    );
    assert!(held < 0.1, "held {held:.3} s after the cut");
    assert!(gone <= 2.0, "the lost controller showed after {gone:.2} s (lease 1.5 s)");
    assert!(resumed < 3.0 && alive < 3.0, "back after {alive:.2} s (liveliness) and {resumed:.2} s (loop)");
    // Held for the whole cut: one hold, no resume inside it.
    let inside = wall_times(&log, "commands back: resuming").iter().filter(|&&t| t > cut_at && t < up_at).count();
    assert_eq!(inside, 0, "commands were applied during the cut: {log}");
}

#[test]
fn a_slow_link_holds_the_arm_unless_the_command_age_allows_it_and_reports_the_latency() {
    let _machine = alone();
    if !ready() {
        return;
    }
    for delay_ms in [5u32, 20] {
        let dir = common::tmp("hosts_network", &format!("delay{delay_ms}"));
        let (mut lan, router) = cell_lan(&dir);
        // The relay on the router's host: the controller (and the echo of the loop
        // benchmark) reach the router through it, `delay_ms` each way.
        let d = delay_ms.to_string();
        let relay = ["relay", "--listen", "0.0.0.0:7448", "--to", "127.0.0.1:7447", "--delay-ms", &d];
        lan.spawn("router", &relay, &dir.join("relay.log"));
        let slow = router.replace(":7447", ":7448");
        start_services(&mut lan, &router, &slow, SCENARIO, &dir);
        lan.spawn("control", &strs(&client_of(&slow, &["bench", "echo"])), &dir.join("echo.log"));
        // The latency: a round trip is two delays more. (The bench waits for each answer, so
        // a period takes a round trip or two whatever the rate; 100 Hz keeps the run short.)
        let secs = if delay_ms < 10 { "1" } else { "0.5" };
        let (p50, p99, samples) =
            bench_loop(&lan, "robot", &strs(&client_of(&router, &["--rate-hz", "100", "--duration-s", secs])));
        eprintln!(
            "{delay_ms} ms each way: loop state → command p50 {:.2} ms, p99 {:.2} ms ({samples} samples)",
            p50 / 1e3,
            p99 / 1e3
        );
        assert!(p50 >= 2e3 * f64::from(delay_ms), "p50 {p50} µs is less than the added round trip");
        assert!(samples >= 45, "{samples} samples");
        // At 400 Hz the default age (3 periods, 7.5 ms) is less than the round trip: every
        // command arrives late, is dropped, and the arm stays held. Almost none applied: after
        // a stall the simulator slips its schedule (fewer periods than wall time pass), so a
        // command may arrive within the age now and then — at 5 ms the round trip (10 ms) is
        // only a period above the age, and a loaded CI machine slipped 27 periods and applied
        // 17 of 901 once (1 of 1200 another time). 5 % is the bound; the dropped count and the
        // holds below say the watchdog did its work.
        let run = |extra: &[&str], log: &str| -> String {
            let mut a = vec!["sim", "--scenario", SCENARIO, "--duration-s", "3"];
            a.extend_from_slice(extra);
            let st = lan.run("robot", &strs(&client_of(&router, &a)), &dir.join(log));
            let text = common::plain(&dir.join(log));
            assert!(st.success(), "{text}");
            text
        };
        let log = run(&[], "sim-default.log");
        let (n, of) = answered(&log);
        let stale = field(&log, "stale_commands");
        assert!(n * 20 <= of, "{delay_ms} ms: {n} of {of} late commands applied: {log}");
        assert!(stale > 500, "{delay_ms} ms: only {stale} late commands seen: {log}");
        assert!(field(&log, "watchdog_holds") >= 1, "{log}");
        // With an age above the round trip the loop runs (a command answers the state of a
        // few periods before): no command is too old, and most periods are answered. The
        // rest are periods that the relay (a user-space process sharing two cores with the
        // cell and its namespaces) passed no command in and the next two in one, and a few
        // holds: 1090/1196 and 858/1196 (9 holds, the simulator itself 48 periods late) at
        // 5 ms, 985/1183 (14 holds) at 20 ms in three runs — so the bound is half, against
        // the ≤ 5 % of the default age above.
        let age = (2.0 * f64::from(delay_ms) / 2.5).ceil() as u32 + 4;
        let a = age.to_string();
        let log = run(&["--max-command-age-periods", &a], "sim-age.log");
        let (n2, of2) = answered(&log);
        let stale2 = field(&log, "stale_commands");
        eprintln!(
            "{delay_ms} ms each way: default command age {n}/{of} answered, {stale} late commands dropped; \
             with --max-command-age-periods {age}: {n2}/{of2}, {stale2} late, {} holds",
            field(&log, "watchdog_holds")
        );
        assert!(stale2 * 100 <= of2, "{delay_ms} ms, age {age}: {stale2} commands too old: {log}");
        assert!(of2 > 800 && n2 * 2 >= of2, "{delay_ms} ms, age {age}: answered {n2} of {of2}: {log}");
    }
}
