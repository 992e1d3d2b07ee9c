//! Playing a BVH capture as skeletons: the capture's time at a given cell time (speed
//! factor, start offset, loop), joint positions interpolated linearly between the two
//! frames around it, mapped to veer's joints ([`crate::names`]) and placed in the cell
//! ([`Placement`]).

use nalgebra::Vector3;
use protocol::{BodyJoint, Skeleton, SkeletonJoint};
use serde::{Deserialize, Serialize};

use crate::bvh::Bvh;
use crate::names::BvhScheme;
use crate::placement::Placement;

/// The joints a capture must have: the torso and both arms (the imitation mapping needs
/// them; legs and head are optional).
pub const REQUIRED: [BodyJoint; 8] = [
    BodyJoint::Pelvis,
    BodyJoint::Neck,
    BodyJoint::LeftShoulder,
    BodyJoint::LeftElbow,
    BodyJoint::LeftWrist,
    BodyJoint::RightShoulder,
    BodyJoint::RightElbow,
    BodyJoint::RightWrist,
];

/// How a capture is played. Defaults: real speed, from the start, looping.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Playback {
    /// Capture seconds per cell second. Default 1.
    pub speed: f64,
    /// Capture time at cell time 0 (s). Default 0.
    pub start_s: f64,
    /// Start again at the end (else the source stops). Default true.
    #[serde(rename = "loop")]
    pub looping: bool,
}

impl Default for Playback {
    fn default() -> Self {
        Self { speed: 1.0, start_s: 0.0, looping: true }
    }
}

/// Why a capture cannot be played.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlayerError {
    /// Joints the imitation needs are not in the file.
    #[error("the capture has no joint for {missing} (its joints: {have}); veer's names map from: see human::names")]
    MissingJoints {
        /// veer names of the missing joints.
        missing: String,
        /// The file's joint names.
        have: String,
    },
    /// A capture without frames.
    #[error("the capture has no frames")]
    NoFrames,
    /// A playback value out of range.
    #[error("{0}")]
    Invalid(String),
}

/// A capture being played.
#[derive(Debug, Clone)]
pub struct BvhPlayer {
    bvh: Bvh,
    map: Vec<(usize, BodyJoint)>,
    playback: Playback,
    placement: Placement,
    a: Vec<Vector3<f64>>,
    b: Vec<Vector3<f64>>,
}

impl BvhPlayer {
    /// A player of `bvh`, placed in the cell by `placement`; fails when the capture lacks a
    /// [`REQUIRED`] joint.
    pub fn new(bvh: Bvh, playback: Playback, placement: Placement) -> Result<Self, PlayerError> {
        if !(playback.speed.is_finite() && playback.speed > 0.0) {
            return Err(PlayerError::Invalid(format!("speed = {} must be a positive number", playback.speed)));
        }
        if !(playback.start_s.is_finite() && playback.start_s >= 0.0) {
            return Err(PlayerError::Invalid(format!("start_s = {} must be a time ≥ 0 s", playback.start_s)));
        }
        placement.validate().map_err(PlayerError::Invalid)?;
        if bvh.frames() == 0 {
            return Err(PlayerError::NoFrames);
        }
        let scheme = BvhScheme::detect(bvh.joints.iter().map(|j| j.name.as_str()));
        let map: Vec<(usize, BodyJoint)> = bvh
            .joints
            .iter()
            .enumerate()
            .filter(|(_, j)| !j.end_site)
            .filter_map(|(i, j)| Some((i, scheme.joint(&j.name)?)))
            .collect();
        let missing: Vec<&str> =
            REQUIRED.iter().filter(|r| !map.iter().any(|(_, j)| j == *r)).map(|r| r.name()).collect();
        if !missing.is_empty() {
            let have: Vec<&str> = bvh.joints.iter().filter(|j| !j.end_site).map(|j| j.name.as_str()).collect();
            return Err(PlayerError::MissingJoints { missing: missing.join(", "), have: have.join(", ") });
        }
        Ok(Self { bvh, map, playback, placement, a: Vec::new(), b: Vec::new() })
    }

    /// Cell time between two frames of the capture (s): its frame time over the speed.
    pub fn frame_period_s(&self) -> f64 {
        self.bvh.frame_time_s / self.playback.speed
    }

    /// The capture.
    pub fn bvh(&self) -> &Bvh {
        &self.bvh
    }

    /// The capture time (s) played at cell time `t_s`, `None` after the end when not looping.
    pub fn capture_time(&self, t_s: f64) -> Option<f64> {
        let d = self.bvh.duration_s();
        let tc = self.playback.start_s + t_s.max(0.0) * self.playback.speed;
        if self.playback.looping { Some(tc.rem_euclid(d)) } else { (tc <= d).then_some(tc) }
    }

    /// The skeleton at cell time `t_s` (stamped `stamp_ns`), `None` after the end when not
    /// looping.
    pub fn skeleton(&mut self, t_s: f64, stamp_ns: u64) -> Option<Skeleton> {
        let tc = self.capture_time(t_s)?;
        let n = self.bvh.frames();
        let f = tc / self.bvh.frame_time_s;
        let k = (f.floor() as usize).min(n - 1);
        let alpha = (f - k as f64).clamp(0.0, 1.0);
        let next = if self.playback.looping { (k + 1) % n } else { (k + 1).min(n - 1) };
        self.bvh.positions(k, &mut self.a);
        self.bvh.positions(next, &mut self.b);
        let joints = self
            .map
            .iter()
            .map(|&(i, joint)| {
                let p = self.a[i] * (1.0 - alpha) + self.b[i] * alpha;
                SkeletonJoint { joint, position_m: self.placement.apply(&p), confidence: 1.0 }
            })
            .collect();
        Some(Skeleton::new(stamp_ns, "bvh", 0, joints))
    }
}
