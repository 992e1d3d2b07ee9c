//! The simulated cameras of the built-in scenarios, frame by frame: what the controllers are
//! given is what the camera saw of the script — within 5 mm on the table, the arms not
//! among the obstacles — and a frame that cannot be used is dropped and counted while the
//! last obstacles age.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use perception::{CameraCell, Frame, Scene};
use protocol::ShapeMsg;

fn source(name: &str) -> (scenario::Scenario, scenario::Setup, Scene) {
    let s = scenario::catalog::load(name).unwrap();
    let setup = scenario::build(&s).unwrap();
    let src = Scene::of(&s, &setup).unwrap();
    (s, setup, src)
}

#[test]
fn the_webcam_of_fig15_sees_the_three_obstacles_within_5_mm() {
    let (s, setup, mut src) = source("fig15-camera");
    for (a, arm) in setup.world.arms.iter().enumerate() {
        src.set_state(a, arm.state.q.as_slice());
    }
    // Frames at 0 and 1/30 s: the second reports the tracks.
    let _ = src.obstacles(0.0);
    let seen = src.obstacles(1.0 / 30.0);
    assert_eq!(seen.source, "camera-table");
    assert_eq!(seen.obstacles.len(), s.obstacles.len(), "{seen:#?}");
    for o in &s.obstacles {
        let (near, d) = seen
            .obstacles
            .iter()
            .map(|p| {
                (p, ((p.position_m[0] - o.position_m[0]).powi(2) + (p.position_m[1] - o.position_m[1]).powi(2)).sqrt())
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        assert!(d < 0.005, "obstacle at {:?} seen at {:?} ({:.2} mm off)", o.position_m, near.position_m, d * 1e3);
        assert!((near.position_m[2] - o.position_m[2]).abs() < 1e-9, "in the arm's plane");
        let (ShapeMsg::Sphere { radius_m: r }, ShapeMsg::Sphere { radius_m: truth }) = (&near.shape, &o.shape) else {
            panic!("spheres expected")
        };
        assert!((r - truth).abs() < 0.003, "radius {r} for {truth}");
    }
}

#[test]
fn the_depth_camera_of_the_dual_lwr_cell_sees_the_box_and_not_the_arms() {
    let (_, setup, mut src) = source("dual-lwr-depth");
    for (a, arm) in setup.world.arms.iter().enumerate() {
        src.set_state(a, arm.state.q.as_slice());
    }
    let seen = src.obstacles(0.0);
    assert_eq!(seen.source, "camera-depth");
    assert_eq!(seen.obstacles.len(), 1, "{seen:#?}");
    let b = &seen.obstacles[0];
    let truth = setup.obstacles[0].obstacle.pose.p;
    let off = (nalgebra::Vector3::from(b.position_m) - truth).norm();
    // The camera sees the front of the box; its hidden side is assumed 5 cm deep.
    assert!(off < 0.05, "box seen {off:.3} m from its centre");
}

#[test]
fn a_bad_frame_is_dropped_and_counted_and_the_obstacles_age() {
    let (s, setup, _) = source("fig15-camera");
    let mut cam = CameraCell::of(s.camera.as_ref().unwrap(), &setup.models).unwrap();
    let truth = perception::Scene::of(&s, &setup).unwrap().script(0.0);
    let f0 = cam.render(&truth);
    cam.on_frame(f0, 1);
    let f1 = cam.render(&truth);
    cam.on_frame(f1.clone(), 33_000_000);
    assert_eq!(cam.obstacles().obstacles.len(), 3);
    // Of the wrong size, of the wrong kind, out of order: dropped, counted, named.
    cam.on_frame(Frame::Color(image::RgbImage::new(320, 240)), 66_000_000);
    assert_eq!(cam.counts().1, 1);
    assert!(cam.counts().2.unwrap().contains("320 × 240"), "{:?}", cam.counts().2);
    let depth = vision::DepthFrame::new(640, 480, vec![1000; 640 * 480]).unwrap();
    cam.on_frame(Frame::Depth(depth), 99_000_000);
    assert!(cam.counts().2.unwrap().contains("depth frame for the table"), "{:?}", cam.counts().2);
    cam.on_frame(f1, 10);
    assert!(cam.counts().2.unwrap().contains("not after"), "{:?}", cam.counts().2);
    assert_eq!(cam.counts(), (2, 3, cam.counts().2));
    // The obstacles of the last good frame stay, with its stamp: they age.
    assert_eq!(cam.obstacles().obstacles.len(), 3);
    assert_eq!(cam.obstacles().stamp_ns, 33_000_000);
}

#[test]
fn a_live_camera_that_vanishes_mid_run_stops_and_its_obstacles_age() {
    // A device's capture thread (as `live::webcam` runs one) that sends the table's frames,
    // loses one, and is unplugged after the fourth.
    let (s, setup, _) = source("fig15-camera");
    let mut cam = CameraCell::of(s.camera.as_ref().unwrap(), &setup.models).unwrap();
    let truth = Scene::of(&s, &setup).unwrap().script(0.0);
    let frame = cam.render(&truth);
    assert_eq!(cam.observe(0.0, &[]).stamp_ns, 0, "no frame before the arm's state is known");
    assert_eq!(cam.counts().0, 0);
    cam.set_state(0, setup.world.arms[0].state.q.as_slice());
    let (step_tx, step_rx) = std::sync::mpsc::channel::<()>();
    let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
    let live = perception::live::LiveFrames::start("webcam /dev/video7", move |sink| {
        sink.ready(Ok(()));
        for k in 0..5 {
            step_rx.recv().unwrap();
            match k {
                2 => assert!(sink.lost("JPEG of 1234 bytes is truncated".into())),
                4 => sink.gone("No such device (os error 19)".into()),
                _ => assert!(sink.frame(frame.clone())),
            }
            done_tx.send(()).unwrap();
        }
    })
    .unwrap();
    cam.play_live(live);
    let mut seen = Vec::new();
    for k in 0..6 {
        // One capture event per observation (the last observation after the thread ended).
        if k < 5 {
            step_tx.send(()).unwrap();
            done_rx.recv().unwrap();
        }
        let t = k as f64 / 30.0;
        let o = cam.observe(t, &[]);
        seen.push((o.stamp_ns, o.obstacles.len()));
    }
    assert_eq!(cam.obstacles().obstacles.len(), 3, "the last frame's obstacles stay");
    // Frames at steps 0, 1, 3 (stamped at their arrival), none after.
    let stamps: Vec<u64> = seen.iter().map(|s| s.0).collect();
    assert_eq!(stamps[3], protocol::ns_of_s(3.0 / 30.0));
    assert_eq!(stamps[4], stamps[3], "no frame after the device is gone: the obstacles age");
    assert_eq!(stamps[5], stamps[3]);
    assert_eq!(cam.counts().0, 3);
    assert_eq!(cam.counts().1, 1);
    assert!(!cam.live());
    let why = cam.ended().unwrap();
    assert!(why.contains("webcam /dev/video7 is gone: No such device"), "{why}");
}
