//! What the Rerun bridge logged, read back with the Rerun CLI (PyPI `rerun-sdk==0.36.3`,
//! `rerun rrd print`): the expected entity paths, with as many samples as steps logged.
//! Without the CLI they fail with the install hint (`tools/test` installs it), unless
//! `VEER_SKIP_EXTERNAL` is set.

use crate::common;
use crate::common::shared;
use std::collections::BTreeMap;

use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

use crate::common::{have_rerun, interrupt, rerun, spawn, veer};

/// `rerun rrd print` of `path`: rows of data per entity path (summed over chunks; the
/// static series styles, `SeriesLines`, left out), and the text.
fn rrd(path: &Path) -> (BTreeMap<String, usize>, String) {
    let out = rerun().args(["rrd", "print"]).arg(path).output().unwrap();
    assert!(out.status.success(), "rerun rrd print failed: {}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let mut rows = BTreeMap::new();
    // Chunk(chunk_…) with 5 rows (980 B) - /plots/x - data columns: [Scalars:scalars]
    for line in text.lines().filter(|l| l.starts_with("Chunk(")) {
        let n: usize = line.split(" with ").nth(1).and_then(|r| r.split(' ').next()).unwrap().parse().unwrap();
        let entity = line.split(" - ").nth(1).unwrap().to_string();
        let columns = line.split("data columns: ").nth(1).unwrap_or("");
        if columns.trim_matches(['[', ']']).split(' ').all(|c| c.starts_with("SeriesLines:")) {
            continue;
        }
        *rows.entry(entity).or_insert(0) += n;
    }
    (rows, text)
}

/// Event-log lines of `path` (`rerun rrd print -vvv` shows the data).
fn events(path: &Path) -> String {
    let out = rerun().args(["rrd", "print", "-vvv"]).arg(path).output().unwrap();
    String::from_utf8_lossy(&out.stdout).to_string()
}

/// Scene frames the bridge logs for `steps` states `dt_ns` apart at 50 Hz.
fn scenes(steps: u64, dt_ns: u64) -> usize {
    let period = 20_000_000;
    let mut last: Option<u64> = None;
    let mut n = 0;
    for k in 0..steps {
        let t = k * dt_ns;
        if last.is_none_or(|l| t - l >= period) {
            last = Some(t);
            n += 1;
        }
    }
    n
}

#[test]
fn scenario_run_writes_a_recording_with_every_step() {
    let _machine = shared();
    if !have_rerun() {
        return;
    }
    let dir = common::tmp("viewer", "fig12");
    let st = veer().args(["scenario", "run", "fig12-vf", "--no-plots", "--out"]).arg(&dir).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let rrd_path = dir.join("recording.rrd");
    assert!(rrd_path.exists(), "recording.rrd beside metrics.json");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    let steps = m["steps"].as_u64().unwrap() as usize;
    assert_eq!(steps, 800, "fig12-vf: 2 s at 400 Hz");
    let (rows, text) = rrd(&rrd_path);
    // Scalars at the full rate: one sample per step.
    for e in [
        "/plots/lab-arm/q/fraction",
        "/plots/lab-arm/qd/fraction",
        "/plots/lab-arm/tau_nm",
        "/plots/lab-arm/tracking_error",
        "/plots/lab-arm/activation/alpha_f",
        "/plots/lab-arm/compute_time_us",
        "/plots/lab-arm/command",
        "/plots/forces/contact_n",
        "/plots/forces/sensor_n",
    ] {
        assert_eq!(rows.get(e).copied(), Some(steps), "{e}: {:?}", rows.get(e));
    }
    // The scene at 50 Hz of simulated time.
    let frames = scenes(steps as u64, 2_500_000);
    assert_eq!(frames, 100);
    for e in [
        "/world/lab-arm/links",
        "/world/lab-arm/joints",
        "/world/lab-arm/ee",
        "/world/lab-arm/target",
        "/world/lab-arm/critical",
        "/world/lab-arm/virtual_forces",
        "/world/obstacles/spheres",
        "/world/contacts",
    ] {
        assert_eq!(rows.get(e).copied(), Some(frames), "{e}: {:?}", rows.get(e));
    }
    // The distance plot: the links that came within d_i, and the d_m / d_b lines.
    assert!(rows.keys().any(|k| k.starts_with("/plots/lab-arm/distance/link_")), "{rows:?}");
    assert_eq!(rows.get("/plots/lab-arm/distance/d_m").copied(), Some(frames), "one per frame");
    // Message rates, once per simulated second.
    assert!(rows.get("/plots/bus/rate_hz/arm_lab-arm_state").is_some_and(|&n| n >= 1), "{rows:?}");
    // The blueprint travels with the recording.
    assert!(text.contains("Blueprint"), "no blueprint store in the recording");
}

#[test]
fn veer_view_records_the_services_with_events() {
    let _machine = shared();
    // States and commands from their batches (the default).
    view_a_lockstep_run("view", &[]);
}

#[test]
fn veer_view_every_message_records_the_same() {
    let _machine = shared();
    // States and commands message by message, as for a replay: the same rows.
    view_a_lockstep_run("view-each", &["--every-message"]);
}

/// `veer view` (with `flags`) beside a lockstep run of fig4b-ap: every step once in the
/// plots, the scenes at their rate, the events of a parameter change and a bad message.
fn view_a_lockstep_run(name: &str, flags: &[&str]) {
    if !have_rerun() {
        return;
    }
    let dir = common::tmp("viewer", name);
    let port = common::free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let cellname = format!("v{port}");
    let scen = "fig4b-ap";
    let rrd_path = dir.join("view.rrd");
    let bus = ["--cell", cellname.as_str()];
    let mut view = spawn(
        &[&["view", "--scenario", scen, "--listen", &ep, "--save", rrd_path.to_str().unwrap()][..], &bus[..], flags]
            .concat(),
        &dir.join("view.log"),
    );
    let connect = ["--connect", ep.as_str(), "--cell", cellname.as_str()];
    let _c = spawn(&[&["control", "--scenario", scen, "--lockstep"][..], &connect[..]].concat(), &dir.join("c.log"));
    let _p = spawn(&[&["perceive", "--scenario", scen, "--lockstep"][..], &connect[..]].concat(), &dir.join("p.log"));
    common::runtime().block_on(async {
        let b = common::connect(port, &cellname).await;
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            let alive = b.alive().await.unwrap();
            if ["control", "perceive", "view"].iter().all(|s| alive.iter().any(|a| a == s)) {
                break;
            }
            assert!(Instant::now() < deadline, "services not alive: {alive:?}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        // A parameter change and a bad message, before the run: both become events.
        let key = protocol::cell::params_set(&cellname, protocol::Service::Control, "operator");
        let replies = b.session().get(key.as_str()).payload(r#"{"d_m_m": 0.15}"#).await.unwrap();
        assert!(replies.recv_async().await.unwrap().result().is_ok());
        // On the status topic the bridge reads: the per-step one, or the batches.
        let bad = vec![0xde, 0xad];
        if flags.contains(&"--every-message") {
            let raw = b.publisher(&protocol::arm::STATUS.topic(&cellname, "lab-arm")).await.unwrap();
            raw.put_raw(bad).await.unwrap();
        } else {
            let raw = b.publisher(&protocol::arm::STATUS_BATCH.topic(&cellname, "lab-arm")).await.unwrap();
            raw.put_raw(bad).await.unwrap();
        }
        tokio::time::sleep(Duration::from_millis(300)).await;
    });
    let st = veer()
        .args(["sim", "--scenario", scen, "--lockstep", "--duration-s", "0.5"])
        .args(connect)
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    std::thread::sleep(Duration::from_millis(500));
    let st = interrupt(&mut view, Duration::from_secs(15));
    assert!(st.success(), "exit {st} on Ctrl-C");
    let (rows, _) = rrd(&rrd_path);
    let steps = 200;
    // From the simulator's states and contacts, the controller's statuses and commands.
    for e in [
        "/plots/lab-arm/q/fraction",
        "/plots/lab-arm/tracking_error",
        "/plots/lab-arm/command",
        "/plots/forces/contact_n",
    ] {
        assert_eq!(rows.get(e).copied(), Some(steps), "{e}: every lockstep step once ({:?})", rows.get(e));
    }
    // Perception's targets with every frame of the scene (fig4b's target is Cartesian: a
    // point in the scene): a frame is drawn once the target of its state is in.
    assert_eq!(rows.get("/world/lab-arm/target").copied(), Some(scenes(steps as u64, 2_500_000)), "{rows:?}");
    assert_eq!(rows.get("/world/lab-arm/links").copied(), Some(scenes(steps as u64, 2_500_000)));
    assert!(rows.get("/events").is_some_and(|&n| n >= 2), "{rows:?}");
    let ev = events(&rrd_path);
    assert!(ev.contains("parameters changed"), "no parameter-change event");
    assert!(ev.contains("bad message"), "no bad-message event");
}

#[test]
fn veer_up_shows_the_person_beside_the_imitating_robots() {
    let _machine = shared();
    if !have_rerun() {
        return;
    }
    // The default of `veer up` is the imitation experiment; --save writes what --spawn shows.
    let dir = common::tmp("viewer", "up-imitation");
    let rrd_path = dir.join("up.rrd");
    let out = veer()
        .args(["up", "--lockstep", "--duration-s", "1", "--out"])
        .arg(&dir)
        .arg("--save")
        .arg(&rrd_path)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["scenario"], "dual-lwr-imitation");
    let (rows, _) = rrd(&rrd_path);
    // The person's skeleton in the 3D scene, beside both arms.
    for e in ["/world/human/joints", "/world/human/bones", "/world/left/links", "/world/right/links"] {
        assert!(rows.get(e).is_some_and(|&n| n >= 10), "{e}: {:?}", rows.get(e));
    }
    // Desired against actual joint angles, one sample per step of each arm.
    for arm in ["left", "right"] {
        let target = rows.get(&format!("/plots/{arm}/q/target")).copied().unwrap_or(0);
        let actual = rows.get(&format!("/plots/{arm}/q/fraction")).copied().unwrap_or(0);
        assert!(target >= 400 && actual >= 400, "{arm}: {target} targets, {actual} states plotted for 500 steps");
    }
}

#[test]
fn up_with_spawn_and_no_viewer_says_how_to_install_it() {
    let _machine = shared();
    let out = veer().env("PATH", "/nonexistent").args(["up", "--spawn", "--duration-s", "0.1"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("pip install rerun-sdk==0.36.3"), "{err}");
}

/// Every element of the scene and every kind of event, from synthetic messages fed to the
/// bridge directly: a dual-LWR cell with obstacles of each shape (one on the force sensor),
/// critical points with virtual forces, bumpers, contacts and a human skeleton.
#[test]
fn the_bridge_logs_every_scene_element_and_event() {
    let _machine = shared();
    use protocol::*;
    if !have_rerun() {
        return;
    }
    let dir = common::tmp("viewer", "scene");
    let path = dir.join("scene.rrd");
    let cell = sim::robots::dual_lwr(&sim::robots::DualLwrBases::default());
    let th = viewer::Thresholds { d_i_m: 0.3, d_m_m: 0.2, d_b_m: 0.02 };
    let view = viewer::CellView {
        arms: cell
            .arms
            .iter()
            .zip(["left", "right"])
            .map(|(m, n)| viewer::ArmView { name: n.into(), model: m.clone(), thresholds: th })
            .collect(),
        sensor_obstacles: vec![3],
        camera: None,
    };
    let sinks = viewer::sink::Sinks { save: Some(path.clone()), ..Default::default() };
    let rec = viewer::sink::open("veer-test", None, &sinks).unwrap();
    let mut b = viewer::Bridge::new(rec, &view, viewer::BridgeParams::default()).unwrap();
    let obstacle = |id: u32, shape: ShapeMsg, x: f64| ObstacleMsg {
        id,
        shape,
        position_m: [x, 0.0, 0.6],
        orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        velocity_m_s: [0.0; 3],
    };
    let steps = 100u64;
    for k in 0..steps {
        let stamp = k * 2_000_000;
        b.obstacles(&ObstacleSet::new(
            stamp,
            "test",
            vec![
                obstacle(1, ShapeMsg::Sphere { radius_m: 0.05 }, 0.5),
                obstacle(2, ShapeMsg::Capsule { half_length_m: 0.1, radius_m: 0.03 }, 0.6),
                obstacle(3, ShapeMsg::Box { half_extents_m: [0.05, 0.05, 0.2] }, 0.7),
                obstacle(4, ShapeMsg::Hull { points_m: vec![[0.0; 3], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]] }, 0.8),
            ],
        ))
        .unwrap();
        b.skeleton(&Skeleton::new(
            stamp,
            "test",
            0,
            [(BodyJoint::Pelvis, 0.0), (BodyJoint::Neck, 0.5), (BodyJoint::Head, 0.7)]
                .iter()
                .map(|&(joint, z)| SkeletonJoint { joint, position_m: [1.0, 0.0, 1.0 + z], confidence: 0.9 })
                .collect(),
        ))
        .unwrap();
        for a in 0..2 {
            b.target(
                a,
                &TaskTargetMsg::new(
                    stamp,
                    TargetKind::Cartesian { x_m: [0.4, 0.0, 0.8], xd_m_s: [0.0; 3], xdd_m_s2: [0.0; 3] },
                ),
            )
            .unwrap();
            b.state(
                a,
                &ArmState {
                    version: SCHEMA_VERSION,
                    seq: k,
                    stamp_ns: stamp,
                    q_rad: vec![0.1 * k as f64 / steps as f64; 7],
                    qd_rad_s: vec![0.1; 7],
                    tau_nm: vec![1.0; 7],
                    bumpers: vec![[k % 2 == 0, false]; 7],
                    contact_points_m: vec![],
                    held: (40..50).contains(&k),
                },
            )
            .unwrap();
            b.status(
                a,
                &ControllerStatus {
                    version: SCHEMA_VERSION,
                    seq: k,
                    stamp_ns: stamp,
                    method: protocol::Method::Vf,
                    params_rev: u32::from(k >= 60),
                    critical: vec![CriticalPointMsg {
                        link: 3,
                        avoided: protocol::Avoided::Obstacle { id: 1 },
                        distance_m: 0.15,
                        point_robot_m: [0.4, 0.0, 0.6],
                        point_other_m: [0.45, 0.0, 0.6],
                        activation: 0.5,
                        alpha_h: 0.0,
                        virtual_force_n: [-20.0, 0.0, 0.0],
                    }],
                    min_distance_m: 0.15,
                    tracking_error: 0.01,
                    aborted: k >= 80,
                    stale_perception: (20..30).contains(&k),
                    compute_time_ns: 5000,
                    dropped: if k >= 70 {
                        vec![DropCount { topic: "veer/t/arm/left/state".into(), count: 1, last_reason: "NaN".into() }]
                    } else {
                        vec![]
                    },
                    obstacles: 1,
                    obstacles_stamp_ns: 0,
                    solver_failures: 0,
                },
            )
            .unwrap();
            b.command(
                a,
                &ArmCommand {
                    version: SCHEMA_VERSION,
                    seq: k,
                    stamp_ns: stamp,
                    mode: CommandMode::Torque,
                    values: vec![0.5; 7],
                },
            )
            .unwrap();
        }
        b.contacts(&Contacts {
            version: SCHEMA_VERSION,
            stamp_ns: stamp,
            contacts: vec![ContactMsg { arm: 0, link: 3, point_m: [0.4, 0.0, 0.6], force_n: [5.0, 0.0, 0.0] }],
            sensor_force_n: [0.0, 0.0, -3.0],
        })
        .unwrap();
    }
    // A message for an arm the cell does not have is refused, not logged.
    assert!(
        b.state(
            5,
            &ArmState {
                version: SCHEMA_VERSION,
                seq: 0,
                stamp_ns: 0,
                q_rad: vec![0.0; 7],
                qd_rad_s: vec![0.0; 7],
                tau_nm: vec![],
                bumpers: vec![],
                contact_points_m: vec![],
                held: false,
            }
        )
        .is_err()
    );
    b.flush().unwrap();
    drop(b);
    let (rows, _) = rrd(&path);
    let frames = scenes(steps, 2_000_000);
    for arm in ["left", "right"] {
        for part in
            ["links", "joints", "ee", "ee_trail", "target", "target_path", "critical", "virtual_forces", "bumpers"]
        {
            let e = format!("/world/{arm}/{part}");
            let expected = if part == "ee_trail" || part == "target_path" { frames - 1 } else { frames };
            assert_eq!(rows.get(&e).copied(), Some(expected), "{e}");
        }
        for e in ["q/fraction", "qd/fraction", "tau_nm", "command", "tracking_error", "activation/alpha_f"] {
            assert_eq!(rows.get(&format!("/plots/{arm}/{e}")).copied(), Some(steps as usize), "{arm}/{e}");
        }
        assert_eq!(rows.get(&format!("/plots/{arm}/distance/link_3")).copied(), Some(steps as usize));
    }
    for e in ["spheres", "capsules", "boxes", "hulls"] {
        assert_eq!(rows.get(&format!("/world/obstacles/{e}")).copied(), Some(frames), "{e}");
    }
    for e in ["/world/human/joints", "/world/human/bones", "/world/contacts", "/world/sensor"] {
        assert_eq!(rows.get(e).copied(), Some(frames), "{e}");
    }
    assert_eq!(rows.get("/plots/bus/dropped/t_arm_left_state").copied(), Some(2), "one per arm's status");
    let ev = events(&path);
    for needle in [
        "the simulator holds the arm",
        "commands back, the arm resumes",
        "perception is stale",
        "perception fresh again",
        "parameters changed (revision 1",
        "bad message on veer/t/arm/left/state",
        "task aborted (VF)",
    ] {
        assert!(ev.contains(needle), "no event `{needle}` in the log");
    }
    // Two arms × (hold, resume, stale, fresh, params, drop, abort).
    assert_eq!(rows.get("/events").copied(), Some(14), "{rows:?}");
}

#[test]
fn the_viewer_shows_the_cameras_frames_blobs_and_cloud() {
    let _machine = shared();
    if !have_rerun() {
        return;
    }
    // In process: the webcam of Fig. 19 (frames and blobs in the camera tab).
    let dir = common::tmp("viewer", "camera-table");
    let out = veer().args(["scenario", "run", "fig19-vf-3-camera", "--no-plots", "--out"]).arg(&dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (rows, _) = rrd(&dir.join("recording.rrd"));
    // 2 s: 60 frames found, frames shown 5 a second.
    let (images, blobs) =
        (rows.get("/camera/image").copied().unwrap_or(0), rows.get("/camera/image/blobs").copied().unwrap_or(0));
    assert!((9..=11).contains(&images), "{images} camera frames logged");
    assert!(blobs >= 55, "{blobs} blob sets logged");
    // Over the bus: the depth camera of the dual-LWR cell (its cloud in the 3D scene).
    let dir = common::tmp("viewer", "camera-depth");
    let rrd_path = dir.join("up.rrd");
    let out = veer()
        .args(["up", "dual-lwr-depth", "--lockstep", "--duration-s", "1", "--out"])
        .arg(&dir)
        .arg("--save")
        .arg(&rrd_path)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (rows, _) = rrd(&rrd_path);
    let cloud = rows.get("/world/camera/cloud").copied().unwrap_or(0);
    let images = rows.get("/camera/image").copied().unwrap_or(0);
    assert!(cloud >= 25, "{cloud} clouds logged for 30 frames");
    assert!(images >= 3, "{images} depth frames logged");
}
