//! The camera paths end to end, with the real binaries: `veer calibrate` on a rendered
//! calibration image with colour markers (and its refusals), and a scenario whose obstacle
//! comes from a simulated depth camera run in lockstep across the bus, giving the metrics
//! of the in-process run bit for bit (perception waits for every arm's state of a step, so
//! the self-filter sees the same arms).

use crate::common;
use crate::common::shared;
use nalgebra::Vector3;
use vision::render::{Disc, TableScene, render_table};
use vision::{Calibration, Camera, CameraPose, Intrinsics};

#[test]
fn veer_calibrate_fits_the_markers_of_a_calibration_image() {
    let _machine = shared();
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
    let _machine = shared();
    let (bus, inproc) = common::lockstep_and_in_process("dual-lwr-depth", &common::tmp("vision", "lockstep"));
    assert_eq!(bus, inproc, "lockstep over the bus and the in-process run differ");
    assert_eq!(inproc["perceived_obstacles_max"], 1, "{inproc}");
}

#[test]
fn recorded_frames_with_bad_files_drive_the_cell_and_their_end_stops_the_task() {
    let _machine = shared();
    let dir = common::tmp("vision", "frames");
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    // Forty frames of the Fig. 19 table (1.33 s at 30 frames/s), as the simulated camera
    // renders them; frame 5 is a truncated JPEG, frame 8 of the wrong size.
    let name = "fig19-vf-3-camera";
    let s = scenario::catalog::load(name).unwrap();
    let setup = scenario::build(&s).unwrap();
    let cam = perception::CameraCell::of(s.camera.as_ref().unwrap(), &setup.models).unwrap();
    let truth = perception::Scene::of(&s, &setup).unwrap().script(0.0);
    let perception::Frame::Color(img) = cam.render(&truth) else { panic!("a colour camera") };
    for k in 0..40 {
        match k {
            5 => {
                let jpeg = vision::frame::encode_jpeg(&img, 90).unwrap();
                std::fs::write(frames.join("frame-0005.jpg"), &jpeg[..jpeg.len() / 2]).unwrap();
            }
            8 => image::RgbImage::new(320, 240).save(frames.join("frame-0008.png")).unwrap(),
            _ => img.save(frames.join(format!("frame-{k:04}.png"))).unwrap(),
        }
    }
    let ep = format!("tcp/127.0.0.1:{}", common::free_port());
    let fr = frames.to_str().unwrap();
    let _c = common::spawn(&["control", "--scenario", name, "--lockstep", "--connect", &ep], &dir.join("control.log"));
    let mut p = common::spawn(
        &["perceive", "--scenario", name, "--lockstep", "--connect", &ep, "--frames", fr],
        &dir.join("perceive.log"),
    );
    let m = sim_metrics(&["--scenario", name, "--lockstep", "--listen", &ep], &dir.join("out"));
    assert!(m["min_distance_m"].as_f64().unwrap() > 0.0, "{m}");
    assert_eq!(m["perceived_obstacles_max"], 3, "{m}");
    std::thread::sleep(std::time::Duration::from_millis(300));
    common::interrupt(&mut p, std::time::Duration::from_secs(10));
    let plog = common::plain(&dir.join("perceive.log"));
    assert!(plog.contains("frame-0005.jpg: JPEG of") && plog.contains("is truncated"), "{plog}");
    assert!(plog.contains("frames ended"), "{plog}");
    assert!(plog.contains("frames=38 frames_dropped=2"), "{plog}");
    let clog = common::plain(&dir.join("control.log"));
    assert!(clog.contains("perception is stale: task stopped"), "{clog}");
}

#[test]
fn the_camera_stream_is_on_the_bus_and_recorded() {
    let _machine = shared();
    use common::{connect, free_port, interrupt, runtime, spawn, wait_alive};
    let dir = common::tmp("vision", "record");
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let file = dir.join("camera.mcap");
    let name = "fig19-vf-3-camera";
    let cell = format!("v{port}");
    let _router = spawn(&["router", "--listen", &ep], &dir.join("router.log"));
    let mut rec = spawn(
        &["record", "perception/camera/**", "-o", file.to_str().unwrap(), "--connect", &ep, "--cell", &cell],
        &dir.join("record.log"),
    );
    let _c = spawn(
        &["control", "--scenario", name, "--lockstep", "--connect", &ep, "--cell", &cell],
        &dir.join("control.log"),
    );
    let _p = spawn(
        &["perceive", "--scenario", name, "--lockstep", "--connect", &ep, "--cell", &cell],
        &dir.join("perceive.log"),
    );
    runtime().block_on(async {
        let bus = connect(port, &cell).await;
        for s in ["record", "control", "perceive"] {
            wait_alive(&bus, s).await;
        }
    });
    let cell_args = ["--scenario", name, "--lockstep", "--duration-s", "1", "--connect", &ep, "--cell", &cell];
    sim_metrics(&cell_args, &dir.join("out"));
    std::thread::sleep(std::time::Duration::from_millis(500));
    assert!(interrupt(&mut rec, std::time::Duration::from_secs(10)).success());
    let bytes = std::fs::read(&file).unwrap();
    let (mut images, mut detections) = (Vec::new(), Vec::new());
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        match m.channel.topic.rsplit('/').next() {
            Some("image") => {
                // In Foxglove's schema, so that Foxglove and Rerun show the frames.
                let schema = m.channel.schema.as_ref().unwrap();
                assert_eq!((schema.name.as_str(), schema.encoding.as_str()), ("foxglove.CompressedImage", "protobuf"));
                assert_eq!(m.channel.message_encoding, "protobuf");
                images.push(protocol::foxglove::decode_image(&schema.name, &m.data).unwrap());
            }
            Some("detections") => detections.push(protocol::decode::<protocol::CameraDetections>(&m.data).unwrap()),
            other => panic!("unexpected channel {other:?}"),
        }
    }
    // One second of cell time: 30 frames; images at most 5 a second.
    assert!((29..=31).contains(&detections.len()), "{} detections", detections.len());
    assert!((4..=6).contains(&images.len()), "{} images", images.len());
    let img = &images[images.len() - 1];
    assert_eq!(img.encoding, protocol::ImageEncoding::Jpeg);
    let decoded = vision::frame::decode_color("recorded", &img.data).unwrap();
    assert_eq!(decoded.dimensions(), (640, 480));
    let last = detections.last().unwrap();
    assert_eq!(last.blobs.len(), 3, "{:?}", last.blobs);
    assert!(last.blobs.iter().all(|b| b.id.is_some()), "every blob is a reported obstacle: {:?}", last.blobs);
    assert_eq!(last.dropped, 0);

    // veer's reader gives the frames back as veer's messages (what `veer replay` publishes).
    let recorded = recording::read(&file, recording::Strictness::Strict).unwrap();
    let back: Vec<protocol::CameraImage> = recorded
        .messages
        .iter()
        .filter(|r| r.type_name == "veer.CameraImage")
        .map(|r| protocol::decode(&r.bytes).unwrap())
        .collect();
    assert_eq!(back, images);

    // Rerun's MCAP importer reads them as images: one EncodedImage per frame.
    if common::have_rerun() {
        let rrd = dir.join("camera.rrd");
        let out = common::rerun().args(["mcap", "convert"]).arg(&file).arg("-o").arg(&rrd).output().unwrap();
        assert!(out.status.success(), "rerun mcap convert: {}", String::from_utf8_lossy(&out.stderr));
        let out = common::rerun().args(["rrd", "print"]).arg(&rrd).output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        let rows: usize = text
            .lines()
            .filter(|l| l.contains("/perception/camera/image - ") && l.contains("EncodedImage:blob"))
            .map(|l| l.split(" with ").nth(1).and_then(|r| r.split(' ').next()).unwrap().parse::<usize>().unwrap())
            .sum();
        assert_eq!(rows, images.len(), "{text}");
    }

    // The recording as the camera: its frames through the pipeline, in lockstep, at their
    // recorded times; after the last the task stops (stale perception).
    let ep2 = format!("tcp/127.0.0.1:{}", free_port());
    let _c2 = spawn(&["control", "--scenario", name, "--lockstep", "--connect", &ep2], &dir.join("control2.log"));
    let mut p2 = spawn(
        &["perceive", "--scenario", name, "--lockstep", "--connect", &ep2, "--frames", file.to_str().unwrap()],
        &dir.join("perceive2.log"),
    );
    let m =
        sim_metrics(&["--scenario", name, "--lockstep", "--duration-s", "1.5", "--listen", &ep2], &dir.join("out2"));
    std::thread::sleep(std::time::Duration::from_millis(300));
    interrupt(&mut p2, std::time::Duration::from_secs(10));
    assert_eq!(m["perceived_obstacles_max"], 3, "{m}");
    let plog = common::plain(&dir.join("perceive2.log"));
    let n = images.len();
    assert!(
        plog.contains("obstacle camera plays a recording") && plog.contains(&format!(" frames={n} topic=")),
        "{plog}"
    );
    assert!(plog.contains(&format!("the last of the recording's {n} frames was shown")), "{plog}");
    let clog = common::plain(&dir.join("control2.log"));
    assert!(clog.contains("perception is stale: task stopped"), "{clog}");
}

/// `veer sim ARGS --out OUT`, quiet, to its end; its metrics.
fn sim_metrics(args: &[&str], out: &std::path::Path) -> serde_json::Value {
    let st = common::veer()
        .arg("sim")
        .args(args)
        .arg("--out")
        .arg(out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(st.success(), "the simulator failed: {args:?}");
    serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap()
}

/// A table calibration of the scenario's own camera, saved where the test wants it.
fn calibration_of(name: &str, path: &std::path::Path) {
    let s = scenario::catalog::load(name).unwrap();
    let spec = s.camera.unwrap();
    let corners = [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]];
    let cal = Calibration::of_camera(&spec.camera, spec.table_z_m, corners).unwrap();
    std::fs::write(path, cal.to_toml()).unwrap();
}

/// `veer perceive` with a live camera flag: its failure (there is no device here), plainly.
fn perceive_fails(args: &[&str]) -> String {
    let out = common::veer().arg("perceive").args(args).output().unwrap();
    assert!(!out.status.success(), "{args:?} should fail without a device");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn a_live_camera_that_is_not_there_is_named() {
    let _machine = shared();
    let dir = common::tmp("vision", "live");
    let cal = dir.join("cal.toml");
    calibration_of("fig15-camera", &cal);
    let cal = cal.to_str().unwrap();
    let missing =
        perceive_fails(&["--scenario", "fig15-camera", "--webcam", "/dev/video-veer-none", "--calibration", cal]);
    let depth = perceive_fails(&["--scenario", "dual-lwr-depth", "--kinect", "0"]);
    if cfg!(feature = "webcam") {
        assert!(missing.contains("cannot open the webcam /dev/video-veer-none: No such file"), "{missing}");
        // A device file that is no camera.
        let null = perceive_fails(&["--scenario", "fig15-camera", "--webcam", "/dev/null", "--calibration", cal]);
        assert!(null.contains("/dev/null is no V4L2 video device"), "{null}");
    } else {
        assert!(missing.contains("built without webcams"), "{missing}");
    }
    if cfg!(feature = "kinect") {
        assert!(depth.contains("--kinect 0: "), "{depth}");
        assert!(depth.contains("no Kinect #0") || depth.contains("libfreenect cannot start"), "{depth}");
    } else {
        assert!(depth.contains("built without the Kinect"), "{depth}");
    }
    // The flags' own mistakes, before any device is tried.
    let no_cal = perceive_fails(&["--scenario", "fig15-camera", "--webcam", "/dev/video0"]);
    assert!(no_cal.contains("needs --calibration"), "{no_cal}");
    let kind = perceive_fails(&["--scenario", "fig15-camera", "--kinect", "0"]);
    assert!(kind.contains("--kinect is a depth camera"), "{kind}");
    let two = perceive_fails(&["--scenario", "fig15-camera", "--kinect", "0", "--webcam", "/dev/video0"]);
    assert!(two.contains("give one"), "{two}");
}
