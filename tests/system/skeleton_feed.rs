//! System tests of `veer perceive --source skeleton-json`: a tracker's JSON lines (UDP and
//! standard input) become skeletons on the bus and imitation targets of the arms; bad lines
//! are refused, counted and survived, and never move a target by a jump.

use crate::common;
use crate::common::shared;
use std::io::Write;
use std::net::UdpSocket;
use std::process::Stdio;
use std::time::Duration;

use crate::common::{connect, free_port, interrupt, runtime, spawn, wait_alive};
use protocol::{ArmState, BodyJoint, SCHEMA_VERSION, TargetKind, arm, cell};

/// A tracker line of a y-up person (Kinect names) with the right arm raised forward by
/// `raise` (0 hanging, 1 horizontal).
fn line(raise: f64) -> String {
    let (s, e) = ([-0.18, 1.45, 0.0], [-0.18, 1.45 - 0.28 * (1.0 - raise), 0.28 * raise]);
    let w = [e[0], e[1] - 0.25, e[2]];
    format!(
        r#"{{"person": 3, "source": "test-tracker", "joints": {{"SpineBase": [0, 1.0, 0, 0.9], "SpineShoulder": [0, 1.5, 0], "ShoulderLeft": [0.18, 1.45, 0], "ElbowLeft": [0.18, 1.17, 0], "WristLeft": [0.18, 0.92, 0.05], "ShoulderRight": {s:?}, "ElbowRight": {e:?}, "WristRight": {w:?}, "HandTipRight": [0, 0, 0]}}}}"#
    )
}

/// The log without its colour codes (`ESC [ … m`).
fn strip_ansi(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for d in chars.by_ref() {
                if d == 'm' {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

fn state(seq: u64, t_s: f64) -> ArmState {
    ArmState {
        version: SCHEMA_VERSION,
        seq,
        stamp_ns: (t_s * 1e9) as u64,
        q_rad: vec![std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0],
        qd_rad_s: vec![0.0; 7],
        tau_nm: vec![0.0; 7],
        bumpers: vec![[false, false]; 7],
        contact_points_m: vec![[0.0; 3]; 7],
        held: false,
    }
}

#[test]
fn udp_lines_become_skeletons_and_targets_and_bad_lines_are_survived() {
    let _machine = shared();
    let dir = common::tmp("skeleton-feed", "udp");
    let port = free_port();
    let udp_port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let cellname = format!("s{port}");
    let udp = format!("127.0.0.1:{udp_port}");
    let mut perceive = spawn(
        &[
            "perceive",
            "--scenario",
            "dual-lwr-imitation",
            "--source",
            "skeleton-json",
            "--udp",
            &udp,
            "--listen",
            &ep,
            "--cell",
            &cellname,
            "--lockstep",
        ],
        &dir.join("perceive.log"),
    );
    let rt = runtime();
    rt.block_on(async {
        let bus = connect(port, &cellname).await;
        wait_alive(&bus, "perceive").await;
        let mut skeletons = bus.queue_subscriber(&cell::SKELETON.topic(&cellname), 64).await.unwrap();
        let mut targets = bus.queue_subscriber(&arm::TARGET.topic(&cellname, "left"), 256).await.unwrap();
        let clock = bus.publisher(&arm::STATE.topic(&cellname, "left")).await.unwrap();
        let sender = UdpSocket::bind("127.0.0.1:0").unwrap();
        // Before any person: the imitating arm has no target.
        clock.put(&state(0, 0.0)).await.unwrap();
        let t = targets.next_timeout(Duration::from_secs(5)).await.expect("a target answers the state");
        assert_eq!(t.target, TargetKind::None);
        // Garbage first: not JSON, NaN spelled out, a confidence of 2, a joint with two numbers.
        for bad in [
            "hello",
            r#"{"joints": {"head": [NaN, 0, 0]}}"#,
            r#"{"joints": {"head": [0, 1, 0, 2]}}"#,
            r#"{"joints": {"head": [0, 1]}}"#,
        ] {
            sender.send_to(bad.as_bytes(), &udp).unwrap();
        }
        sender.send_to(line(0.0).as_bytes(), &udp).unwrap();
        let sk = skeletons.next_timeout(Duration::from_secs(5)).await.expect("a skeleton from the good line");
        assert_eq!((sk.person_id, sk.source.as_str()), (3, "test-tracker"));
        // Kinect names in veer's words, y-up turned z-up and placed as the scenario's person
        // (at (1.2, 0.5, 0), turned by π): the right shoulder (−0.18, 1.45, 0) at
        // (1.2, 0.5 + 0.18, 1.45).
        let rs = sk.joint(BodyJoint::RightShoulder).unwrap().position_m;
        assert!((rs[0] - 1.2).abs() < 1e-6 && (rs[1] - 0.68).abs() < 1e-6 && (rs[2] - 1.45).abs() < 1e-9, "{rs:?}");
        assert!(sk.joint(BodyJoint::Pelvis).is_some() && sk.joint(BodyJoint::Neck).is_some());
        // The person raises the right arm: the left robot's target (it follows the right arm,
        // joint 2 from flexion) moves towards it, within the velocity limit of 1.5 rad/s.
        let mut q2 = Vec::new();
        for k in 1..=100u64 {
            if k % 10 == 0 {
                sender.send_to(line((k as f64 / 100.0).min(1.0)).as_bytes(), &udp).unwrap();
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            clock.put(&state(k, k as f64 * 0.01)).await.unwrap();
            let t = targets.next_timeout(Duration::from_secs(5)).await.expect("targets keep answering");
            if let TargetKind::Joint { q_rad, .. } = t.target {
                q2.push(q_rad[1]);
            }
        }
        assert!(q2.len() > 50, "the arm imitates: {} joint targets", q2.len());
        let steps: Vec<f64> = q2.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
        let fastest = steps.iter().copied().fold(0.0, f64::max);
        assert!(fastest <= 1.5 * 0.01 + 1e-9, "a target step of {fastest} rad in 10 ms");
        assert!(q2.last().unwrap() - q2[0] > 0.3, "raising the arm moved joint 2: {q2:?}");
        // A skeleton with fewer joints (no right wrist): a skeleton, but not one the right
        // arm's robot can follow; its target holds (no jump), then goes stale.
        let few = r#"{"person": 3, "joints": {"SpineBase": [0, 1.0, 0], "SpineShoulder": [0, 1.5, 0], "ShoulderRight": [-0.18, 1.45, 0], "ElbowRight": [-0.18, 1.45, 0.28]}}"#;
        while skeletons.try_next().is_some() {}
        sender.send_to(few.as_bytes(), &udp).unwrap();
        let sk = skeletons.next_timeout(Duration::from_secs(5)).await.expect("the short skeleton is published");
        assert!(sk.joint(BodyJoint::RightWrist).is_none());
        let held = *q2.last().unwrap();
        // The tracker stops: after max_age_s (0.5 s) the target is withdrawn; until then it
        // moves on from where it was by at most the velocity limit.
        let mut last = held;
        for k in 101..=200u64 {
            clock.put(&state(k, k as f64 * 0.01)).await.unwrap();
            let t = targets.next_timeout(Duration::from_secs(5)).await.expect("targets keep answering");
            if let TargetKind::Joint { q_rad, .. } = t.target {
                assert!((q_rad[1] - last).abs() <= 1.5 * 0.01 + 1e-9, "a jump after the short skeleton");
                last = q_rad[1];
            }
        }
        clock.put(&state(201, 2.01)).await.unwrap();
        let t = targets.next_timeout(Duration::from_secs(5)).await.unwrap();
        assert_eq!(t.target, TargetKind::None, "stale person: no target");
    });
    interrupt(&mut perceive, Duration::from_secs(10));
    let log = std::fs::read_to_string(dir.join("perceive.log")).unwrap();
    assert!(log.contains("skeleton-json: not a skeleton-json line"), "bad lines are reported:\n{log}");
}

#[test]
fn stdin_lines_too_long_or_broken_are_refused_and_the_service_goes_on() {
    let _machine = shared();
    let dir = common::tmp("skeleton-feed", "stdin");
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let cellname = format!("i{port}");
    let log = std::fs::File::create(dir.join("perceive.log")).unwrap();
    let mut child = common::veer()
        .args(["perceive", "--scenario", "dual-lwr-imitation", "--source", "skeleton-json", "--stdin", "--listen", &ep])
        .args(["--cell", &cellname, "--lockstep"])
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let mut p = common::adopt(child);
    let rt = runtime();
    rt.block_on(async {
        let bus = connect(port, &cellname).await;
        wait_alive(&bus, "perceive").await;
        let mut skeletons = bus.queue_subscriber(&cell::SKELETON.topic(&cellname), 64).await.unwrap();
        let huge = format!("{{\"joints\": {{}}, \"source\": \"{}\"}}\n", "x".repeat(200_000));
        stdin.write_all(huge.as_bytes()).unwrap();
        stdin.write_all(b"\xff\xfe not utf-8\n").unwrap();
        // The good line, again until its skeleton arrives: the subscription just declared
        // may not have reached perception's publisher yet (a sample published before is
        // routed to nobody; a CI run lost the first so).
        let mut sk = None;
        for _ in 0..20 {
            stdin.write_all(format!("{}\n", line(0.5)).as_bytes()).unwrap();
            stdin.flush().unwrap();
            sk = skeletons.next_timeout(Duration::from_millis(500)).await;
            if sk.is_some() {
                break;
            }
        }
        assert_eq!(sk.expect("the good line after the bad ones").person_id, 3);
    });
    drop(stdin);
    interrupt(&mut p, Duration::from_secs(10));
    let log = std::fs::read_to_string(dir.join("perceive.log")).unwrap();
    // The first refusal is reported at once (the next within a second are counted): the
    // long line, then both bad lines counted when the input ends.
    assert!(log.contains("line of more than 65536 bytes"), "{log}");
    let plain = strip_ansi(&log);
    assert!(plain.lines().any(|l| l.contains("end of standard input") && l.contains("refused=2")), "{plain}");
}
