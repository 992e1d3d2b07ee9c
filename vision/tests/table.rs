//! Ground truth for the webcam path: rendered frames of a table with discs at known places,
//! through a known camera with noise, blur, uneven lighting and an arm over the table; the
//! obstacles the pipeline reports are checked against the discs (positions within 5 mm on
//! the table, stable ids, velocities), and bad frames are refused with a clear error.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use nalgebra::Vector3;
use vision::calibration::{CalibrationInput, CalibrationPoint};
use vision::render::{Disc, TableScene, render_table};
use vision::{Calibration, Camera, CameraPose, Capsule, Intrinsics, TableParams, TablePipeline};

const TABLE_Z_M: f64 = -0.05;
const RED: [u8; 3] = [210, 35, 30];
const GREEN: [u8; 3] = [40, 170, 60];
const BLUE: [u8; 3] = [35, 70, 200];
const YELLOW: [u8; 3] = [225, 200, 40];

fn camera() -> Camera {
    // Above the lab arm's workspace, tilted: perspective matters.
    let pose = CameraPose::look_at(Vector3::new(0.1, -0.45, 1.1), Vector3::new(0.2, -0.15, TABLE_Z_M), Vector3::x())
        .expect("pose");
    Camera { intrinsics: Intrinsics::WEBCAM_VGA, pose }
}

fn calibration(cam: &Camera) -> Calibration {
    Calibration::of_camera(cam, TABLE_Z_M, [[-0.3, -0.6], [0.7, -0.6], [0.7, 0.3], [-0.3, 0.3]]).expect("calibration")
}

fn discs() -> Vec<Disc> {
    vec![
        Disc { center_m: [0.25, -0.36], radius_m: 0.02, rgb: RED },
        Disc { center_m: [-0.08, -0.22], radius_m: 0.025, rgb: GREEN },
        Disc { center_m: [0.45, -0.3], radius_m: 0.03, rgb: BLUE },
        Disc { center_m: [0.3, 0.05], radius_m: 0.02, rgb: YELLOW },
    ]
}

fn scene(discs: Vec<Disc>, seed: u64) -> TableScene {
    let mut s = TableScene::new(TABLE_Z_M);
    s.discs = discs;
    s.effects.seed = seed;
    s
}

/// The reported obstacle nearest to `p`, and its distance on the table (m).
fn nearest(obstacles: &[protocol::ObstacleMsg], p: [f64; 2]) -> (&protocol::ObstacleMsg, f64) {
    obstacles
        .iter()
        .map(|o| (o, ((o.position_m[0] - p[0]).powi(2) + (o.position_m[1] - p[1]).powi(2)).sqrt()))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .expect("an obstacle")
}

fn radius(o: &protocol::ObstacleMsg) -> f64 {
    match o.shape {
        protocol::ShapeMsg::Sphere { radius_m } => radius_m,
        _ => panic!("sphere expected"),
    }
}

#[test]
fn discs_are_found_within_5_mm_under_noise_blur_and_uneven_light() {
    let cam = camera();
    let mut pipe = TablePipeline::new(TableParams::default(), calibration(&cam)).expect("pipeline");
    let mut worst = 0.0f64;
    for k in 0..3u64 {
        let img = render_table(&cam, &scene(discs(), k + 1));
        let out = pipe.process(&img, k * 33_000_000 + 1).expect("frame");
        if k == 0 {
            assert!(out.obstacles.is_empty(), "a track is reported from its second frame");
            continue;
        }
        assert_eq!(out.obstacles.len(), 4, "{:?}", out.obstacles);
        for d in discs() {
            let (o, e) = nearest(&out.obstacles, d.center_m);
            worst = worst.max(e);
            assert!(e < 0.005, "disc at {:?}: reported {:?}, {:.2} mm off", d.center_m, o.position_m, e * 1e3);
            assert!((radius(o) - d.radius_m).abs() < 0.003, "radius {} for {}", radius(o), d.radius_m);
            assert!((o.position_m[2] - TABLE_Z_M).abs() < 1e-12);
        }
    }
    eprintln!("worst position error {:.2} mm", worst * 1e3);
}

#[test]
fn an_arm_over_a_disc_does_not_move_it() {
    let cam = camera();
    let mut pipe = TablePipeline::new(TableParams::default(), calibration(&cam)).expect("pipeline");
    // The arm's link slides over the blue disc, covering up to about a third of it.
    let mut ids = None;
    for k in 0..12u64 {
        let mut s = scene(discs(), 10 + k);
        let y = -0.24 - 0.004 * k as f64;
        s.occluders.push(Capsule { a_m: Vector3::new(0.0, y, 0.0), b_m: Vector3::new(0.6, y, 0.0), radius_m: 0.02 });
        let img = render_table(&cam, &s);
        let out = pipe.process(&img, k * 33_000_000 + 1).expect("frame");
        if k == 0 {
            continue;
        }
        let now: Vec<u32> = out.obstacles.iter().map(|o| o.id).collect();
        assert_eq!(*ids.get_or_insert(now.clone()), now, "ids changed at frame {k}");
        for d in discs() {
            let (o, e) = nearest(&out.obstacles, d.center_m);
            assert!(
                e < 0.005,
                "frame {k}: disc {:?} reported at {:?}, {:.2} mm off",
                d.center_m,
                o.position_m,
                e * 1e3
            );
        }
    }
}

#[test]
fn a_moving_disc_keeps_its_id_and_its_velocity_is_measured() {
    let cam = camera();
    let mut pipe = TablePipeline::new(TableParams::default(), calibration(&cam)).expect("pipeline");
    let v = [0.12, 0.05];
    let (rate_hz, frames) = (30.0, 45u64);
    let mut first_ids: Option<Vec<u32>> = None;
    let mut errs = Vec::new();
    for k in 0..frames {
        let t = k as f64 / rate_hz;
        let mut d = discs();
        d[0].center_m = [0.1 + v[0] * t, -0.4 + v[1] * t];
        let img = render_table(&cam, &scene(d.clone(), 100 + k));
        let out = pipe.process(&img, (t * 1e9) as u64 + 1).expect("frame");
        if k == 0 {
            continue;
        }
        let mut ids: Vec<u32> = out.obstacles.iter().map(|o| o.id).collect();
        ids.sort_unstable();
        assert_eq!(*first_ids.get_or_insert(ids.clone()), ids, "ids changed at frame {k}");
        let (o, e) = nearest(&out.obstacles, d[0].center_m);
        if t > 0.5 {
            // After half a second the filter has settled.
            assert!(e < 0.005, "frame {k}: moving disc {:.2} mm off", e * 1e3);
            let ev = ((o.velocity_m_s[0] - v[0]).powi(2) + (o.velocity_m_s[1] - v[1]).powi(2)).sqrt();
            errs.push(ev);
        }
        for s in &d[1..] {
            let (o, _) = nearest(&out.obstacles, s.center_m);
            assert!(o.velocity_m_s.iter().all(|x| x.abs() < 0.03), "static disc moving at {:?}", o.velocity_m_s);
        }
    }
    let worst = errs.iter().copied().fold(0.0, f64::max);
    // Stated tolerance: 0.02 m/s (a sixth of the speed) on 30 Hz frames with 2 mm pixels.
    assert!(worst < 0.02, "velocity error up to {worst:.4} m/s");
    eprintln!("velocity error ≤ {:.4} m/s over {} frames", worst, errs.len());
}

#[test]
fn markers_calibrate_the_table_and_the_calibration_finds_the_discs() {
    let cam = camera();
    // Four markers of different colours at known table points, in one calibration image.
    let marks = [([-0.2, -0.55], RED), ([0.6, -0.55], GREEN), ([0.6, 0.2], BLUE), ([-0.2, 0.2], YELLOW)];
    let img = render_table(
        &cam,
        &scene(marks.iter().map(|(c, rgb)| Disc { center_m: *c, radius_m: 0.015, rgb: *rgb }).collect(), 5),
    );
    let input = CalibrationInput {
        table_z_m: TABLE_Z_M,
        image_size_px: None,
        points: ["red", "green", "blue", "yellow"]
            .iter()
            .zip(&marks)
            .map(|(m, (c, _))| CalibrationPoint { pixel_px: None, marker: Some((*m).into()), table_m: *c })
            .collect(),
        classes: Vec::new(),
    };
    let cal = input.solve(Some(&img)).expect("calibration");
    assert!(cal.reprojection_rms_px < 0.5, "{cal:?}");
    assert_eq!(cal.image_size_px, Some([640, 480]));
    // The saved file reads back the same.
    let back: Calibration = toml::from_str(&cal.to_toml()).expect("toml");
    assert_eq!(back.points, 4);
    let mut pipe = TablePipeline::new(TableParams::default(), back).expect("pipeline");
    for k in 0..2 {
        let out = pipe.process(&render_table(&cam, &scene(discs(), 50 + k)), k + 1).expect("frame");
        if k == 1 {
            for d in discs() {
                let (_, e) = nearest(&out.obstacles, d.center_m);
                assert!(e < 0.005, "{:?}: {:.2} mm off", d.center_m, e * 1e3);
            }
        }
    }
}

#[test]
fn bad_frames_are_refused_with_the_reason() {
    let cam = camera();
    let mut pipe = TablePipeline::new(TableParams::default(), calibration(&cam)).expect("pipeline");
    let small = image::RgbImage::new(320, 240);
    let e = pipe.process(&small, 1).expect_err("wrong size");
    assert!(e.to_string().contains("320 × 240 px, the camera is configured for 640 × 480"), "{e}");
    let img = render_table(&cam, &scene(discs(), 1));
    pipe.process(&img, 10).expect("frame");
    let e = pipe.process(&img, 10).expect_err("same stamp");
    assert!(e.to_string().contains("not after"), "{e}");
    // The pipeline goes on after refusing.
    pipe.process(&img, 20).expect("next frame");
    // A marker point without an image, and a clicked point that is also a marker.
    let mut input = CalibrationInput {
        table_z_m: 0.0,
        image_size_px: None,
        points: vec![CalibrationPoint { pixel_px: None, marker: Some("red".into()), table_m: [0.0, 0.0] }],
        classes: Vec::new(),
    };
    assert!(input.solve(None).expect_err("no image").to_string().contains("--image"));
    input.points[0].pixel_px = Some([1.0, 2.0]);
    assert!(input.solve(None).expect_err("both").to_string().contains("exactly one"));
}

#[test]
fn two_bands_of_rows_find_the_blobs_one_pass_finds() {
    use vision::color::{BlobDetector, BlobParams, ColorClass};
    // A rendered table, and a red disc drawn across the middle row, where the bands meet.
    let cam = camera();
    let mut img = render_table(&cam, &scene(discs(), 7));
    for (u, v, p) in img.enumerate_pixels_mut() {
        if (u as f64 - 320.0).hypot(v as f64 - 240.0) < 40.0 {
            p.0 = RED;
        }
    }
    let detect = |threads| {
        let mut d = BlobDetector::new(ColorClass::defaults(), BlobParams::default()).expect("detector");
        d = d.with_threads(threads);
        let mut blobs = Vec::new();
        d.detect(&img, None, &mut blobs);
        blobs
    };
    let (one, two) = (detect(1), detect(2));
    assert_eq!(one, two);
    assert!(one.len() >= 5, "{one:?}");
    assert!(one.iter().any(|b| b.bounds_px[1] < 240 && b.bounds_px[3] >= 240), "no blob spans the bands: {one:?}");
}
