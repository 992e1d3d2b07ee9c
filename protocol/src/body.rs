//! The human body's words: [`BodyJoint`], the one joint vocabulary of veer's skeletons, and
//! [`BodyJoint::BONES`], the segments between them.
//!
//! The vocabulary is the subset of joints that the CMU/BVH motion captures, the Kinect v2
//! body tracker and MediaPipe BlazePose all give (or give enough to derive: BlazePose has no
//! pelvis and no neck, a source takes the midpoints of the hips and of the shoulders). The
//! mapping from each source's names is `human::names` (and the table in docs/guide/person.md).

use serde::{Deserialize, Serialize};

/// A joint of a tracked human. Scenario files and JSON name them in snake case
/// (`"left_shoulder"`); the wire carries the variant index. "Left" is the person's left.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BodyJoint {
    /// Centre of the hips (BVH root).
    Pelvis,
    /// Base of the neck, between the shoulders.
    Neck,
    /// Head (centre or top, as the source gives it).
    Head,
    /// Left shoulder (glenohumeral joint).
    LeftShoulder,
    /// Left elbow.
    LeftElbow,
    /// Left wrist.
    LeftWrist,
    /// Right shoulder.
    RightShoulder,
    /// Right elbow.
    RightElbow,
    /// Right wrist.
    RightWrist,
    /// Left hip.
    LeftHip,
    /// Left knee.
    LeftKnee,
    /// Left ankle.
    LeftAnkle,
    /// Right hip.
    RightHip,
    /// Right knee.
    RightKnee,
    /// Right ankle.
    RightAnkle,
}

impl BodyJoint {
    /// Every joint, in wire order.
    pub const ALL: [BodyJoint; 15] = [
        BodyJoint::Pelvis,
        BodyJoint::Neck,
        BodyJoint::Head,
        BodyJoint::LeftShoulder,
        BodyJoint::LeftElbow,
        BodyJoint::LeftWrist,
        BodyJoint::RightShoulder,
        BodyJoint::RightElbow,
        BodyJoint::RightWrist,
        BodyJoint::LeftHip,
        BodyJoint::LeftKnee,
        BodyJoint::LeftAnkle,
        BodyJoint::RightHip,
        BodyJoint::RightKnee,
        BodyJoint::RightAnkle,
    ];

    /// The segments drawn (and, for the arms and torso, made obstacles) between joints.
    pub const BONES: [(BodyJoint, BodyJoint); 14] = [
        (BodyJoint::Pelvis, BodyJoint::Neck),
        (BodyJoint::Neck, BodyJoint::Head),
        (BodyJoint::Neck, BodyJoint::LeftShoulder),
        (BodyJoint::LeftShoulder, BodyJoint::LeftElbow),
        (BodyJoint::LeftElbow, BodyJoint::LeftWrist),
        (BodyJoint::Neck, BodyJoint::RightShoulder),
        (BodyJoint::RightShoulder, BodyJoint::RightElbow),
        (BodyJoint::RightElbow, BodyJoint::RightWrist),
        (BodyJoint::Pelvis, BodyJoint::LeftHip),
        (BodyJoint::LeftHip, BodyJoint::LeftKnee),
        (BodyJoint::LeftKnee, BodyJoint::LeftAnkle),
        (BodyJoint::Pelvis, BodyJoint::RightHip),
        (BodyJoint::RightHip, BodyJoint::RightKnee),
        (BodyJoint::RightKnee, BodyJoint::RightAnkle),
    ];

    /// The snake-case name (`"left_shoulder"`), as JSON and scenario files write it.
    pub fn name(self) -> &'static str {
        match self {
            BodyJoint::Pelvis => "pelvis",
            BodyJoint::Neck => "neck",
            BodyJoint::Head => "head",
            BodyJoint::LeftShoulder => "left_shoulder",
            BodyJoint::LeftElbow => "left_elbow",
            BodyJoint::LeftWrist => "left_wrist",
            BodyJoint::RightShoulder => "right_shoulder",
            BodyJoint::RightElbow => "right_elbow",
            BodyJoint::RightWrist => "right_wrist",
            BodyJoint::LeftHip => "left_hip",
            BodyJoint::LeftKnee => "left_knee",
            BodyJoint::LeftAnkle => "left_ankle",
            BodyJoint::RightHip => "right_hip",
            BodyJoint::RightKnee => "right_knee",
            BodyJoint::RightAnkle => "right_ankle",
        }
    }

    /// The joint of a snake-case name.
    pub fn from_name(name: &str) -> Option<BodyJoint> {
        BodyJoint::ALL.into_iter().find(|j| j.name() == name)
    }

    /// The index in [`BodyJoint::ALL`] (the wire's variant index).
    pub fn index(self) -> usize {
        self as usize
    }
}

impl std::fmt::Display for BodyJoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_index_and_serde_agree() {
        for (i, j) in BodyJoint::ALL.into_iter().enumerate() {
            assert_eq!(j.index(), i);
            assert_eq!(BodyJoint::from_name(j.name()), Some(j));
            assert_eq!(serde_json::to_string(&j).unwrap_or_default(), format!("\"{}\"", j.name()));
        }
        assert_eq!(BodyJoint::from_name("LeftShoulder"), None);
    }
}
