//! PT (33)–(35): avoidance as the primary task, smoothly activated by λ = (d_m/d)ⁿ (33)
//! for the nearest critical point; the task velocity `q̇_b` runs in its null space:
//! `q̇ = J_do# λ v_o + (I − λ J_do# J_do) q̇_b`.

use super::{Controller, Gains};
use crate::gains;
use crate::io::StepOutput;

impl Controller {
    /// Replace `qdot` by the PT velocity (`tmp_n` holds `q̇_b`).
    pub(super) fn pt(&mut self, out: &mut StepOutput, p: &Gains, nearest: Option<usize>) {
        let n = self.model.dof();
        if let Some(k) = nearest {
            let c = &mut out.status.critical[k];
            let lambda = gains::lambda(c.distance_m, p.d_m, p.order);
            c.activation = lambda;
            let s: f64 = (0..n).map(|i| self.jdo[(k, i)] * self.jdo[(k, i)]).sum::<f64>() + p.damping_1d * p.damping_1d;
            // q̇ = J_do# λ v_o + (I − λ J_do# J_do) q̇_b
            let proj: f64 = (0..n).map(|i| self.jdo[(k, i)] * self.tmp_n[i]).sum();
            for i in 0..n {
                let pinv_i = self.jdo[(k, i)] / s;
                self.qdot[i] = pinv_i * lambda * p.v0 + self.tmp_n[i] - lambda * pinv_i * proj;
            }
        }
    }
}
