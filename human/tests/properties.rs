//! Property tests of the human crate: arm angles survive a round trip through a synthetic
//! person in any pose and orientation, and the shipped CMU capture parses and plays.

use human::angles::AngleError;
use human::angles::arm_directions;
use human::{ArmAngles, Bvh, BvhPlayer, Placement, Playback, Side, arm_angles};
use nalgebra::{Rotation3, Vector3};
use proptest::prelude::*;
use protocol::{BodyJoint, Skeleton, SkeletonJoint};
use std::f64::consts::FRAC_PI_2;

/// A person with arms at `left` / `right`, turned by `turn` and moved to `at`.
fn person(left: &ArmAngles, right: &ArmAngles, turn: &Rotation3<f64>, at: Vector3<f64>) -> Skeleton {
    let place = |p: Vector3<f64>| -> [f64; 3] { (at + turn * p).into() };
    let j = |joint, p: Vector3<f64>| SkeletonJoint { joint, position_m: place(p), confidence: 1.0 };
    let mut joints = vec![j(BodyJoint::Pelvis, Vector3::zeros()), j(BodyJoint::Neck, Vector3::new(0.0, 0.0, 0.5))];
    for (side, angles, y) in [(Side::Left, left, 0.18_f64), (Side::Right, right, -0.18)] {
        let (a, b) = arm_directions(angles);
        let world = |v: Vector3<f64>| Vector3::new(v.x, v.y * y.signum(), v.z);
        let s = Vector3::new(0.0, y, 0.45);
        let e = s + world(a) * 0.28;
        let w = e + world(b) * 0.24;
        let [js, je, jw] = side.joints();
        joints.extend([j(js, s), j(je, e), j(jw, w)]);
    }
    Skeleton::new(0, "test", 0, joints)
}

fn angles() -> impl Strategy<Value = ArmAngles> {
    (-1.3..2.8f64, -1.3..1.3f64, -2.8..2.8f64, 0.25..2.9f64).prop_map(|(f, a, r, e)| ArmAngles {
        flexion_rad: f,
        abduction_rad: a,
        external_rotation_rad: r,
        elbow_rad: e,
    })
}

proptest! {
    #[test]
    fn angles_round_trip_in_any_orientation(
        left in angles(),
        right in angles(),
        roll in -0.5..0.5f64, pitch in -0.5..0.5f64, yaw in -3.1..3.1f64,
        x in -2.0..2.0f64, y in -2.0..2.0f64,
    ) {
        let turn = Rotation3::from_euler_angles(roll, pitch, yaw);
        let sk = person(&left, &right, &turn, Vector3::new(x, y, 1.0));
        for (side, want) in [(Side::Left, left), (Side::Right, right)] {
            let got = arm_angles(&sk, side, 0.5, &ArmAngles::default()).unwrap();
            for (g, w) in got.as_array().iter().zip(want.as_array()) {
                prop_assert!((g - w).abs() < 1e-9, "{side:?}: got {got:?}, want {want:?}");
            }
        }
    }

    #[test]
    fn mirrored_people_have_the_same_angles(a in angles(), b in angles()) {
        // Swap the arms and mirror the person in its sagittal plane: each side's angles move
        // to the other side unchanged.
        let sk = person(&a, &b, &Rotation3::identity(), Vector3::zeros());
        let mut mirrored = sk.clone();
        for j in &mut mirrored.joints {
            j.position_m[1] = -j.position_m[1];
            j.joint = match j.joint {
                BodyJoint::LeftShoulder => BodyJoint::RightShoulder,
                BodyJoint::RightShoulder => BodyJoint::LeftShoulder,
                BodyJoint::LeftElbow => BodyJoint::RightElbow,
                BodyJoint::RightElbow => BodyJoint::LeftElbow,
                BodyJoint::LeftWrist => BodyJoint::RightWrist,
                BodyJoint::RightWrist => BodyJoint::LeftWrist,
                other => other,
            };
        }
        let zero = ArmAngles::default();
        let l = arm_angles(&sk, Side::Left, 0.5, &zero).unwrap();
        let r = arm_angles(&mirrored, Side::Right, 0.5, &zero).unwrap();
        for (x, y) in l.as_array().iter().zip(r.as_array()) {
            prop_assert!((x - y).abs() < 1e-9);
        }
    }
}

#[test]
fn the_cmu_capture_parses_and_plays() {
    let bvh = Bvh::parse(human::CMU_131_01).unwrap();
    assert_eq!(bvh.frames(), 995);
    assert!((bvh.frame_time_s - 0.008333).abs() < 1e-9);
    // 31 joints and 7 End Sites; 6 root channels and 3 for each of the other 30 joints.
    assert_eq!(bvh.joints.iter().filter(|j| !j.end_site).count(), 31);
    assert_eq!(bvh.joints.iter().filter(|j| j.end_site).count(), 7);
    assert_eq!(bvh.frame(0).len(), 6 + 3 * 30);
    let mut player = BvhPlayer::new(bvh, Playback::default(), Placement::default()).unwrap();
    let sk = player.skeleton(0.0, 0).unwrap();
    assert_eq!(sk.joints.len(), BodyJoint::ALL.len(), "every veer joint is in the capture");
    let at = |j| Vector3::from(sk.joint(j).unwrap().position_m);
    // A standing adult, z up: the head above the neck above the pelvis, the upper arm as long
    // as the file's offset (0.240 m), left at +y of right (the subject faces +x).
    assert!(at(BodyJoint::Head).z > at(BodyJoint::Neck).z && at(BodyJoint::Neck).z > at(BodyJoint::Pelvis).z);
    assert!(((at(BodyJoint::LeftElbow) - at(BodyJoint::LeftShoulder)).norm() - 0.239947).abs() < 1e-6);
    assert!(at(BodyJoint::LeftShoulder).y > at(BodyJoint::RightShoulder).y);
    // The head joint (the base of the skull) above the ankle: 1.23 m for this subject.
    let height = at(BodyJoint::Head).z - at(BodyJoint::LeftAnkle).z;
    assert!((1.1..1.7).contains(&height), "head above ankle: {height} m");
    // Half-way between two frames the joints are half-way too.
    let dt = player.bvh().frame_time_s;
    let (f0, f1, half) =
        (player.skeleton(0.0, 0).unwrap(), player.skeleton(dt, 0).unwrap(), player.skeleton(0.5 * dt, 0).unwrap());
    for ((a, b), h) in f0.joints.iter().zip(&f1.joints).zip(&half.joints) {
        let mid = (Vector3::from(a.position_m) + Vector3::from(b.position_m)) * 0.5;
        assert!((mid - Vector3::from(h.position_m)).norm() < 1e-9, "{:?}", h.joint);
    }
    assert!(f0 != f1, "the capture moves between frames");
    // Looping: one duration later it is the same pose.
    let d = player.bvh().duration_s();
    let later = player.skeleton(d + 0.5, 0).unwrap();
    let now = player.skeleton(0.5, 0).unwrap();
    for (x, y) in later.joints.iter().zip(&now.joints) {
        assert!((Vector3::from(x.position_m) - Vector3::from(y.position_m)).norm() < 1e-9);
    }
    // Not looping: nothing after the end.
    let mut once = BvhPlayer::new(
        Bvh::parse(human::CMU_131_01).unwrap(),
        Playback { looping: false, ..Playback::default() },
        Placement::default(),
    )
    .unwrap();
    assert!(once.skeleton(d + 0.1, 0).is_none());
}

#[test]
fn a_capture_without_arms_is_refused_by_name() {
    let text = human::CMU_131_01.replace("JOINT LeftWrist", "JOINT LeftPaw");
    let e =
        BvhPlayer::new(Bvh::parse(&text).unwrap(), Playback::default(), Placement::default()).unwrap_err().to_string();
    assert!(e.contains("no joint for left_wrist") && e.contains("LeftPaw"), "{e}");
}

#[test]
fn rest_pose_is_zero_and_simple_poses_read_right() {
    let zero = ArmAngles::default();
    let sk = person(&zero, &zero, &Rotation3::identity(), Vector3::new(0.0, 0.0, 1.0));
    for side in [Side::Left, Side::Right] {
        let got = arm_angles(&sk, side, 0.5, &zero).unwrap_or_default();
        assert!(got.as_array().iter().all(|x| x.abs() < 1e-9), "{side:?} {got:?}");
    }
    // Right arm raised forward 90°, elbow bent 90°, forearm up.
    let forward = ArmAngles { flexion_rad: FRAC_PI_2, elbow_rad: FRAC_PI_2, ..zero };
    let sk = person(&zero, &forward, &Rotation3::identity(), Vector3::new(0.0, 0.0, 1.0));
    let ri = sk.joint(BodyJoint::RightElbow).map(|j| j.position_m).unwrap_or_default();
    assert!((ri[0] - 0.28).abs() < 1e-9 && (ri[2] - 1.45).abs() < 1e-9, "elbow in front of the shoulder: {ri:?}");
    let rw = sk.joint(BodyJoint::RightWrist).map(|j| j.position_m).unwrap_or_default();
    assert!((rw[2] - 1.69).abs() < 1e-9, "forearm up: {rw:?}");
    let got = arm_angles(&sk, Side::Right, 0.5, &zero).unwrap_or_default();
    assert!((got.flexion_rad - FRAC_PI_2).abs() < 1e-6 && (got.elbow_rad - FRAC_PI_2).abs() < 1e-6, "{got:?}");
}

#[test]
fn unseen_and_degenerate_joints_are_errors() {
    let zero = ArmAngles::default();
    let mut sk = person(&zero, &zero, &Rotation3::identity(), Vector3::new(0.0, 0.0, 1.0));
    sk.joints.retain(|j| j.joint != BodyJoint::LeftWrist);
    let e = arm_angles(&sk, Side::Left, 0.5, &zero).unwrap_err();
    assert_eq!(e, AngleError::Unseen { joint: BodyJoint::LeftWrist, min_confidence: 0.5 });
    assert!(arm_angles(&sk, Side::Right, 0.5, &zero).is_ok(), "the other arm is fine");
    let mut sk = person(&zero, &zero, &Rotation3::identity(), Vector3::new(0.0, 0.0, 1.0));
    for j in &mut sk.joints {
        if j.joint == BodyJoint::RightElbow {
            j.confidence = 0.2;
        }
        if j.joint == BodyJoint::LeftElbow {
            j.position_m = [0.0, 0.18, 1.45];
        }
    }
    assert!(matches!(arm_angles(&sk, Side::Right, 0.5, &zero), Err(AngleError::Unseen { .. })));
    assert!(matches!(arm_angles(&sk, Side::Left, 0.5, &zero), Err(AngleError::Degenerate { .. })));
}
