//! The camera paths end to end, with the real binaries: `veer calibrate` on a rendered
//! calibration image with colour markers (and its refusals), and a scenario whose obstacle
//! comes from a simulated depth camera run in lockstep across the bus, giving the metrics
//! of the in-process run bit for bit (perception waits for every arm's state of a step, so
//! the self-filter sees the same arms).

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

mod common;

use nalgebra::Vector3;
use vision::render::{Disc, TableScene, render_table};
use vision::{Calibration, Camera, CameraPose, Intrinsics};

#[test]
fn veer_calibrate_fits_the_markers_of_a_calibration_image() {
    let dir = common::tmp("vision", "calibrate");
    let pose = CameraPose::look_at(Vector3::new(0.1, -0.45, 1.1), Vector3::new(0.2, -0.15, 0.0), Vector3::x()).unwrap();
    let cam = Camera { intrinsics: Intrinsics::WEBCAM_VGA, pose };
    let marks = [
        ([-0.2, -0.55], [210, 35, 30]),
        ([0.6, -0.55], [40, 170, 60]),
        ([0.6, 0.2], [35, 70, 200]),
        ([-0.2, 0.2], [225, 200, 40]),
    ];
    let mut scene = TableScene::new(0.0);
    scene.discs = marks.iter().map(|(c, rgb)| Disc { center_m: *c, radius_m: 0.015, rgb: *rgb }).collect();
    let img = render_table(&cam, &scene);
    img.save(dir.join("calib.png")).unwrap();
    let mut points = String::from("table_z_m = 0.0\n");
    for (name, (c, _)) in ["red", "green", "blue", "yellow"].iter().zip(&marks) {
        points += &format!("\n[[points]]\nmarker = \"{name}\"\ntable_m = [{}, {}]\n", c[0], c[1]);
    }
    std::fs::write(dir.join("points.toml"), &points).unwrap();
    let out = common::veer()
        .arg("calibrate")
        .arg(dir.join("points.toml"))
        .arg("--image")
        .arg(dir.join("calib.png"))
        .arg("--out")
        .arg(dir.join("cal.toml"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("reprojection error"), "{stdout}");
    let cal = Calibration::load(&dir.join("cal.toml")).unwrap();
    assert!(cal.reprojection_rms_px < 0.5, "{cal:?}");
    // The saved map takes the image of a table point back to it.
    let p = [0.3, -0.1];
    let px = cam.project(&Vector3::new(p[0], p[1], 0.0)).unwrap();
    let q = cal.homography.map(px).unwrap();
    assert!(((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt() < 0.002, "{q:?}");

    // Three points: refused with the reason, exit code 2, nothing written.
    let three: String = points.split("\n[[points]]").take(4).collect::<Vec<_>>().join("\n[[points]]");
    std::fs::write(dir.join("three.toml"), three).unwrap();
    let out = common::veer()
        .arg("calibrate")
        .arg(dir.join("three.toml"))
        .arg("--image")
        .arg(dir.join("calib.png"))
        .arg("--out")
        .arg(dir.join("none.toml"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("at least 4 point pairs, 3 given"), "{err}");
    assert!(!dir.join("none.toml").exists());
}

#[test]
fn a_depth_camera_scenario_runs_the_same_across_the_bus() {
    let (bus, inproc) = common::lockstep_and_in_process("dual-lwr-depth", &common::tmp("vision", "lockstep"));
    assert_eq!(bus, inproc, "lockstep over the bus and the in-process run differ");
    assert_eq!(inproc["perceived_obstacles_max"], 1, "{inproc}");
}
