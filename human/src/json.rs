//! The `skeleton-json` format: one JSON object per line from any external body tracker
//! (OpenNI / NiTE, Azure Kinect body tracking, MediaPipe, ZED), on UDP (one line per
//! datagram) or stdin.
//!
//! ```json
//! {"stamp_s": 12.25, "person": 0, "source": "kinect", "joints": {"ShoulderLeft": [0.1, 1.4, 2.0, 0.9], "ElbowLeft": [0.15, 1.2, 2.0]}}
//! ```
//!
//! - `joints` (required): joint name → `[x, y, z]` or `[x, y, z, confidence]` (source units
//!   and axes, confidence in [0, 1], 1 when left out). Names are veer's (`left_shoulder`) or
//!   any tracker's of [`crate::names`]; other joints (fingers, eyes) are ignored and counted.
//! - `stamp_s` (optional): the tracker's time (s); the receiver's clock when left out.
//! - `person` (optional, default 0): the tracked person's id.
//! - `source` (optional): who sent it (at most 64 bytes).
//!
//! Lines longer than [`MAX_LINE_BYTES`], malformed JSON, non-finite numbers and
//! confidences outside [0, 1] are refused with the reason; a missing pelvis or neck is
//! derived ([`crate::names::derive_midpoints`]).

use std::collections::BTreeMap;

use nalgebra::Vector3;
use protocol::{MAX_SOURCE_LEN, SkeletonJoint};
use serde::Deserialize;

use crate::names::{derive_midpoints, tracker_joint};
use crate::placement::Placement;

/// Longest accepted line (bytes).
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// One tracker line, parsed and placed in the cell.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerFrame {
    /// The tracker's time (s), when given.
    pub stamp_s: Option<f64>,
    /// Person id.
    pub person: u32,
    /// Who sent it.
    pub source: Option<String>,
    /// Joints in veer's vocabulary, in the cell frame.
    pub joints: Vec<SkeletonJoint>,
    /// Joints of names veer does not use.
    pub ignored: usize,
}

/// Why a line was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JsonLineError {
    /// Too long.
    #[error("line of {len} bytes, at most {MAX_LINE_BYTES}")]
    TooLong {
        /// Length.
        len: usize,
    },
    /// Not the format.
    #[error("not a skeleton-json line: {0}")]
    Malformed(String),
    /// A value out of range.
    #[error("joint {joint:?}: {problem}")]
    Value {
        /// Joint name as sent.
        joint: String,
        /// What is wrong.
        problem: String,
    },
    /// No joint veer uses.
    #[error("no joint veer knows (ignored: {0})")]
    NoJoints(String),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Line {
    #[serde(default)]
    stamp_s: Option<f64>,
    #[serde(default)]
    person: u32,
    #[serde(default)]
    source: Option<String>,
    joints: BTreeMap<String, Vec<f64>>,
}

/// Parse one line, placing its points with `placement`.
pub fn parse_line(line: &str, placement: &Placement) -> Result<TrackerFrame, JsonLineError> {
    if line.len() > MAX_LINE_BYTES {
        return Err(JsonLineError::TooLong { len: line.len() });
    }
    let raw: Line = serde_json::from_str(line.trim()).map_err(|e| JsonLineError::Malformed(e.to_string()))?;
    if let Some(t) = raw.stamp_s
        && !(t.is_finite() && t >= 0.0)
    {
        return Err(JsonLineError::Malformed(format!("stamp_s = {t} must be a time ≥ 0 s")));
    }
    if let Some(s) = &raw.source
        && s.len() > MAX_SOURCE_LEN
    {
        return Err(JsonLineError::Malformed(format!("source of {} bytes, at most {MAX_SOURCE_LEN}", s.len())));
    }
    let mut joints: Vec<SkeletonJoint> = Vec::new();
    let mut ignored = Vec::new();
    for (name, v) in &raw.joints {
        let Some(joint) = tracker_joint(name) else {
            ignored.push(name.as_str());
            continue;
        };
        let bad = |problem: String| JsonLineError::Value { joint: name.clone(), problem };
        if !(3..=4).contains(&v.len()) {
            return Err(bad(format!("{} numbers, expected [x, y, z] or [x, y, z, confidence]", v.len())));
        }
        if let Some(x) = v.iter().find(|x| !x.is_finite()) {
            return Err(bad(format!("{x} is not finite")));
        }
        let confidence = v.get(3).copied().unwrap_or(1.0);
        if !(0.0..=1.0).contains(&confidence) {
            return Err(bad(format!("confidence {confidence} outside [0, 1]")));
        }
        if joints.iter().any(|j| j.joint == joint) {
            return Err(bad(format!("names {joint}, given twice under different names")));
        }
        let position_m = placement.apply(&Vector3::new(v[0], v[1], v[2]));
        joints.push(SkeletonJoint { joint, position_m, confidence: confidence as f32 });
    }
    if joints.is_empty() {
        return Err(JsonLineError::NoJoints(ignored.join(", ")));
    }
    derive_midpoints(&mut joints);
    // Finite numbers can still overflow to infinity in the placement (scale, turn) or a
    // midpoint (both hips at 1.7e308): refused like a non-finite number (tests/fuzz.rs checks it).
    if let Some(j) = joints.iter().find(|j| !j.position_m.iter().all(|x| x.is_finite())) {
        return Err(JsonLineError::Value {
            joint: j.joint.to_string(),
            problem: format!("position {:?} m in the cell is not finite (the numbers are too large)", j.position_m),
        });
    }
    joints.sort_by_key(|j| j.joint);
    Ok(TrackerFrame { stamp_s: raw.stamp_s, person: raw.person, source: raw.source, joints, ignored: ignored.len() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::BodyJoint;

    #[test]
    fn numbers_that_overflow_in_the_cell_are_refused() {
        // Finite in the line, infinite once the hips' midpoint is taken.
        let line = r#"{"joints": {"HipLeft": [1.7e308, 0.9, 2.0], "HipRight": [1.7e308, 0.9, 2.0]}}"#;
        let e = parse_line(line, &Placement::default()).unwrap_err().to_string();
        assert!(e.contains("not finite"), "{e}");
        let scaled = Placement { scale: 10.0, ..Placement::default() };
        let e = parse_line(r#"{"joints": {"head": [1e308, 1.7, 0]}}"#, &scaled).unwrap_err().to_string();
        assert!(e.contains("not finite"), "{e}");
    }

    #[test]
    fn a_kinect_line_becomes_veer_joints_in_the_cell() {
        let line = r#"{"stamp_s": 1.5, "person": 2, "source": "kinect", "joints": {"ShoulderLeft": [0.2, 1.4, 2.0, 0.9], "ShoulderRight": [-0.2, 1.4, 2.0], "HandTipLeft": [0, 0, 0]}}"#;
        let f = parse_line(line, &Placement::default()).unwrap();
        assert_eq!((f.stamp_s, f.person, f.ignored), (Some(1.5), 2, 1));
        // y-up (x, y, z) → cell (z, x, y); the neck is the shoulders' midpoint.
        let names: Vec<BodyJoint> = f.joints.iter().map(|j| j.joint).collect();
        assert_eq!(names, [BodyJoint::Neck, BodyJoint::LeftShoulder, BodyJoint::RightShoulder]);
        assert_eq!(f.joints[1].position_m, [2.0, 0.2, 1.4]);
        assert_eq!(f.joints[0].confidence, 0.9);
    }

    #[test]
    fn bad_lines_say_why() {
        let p = Placement::default();
        let e = |l: &str| parse_line(l, &p).unwrap_err().to_string();
        assert!(e("{\"joints\": ").contains("not a skeleton-json line"));
        assert!(e(r#"{"joints": {"head": [0, 1]}}"#).contains("2 numbers"));
        assert!(e(r#"{"joints": {"head": [0, 1, 2, 1.5]}}"#).contains("confidence 1.5"));
        // Out of f64's range: refused by the parser (there is no NaN or infinity in JSON).
        let huge = e(r#"{"joints": {"head": [0, 1, 1e999]}}"#);
        assert!(huge.contains("not a skeleton-json line") || huge.contains("not finite"), "{huge}");
        assert!(e(r#"{"joints": {"left_pinky": [0, 1, 2]}}"#).contains("ignored: left_pinky"));
        assert!(e(r#"{"joints": {"head": [0, 1, 2]}, "colour": 1}"#).contains("colour"));
        assert!(e(r#"{"joints": {"head": [0, 1, 2], "nose": [0, 1, 2]}}"#).contains("twice"));
        assert!(e(r#"{"stamp_s": -1, "joints": {"head": [0, 1, 2]}}"#).contains("stamp_s = -1"));
        let long = format!(r#"{{"joints": {{}}, "source": "{}"}}"#, "x".repeat(MAX_LINE_BYTES));
        assert!(e(&long).contains("at most 65536"));
        assert!(e("NaN").contains("not a skeleton-json line"));
    }
}
