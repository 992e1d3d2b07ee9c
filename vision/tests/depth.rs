//! Ground truth for the depth path: rendered depth frames of a sphere, a box and a robot
//! arm standing on a floor, seen by a Kinect-like camera. The robot's own points must go
//! (≥ 99 % of them) while no obstacle point beyond the self-filter's margin does, the
//! clusters must match the rendered objects, a moving box must keep its id, and bad frames
//! are refused with a clear error.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use nalgebra::{Rotation3, Vector3};
use protocol::ShapeMsg;
use vision::depth::{ClusterShape, PixelClass};
use vision::render::{DepthScene, Solid, label, render_depth};
use vision::{Camera, CameraPose, Capsule, DepthFrame, DepthParams, DepthPipeline, Intrinsics};

fn camera() -> Camera {
    let pose =
        CameraPose::look_at(Vector3::new(1.8, 0.3, 1.3), Vector3::new(0.3, 0.0, 0.45), Vector3::z()).expect("pose");
    Camera { intrinsics: Intrinsics::KINECT_V1, pose }
}

/// A 7-DOF arm's links, bent towards the objects.
fn arm() -> Vec<Capsule> {
    let pts = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.0, 0.0, 0.31),
        Vector3::new(0.15, 0.05, 0.65),
        Vector3::new(0.35, 0.1, 0.8),
        Vector3::new(0.55, 0.05, 0.7),
        Vector3::new(0.62, 0.0, 0.6),
    ];
    let radii = [0.09, 0.08, 0.07, 0.06, 0.05];
    pts.windows(2).zip(radii).map(|(w, r)| Capsule { a_m: w[0], b_m: w[1], radius_m: r }).collect()
}

/// A ball 6 cm from the gripper's surface (twice the self-filter's margin).
const NEAR_ARM: Vector3<f64> = Vector3::new(0.62, -0.15, 0.55);

fn solids(box_at: Vector3<f64>) -> Vec<Solid> {
    vec![
        Solid::Sphere { center_m: Vector3::new(0.5, 0.45, 0.5), radius_m: 0.1 },
        Solid::Sphere { center_m: NEAR_ARM, radius_m: 0.05 },
        Solid::Box {
            center_m: box_at,
            half_extents_m: Vector3::new(0.06, 0.08, 0.1),
            rotation: Rotation3::from_axis_angle(&Vector3::z_axis(), 0.3),
        },
    ]
}

fn scene(box_at: Vector3<f64>, noise: f64, seed: u64) -> DepthScene {
    DepthScene { solids: solids(box_at), robot: arm(), floor_z_m: Some(0.0), noise_mm_at_1m: noise, seed }
}

const BOX_AT: Vector3<f64> = Vector3::new(0.45, -0.4, 0.35);

/// The robot-frame point a pixel saw, from a noise-free frame.
fn point(cam: &Camera, frame: &DepthFrame, i: usize) -> Vector3<f64> {
    let k = cam.intrinsics;
    let (u, v) = ((i as u32 % k.width_px) as f64 + 0.5, (i as u32 / k.width_px) as f64 + 0.5);
    let z = frame.mm[i] as f64 * 1e-3;
    cam.pose.to_robot(&Vector3::new((u - k.cx_px) / k.fx_px * z, (v - k.cy_px) / k.fy_px * z, z))
}

#[test]
fn the_robot_is_not_its_own_obstacle() {
    let cam = camera();
    let params = DepthParams::default();
    let margin = params.self_margin_m;
    let mut pipe = DepthPipeline::new(cam, params).expect("pipeline");
    let (noisy, labels) = render_depth(&cam, &scene(BOX_AT, 1.5, 3));
    let (exact, _) = render_depth(&cam, &scene(BOX_AT, 0.0, 3));
    let reported = pipe.process(&noisy, 1, &arm()).expect("frame").obstacles.len();
    let classes = pipe.pixel_classes();
    let robot_px: Vec<usize> =
        (0..labels.len()).filter(|&i| labels[i] == label::ROBOT && classes[i] != PixelClass::Cropped).collect();
    let removed = robot_px.iter().filter(|&&i| classes[i] == PixelClass::Robot).count();
    let frac = removed as f64 / robot_px.len() as f64;
    assert!(robot_px.len() > 5000, "the arm covers {} px", robot_px.len());
    assert!(frac >= 0.99, "self-filter removed {removed} of {} robot points ({:.2} %)", robot_px.len(), frac * 100.0);
    // No obstacle point farther than the margin from the arm was removed (1 mm of slack for
    // the millimetre rounding of the frame).
    let arm = arm();
    let mut wrongly = 0;
    for i in (0..labels.len()).filter(|&i| labels[i] >= label::SOLID) {
        let p = point(&cam, &exact, i);
        let clear = arm.iter().map(|c| c.segment_distance(&p) - c.radius_m).fold(f64::INFINITY, f64::min);
        if clear > margin + 0.001 + 1.5e-3 * 4.0 && classes[i] == PixelClass::Robot {
            wrongly += 1;
        }
    }
    assert_eq!(wrongly, 0, "obstacle points beyond the margin were taken for the robot");
    // And no reported obstacle is the arm.
    assert_eq!(reported, 3, "three objects, the arm not among them");
    eprintln!("self-filter: {removed} of {} robot points removed ({:.2} %)", robot_px.len(), frac * 100.0);
}

#[test]
fn clusters_match_the_rendered_objects() {
    let cam = camera();
    for shape in [ClusterShape::Box, ClusterShape::Sphere, ClusterShape::Hull] {
        let mut pipe = DepthPipeline::new(cam, DepthParams { shape, ..DepthParams::default() }).expect("pipeline");
        let (frame, _) = render_depth(&cam, &scene(BOX_AT, 1.5, 4));
        let out = pipe.process(&frame, 1, &arm()).expect("frame");
        assert_eq!(out.obstacles.len(), 3, "{shape:?}: {:#?}", out.obstacles);
        for (truth, size) in [(Vector3::new(0.5, 0.45, 0.5), 0.1), (NEAR_ARM, 0.05), (BOX_AT, 0.1)] {
            let o = out
                .obstacles
                .iter()
                .min_by(|a, b| {
                    let da = (Vector3::from(a.position_m) - truth).norm();
                    da.total_cmp(&(Vector3::from(b.position_m) - truth).norm())
                })
                .expect("obstacle");
            let c = Vector3::from(o.position_m);
            // The camera sees the front half: the centre is within the object's size.
            assert!((c - truth).norm() < 0.6 * size, "{shape:?}: centre {c:?} for {truth:?}");
            match &o.shape {
                ShapeMsg::Box { half_extents_m } => {
                    // The box covers the object's visible extent (within a voxel).
                    assert!(
                        half_extents_m.iter().all(|&h| (0.4 * size..2.5 * size).contains(&h)),
                        "{half_extents_m:?}"
                    );
                }
                ShapeMsg::Sphere { radius_m } => assert!((0.8 * size..2.5 * size).contains(radius_m), "{radius_m}"),
                ShapeMsg::Hull { points_m } => assert!(points_m.len() >= 8, "{} hull points", points_m.len()),
                s => panic!("unexpected {s:?}"),
            }
        }
    }
}

#[test]
fn a_moving_box_keeps_its_id_and_its_velocity() {
    let cam = camera();
    let mut pipe = DepthPipeline::new(cam, DepthParams::default()).expect("pipeline");
    let v = Vector3::new(0.0, 0.3, 0.0);
    let mut late = Vec::new();
    // The id of the obstacle nearest each object, from the first frame on.
    let mut ids: Option<Vec<u32>> = None;
    let mut fragments = 0;
    for k in 0..40u64 {
        let t = k as f64 / 30.0;
        let box_now = BOX_AT + v * t;
        let (frame, _) = render_depth(&cam, &scene(box_now, 1.5, 10 + k));
        let out = pipe.process(&frame, (t * 1e9) as u64 + 1, &arm()).expect("frame");
        let truth = [Vector3::new(0.5, 0.45, 0.5), NEAR_ARM, box_now];
        let nearest: Vec<&protocol::ObstacleMsg> = truth
            .iter()
            .map(|p| {
                let d = |o: &&protocol::ObstacleMsg| (Vector3::from(o.position_m) - p).norm();
                out.obstacles.iter().min_by(|a, b| d(a).total_cmp(&d(b))).expect("an obstacle")
            })
            .collect();
        let now: Vec<u32> = nearest.iter().map(|o| o.id).collect();
        assert_eq!(*ids.get_or_insert(now.clone()), now, "an object changed its id at frame {k}");
        // Anything else would be a piece of an object the ball hides in part from the camera:
        // never away from the objects.
        for o in out.obstacles.iter().filter(|o| !now.contains(&o.id)) {
            fragments += 1;
            let gap = truth.iter().map(|p| (Vector3::from(o.position_m) - p).norm()).fold(f64::INFINITY, f64::min);
            assert!(gap < 0.15, "frame {k}: obstacle {} at {:?} is none of the objects", o.id, o.position_m);
        }
        if k >= 20 {
            late.push(Vector3::from(nearest[2].velocity_m_s));
        }
    }
    // Pieces of a partly hidden object are merged into it (their swept volumes overlap).
    assert_eq!(fragments, 0, "an occluded object was reported in pieces");
    // The camera sees other faces of the box as it passes, so its visible centroid does not
    // move exactly with it: stated tolerance 0.05 m/s on the mean of the last 20 frames
    // (a sixth of the speed), 0.1 m/s on each.
    let mean = late.iter().sum::<Vector3<f64>>() / late.len() as f64;
    let worst = late.iter().map(|w| (w - v).norm()).fold(0.0, f64::max);
    assert!((mean - v).norm() < 0.05, "box velocity {mean:?} on average, moving at {v:?}");
    assert!(worst < 0.1, "box velocity off by up to {worst} m/s");
    eprintln!("box velocity: mean {mean:?}, worst error {worst:.3} m/s");
}

#[test]
fn bad_depth_frames_are_refused() {
    let cam = camera();
    let mut pipe = DepthPipeline::new(cam, DepthParams::default()).expect("pipeline");
    let zeros = DepthFrame::new(640, 480, vec![0; 640 * 480]).expect("frame");
    let e = pipe.process(&zeros, 1, &[]).expect_err("no reading");
    assert!(e.to_string().contains("no reading"), "{e}");
    let small = DepthFrame::new(320, 240, vec![1000; 320 * 240]).expect("frame");
    let e = pipe.process(&small, 2, &[]).expect_err("size");
    assert!(e.to_string().contains("320 × 240"), "{e}");
    let (frame, _) = render_depth(&cam, &scene(BOX_AT, 1.5, 1));
    assert_eq!(pipe.process(&frame, 3, &arm()).expect("good frame").obstacles.len(), 3);
    let bad = DepthParams { voxel_m: f64::NAN, ..DepthParams::default() };
    assert!(DepthPipeline::new(cam, bad).expect_err("NaN").contains("voxel_m = NaN"));
}

#[test]
fn two_bands_of_rows_give_what_one_scan_gives() {
    let cam = camera();
    let (frame, _) = render_depth(&cam, &scene(BOX_AT, 1.5, 5));
    for stride_px in [1, 3] {
        let params = DepthParams { stride_px, ..DepthParams::default() };
        let mut one = DepthPipeline::new(cam, params.clone()).expect("pipeline").with_threads(1);
        let mut two = DepthPipeline::new(cam, params).expect("pipeline").with_threads(2);
        let a = one.process(&frame, 1, &arm()).expect("frame").clone();
        let b = two.process(&frame, 1, &arm()).expect("frame").clone();
        assert_eq!((a.points, a.in_crop, a.robot), (b.points, b.in_crop, b.robot), "stride {stride_px}");
        assert!(a.points > 100_000 / (stride_px * stride_px) as usize, "{} points", a.points);
        assert_eq!(one.pixel_classes(), two.pixel_classes(), "stride {stride_px}");
        assert_eq!(a.labels, b.labels, "stride {stride_px}");
        assert_eq!(a.cloud_m.len(), b.cloud_m.len());
        for (p, q) in a.cloud_m.iter().zip(&b.cloud_m) {
            assert!((0..3).all(|i| (p[i] - q[i]).abs() < 1e-6), "voxel {p:?} against {q:?}");
        }
        assert_eq!(a.obstacles.len(), 3);
        for (o, q) in a.obstacles.iter().zip(&b.obstacles) {
            assert_eq!(o.id, q.id);
            let d = (Vector3::from(o.position_m) - Vector3::from(q.position_m)).norm();
            assert!(d < 1e-9, "obstacle {} moved {d} m", o.id);
        }
    }
}
