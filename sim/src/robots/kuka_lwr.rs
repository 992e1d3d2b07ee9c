//! The KUKA LWR4 7-DOF arm and the dual-LWR cell of the bimanual experiment (Fig. 14).
//!
//! **Kinematics**: standard Denavit–Hartenberg, a = 0,
//! d = (0.3105, 0, 0.4, 0, 0.39, 0, 0.078) m, α = (π/2, −π/2, −π/2, π/2, π/2, −π/2, 0)
//! (see DESIGN.md). Joint `i` sits on DH frame `i − 1`; the fixed part
//! `Trans_z(d_i) · Rot_x(α_i)` is the origin of joint `i + 1` (the tool frame after joint 7).
//! At q = 0 the arm stands straight up.
//!
//! **Limits**: position ±170° (joints 1, 3, 5, 7) and ±120° (2, 4, 6); velocity
//! (110, 110, 128, 128, 204, 184, 184) °/s and torque (176, 176, 100, 100, 100, 38, 38) N·m,
//! from the `lwr_description` package of CentroEPiaggio/kuka-lwr (file
//! `lwr_description/model/kuka_lwr.urdf.xacro`, BSD licence).
//!
//! **Inertials** from the same file: link masses 2.0 kg for links 1–5 and 0.2 kg for links
//! 6 and 7, and its centres of mass (links 1–4 offset ±0.06 m from the axis). Its inertia
//! tensors are solid-cuboid approximations; we take the cuboid dimensions it states
//! (0.06 × 0.12 × 0.26 m for links 1–4, height 0.248 m for link 5, a 0.125 m cube for link 6)
//! with the standard solid-cuboid formula and the long side along the link. For link 7 the
//! file's 1 m cube is a placeholder; we use a solid cylinder r = 0.04 m, l = 0.05 m, the
//! file's collision cylinder of that link.
//!
//! **Collision**: one capsule per link along the arm's centre line, radius 0.07 m (links
//! 1–5, as the file's collision spheres and cylinders), 0.06 m (link 6) and 0.04 m (link 7),
//! and a base capsule of 0.07 m.

use std::f64::consts::FRAC_PI_2;

use nalgebra::Vector3;

use super::{ZeroPoseLink, chain_from_zero_pose};
use crate::model::{ArmModel, Cell, Inertial, JointLimits};
use crate::spatial::Pose;

/// DH offsets d (m).
const DH_D_M: [f64; 7] = [0.3105, 0.0, 0.4, 0.0, 0.39, 0.0, 0.078];
/// DH twists α (rad).
const DH_ALPHA_RAD: [f64; 7] = [FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, 0.0];
const Q_MAX_DEG: [f64; 7] = [170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0];
const QD_MAX_DEG_S: [f64; 7] = [110.0, 110.0, 128.0, 128.0, 204.0, 184.0, 184.0];
const TAU_MAX_NM: [f64; 7] = [176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0];
/// Height of joint 1 above the base floor (m): the base link of the source URDF is 0.11 m.
const BASE_HEIGHT_M: f64 = 0.11;

/// The DH table `(a, d, α)` per joint.
pub fn lwr_dh() -> [(f64, f64, f64); 7] {
    std::array::from_fn(|i| (0.0, DH_D_M[i], DH_ALPHA_RAD[i]))
}

/// One KUKA LWR4 named `name` (joint and link names are prefixed with it) at `base`.
pub fn lwr(name: &str, base: Pose) -> ArmModel {
    let dh_fixed = |i: usize| Pose { r: Pose::rot_x(DH_ALPHA_RAD[i]), p: Vector3::new(0.0, 0.0, DH_D_M[i]) };
    let joints = (0..7)
        .map(|i| {
            let origin = if i == 0 { Pose::IDENTITY } else { dh_fixed(i - 1) };
            let lim = JointLimits {
                q_min_rad: -Q_MAX_DEG[i].to_radians(),
                q_max_rad: Q_MAX_DEG[i].to_radians(),
                qd_max_rad_s: QD_MAX_DEG_S[i].to_radians(),
                tau_max_nm: TAU_MAX_NM[i],
            };
            (format!("{name}_joint_{}", i + 1), origin, lim)
        })
        .collect();
    // Heights of the joints at q = 0 (world z, base at the floor).
    let z_j = [BASE_HEIGHT_M, 0.3105, 0.5105, 0.7105, 0.9105, 1.1005, 1.1785];
    let cuboid = |m: f64, h: f64| Inertial::cuboid_inertia(m, 0.06, 0.12, h);
    let v = Vector3::new;
    let links = vec![
        ZeroPoseLink {
            mass_kg: 2.0,
            com_m: v(0.0, -0.06, z_j[0] + 0.13),
            inertia_kgm2: cuboid(2.0, 0.26),
            capsules: vec![(v(0.0, 0.0, z_j[0]), v(0.0, 0.0, z_j[1]), 0.07)],
        },
        ZeroPoseLink {
            mass_kg: 2.0,
            com_m: v(0.0, 0.06, z_j[1] + 0.07),
            inertia_kgm2: cuboid(2.0, 0.26),
            capsules: vec![(v(0.0, 0.0, z_j[1]), v(0.0, 0.0, z_j[2]), 0.07)],
        },
        ZeroPoseLink {
            mass_kg: 2.0,
            com_m: v(0.0, 0.06, z_j[2] + 0.13),
            inertia_kgm2: cuboid(2.0, 0.26),
            capsules: vec![(v(0.0, 0.0, z_j[2]), v(0.0, 0.0, z_j[3]), 0.07)],
        },
        ZeroPoseLink {
            mass_kg: 2.0,
            com_m: v(0.0, -0.06, z_j[3] + 0.07),
            inertia_kgm2: cuboid(2.0, 0.26),
            capsules: vec![(v(0.0, 0.0, z_j[3]), v(0.0, 0.0, z_j[4]), 0.07)],
        },
        ZeroPoseLink {
            mass_kg: 2.0,
            com_m: v(0.0, 0.0, z_j[4] + 0.124),
            inertia_kgm2: cuboid(2.0, 0.248),
            capsules: vec![(v(0.0, 0.0, z_j[4]), v(0.0, 0.0, z_j[5]), 0.07)],
        },
        ZeroPoseLink {
            mass_kg: 0.2,
            com_m: v(0.0, 0.0, z_j[5] + 0.0625),
            inertia_kgm2: Inertial::cuboid_inertia(0.2, 0.125, 0.125, 0.125),
            capsules: vec![(v(0.0, 0.0, z_j[5]), v(0.0, 0.0, z_j[5] + 0.05), 0.06)],
        },
        ZeroPoseLink {
            mass_kg: 0.2,
            com_m: v(0.0, 0.0, z_j[6]),
            inertia_kgm2: Inertial::cylinder_inertia(0.2, 0.04, 0.05, 2),
            capsules: vec![(v(0.0, 0.0, z_j[6] - 0.02), v(0.0, 0.0, z_j[6]), 0.04)],
        },
    ];
    chain_from_zero_pose(
        name,
        base,
        joints,
        links,
        dh_fixed(6),
        vec![(v(0.0, 0.0, 0.0), v(0.0, 0.0, BASE_HEIGHT_M), 0.07)],
    )
}

/// Base poses of the two arms of the dual-LWR cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DualLwrBases {
    /// World pose of arm 0 (`left`).
    pub left: Pose,
    /// World pose of arm 1 (`right`).
    pub right: Pose,
}

impl Default for DualLwrBases {
    /// Side by side along y, 0.8 m apart, both upright and facing +x.
    fn default() -> Self {
        Self { left: Pose::translation(0.0, 0.4, 0.0), right: Pose::translation(0.0, -0.4, 0.0) }
    }
}

/// Two LWRs side by side (`left` is arm 0, `right` arm 1).
pub fn dual_lwr(bases: &DualLwrBases) -> Cell {
    Cell { name: "dual-lwr".into(), arms: vec![lwr("left", bases.left), lwr("right", bases.right)] }
}
