//! Each source's joint names, mapped to veer's vocabulary ([`BodyJoint`]).
//!
//! | veer | BVH (CMU, as shipped) | BVH (cgspeed / Mixamo) | Kinect v2 | Azure Kinect | OpenNI / NiTE | MediaPipe BlazePose |
//! | --- | --- | --- | --- | --- | --- | --- |
//! | `pelvis` | `Hips` | `Hips` | `SpineBase` | `PELVIS` | — (hips' midpoint) | — (hips' midpoint) |
//! | `neck` | `Neck` | `Neck` | `SpineShoulder` | `NECK` | `neck` | — (shoulders' midpoint) |
//! | `head` | `Head` | `Head` | `Head` | `HEAD` | `head` | `nose` (0) |
//! | `left_shoulder` | `LeftShoulder` | `LeftArm` | `ShoulderLeft` | `SHOULDER_LEFT` | `left_shoulder` | `left_shoulder` (11) |
//! | `left_elbow` | `LeftElbow` | `LeftForeArm` | `ElbowLeft` | `ELBOW_LEFT` | `left_elbow` | `left_elbow` (13) |
//! | `left_wrist` | `LeftWrist` | `LeftHand` | `WristLeft` | `WRIST_LEFT` | `left_hand` | `left_wrist` (15) |
//! | `left_hip` | `LeftHip` | `LeftUpLeg` | `HipLeft` | `HIP_LEFT` | `left_hip` | `left_hip` (23) |
//! | `left_knee` | `LeftKnee` | `LeftLeg` | `KneeLeft` | `KNEE_LEFT` | `left_knee` | `left_knee` (25) |
//! | `left_ankle` | `LeftAnkle` | `LeftFoot` | `AnkleLeft` | `ANKLE_LEFT` | `left_foot` | `left_ankle` (27) |
//!
//! and the same for the right side (`Right…`, `…Right`, `…_RIGHT`, `right_…`, MediaPipe
//! 12, 14, 16, 24, 26, 28). A missing pelvis or neck is derived as the midpoint of the hips
//! or of the shoulders ([`derive_midpoints`]). In the CMU capture as shipped `LeftShoulder`
//! is the shoulder joint; in the cgspeed conversion it is the clavicle, so a BVH's scheme is
//! told by its names ([`BvhScheme::detect`]). A `prefix:` (Mixamo's `mixamorig:`) is ignored.

use protocol::{BodyJoint, SkeletonJoint};

use BodyJoint as J;

/// (veer joint, source name) pairs.
type Table = &'static [(BodyJoint, &'static str)];

const BVH_CMU: Table = &[
    (J::Pelvis, "Hips"),
    (J::Neck, "Neck"),
    (J::Head, "Head"),
    (J::LeftShoulder, "LeftShoulder"),
    (J::LeftElbow, "LeftElbow"),
    (J::LeftWrist, "LeftWrist"),
    (J::LeftHip, "LeftHip"),
    (J::LeftKnee, "LeftKnee"),
    (J::LeftAnkle, "LeftAnkle"),
    (J::RightShoulder, "RightShoulder"),
    (J::RightElbow, "RightElbow"),
    (J::RightWrist, "RightWrist"),
    (J::RightHip, "RightHip"),
    (J::RightKnee, "RightKnee"),
    (J::RightAnkle, "RightAnkle"),
];

const BVH_CGSPEED: Table = &[
    (J::Pelvis, "Hips"),
    (J::Neck, "Neck"),
    (J::Head, "Head"),
    (J::LeftShoulder, "LeftArm"),
    (J::LeftElbow, "LeftForeArm"),
    (J::LeftWrist, "LeftHand"),
    (J::LeftHip, "LeftUpLeg"),
    (J::LeftKnee, "LeftLeg"),
    (J::LeftAnkle, "LeftFoot"),
    (J::RightShoulder, "RightArm"),
    (J::RightElbow, "RightForeArm"),
    (J::RightWrist, "RightHand"),
    (J::RightHip, "RightUpLeg"),
    (J::RightKnee, "RightLeg"),
    (J::RightAnkle, "RightFoot"),
];

const KINECT_V2: Table = &[
    (J::Pelvis, "SpineBase"),
    (J::Neck, "SpineShoulder"),
    (J::Head, "Head"),
    (J::LeftShoulder, "ShoulderLeft"),
    (J::LeftElbow, "ElbowLeft"),
    (J::LeftWrist, "WristLeft"),
    (J::LeftHip, "HipLeft"),
    (J::LeftKnee, "KneeLeft"),
    (J::LeftAnkle, "AnkleLeft"),
    (J::RightShoulder, "ShoulderRight"),
    (J::RightElbow, "ElbowRight"),
    (J::RightWrist, "WristRight"),
    (J::RightHip, "HipRight"),
    (J::RightKnee, "KneeRight"),
    (J::RightAnkle, "AnkleRight"),
];

const AZURE_KINECT: Table = &[
    (J::Pelvis, "PELVIS"),
    (J::Neck, "NECK"),
    (J::Head, "HEAD"),
    (J::LeftShoulder, "SHOULDER_LEFT"),
    (J::LeftElbow, "ELBOW_LEFT"),
    (J::LeftWrist, "WRIST_LEFT"),
    (J::LeftHip, "HIP_LEFT"),
    (J::LeftKnee, "KNEE_LEFT"),
    (J::LeftAnkle, "ANKLE_LEFT"),
    (J::RightShoulder, "SHOULDER_RIGHT"),
    (J::RightElbow, "ELBOW_RIGHT"),
    (J::RightWrist, "WRIST_RIGHT"),
    (J::RightHip, "HIP_RIGHT"),
    (J::RightKnee, "KNEE_RIGHT"),
    (J::RightAnkle, "ANKLE_RIGHT"),
];

/// OpenNI / NiTE names that differ from veer's (the rest are spelled alike).
const OPENNI: Table = &[
    (J::LeftWrist, "left_hand"),
    (J::RightWrist, "right_hand"),
    (J::LeftAnkle, "left_foot"),
    (J::RightAnkle, "right_foot"),
];

/// MediaPipe BlazePose names that differ from veer's.
const MEDIAPIPE: Table = &[(J::Head, "nose")];

/// The MediaPipe BlazePose landmark index of each joint it has.
pub const MEDIAPIPE_INDEX: [(BodyJoint, usize); 13] = [
    (J::Head, 0),
    (J::LeftShoulder, 11),
    (J::RightShoulder, 12),
    (J::LeftElbow, 13),
    (J::RightElbow, 14),
    (J::LeftWrist, 15),
    (J::RightWrist, 16),
    (J::LeftHip, 23),
    (J::RightHip, 24),
    (J::LeftKnee, 25),
    (J::RightKnee, 26),
    (J::LeftAnkle, 27),
    (J::RightAnkle, 28),
];

fn find(table: Table, name: &str) -> Option<BodyJoint> {
    table.iter().find(|(_, n)| *n == name).map(|(j, _)| *j)
}

fn strip_prefix(name: &str) -> &str {
    name.rsplit(':').next().unwrap_or(name)
}

/// The naming scheme of a BVH file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BvhScheme {
    /// The CMU capture as shipped (`LeftShoulder`, `LeftElbow`, `LeftWrist`).
    Cmu,
    /// cgspeed's conversion of the CMU database, Mixamo and MotionBuilder
    /// (`LeftArm`, `LeftForeArm`, `LeftHand`).
    Cgspeed,
}

impl BvhScheme {
    /// The scheme of a file with these joint names: cgspeed when it has `LeftForeArm`.
    pub fn detect<'a>(names: impl IntoIterator<Item = &'a str>) -> BvhScheme {
        if names.into_iter().any(|n| strip_prefix(n) == "LeftForeArm") { BvhScheme::Cgspeed } else { BvhScheme::Cmu }
    }

    /// The veer joint of a BVH joint name.
    pub fn joint(self, name: &str) -> Option<BodyJoint> {
        let table = match self {
            BvhScheme::Cmu => BVH_CMU,
            BvhScheme::Cgspeed => BVH_CGSPEED,
        };
        find(table, strip_prefix(name))
    }
}

/// The veer joint of a tracker's joint name: veer's own names, or those of Kinect v2, Azure
/// Kinect, OpenNI / NiTE or MediaPipe (their spellings do not collide).
pub fn tracker_joint(name: &str) -> Option<BodyJoint> {
    BodyJoint::from_name(name)
        .or_else(|| [KINECT_V2, AZURE_KINECT, OPENNI, MEDIAPIPE].iter().find_map(|t| find(t, strip_prefix(name))))
}

/// Add a missing pelvis (midpoint of the hips) and neck (midpoint of the shoulders), with
/// the smaller confidence of the two.
pub fn derive_midpoints(joints: &mut Vec<SkeletonJoint>) {
    for (want, a, b) in [(J::Pelvis, J::LeftHip, J::RightHip), (J::Neck, J::LeftShoulder, J::RightShoulder)] {
        if joints.iter().any(|j| j.joint == want) {
            continue;
        }
        let get = |k| joints.iter().find(|j: &&SkeletonJoint| j.joint == k).copied();
        if let (Some(a), Some(b)) = (get(a), get(b)) {
            let p = std::array::from_fn(|i| 0.5 * (a.position_m[i] + b.position_m[i]));
            joints.push(SkeletonJoint { joint: want, position_m: p, confidence: a.confidence.min(b.confidence) });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_table_names_each_joint_once() {
        for t in [BVH_CMU, BVH_CGSPEED, KINECT_V2, AZURE_KINECT] {
            for j in BodyJoint::ALL {
                assert_eq!(t.iter().filter(|(k, _)| *k == j).count(), 1, "{j}");
            }
        }
    }

    #[test]
    fn schemes_and_trackers() {
        assert_eq!(BvhScheme::detect(["Hips", "LeftShoulder", "LeftElbow"]), BvhScheme::Cmu);
        assert_eq!(BvhScheme::detect(["Hips", "mixamorig:LeftForeArm"]), BvhScheme::Cgspeed);
        // The clavicle of the cgspeed scheme is not the shoulder.
        assert_eq!(BvhScheme::Cgspeed.joint("LeftShoulder"), None);
        assert_eq!(BvhScheme::Cmu.joint("LeftShoulder"), Some(J::LeftShoulder));
        assert_eq!(BvhScheme::Cgspeed.joint("mixamorig:RightHand"), Some(J::RightWrist));
        assert_eq!(tracker_joint("ElbowLeft"), Some(J::LeftElbow));
        assert_eq!(tracker_joint("WRIST_RIGHT"), Some(J::RightWrist));
        assert_eq!(tracker_joint("left_hand"), Some(J::LeftWrist));
        assert_eq!(tracker_joint("nose"), Some(J::Head));
        assert_eq!(tracker_joint("left_pinky"), None);
    }

    #[test]
    fn midpoints_fill_pelvis_and_neck() {
        let j = |joint, x: f64, confidence| SkeletonJoint { joint, position_m: [x, 0.0, 1.0], confidence };
        let mut v = vec![j(J::LeftHip, 0.1, 0.9), j(J::RightHip, -0.1, 0.5), j(J::LeftShoulder, 0.2, 1.0)];
        derive_midpoints(&mut v);
        let pelvis = v.iter().find(|s| s.joint == J::Pelvis).copied();
        assert_eq!(pelvis.map(|p| (p.position_m[0], p.confidence)), Some((0.0, 0.5)));
        assert!(v.iter().all(|s| s.joint != J::Neck), "one shoulder is not enough for a neck");
    }
}
