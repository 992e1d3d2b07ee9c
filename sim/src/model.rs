//! Robot models as data: a serial chain of revolute joints with limits, inertials and
//! collision capsules, and a cell of one or more such arms.
//!
//! Frames follow URDF: joint `i` sits at `origin_i` in the frame of link `i − 1` (the base
//! for `i = 0`) and rotates link `i` about `axis_i` (a unit vector in the joint frame), so
//! the world pose of link `i` is `base · Π_k (origin_k · Rot(axis_k, q_k))`. The end effector
//! is a fixed `tool` frame on the last link.

use nalgebra::{Matrix3, Vector3};

use crate::spatial::Pose;

/// Joint limits, SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position limit (rad).
    pub q_min_rad: f64,
    /// Upper position limit (rad).
    pub q_max_rad: f64,
    /// Velocity limit, symmetric (rad/s).
    pub qd_max_rad_s: f64,
    /// Torque limit, symmetric (N·m).
    pub tau_max_nm: f64,
}

/// A revolute joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Joint name (unique in the model).
    pub name: String,
    /// Pose of the joint frame in the parent link frame.
    pub origin: Pose,
    /// Unit rotation axis in the joint frame.
    pub axis: Vector3<f64>,
    /// Position, velocity and torque limits.
    pub limits: JointLimits,
}

/// Mass properties of a link, in the link frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertial {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Centre of mass in the link frame (m).
    pub com_m: Vector3<f64>,
    /// Rotational inertia about the centre of mass, link-frame axes (kg·m²).
    pub inertia_kgm2: Matrix3<f64>,
}

impl Inertial {
    /// Inertia of a solid cuboid with edges `x`, `y`, `z` (m) about its centre.
    pub fn cuboid_inertia(mass_kg: f64, x: f64, y: f64, z: f64) -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::new(
            mass_kg * (y * y + z * z) / 12.0,
            mass_kg * (x * x + z * z) / 12.0,
            mass_kg * (x * x + y * y) / 12.0,
        ))
    }

    /// Inertia of a solid cylinder of radius `r` and length `l` along `axis` (0 = x, 2 = z).
    pub fn cylinder_inertia(mass_kg: f64, r: f64, l: f64, axis: usize) -> Matrix3<f64> {
        let along = mass_kg * r * r / 2.0;
        let across = mass_kg * (3.0 * r * r + l * l) / 12.0;
        let mut d = Vector3::repeat(across);
        d[axis] = along;
        Matrix3::from_diagonal(&d)
    }
}

/// A capsule: the set of points within `radius_m` of the segment `a`–`b` (link frame).
/// A sphere is a capsule with `a == b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// First end point of the core segment (m).
    pub a: Vector3<f64>,
    /// Second end point of the core segment (m).
    pub b: Vector3<f64>,
    /// Radius (m).
    pub radius_m: f64,
}

/// A rigid link carried by one joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// Link name (unique in the model).
    pub name: String,
    /// Mass properties.
    pub inertial: Inertial,
    /// Collision geometry in the link frame.
    pub colliders: Vec<Capsule>,
}

/// A serial arm of revolute joints.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmModel {
    /// Model name.
    pub name: String,
    /// Name of the base link.
    pub base_name: String,
    /// World pose of the base frame.
    pub base: Pose,
    /// Static collision geometry on the base (base frame).
    pub base_colliders: Vec<Capsule>,
    /// Joints, base to tip. `joints[i]` moves `links[i]`.
    pub joints: Vec<Joint>,
    /// Links, base to tip.
    pub links: Vec<Link>,
    /// End-effector frame in the last link frame.
    pub tool: Pose,
    /// Name of the end-effector frame.
    pub tool_name: String,
    /// Gravity acceleration in world coordinates (m/s²).
    pub gravity_m_s2: Vector3<f64>,
}

/// Standard gravity along −z (m/s²), the value Pinocchio uses.
pub const GRAVITY_M_S2: f64 = 9.81;

/// The most joints one arm may have (sizes fixed buffers in the hot paths).
pub const MAX_DOF: usize = 16;

/// Why a model is not usable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// The model has no joints, or more than [`MAX_DOF`].
    #[error("model `{model}` has {dof} joints; a model needs 1 to {max} revolute joints", max = MAX_DOF)]
    JointCount {
        /// Model name.
        model: String,
        /// Joint count found.
        dof: usize,
    },
    /// `joints` and `links` differ in length.
    #[error("model `{model}` has {joints} joints but {links} links; each joint moves one link")]
    LinkCount {
        /// Model name.
        model: String,
        /// Joint count.
        joints: usize,
        /// Link count.
        links: usize,
    },
    /// A number in the model is NaN or infinite.
    #[error("model `{model}`: {what} is not finite ({value})")]
    NonFinite {
        /// Model name.
        model: String,
        /// Which value.
        what: String,
        /// The offending value.
        value: f64,
    },
    /// A value is outside its physical range.
    #[error("model `{model}`: {what} = {value} is out of range ({expected})")]
    OutOfRange {
        /// Model name.
        model: String,
        /// Which value.
        what: String,
        /// The offending value.
        value: f64,
        /// What would be valid.
        expected: &'static str,
    },
}

impl ArmModel {
    /// Number of joints.
    #[inline]
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Check that the model is physically meaningful: counts, finite numbers, positive
    /// masses, unit axes, valid limits, inertia tensors symmetric positive semi-definite
    /// satisfying the triangle inequality.
    pub fn validate(&self) -> Result<(), ModelError> {
        let model = || self.name.clone();
        let n = self.dof();
        if n == 0 || n > MAX_DOF {
            return Err(ModelError::JointCount { model: model(), dof: n });
        }
        if self.links.len() != n {
            return Err(ModelError::LinkCount { model: model(), joints: n, links: self.links.len() });
        }
        let finite = |what: String, v: f64| -> Result<(), ModelError> {
            if v.is_finite() { Ok(()) } else { Err(ModelError::NonFinite { model: model(), what, value: v }) }
        };
        let range = |what: String, v: f64, ok: bool, expected: &'static str| -> Result<(), ModelError> {
            if ok { Ok(()) } else { Err(ModelError::OutOfRange { model: model(), what, value: v, expected }) }
        };
        for (k, v) in
            self.base.r.iter().chain(self.base.p.iter()).chain(self.tool.r.iter()).chain(self.tool.p.iter()).enumerate()
        {
            finite(format!("base/tool transform entry {k}"), *v)?;
        }
        for (k, v) in self.gravity_m_s2.iter().enumerate() {
            finite(format!("gravity[{k}]"), *v)?;
        }
        for (j, l) in self.joints.iter().zip(&self.links) {
            for (k, v) in j.origin.r.iter().chain(j.origin.p.iter()).chain(j.axis.iter()).enumerate() {
                finite(format!("joint `{}` origin/axis entry {k}", j.name), *v)?;
            }
            let an = j.axis.norm();
            range(format!("joint `{}` axis norm", j.name), an, (an - 1.0).abs() < 1e-9, "a unit vector")?;
            let lim = &j.limits;
            finite(format!("joint `{}` q_min_rad", j.name), lim.q_min_rad)
                .or_else(|e| if lim.q_min_rad == f64::NEG_INFINITY { Ok(()) } else { Err(e) })?;
            finite(format!("joint `{}` q_max_rad", j.name), lim.q_max_rad)
                .or_else(|e| if lim.q_max_rad == f64::INFINITY { Ok(()) } else { Err(e) })?;
            range(
                format!("joint `{}` q_min_rad", j.name),
                lim.q_min_rad,
                !lim.q_min_rad.is_nan() && lim.q_min_rad < lim.q_max_rad,
                "below q_max_rad",
            )?;
            range(format!("joint `{}` qd_max_rad_s", j.name), lim.qd_max_rad_s, lim.qd_max_rad_s > 0.0, "> 0")?;
            range(format!("joint `{}` tau_max_nm", j.name), lim.tau_max_nm, lim.tau_max_nm > 0.0, "> 0")?;
            let i = &l.inertial;
            finite(format!("link `{}` mass", l.name), i.mass_kg)?;
            range(format!("link `{}` mass_kg", l.name), i.mass_kg, i.mass_kg >= 0.0, ">= 0")?;
            for (k, v) in i.com_m.iter().chain(i.inertia_kgm2.iter()).enumerate() {
                finite(format!("link `{}` com/inertia entry {k}", l.name), *v)?;
            }
            let asym = (i.inertia_kgm2 - i.inertia_kgm2.transpose()).abs().max();
            range(format!("link `{}` inertia asymmetry", l.name), asym, asym <= 1e-12, "a symmetric tensor")?;
            let eig = i.inertia_kgm2.symmetric_eigenvalues();
            let (e0, e1, e2) = (eig[0], eig[1], eig[2]);
            let min = e0.min(e1).min(e2);
            range(format!("link `{}` smallest principal inertia", l.name), min, min >= -1e-12, ">= 0")?;
            let tri = (e0 + e1 - e2).min(e1 + e2 - e0).min(e0 + e2 - e1);
            range(format!("link `{}` principal inertia triangle inequality slack", l.name), tri, tri >= -1e-9, ">= 0")?;
            for c in &l.colliders {
                for v in c.a.iter().chain(c.b.iter()) {
                    finite(format!("link `{}` collider point", l.name), *v)?;
                }
                range(
                    format!("link `{}` collider radius_m", l.name),
                    c.radius_m,
                    c.radius_m > 0.0 && c.radius_m.is_finite(),
                    "> 0",
                )?;
            }
        }
        let total: f64 = self.links.iter().map(|l| l.inertial.mass_kg).sum();
        range("total link mass_kg".into(), total, total > 0.0, "> 0")?;
        Ok(())
    }

    /// Names of the joints, base to tip.
    pub fn joint_names(&self) -> impl Iterator<Item = &str> {
        self.joints.iter().map(|j| j.name.as_str())
    }
}

/// One or more arms sharing a world, e.g. the dual-LWR cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// Cell name.
    pub name: String,
    /// The arms; their joints are numbered arm 0 first, then arm 1, ….
    pub arms: Vec<ArmModel>,
}

impl Cell {
    /// Total number of joints over all arms.
    pub fn dof(&self) -> usize {
        self.arms.iter().map(ArmModel::dof).sum()
    }

    /// Validate every arm, and that joint and link names are unique across the cell.
    pub fn validate(&self) -> Result<(), ModelError> {
        let mut seen = std::collections::HashSet::new();
        for arm in &self.arms {
            arm.validate()?;
            for name in arm.joints.iter().map(|j| &j.name).chain(arm.links.iter().map(|l| &l.name)) {
                if !seen.insert(name.clone()) {
                    return Err(ModelError::OutOfRange {
                        model: self.name.clone(),
                        what: format!("name `{name}` occurs twice"),
                        value: f64::NAN,
                        expected: "unique joint and link names",
                    });
                }
            }
        }
        Ok(())
    }
}
