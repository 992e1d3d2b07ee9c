//! Evaluation of a cell at one configuration: the quantities `veer model eval` prints and
//! the Pinocchio fixtures check (end-effector pose and Jacobian, `H`, `h`, `g`, `τ`).

use nalgebra::{DMatrix, DVector, Matrix3, Matrix6xX, Vector3};

use crate::dynamics::Gravity;
use crate::kinematics::ArmData;
use crate::model::Cell;

/// One arm's values at one configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmEvaluation {
    /// End-effector position (m).
    pub ee_pos: Vector3<f64>,
    /// End-effector orientation.
    pub ee_rot: Matrix3<f64>,
    /// End-effector Jacobian (6×n, world-aligned, rows vx vy vz ωx ωy ωz).
    pub jacobian: Matrix6xX<f64>,
    /// Joint-space inertia `H` (n×n).
    pub mass_matrix: DMatrix<f64>,
    /// Coriolis and centrifugal torques `h` (N·m).
    pub coriolis: DVector<f64>,
    /// Gravity torques `g` (N·m).
    pub gravity: DVector<f64>,
    /// Inverse dynamics `τ = H q̈ + h + g` (N·m).
    pub tau: DVector<f64>,
}

/// Evaluates cells, reusing its buffers.
#[derive(Debug, Clone)]
pub struct Evaluator {
    datas: Vec<ArmData>,
}

impl Evaluator {
    /// Buffers for `cell`.
    pub fn new(cell: &Cell) -> Self {
        Self { datas: cell.arms.iter().map(ArmData::new).collect() }
    }

    /// Evaluate every arm; `q`, `qd`, `qdd` hold all joints of the cell, arm 0 first.
    pub fn evaluate(&mut self, cell: &Cell, q: &[f64], qd: &[f64], qdd: &[f64]) -> Vec<ArmEvaluation> {
        let mut out = Vec::with_capacity(cell.arms.len());
        let mut offset = 0;
        for (arm, data) in cell.arms.iter().zip(self.datas.iter_mut()) {
            let n = arm.dof();
            let r = offset..offset + n;
            offset += n;
            arm.forward_kinematics(data, &q[r.clone()]);
            arm.update_inertias(data);
            arm.crba(data);
            let mut jacobian = Matrix6xX::zeros(n);
            arm.ee_jacobian(data, &mut jacobian);
            arm.gravity_torques(data);
            let gravity = data.tau.clone();
            arm.coriolis_torques(data, &qd[r.clone()]);
            let coriolis = data.tau.clone();
            arm.rnea(data, &qd[r.clone()], &qdd[r], Gravity::On, None);
            out.push(ArmEvaluation {
                ee_pos: data.ee_pose.p,
                ee_rot: data.ee_pose.r,
                jacobian,
                mass_matrix: data.mass_matrix.clone(),
                coriolis,
                gravity,
                tau: data.tau.clone(),
            });
        }
        out
    }
}
