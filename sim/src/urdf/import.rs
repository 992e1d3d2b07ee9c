//! URDF import: serial chains of revolute joints, fixed joints merged, tool frames,
//! collision shapes enclosed in capsules.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Matrix3, Vector3};

use crate::model::{ArmModel, Capsule, Cell, Inertial, Joint, JointLimits, Link, ModelError};
use crate::spatial::{Pose, SpatialInertia};

use super::{CAPSULE_TAG, UrdfError, UrdfImport};

fn from_u_pose(p: &urdf_rs::Pose) -> Pose {
    Pose { r: Pose::rotation_rpy(p.rpy[0], p.rpy[1], p.rpy[2]), p: Vector3::from(p.xyz.0) }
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

/// The most links (and joints) a URDF may have: far beyond any arm, and a bound on the
/// depth of the recursive walks over its tree (a chain of 10⁵ fixed joints from outside
/// would overflow the stack).
pub const MAX_LINKS: usize = 1024;

/// Parse a URDF document into a [`Cell`] of serial arms.
pub fn from_urdf_str(text: &str) -> Result<UrdfImport, UrdfError> {
    let robot = urdf_rs::read_from_string(text).map_err(|e| UrdfError::Parse(e.to_string()))?;
    for (what, got) in [("links", robot.links.len()), ("joints", robot.joints.len())] {
        if got > MAX_LINKS {
            return Err(UrdfError::TooLarge { what, got, max: MAX_LINKS });
        }
    }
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
