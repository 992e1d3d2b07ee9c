//! QP — not one of the paper's methods: the quadratic-programming baseline the field uses
//! today (NEO, Haviland & Corke 2021; Drake's differential inverse kinematics), so the
//! paper's methods can be compared with it on the same cases (issue 14, `veer suite`).
//!
//! One QP per step over the joint velocities `q̇` and one slack `s ≥ 0`:
//!
//! ```text
//! min  ½ (q̇ − q̇_b)ᵀ H (q̇ − q̇_b) + ½ ρ s² + ρ s
//! s.t. J_do,k q̇ + s ≥ n_kᵀ v_k − ξ (d_k − d_s) / (d_i − d_s)   every critical point k (velocity damper)
//!      max(−q̇_max, k_q (q_min + 0.02 − q)) ≤ q̇ ≤ min(q̇_max, k_q (q_max − 0.02 − q))
//! ```
//!
//! The task is the cost, not a constraint: a Cartesian task has `H = JᵀJ + μ² I + N` and
//! `q̇_b = J#ẋ_c` (the velocity level's damped pseudo-inverse, its null-space projector
//! `N = I − J#J` and the task controller (13)), so the unconstrained optimum is exactly the
//! task term of EX, AP and PT; `N` weighs the null-space motion the dampers ask for (with
//! `μ²` alone, 10⁻⁶, the solver's tolerance would leave it loose);
//! a joint-space task (section 6.2) has `H = I` and `q̇_b = q̇_ref + K_q (q_ref − q)`. The
//! velocity damper is the inequality of Faverjon & Tournassoud, with the reduced Jacobian
//! `J_do = n_oᵀ J_o` of eq. (15) as the rate of the distance: a critical point may approach
//! at `ξ` (`damper_m_s`) at the influence distance `d_i` and not at all at the safety
//! distance `d_s = d_b + ` `damper_margin_m` (the abort at `d_b` stays a last resort), so
//! `d` decays no faster than exponentially towards `d_s`. The damper holds the distance's
//! rate relative to the obstacle, `ḋ = J_do q̇ − n_oᵀ v` with `v` the obstacle's velocity as
//! perception sends it (Kanehiro et al. 2008's velocity damper for moving obstacles): taking
//! obstacles as static, the damper held the link's own rate while a moving obstacle ran into
//! it, and the QP aborted in 32 % of the lab-arm and 21 % of the LWR cases of the 100-seed
//! suite; relative, in 2 % and none (BENCHMARKS.md). The slack keeps the problem feasible when a
//! point is already inside `d_s` (then the damper asks for a retreat the limits may not
//! allow); its exact-penalty weight `ρ` makes it zero whenever the constraints can be met.
//! The joint position bounds stop each joint exponentially (`k_q` = 10/s) 0.02 rad short
//! of its limit, as the other velocity-level methods stop there.
//!
//! Solved by Clarabel (interior point, pure Rust, Apache-2.0): a solver per size of 4, 16
//! and [`MAX_CRITICAL`] damper rows, each built the first time a step needs it, the
//! smallest that holds the step's critical points solved, its unused rows `0 ≤ 1`. Each
//! step only overwrites the data (Clarabel's data updates keep the sparsity pattern, with
//! presolve, zero-dropping and equilibration off); the solve itself allocates one block (its
//! timers), the one allocation of any method's step. A step whose QP does not solve
//! commands zero velocity (a hold) and counts in [`Controller::qp_failures`]. The abort
//! (`d_b` and its stopping horizon) applies as for every distance method: the task is
//! dropped and the escape ([`super::escape`]) acts.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

use super::{Controller, Gains, MAX_CRITICAL, POSITION_MARGIN_RAD};
use crate::io::StepOutput;

/// Weight `ρ` of the slack, quadratic and linear (exact penalty).
const SLACK_WEIGHT: f64 = 1e4;
/// `ρ` of the escape's QP, whose cost is scaled to a unit mean diagonal and whose rows are at
/// unit norm: with 10⁴ beside that cost the solver (no equilibration) stalled on 497 of the
/// escape's steps in the 30-seed suite (obstacles then taken as static, zero feasible); with
/// 10² it solved them all in about 10 iterations, the slack at most 1.5·10⁻⁴ (m/s of
/// approach, scaled).
pub(super) const ESCAPE_SLACK_WEIGHT: f64 = 100.0;
/// Gain `k_q` (1/s) of the joint position bounds.
const POSITION_GAIN_1_S: f64 = 10.0;

/// The damper rows of the QPs a controller may build: the smallest that holds the step's
/// critical points is solved (an interior-point iteration costs with its rows, and most
/// steps have a few critical points, not [`MAX_CRITICAL`]).
const SIZES: [usize; 3] = [4, 16, MAX_CRITICAL];

/// The QPs of one arm, one per size in [`SIZES`], each built the first time a step needs it.
pub(super) struct Qp {
    n: usize,
    slots: [Option<Box<Slot>>; 3],
}

/// One QP: Clarabel's solver, set up once, and the data it is given each step.
struct Slot {
    /// Damper rows.
    mc: usize,
    solver: DefaultSolver<f64>,
    /// Upper triangle of `P` (column-major: `H`, then `ρ`).
    p_val: Vec<f64>,
    q: Vec<f64>,
    /// `A` column by column: per joint the damper rows then its two bound rows; the slack's
    /// column: the damper rows then `−s ≤ 0`.
    a_val: Vec<f64>,
    b: Vec<f64>,
}

impl std::fmt::Debug for Qp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Qp").field("n", &self.n).finish_non_exhaustive()
    }
}

impl Clone for Qp {
    /// The same arm, its solvers to be built again (Clarabel's solver is not `Clone`; its
    /// data is overwritten every step anyway).
    fn clone(&self) -> Self {
        Self::new(self.n)
    }
}

impl Qp {
    /// The QPs of an arm of `n` joints (built on first use).
    pub(super) fn new(n: usize) -> Self {
        Self { n, slots: [None, None, None] }
    }

    /// The QP with room for `count` damper rows (none if Clarabel refused to set it up).
    fn slot(&mut self, count: usize) -> Option<&mut Slot> {
        let i = SIZES.iter().position(|&s| s >= count).unwrap_or(SIZES.len() - 1);
        if self.slots[i].is_none() {
            self.slots[i] = Slot::new(self.n, SIZES[i]).map(Box::new);
        }
        self.slots[i].as_deref_mut()
    }
}

impl Slot {
    fn new(n: usize, mc: usize) -> Option<Self> {
        let rows = mc + 2 * n + 1;
        // P: upper triangle of the (n+1)×(n+1) cost; H dense, ρ on the slack.
        let mut p_col = vec![0usize];
        let mut p_row = Vec::new();
        let mut p_val = Vec::new();
        for j in 0..n {
            for i in 0..=j {
                p_row.push(i);
                p_val.push(if i == j { 1.0 } else { 0.0 });
            }
            p_col.push(p_row.len());
        }
        p_row.push(n);
        p_val.push(SLACK_WEIGHT);
        p_col.push(p_row.len());
        let mut a_col = vec![0usize];
        let mut a_row = Vec::new();
        let mut a_val = Vec::new();
        for j in 0..n {
            for k in 0..mc {
                a_row.push(k);
                a_val.push(0.0);
            }
            a_row.push(mc + j);
            a_val.push(1.0);
            a_row.push(mc + n + j);
            a_val.push(-1.0);
            a_col.push(a_row.len());
        }
        for k in 0..mc {
            a_row.push(k);
            a_val.push(-1.0);
        }
        a_row.push(rows - 1);
        a_val.push(-1.0);
        a_col.push(a_row.len());
        let p = CscMatrix::new(n + 1, n + 1, p_col, p_row, p_val.clone());
        let a = CscMatrix::new(rows, n + 1, a_col, a_row, a_val.clone());
        let mut q = vec![0.0; n + 1];
        q[n] = SLACK_WEIGHT;
        let mut b = vec![1.0; rows];
        b[rows - 1] = 0.0;
        let settings = DefaultSettings {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            equilibrate_enable: false,
            max_iter: 50,
            tol_gap_abs: 1e-7,
            tol_gap_rel: 1e-7,
            tol_feas: 1e-7,
            iterative_refinement_enable: false,
            ..DefaultSettings::default()
        };
        let cones = [SupportedConeT::NonnegativeConeT(rows)];
        // The data is finite and the dimensions agree by construction: this does not fail.
        let solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).ok()?;
        Some(Self { mc, solver, p_val, q, a_val, b })
    }
}

impl Controller {
    /// Steps whose QP did not solve (and held the arm instead).
    pub fn qp_failures(&self) -> u64 {
        self.qp_failures
    }

    /// Replace `qdot` by the QP's velocity (`tmp_n` holds `q̇_b`; `cartesian`: `H` from the
    /// task Jacobian, else `H = I`).
    pub(super) fn qp(&mut self, out: &mut StepOutput, p: &Gains, cartesian: bool, q_rad: &[f64]) {
        let n = self.model.dof();
        // H = JᵀJ + μ²I + N (Cartesian) or I, into `esc_a` (the escape's buffer: an aborted
        // step does not solve the QP); the linear term −H q̇_b into `tmp_n2`.
        let mu2 = self.params.damping * self.params.damping;
        for i in 0..n {
            for j in 0..=i {
                let h = if cartesian {
                    let jtj: f64 = (0..self.m).map(|r| self.j[(r, i)] * self.j[(r, j)]).sum();
                    jtj + self.nproj[(i, j)] + if i == j { mu2 } else { 0.0 }
                } else if i == j {
                    1.0
                } else {
                    0.0
                };
                self.esc_a[(i, j)] = h;
                self.esc_a[(j, i)] = h;
            }
        }
        for j in 0..n {
            self.tmp_n2[j] = -(0..n).map(|i| self.esc_a[(j, i)] * self.tmp_n[i]).sum::<f64>();
        }
        // The dampers: J_do,k q̇ + s ≥ n_kᵀ v_k − ξ (d_k − d_s)/(d_i − d_s).
        let (d_s, d_i, xi) = (self.params.d_b_m + self.params.damper_margin_m, p.d_i, self.params.damper_m_s);
        let span = (d_i - d_s).max(1e-9);
        for (k, c) in out.status.critical.iter_mut().enumerate() {
            c.activation = ((d_i - c.distance_m) / span).clamp(0.0, 1.0);
            self.dist[k] = c.other_approach_m_s() - xi * (c.distance_m - d_s) / span;
        }
        self.solve_qp(out.status.critical.len(), q_rad, false, SLACK_WEIGHT);
    }

    /// Solve `min ½ q̇ᵀ H q̇ + cᵀ q̇ + ½ ρ s² + ρ s` subject to `J_do,k q̇ + s ≥ r_k` for the
    /// first `count` critical points and the joint bounds, with `H` in `esc_a`, `c` in
    /// `tmp_n2`, `r_k` in `dist`; the velocities into `qdot`, zero (and one more in
    /// [`Controller::qp_failures`]) when it does not solve. `hold_allowed`: the bounds widened
    /// to hold zero (a joint past its position margin may stop rather than be driven back).
    /// `slack_weight`: `ρ`.
    pub(super) fn solve_qp(&mut self, count: usize, q_rad: &[f64], hold_allowed: bool, slack_weight: f64) {
        let n = self.model.dof();
        let qps = self.qp.get_or_insert_with(|| Qp::new(n));
        let Some(qp) = qps.slot(count) else {
            self.qp_failures += 1;
            self.qdot.fill(0.0);
            return;
        };
        let mc = qp.mc;
        let mut idx = 0;
        for j in 0..n {
            for i in 0..=j {
                qp.p_val[idx] = self.esc_a[(i, j)];
                idx += 1;
            }
            qp.q[j] = self.tmp_n2[j];
        }
        qp.p_val[idx] = slack_weight;
        qp.q[n] = slack_weight;
        // −J_do,k q̇ − s ≤ −r_k; the unused rows 0 ≤ 1.
        for k in 0..mc {
            qp.b[k] = if k < count { -self.dist[k] } else { 1.0 };
            for j in 0..n {
                qp.a_val[j * (mc + 2) + k] = if k < count { -self.jdo[(k, j)] } else { 0.0 };
            }
        }
        // The joint bounds.
        for (i, jnt) in self.model.joints.iter().enumerate() {
            let l = &jnt.limits;
            let v = l.qd_max_rad_s;
            let mut ub = (POSITION_GAIN_1_S * (l.q_max_rad - POSITION_MARGIN_RAD - q_rad[i])).clamp(-v, v);
            let mut lb = (POSITION_GAIN_1_S * (l.q_min_rad + POSITION_MARGIN_RAD - q_rad[i])).clamp(-v, v);
            if hold_allowed {
                (lb, ub) = (lb.min(0.0), ub.max(0.0));
            }
            qp.b[mc + i] = ub;
            qp.b[mc + n + i] = -lb;
        }
        let updated = qp
            .solver
            .update_P(&qp.p_val)
            .and_then(|()| qp.solver.update_q(&qp.q))
            .and_then(|()| qp.solver.update_A(&qp.a_val))
            .and_then(|()| qp.solver.update_b(&qp.b));
        let solved = updated.is_ok() && {
            qp.solver.solve();
            matches!(qp.solver.solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved)
        };
        if solved && qp.solver.solution.x[..n].iter().all(|x| x.is_finite()) {
            for i in 0..n {
                self.qdot[i] = qp.solver.solution.x[i];
            }
        } else {
            self.qp_failures += 1;
            self.qdot.fill(0.0);
        }
    }
}
