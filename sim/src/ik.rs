//! Inverse kinematics of the end-effector position: damped least squares,
//! `Δq = Jᵀ (J Jᵀ + μ² I)⁻¹ e`, a step of `step_gain · Δq` per iteration, clamped to the
//! joint position limits. Scenarios use it to place an arm at the start of its task path.

use nalgebra::{DMatrix, Matrix6xX, Vector3};

use crate::{ArmData, ArmModel};

/// Parameters of [`solve_ik`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkParams {
    /// Most iterations. Default 500.
    pub max_iterations: usize,
    /// Stop when the position error is below this (m). Default 1e-10.
    pub tolerance_m: f64,
    /// Damping `μ²` added to `J Jᵀ` (m²). Default 1e-4.
    pub damping_m2: f64,
    /// Fraction of the least-squares step taken per iteration. Default 0.5.
    pub step_gain: f64,
}

impl Default for IkParams {
    fn default() -> Self {
        Self { max_iterations: 500, tolerance_m: 1e-10, damping_m2: 1e-4, step_gain: 0.5 }
    }
}

/// Move `q` so that the first `rows` coordinates of the end-effector position reach `x_m`
/// (2 for a planar task, 3 for a position task); returns the remaining error (m).
pub fn solve_ik(model: &ArmModel, q: &mut [f64], x_m: &Vector3<f64>, rows: usize, params: &IkParams) -> f64 {
    let n = model.dof();
    let mut d = ArmData::new(model);
    let mut j = Matrix6xX::zeros(n);
    let mut err = f64::INFINITY;
    for _ in 0..params.max_iterations {
        model.forward_kinematics(&mut d, q);
        let e = x_m - d.ee_pose.p;
        err = e.rows(0, rows).norm();
        if err < params.tolerance_m {
            break;
        }
        model.ee_jacobian(&d, &mut j);
        let jm = j.rows(0, rows).into_owned();
        let jjt = &jm * jm.transpose() + DMatrix::identity(rows, rows) * params.damping_m2;
        let Some(inv) = jjt.try_inverse() else { break };
        let dq = jm.transpose() * inv * e.rows(0, rows);
        for i in 0..n {
            let lim = &model.joints[i].limits;
            q[i] = (q[i] + params.step_gain * dq[i]).clamp(lim.q_min_rad, lim.q_max_rad);
        }
    }
    err
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reaches_a_point_inside_the_workspace_of_the_lab_arm() {
        let cell = crate::robots::builtin("lab-arm").expect("built-in");
        let model = &cell.arms[0];
        let mut q = vec![0.3, 0.4, 0.2, 0.1];
        let x = Vector3::new(0.4, -0.1, 0.0);
        let err = solve_ik(model, &mut q, &x, 2, &IkParams::default());
        assert!(err < 1e-9, "error {err}");
        let mut d = ArmData::new(model);
        model.forward_kinematics(&mut d, &q);
        assert!((d.ee_pose.p.xy() - x.xy()).norm() < 1e-9);
    }

    #[test]
    fn reports_the_error_left_for_an_unreachable_point() {
        let cell = crate::robots::builtin("lab-arm").expect("built-in");
        let mut q = vec![0.0; 4];
        let err = solve_ik(&cell.arms[0], &mut q, &Vector3::new(2.0, 0.0, 0.0), 2, &IkParams::default());
        assert!(err > 1.0, "a point 2 m away is out of the 0.771 m reach; error {err}");
    }
}
