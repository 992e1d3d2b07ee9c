//! The cell across hosts: a router host and three service hosts on a private LAN of network
//! namespaces (`common::netns`; root only, as CI runs), each service a separate process on
//! its own host, all in Zenoh client mode through the router — the deployment of a lab cell
//! (the robot's interface on one machine, the controller on another, perception and the
//! viewer on a third). Lockstep there equals the in-process run; real time answers the
//! periods; faults — a cut link, a controller, perception or router killed (-9) and
//! restarted — hold the arm or stop the task as ARCHITECTURE.md's safety rules say, and
//! the loop resumes by itself.

use crate::common;
use crate::common::alone;
use crate::common::cell::{
    answered, bench_loop, client_of, first_after, hold_times, now_day_s, resume_times, run_ok, start_services, strs,
    wait_end, watched,
};
use crate::common::netns::{Lan, ready};

/// The cell's LAN with `veer router` on plain TCP; the router's endpoint.
fn cell_lan(dir: &std::path::Path) -> (Lan, String) {
    let (lan, ip) = common::cell::lan(dir, &["--listen", "tcp/0.0.0.0:7447"]);
    (lan, format!("tcp/{ip}:7447"))
}

fn metrics(path: &std::path::Path) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    v.as_object_mut().unwrap().remove("step_time_us");
    v
}

#[test]
fn lockstep_across_hosts_gives_the_in_process_metrics() {
    let _machine = alone();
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

#[test]
fn real_time_across_hosts_answers_the_periods_and_reports_the_loop() {
    let _machine = alone();
    if !ready() {
        return;
    }
    let dir = common::tmp("hosts", "realtime");
    let name = "fig4a-ex";
    let (mut lan, router) = cell_lan(&dir);
    let client = |args: &[&str]| client_of(&router, args);
    lan.spawn("control", &strs(&client(&["bench", "echo"])), &dir.join("echo.log"));
    start_services(&mut lan, &router, &router, name, &dir);
    // The simulator in real time on its host: the controller on another answers ≥ 95 % of
    // the periods from its first command on. These machines are virtual, and their host
    // takes CPU time from them at times (steal, in /proc/stat: a quarter of the busy time
    // has been measured during this test), which stalls every process of the cell at once;
    // a run that misses the mark is tried again, four runs at most, each reported with the
    // steal during it. A run during which the host took ≥ 8 % of the CPU time is held to
    // 80 % instead: CI's machine, taking 10–13 % through a whole run, answered 83–88 % of
    // the periods in three runs where this one, taking 3 %, answered 97 % (BENCHMARKS.md,
    // "Across hosts"); a controller that answered no period, or a loop twice as slow, still
    // fails either bar.
    let mut runs = Vec::new();
    for run in 1..=4 {
        let out = dir.join(format!("sim{run}"));
        let log_path = dir.join(format!("sim{run}.log"));
        let args = client(&["sim", "--scenario", name, "--duration-s", "3", "--out", out.to_str().unwrap()]);
        let stolen = common::Steal::start();
        let st = lan.run("robot", &strs(&args), &log_path);
        let stolen = stolen.share();
        let log = common::plain(&log_path);
        assert!(st.success(), "{log}");
        let (n, of) = answered(&log);
        assert!(of > 1000, "{of} periods: {log}");
        let bar = if stolen < 0.08 { 0.95 } else { 0.80 };
        runs.push(format!(
            "run {run}: answered {n} of {of} periods ({:.1} %), the host took {:.0} % of the CPU time: bar {:.0} %",
            100.0 * n as f64 / of as f64,
            100.0 * stolen,
            100.0 * bar
        ));
        eprintln!("{}", runs.last().unwrap());
        if n as f64 >= bar * of as f64 {
            break;
        }
        assert!(run < 4, "fewer periods answered than the bar in four runs: {runs:?}; the last one's log: {log}");
    }
    // The loop's latency across hosts, beside the same loop on loopback.
    let across = bench_loop(&lan, "robot", &strs(&client(&["--rate-hz", "500", "--duration-s", "3"])));
    let out = common::veer().args(["bench", "loop", "--rate-hz", "500", "--duration-s", "3"]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    let local = common::cell::loop_line(&text);
    eprintln!(
        "loop state → command, 500 Hz, 3 s: across hosts p50 {:.0} µs, p99 {:.0} µs; loopback p50 {:.0} µs, p99 {:.0} µs",
        across.0, across.1, local.0, local.1
    );
    for (what, (_, _, samples)) in [("across hosts", across), ("on loopback", local)] {
        assert!(samples >= 1425, "{what}: {samples} of 1500 periods answered within 50 ms");
    }
    // Across hosts the local path never applies (other network namespaces): the loop is
    // Zenoh's as before it. Beside it, alternately, a second cell on the same hosts whose
    // every process has it off (`--local-path off`, the loop as it was): the ratio is
    // BENCHMARKS.md's "not worse across hosts".
    let off = |args: &[&str]| client(&[args, &["--cell", "zen", "--local-path", "off"][..]].concat());
    lan.spawn("control", &strs(&off(&["bench", "echo"])), &dir.join("echo-zen.log"));
    lan.spawn("control", &strs(&off(&["control", "--scenario", name])), &dir.join("control-zen.log"));
    lan.spawn("percept", &strs(&off(&["perceive", "--scenario", name])), &dir.join("perceive-zen.log"));
    run_ok(&lan, "robot", &off(&["status", "--wait", "control,perceive"]), &dir.join("status-zen.log"));
    let mut pairs = Vec::new();
    for _ in 0..2 {
        let on = bench_loop(&lan, "robot", &strs(&client(&["--rate-hz", "500", "--duration-s", "3"])));
        let zen = bench_loop(&lan, "robot", &strs(&off(&["--rate-hz", "500", "--duration-s", "3"])));
        assert!(on.2 >= 1425 && zen.2 >= 1425, "{on:?} {zen:?}: of 1500 periods");
        pairs.push(format!(
            "p50 {:.0} / {:.0} µs = {:.2}, p99 {:.0} / {:.0} µs",
            on.0,
            zen.0,
            on.0 / zen.0,
            on.1,
            zen.1
        ));
    }
    eprintln!("across hosts, the local path on / off (every process): {pairs:?}");
}

#[test]
fn a_cut_link_and_a_killed_controller_hold_the_arm_and_the_loop_resumes() {
    let _machine = alone();
    if !ready() {
        return;
    }
    let dir = common::tmp("hosts", "faults");
    let name = "fig4a-ex";
    let (mut lan, router) = cell_lan(&dir);
    let client = |args: &[&str]| client_of(&router, args);
    let control = client(&["control", "--scenario", name]);
    let (mut ctl, _) = start_services(&mut lan, &router, &router, name, &dir);
    let out = dir.join("sim");
    let sim = lan.spawn(
        "robot",
        &strs(&client(&["sim", "--scenario", name, "--duration-s", "8", "--out", out.to_str().unwrap()])),
        &dir.join("sim.log"),
    );
    // Liveliness as a third host sees it.
    let watch = client(&["status", "--watch-s", "15"]);
    lan.spawn("percept", &strs(&watch), &dir.join("watch.log"));
    let dev = lan.host("control").dev.clone();
    let link = |state: &str| {
        let st = std::process::Command::new("ip")
            .args(["-n", &lan.host("control").ns, "link", "set", &dev, state])
            .status()
            .unwrap();
        assert!(st.success(), "ip link set {dev} {state}");
    };
    // At about 2 s: the controller's link is cut for 0.5 s (shorter than the Zenoh lease,
    // 1.5 s: the session survives and TCP delivers what waited, late).
    std::thread::sleep(std::time::Duration::from_secs(2));
    let cut_at = now_day_s();
    link("down");
    std::thread::sleep(std::time::Duration::from_millis(500));
    link("up");
    // At about 4.5 s: the controller is killed (-9), and restarted half a second later.
    std::thread::sleep(std::time::Duration::from_millis(2000));
    let killed_wall = now_day_s();
    lan.proc(ctl).kill();
    std::thread::sleep(std::time::Duration::from_millis(500));
    ctl = lan.spawn("control", &strs(&control), &dir.join("control2.log"));
    // The simulator survives to its end.
    let status = wait_end(&mut lan, sim, std::time::Duration::from_secs(30));
    let log = common::plain(&dir.join("sim.log"));
    assert!(status.success(), "{log}");
    // Held for the cut and for the dead controller, resumed after each; the restarted
    // controller's commands were taken.
    let holds = hold_times(&log);
    assert!(holds.iter().any(|&t| (1.5..3.5).contains(&t)), "no hold during the cut: {holds:?}\n{log}");
    assert!(holds.iter().any(|&t| (3.5..6.5).contains(&t)), "no hold for the killed controller: {holds:?}\n{log}");
    // Every hold is released: the arm moves again after the last one.
    let resumed = resume_times(&log);
    let last_hold = holds.last().copied().unwrap_or(0.0);
    assert!(resumed.iter().any(|&t| t > last_hold), "held at {last_hold} s to the end: {resumed:?}\n{log}");
    // The restarted controller (about 0.5 s after the kill) answers within 1 s of its start.
    let killed_at = holds.iter().copied().find(|&t| (3.5..6.5).contains(&t)).unwrap();
    assert!(
        resumed.iter().any(|&t| t > killed_at && t < killed_at + 1.6),
        "resumed at {resumed:?} after the kill at {killed_at}"
    );
    // Liveliness: the short cut kept the session (the controller never went), the kill
    // showed within 2 s, and the restarted controller came back.
    let watch = common::plain(&dir.join("watch.log"));
    let gone = watched(&watch, "gone", "control");
    assert!(
        first_after(&gone, cut_at).is_some_and(|d| d >= killed_wall - cut_at),
        "gone during the short cut: {watch}"
    );
    let shown = first_after(&gone, killed_wall).unwrap_or_else(|| panic!("the kill did not show: {watch}"));
    assert!(shown <= 2.0, "the killed controller showed as gone after {shown:.2} s");
    let back = first_after(&watched(&watch, "alive", "control"), killed_wall);
    assert!(back.is_some(), "the restarted controller did not show as alive: {watch}");
    eprintln!(
        "liveliness: the killed controller gone after {shown:.2} s, alive again {:.2} s after the kill",
        back.unwrap()
    );
    let control2 = common::plain(&dir.join("control2.log"));
    assert!(control2.contains("connected to the router"), "{control2}");
    let (n, of) = answered(&log);
    let (n, of) = (n as f64, of as f64);
    // 8 s at 400 Hz less the cut (1 s) and the dead time (~0.5 s + the restart).
    eprintln!(
        "faults: {n}/{of} periods answered, holds at {holds:?} s, stale commands dropped: {}",
        common::cell::field(&log, "stale_commands")
    );
    assert!(n / of > 0.6, "the loop did not resume: {n}/{of}");
    let _ = ctl;
}

#[test]
fn killed_perception_and_router_come_back_and_the_loop_resumes() {
    let _machine = alone();
    if !ready() {
        return;
    }
    let dir = common::tmp("hosts", "kills");
    let name = "fig4a-ex";
    let (mut lan, router) = cell_lan(&dir);
    let client = |args: &[&str]| client_of(&router, args);
    let perceive = client(&["perceive", "--scenario", name]);
    let (_, p) = start_services(&mut lan, &router, &router, name, &dir);
    let out = dir.join("sim");
    let args = client(&["sim", "--scenario", name, "--duration-s", "8", "--out", out.to_str().unwrap()]);
    let sim = lan.spawn("robot", &strs(&args), &dir.join("sim.log"));
    lan.spawn("control", &strs(&client(&["status", "--watch-s", "15"])), &dir.join("watch.log"));
    let sleep = |ms| std::thread::sleep(std::time::Duration::from_millis(ms));
    // At about 2 s perception is killed (-9), restarted half a second later.
    sleep(2000);
    let perception_killed = now_day_s();
    lan.proc(p).kill();
    sleep(500);
    lan.spawn("percept", &strs(&perceive), &dir.join("perceive2.log"));
    // At about 5 s the router (the LAN's first process) is killed (-9), restarted half a
    // second later.
    sleep(2500);
    let router_killed = now_day_s();
    lan.proc(0).kill();
    sleep(500);
    lan.spawn("router", &["router", "--listen", "tcp/0.0.0.0:7447"], &dir.join("router2.log"));
    let status = wait_end(&mut lan, sim, std::time::Duration::from_secs(30));
    let log = common::plain(&dir.join("sim.log"));
    assert!(status.success(), "the simulator did not survive: {log}");
    // Liveliness, as the controller's host sees it: perception gone within 2 s of its kill
    // and back; with the router gone every service is (the watcher's own link went too),
    // and all are back once it restarts.
    let watch = common::plain(&dir.join("watch.log"));
    let gone = first_after(&watched(&watch, "gone", "perceive"), perception_killed);
    assert!(gone.is_some_and(|d| d <= 2.0), "perception's kill showed after {gone:?} s: {watch}");
    let back = first_after(&watched(&watch, "alive", "perceive"), perception_killed);
    assert!(back.is_some_and(|d| d < router_killed - perception_killed), "perception not back: {watch}");
    let sim_gone = first_after(&watched(&watch, "gone", "sim"), router_killed);
    assert!(sim_gone.is_some_and(|d| d <= 2.0), "the router's kill showed after {sim_gone:?} s: {watch}");
    let sim_back = first_after(&watched(&watch, "alive", "sim"), router_killed);
    assert!(sim_back.is_some(), "the simulator never showed again after the router's restart: {watch}");
    eprintln!(
        "liveliness: perception gone {:.2} s after its kill, back {:.2} s after; with the router killed the \
         simulator gone after {:.2} s, back {:.2} s after the kill",
        gone.unwrap(),
        back.unwrap(),
        sim_gone.unwrap(),
        sim_back.unwrap()
    );
    // Perception gone: the controller stops the task (stale perception) and resumes it when
    // perception is back; the arm is not held for it (commands go on).
    let control = common::plain(&dir.join("control.log"));
    assert!(control.contains("perception is stale: task stopped"), "{control}");
    assert!(control.contains("perception fresh again: task resumed"), "{control}");
    // Router gone: every link is; the arm is held, and the loop resumes once the router is
    // back (the clients retry at most every second).
    let holds = hold_times(&log);
    let resumed = resume_times(&log);
    let router_hold = holds.iter().copied().find(|&t| (4.0..6.5).contains(&t));
    let router_hold = router_hold.unwrap_or_else(|| panic!("no hold when the router died: {holds:?}\n{log}"));
    let back = resumed.iter().copied().find(|&t| t > router_hold);
    let back = back.unwrap_or_else(|| panic!("the loop did not resume after the router: {resumed:?}\n{log}"));
    eprintln!(
        "kills: router gone at {router_hold:.2} s, loop back at {back:.2} s (router restarted 0.5 s after the kill)"
    );
    assert!(back - router_hold < 2.5, "resumed {:.2} s after the router died", back - router_hold);
}
