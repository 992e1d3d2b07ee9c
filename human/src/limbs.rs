//! A person's limbs as obstacles: upper arms, forearms and the torso as capsules (the
//! shape the protocol's obstacle sets already carry), so a robot sharing the workspace with
//! the person can keep clear of them like of any other obstacle.

use nalgebra::{UnitQuaternion, Vector3};
use protocol::{BodyJoint, ObstacleMsg, ShapeMsg, Skeleton};
use serde::{Deserialize, Serialize};

/// Limb radii and the id range of their obstacles. Defaults: 5 cm upper arm, 4 cm forearm,
/// 15 cm torso, ids from 1000.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LimbParams {
    /// Upper-arm capsule radius (m). Default 0.05.
    pub upper_arm_radius_m: f64,
    /// Forearm capsule radius (m). Default 0.04.
    pub forearm_radius_m: f64,
    /// Torso capsule radius (m). Default 0.15.
    pub torso_radius_m: f64,
    /// Id of the first limb obstacle; person `p`'s limbs take `first_id + 8 p …`. Default 1000.
    pub first_id: u32,
    /// Minimum confidence of both end joints. Default 0.5.
    pub min_confidence: f32,
}

impl Default for LimbParams {
    fn default() -> Self {
        Self {
            upper_arm_radius_m: 0.05,
            forearm_radius_m: 0.04,
            torso_radius_m: 0.15,
            first_id: 1000,
            min_confidence: 0.5,
        }
    }
}

/// The limbs: (from, to, which radius).
const LIMBS: [(BodyJoint, BodyJoint, usize); 5] = [
    (BodyJoint::Pelvis, BodyJoint::Neck, 2),
    (BodyJoint::LeftShoulder, BodyJoint::LeftElbow, 0),
    (BodyJoint::LeftElbow, BodyJoint::LeftWrist, 1),
    (BodyJoint::RightShoulder, BodyJoint::RightElbow, 0),
    (BodyJoint::RightElbow, BodyJoint::RightWrist, 1),
];

/// Number of limbs a person has here.
pub const LIMB_COUNT: usize = LIMBS.len();

/// One limb as a capsule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limb {
    /// Obstacle id: `first_id + 8 · person + k`.
    pub id: u32,
    /// Centre (m).
    pub center_m: Vector3<f64>,
    /// Rotation taking z to the limb's axis.
    pub rotation: UnitQuaternion<f64>,
    /// Half the length between the joints (m).
    pub half_length_m: f64,
    /// Radius (m).
    pub radius_m: f64,
}

fn segment(s: &Skeleton, p: &LimbParams, a: BodyJoint, b: BodyJoint) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let (a, b) = (s.joint(a)?, s.joint(b)?);
    (a.confidence >= p.min_confidence && b.confidence >= p.min_confidence)
        .then(|| (Vector3::from(a.position_m), Vector3::from(b.position_m)))
}

/// The limbs of `sk` seen with enough confidence.
pub fn limbs(sk: &Skeleton, p: &LimbParams) -> Vec<Limb> {
    let radii = [p.upper_arm_radius_m, p.forearm_radius_m, p.torso_radius_m];
    let mut out = Vec::with_capacity(LIMBS.len());
    for (k, (a, b, r)) in LIMBS.into_iter().enumerate() {
        let Some((pa, pb)) = segment(sk, p, a, b) else { continue };
        let axis = pb - pa;
        let rotation = UnitQuaternion::rotation_between(&Vector3::z(), &axis)
            .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
        out.push(Limb {
            id: p.first_id + 8 * sk.person_id + k as u32,
            center_m: (pa + pb) * 0.5,
            rotation,
            half_length_m: 0.5 * axis.norm(),
            radius_m: radii[r],
        });
    }
    out
}

/// Capsule obstacles of the limbs of `sk` seen with enough confidence, appended to `out`;
/// `velocity_m_s` of each is the centre's change since `previous` over `dt_s` (0 without).
pub fn limb_obstacles(sk: &Skeleton, p: &LimbParams, previous: Option<(&Skeleton, f64)>, out: &mut Vec<ObstacleMsg>) {
    let before = previous.filter(|(_, dt)| *dt > 0.0).map(|(s, dt)| (limbs(s, p), dt));
    for l in limbs(sk, p) {
        let velocity = before
            .as_ref()
            .and_then(|(ls, dt)| ls.iter().find(|o| o.id == l.id).map(|o| (l.center_m - o.center_m) / *dt))
            .unwrap_or_else(Vector3::zeros);
        let q = l.rotation;
        out.push(ObstacleMsg {
            id: l.id,
            shape: ShapeMsg::Capsule { half_length_m: l.half_length_m, radius_m: l.radius_m },
            position_m: l.center_m.into(),
            orientation_xyzw: protocol::orientation::xyzw(&q),
            velocity_m_s: velocity.into(),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::SkeletonJoint;

    #[test]
    fn a_forearm_becomes_a_capsule_along_it() {
        let j = |joint, p: [f64; 3]| SkeletonJoint { joint, position_m: p, confidence: 1.0 };
        let sk = Skeleton::new(
            0,
            "t",
            1,
            vec![j(BodyJoint::LeftElbow, [0.0, 0.0, 1.0]), j(BodyJoint::LeftWrist, [0.3, 0.0, 1.0])],
        );
        let mut out = Vec::new();
        limb_obstacles(&sk, &LimbParams::default(), None, &mut out);
        assert_eq!(out.len(), 1);
        let o = &out[0];
        assert_eq!(o.id, 1000 + 8 + 2);
        assert_eq!(o.shape, ShapeMsg::Capsule { half_length_m: 0.15, radius_m: 0.04 });
        let q = protocol::orientation::unit_quaternion(&o.orientation_xyzw);
        assert!((q * Vector3::z() - Vector3::x()).norm() < 1e-12, "the capsule's z is the forearm");
        let mut moved = sk.clone();
        moved.joints[1].position_m = [0.3, 0.2, 1.0];
        out.clear();
        limb_obstacles(&moved, &LimbParams::default(), Some((&sk, 0.5)), &mut out);
        assert!((Vector3::from(out[0].velocity_m_s) - Vector3::new(0.0, 0.2, 0.0)).norm() < 1e-12);
    }
}
