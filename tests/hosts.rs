//! The cell across hosts: a router host and three service hosts on a private LAN of network
//! namespaces (`common::netns`; root only, as CI runs), each service a separate process on
//! its own host, all in Zenoh client mode through the router — the deployment of a lab cell
//! (the robot's interface on one machine, the controller on another, perception and the
//! viewer on a third). Lockstep there equals the in-process run; real time answers the
//! periods; faults — a cut link, a controller, perception or router killed (-9) and
//! restarted — hold the arm or stop the task as ARCHITECTURE.md's safety rules say, and
//! the loop resumes by itself.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

mod common;

use common::netns::{Lan, ready};

/// One cell at a time: three real-time cells on two cores would measure each other.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The cell's LAN — hosts router, robot, control, percept — with `veer router` running on
/// its router host; the router's endpoint.
fn cell_lan(dir: &std::path::Path) -> (Lan, String) {
    let mut lan = Lan::new(&["router", "robot", "control", "percept"]);
    let router = format!("tcp/{}:7447", lan.host("router").ip);
    lan.spawn("router", &["router", "--listen", "tcp/0.0.0.0:7447"], &dir.join("router.log"));
    (lan, router)
}

/// The controller (host control) and perception (host percept) of scenario `name` in real
/// time, clients of `router`, waited for from the robot host; their process indices.
fn start_services(lan: &mut Lan, router: &str, name: &str, dir: &std::path::Path) -> (usize, usize) {
    let c = lan.spawn("control", &strs(&client_of(router, &["control", "--scenario", name])), &dir.join("control.log"));
    let p =
        lan.spawn("percept", &strs(&client_of(router, &["perceive", "--scenario", name])), &dir.join("perceive.log"));
    let wait = client_of(router, &["status", "--wait", "control,perceive"]);
    let st = lan.run("robot", &strs(&wait), &dir.join("status.log"));
    assert!(st.success(), "{}", std::fs::read_to_string(dir.join("status.log")).unwrap());
    (c, p)
}

/// `args` with the flags of a client of `router`.
fn client_of(router: &str, args: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    v.extend(["--mode", "client", "--connect", router].map(String::from));
    v
}

/// The words of `args` as the `&str`s a command takes.
fn strs(args: &[String]) -> Vec<&str> {
    args.iter().map(String::as_str).collect()
}

fn metrics(path: &std::path::Path) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    v.as_object_mut().unwrap().remove("step_time_us");
    v
}

#[test]
fn lockstep_across_hosts_gives_the_in_process_metrics() {
    let _serial = one_at_a_time();
    if !ready() {
        return;
    }
    let dir = common::tmp("hosts", "lockstep");
    let name = "fig10-tf";
    let (mut lan, router) = cell_lan(&dir);
    let client = |args: &[&str]| client_of(&router, args);
    lan.spawn("control", &strs(&client(&["control", "--scenario", name, "--lockstep"])), &dir.join("control.log"));
    lan.spawn("percept", &strs(&client(&["perceive", "--scenario", name, "--lockstep"])), &dir.join("perceive.log"));
    let rrd = dir.join("view.rrd");
    let args = client(&["view", "--scenario", name, "--save", rrd.to_str().unwrap()]);
    let view = lan.spawn("percept", &strs(&args), &dir.join("view.log"));
    let out = dir.join("bus");
    let args = client(&["sim", "--scenario", name, "--lockstep", "--out", out.to_str().unwrap()]);
    let st = lan.run("robot", &strs(&args), &dir.join("sim.log"));
    assert!(st.success(), "the simulator failed: {}", std::fs::read_to_string(dir.join("sim.log")).unwrap());
    let across = metrics(&out.join("metrics.json"));
    let st = common::veer()
        .args(["scenario", "run", name, "--no-plots", "--out"])
        .arg(dir.join("inproc"))
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    let inproc = metrics(&dir.join("inproc/metrics.json"));
    assert_eq!(across, inproc, "lockstep across hosts differs from the in-process run");
    // The viewer on the perception host saw the run.
    std::thread::sleep(std::time::Duration::from_millis(500));
    common::interrupt(lan.proc(view), std::time::Duration::from_secs(10));
    let size = std::fs::metadata(&rrd).map(|m| m.len()).unwrap_or(0);
    assert!(size > 10_000, "the viewer's recording has {size} bytes");
}

/// `p50 µs, p99 µs, samples` of the loop line of `veer bench loop`'s report.
fn loop_line(report: &str) -> (f64, f64, usize) {
    let line = report.lines().find(|l| l.starts_with("loop: state published")).unwrap_or_else(|| panic!("{report}"));
    let f: Vec<&str> = line.split_whitespace().collect();
    let n = f.len();
    (f[n - 4].parse().unwrap(), f[n - 3].parse().unwrap(), f[n - 1].parse().unwrap())
}

#[test]
fn real_time_across_hosts_answers_the_periods_and_reports_the_loop() {
    let _serial = one_at_a_time();
    if !ready() {
        return;
    }
    let dir = common::tmp("hosts", "realtime");
    let name = "fig4a-ex";
    let (mut lan, router) = cell_lan(&dir);
    let client = |args: &[&str]| client_of(&router, args);
    lan.spawn("control", &strs(&client(&["bench", "echo"])), &dir.join("echo.log"));
    start_services(&mut lan, &router, name, &dir);
    // The simulator in real time on its host: the controller on another answers ≥ 95 % of
    // the periods from its first command on.
    let out = dir.join("sim");
    let args = client(&["sim", "--scenario", name, "--duration-s", "3", "--out", out.to_str().unwrap()]);
    let st = lan.run("robot", &strs(&args), &dir.join("sim.log"));
    let log = common::plain(&dir.join("sim.log"));
    assert!(st.success(), "{log}");
    let answered =
        log.split("answered=").nth(1).and_then(|r| r.split_whitespace().next()).unwrap_or_else(|| panic!("{log}"));
    let (n, of) = answered.split_once('/').unwrap();
    let (n, of): (u64, u64) = (n.parse().unwrap(), of.parse().unwrap());
    assert!(of > 1000 && n as f64 >= 0.95 * of as f64, "answered {n} of {of} periods: {log}");
    // The loop's latency across hosts, beside the same loop on loopback.
    let bench = |args: &[&str]| -> (f64, f64, usize) {
        let out = if args.is_empty() {
            common::veer().args(["bench", "loop", "--rate-hz", "500", "--duration-s", "3"]).output().unwrap()
        } else {
            lan.command("robot", env!("CARGO_BIN_EXE_veer")).args(args).output().unwrap()
        };
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
        loop_line(&text)
    };
    let across = bench(&strs(&client(&["bench", "loop", "--rate-hz", "500", "--duration-s", "3"])));
    let local = bench(&[]);
    eprintln!(
        "loop state → command, 500 Hz, 3 s: across hosts p50 {:.0} µs, p99 {:.0} µs; loopback p50 {:.0} µs, p99 {:.0} µs",
        across.0, across.1, local.0, local.1
    );
    for (what, (_, _, samples)) in [("across hosts", across), ("on loopback", local)] {
        assert!(samples >= 1425, "{what}: {samples} of 1500 periods answered within 50 ms");
    }
}

/// Wait (30 s at most) for process `index` of the LAN to end; its status.
fn wait_end(lan: &mut Lan, index: usize) -> std::process::ExitStatus {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    loop {
        if let Some(st) = lan.proc(index).0.try_wait().unwrap() {
            return st;
        }
        assert!(std::time::Instant::now() < deadline, "process {index} did not end within 30 s");
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
}

/// Lines of `log` containing `what`.
fn count(log: &str, what: &str) -> usize {
    log.lines().filter(|l| l.contains(what)).count()
}

#[test]
fn a_cut_link_and_a_killed_controller_hold_the_arm_and_the_loop_resumes() {
    let _serial = one_at_a_time();
    if !ready() {
        return;
    }
    let dir = common::tmp("hosts", "faults");
    let name = "fig4a-ex";
    let (mut lan, router) = cell_lan(&dir);
    let client = |args: &[&str]| client_of(&router, args);
    let control = client(&["control", "--scenario", name]);
    let (mut ctl, _) = start_services(&mut lan, &router, name, &dir);
    let out = dir.join("sim");
    let sim = lan.spawn(
        "robot",
        &strs(&client(&["sim", "--scenario", name, "--duration-s", "8", "--out", out.to_str().unwrap()])),
        &dir.join("sim.log"),
    );
    let dev = lan.host("control").dev.clone();
    let link = |state: &str| {
        let st = std::process::Command::new("ip")
            .args(["-n", &lan.host("control").ns, "link", "set", &dev, state])
            .status()
            .unwrap();
        assert!(st.success(), "ip link set {dev} {state}");
    };
    // At about 2 s: the controller's link is cut for 1 s (shorter than the Zenoh lease).
    std::thread::sleep(std::time::Duration::from_secs(2));
    link("down");
    std::thread::sleep(std::time::Duration::from_secs(1));
    link("up");
    // At about 4.5 s: the controller is killed (-9), and restarted half a second later.
    std::thread::sleep(std::time::Duration::from_millis(1500));
    lan.proc(ctl).0.kill().unwrap();
    let _ = lan.proc(ctl).0.wait();
    std::thread::sleep(std::time::Duration::from_millis(500));
    ctl = lan.spawn("control", &strs(&control), &dir.join("control2.log"));
    // The simulator survives to its end.
    let status = wait_end(&mut lan, sim);
    let log = common::plain(&dir.join("sim.log"));
    assert!(status.success(), "{log}");
    // Held for the cut and for the dead controller, resumed after each; the restarted
    // controller's commands were taken.
    let holds = times(&log, "holding the arm");
    assert!(holds.iter().any(|&t| (1.5..3.5).contains(&t)), "no hold during the cut: {holds:?}\n{log}");
    assert!(holds.iter().any(|&t| (3.5..6.5).contains(&t)), "no hold for the killed controller: {holds:?}\n{log}");
    assert!(count(&log, "commands back: resuming") >= count(&log, "holding the arm"), "{log}");
    // The restarted controller (about 0.5 s after the kill) answers within 1 s of its start.
    let resumed = times(&log, "commands back: resuming");
    let killed_at = holds.iter().copied().find(|&t| (3.5..6.5).contains(&t)).unwrap();
    assert!(
        resumed.iter().any(|&t| t > killed_at && t < killed_at + 1.6),
        "resumed at {resumed:?} after the kill at {killed_at}"
    );
    let control2 = common::plain(&dir.join("control2.log"));
    assert!(control2.contains("connected to the router"), "{control2}");
    let answered = log.split("answered=").nth(1).and_then(|r| r.split_whitespace().next()).unwrap();
    let (n, of) = answered.split_once('/').unwrap();
    let (n, of): (f64, f64) = (n.parse().unwrap(), of.parse().unwrap());
    // 8 s at 400 Hz less the cut (1 s) and the dead time (~0.5 s + the restart).
    eprintln!(
        "faults: {answered} periods answered, holds at {holds:?} s, stale commands dropped: {}",
        log.split("stale_commands=").nth(1).and_then(|r| r.split_whitespace().next()).unwrap_or("?")
    );
    assert!(n / of > 0.6, "the loop did not resume: {answered}");
    let _ = ctl;
}

/// Times (`t_s=`) of the simulator log lines containing `what`.
fn times(log: &str, what: &str) -> Vec<f64> {
    log.lines()
        .filter(|l| l.contains(what))
        .filter_map(|l| l.split("t_s=").nth(1).and_then(|t| t.split_whitespace().next()).and_then(|t| t.parse().ok()))
        .collect()
}

#[test]
fn killed_perception_and_router_come_back_and_the_loop_resumes() {
    let _serial = one_at_a_time();
    if !ready() {
        return;
    }
    let dir = common::tmp("hosts", "kills");
    let name = "fig4a-ex";
    let (mut lan, router) = cell_lan(&dir);
    let client = |args: &[&str]| client_of(&router, args);
    let perceive = client(&["perceive", "--scenario", name]);
    let (_, p) = start_services(&mut lan, &router, name, &dir);
    let out = dir.join("sim");
    let args = client(&["sim", "--scenario", name, "--duration-s", "8", "--out", out.to_str().unwrap()]);
    let sim = lan.spawn("robot", &strs(&args), &dir.join("sim.log"));
    let sleep = |ms| std::thread::sleep(std::time::Duration::from_millis(ms));
    // At about 2 s perception is killed (-9), restarted half a second later.
    sleep(2000);
    lan.proc(p).0.kill().unwrap();
    let _ = lan.proc(p).0.wait();
    sleep(500);
    lan.spawn("percept", &strs(&perceive), &dir.join("perceive2.log"));
    // At about 5 s the router (the LAN's first process) is killed (-9), restarted half a
    // second later.
    sleep(2500);
    lan.proc(0).0.kill().unwrap();
    let _ = lan.proc(0).0.wait();
    sleep(500);
    lan.spawn("router", &["router", "--listen", "tcp/0.0.0.0:7447"], &dir.join("router2.log"));
    let status = wait_end(&mut lan, sim);
    let log = common::plain(&dir.join("sim.log"));
    assert!(status.success(), "the simulator did not survive: {log}");
    // Perception gone: the controller stops the task (stale perception) and resumes it when
    // perception is back; the arm is not held for it (commands go on).
    let control = common::plain(&dir.join("control.log"));
    assert!(control.contains("perception is stale: task stopped"), "{control}");
    assert!(control.contains("perception fresh again: task resumed"), "{control}");
    // Router gone: every link is; the arm is held, and the loop resumes once the router is
    // back (the clients retry at most every second).
    let holds = times(&log, "holding the arm");
    let resumed = times(&log, "commands back: resuming");
    let router_hold = holds.iter().copied().find(|&t| (4.0..6.5).contains(&t));
    let router_hold = router_hold.unwrap_or_else(|| panic!("no hold when the router died: {holds:?}\n{log}"));
    let back = resumed.iter().copied().find(|&t| t > router_hold);
    let back = back.unwrap_or_else(|| panic!("the loop did not resume after the router: {resumed:?}\n{log}"));
    eprintln!(
        "kills: router gone at {router_hold:.2} s, loop back at {back:.2} s (router restarted 0.5 s after the kill)"
    );
    assert!(back - router_hold < 2.5, "resumed {:.2} s after the router died", back - router_hold);
}
