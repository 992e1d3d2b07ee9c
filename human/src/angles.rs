//! The four angles of a human arm (section 6.2 of the paper, after Hayes et al. 2001): arm
//! flexion, arm abduction and external rotation at the shoulder, and the elbow angle.
//!
//! The torso frame: up `u` from the pelvis to the neck, lateral `l` from the right to the
//! left shoulder (made orthogonal to `u`), forward `f = l × u`. Each arm is measured in the
//! frame (forward, outward, up), outward being `+l` for the left arm and `−l` for the right,
//! so the right arm's angles are the left arm's of the mirrored person and both sides read
//! alike. With `a` the upper arm's direction (shoulder → elbow) and `b` the forearm's
//! (elbow → wrist), both in that frame:
//!
//! - the arm hangs down, elbow straight, forearm bending forward, at all angles 0;
//! - `a = Ry(−φ) · Rx(θ) · (0, 0, −1)`: flexion `φ = atan2(a_f, −a_u)` (arm raised forward
//!   is positive), abduction `θ = asin(a_o)` (raised sideways, outward, is positive);
//! - the elbow `ε = acos(a · b)`, 0 when straight;
//! - external rotation `ψ`: the angle about `−a` from the reference `r = Ry(−φ)·Rx(θ)·(1,0,0)`
//!   (where the forearm of a bent elbow points without rotation) to the forearm's part
//!   normal to `a`; positive turns a bent forearm outward.
//!
//! `φ` is undefined when the arm points straight sideways (`cos θ → 0`) and `ψ` when the
//! elbow is straight; [`arm_angles`] then keeps the previous value it is given.

use nalgebra::{Rotation3, Unit, Vector3};
use protocol::{BodyJoint, Skeleton};

/// Which arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// The person's left arm.
    Left,
    /// The person's right arm.
    Right,
}

impl Side {
    /// Shoulder, elbow, wrist of this side.
    pub fn joints(self) -> [BodyJoint; 3] {
        match self {
            Side::Left => [BodyJoint::LeftShoulder, BodyJoint::LeftElbow, BodyJoint::LeftWrist],
            Side::Right => [BodyJoint::RightShoulder, BodyJoint::RightElbow, BodyJoint::RightWrist],
        }
    }
}

/// The four angles of one arm (rad).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmAngles {
    /// Arm flexion φ (forward positive).
    pub flexion_rad: f64,
    /// Arm abduction θ (outward positive).
    pub abduction_rad: f64,
    /// External rotation ψ.
    pub external_rotation_rad: f64,
    /// Elbow flexion ε (0 straight).
    pub elbow_rad: f64,
}

impl ArmAngles {
    /// The angles as (flexion, abduction, external rotation, elbow).
    pub fn as_array(&self) -> [f64; 4] {
        [self.flexion_rad, self.abduction_rad, self.external_rotation_rad, self.elbow_rad]
    }
}

/// Why the angles could not be measured.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AngleError {
    /// A joint is not in the skeleton, or below the confidence threshold.
    #[error("{joint} not seen (or confidence below {min_confidence})")]
    Unseen {
        /// Joint.
        joint: BodyJoint,
        /// Threshold.
        min_confidence: f32,
    },
    /// Two joints on top of each other: no direction.
    #[error("{what} has no direction (joints closer than 1 mm)")]
    Degenerate {
        /// Which segment.
        what: &'static str,
    },
}

/// Below this `cos θ` (arm within ~6° of straight sideways) flexion is held.
const FLEXION_SINGULAR: f64 = 0.1;
/// Below this `sin ε` (elbow within ~6° of straight) external rotation is held.
const ROTATION_SINGULAR: f64 = 0.1;

fn unit(v: Vector3<f64>, what: &'static str) -> Result<Vector3<f64>, AngleError> {
    let n = v.norm();
    if n < 1e-3 { Err(AngleError::Degenerate { what }) } else { Ok(v / n) }
}

/// The angles of arm `side` of `sk`, using only joints seen with at least `min_confidence`;
/// `previous` supplies φ and ψ where they are undefined.
pub fn arm_angles(
    sk: &Skeleton,
    side: Side,
    min_confidence: f32,
    previous: &ArmAngles,
) -> Result<ArmAngles, AngleError> {
    let get = |joint| {
        sk.joint(joint)
            .filter(|j| j.confidence >= min_confidence)
            .map(|j| Vector3::from(j.position_m))
            .ok_or(AngleError::Unseen { joint, min_confidence })
    };
    let pelvis = get(BodyJoint::Pelvis)?;
    let neck = get(BodyJoint::Neck)?;
    let (ls, rs) = (get(BodyJoint::LeftShoulder)?, get(BodyJoint::RightShoulder)?);
    let [s, e, w] = side.joints();
    let (s, e, w) = (get(s)?, get(e)?, get(w)?);
    let u = unit(neck - pelvis, "the torso (pelvis → neck)")?;
    let lat = ls - rs;
    let l = unit(lat - u * lat.dot(&u), "the shoulder line")?;
    let f = l.cross(&u);
    let out = if side == Side::Left { l } else { -l };
    let frame = |v: Vector3<f64>| Vector3::new(v.dot(&f), v.dot(&out), v.dot(&u));
    let a = frame(unit(e - s, "the upper arm")?);
    let b = frame(unit(w - e, "the forearm")?);
    let abduction = a.y.clamp(-1.0, 1.0).asin();
    let flexion = if abduction.cos() < FLEXION_SINGULAR { previous.flexion_rad } else { a.x.atan2(-a.z) };
    let elbow = a.dot(&b).clamp(-1.0, 1.0).acos();
    let r = shoulder(flexion, abduction) * Vector3::x();
    let b_perp = b - a * a.dot(&b);
    let rotation = if b_perp.norm() < ROTATION_SINGULAR {
        previous.external_rotation_rad
    } else {
        r.cross(&b_perp).dot(&-a).atan2(r.dot(&b_perp))
    };
    Ok(ArmAngles { flexion_rad: flexion, abduction_rad: abduction, external_rotation_rad: rotation, elbow_rad: elbow })
}

/// `Ry(−φ) · Rx(θ)`: the shoulder's rotation in the arm frame (forward, outward, up).
fn shoulder(flexion: f64, abduction: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::y_axis(), -flexion) * Rotation3::from_axis_angle(&Vector3::x_axis(), abduction)
}

/// Directions (upper arm, forearm) in the arm frame (forward, outward, up) of `angles`: the
/// inverse of [`arm_angles`], for tests and synthetic skeletons.
pub fn arm_directions(angles: &ArmAngles) -> (Vector3<f64>, Vector3<f64>) {
    let r_sh = shoulder(angles.flexion_rad, angles.abduction_rad);
    let a = r_sh * -Vector3::z();
    let r = r_sh * Vector3::x();
    let turn = Rotation3::from_axis_angle(&Unit::new_normalize(-a), angles.external_rotation_rad);
    let b = a * angles.elbow_rad.cos() + turn * r * angles.elbow_rad.sin();
    (a, b)
}
