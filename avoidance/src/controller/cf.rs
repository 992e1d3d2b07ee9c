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
        model.ee_jacobian(&self.data, &mut self.jac6);
        let ee = self.data.ee_pose.p;
        model.point_jacobian_dot(&self.data, n - 1, &ee, &mut self.jdot6);
        let rows = self.rows;
        self.ts.set_jacobian_rows(&self.jac6, &rows[..m]);
        self.ts.set_jacobian_dot_rows(&self.jdot6, &rows[..m]);
        // J̄ and Λ; N̄ and N̄̇ are applied to vectors below, never formed (O(nm) each).
        self.ts.inverse_and_inertia(&self.data).map_err(|_| ControlError::Dynamics)?;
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
        // acc = J̄ (ẍ_c − J̇q̇) + N̄ (ϕ − N̄̇ q̇) into qdot; after an abort −K_n q̇, or for VF,
        // which senses distances, the escape of the velocity level followed as a
        // velocity-controlled arm brakes: K_e (q̇_esc − q̇) (the torques clamped below).
        let escaping = self.aborted && p.method == Method::Vf;
        if escaping {
            self.reduced_jacobians(out);
            // `data` holds H and h + g of this state (above): not recomputed.
            self.escape(out, &p, input.q, input.qd, super::escape::Dynamics::Ready);
            let scale = self.velocity_limit_scale();
            for i in 0..n {
                self.qdot[i] = self.params.escape_gain_1_s * (self.qdot[i] / scale - input.qd[i]);
            }
        } else if self.aborted {
            for i in 0..n {
                self.qdot[i] = -p.kn * input.qd[i];
            }
        } else {
            // φ̇: the null-space optimisation of VF (65), zero otherwise; u = φ̇ − q̇ in tmp_n2.
            self.null_space_velocity(input, &p);
            for i in 0..n {
                self.tmp_n2[i] -= input.qd[i];
            }
            // ϕ − N̄̇ q̇ = N̄̇ u + K_n N̄ u (φ̈ = 0) into tmp_n.
            let (ts, data) = (&mut self.ts, &self.data);
            ts.projector_dot_times(&self.model, data, self.tmp_n2.as_slice(), self.tmp_n.as_mut_slice());
            ts.projector_times(self.tmp_n2.as_slice(), self.qdot.as_mut_slice());
            for i in 0..n {
                self.tmp_n[i] += p.kn * self.qdot[i];
            }
            ts.projector_times(self.tmp_n.as_slice(), self.qdot.as_mut_slice());
            for i in 0..n {
                self.qdot[i] += (0..m).map(|r| ts.jbar[(i, r)] * self.row[r]).sum::<f64>();
            }
        }
        // τ = H acc + h + g
        for i in 0..n {
            let hv: f64 = (0..n).map(|j| self.data.mass_matrix[(i, j)] * self.qdot[j]).sum();
            out.command[i] = hv + self.data.tau[i];
        }
        // Virtual forces τ_o = Σ J_oᵀ F_o (TF (52), VF (63)), projected by N̄ᵀ below.
        self.tau_o.fill(0.0);
        // After VF's abort the escape replaces its forces (which, unprojected, flung the arm
        // into the obstacle: issue 14).
        let any = !escaping && self.virtual_forces(input, out, &p);
        let model = &self.model;
        if any {
            if self.aborted {
                self.tmp_n.copy_from(&self.tau_o);
            } else {
                self.ts.projector_transpose_times(self.tau_o.as_slice(), self.tmp_n.as_mut_slice());
            }
            for i in 0..n {
                out.command[i] += self.tmp_n[i];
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
