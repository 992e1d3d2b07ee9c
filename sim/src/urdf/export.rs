//! URDF export: a cell as one URDF robot, capsules as `veer_capsule` cylinders.

use nalgebra::{Matrix3, Vector3};

use crate::model::{Capsule, Cell};
use crate::spatial::Pose;

use super::{CAPSULE_TAG, UrdfError};

fn u_pose(p: &Pose) -> urdf_rs::Pose {
    urdf_rs::Pose { xyz: urdf_rs::Vec3(p.p.into()), rpy: urdf_rs::Vec3(Pose::rpy(&p.r)) }
}

fn empty_link(name: &str) -> urdf_rs::Link {
    urdf_rs::Link { name: name.into(), inertial: urdf_rs::Inertial::default(), visual: vec![], collision: vec![] }
}

fn capsule_collision(c: &Capsule) -> urdf_rs::Collision {
    let axis = c.b - c.a;
    let len = axis.norm();
    let mid = (c.a + c.b) * 0.5;
    if len < 1e-12 {
        return urdf_rs::Collision {
            name: None,
            origin: u_pose(&Pose { r: Matrix3::identity(), p: mid }),
            geometry: urdf_rs::Geometry::Sphere { radius: c.radius_m },
        };
    }
    let z = axis / len;
    // Rotation taking local z onto the capsule axis.
    let r = nalgebra::Rotation3::rotation_between(&Vector3::z(), &z)
        .unwrap_or_else(|| nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
    urdf_rs::Collision {
        name: Some(CAPSULE_TAG.into()),
        origin: u_pose(&Pose { r: *r.matrix(), p: mid }),
        geometry: urdf_rs::Geometry::Cylinder { radius: c.radius_m, length: len },
    }
}

fn fixed_joint(name: &str, parent: &str, child: &str, origin: &Pose) -> urdf_rs::Joint {
    urdf_rs::Joint {
        name: name.into(),
        joint_type: urdf_rs::JointType::Fixed,
        origin: u_pose(origin),
        parent: urdf_rs::LinkName { link: parent.into() },
        child: urdf_rs::LinkName { link: child.into() },
        axis: urdf_rs::Axis::default(),
        limit: urdf_rs::JointLimit::default(),
        calibration: None,
        dynamics: None,
        mimic: None,
        safety_controller: None,
    }
}

/// The cell as a URDF document.
pub fn to_urdf_string(cell: &Cell) -> Result<String, UrdfError> {
    cell.validate()?;
    let mut links = Vec::new();
    let mut joints = Vec::new();
    let single_at_origin = cell.arms.len() == 1 && cell.arms[0].base == Pose::IDENTITY;
    if !single_at_origin {
        links.push(empty_link("world"));
    }
    for arm in &cell.arms {
        let mut base = empty_link(&arm.base_name);
        base.collision = arm.base_colliders.iter().map(capsule_collision).collect();
        links.push(base);
        if !single_at_origin {
            joints.push(fixed_joint(&format!("{}_mount", arm.base_name), "world", &arm.base_name, &arm.base));
        }
        let mut parent = arm.base_name.clone();
        for (j, l) in arm.joints.iter().zip(&arm.links) {
            let i = &l.inertial.inertia_kgm2;
            links.push(urdf_rs::Link {
                name: l.name.clone(),
                inertial: urdf_rs::Inertial {
                    origin: u_pose(&Pose { r: Matrix3::identity(), p: l.inertial.com_m }),
                    mass: urdf_rs::Mass { value: l.inertial.mass_kg },
                    inertia: urdf_rs::Inertia {
                        ixx: i[(0, 0)],
                        ixy: i[(0, 1)],
                        ixz: i[(0, 2)],
                        iyy: i[(1, 1)],
                        iyz: i[(1, 2)],
                        izz: i[(2, 2)],
                    },
                },
                visual: vec![],
                collision: l.colliders.iter().map(capsule_collision).collect(),
            });
            let lim = &j.limits;
            let unbounded = lim.q_min_rad == f64::NEG_INFINITY && lim.q_max_rad == f64::INFINITY;
            joints.push(urdf_rs::Joint {
                name: j.name.clone(),
                joint_type: if unbounded { urdf_rs::JointType::Continuous } else { urdf_rs::JointType::Revolute },
                origin: u_pose(&j.origin),
                parent: urdf_rs::LinkName { link: parent.clone() },
                child: urdf_rs::LinkName { link: l.name.clone() },
                axis: urdf_rs::Axis { xyz: urdf_rs::Vec3(j.axis.into()) },
                limit: urdf_rs::JointLimit {
                    lower: if unbounded { 0.0 } else { lim.q_min_rad },
                    upper: if unbounded { 0.0 } else { lim.q_max_rad },
                    effort: lim.tau_max_nm,
                    velocity: lim.qd_max_rad_s,
                    ..urdf_rs::JointLimit::default()
                },
                calibration: None,
                dynamics: None,
                mimic: None,
                safety_controller: None,
            });
            parent = l.name.clone();
        }
        links.push(empty_link(&arm.tool_name));
        joints.push(fixed_joint(&format!("{}_joint", arm.tool_name), &parent, &arm.tool_name, &arm.tool));
    }
    let robot = urdf_rs::Robot { name: cell.name.clone(), version: None, links, joints, materials: vec![] };
    urdf_rs::write_to_string(&robot).map_err(|e| UrdfError::Write(e.to_string()))
}
