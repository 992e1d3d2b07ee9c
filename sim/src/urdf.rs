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

mod export;
mod import;

use crate::model::{Cell, ModelError};

pub use export::to_urdf_string;
pub use import::{from_urdf_file, from_urdf_str};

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
    /// More links or joints than any arm has (the tree is walked recursively).
    #[error("URDF has {got} {what}; veer reads at most {max}")]
    TooLarge {
        /// Links or joints.
        what: &'static str,
        /// How many.
        got: usize,
        /// The limit.
        max: usize,
    },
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

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix3, Vector3};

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
