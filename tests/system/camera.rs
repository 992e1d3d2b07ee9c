//! System tests of the camera path: the MediaPipe sidecar on a photo of a person (the NASA
//! portrait of Eileen Collins, public domain, `data/images/astronaut.png`) gives the arm
//! angles measured by hand on that photo, and `veer perceive --source camera` publishes its
//! skeletons and survives the sidecar's end and a camera that is not there.

use crate::common;
use crate::common::shared;
use std::time::Duration;

use crate::common::{camera_python, connect, free_port, have_camera_python, interrupt, runtime, spawn, wait_alive};
use protocol::{BodyJoint, cell};
use serde_json::Value;

/// The photo's right arm (the person's right, on the image's left), measured by hand on the
/// 512 × 512 image with a 25-pixel grid: shoulder joint (100, 255), elbow (55, 430), wrist
/// (145, 495) — the upper arm hangs 14.4° outwards from the image's vertical, the elbow is
/// bent by 68.6° in the image plane; the shoulder line (to the left shoulder at (315, 265))
/// falls 2.7° to the person's left. The left elbow and wrist are behind the helmet.
const HAND_UPPER_ARM_DEG: f64 = -14.4;
const HAND_ELBOW_DEG: f64 = 68.6;
const HAND_SHOULDER_LINE_DEG: f64 = 2.7;
/// What the estimate may differ by: a landmark placed ±8 px off on a 180-px upper arm turns
/// it by ±3°; the joint centres under the bulky suit are a guess of about that much more.
const TOLERANCE_DEG: f64 = 10.0;

fn deg(v: (f64, f64)) -> f64 {
    v.0.atan2(v.1).to_degrees()
}

fn angle_between(a: (f64, f64), b: (f64, f64)) -> f64 {
    ((a.0 * b.0 + a.1 * b.1) / (a.0.hypot(a.1) * b.0.hypot(b.1))).clamp(-1.0, 1.0).acos().to_degrees()
}

#[test]
fn the_sidecar_finds_the_arm_angles_measured_by_hand() {
    let _machine = shared();
    if !have_camera_python() {
        return;
    }
    let dir = common::tmp("camera", "photo");
    let px_file = dir.join("pixels.jsonl");
    let out = std::process::Command::new(camera_python().unwrap())
        .arg(common::repo().join("tools/camera/pose_sidecar.py"))
        .arg(common::repo().join("data/images/astronaut.png"))
        .arg("--image-landmarks")
        .arg(&px_file)
        .output()
        .unwrap();
    assert!(out.status.success(), "sidecar failed: {}", String::from_utf8_lossy(&out.stderr));
    // One skeleton-json line, valid for veer's parser: every joint it uses, y up.
    let stdout = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 1, "one person in one photo: {stdout}");
    let frame = human::json::parse_line(lines[0], &human::Placement::default()).unwrap();
    for j in
        [BodyJoint::RightShoulder, BodyJoint::RightElbow, BodyJoint::RightWrist, BodyJoint::Pelvis, BodyJoint::Neck]
    {
        assert!(frame.joints.iter().any(|s| s.joint == j), "{j} missing");
    }
    let at = |j| frame.joints.iter().find(|s| s.joint == j).unwrap().position_m;
    assert!(at(BodyJoint::Neck)[2] > at(BodyJoint::Pelvis)[2], "y up became z up: the neck above the pelvis");
    // The image landmarks against the hand measurement.
    let px: Value = serde_json::from_str(std::fs::read_to_string(&px_file).unwrap().lines().next().unwrap()).unwrap();
    let p = |name: &str| (px["pixels"][name][0].as_f64().unwrap(), px["pixels"][name][1].as_f64().unwrap());
    let (s, e, w, ls) = (p("right_shoulder"), p("right_elbow"), p("right_wrist"), p("left_shoulder"));
    let upper = (e.0 - s.0, e.1 - s.1);
    let fore = (w.0 - e.0, w.1 - e.1);
    let upper_deg = deg(upper);
    let elbow_deg = angle_between(upper, fore);
    let line_deg = (ls.1 - s.1).atan2(ls.0 - s.0).to_degrees();
    eprintln!(
        "MediaPipe: upper arm {upper_deg:.1}° (hand {HAND_UPPER_ARM_DEG}°), elbow {elbow_deg:.1}° (hand {HAND_ELBOW_DEG}°), shoulder line {line_deg:.1}° (hand {HAND_SHOULDER_LINE_DEG}°), {:.0} ms",
        px["ms"].as_f64().unwrap_or(0.0)
    );
    assert!((upper_deg - HAND_UPPER_ARM_DEG).abs() < TOLERANCE_DEG, "upper arm {upper_deg:.1}°");
    assert!((elbow_deg - HAND_ELBOW_DEG).abs() < TOLERANCE_DEG, "elbow {elbow_deg:.1}°");
    assert!((line_deg - HAND_SHOULDER_LINE_DEG).abs() < TOLERANCE_DEG, "shoulder line {line_deg:.1}°");
    // In 3D (world landmarks) the right elbow is bent too, by a similar angle.
    let sk = protocol::Skeleton::new(0, "camera", 0, frame.joints.clone());
    let a = human::arm_angles(&sk, human::Side::Right, 0.0, &human::ArmAngles::default()).unwrap();
    let elbow_3d = a.elbow_rad.to_degrees();
    assert!((elbow_3d - HAND_ELBOW_DEG).abs() < 2.0 * TOLERANCE_DEG, "3-D elbow {elbow_3d:.1}°");
}

#[test]
fn perceive_runs_the_sidecar_and_survives_its_end_and_a_missing_camera() {
    let _machine = shared();
    if !have_camera_python() {
        return;
    }
    let dir = common::tmp("camera", "perceive");
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let cellname = format!("c{port}");
    let py = camera_python().unwrap();
    let photo = common::repo().join("data/images/astronaut.png");
    // The test's session listens and subscribes first: the sidecar's one skeleton (a photo)
    // comes about a second after perception starts, and must not be published to nobody.
    let rt = runtime();
    let (bus, mut skeletons) = rt.block_on(async {
        let bus =
            bus::open(&bus::BusArgs { listen: vec![ep.clone()], cell: cellname.clone(), ..bus::BusArgs::default() })
                .await
                .unwrap();
        let skeletons = bus.queue_subscriber(&cell::SKELETON.topic(&cellname), 8).await.unwrap();
        (bus, skeletons)
    });
    let mut perceive = spawn(
        &[
            "perceive",
            "--scenario",
            "dual-lwr-imitation",
            "--source",
            "camera",
            "--camera",
            photo.to_str().unwrap(),
            "--camera-python",
            py.to_str().unwrap(),
            "--connect",
            &ep,
            "--cell",
            &cellname,
            "--lockstep",
        ],
        &dir.join("perceive.log"),
    );
    rt.block_on(async {
        wait_alive(&bus, "perceive").await;
        let sk = skeletons.next_timeout(Duration::from_secs(60)).await.expect("a skeleton from the photo");
        assert_eq!(sk.source, "mediapipe");
        assert!(sk.joint(BodyJoint::RightElbow).is_some());
        // The photo done, the sidecar ends; perception goes on.
        let deadline = std::time::Instant::now() + Duration::from_secs(30);
        while !std::fs::read_to_string(dir.join("perceive.log")).unwrap().contains("camera sidecar ended") {
            assert!(std::time::Instant::now() < deadline, "the sidecar's end is not reported");
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
        assert!(bus.alive().await.unwrap().iter().any(|a| a == "perceive"), "perception survives the sidecar");
    });
    interrupt(&mut perceive, Duration::from_secs(10));

    // A camera that is not there: the sidecar says which, perception stays up.
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let mut perceive = spawn(
        &[
            "perceive",
            "--scenario",
            "dual-lwr-imitation",
            "--source",
            "camera",
            "--camera",
            "/dev/video99",
            "--camera-python",
            py.to_str().unwrap(),
            "--listen",
            &ep,
            "--cell",
            &cellname,
            "--lockstep",
        ],
        &dir.join("missing.log"),
    );
    rt.block_on(async {
        let bus = connect(port, &cellname).await;
        wait_alive(&bus, "perceive").await;
        let deadline = std::time::Instant::now() + Duration::from_secs(30);
        loop {
            let log = std::fs::read_to_string(dir.join("missing.log")).unwrap();
            if log.contains("camera sidecar ended") {
                assert!(log.contains("/dev/video99"), "the missing device is named:\n{log}");
                break;
            }
            assert!(std::time::Instant::now() < deadline, "no report of the missing camera:\n{log}");
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
        assert!(bus.alive().await.unwrap().iter().any(|a| a == "perceive"));
    });
    interrupt(&mut perceive, Duration::from_secs(10));
}
