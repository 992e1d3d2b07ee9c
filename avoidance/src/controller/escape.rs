//! After an abort (the velocity level, and VF at the torque level, which follows it at
//! `escape_gain_1_s`: its own forces, unprojected after the abort, flung the lab arm into the
//! obstacle in suite case planar 0): the escape. Every critical point inside `d_m` retreats
//! along its distance vector at `v_o` together — the damped least-squares solution of the
//! stacked reduced Jacobians (15), `q̇ = (J_sᵀ J_s + μ² I)⁻¹ J_sᵀ y` (the same as
//! `J_sᵀ (J_s J_sᵀ + μ² I)⁻¹ y`, but an n×n system however many points), with
//! `y_a = (1 + α_v,a) v_o` — rather than each
//! method's own sum, in which the nearest point's α_v (18), thousands at a few millimetres,
//! drowns the others: with obstacles on two links the command then flipped towards one and
//! the other every step, the arm shook at twice its velocity limits and ran into one of them
//! (issue 14, suite case planar 7 with EX). Not in the paper, which leaves the motion after an
//! abort open.

use sim::linalg::{cholesky_in_place, cholesky_solve_in_place};

use super::{Controller, Gains};
use crate::gains;
use crate::io::StepOutput;

impl Controller {
    /// The escape velocity into `qdot` (`reduced_jacobians` filled `jdo`); zero when no
    /// critical point is inside `d_m`.
    pub(super) fn escape(&mut self, out: &mut StepOutput, p: &Gains) {
        let n = self.model.dof();
        // The rows: the critical points inside d_m.
        let mut rows = [0usize; super::MAX_CRITICAL];
        let mut m = 0;
        for (k, c) in out.status.critical.iter_mut().enumerate() {
            c.activation = gains::alpha_v(c.distance_m, p.d_m, p.order);
            if c.distance_m < p.d_m {
                rows[m] = k;
                m += 1;
            }
        }
        self.qdot.fill(0.0);
        if m == 0 {
            return;
        }
        // A = J_sᵀ J_s + μ² I (n×n), b = J_sᵀ y, y_a = (1 + α_v,a) v_o: every point at least
        // at v_o, the nearest fastest; the limits after this scale the whole escape, so the
        // rows keep their proportions (a far point still does not close while the nearest
        // one retreats).
        let mu2 = p.damping_1d * p.damping_1d;
        for i in 0..n {
            for j in 0..=i {
                let v: f64 = rows[..m].iter().map(|&k| self.jdo[(k, i)] * self.jdo[(k, j)]).sum();
                self.esc_a[(i, j)] = v + if i == j { mu2 } else { 0.0 };
                self.esc_a[(j, i)] = self.esc_a[(i, j)];
            }
            self.qdot[i] =
                rows[..m].iter().map(|&k| self.jdo[(k, i)] * (1.0 + out.status.critical[k].activation) * p.v0).sum();
        }
        if cholesky_in_place(&self.esc_a, &mut self.esc_l, n).is_err() {
            self.qdot.fill(0.0);
            return;
        }
        cholesky_solve_in_place(&self.esc_l, n, &mut self.qdot);
    }
}
