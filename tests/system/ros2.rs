//! `veer ros2` against a stand-in ros2_control arm (tools/clients/ros2_arm.py: PyPI
//! eclipse-zenoh + rosbags, written from rmw_zenoh's sources, not veer's): the goldens are
//! what rosbags makes; fig4a-ex and a dual-LWR cell run through the gateway, the controller
//! and perception keep the in-process run's minimum distance within 5 mm and never collide;
//! every command sample the arm got has rmw_zenoh's key, attachment and CDR; garbage CDR is
//! dropped and counted; killing the arm stops the task, restarting it resumes; ROS tools see
//! veer's node, endpoints, markers and commanded joint states (tools/clients/ros2_echo.py).

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::common::{self, Proc, free_port, plain, python, require, runtime, shared, spawn, spawn_logged};

/// Python with eclipse-zenoh, rosbags, xxhash and numpy (what the stand-in arm imports).
fn have_ros2_python() -> bool {
    let probe = match python().args(["-c", "import zenoh, rosbags, xxhash, numpy"]).output() {
        Ok(o) if o.status.success() => Ok(()),
        Ok(o) => Err(format!("python lacks a module: {}", String::from_utf8_lossy(&o.stderr).trim())),
        Err(e) => Err(format!("there is no python ({e})")),
    };
    require(
        "Python with eclipse-zenoh, rosbags, xxhash",
        probe,
        "pip install 'eclipse-zenoh==1.10.*' rosbags xxhash numpy",
    )
}

#[test]
fn the_goldens_are_what_rosbags_makes() {
    let _machine = shared();
    if !have_ros2_python() {
        return;
    }
    let repo = common::repo();
    let out = python()
        .arg(repo.join("tools/reference/ros2_goldens.py"))
        .arg("--check")
        .arg(repo.join("ros2/tests/goldens.json"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "ros2/tests/goldens.json is not what rosbags makes (regenerate with tools/reference/ros2_goldens.py):\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The scenario's arms: names, joint names, initial configurations.
fn arms_of(scenario: &str) -> Vec<(String, Vec<String>, Vec<f64>)> {
    let s = scenario::catalog::load(scenario).unwrap();
    let setup = scenario::build(&s).unwrap();
    setup
        .models
        .iter()
        .zip(&s.arms)
        .map(|(m, a)| (m.name.clone(), m.joint_names().map(str::to_string).collect(), a.q0_rad.clone()))
        .collect()
}

/// Start the stand-in arm: one controller per `(topic, joints, q0)`.
fn standin(
    port: u16,
    rate_hz: u32,
    controllers: &[(String, Vec<String>, Vec<f64>)],
    extra: &[&str],
    report: &Path,
    log: &Path,
) -> Proc {
    let mut cmd = python();
    cmd.arg(common::repo().join("tools/clients/ros2_arm.py"))
        .args(["--connect", &format!("tcp/127.0.0.1:{port}"), "--rate-hz", &rate_hz.to_string()])
        .arg("--report")
        .arg(report)
        .args(extra)
        .stdin(Stdio::null());
    for (topic, joints, q0) in controllers {
        let spec: Vec<String> = joints.iter().zip(q0).map(|(j, q)| format!("{j}:{q}")).collect();
        cmd.arg("--controller").arg(format!("{topic}={}", spec.join(",")));
    }
    spawn_logged(cmd, log)
}

fn wait_for(log: &Path, what: &str, within: Duration) {
    let deadline = Instant::now() + within;
    while !std::fs::read_to_string(log).unwrap_or_default().contains(what) {
        assert!(Instant::now() < deadline, "`{what}` not in {} within {within:?}:\n{}", log.display(), plain(log));
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// How far the arm's clock has gone by its report (0 before the first).
fn report_time_s(path: &Path) -> f64 {
    let Ok(text) = std::fs::read_to_string(path) else { return 0.0 };
    let Ok(r) = serde_json::from_str::<Value>(&text) else { return 0.0 };
    r["trace"].as_array().and_then(|t| t.last()).and_then(|row| row[0].as_f64()).unwrap_or(0.0)
}

/// Wait until the arm's report (written every 0.1 s) reaches `t_s` of its clock, at most 60 s.
fn wait_arm_time(report: &Path, t_s: f64, log: &Path) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while report_time_s(report) < t_s {
        assert!(Instant::now() < deadline, "the arm did not reach {t_s} s: {}", plain(log));
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn report(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Every sample the arm got was rmw_zenoh's, and commands came.
fn assert_clean(r: &Value, what: &str) {
    for (k, n) in r["bad"].as_object().unwrap() {
        assert_eq!(n.as_u64(), Some(0), "{what}: {n} samples with a bad {k}: {}", r["problems"]);
    }
    for (topic, n) in r["nonzero_commands"].as_object().unwrap() {
        assert!(n.as_u64().unwrap() > 0, "{what}: no command on {topic}: {r}");
    }
}

/// The true smallest link–obstacle and arm–arm distances of the configurations the arm
/// published (its trace: `[t, q of every arm…]`) within `duration_s`, by the same geometry as
/// the in-process metrics (sim's capsules, the scenario's obstacles at each time).
fn true_min(scenario: &str, traces: &[&Value], duration_s: f64) -> (f64, f64, usize) {
    use sim::distance::{Other, arm_arm_proximities, arm_obstacle_proximities};
    let s = scenario::catalog::load(scenario).unwrap();
    let mut world = scenario::build(&s).unwrap().world;
    let (mut obstacle, mut inter, mut n) = (f64::INFINITY, f64::INFINITY, 0);
    let mut prox = Vec::new();
    for trace in traces {
        for row in trace.as_array().unwrap() {
            let row: Vec<f64> = row.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            if row[0] > duration_s {
                continue;
            }
            world.t_s = row[0];
            world.sync_obstacles().unwrap();
            let mut at = 1;
            let arms: Vec<sim::world::WorldArm> = world
                .arms
                .iter()
                .map(|a| {
                    let dof = a.model.dof();
                    at += dof;
                    sim::world::WorldArm::new(a.model.clone(), &row[at - dof..at], a.mode)
                })
                .collect();
            for a in &arms {
                prox.clear();
                arm_obstacle_proximities(a.geometry(), world.obstacle_set(), 1e3, &mut prox);
                for p in prox.iter().filter(|p| matches!(p.other, Other::Obstacle(_))) {
                    obstacle = obstacle.min(p.distance_m);
                }
            }
            if arms.len() == 2 {
                prox.clear();
                arm_arm_proximities(arms[0].geometry(), arms[1].geometry(), 1e3, &mut prox);
                inter = prox.iter().map(|p| p.distance_m).fold(inter, f64::min);
            }
            n += 1;
        }
    }
    (obstacle, inter, n)
}

/// What `ros2 node list`, `ros2 topic list` and `ros2 topic echo` would show, for 1.5 s
/// (tools/clients/ros2_echo.py).
fn ros_tools_see(port: u16, topics: &[&str]) -> Value {
    let mut cmd = python();
    cmd.arg(common::repo().join("tools/clients/ros2_echo.py")).args([
        "--connect",
        &format!("tcp/127.0.0.1:{port}"),
        "--duration-s",
        "1.5",
    ]);
    for t in topics {
        cmd.args(["--topic", t]);
    }
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "ros2_echo.py: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// veer is a node with rmw_zenoh's tokens, and its markers and commanded joint states decode.
fn assert_ros_tools_see_veer(seen: &Value, joints: &[String]) {
    assert_eq!(seen["problems"].as_array().map(Vec::len), Some(0), "{}", seen["problems"]);
    assert!(seen["nodes"].as_array().unwrap().iter().any(|n| n["name"] == "veer" && n["namespace"] == "/"), "{seen}");
    let has = |kind: &str, topic: &str, ty: &str| {
        seen["endpoints"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e["node"] == "veer" && e["kind"] == kind && e["topic"] == topic && e["type"] == ty)
    };
    assert!(has("MS", "/joint_states", "sensor_msgs/msg/JointState"), "{seen}");
    assert!(has("MP", "/forward_velocity_controller/commands", "std_msgs/msg/Float64MultiArray"), "{seen}");
    assert!(has("MP", "/veer/markers", "visualization_msgs/msg/MarkerArray"), "{seen}");
    assert!(has("MP", "/veer/lab_arm/command_joint_states", "sensor_msgs/msg/JointState"), "{seen}");
    let markers = &seen["samples"]["/veer/markers"];
    assert_eq!(markers["bad"], 0, "{markers}");
    assert!(markers["count"].as_u64().unwrap() >= 8, "10 Hz for 1.5 s: {markers}");
    let ns = markers["summary"]["namespaces"].as_array().unwrap();
    for want in ["obstacles", "lab-arm/links", "lab-arm/critical"] {
        assert!(ns.iter().any(|n| n == want), "{want} in {ns:?}");
    }
    assert_eq!(markers["summary"]["frame"], "world");
    assert_eq!(markers["gids_match_tokens"], true, "{markers}");
    let commanded = &seen["samples"]["/veer/lab_arm/command_joint_states"];
    assert_eq!(commanded["gids_match_tokens"], true, "{commanded}");
    assert_eq!(commanded["bad"], 0, "{commanded}");
    assert!(commanded["count"].as_u64().unwrap() > 300, "with every command, 400 Hz: {commanded}");
    assert_eq!(commanded["summary"]["name"], serde_json::json!(joints));
}

/// The in-process run's metrics.
fn in_process(scenario: &str, dir: &Path) -> Value {
    let out = dir.join("in-process");
    let st = common::veer()
        .args(["scenario", "run", scenario, "--no-plots", "--no-recording", "--out"])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap()
}

/// The cell of a scenario through the gateway; the smallest distance the controller saw in
/// the scenario's duration, per the statuses.
struct RosCell {
    port: u16,
    cellname: String,
    _procs: Vec<Proc>,
    gateway: Proc,
}

fn ros_cell(scenario: &str, gateway_args: &[String], dir: &Path) -> RosCell {
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let cellname = format!("r{port}");
    let mut procs = vec![spawn(&["router", "--listen", &ep], &dir.join("router.log"))];
    std::thread::sleep(Duration::from_millis(300));
    let common = ["--scenario", scenario, "--connect", &ep, "--cell", &cellname];
    procs.push(spawn(&[&["control"][..], &common].concat(), &dir.join("control.log")));
    // Obstacles with every state, as in process (real time's default is 30 Hz).
    let rate = ["--obstacle-rate-hz", "1000"];
    procs.push(spawn(&[&["perceive"][..], &common, &rate].concat(), &dir.join("perceive.log")));
    let mut args: Vec<&str> = [&["ros2"][..], &common].concat();
    args.extend(gateway_args.iter().map(String::as_str));
    let gateway = spawn(&args, &dir.join("gateway.log"));
    wait_for(&dir.join("gateway.log"), "ROS 2 gateway running", Duration::from_secs(30));
    runtime().block_on(async {
        let bus = common::connect(port, &cellname).await;
        common::wait_alive(&bus, "control").await;
        common::wait_alive(&bus, "perceive").await;
    });
    RosCell { port, cellname, _procs: procs, gateway }
}

/// Collect every arm's statuses while `run` runs: how many are stamped within `duration_s`.
fn statuses_while(cell: &RosCell, arms: &[String], duration_s: f64, run: impl FnOnce()) -> usize {
    let rt = runtime();
    let bus = rt.block_on(common::connect(cell.port, &cell.cellname));
    let mut subs = Vec::new();
    for a in arms {
        subs.push(rt.block_on(bus.queue_subscriber(&protocol::arm::STATUS.topic(&cell.cellname, a), 100_000)).unwrap());
    }
    std::thread::sleep(Duration::from_millis(300));
    run();
    let mut n = 0;
    for s in &mut subs {
        while let Some(st) = s.try_next() {
            n += usize::from(protocol::s_of_ns(st.stamp_ns) <= duration_s);
        }
    }
    n
}

/// What the cell's logs in `dir` say disturbed its run so far: the task stopped for a stale
/// joint state (none for 50 ms: the stand-in arm, Python on two cores shared with the
/// parallel tests, stalled), the controller's perception gone stale, or an arm held longer
/// than 50 ms (no veer command: the controller stalled). Each is the cell doing its job when
/// this machine stalls, and the task then runs on another schedule than in process: such a
/// run is not compared with it. (The gateway's short holds — 3 periods without a command,
/// several times a second here, each a few ms — move the arm by less than the comparison's
/// 5 mm and are not counted.)
fn disturbances(dir: &Path) -> Vec<String> {
    let marks = ["no joint state: the task stops", "perception is stale"];
    let mut found = Vec::new();
    for log in ["gateway.log", "control.log"].map(|f| dir.join(f)).iter().filter(|f| f.exists()) {
        let text = plain(log);
        found.extend(text.lines().filter(|l| marks.iter().any(|m| l.contains(m))).map(str::to_string));
        // Each hold to the next resume of the same arm.
        let mut held: Vec<(String, f64)> = Vec::new();
        for l in text.lines() {
            let (Some(t), Some(arm)) = (
                l.split_whitespace().next().and_then(common::cell::day_s),
                l.split("arm=").nth(1).and_then(|a| a.split_whitespace().next()),
            ) else {
                continue;
            };
            if l.contains("holding the arm") {
                held.push((arm.to_string(), t));
            } else if l.contains("veer commands back")
                && let Some(i) = held.iter().position(|(a, _)| a == arm)
            {
                let (_, since) = held.remove(i);
                if t - since > 0.050 {
                    found.push(format!("{arm} held {:.0} ms: {l}", (t - since) * 1e3));
                }
            }
        }
    }
    found
}

/// `run` in a fresh folder under `dir` until its logs show no disturbance ([`disturbances`],
/// as `run` returns them), at most 3 times; the last run's result and folder either way,
/// with what disturbed it (empty when nothing did). Each disturbed run is printed.
fn undisturbed<T>(dir: &Path, what: &str, mut run: impl FnMut(&Path) -> (T, Vec<String>)) -> (T, PathBuf, Vec<String>) {
    let mut attempt = 1;
    loop {
        let d = dir.join(format!("run{attempt}"));
        std::fs::create_dir_all(&d).unwrap();
        let (got, disturbed) = run(&d);
        if disturbed.is_empty() || attempt == 3 {
            return (got, d, disturbed);
        }
        eprintln!("{what}: run {attempt} disturbed, as its logs say; once more:\n  {}", disturbed.join("\n  "));
        attempt += 1;
    }
}

/// A stand-in arm run to its end (`extra` gives it 0.5 s more than `duration_s`, the part
/// compared) against a ROS cell.
struct StandinRun<'a> {
    arms: &'a [String],
    rate_hz: u32,
    controllers: &'a [(String, Vec<String>, Vec<f64>)],
    extra: &'a [&'a str],
    duration_s: f64,
}

impl StandinRun<'_> {
    /// The statuses stamped within `duration_s`, the arm's report, and what disturbed the
    /// compared part (read at `duration_s` + 0.15 s of the arm's clock, well before its end
    /// stops the task).
    fn once(&self, cell: &RosCell, dir: &Path) -> ((usize, Value), Vec<String>) {
        let report_file = dir.join("arm.json");
        let mut disturbed = Vec::new();
        let statuses = statuses_while(cell, self.arms, self.duration_s, || {
            let log = dir.join("arm.log");
            let mut arm = standin(cell.port, self.rate_hz, self.controllers, self.extra, &report_file, &log);
            wait_arm_time(&report_file, self.duration_s + 0.15, &log);
            disturbed = disturbances(dir);
            assert!(arm.wait_within(Duration::from_secs(60)).is_some_and(|s| s.success()), "{}", plain(&log));
        });
        ((statuses, report(&report_file)), disturbed)
    }
}

/// The ROS run's true distances against the in-process run's metrics: within 5 mm, no
/// collision (`disturbed`: what the logs say disturbed the run, printed with a failure).
fn assert_as_in_process(what: &str, got: (f64, f64, usize), m: &Value, disturbed: &[String]) {
    let (obstacle, inter, samples) = got;
    let want = m["min_distance_m"].as_f64().unwrap();
    eprintln!(
        "{what}: closest to an obstacle through ROS {:.2} mm, in process {:.2} mm ({samples} configurations)",
        obstacle * 1e3,
        want * 1e3
    );
    assert!(samples > 100, "{what}: {samples} configurations traced");
    assert!(obstacle > 0.0, "{what}: collided, {obstacle} m");
    assert!(
        (obstacle - want).abs() <= 0.005,
        "{what}: through ROS {:.1} mm, in process {:.1} mm; disturbed by: {disturbed:?}",
        obstacle * 1e3,
        want * 1e3
    );
    if let Some(want) = m["min_inter_arm_distance_m"].as_f64() {
        eprintln!("{what}: arm to arm through ROS {:.2} mm, in process {:.2} mm", inter * 1e3, want * 1e3);
        assert!(inter > 0.0, "{what}: the arms collided, {inter} m");
        assert!(
            (inter - want).abs() <= 0.005,
            "{what}: arm to arm through ROS {:.1} mm, in process {:.1} mm; disturbed by: {disturbed:?}",
            inter * 1e3,
            want * 1e3
        );
    }
}

#[test]
fn fig4a_ex_runs_through_the_gateway_as_in_process_and_survives_the_arm_restarting() {
    let _machine = shared();
    if !have_ros2_python() {
        return;
    }
    let dir = common::tmp("ros2", "fig4a");
    let scenario = "fig4a-ex";
    let metrics = in_process(scenario, &dir);
    let arms = arms_of(scenario);
    let controllers = vec![("/forward_velocity_controller/commands".to_string(), arms[0].1.clone(), arms[0].2.clone())];
    // The first arm until 2.3 s of its clock, then it is killed; a run the machine disturbed
    // (its logs say so) is not the in-process run: once more, in a fresh cell.
    let ((mut cell, seen, statuses), dir, disturbed) = undisturbed(&dir, scenario, |dir| {
        let cell = ros_cell(scenario, &[], dir);
        let r1 = dir.join("arm1.json");
        let mut seen = Value::Null;
        let mut disturbed = Vec::new();
        let statuses = statuses_while(&cell, &[arms[0].0.clone()], 2.0, || {
            let extra = ["--garbage", "3", "--no-attachment", "2", "--trace-every", "1"];
            let mut arm = standin(cell.port, 400, &controllers, &extra, &r1, &dir.join("arm1.log"));
            // Meanwhile, what ROS tools see.
            seen = ros_tools_see(
                cell.port,
                &[
                    "/veer/markers=visualization_msgs/msg/MarkerArray",
                    "/veer/lab_arm/command_joint_states=sensor_msgs/msg/JointState",
                ],
            );
            // The scenario's 2 s of the arm's clock and a little more, then the arm dies.
            wait_arm_time(&r1, 2.3, &dir.join("arm1.log"));
            disturbed = disturbances(dir);
            arm.kill();
        });
        ((cell, seen, statuses), disturbed)
    });
    let (r1, r2) = (dir.join("arm1.json"), dir.join("arm2.json"));
    assert_ros_tools_see_veer(&seen, &arms[0].1);
    assert!(statuses > 700, "{statuses} statuses in the scenario's 2 s at 400 Hz");
    let first = report(&r1);
    assert_clean(&first, "first run");
    assert_as_in_process(scenario, true_min(scenario, &[&first["trace"]], 2.0), &metrics, &disturbed);

    // Killed: the gateway stops the task; a new arm where the old one stopped resumes it.
    let glog = dir.join("gateway.log");
    wait_for(&glog, "no joint state: the task stops", Duration::from_secs(5));
    let q: Vec<f64> = first["final_q"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let again = vec![(controllers[0].0.clone(), controllers[0].1.clone(), q)];
    // This arm is of "another distribution": its JointState key has another type hash.
    let other_hash = format!("RIHS01_{}", "0".repeat(64));
    let extra = ["--duration-s", "1.5", "--js-hash", &other_hash];
    let mut arm = standin(cell.port, 400, &again, &extra, &r2, &dir.join("arm2.log"));
    assert!(arm.wait_within(Duration::from_secs(30)).is_some_and(|s| s.success()), "{}", plain(&dir.join("arm2.log")));
    wait_for(&glog, "joint states back: the task resumes", Duration::from_secs(5));
    assert_clean(&report(&r2), "after the restart");
    // The second arm's end stops the task too, after the state age (50 ms).
    std::thread::sleep(Duration::from_millis(300));
    common::interrupt(&mut cell.gateway, Duration::from_secs(10));
    let log = plain(&glog);
    let last = log.lines().rev().find(|l| l.contains("ROS 2 gateway stopped")).unwrap_or_else(|| panic!("{log}"));
    assert!(last.contains("bad_cdr=3"), "the 3 garbage joint states dropped and counted: {last}");
    assert!(last.contains("no_attachment=2"), "the 2 without rmw_zenoh's attachment dropped and counted: {last}");
    // The kill and the second arm's end each stop the task; a stall of this machine longer
    // than the state age (50 ms, parallel tests on 2 cores) stops it once more, as it should,
    // and says so in the log.
    let stops: usize =
        last.split("stops=").nth(1).and_then(|r| r.split(' ').next()).and_then(|n| n.parse().ok()).unwrap();
    let stalls = log.matches("no joint state: the task stops").count();
    assert!(stops >= 2 && stops == stalls, "the kill and the second arm's end each stopped the task: {last}\n{log}");
    assert_eq!(log.matches("JointState type hash differs").count(), 1, "the other hash logged once:\n{log}");
}

#[test]
fn fig4a_ex_runs_through_a_joint_trajectory_controller_as_in_process() {
    let _machine = shared();
    if !have_ros2_python() {
        return;
    }
    let dir = common::tmp("ros2", "trajectory");
    let scenario = "fig4a-ex";
    let metrics = in_process(scenario, &dir);
    let arms = arms_of(scenario);
    let topic = "/joint_trajectory_controller/joint_trajectory";
    let controllers = vec![(topic.to_string(), arms[0].1.clone(), arms[0].2.clone())];
    let args = ["--interface", "trajectory", "--commands", topic].map(str::to_string);
    let arm_names = [arms[0].0.clone()];
    let extra = ["--interface", "trajectory", "--duration-s", "2.5", "--trace-every", "1"];
    let run = StandinRun { arms: &arm_names, rate_hz: 400, controllers: &controllers, extra: &extra, duration_s: 2.0 };
    let ((statuses, r), _, disturbed) =
        undisturbed(&dir, "fig4a-ex by trajectory", |dir| run.once(&ros_cell(scenario, &args, dir), dir));
    assert!(statuses > 700, "{statuses} statuses in 2 s at 400 Hz");
    assert_clean(&r, "trajectory");
    assert_as_in_process("fig4a-ex by trajectory", true_min(scenario, &[&r["trace"]], 2.0), &metrics, &disturbed);
}

#[test]
fn a_dual_lwr_cell_runs_through_the_gateway_as_in_process() {
    let _machine = shared();
    if !have_ros2_python() {
        return;
    }
    let dir = common::tmp("ros2", "dual");
    // The demo cell (PT, 500 Hz, a moving obstacle between two arms), 4 s of it.
    let text = std::fs::read_to_string(common::repo().join("scenarios/demo-dual-lwr.toml")).unwrap();
    let file = dir.join("dual-4s.toml");
    std::fs::write(&file, text.replace("duration_s = 12.0", "duration_s = 4.0")).unwrap();
    let scenario = file.to_str().unwrap();
    let metrics = in_process(scenario, &dir);
    let arms = arms_of(scenario);
    // One joint_states for both arms (one ros2_control), a velocity controller per arm.
    let controllers: Vec<_> =
        arms.iter().map(|(a, j, q)| (format!("/{a}_velocity_controller/commands"), j.clone(), q.clone())).collect();
    let routes: Vec<String> = arms
        .iter()
        .flat_map(|(a, _, _)| ["--arm".to_string(), format!("{a}=/joint_states,/{a}_velocity_controller/commands")])
        .collect();
    let names: Vec<String> = arms.iter().map(|a| a.0.clone()).collect();
    let extra = ["--duration-s", "4.5", "--trace-every", "2"];
    let run = StandinRun { arms: &names, rate_hz: 500, controllers: &controllers, extra: &extra, duration_s: 4.0 };
    let ((statuses, r), _, disturbed) =
        undisturbed(&dir, "dual LWR", |dir| run.once(&ros_cell(scenario, &routes, dir), dir));
    assert!(statuses > 2 * 1800, "{statuses} statuses of two arms in 4 s at 500 Hz");
    assert_clean(&r, "dual LWR");
    assert_as_in_process("dual LWR", true_min(scenario, &[&r["trace"]], 4.0), &metrics, &disturbed);
}

/// One ROS camera run: the scenario's camera renders the obstacles at t = 0 (no robot in
/// the picture), the stand-in camera publishes that frame (`kind`: cloud, image, compressed)
/// for 3 s after 2 garbage samples, and perception, fed the simulator's states, reports it;
/// the obstacle sets it published, and its log.
fn ros_camera_run(
    scenario: &str,
    kind: &str,
    extra: &[&str],
    dir: &Path,
) -> (Vec<protocol::ObstacleSet>, Vec<protocol::ObstacleMsg>, String) {
    let s = scenario::catalog::load(scenario).unwrap();
    let setup = scenario::build(&s).unwrap();
    let spec = s.camera.as_ref().unwrap();
    let cam = perception::CameraCell::of(spec, &setup.models).unwrap();
    let truth = perception::Scene::of(&s, &setup).unwrap().script(0.0);
    let file = dir.join(format!("frame-{kind}"));
    match (cam.render(&truth), kind) {
        (perception::Frame::Depth(d), "cloud") => {
            std::fs::write(&file, d.mm.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>()).unwrap();
        }
        (perception::Frame::Color(img), "image") => std::fs::write(&file, img.as_raw()).unwrap(),
        (perception::Frame::Color(img), "compressed") => img.save_with_format(&file, image::ImageFormat::Png).unwrap(),
        (_, k) => panic!("{scenario}'s camera cannot make a {k} frame"),
    }
    let k = spec.camera.intrinsics;
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let cellname = format!("c{port}");
    let common = ["--scenario", scenario, "--connect", &ep, "--cell", &cellname];
    let _router = spawn(&["router", "--listen", &ep], &dir.join(format!("router-{kind}.log")));
    std::thread::sleep(Duration::from_millis(300));
    let _sim = spawn(&[&["sim"][..], &common].concat(), &dir.join(format!("sim-{kind}.log")));
    let flag = if kind == "cloud" { "--ros2-cloud" } else { "--ros2-image" };
    let topic = if kind == "cloud" { "/camera/depth/points" } else { "/camera/image_raw" };
    let plog = dir.join(format!("perceive-{kind}.log"));
    let mut perceive = spawn(&[&["perceive"][..], &common, &[flag, topic]].concat(), &plog);
    let rt = runtime();
    let bus = rt.block_on(common::connect(port, &cellname));
    rt.block_on(common::wait_alive(&bus, "perceive"));
    let mut sub = rt.block_on(bus.queue_subscriber(&protocol::cell::OBSTACLES.topic(&cellname), 10_000)).unwrap();
    let mut cmd = python();
    cmd.arg(common::repo().join("tools/clients/ros2_camera.py"))
        .args(["--connect", &ep, "--topic", topic, "--kind", kind, "--garbage", "2", "--duration-s", "3"])
        .arg("--file")
        .arg(&file)
        .args(["--width", &k.width_px.to_string(), "--height", &k.height_px.to_string()])
        .args([
            "--fx",
            &k.fx_px.to_string(),
            "--fy",
            &k.fy_px.to_string(),
            "--cx",
            &k.cx_px.to_string(),
            "--cy",
            &k.cy_px.to_string(),
        ])
        .args(extra);
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "ros2_camera.py: {}", String::from_utf8_lossy(&out.stderr));
    std::thread::sleep(Duration::from_millis(300));
    common::interrupt(&mut perceive, Duration::from_secs(10));
    let mut sets = Vec::new();
    while let Some(o) = sub.try_next() {
        sets.push(o);
    }
    (sets, truth, plain(&plog))
}

/// The largest distance from a true obstacle to the nearest reported one, in the last set.
fn worst_miss(sets: &[protocol::ObstacleSet], truth: &[protocol::ObstacleMsg]) -> f64 {
    let last = sets.iter().rev().find(|s| !s.obstacles.is_empty()).expect("an obstacle set with obstacles");
    truth
        .iter()
        .map(|t| {
            last.obstacles
                .iter()
                .map(|o| (0..3).map(|i| (o.position_m[i] - t.position_m[i]).powi(2)).sum::<f64>().sqrt())
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max)
}

#[test]
fn ros2_point_clouds_and_images_feed_perceptions_pipelines() {
    let _machine = shared();
    if !have_ros2_python() {
        return;
    }
    let dir = common::tmp("ros2", "cameras");
    for (scenario, kind, extra, tolerance_m) in [
        ("dual-lwr-depth", "cloud", &[][..], 0.03),
        ("fig15-camera", "image", &["--encoding", "bgr8"][..], 0.002),
        ("fig15-camera", "compressed", &[][..], 0.002),
    ] {
        let (sets, truth, log) = ros_camera_run(scenario, kind, extra, &dir);
        let miss = worst_miss(&sets, &truth);
        let sources: std::collections::BTreeSet<&str> = sets.iter().map(|s| s.source.as_str()).collect();
        assert!(
            sources.iter().all(|s| s.contains("camera")),
            "{scenario} ({kind}): obstacles from {sources:?}, not the camera"
        );
        eprintln!(
            "{scenario} from a ROS {kind}: {} obstacle sets, the worst true obstacle {:.1} mm from a reported one",
            sets.len(),
            miss * 1e3
        );
        assert!(miss <= tolerance_m, "{scenario} ({kind}): an obstacle {:.1} mm off\n{log}", miss * 1e3);
        let stopped = log.lines().rev().find(|l| l.contains("perception stopped")).unwrap_or_else(|| panic!("{log}"));
        assert!(stopped.contains("frames_dropped=2"), "the 2 garbage samples are dropped frames: {stopped}");
    }
}

#[test]
fn bad_ros2_flags_exit_2_naming_the_value() {
    let _machine = shared();
    for (args, says) in [
        (&["--node", "2x"][..], "--node `2x`"),
        (&["--arm", "bogus"][..], "--arm `bogus`"),
        (&["--arm", "left=/a,/b"][..], "no arm `left`"),
        (&["--interface", "effort"][..], "--interface effort cannot carry the commands of EX"),
        (&["--joint-states", "/a b"][..], "`/a b`"),
        (&["--max-state-age-ms=-1"][..], "--max-state-age-ms -1"),
        (&["--domain", "300"][..], "--domain 300"),
        (&["--markers-rate-hz", "NaN"][..], "--markers-rate-hz NaN"),
    ] {
        let out = common::veer().args(["ros2", "--scenario", "fig4a-ex"]).args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: `{says}` not in {err}");
    }
    let out = common::veer().args(["ros2", "--scenario", "demo-dual-lwr"]).output().unwrap();
    assert!(
        String::from_utf8_lossy(&out.stderr)
            .contains("give --arm NAME=JOINT_STATES,COMMANDS for each (missing: left, right)")
    );
}
