//! The planar 4-DOF laboratory arm of section 6 of the paper (Fig. 13).
//!
//! The paper gives link masses m = (0.83, 0.44, 0.18, 0.045) kg but only three link lengths
//! l = (0.184, 0.184, 0.203) m for four links. We take **l₄ = 0.2 m**: the reach becomes
//! 0.771 m, and the experimental path of section 6.1,
//! `x_d = [0.4 − 0.2 sin(2πt/8), −0.1 + 0.1 sin(2πt/4)]`, whose farthest point from the base is
//! |(0.6, −0.2)| = 0.632 m, then needs at most 82 % of the reach, so the arm keeps the
//! redundancy that avoidance needs everywhere on it (with a short fourth link, e.g. 0.1 m,
//! the path would pass within 6 % of full stretch).
//!
//! The arm moves in the horizontal x–y plane (joint axes along world z, gravity along −z,
//! so gravity exerts no joint torque). Each link is modelled as a thin rod of radius 1 cm
//! with its mass at mid-length; its collision shape is a capsule of radius 1.5 cm along the
//! link. Limits are not in the paper and are our choice for a small backdrivable arm:
//! ±170°, 5 rad/s, torques (10, 6, 3, 1.5) N·m.

use nalgebra::Vector3;

use crate::model::{ArmModel, Capsule, Inertial, Joint, JointLimits, Link};
use crate::spatial::Pose;

/// Link lengths (m); the fourth is our choice (see the module docs).
pub const LAB_ARM_LINK_LENGTHS_M: [f64; 4] = [0.184, 0.184, 0.203, 0.2];
/// Link masses from the paper (kg).
pub const LAB_ARM_LINK_MASSES_KG: [f64; 4] = [0.83, 0.44, 0.18, 0.045];
const ROD_RADIUS_M: f64 = 0.01;
const CAPSULE_RADIUS_M: f64 = 0.015;
const TAU_MAX_NM: [f64; 4] = [10.0, 6.0, 3.0, 1.5];

/// The planar 4-DOF lab arm, base at the world origin.
pub fn lab_arm() -> ArmModel {
    let mut joints = Vec::with_capacity(4);
    let mut links = Vec::with_capacity(4);
    for i in 0..4 {
        let l = LAB_ARM_LINK_LENGTHS_M[i];
        let m = LAB_ARM_LINK_MASSES_KG[i];
        let origin = if i == 0 { Pose::IDENTITY } else { Pose::translation(LAB_ARM_LINK_LENGTHS_M[i - 1], 0.0, 0.0) };
        joints.push(Joint {
            name: format!("lab_joint_{}", i + 1),
            origin,
            axis: Vector3::z(),
            limits: JointLimits {
                q_min_rad: -170f64.to_radians(),
                q_max_rad: 170f64.to_radians(),
                qd_max_rad_s: 5.0,
                tau_max_nm: TAU_MAX_NM[i],
            },
        });
        links.push(Link {
            name: format!("lab_link_{}", i + 1),
            inertial: Inertial {
                mass_kg: m,
                com_m: Vector3::new(l / 2.0, 0.0, 0.0),
                inertia_kgm2: Inertial::cylinder_inertia(m, ROD_RADIUS_M, l, 0),
            },
            colliders: vec![Capsule { a: Vector3::zeros(), b: Vector3::new(l, 0.0, 0.0), radius_m: CAPSULE_RADIUS_M }],
        });
    }
    ArmModel {
        name: "lab-arm".into(),
        base_name: "lab_base".into(),
        base: Pose::IDENTITY,
        base_colliders: vec![],
        joints,
        links,
        tool: Pose::translation(LAB_ARM_LINK_LENGTHS_M[3], 0.0, 0.0),
        tool_name: "lab_ee".into(),
        gravity_m_s2: Vector3::new(0.0, 0.0, -crate::model::GRAVITY_M_S2),
    }
}
