//! Rigid-body poses and spatial (6-D) algebra in world coordinates.
//!
//! Motion vectors are `(ω, v)` with `v` the velocity of the body-fixed point that currently
//! coincides with the world origin (Plücker coordinates, Featherstone 2008, ch. 2); force
//! vectors are `(n, f)` with `n` the moment about the world origin. Working in world
//! coordinates keeps the recursions of [`crate::dynamics`] free of per-joint frame changes.

use nalgebra::{Matrix3, Matrix6, Vector3};

/// A rigid transform: `x_parent = r · x_child + p`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Rotation matrix (orthonormal, det = +1).
    pub r: Matrix3<f64>,
    /// Translation in metres.
    pub p: Vector3<f64>,
}

impl Default for Pose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Pose {
    /// The identity transform.
    pub const IDENTITY: Self =
        Self { r: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), p: Vector3::new(0.0, 0.0, 0.0) };

    /// A pure translation.
    pub fn translation(x: f64, y: f64, z: f64) -> Self {
        Self { r: Matrix3::identity(), p: Vector3::new(x, y, z) }
    }

    /// A pose from rotation and translation.
    pub fn new(r: Matrix3<f64>, p: Vector3<f64>) -> Self {
        Self { r, p }
    }

    /// Rotation about a unit `axis` by `angle_rad` (Rodrigues' formula).
    pub fn rotation_axis_angle(axis: &Vector3<f64>, angle_rad: f64) -> Matrix3<f64> {
        let (s, c) = angle_rad.sin_cos();
        let k = skew(axis);
        Matrix3::identity() + k * s + k * k * (1.0 - c)
    }

    /// Rotation about x by `a` radians.
    pub fn rot_x(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
    }

    /// Rotation about z by `a` radians.
    pub fn rot_z(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    }

    /// Rotation from URDF roll-pitch-yaw: `Rz(yaw) · Ry(pitch) · Rx(roll)`.
    pub fn rotation_rpy(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
        let (sr, cr) = roll.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        let (sy, cy) = yaw.sin_cos();
        Matrix3::new(
            cy * cp,
            cy * sp * sr - sy * cr,
            cy * sp * cr + sy * sr,
            sy * cp,
            sy * sp * sr + cy * cr,
            sy * sp * cr - cy * sr,
            -sp,
            cp * sr,
            cp * cr,
        )
    }

    /// Roll-pitch-yaw angles of a rotation matrix (inverse of [`Pose::rotation_rpy`]).
    pub fn rpy(r: &Matrix3<f64>) -> [f64; 3] {
        let pitch = (-r[(2, 0)]).atan2((r[(0, 0)] * r[(0, 0)] + r[(1, 0)] * r[(1, 0)]).sqrt());
        if (r[(2, 0)].abs() - 1.0).abs() < 1e-12 {
            // Gimbal lock: put everything into yaw.
            let yaw = (-r[(0, 1)]).atan2(r[(1, 1)]);
            [0.0, pitch, yaw]
        } else {
            let roll = r[(2, 1)].atan2(r[(2, 2)]);
            let yaw = r[(1, 0)].atan2(r[(0, 0)]);
            [roll, pitch, yaw]
        }
    }

    /// Composition `self · other`.
    #[inline]
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose { r: self.r * other.r, p: self.r * other.p + self.p }
    }

    /// The inverse transform.
    #[inline]
    pub fn inverse(&self) -> Pose {
        let rt = self.r.transpose();
        Pose { r: rt, p: -(rt * self.p) }
    }

    /// Transform a point.
    #[inline]
    pub fn transform_point(&self, x: &Vector3<f64>) -> Vector3<f64> {
        self.r * x + self.p
    }

    /// Rotate a free vector.
    #[inline]
    pub fn transform_vector(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.r * v
    }
}

/// The skew-symmetric cross-product matrix: `skew(a) · b = a × b`.
#[inline]
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// A spatial motion vector (angular, linear at the world origin).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    /// Angular velocity (rad/s) or acceleration (rad/s²).
    pub w: Vector3<f64>,
    /// Linear velocity (m/s) or acceleration (m/s²) of the point at the world origin.
    pub v: Vector3<f64>,
}

/// A spatial force vector (moment about the world origin, force).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Force {
    /// Moment about the world origin (N·m).
    pub n: Vector3<f64>,
    /// Force (N).
    pub f: Vector3<f64>,
}

impl Motion {
    /// The zero motion.
    pub const ZERO: Self = Self { w: Vector3::new(0.0, 0.0, 0.0), v: Vector3::new(0.0, 0.0, 0.0) };

    /// `self · k`.
    #[inline]
    pub fn scale(&self, k: f64) -> Motion {
        Motion { w: self.w * k, v: self.v * k }
    }

    /// `self + o`.
    #[inline]
    pub fn add(&self, o: &Motion) -> Motion {
        Motion { w: self.w + o.w, v: self.v + o.v }
    }

    /// `self - o`.
    #[inline]
    pub fn sub(&self, o: &Motion) -> Motion {
        Motion { w: self.w - o.w, v: self.v - o.v }
    }

    /// Motion cross product `self ×ₘ m` (the derivative of `m` moving with velocity `self`).
    #[inline]
    pub fn cross_motion(&self, m: &Motion) -> Motion {
        Motion { w: self.w.cross(&m.w), v: self.w.cross(&m.v) + self.v.cross(&m.w) }
    }

    /// Force cross product `self ×* f`.
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force { n: self.w.cross(&f.n) + self.v.cross(&f.f), f: self.w.cross(&f.f) }
    }

    /// The power pairing `self · f`.
    #[inline]
    pub fn dot(&self, f: &Force) -> f64 {
        self.w.dot(&f.n) + self.v.dot(&f.f)
    }

    /// Linear velocity of the body-fixed point currently at `x` (world).
    #[inline]
    pub fn point_velocity(&self, x: &Vector3<f64>) -> Vector3<f64> {
        self.v + self.w.cross(x)
    }

    /// The 6×6 motion cross-product matrix `crm(self)`, ordering (angular, linear).
    pub fn crm(&self) -> Matrix6<f64> {
        let mut m = Matrix6::zeros();
        let w = skew(&self.w);
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&w);
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&w);
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&skew(&self.v));
        m
    }

    /// As a 6-vector (angular, linear).
    #[inline]
    pub fn to_vec6(&self) -> nalgebra::Vector6<f64> {
        nalgebra::Vector6::new(self.w.x, self.w.y, self.w.z, self.v.x, self.v.y, self.v.z)
    }

    /// From a 6-vector (angular, linear).
    #[inline]
    pub fn from_vec6(x: &nalgebra::Vector6<f64>) -> Motion {
        Motion { w: Vector3::new(x[0], x[1], x[2]), v: Vector3::new(x[3], x[4], x[5]) }
    }
}

impl Force {
    /// The zero force.
    pub const ZERO: Self = Self { n: Vector3::new(0.0, 0.0, 0.0), f: Vector3::new(0.0, 0.0, 0.0) };

    /// `self + o`.
    #[inline]
    pub fn add(&self, o: &Force) -> Force {
        Force { n: self.n + o.n, f: self.f + o.f }
    }

    /// A pure force `f` acting at the world point `x`.
    #[inline]
    pub fn at_point(f: &Vector3<f64>, x: &Vector3<f64>) -> Force {
        Force { n: x.cross(f), f: *f }
    }

    /// From a 6-vector (moment, force).
    #[inline]
    pub fn from_vec6(x: &nalgebra::Vector6<f64>) -> Force {
        Force { n: Vector3::new(x[0], x[1], x[2]), f: Vector3::new(x[3], x[4], x[5]) }
    }
}

/// A rigid body's spatial inertia expressed in world coordinates about the world origin.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SpatialInertia {
    /// Mass (kg).
    pub m: f64,
    /// First mass moment `m · c` (kg·m), `c` the centre of mass in world coordinates.
    pub h: Vector3<f64>,
    /// Rotational inertia about the world origin (kg·m²).
    pub j: Matrix3<f64>,
}

impl SpatialInertia {
    /// From mass, world centre of mass and world-aligned inertia about the centre of mass.
    #[inline]
    pub fn from_com(m: f64, c: &Vector3<f64>, i_c: &Matrix3<f64>) -> Self {
        let j = i_c + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * m;
        Self { m, h: c * m, j }
    }

    /// Momentum `I · v`.
    #[inline]
    pub fn apply(&self, v: &Motion) -> Force {
        Force { n: self.j * v.w + self.h.cross(&v.v), f: v.v * self.m - self.h.cross(&v.w) }
    }

    /// `self + o` (bodies rigidly joined).
    #[inline]
    pub fn add(&self, o: &SpatialInertia) -> SpatialInertia {
        SpatialInertia { m: self.m + o.m, h: self.h + o.h, j: self.j + o.j }
    }

    /// As a symmetric 6×6 matrix, ordering (angular, linear).
    pub fn to_matrix(&self) -> Matrix6<f64> {
        let mut out = Matrix6::zeros();
        let hx = skew(&self.h);
        out.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.j);
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&hx);
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&hx.transpose());
        out.fixed_view_mut::<3, 3>(3, 3).copy_from(&(Matrix3::identity() * self.m));
        out
    }

    /// Kinetic energy `½ vᵀ I v` (J).
    #[inline]
    pub fn kinetic_energy(&self, v: &Motion) -> f64 {
        0.5 * v.dot(&self.apply(v))
    }

    /// Time derivative of this inertia as a 6×6 matrix, for a body moving with
    /// spatial velocity `v`: `İ = crf(v)·I − I·crm(v)`, `crf = −crmᵀ`.
    pub fn derivative_matrix(&self, v: &Motion) -> Matrix6<f64> {
        let i = self.to_matrix();
        let crm = v.crm();
        -(crm.transpose() * i) - i * crm
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpy_round_trip() {
        for &(r, p, y) in &[(0.1, -0.4, 2.0), (std::f64::consts::FRAC_PI_2, 0.0, 0.0), (-2.0, 1.2, -3.0)] {
            let m = Pose::rotation_rpy(r, p, y);
            let a = Pose::rpy(&m);
            let m2 = Pose::rotation_rpy(a[0], a[1], a[2]);
            assert!((m - m2).norm() < 1e-14, "{m} vs {m2}");
        }
    }

    #[test]
    fn axis_angle_matches_rot_x_and_z() {
        let a = 0.7;
        assert!((Pose::rotation_axis_angle(&Vector3::x(), a) - Pose::rot_x(a)).norm() < 1e-15);
        assert!((Pose::rotation_axis_angle(&Vector3::z(), a) - Pose::rot_z(a)).norm() < 1e-15);
    }

    #[test]
    fn spatial_inertia_matrix_matches_apply() {
        let inertia = SpatialInertia::from_com(
            1.3,
            &Vector3::new(0.2, -0.1, 0.5),
            &Matrix3::new(0.1, 0.01, 0.0, 0.01, 0.2, 0.02, 0.0, 0.02, 0.3),
        );
        let v = Motion { w: Vector3::new(0.3, -1.0, 2.0), v: Vector3::new(-0.5, 0.1, 0.7) };
        let a = inertia.apply(&v);
        let b = inertia.to_matrix() * v.to_vec6();
        assert!((Vector3::new(b[0], b[1], b[2]) - a.n).norm() < 1e-14);
        assert!((Vector3::new(b[3], b[4], b[5]) - a.f).norm() < 1e-14);
    }
}
