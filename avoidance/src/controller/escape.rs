//! After an abort (velocity level): the escape. Every critical point inside `d_m` retreats
//! along its distance vector at `v_o` together — the damped least-squares solution of the
//! stacked reduced Jacobians (15), `q̇ = J_sᵀ (J_s J_sᵀ + μ² I)⁻¹ v_o 1` — rather than each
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
        // A = J_s J_sᵀ + μ² I (m×m), y_a = (1 + α_v,a) v_o: every point at least at v_o, the
        // nearest fastest; the limits below scale the whole escape, so the rows keep their
        // proportions (a far point still does not close while the nearest one retreats).
        let mu2 = p.damping_1d * p.damping_1d;
        for a in 0..m {
            for b in 0..=a {
                let v: f64 = (0..n).map(|i| self.jdo[(rows[a], i)] * self.jdo[(rows[b], i)]).sum();
                self.esc_a[(a, b)] = v + if a == b { mu2 } else { 0.0 };
                self.esc_a[(b, a)] = self.esc_a[(a, b)];
            }
            self.esc_y[a] = (1.0 + out.status.critical[rows[a]].activation) * p.v0;
        }
        if cholesky_in_place(&self.esc_a, &mut self.esc_l, m).is_err() {
            return;
        }
        cholesky_solve_in_place(&self.esc_l, m, &mut self.esc_y);
        for i in 0..n {
            self.qdot[i] = (0..m).map(|a| self.jdo[(rows[a], i)] * self.esc_y[a]).sum();
        }
    }
}
