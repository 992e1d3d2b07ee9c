//! After an abort (the velocity level, and VF at the torque level, which follows it at
//! `escape_gain_1_s`: its own forces, unprojected after the abort, flung the lab arm into the
//! obstacle in suite case planar 0): the escape. Not in the paper, which leaves the motion
//! after an abort open. Three steps:
//!
//! 1. **The retreat**, `q̇_ls = (J_sᵀ J_s + μ² I)⁻¹ J_sᵀ y` over the stacked reduced
//!    Jacobians (15) `J_s` of the critical points inside `d_m`, `y_a = (1 + α_v,a) v_o`,
//!    scaled within the velocity limits as a whole: every point inside `d_m` retreats along
//!    its distance vector together, the nearest fastest — rather than each method's own sum,
//!    in which the nearest point's α_v (18), thousands at a few millimetres, drowns the others
//!    (with obstacles on two links the command then flipped towards one and the other every
//!    step, the arm shook at twice its velocity limits and ran into one of them: issue 14,
//!    suite case planar 7 with EX).
//! 2. **No critical point closes**: the velocity nearest `q̇_ls` that keeps every critical
//!    point within `d_i` from closing faster than a velocity damper whose floor is the
//!    nearest distance now, a small QP solved as the QP baseline's ([`super::qp`]):
//!
//!    ```text
//!    min  ½ (q̇ − q̇_ls)ᵀ (J_sᵀ J_s + μ² I) (q̇ − q̇_ls)
//!    s.t. J_do,k q̇ ≥ −ξ (d_k − d_min)/(d_i − d_min)    every critical point k (ξ: damper_m_s)
//!         joint velocity and position bounds (widened to hold zero)
//!    ```
//!
//!    so the nearest point does not close at all and a farther one may only approach the
//!    nearest distance exponentially (the least squares alone traded a farther point's
//!    approach for the nearest one's retreat).
//! 3. **Within the torques**: the command is `s q̇`, `s ∈ [0, 1]` the largest for which the
//!    velocity servo following it (`τ = M K_e (s q̇ − q̇_now) + h`, `K_e` = `escape_gain_1_s`,
//!    the simulator's velocity loop) asks at most 95 % of each joint's torque limit; `s = 0`
//!    is the brake. A saturated servo does not move the arm along the command (the clamped
//!    torques mix through the mass matrix): turning a fast joint round at full speed swung
//!    links into obstacles a stop would have missed.
//!
//! Together they make the escape no worse than stopping at the abort, to first order: from
//! its velocity at the abort the arm brakes towards `s q̇` as it would towards zero (the same
//! unsaturated servo), and on top of that braking `s q̇` adds distance at the nearest point.
//! Measured on the 100-seed suite (`veer suite run --seeds 100`, BENCHMARKS.md): the
//! least-squares retreat alone came closer than a stop after 24 of 600 aborts (up to
//! 12.8 mm); with steps 2 and 3, only in the two lab-arm cases where converging obstacles run
//! a stopped arm 40 mm in too. The slack keeps the QP feasible (an obstacle may come faster
//! than the arm can retreat); when it does not solve, the arm stops (counted in
//! [`Controller::qp_failures`]). Where obstacles converge on a link
//! from both sides no velocity keeps it off both (the slack takes the difference): the two
//! lab-arm pinch cases of the suite, where a stopped arm is run into 40 mm deep as well.

use sim::linalg::{cholesky_in_place, cholesky_solve_in_place};

use super::{Controller, Gains};
use crate::gains;
use crate::io::StepOutput;

/// Whether the escape finds the mass matrix and `h + g` of the present state in the
/// controller's `data`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Dynamics {
    /// Computed this step already (the torque level).
    Ready,
    /// To be computed (the velocity level).
    Compute,
}

/// Share of a joint's torque limit the escape's servo may use.
const TORQUE_MARGIN: f64 = 0.95;

impl Controller {
    /// The escape velocity into `qdot` (`reduced_jacobians` filled `jdo`; the escape leaves
    /// its rows at unit norm); zero when no critical point is inside `d_m`. `dynamics` says
    /// whether `data` already holds the mass matrix and the bias torques `h + g` at this
    /// state (the torque level computed them); otherwise they are computed here.
    pub(super) fn escape(
        &mut self,
        out: &mut StepOutput,
        p: &Gains,
        q_rad: &[f64],
        qd_rad_s: &[f64],
        dynamics: Dynamics,
    ) {
        let n = self.model.dof();
        let count = out.status.critical.len();
        let mut inside = 0;
        // Every critical point: J_do,k q̇ ≥ −ξ (d_k − d_min)/(d_i − d_min), the velocity
        // damper with the nearest distance now as its floor.
        let d_min = out.status.min_distance_m;
        let span = (p.d_i - d_min).max(1e-9);
        for (k, c) in out.status.critical.iter_mut().enumerate() {
            c.activation = gains::alpha_v(c.distance_m, p.d_m, p.order);
            self.dist[k] = c.other_approach_m_s() - self.params.damper_m_s * (c.distance_m - d_min).max(0.0) / span;
            if c.distance_m < p.d_m {
                inside += 1;
            }
        }
        self.qdot.fill(0.0);
        if inside == 0 {
            return;
        }
        // The least-squares escape q̇_ls = (J_sᵀ J_s + μ² I)⁻¹ J_sᵀ y, scaled within the
        // velocity limits as a whole (its direction kept), into `qdot`; H = J_sᵀ J_s + μ² I
        // into `esc_a`.
        let mu2 = p.damping_1d * p.damping_1d;
        let crit = &out.status.critical;
        let rows = || (0..count).filter(|&k| crit[k].distance_m < p.d_m);
        for i in 0..n {
            for j in 0..=i {
                let v: f64 = rows().map(|k| self.jdo[(k, i)] * self.jdo[(k, j)]).sum();
                self.esc_a[(i, j)] = v + if i == j { mu2 } else { 0.0 };
                self.esc_a[(j, i)] = self.esc_a[(i, j)];
            }
            self.qdot[i] = rows()
                .map(|k| self.jdo[(k, i)] * ((1.0 + crit[k].activation) * p.v0 + crit[k].other_approach_m_s().max(0.0)))
                .sum();
        }
        if cholesky_in_place(&self.esc_a, &mut self.esc_l, n).is_err() {
            self.qdot.fill(0.0);
            return;
        }
        cholesky_solve_in_place(&self.esc_l, n, &mut self.qdot);
        let s = self.velocity_limit_scale();
        self.qdot.unscale_mut(s);
        // The QP: min ½ (q̇ − q̇_ls)ᵀ H (q̇ − q̇_ls), so q̇_ls itself where it closes on no
        // critical point; H and c = −H q̇_ls scaled to a unit mean diagonal (the same
        // minimiser: the solver runs without equilibration, beside the slack's weight).
        let scale = n as f64 / (0..n).map(|i| self.esc_a[(i, i)]).sum::<f64>().max(1e-12);
        self.esc_a.scale_mut(scale);
        for i in 0..n {
            self.tmp_n2[i] = -(0..n).map(|j| self.esc_a[(i, j)] * self.qdot[j]).sum::<f64>();
        }
        // The constraint rows at unit norm (the same constraints), in place: a link near the
        // base moves its points slowly (‖J_do‖ of centimetres), and the slack's penalty must
        // exceed the rows' multipliers, which grow as the rows shrink. Nothing reads the
        // reduced Jacobians after the escape in a step.
        // A unit row moves its point at most ‖q̇_max‖ (any q̇ within the velocity limits), so a
        // bound above that is met by no velocity: it is capped there (the point is pushed as
        // hard as the limits allow). Such bounds come from an obstacle closing on a point its
        // link barely moves (near the base: ‖J_do‖ of micrometres made them 10⁴–10⁵, and the
        // solver called the problem infeasible and the arm stopped).
        let reach: f64 = self.model.joints.iter().map(|j| j.limits.qd_max_rad_s.powi(2)).sum::<f64>().sqrt();
        for k in 0..count {
            let norm = (0..n).map(|j| self.jdo[(k, j)] * self.jdo[(k, j)]).sum::<f64>().sqrt();
            if norm > 1e-9 {
                for j in 0..n {
                    self.jdo[(k, j)] /= norm;
                }
                self.dist[k] = (self.dist[k] / norm).min(reach);
            } else {
                // The point does not move with the joints: nothing to ask of them.
                self.dist[k] = self.dist[k].min(0.0);
            }
        }
        self.solve_qp(count, q_rad, true, super::qp::ESCAPE_SLACK_WEIGHT);
        self.within_torques(qd_rad_s, dynamics);
    }

    /// Scale the escape `qdot` by the largest `s ∈ [0, 1]` for which the velocity servo
    /// following `s q̇_esc` (`τ = M K_e (s q̇_esc − q̇) + h`, `K_e` = `escape_gain_1_s`)
    /// stays within the joint torque limits: `s = 0` is the brake.
    fn within_torques(&mut self, qd_rad_s: &[f64], dynamics: Dynamics) {
        let n = self.model.dof();
        if dynamics == Dynamics::Compute {
            self.model.update_inertias(&mut self.data);
            self.model.crba(&mut self.data);
            let zeros = [0.0; sim::model::MAX_DOF];
            self.model.rnea(&mut self.data, qd_rad_s, &zeros[..n], sim::dynamics::Gravity::On, None);
        }
        let k = self.params.escape_gain_1_s;
        let mut s: f64 = 1.0;
        for i in 0..n {
            let m = |j: usize| self.data.mass_matrix[(i, j)] * k;
            let base: f64 = self.data.tau[i] - (0..n).map(|j| m(j) * qd_rad_s[j]).sum::<f64>();
            let a: f64 = (0..n).map(|j| m(j) * self.qdot[j]).sum();
            let lim = TORQUE_MARGIN * self.model.joints[i].limits.tau_max_nm;
            if a.abs() > 1e-12 {
                let bound = if a > 0.0 { (lim - base) / a } else { (lim + base) / -a };
                s = s.min(bound.max(0.0));
            }
        }
        self.qdot.scale_mut(s);
    }
}
