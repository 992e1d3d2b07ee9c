//! The wire format: golden bytes derived from the postcard specification (varint
//! integers, little-endian f64, enum variants as varint indices, sequences length-prefixed),
//! round trips, and rejection of bad payloads.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use protocol::*;

fn f64le(x: f64) -> Vec<u8> {
    x.to_le_bytes().to_vec()
}

#[test]
fn arm_command_golden_bytes() {
    let cmd = ArmCommand {
        version: SCHEMA_VERSION,
        seq: 7,
        stamp_ns: 1000,
        mode: CommandMode::Velocity,
        values: vec![0.5, -1.0],
    };
    let mut want = vec![0x06, 0x07, 0xE8, 0x07, 0x00, 0x02];
    want.extend(f64le(0.5));
    want.extend(f64le(-1.0));
    assert_eq!(encode(&cmd), want);
    assert_eq!(decode::<ArmCommand>(&want).unwrap(), cmd);
}

#[test]
fn arm_state_golden_bytes() {
    let s = ArmState {
        version: SCHEMA_VERSION,
        seq: 3,
        stamp_ns: 5,
        q_rad: vec![1.0],
        qd_rad_s: vec![0.0],
        tau_nm: vec![2.0],
        bumpers: vec![[true, false]],
        contact_points_m: vec![[0.0, 0.0, 0.0]],
        held: false,
    };
    let mut want = vec![0x06, 0x03, 0x05, 0x01];
    want.extend(f64le(1.0));
    want.push(0x01);
    want.extend(f64le(0.0));
    want.push(0x01);
    want.extend(f64le(2.0));
    want.extend([0x01, 0x01, 0x00, 0x01]);
    want.extend([0u8; 24]);
    want.push(0x00);
    assert_eq!(encode(&s), want);
    assert_eq!(decode::<ArmState>(&want).unwrap(), s);
}

#[test]
fn obstacle_set_golden_bytes() {
    let o = ObstacleSet::new(
        2,
        "sc",
        vec![ObstacleMsg {
            id: 9,
            shape: ShapeMsg::Capsule { half_length_m: 0.25, radius_m: 0.5 },
            position_m: [1.0, 0.0, 0.0],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            velocity_m_s: [0.0, 0.0, 0.0],
        }],
    );
    // version 6, stamp 2, sent 2, source "sc", one obstacle: id 9, capsule = variant 1.
    let mut want = vec![0x06, 0x02, 0x02, 0x02, b's', b'c', 0x01, 0x09, 0x01];
    want.extend(f64le(0.25));
    want.extend(f64le(0.5));
    for x in [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0] {
        want.extend(f64le(x));
    }
    assert_eq!(encode(&o), want);
    assert_eq!(decode::<ObstacleSet>(&want).unwrap(), o);
}

#[test]
fn controller_status_golden_bytes() {
    let point = |avoided| CriticalPointMsg {
        link: 2,
        avoided,
        distance_m: 0.5,
        point_robot_m: [0.0; 3],
        point_other_m: [0.0; 3],
        activation: 1.0,
        alpha_h: 0.0,
        virtual_force_n: [0.0; 3],
    };
    let st = ControllerStatus {
        version: SCHEMA_VERSION,
        seq: 1,
        stamp_ns: 2,
        method: Method::Vf,
        params_rev: 3,
        critical: vec![
            point(Avoided::Obstacle { id: 300 }),
            point(Avoided::ArmLink { arm: 0, link: 4 }),
            point(Avoided::Bumper { side: 1 }),
        ],
        min_distance_m: 0.5,
        tracking_error: 0.0,
        aborted: true,
        stale_perception: false,
        compute_time_ns: 7,
        dropped: vec![],
        obstacles: 2,
        obstacles_stamp_ns: 9,
        solver_failures: 4,
    };
    // version 6, seq 1, stamp 2, method VF = variant 5, params_rev 3, three critical points.
    let mut want = vec![0x06, 0x01, 0x02, 0x05, 0x03, 0x03];
    // Each point: link 2, the avoided body (variant index, then its fields), then the numbers.
    for avoided in [vec![0x00, 0xAC, 0x02], vec![0x01, 0x00, 0x04], vec![0x02, 0x01]] {
        want.push(0x02);
        want.extend(avoided);
        want.extend(f64le(0.5));
        want.extend([0u8; 48]);
        want.extend(f64le(1.0));
        want.extend(f64le(0.0));
        want.extend([0u8; 24]);
    }
    want.extend(f64le(0.5));
    want.extend(f64le(0.0));
    // aborted, not stale, compute time 7, no drops, 2 obstacles seen at 9 ns, 4 steps whose
    // program did not solve.
    want.extend([0x01, 0x00, 0x07, 0x00, 0x02, 0x09, 0x04]);
    assert_eq!(encode(&st), want);
    assert_eq!(decode::<ControllerStatus>(&want).unwrap(), st);
}

#[test]
fn skeleton_golden_bytes() {
    let sk = Skeleton::new(
        5,
        "bvh",
        1,
        vec![SkeletonJoint { joint: BodyJoint::LeftElbow, position_m: [0.25, -0.5, 1.0], confidence: 0.5 }],
    );
    // version 6, stamp 5, source "bvh" (length 3), person 1, one joint: left_elbow is variant
    // 4, three f64 positions, the confidence as a little-endian f32.
    let mut want = vec![0x06, 0x05, 0x03, b'b', b'v', b'h', 0x01, 0x01, 0x04];
    for x in [0.25, -0.5, 1.0] {
        want.extend(f64le(x));
    }
    want.extend(0.5f32.to_le_bytes());
    assert_eq!(encode(&sk), want);
    assert_eq!(decode::<Skeleton>(&want).unwrap(), sk);
}

#[test]
fn a_bad_skeleton_is_refused_with_the_joint() {
    let j = |joint, x: f64, c: f32| SkeletonJoint { joint, position_m: [x, 0.0, 1.0], confidence: c };
    let twice = Skeleton::new(1, "json", 0, vec![j(BodyJoint::Head, 0.0, 1.0), j(BodyJoint::Head, 0.1, 1.0)]);
    let e = decode::<Skeleton>(&encode(&twice)).unwrap_err().to_string();
    assert!(e.contains("joints[1].joint") && e.contains("head given twice"), "{e}");
    let nan = Skeleton::new(1, "json", 0, vec![j(BodyJoint::Neck, f64::NAN, 1.0)]);
    let e = decode::<Skeleton>(&encode(&nan)).unwrap_err().to_string();
    assert!(e.contains("joints[0].position_m[0]") && e.contains("NaN"), "{e}");
    let conf = Skeleton::new(1, "json", 0, vec![j(BodyJoint::Neck, 0.0, 1.5)]);
    let e = decode::<Skeleton>(&encode(&conf)).unwrap_err().to_string();
    assert!(e.contains("confidence") && e.contains("1.5"), "{e}");
    let long = Skeleton::new(1, &"x".repeat(65), 0, vec![]);
    assert!(decode::<Skeleton>(&encode(&long)).unwrap_err().to_string().contains("at most 64"));
    // An unknown joint index (15 and beyond) is a malformed payload, not a panic.
    let mut bad = encode(&Skeleton::new(1, "b", 0, vec![j(BodyJoint::Head, 0.0, 1.0)]));
    bad[6] = 15;
    assert!(matches!(decode::<Skeleton>(&bad), Err(DecodeError::Malformed { .. })));
}

#[test]
fn methods_are_named_in_lower_case_and_listed_once() {
    let names: Vec<String> = Method::ALL.iter().map(|m| serde_json::to_string(m).unwrap()).collect();
    assert_eq!(names, ["\"ex\"", "\"ap\"", "\"pt\"", "\"cf\"", "\"tf\"", "\"vf\"", "\"qp\""]);
    let labels: Vec<&str> = Method::ALL.iter().map(|m| m.label()).collect();
    assert_eq!(labels, ["EX", "AP", "PT", "CF", "TF", "VF", "QP"]);
    assert_eq!(Method::ALL.iter().filter(|m| m.is_torque_level()).count(), 3);
}

#[test]
fn shapes_name_their_kind_in_json_and_keep_the_binary_layout() {
    let shapes = [
        ShapeMsg::Sphere { radius_m: 0.03 },
        ShapeMsg::Capsule { half_length_m: 0.2, radius_m: 0.02 },
        ShapeMsg::Box { half_extents_m: [0.1, 0.2, 0.3] },
        ShapeMsg::Hull { points_m: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]] },
    ];
    let kinds = ["sphere", "capsule", "box", "hull"];
    for (k, (shape, kind)) in shapes.iter().zip(kinds).enumerate() {
        let json = serde_json::to_value(shape).unwrap();
        assert_eq!(json["kind"], kind, "{json}");
        assert_eq!(&serde_json::from_value::<ShapeMsg>(json).unwrap(), shape);
        // Binary: the variant index first, as the golden bytes of the obstacle set say.
        let bytes = postcard::to_allocvec(shape).unwrap();
        assert_eq!(bytes[0], k as u8);
        assert_eq!(&postcard::from_bytes::<ShapeMsg>(&bytes).unwrap(), shape);
    }
    let typo = serde_json::json!({"kind": "sphere", "radius": 0.03});
    let e = serde_json::from_value::<ShapeMsg>(typo).unwrap_err().to_string();
    assert!(e.contains("radius"), "an unknown field is refused by name: {e}");
}

#[test]
fn every_message_round_trips() {
    let t = TaskTargetMsg::new(4, TargetKind::Joint { q_rad: vec![0.1, 0.2], qd_rad_s: vec![0.0, 0.0] });
    assert_eq!(decode::<TaskTargetMsg>(&encode(&t)).unwrap(), t);
    let c = Contacts {
        version: SCHEMA_VERSION,
        stamp_ns: 1,
        contacts: vec![ContactMsg { arm: 0, link: 2, point_m: [0.1; 3], force_n: [1.0, 0.0, 0.0] }],
        sensor_force_n: [0.0, -1.0, 0.0],
    };
    assert_eq!(decode::<Contacts>(&encode(&c)).unwrap(), c);
    let st = ControllerStatus {
        version: SCHEMA_VERSION,
        seq: 1,
        stamp_ns: 2,
        method: Method::Ex,
        params_rev: 2,
        critical: vec![CriticalPointMsg {
            link: 1,
            avoided: Avoided::Obstacle { id: 7 },
            distance_m: 0.12,
            point_robot_m: [0.1, 0.2, 0.0],
            point_other_m: [0.1, 0.3, 0.0],
            activation: 0.5,
            alpha_h: 0.25,
            virtual_force_n: [0.0; 3],
        }],
        min_distance_m: 0.3,
        tracking_error: 0.001,
        aborted: false,
        stale_perception: true,
        compute_time_ns: 1500,
        dropped: vec![DropCount { topic: "state".into(), count: 3, last_reason: "NaN".into() }],
        obstacles: 1,
        obstacles_stamp_ns: 3,
        solver_failures: 0,
    };
    assert_eq!(decode::<ControllerStatus>(&encode(&st)).unwrap(), st);
}

#[test]
fn bad_payloads_are_rejected_with_the_reason() {
    let cmd = ArmCommand {
        version: SCHEMA_VERSION,
        seq: 7,
        stamp_ns: 1000,
        mode: CommandMode::Torque,
        values: vec![0.5, -1.0],
    };
    let good = encode(&cmd);
    // Trailing bytes.
    let mut long = good.clone();
    long.push(0);
    assert!(matches!(decode::<ArmCommand>(&long), Err(DecodeError::Trailing { extra: 1, .. })));
    // Truncated.
    assert!(matches!(decode::<ArmCommand>(&good[..good.len() - 1]), Err(DecodeError::Malformed { .. })));
    // Garbage.
    assert!(decode::<ArmCommand>(&[0xff; 3]).is_err());
    assert!(decode::<ArmCommand>(&[]).is_err());
    // Another version (the one before, and the one after).
    for other in [SCHEMA_VERSION - 1, SCHEMA_VERSION + 1] {
        let v = ArmCommand { version: other, ..cmd.clone() };
        assert!(matches!(
            decode::<ArmCommand>(&encode(&v)),
            Err(DecodeError::Version { got, expected: SCHEMA_VERSION, .. }) if got == other
        ));
    }
    // NaN.
    let nan = ArmCommand { values: vec![0.5, f64::NAN], ..cmd.clone() };
    let e = decode::<ArmCommand>(&encode(&nan)).unwrap_err().to_string();
    assert!(e.contains("values[1]") && e.contains("NaN"), "{e}");
    // Wrong lengths within one message.
    let s = ArmState {
        version: SCHEMA_VERSION,
        seq: 0,
        stamp_ns: 0,
        q_rad: vec![0.0; 4],
        qd_rad_s: vec![0.0; 3],
        tau_nm: vec![0.0; 4],
        bumpers: vec![],
        contact_points_m: vec![],
        held: false,
    };
    let e = decode::<ArmState>(&encode(&s)).unwrap_err().to_string();
    assert!(e.contains("qd_rad_s") && e.contains("expected 4"), "{e}");
    let ok = ArmState { qd_rad_s: vec![0.0; 4], ..s };
    assert!(ok.validate_for(7).is_err() && ok.validate_for(4).is_ok());
    // Non-unit quaternion.
    let o = ObstacleSet::new(
        0,
        "x",
        vec![ObstacleMsg {
            id: 0,
            shape: ShapeMsg::Sphere { radius_m: 0.1 },
            position_m: [0.0; 3],
            orientation_xyzw: [0.0; 4],
            velocity_m_s: [0.0; 3],
        }],
    );
    assert!(decode::<ObstacleSet>(&encode(&o)).unwrap_err().to_string().contains("orientation"));
    // A message of another type does not pass for this one.
    assert!(decode::<ArmState>(&good).is_err());
}

#[test]
fn camera_image_golden_bytes_and_refusals() {
    let img = CameraImage::new(9, "cam", ImageEncoding::Rgb8, [2, 1], vec![1, 2, 3, 4, 5, 6]);
    // version 6, stamp 9, camera "cam", Rgb8 = variant 2, 2 × 1 px, 6 bytes.
    let want = vec![0x06, 0x09, 0x03, b'c', b'a', b'm', 0x02, 0x02, 0x01, 0x06, 1, 2, 3, 4, 5, 6];
    assert_eq!(encode(&img), want);
    assert_eq!(decode::<CameraImage>(&want).unwrap(), img);
    let short = CameraImage::new(9, "cam", ImageEncoding::Mono16, [2, 2], vec![0; 6]);
    let e = decode::<CameraImage>(&encode(&short)).unwrap_err().to_string();
    assert!(e.contains("6 bytes for a 2 × 2 Mono16 image, expected 8"), "{e}");
    let empty = CameraImage::new(9, "cam", ImageEncoding::Jpeg, [0, 480], vec![0xFF]);
    assert!(decode::<CameraImage>(&encode(&empty)).is_err());
    // Regression (issue 25, also a case of tests/fuzz.rs): a raw frame of 2³² − 1 × 2³² − 1 px overflowed the size
    // check (a panic in debug builds, a wrong answer in release); now a clear refusal.
    for enc in [ImageEncoding::Rgb8, ImageEncoding::Mono16] {
        let huge = CameraImage::new(9, "cam", enc, [u32::MAX, u32::MAX], vec![0; 6]);
        let e = decode::<CameraImage>(&encode(&huge)).unwrap_err().to_string();
        assert!(e.contains("4294967295 × 4294967295 px is more than any frame"), "{e}");
    }
}

#[test]
fn camera_detections_round_trip_and_refuse_bad_clouds() {
    let mut d = CameraDetections {
        version: SCHEMA_VERSION,
        stamp_ns: 3,
        camera: "kinect".into(),
        blobs: vec![BlobMsg {
            class: "red".into(),
            id: Some(1000),
            centroid_px: [10.5, 20.5],
            bounds_px: [5, 15, 16, 26],
            area_px: 90,
        }],
        cloud_m: vec![[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]],
        labels: vec![PointLabel::Robot, PointLabel::Obstacle(2000)],
        frames: 4,
        dropped: 1,
        last_drop: "frame 2: cannot decode".into(),
    };
    assert_eq!(decode::<CameraDetections>(&encode(&d)).unwrap(), d);
    d.labels.pop();
    assert!(decode::<CameraDetections>(&encode(&d)).unwrap_err().to_string().contains("1 labels for 2 points"));
    d.labels.push(PointLabel::Noise);
    d.cloud_m[1][2] = f32::NAN;
    assert!(decode::<CameraDetections>(&encode(&d)).unwrap_err().to_string().contains("cloud_m[1]"));
}
