//! URDF import and export (via `urdf-rs`), so a user can bring another serial arm of
//! revolute joints, and so external tools (Pinocchio) can load veer's models.
//!
//! Export writes one `<robot>`: for a single arm whose base is the world origin the base
//! link is the root; otherwise a `world` link carries each arm's base by a fixed joint.
//! Capsules are written as `<cylinder>` collision elements named [`CAPSULE_TAG`] (the core
//! segment along the local z axis; standard URDF has no capsule) and spheres as `<sphere>`. The end effector is a massless link on a fixed joint.
//!
//! Import accepts a tree whose root holds one or more serial chains of revolute (or
//! continuous) joints. Fixed joints inside a chain are merged: their links' inertia is
//! lumped into the moving link and their transforms fold into the next joint origin. The
//! last fixed link of a chain becomes the end-effector frame. Collision cylinders and
//! boxes become enclosing capsules; meshes are skipped with a warning.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Matrix3, Vector3};

use crate::model::{ArmModel, Capsule, Cell, Inertial, Joint, JointLimits, Link, ModelError};
use crate::spatial::{Pose, SpatialInertia};

/// Why a URDF could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum UrdfError {
    /// The XML is not a URDF `urdf-rs` can parse.
    #[error("cannot parse URDF: {0}")]
    Parse(String),
    /// The file cannot be read.
    #[error("cannot read URDF file {path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// No single root link.
    #[error("URDF has {0} root links; expected exactly one")]
    Roots(usize),
    /// A joint references a missing link.
    #[error("joint `{joint}` references unknown link `{link}`")]
    UnknownLink {
        /// Joint name.
        joint: String,
        /// Link name.
        link: String,
    },
    /// A joint of a type veer does not model.
    #[error("joint `{joint}` is {kind}; veer models revolute, continuous and fixed joints only")]
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// Its type.
        kind: String,
    },
    /// A link starts two moving chains.
    #[error("link `{0}` branches into more than one chain of moving joints; an arm must be serial")]
    NotSerial(String),
    /// No revolute joints.
    #[error("URDF has no revolute or continuous joints")]
    NoJoints,
    /// The resulting model is invalid.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// Serialisation failed.
    #[error("cannot write URDF: {0}")]
    Write(String),
}

/// A URDF import: the cell and what was approximated or skipped.
#[derive(Debug, Clone)]
pub struct UrdfImport {
    /// The arms found.
    pub cell: Cell,
    /// Human-readable notes on approximations (meshes skipped, boxes enclosed, …).
    pub warnings: Vec<String>,
}

/// Collision elements named so hold a capsule written as its core cylinder: standard URDF
/// (urdfdom, Pinocchio) has no `<capsule>`, so veer writes `<cylinder>` and reads it back as
/// the capsule with that core segment and radius.
pub const CAPSULE_TAG: &str = "veer_capsule";

fn u_pose(p: &Pose) -> urdf_rs::Pose {
    urdf_rs::Pose { xyz: urdf_rs::Vec3(p.p.into()), rpy: urdf_rs::Vec3(Pose::rpy(&p.r)) }
}

fn from_u_pose(p: &urdf_rs::Pose) -> Pose {
    Pose { r: Pose::rotation_rpy(p.rpy[0], p.rpy[1], p.rpy[2]), p: Vector3::from(p.xyz.0) }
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

/// Read a URDF file (see [`from_urdf_str`]).
pub fn from_urdf_file(path: &Path) -> Result<UrdfImport, UrdfError> {
    let text =
        std::fs::read_to_string(path).map_err(|source| UrdfError::Io { path: path.display().to_string(), source })?;
    from_urdf_str(&text)
}

struct Tree<'a> {
    links: HashMap<&'a str, &'a urdf_rs::Link>,
    children: HashMap<&'a str, Vec<&'a urdf_rs::Joint>>,
    moving_below: HashMap<&'a str, bool>,
}

impl<'a> Tree<'a> {
    fn moving(&self, link: &str) -> bool {
        self.moving_below.get(link).copied().unwrap_or(false)
    }

    fn kids(&self, link: &str) -> &[&'a urdf_rs::Joint] {
        self.children.get(link).map(Vec::as_slice).unwrap_or(&[])
    }

    /// Whether the joint or anything below its child moves.
    fn joint_moves(&self, j: &urdf_rs::Joint) -> bool {
        j.joint_type != urdf_rs::JointType::Fixed || self.moving(&j.child.link)
    }
}

/// Inertia and colliders accumulated into one moving body, in its frame.
struct Body {
    inertia: SpatialInertia,
    colliders: Vec<Capsule>,
}

impl Body {
    fn new() -> Self {
        Self { inertia: SpatialInertia::default(), colliders: vec![] }
    }

    /// Add link `l` whose frame is at `pose` in the body frame.
    fn absorb(&mut self, l: &urdf_rs::Link, pose: &Pose, warnings: &mut Vec<String>) {
        let io = from_u_pose(&l.inertial.origin);
        let frame = pose.compose(&io);
        let i = &l.inertial.inertia;
        let local = Matrix3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
        let m = l.inertial.mass.value;
        if m > 0.0 {
            let ic = frame.r * local * frame.r.transpose();
            self.inertia = self.inertia.add(&SpatialInertia::from_com(m, &frame.p, &ic));
        }
        for c in &l.collision {
            let cp = pose.compose(&from_u_pose(&c.origin));
            let along = |half: f64, r: f64| Capsule {
                a: cp.transform_point(&Vector3::new(0.0, 0.0, -half)),
                b: cp.transform_point(&Vector3::new(0.0, 0.0, half)),
                radius_m: r,
            };
            match &c.geometry {
                urdf_rs::Geometry::Sphere { radius } => self.colliders.push(along(0.0, *radius)),
                urdf_rs::Geometry::Capsule { radius, length } => self.colliders.push(along(length / 2.0, *radius)),
                urdf_rs::Geometry::Cylinder { radius, length } if c.name.as_deref() == Some(CAPSULE_TAG) => {
                    self.colliders.push(along(length / 2.0, *radius));
                }
                urdf_rs::Geometry::Cylinder { radius, length } => {
                    warnings
                        .push(format!("link `{}`: cylinder collision approximated by an enclosing capsule", l.name));
                    self.colliders.push(along(
                        (length / 2.0 - radius).max(0.0),
                        (radius * radius + (length / 2.0).min(*radius).powi(2)).sqrt(),
                    ));
                }
                urdf_rs::Geometry::Box { size } => {
                    warnings.push(format!("link `{}`: box collision approximated by an enclosing capsule", l.name));
                    let mut s = [size[0], size[1], size[2]];
                    let long = (0..3).max_by(|&x, &y| s[x].total_cmp(&s[y])).unwrap_or(2);
                    let half_long = s[long] / 2.0;
                    s[long] = 0.0;
                    let r = 0.5 * (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
                    let mut axis = Vector3::zeros();
                    axis[long] = (half_long - r).max(0.0);
                    self.colliders.push(Capsule {
                        a: cp.transform_point(&-axis),
                        b: cp.transform_point(&axis),
                        radius_m: (r * r + (half_long.min(r)).powi(2)).sqrt(),
                    });
                }
                urdf_rs::Geometry::Mesh { filename, .. } => {
                    warnings.push(format!("link `{}`: mesh collision `{filename}` skipped (no capsule)", l.name));
                }
            }
        }
    }

    fn inertial(&self) -> Inertial {
        let s = &self.inertia;
        if s.m <= 0.0 {
            return Inertial { mass_kg: 0.0, com_m: Vector3::zeros(), inertia_kgm2: Matrix3::zeros() };
        }
        let c = s.h / s.m;
        let ic = s.j - (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * s.m;
        Inertial { mass_kg: s.m, com_m: c, inertia_kgm2: (ic + ic.transpose()) * 0.5 }
    }
}

/// Merge a link and every fixed subtree below it (no moving joints) into `body`.
fn absorb_fixed_subtree(tree: &Tree, link: &str, pose: &Pose, body: &mut Body, warnings: &mut Vec<String>) {
    if let Some(l) = tree.links.get(link) {
        body.absorb(l, pose, warnings);
    }
    for j in tree.kids(link) {
        if !tree.joint_moves(j) {
            absorb_fixed_subtree(tree, &j.child.link, &pose.compose(&from_u_pose(&j.origin)), body, warnings);
        }
    }
}

/// The end of the first fixed chain below `link` (the end-effector frame).
fn tool_frame(tree: &Tree, link: &str) -> (Pose, String) {
    let mut pose = Pose::IDENTITY;
    let mut name = link.to_string();
    loop {
        let next = tree.kids(&name).iter().find(|j| j.joint_type == urdf_rs::JointType::Fixed).copied();
        match next {
            Some(j) => {
                pose = pose.compose(&from_u_pose(&j.origin));
                name = j.child.link.clone();
            }
            None => return (pose, name),
        }
    }
}

fn joint_limits(j: &urdf_rs::Joint) -> JointLimits {
    let l = &j.limit;
    let positive_or_inf = |v: f64| if v > 0.0 { v } else { f64::INFINITY };
    if j.joint_type == urdf_rs::JointType::Continuous || l.lower >= l.upper {
        JointLimits {
            q_min_rad: f64::NEG_INFINITY,
            q_max_rad: f64::INFINITY,
            qd_max_rad_s: positive_or_inf(l.velocity),
            tau_max_nm: positive_or_inf(l.effort),
        }
    } else {
        JointLimits {
            q_min_rad: l.lower,
            q_max_rad: l.upper,
            qd_max_rad_s: positive_or_inf(l.velocity),
            tau_max_nm: positive_or_inf(l.effort),
        }
    }
}

fn build_arm(
    tree: &Tree,
    base_link: &str,
    base_pose: Pose,
    first: &urdf_rs::Joint,
    warnings: &mut Vec<String>,
) -> Result<ArmModel, UrdfError> {
    let mut base_body = Body::new();
    absorb_fixed_subtree(tree, base_link, &Pose::IDENTITY, &mut base_body, warnings);
    let mut joints = Vec::new();
    let mut links = Vec::new();
    let mut next: Option<(&urdf_rs::Joint, Pose)> = Some((first, Pose::IDENTITY));
    let mut tool = (Pose::IDENTITY, String::new());
    while let Some((j, offset)) = next.take() {
        let axis = Vector3::from(j.axis.xyz.0);
        let norm = axis.norm();
        joints.push(Joint {
            name: j.name.clone(),
            origin: offset.compose(&from_u_pose(&j.origin)),
            axis: if norm > 0.0 { axis / norm } else { axis },
            limits: joint_limits(j),
        });
        // Walk the fixed joints below this link to the next moving joint.
        let mut body = Body::new();
        let mut link = j.child.link.clone();
        let mut pose = Pose::IDENTITY;
        let link_name = link.clone();
        loop {
            absorb_fixed_subtree(tree, &link, &pose, &mut body, warnings);
            let moving: Vec<_> = tree.kids(&link).iter().filter(|k| tree.joint_moves(k)).collect();
            match moving.as_slice() {
                [] => {
                    let (tp, tn) = tool_frame(tree, &link);
                    tool = (pose.compose(&tp), tn);
                    break;
                }
                [k] if k.joint_type == urdf_rs::JointType::Fixed => {
                    // A fixed joint with moving joints below: its link is part of this body.
                    pose = pose.compose(&from_u_pose(&k.origin));
                    link = k.child.link.clone();
                }
                [k] => {
                    check_joint(k)?;
                    next = Some((k, pose));
                    break;
                }
                _ => return Err(UrdfError::NotSerial(link.clone())),
            }
        }
        links.push(Link { name: link_name, inertial: body.inertial(), colliders: body.colliders });
    }
    let name = base_link.to_string();
    Ok(ArmModel {
        name: name.clone(),
        base_name: name,
        base: base_pose,
        base_colliders: base_body.colliders,
        joints,
        links,
        tool: tool.0,
        tool_name: tool.1,
        gravity_m_s2: Vector3::new(0.0, 0.0, -crate::model::GRAVITY_M_S2),
    })
}

fn check_joint(j: &urdf_rs::Joint) -> Result<(), UrdfError> {
    match j.joint_type {
        urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous | urdf_rs::JointType::Fixed => {}
        ref other => {
            return Err(UrdfError::UnsupportedJoint {
                joint: j.name.clone(),
                kind: format!("{other:?}").to_lowercase(),
            });
        }
    }
    if j.mimic.is_some() {
        return Err(UrdfError::UnsupportedJoint { joint: j.name.clone(), kind: "a mimic joint".into() });
    }
    Ok(())
}

/// Parse a URDF document into a [`Cell`] of serial arms.
pub fn from_urdf_str(text: &str) -> Result<UrdfImport, UrdfError> {
    let robot = urdf_rs::read_from_string(text).map_err(|e| UrdfError::Parse(e.to_string()))?;
    for l in &robot.links {
        let i = &l.inertial;
        let values =
            [i.mass.value, i.inertia.ixx, i.inertia.ixy, i.inertia.ixz, i.inertia.iyy, i.inertia.iyz, i.inertia.izz]
                .into_iter()
                .chain(i.origin.xyz.0)
                .chain(i.origin.rpy.0);
        if let Some(bad) = values.into_iter().find(|v| !v.is_finite()) {
            return Err(ModelError::NonFinite {
                model: robot.name.clone(),
                what: format!("link `{}` inertial (mass, inertia or origin)", l.name),
                value: bad,
            }
            .into());
        }
        if i.mass.value < 0.0 {
            return Err(ModelError::OutOfRange {
                model: robot.name.clone(),
                what: format!("link `{}` mass", l.name),
                value: i.mass.value,
                expected: ">= 0",
            }
            .into());
        }
    }
    for j in &robot.joints {
        if let Some(bad) = j.origin.xyz.0.into_iter().chain(j.origin.rpy.0).chain(j.axis.xyz.0).find(|v| !v.is_finite())
        {
            return Err(ModelError::NonFinite {
                model: robot.name.clone(),
                what: format!("joint `{}` origin or axis", j.name),
                value: bad,
            }
            .into());
        }
    }
    let links: HashMap<&str, &urdf_rs::Link> = robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
    let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    let mut has_parent = std::collections::HashSet::new();
    for j in &robot.joints {
        check_joint(j)?;
        for l in [&j.parent.link, &j.child.link] {
            if !links.contains_key(l.as_str()) {
                return Err(UrdfError::UnknownLink { joint: j.name.clone(), link: l.clone() });
            }
        }
        children.entry(j.parent.link.as_str()).or_default().push(j);
        if !has_parent.insert(j.child.link.as_str()) {
            return Err(UrdfError::NotSerial(j.child.link.clone()));
        }
    }
    let roots: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).filter(|n| !has_parent.contains(n)).collect();
    if roots.len() != 1 {
        return Err(UrdfError::Roots(roots.len()));
    }
    let mut tree = Tree { links, children, moving_below: HashMap::new() };
    // Which links have a moving joint somewhere below (post-order over the tree).
    fn mark<'a>(tree: &mut Tree<'a>, link: &'a str, depth: usize) -> bool {
        if depth > 10_000 {
            return false;
        }
        let kids: Vec<&'a urdf_rs::Joint> = tree.children.get(link).cloned().unwrap_or_default();
        let mut any = false;
        for j in kids {
            let below = mark(tree, j.child.link.as_str(), depth + 1);
            any |= below || j.joint_type != urdf_rs::JointType::Fixed;
        }
        tree.moving_below.insert(link, any);
        any
    }
    mark(&mut tree, roots[0], 0);
    let mut warnings = Vec::new();
    let mut arms = Vec::new();
    // From the root, follow fixed joints to every link where a moving joint starts.
    let mut stack = vec![(roots[0].to_string(), Pose::IDENTITY)];
    while let Some((link, pose)) = stack.pop() {
        let kids: Vec<&urdf_rs::Joint> = tree.kids(&link).to_vec();
        for j in kids.iter().rev() {
            if !tree.joint_moves(j) {
                continue;
            }
            if j.joint_type == urdf_rs::JointType::Fixed {
                stack.push((j.child.link.clone(), pose.compose(&from_u_pose(&j.origin))));
            } else {
                arms.push(build_arm(&tree, &link, pose, j, &mut warnings)?);
            }
        }
    }
    if arms.is_empty() {
        return Err(UrdfError::NoJoints);
    }
    // Stack order visits later siblings first; restore document order.
    let order: HashMap<&str, usize> = robot.joints.iter().enumerate().map(|(i, j)| (j.name.as_str(), i)).collect();
    arms.sort_by_key(|a| order.get(a.joints[0].name.as_str()).copied().unwrap_or(usize::MAX));
    let cell = Cell { name: robot.name.clone(), arms };
    if cell.arms.len() == 1 {
        let mut c = cell;
        c.arms[0].name = robot.name.clone();
        c.validate()?;
        return Ok(UrdfImport { cell: c, warnings });
    }
    cell.validate()?;
    Ok(UrdfImport { cell, warnings })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn urdf(body: &str) -> String {
        format!("<robot name=\"test\">{body}</robot>")
    }

    const LINK_INERTIA: &str = "<inertia ixx=\"0.01\" ixy=\"0\" ixz=\"0\" iyy=\"0.01\" iyz=\"0\" izz=\"0.01\"/>";

    fn link(name: &str, mass: f64, extra: &str) -> String {
        format!(
            "<link name=\"{name}\"><inertial><origin xyz=\"0 0 0\" rpy=\"0 0 0\"/><mass value=\"{mass}\"/>{LINK_INERTIA}</inertial>{extra}</link>"
        )
    }

    fn joint(name: &str, kind: &str, parent: &str, child: &str, xyz: &str) -> String {
        format!(
            "<joint name=\"{name}\" type=\"{kind}\"><origin xyz=\"{xyz}\" rpy=\"0 0 0\"/><parent link=\"{parent}\"/><child link=\"{child}\"/><axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"5\" velocity=\"2\"/></joint>"
        )
    }

    #[test]
    fn fixed_links_are_lumped_and_the_tool_found() {
        let mesh = "<collision><geometry><mesh filename=\"x.stl\"/></geometry></collision>";
        let text = urdf(
            &[
                link("base", 0.0, ""),
                link("l1", 1.0, ""),
                link("sensor", 1.0, mesh),
                link("l2", 0.5, ""),
                link("tool", 0.0, ""),
                joint("j1", "revolute", "base", "l1", "0 0 0.1"),
                joint("fix", "fixed", "l1", "sensor", "0.5 0 0"),
                joint("j2", "continuous", "l1", "l2", "1 0 0"),
                joint("tip", "fixed", "l2", "tool", "0.3 0 0"),
            ]
            .concat(),
        );
        let import = from_urdf_str(&text).unwrap();
        assert_eq!(import.cell.arms.len(), 1);
        let arm = &import.cell.arms[0];
        assert_eq!(arm.dof(), 2);
        let i = &arm.links[0].inertial;
        assert!((i.mass_kg - 2.0).abs() < 1e-15);
        assert!((i.com_m - Vector3::new(0.25, 0.0, 0.0)).norm() < 1e-15);
        let expect = Matrix3::from_diagonal(&Vector3::new(0.02, 0.145, 0.145));
        assert!((i.inertia_kgm2 - expect).abs().max() < 1e-14, "{}", i.inertia_kgm2);
        assert_eq!(arm.tool_name, "tool");
        assert!((arm.tool.p - Vector3::new(0.3, 0.0, 0.0)).norm() < 1e-15);
        assert!(arm.joints[1].limits.q_max_rad.is_infinite(), "continuous joint is unbounded");
        assert!(import.warnings.iter().any(|w| w.contains("mesh")), "{:?}", import.warnings);
        // Round trip through export keeps the numbers.
        let again = from_urdf_str(&to_urdf_string(&import.cell).unwrap()).unwrap();
        assert_eq!(again.cell.arms[0].links[0].inertial.mass_kg, 2.0);
        assert!((again.cell.arms[0].tool.p - arm.tool.p).norm() < 1e-15);
    }

    #[test]
    fn unsupported_structures_are_named() {
        let prismatic =
            urdf(&[link("a", 0.0, ""), link("b", 1.0, ""), joint("slide", "prismatic", "a", "b", "0 0 0")].concat());
        let e = from_urdf_str(&prismatic).unwrap_err().to_string();
        assert!(e.contains("slide") && e.contains("prismatic"), "{e}");
        let branching = urdf(
            &[
                link("a", 0.0, ""),
                link("b", 1.0, ""),
                link("c", 1.0, ""),
                link("d", 1.0, ""),
                joint("j1", "revolute", "a", "b", "0 0 0"),
                joint("j2", "revolute", "b", "c", "0 0 0"),
                joint("j3", "revolute", "b", "d", "0 0 0"),
            ]
            .concat(),
        );
        let e = from_urdf_str(&branching).unwrap_err().to_string();
        assert!(e.contains("`b`") && e.contains("serial"), "{e}");
        let e = from_urdf_str("<robot name=\"x\"><link name=\"a\"/></robot>").unwrap_err();
        assert!(matches!(e, UrdfError::NoJoints), "{e}");
        let e = from_urdf_str("not xml").unwrap_err();
        assert!(matches!(e, UrdfError::Parse(_)), "{e}");
        let nan =
            urdf(&[link("a", 0.0, ""), link("b", f64::NAN, ""), joint("j1", "revolute", "a", "b", "0 0 0")].concat());
        let e = from_urdf_str(&nan).unwrap_err().to_string();
        assert!(e.contains("link `b`") && e.contains("not finite"), "{e}");
    }
}
