//! The velocity level (section 4): the task Jacobian `J`, its damped pseudo-inverse `J#`
//! and null-space projector `N = I − J#J`, the task controller `ẋ_c = ẋ_d + K e` (13) or
//! the joint-space reference of section 6.2, then the avoidance term of EX/AP
//! ([`super::ex_ap`]) or PT ([`super::pt`]) or the QP baseline ([`super::qp`]), and the
//! joint limits.

use sim::linalg::{cholesky_in_place, cholesky_solve_in_place};

use super::{Controller, POSITION_MARGIN_RAD};
use crate::io::{CommandMode, StepInput, StepOutput, TaskTarget};
use crate::params::Method;

impl Controller {
    /// One velocity-level step (EX, AP, PT): task, avoidance, limits.
    pub(super) fn step_velocity(&mut self, input: &StepInput, out: &mut StepOutput) {
        let n = self.model.dof();
        let p = self.params.clone_gains();
        self.task_jacobian();
        self.pseudo_inverse();
        self.reduced_jacobians(out);
        out.status.tracking_error = self.task_velocity(&input.target, input.q);
        let cartesian = matches!(input.target, TaskTarget::Cartesian { .. }) && !self.aborted;
        let count = out.status.critical.len();
        let nearest =
            (0..count).min_by(|&a, &b| out.status.critical[a].distance_m.total_cmp(&out.status.critical[b].distance_m));
        self.qdot.copy_from(&self.tmp_n);
        if self.aborted {
            // The task is dropped: every point inside d_m retreats together.
            self.escape(out, &p, input.q, input.qd, super::escape::Dynamics::Compute);
        } else {
            self.avoid_velocity(out, &p, cartesian, nearest, input.q);
        }
        // Limits. EX and AP keep the task velocity and shrink only the avoiding part to the
        // joint velocity limits (so avoidance never slows the task); PT, whose avoidance is
        // the primary task, and a task that alone exceeds the limits, are scaled uniformly.
        // Motion into a position limit is stopped.
        let keep_task = matches!(p.method, Method::Ex | Method::Ap);
        let mut s_h: f64 = 1.0;
        if keep_task {
            for (i, jnt) in self.model.joints.iter().enumerate() {
                let lim = jnt.limits.qd_max_rad_s;
                let (t, h) = (self.tmp_n[i], self.qdot[i] - self.tmp_n[i]);
                if h.abs() > 1e-15 {
                    // |t + s h| ≤ lim  ⇒  s ≤ (lim − sign(h) t) / |h|
                    let bound = (lim - t * h.signum()) / h.abs();
                    s_h = s_h.min(bound.max(0.0));
                }
            }
            for i in 0..n {
                self.qdot[i] = self.tmp_n[i] + s_h * (self.qdot[i] - self.tmp_n[i]);
            }
        }
        for (i, jnt) in self.model.joints.iter().enumerate() {
            let lim = &jnt.limits;
            if (input.q[i] >= lim.q_max_rad - POSITION_MARGIN_RAD && self.qdot[i] > 0.0)
                || (input.q[i] <= lim.q_min_rad + POSITION_MARGIN_RAD && self.qdot[i] < 0.0)
            {
                self.qdot[i] = 0.0;
            }
        }
        let scale = self.velocity_limit_scale();
        out.mode = CommandMode::Velocity;
        for i in 0..n {
            out.command[i] = self.qdot[i] / scale;
        }
    }

    /// The factor (≥ 1) by which `qdot` exceeds the joint velocity limits: dividing by it
    /// scales the whole velocity within them, its direction kept.
    pub(super) fn velocity_limit_scale(&self) -> f64 {
        let joints = self.model.joints.iter().enumerate();
        joints.map(|(i, j)| self.qdot[i].abs() / j.limits.qd_max_rad_s).fold(1.0, f64::max)
    }

    /// Task Jacobian rows, `x`, and `J#`, `N` (velocity level).
    fn task_jacobian(&mut self) {
        let n = self.model.dof();
        self.model.ee_jacobian(&self.data, &mut self.jac6);
        for r in 0..self.m {
            for c in 0..n {
                self.j[(r, c)] = self.jac6[(self.rows[r], c)];
            }
        }
    }

    fn pseudo_inverse(&mut self) {
        let (n, m) = (self.model.dof(), self.m);
        // J# = Jᵀ (J Jᵀ + μ² I)⁻¹ ; N = I − J# J
        for r in 0..m {
            for c in 0..m {
                self.jjt[(r, c)] = (0..n).map(|k| self.j[(r, k)] * self.j[(c, k)]).sum();
            }
        }
        let mu2 = self.params.damping * self.params.damping;
        for i in 0..m {
            self.jjt[(i, i)] += mu2;
        }
        if cholesky_in_place(&self.jjt, &mut self.jjt_chol, m).is_err() {
            self.jpinv.fill(0.0);
        } else {
            for c in 0..n {
                for r in 0..m {
                    self.row[r] = self.j[(r, c)];
                }
                let mut v = self.row.rows_mut(0, m);
                cholesky_solve_in_place(&self.jjt_chol, m, &mut v);
                for r in 0..m {
                    self.jpinv[(c, r)] = self.row[r];
                }
            }
        }
        self.nproj.gemm(-1.0, &self.jpinv, &self.j, 0.0);
        for i in 0..n {
            self.nproj[(i, i)] += 1.0;
        }
    }

    /// The task controller ẋ_c (13) or the joint-space secondary velocity into `tmp_n`;
    /// returns the tracking error. For Cartesian targets `tmp_n = J# ẋ_c`.
    fn task_velocity(&mut self, target: &TaskTarget, q: &[f64]) -> f64 {
        let n = self.model.dof();
        let ee = self.data.ee_pose.p;
        match target {
            TaskTarget::Cartesian { x_m, xd_m_s, .. } => {
                let e = x_m - ee;
                let mut err2 = 0.0;
                for r in 0..self.m {
                    let er = e[self.rows[r]];
                    err2 += er * er;
                    self.row[r] = xd_m_s[self.rows[r]] + self.params.task_gain_1_s * er;
                }
                if self.aborted {
                    self.tmp_n.fill(0.0);
                } else {
                    for i in 0..n {
                        self.tmp_n[i] = (0..self.m).map(|r| self.jpinv[(i, r)] * self.row[r]).sum();
                    }
                }
                err2.sqrt()
            }
            TaskTarget::Joint { q_rad, qd_rad_s } => {
                let mut err2 = 0.0;
                for i in 0..n {
                    let e = q_rad[i] - q[i];
                    err2 += e * e;
                    self.tmp_n[i] = if self.aborted { 0.0 } else { qd_rad_s[i] + self.params.joint_gain_1_s * e };
                }
                err2.sqrt()
            }
            TaskTarget::None => {
                self.tmp_n.fill(0.0);
                0.0
            }
        }
    }
}
