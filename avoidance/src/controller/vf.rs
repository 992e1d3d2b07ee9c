//! VF (57)–(65): proximity forces `F_o = α_f f_0 n_o` (60), α_f of (61), at every
//! critical point, projected by `N̄ᵀ` (63) so that the task is not disturbed (67); and the
//! optional null-space optimisation `φ̇ = H⁻¹ k_p ∇p` (65), here away from the joint-limit
//! centres.

use sim::linalg::cholesky_solve_in_place;

use super::cf::add_jt_f;
use super::{Controller, Gains};
use crate::gains;
use crate::io::{StepInput, StepOutput};
use crate::params::Method;

impl Controller {
    /// `τ_o += Σ J_oᵀ F_o` over the critical points; whether any force acts.
    pub(super) fn vf_forces(&mut self, out: &mut StepOutput, p: &Gains) -> bool {
        let model = &self.model;
        let mut any = false;
        for k in 0..out.status.critical.len() {
            let c = &mut out.status.critical[k];
            let alpha_f = gains::alpha_v(c.distance_m, p.d_m, p.order);
            c.activation = alpha_f;
            if alpha_f == 0.0 {
                continue;
            }
            let f = c.normal * (alpha_f * p.f0);
            c.virtual_force_n = f;
            let (link, point) = (c.link, c.point_robot);
            add_jt_f(model, &self.data, link, &point, &f, &mut self.tau_o);
            any = true;
        }
        any
    }

    /// φ̇ of (65) into `tmp_n2`: `H⁻¹ k_p ∇p`, `p = −½ Σ ((q − q_mid) / half_range)²`, for VF
    /// with `null_space_kp > 0`; zero otherwise.
    pub(super) fn null_space_velocity(&mut self, input: &StepInput, p: &Gains) {
        let model = &self.model;
        let n = model.dof();
        if p.method != Method::Vf || p.null_space_kp <= 0.0 {
            self.tmp_n2.fill(0.0);
            return;
        }
        for (i, j) in model.joints.iter().enumerate() {
            let l = &j.limits;
            self.tmp_n2[i] = if l.q_max_rad.is_finite() && l.q_min_rad.is_finite() {
                let mid = 0.5 * (l.q_max_rad + l.q_min_rad);
                let half = 0.5 * (l.q_max_rad - l.q_min_rad);
                -p.null_space_kp * (input.q[i] - mid) / (half * half)
            } else {
                0.0
            };
        }
        cholesky_solve_in_place(&self.data.mass_chol, n, &mut self.tmp_n2);
    }
}
