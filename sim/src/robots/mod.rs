//! The built-in robots of the paper: the planar 4-DOF lab arm, the KUKA LWR4 and the
//! dual-LWR cell.

mod kuka_lwr;
mod planar_arm;

pub use kuka_lwr::{DualLwrBases, dual_lwr, lwr, lwr_dh};
pub use planar_arm::{LAB_ARM_LINK_LENGTHS_M, LAB_ARM_LINK_MASSES_KG, lab_arm};

use crate::model::{ArmModel, Capsule, Cell, Inertial, Joint, JointLimits, Link};
use crate::spatial::Pose;
use nalgebra::{Matrix3, Vector3};

/// Names accepted by [`builtin`].
pub const BUILTIN_NAMES: [&str; 3] = ["lab-arm", "lwr", "dual-lwr"];

/// A built-in robot cell by name (`lab-arm`, `lwr`, `dual-lwr`).
pub fn builtin(name: &str) -> Option<Cell> {
    match name {
        "lab-arm" => Some(Cell { name: name.into(), arms: vec![lab_arm()] }),
        "lwr" => Some(Cell { name: name.into(), arms: vec![lwr("lwr", Pose::IDENTITY)] }),
        "dual-lwr" => Some(dual_lwr(&DualLwrBases::default())),
        _ => None,
    }
}

/// Geometry and mass of one link given in the world frame with the arm at `q = 0`;
/// [`chain_from_zero_pose`] moves it into the link frame. Lets a model be written down
/// the way data sheets and URDFs of upright arms state it.
pub(crate) struct ZeroPoseLink {
    pub mass_kg: f64,
    pub com_m: Vector3<f64>,
    pub inertia_kgm2: Matrix3<f64>,
    pub capsules: Vec<(Vector3<f64>, Vector3<f64>, f64)>,
}

/// Build an arm from joint origins and link data stated at the zero pose.
pub(crate) fn chain_from_zero_pose(
    name: &str,
    base: Pose,
    joints: Vec<(String, Pose, JointLimits)>,
    links: Vec<ZeroPoseLink>,
    tool: Pose,
    base_capsules: Vec<(Vector3<f64>, Vector3<f64>, f64)>,
) -> ArmModel {
    let mut frame = Pose::IDENTITY;
    let mut out_joints = Vec::with_capacity(joints.len());
    let mut out_links = Vec::with_capacity(joints.len());
    for (i, ((jname, origin, limits), link)) in joints.into_iter().zip(links).enumerate() {
        frame = frame.compose(&origin);
        let inv = frame.inverse();
        out_joints.push(Joint { name: jname, origin, axis: Vector3::z(), limits });
        out_links.push(Link {
            name: format!("{name}_link_{}", i + 1),
            inertial: Inertial {
                mass_kg: link.mass_kg,
                com_m: inv.transform_point(&link.com_m),
                inertia_kgm2: inv.r * link.inertia_kgm2 * inv.r.transpose(),
            },
            colliders: link
                .capsules
                .iter()
                .map(|(a, b, r)| Capsule { a: inv.transform_point(a), b: inv.transform_point(b), radius_m: *r })
                .collect(),
        });
    }
    ArmModel {
        name: name.into(),
        base_name: format!("{name}_base"),
        base,
        base_colliders: base_capsules.into_iter().map(|(a, b, r)| Capsule { a, b, radius_m: r }).collect(),
        joints: out_joints,
        links: out_links,
        tool,
        tool_name: format!("{name}_ee"),
        gravity_m_s2: Vector3::new(0.0, 0.0, -crate::model::GRAVITY_M_S2),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_validate() {
        for name in BUILTIN_NAMES {
            let cell = builtin(name).unwrap_or_else(|| panic!("{name} missing"));
            cell.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
        }
        assert!(builtin("nope").is_none());
    }
}
