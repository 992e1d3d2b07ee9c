//! `cargo bench -p vision`: one 640 × 480 frame through each pipeline — a colour frame of
//! the table with four discs → obstacles (target under 5 ms; the paper's system needed up
//! to 40 ms), and a depth frame of three objects and an arm → obstacles (target under
//! 10 ms). The frames are rendered once, outside the measured loop.

#![allow(clippy::expect_used)] // benchmark set-up on known-good inputs

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Rotation3, Vector3};
use vision::render::{DepthScene, Disc, Solid, TableScene, render_depth, render_table};
use vision::{
    Calibration, Camera, CameraPose, Capsule, DepthParams, DepthPipeline, Intrinsics, TableParams, TablePipeline,
};

fn colour(c: &mut Criterion) {
    let table_z = -0.05;
    let pose = CameraPose::look_at(Vector3::new(0.1, -0.45, 1.1), Vector3::new(0.2, -0.15, table_z), Vector3::x())
        .expect("pose");
    let cam = Camera { intrinsics: Intrinsics::WEBCAM_VGA, pose };
    let cal = Calibration::of_camera(&cam, table_z, [[-0.3, -0.6], [0.7, -0.6], [0.7, 0.3], [-0.3, 0.3]]).expect("cal");
    let mut scene = TableScene::new(table_z);
    for (i, (x, y)) in [(0.25, -0.36), (-0.08, -0.22), (0.45, -0.3), (0.3, 0.05)].into_iter().enumerate() {
        let rgb = [[210, 35, 30], [40, 170, 60], [35, 70, 200], [225, 200, 40]][i];
        scene.discs.push(Disc { center_m: [x, y], radius_m: 0.025, rgb });
    }
    scene.occluders.push(Capsule { a_m: Vector3::zeros(), b_m: Vector3::new(0.3, -0.2, 0.0), radius_m: 0.03 });
    c.bench_function("render_table_640x480", |b| b.iter(|| black_box(render_table(&cam, black_box(&scene)))));
    let mut no_blur = scene.clone();
    no_blur.effects.blur_sigma_px = 0.0;
    c.bench_function("render_table_640x480_no_blur", |b| b.iter(|| black_box(render_table(&cam, black_box(&no_blur)))));
    let img = render_table(&cam, &scene);
    // What a frame costs before the pipeline: a webcam's MJPEG frame decoded.
    let jpeg = vision::frame::encode_jpeg(&img, 90).expect("jpeg");
    c.bench_function("jpeg_decode_640x480", |b| {
        b.iter(|| black_box(vision::frame::decode_color("bench", black_box(&jpeg)).expect("decode")))
    });
    // On as many threads as the pipeline takes (two on two cores), and on one.
    for (name, threads) in [("colour_640x480_to_obstacles", 2), ("colour_640x480_to_obstacles_1_thread", 1)] {
        let mut pipe = TablePipeline::new(TableParams::default(), cal.clone()).expect("pipeline").with_threads(threads);
        let mut stamp = 0u64;
        c.bench_function(name, |b| {
            b.iter(|| {
                stamp += 1;
                black_box(pipe.process(black_box(&img), stamp).expect("frame").obstacles.len())
            })
        });
    }
}

fn depth(c: &mut Criterion) {
    let pose =
        CameraPose::look_at(Vector3::new(1.8, 0.3, 1.3), Vector3::new(0.3, 0.0, 0.45), Vector3::z()).expect("pose");
    let cam = Camera { intrinsics: Intrinsics::KINECT_V1, pose };
    let pts = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.0, 0.0, 0.31),
        Vector3::new(0.15, 0.05, 0.65),
        Vector3::new(0.35, 0.1, 0.8),
        Vector3::new(0.55, 0.05, 0.7),
        Vector3::new(0.62, 0.0, 0.6),
    ];
    let arm: Vec<Capsule> = pts.windows(2).map(|w| Capsule { a_m: w[0], b_m: w[1], radius_m: 0.07 }).collect();
    let scene = DepthScene {
        solids: vec![
            Solid::Sphere { center_m: Vector3::new(0.5, 0.45, 0.5), radius_m: 0.1 },
            Solid::Sphere { center_m: Vector3::new(0.62, -0.15, 0.55), radius_m: 0.05 },
            Solid::Box {
                center_m: Vector3::new(0.45, -0.4, 0.35),
                half_extents_m: Vector3::new(0.06, 0.08, 0.1),
                rotation: Rotation3::identity(),
            },
        ],
        robot: arm.clone(),
        floor_z_m: Some(0.0),
        noise_mm_at_1m: 1.5,
        seed: 1,
    };
    c.bench_function("render_depth_640x480", |b| b.iter(|| black_box(render_depth(&cam, black_box(&scene)))));
    let (frame, _) = render_depth(&cam, &scene);
    let png = vision::frame::encode_depth(&frame).expect("png");
    c.bench_function("png_depth_decode_640x480", |b| {
        b.iter(|| black_box(vision::frame::decode_depth("bench", black_box(&png)).expect("decode")))
    });
    for (name, threads) in [("depth_640x480_to_obstacles", 2), ("depth_640x480_to_obstacles_1_thread", 1)] {
        let mut pipe = DepthPipeline::new(cam, DepthParams::default()).expect("pipeline").with_threads(threads);
        let mut stamp = 0u64;
        c.bench_function(name, |b| {
            b.iter(|| {
                stamp += 1;
                black_box(pipe.process(black_box(&frame), stamp, &arm).expect("frame").obstacles.len())
            })
        });
    }
}

/// What handing half a frame to a second thread costs by itself: a scoped thread spawned
/// and joined.
fn spawn(c: &mut Criterion) {
    c.bench_function("scoped_thread_spawn_join", |b| {
        b.iter(|| std::thread::scope(|s| s.spawn(|| black_box(1u64)).join().unwrap_or_default()))
    });
}

criterion_group!(benches, colour, depth, spawn);
criterion_main!(benches);
