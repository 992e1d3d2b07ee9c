//! The torque level (section 5) and CF: the controller (37) with the dynamically
//! consistent `J̄` (36), `τ = H(J̄(ẍ_c − J̇q̇) + N̄(ϕ − N̄̇q̇)) + h + g`, the task
//! `ẍ_c = ẍ_d + K_v ė + K_p e` (8) (the paper prints `K_v e` where `K_p e` is meant) and the
//! null-space term `ϕ = N̄φ̈ + N̄̇φ̇ + K_n N̄(φ̇ − q̇)` (9). CF is this controller with `φ̇ = 0`:
//! contact forces push the compliant null space (41)–(43), no sensing. TF ([`super::tf`])
//! and VF ([`super::vf`]) add virtual forces projected by `N̄ᵀ`. Torques are clamped to
//! the joint limits.

use nalgebra::{DVector, Vector3};
use sim::ArmData;
use sim::ArmModel;
use sim::dynamics::Gravity;
use sim::model::MAX_DOF;

use super::{ControlError, Controller};
use crate::io::{CommandMode, StepInput, StepOutput, TaskTarget};
use crate::params::Method;

impl Controller {
    /// One torque-level step (CF, TF, VF): the controller (37), virtual forces, limits.
    pub(super) fn step_torque(&mut self, input: &StepInput, out: &mut StepOutput) -> Result<(), ControlError> {
        let n = self.model.dof();
        let m = self.m;
        let p = self.params.clone_gains();
        let TaskTarget::Cartesian { x_m, xd_m_s, xdd_m_s2 } = input.target else {
            if matches!(input.target, TaskTarget::Joint { .. }) {
                return Err(ControlError::TargetKind { method: p.method.label() });
            }
            return self.step_torque_hold(input, out);
        };
        let model = &self.model;
        model.update_inertias(&mut self.data);
        model.crba(&mut self.data);
        model.factor_mass_matrix(&mut self.data).map_err(|_| ControlError::Dynamics)?;
        model.mass_matrix_dot(&mut self.data);
        model.ee_jacobian(&self.data, &mut self.jac6);
        let ee = self.data.ee_pose.p;
        model.point_jacobian_dot(&self.data, n - 1, &ee, &mut self.jdot6);
        let rows = self.rows;
        self.ts.set_jacobian_rows(&self.jac6, &rows[..m]);
        self.ts.set_jacobian_dot_rows(&self.jdot6, &rows[..m]);
        self.ts.dynamically_consistent_inverse(&self.data).map_err(|_| ControlError::Dynamics)?;
        self.ts.projector_dot(&self.data);
        // h + g
        let zeros = [0.0; MAX_DOF];
        model.rnea(&mut self.data, input.qd, &zeros[..n], Gravity::On, None);
        // ẍ_c − J̇q̇ into row[..m]
        let mut err2 = 0.0;
        for r in 0..m {
            let axis = rows[r];
            let x: f64 = ee[axis];
            let xd: f64 = (0..n).map(|c| self.jac6[(axis, c)] * input.qd[c]).sum();
            let jdqd: f64 = (0..n).map(|c| self.jdot6[(axis, c)] * input.qd[c]).sum();
            let e = x_m[axis] - x;
            err2 += e * e;
            self.row[r] = xdd_m_s2[axis] + p.kv * (xd_m_s[axis] - xd) + p.kp * e - jdqd;
        }
        out.status.tracking_error = err2.sqrt();
        if p.method == Method::Cf && out.status.tracking_error > p.abort_tracking_error {
            self.aborted = true;
        }
        // φ̇: the null-space optimisation of VF (65), zero otherwise.
        self.null_space_velocity(input, &p);
        // ϕ = N̄̇ φ̇ + K_n N̄ (φ̇ − q̇) into tmp_n; then a = ϕ − N̄̇ q̇.
        for i in 0..n {
            let mut v = 0.0;
            for j in 0..n {
                v += self.ts.nbar_dot[(i, j)] * (self.tmp_n2[j] - input.qd[j])
                    + p.kn * self.ts.nbar[(i, j)] * (self.tmp_n2[j] - input.qd[j]);
            }
            self.tmp_n[i] = v;
        }
        // acc = J̄ (ẍ_c − J̇q̇) + N̄ (ϕ − N̄̇ q̇)
        for i in 0..n {
            let task: f64 = if self.aborted { 0.0 } else { (0..m).map(|r| self.ts.jbar[(i, r)] * self.row[r]).sum() };
            let null: f64 = if self.aborted {
                -p.kn * input.qd[i]
            } else {
                (0..n).map(|j| self.ts.nbar[(i, j)] * self.tmp_n[j]).sum()
            };
            self.qdot[i] = task + null;
        }
        // τ = H acc + h + g
        for i in 0..n {
            let hv: f64 = (0..n).map(|j| self.data.mass_matrix[(i, j)] * self.qdot[j]).sum();
            out.command[i] = hv + self.data.tau[i];
        }
        // Virtual forces τ_o = Σ J_oᵀ F_o (TF (52), VF (63)), projected by N̄ᵀ below.
        self.tau_o.fill(0.0);
        let any = self.virtual_forces(input, out, &p);
        let model = &self.model;
        if any {
            for i in 0..n {
                let v: f64 = if self.aborted {
                    self.tau_o[i]
                } else {
                    (0..n).map(|j| self.ts.nbar[(j, i)] * self.tau_o[j]).sum()
                };
                out.command[i] += v;
            }
        }
        out.mode = CommandMode::Torque;
        for (i, j) in model.joints.iter().enumerate() {
            out.command[i] = out.command[i].clamp(-j.limits.tau_max_nm, j.limits.tau_max_nm);
        }
        Ok(())
    }

    /// No task at torque level: gravity compensation and joint damping.
    fn step_torque_hold(&mut self, input: &StepInput, out: &mut StepOutput) -> Result<(), ControlError> {
        let n = self.model.dof();
        self.model.update_inertias(&mut self.data);
        self.model.crba(&mut self.data);
        let zeros = [0.0; MAX_DOF];
        self.model.rnea(&mut self.data, input.qd, &zeros[..n], Gravity::On, None);
        for i in 0..n {
            let damp: f64 = (0..n).map(|j| self.data.mass_matrix[(i, j)] * -self.params.kn_1_s * input.qd[j]).sum();
            out.command[i] = (self.data.tau[i] + damp)
                .clamp(-self.model.joints[i].limits.tau_max_nm, self.model.joints[i].limits.tau_max_nm);
        }
        out.mode = CommandMode::Torque;
        out.status.tracking_error = 0.0;
        Ok(())
    }
}

/// `tau += J_o(point)ᵀ f` (linear rows).
pub(super) fn add_jt_f(
    model: &ArmModel,
    data: &ArmData,
    link: usize,
    point: &Vector3<f64>,
    f: &Vector3<f64>,
    tau: &mut DVector<f64>,
) {
    model.point_jacobian_along(data, link, point, f, |i, x| tau[i] += x);
}
