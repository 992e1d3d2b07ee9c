//! Forward kinematics, point Jacobians and their time derivatives.
//!
//! Implements what section 2.1 and section 4 of the paper need: link frames, the
//! end-effector pose `x = f(q)`, the Jacobian `J_o` of any point `A_o` fixed on any link
//! (eq. (10)), `J̇q̇` and `J̇` (eqs. (1), (7)), and the reduced 1-D Jacobian
//! `J_do = n_oᵀ J_o` of eq. (15). Jacobians are world-aligned with rows
//! `(vx, vy, vz, ωx, ωy, ωz)`; the linear rows are the velocity of the point itself.
//!
//! Everything works on an [`ArmData`] workspace allocated once per model (as Pinocchio's
//! `Data`), so these functions do not touch the heap.

use nalgebra::{DMatrix, DVector, Matrix6xX, RowDVector, Vector3};

use crate::model::ArmModel;
use crate::spatial::{Force, Motion, Pose, SpatialInertia};

/// Per-model workspace: results of the last kinematic and dynamic passes.
#[derive(Debug, Clone)]
pub struct ArmData {
    /// Number of joints.
    pub n: usize,
    /// World pose of each link frame (after [`ArmModel::forward_kinematics`]).
    pub link_pose: Vec<Pose>,
    /// World spatial axis `S_i = (z_i, o_i × z_i)` of each joint.
    pub axis: Vec<Motion>,
    /// World pose of the end-effector frame.
    pub ee_pose: Pose,
    /// Spatial velocity of each link (after [`ArmModel::forward_velocity`]).
    pub velocity: Vec<Motion>,
    /// Spatial acceleration of each link for `q̈ = 0` without gravity (the `J̇q̇` terms).
    pub bias_acceleration: Vec<Motion>,
    /// World spatial inertia of each link (after [`ArmModel::update_inertias`]).
    pub body_inertia: Vec<SpatialInertia>,
    /// Joint-space inertia matrix `H` (after [`ArmModel::crba`]).
    pub mass_matrix: DMatrix<f64>,
    /// Cholesky factor `L` of `H` (lower triangle; after [`ArmModel::factor_mass_matrix`]).
    pub mass_chol: DMatrix<f64>,
    /// `Ḣ` (after [`ArmModel::mass_matrix_dot`]).
    pub mass_matrix_dot: DMatrix<f64>,
    /// Joint torques of the last [`ArmModel::rnea`] (N·m).
    pub tau: DVector<f64>,
    /// Joint accelerations of the last [`ArmModel::forward_dynamics`] (rad/s²).
    pub qdd: DVector<f64>,
    pub(crate) rnea_acc: Vec<Motion>,
    pub(crate) rnea_force: Vec<Force>,
    pub(crate) composite: Vec<SpatialInertia>,
    pub(crate) composite_dot: Vec<nalgebra::Matrix6<f64>>,
}

impl ArmData {
    /// A workspace sized for `model`.
    pub fn new(model: &ArmModel) -> Self {
        let n = model.dof();
        Self {
            n,
            link_pose: vec![Pose::IDENTITY; n],
            axis: vec![Motion::ZERO; n],
            ee_pose: Pose::IDENTITY,
            velocity: vec![Motion::ZERO; n],
            bias_acceleration: vec![Motion::ZERO; n],
            body_inertia: vec![SpatialInertia::default(); n],
            mass_matrix: DMatrix::zeros(n, n),
            mass_chol: DMatrix::zeros(n, n),
            mass_matrix_dot: DMatrix::zeros(n, n),
            tau: DVector::zeros(n),
            qdd: DVector::zeros(n),
            rnea_acc: vec![Motion::ZERO; n],
            rnea_force: vec![Force::ZERO; n],
            composite: vec![SpatialInertia::default(); n],
            composite_dot: vec![nalgebra::Matrix6::zeros(); n],
        }
    }
}

impl ArmModel {
    /// Link frames, joint axes and end-effector pose for configuration `q` (rad).
    ///
    /// Panics if `q.len() != dof()` (a programming error: inputs are validated at the
    /// boundary).
    pub fn forward_kinematics(&self, data: &mut ArmData, q: &[f64]) {
        assert_eq!(q.len(), self.dof(), "configuration length");
        let mut parent = self.base;
        for (i, joint) in self.joints.iter().enumerate() {
            let frame = parent.compose(&joint.origin);
            let z = frame.r * joint.axis;
            data.axis[i] = Motion { w: z, v: frame.p.cross(&z) };
            let rot = if joint.axis == Vector3::z() {
                Pose::rot_z(q[i])
            } else {
                Pose::rotation_axis_angle(&joint.axis, q[i])
            };
            let link = Pose { r: frame.r * rot, p: frame.p };
            data.link_pose[i] = link;
            parent = link;
        }
        data.ee_pose = parent.compose(&self.tool);
    }

    /// Spatial velocities of the links and their bias accelerations for joint velocities
    /// `qd` (rad/s). Needs [`ArmModel::forward_kinematics`] first.
    pub fn forward_velocity(&self, data: &mut ArmData, qd: &[f64]) {
        assert_eq!(qd.len(), self.dof(), "velocity length");
        let mut v = Motion::ZERO;
        let mut a = Motion::ZERO;
        for i in 0..self.dof() {
            let sq = data.axis[i].scale(qd[i]);
            v = v.add(&sq);
            a = a.add(&v.cross_motion(&sq));
            data.velocity[i] = v;
            data.bias_acceleration[i] = a;
        }
    }

    /// World spatial inertias of the links. Needs [`ArmModel::forward_kinematics`] first.
    pub fn update_inertias(&self, data: &mut ArmData) {
        for (i, link) in self.links.iter().enumerate() {
            let pose = &data.link_pose[i];
            let c = pose.transform_point(&link.inertial.com_m);
            let ic = pose.r * link.inertial.inertia_kgm2 * pose.r.transpose();
            data.body_inertia[i] = SpatialInertia::from_com(link.inertial.mass_kg, &c, &ic);
        }
    }

    /// The 6×n Jacobian of the point `p_world` fixed on link `link`, world-aligned:
    /// rows 0–2 the point's linear velocity, rows 3–5 the link's angular velocity.
    pub fn point_jacobian(&self, data: &ArmData, link: usize, p_world: &Vector3<f64>, out: &mut Matrix6xX<f64>) {
        assert_eq!(out.ncols(), self.dof(), "Jacobian columns");
        out.fill(0.0);
        for j in 0..=link {
            let s = &data.axis[j];
            let lin = s.point_velocity(p_world);
            let mut col = out.column_mut(j);
            col[0] = lin.x;
            col[1] = lin.y;
            col[2] = lin.z;
            col[3] = s.w.x;
            col[4] = s.w.y;
            col[5] = s.w.z;
        }
    }

    /// `vᵀ J_o` without the matrix: the linear rows of [`Self::point_jacobian`] projected on
    /// `v`, handed column by column to `put(j, value)` for the joints `j ≤ link` that move
    /// the point (the other columns are zero). For a unit `v` the reduced Jacobian
    /// `n_oᵀ J_o` of eq. (15); for a force `f`, the joint torques `J_oᵀ f`.
    pub fn point_jacobian_along(
        &self,
        data: &ArmData,
        link: usize,
        p_world: &Vector3<f64>,
        v: &Vector3<f64>,
        mut put: impl FnMut(usize, f64),
    ) {
        for j in 0..=link {
            put(j, v.dot(&data.axis[j].point_velocity(p_world)));
        }
    }

    /// Linear velocity of the point `p` (world) fixed on `link`, from joint velocities `qd`
    /// (uses the joint axes of the last forward kinematics): `J_o q̇` without the matrix.
    pub fn velocity_at(&self, data: &ArmData, link: usize, p: &Vector3<f64>, qd: &[f64]) -> Vector3<f64> {
        let mut v = Vector3::zeros();
        for j in 0..=link {
            v += data.axis[j].point_velocity(p) * qd[j];
        }
        v
    }

    /// The end-effector Jacobian (6×n, world-aligned, linear rows at the tool origin).
    pub fn ee_jacobian(&self, data: &ArmData, out: &mut Matrix6xX<f64>) {
        let p = data.ee_pose.p;
        self.point_jacobian(data, self.dof() - 1, &p, out);
    }

    /// `J̇q̇` of the point `p_world` on link `link`: (linear, angular). Needs
    /// [`ArmModel::forward_velocity`] first.
    pub fn point_jdot_qd(&self, data: &ArmData, link: usize, p_world: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let v = &data.velocity[link];
        let a = &data.bias_acceleration[link];
        let pd = v.point_velocity(p_world);
        (a.point_velocity(p_world) + v.w.cross(&pd), a.w)
    }

    /// `J̇` of the point `p_world` on link `link` (6×n). Needs
    /// [`ArmModel::forward_velocity`] first.
    pub fn point_jacobian_dot(&self, data: &ArmData, link: usize, p_world: &Vector3<f64>, out: &mut Matrix6xX<f64>) {
        assert_eq!(out.ncols(), self.dof(), "Jacobian columns");
        out.fill(0.0);
        let pd = data.velocity[link].point_velocity(p_world);
        for j in 0..=link {
            let s = &data.axis[j];
            let sd = data.velocity[j].cross_motion(s);
            let lin = sd.point_velocity(p_world) + s.w.cross(&pd);
            let mut col = out.column_mut(j);
            col[0] = lin.x;
            col[1] = lin.y;
            col[2] = lin.z;
            col[3] = sd.w.x;
            col[4] = sd.w.y;
            col[5] = sd.w.z;
        }
    }
}

/// The reduced 1-D Jacobian of eq. (15): `J_do = n_oᵀ J_o`, with `n_o` the unit distance
/// direction and `J_o` a 6×n point Jacobian (its linear rows are used).
pub fn reduced_jacobian(n_o: &Vector3<f64>, j_o: &Matrix6xX<f64>, out: &mut RowDVector<f64>) {
    assert_eq!(out.ncols(), j_o.ncols(), "reduced Jacobian columns");
    for c in 0..j_o.ncols() {
        out[c] = n_o.x * j_o[(0, c)] + n_o.y * j_o[(1, c)] + n_o.z * j_o[(2, c)];
    }
}
