//! The controller: one arm, one of the six methods, allocation-free steps.
//!
//! Velocity level (section 4), with `J#` the damped Moore–Penrose inverse of the task
//! Jacobian `J`, `N = I − J#J`, and the task controller `ẋ_c = ẋ_d + K e` (13):
//!
//! * **EX** (19), (21): `q̇ = J#ẋ_c + Σ w_i α_h,i (J_do,i N)# (ẋ_o,i − J_do,i J#ẋ_c)`, with the
//!   reduced Jacobian `J_do = n_oᵀ J_o` (15), its pseudo-inverse (16), `ẋ_o = α_v v_o` (17),
//!   α_v (18), α_h (20), weights (22). (The paper writes `ẋ_e` in the compensation term; we
//!   use the commanded `ẋ_c`, the velocity the first term actually produces, so the critical
//!   point moves at exactly `ẋ_o` when redundancy allows.)
//! * **AP** (24), (25): `q̇ = J#ẋ_c + N Σ J_do,i# ẋ_o,i`.
//! * **PT** (34), (35): `q̇ = J_do# λ v_o + (I − λ J_do# J_do) q̇_b`, λ of (33) for the nearest
//!   critical point, `q̇_b = J#ẋ_c` (Cartesian task) or `q̇_ref + K_q (q_ref − q)` (joint task,
//!   section 6.2). Other arms' links count as obstacles (self-collision of the dual cell).
//!
//! Torque level (section 5), controller (37) with the dynamically consistent `J̄` (36):
//! `τ = H(J̄(ẍ_c − J̇q̇) + N̄(ϕ − N̄̇q̇)) + h + g`, `ẍ_c = ẍ_d + K_v ė + K_p e` (8) (the paper's
//! (8) prints `K_v e` where `K_p e` is meant), `ϕ = N̄φ̈ + N̄̇φ̇ + K_n N̄(φ̇ − q̇)` (9):
//!
//! * **CF**: `φ̇ = 0`; contacts push the compliant null space (no sensing).
//! * **TF**: adds `N̄ᵀ Σ J_o,iᵀ F_o,i` (52), `F_o = α_t f_0 n_o` (49), α_t of (50) per bumper.
//! * **VF**: adds `N̄ᵀ Σ J_o,iᵀ F_o,i` (63), `F_o = α_f f_0 n_o` (60), α_f of (61); optional
//!   null-space optimisation `φ̇ = H⁻¹ k_p ∇p` (65).
//!
//! Distance-based methods latch an abort when any distance falls below `d_b`: the task term
//! is dropped and only avoidance (and joint damping at torque level) acts. Commands respect
//! joint position, velocity and torque limits.

use nalgebra::{DMatrix, DVector, Matrix6xX, Vector3};
use sim::distance::{Other, Proximity, arm_arm_proximities, arm_obstacle_proximities};
use sim::dynamics::{Gravity, TaskSpace};
use sim::linalg::{cholesky_in_place, cholesky_solve_in_place};
use sim::model::MAX_DOF;
use sim::{ArmData, ArmModel};

use crate::gains;
use crate::io::{Avoided, CommandMode, CriticalPoint, StepInput, StepOutput, TaskTarget};
use crate::params::{ContactPointModel, ControllerParams, MethodKind, MultiObstacle, ParamError, TaskSpaceKind};

/// Most critical points one step considers.
pub const MAX_CRITICAL: usize = 64;

/// Why a step could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// Input lengths do not match the arm.
    #[error("{what} has {got} values; the arm has {expected} joints")]
    Length {
        /// Which input.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The joint count.
        expected: usize,
    },
    /// An input is NaN or infinite.
    #[error("{what}[{index}] = {value} is not finite")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// Index.
        index: usize,
        /// Value.
        value: f64,
    },
    /// The mass matrix is not positive definite.
    #[error("mass matrix not positive definite")]
    Dynamics,
    /// A joint-space target was given to a torque-level method.
    #[error("{method} needs a Cartesian task target")]
    TargetKind {
        /// The method.
        method: &'static str,
    },
}

/// One control step of any method: robot state + obstacles or contacts + task target + time
/// → command + status.
pub trait AvoidanceController {
    /// Compute the command for `input` into `out`. Allocates nothing.
    fn step(&mut self, input: &StepInput, out: &mut StepOutput) -> Result<(), ControlError>;
}

#[derive(Debug, Clone, Copy, Default)]
struct BumperTimes {
    start: Option<f64>,
    end: Option<f64>,
    active: bool,
}

/// The controller of one arm.
#[derive(Debug, Clone)]
pub struct Controller {
    model: ArmModel,
    params: ControllerParams,
    data: ArmData,
    geometry: sim::distance::ArmGeometry,
    rows: [usize; 3],
    m: usize,
    aborted: bool,
    bumper_times: Vec<[BumperTimes; 2]>,
    // Buffers.
    prox: Vec<Proximity>,
    jac6: Matrix6xX<f64>,
    jdot6: Matrix6xX<f64>,
    jo6: Matrix6xX<f64>,
    jdo: DMatrix<f64>,
    j: DMatrix<f64>,
    jpinv: DMatrix<f64>,
    jjt: DMatrix<f64>,
    jjt_chol: DMatrix<f64>,
    nproj: DMatrix<f64>,
    ts: TaskSpace,
    qdot: DVector<f64>,
    tmp_n: DVector<f64>,
    tmp_n2: DVector<f64>,
    tau_o: DVector<f64>,
    row: DVector<f64>,
    dist: [f64; MAX_CRITICAL],
    w: [f64; MAX_CRITICAL],
}

impl Controller {
    /// A controller for `model` with `params`.
    pub fn new(model: ArmModel, params: ControllerParams) -> Result<Self, ParamError> {
        params.validate()?;
        let n = model.dof();
        // The planar arm: every joint axis along world z (checked at q = 0).
        let mut zero = ArmData::new(&model);
        model.forward_kinematics(&mut zero, &vec![0.0; n]);
        let planar = zero.axis.iter().all(|s| (s.w.abs() - nalgebra::Vector3::z()).norm() < 1e-12);
        let (rows, m) = match params.task_space {
            TaskSpaceKind::Planar => ([0, 1, 2], 2),
            TaskSpaceKind::Position => ([0, 1, 2], 3),
            TaskSpaceKind::Auto if planar => ([0, 1, 2], 2),
            TaskSpaceKind::Auto => ([0, 1, 2], 3),
        };
        let data = ArmData::new(&model);
        let geometry = sim::distance::ArmGeometry::new(&model);
        Ok(Self {
            bumper_times: vec![[BumperTimes::default(); 2]; n],
            prox: Vec::with_capacity(16 * MAX_CRITICAL),
            jac6: Matrix6xX::zeros(n),
            jdot6: Matrix6xX::zeros(n),
            jo6: Matrix6xX::zeros(n),
            jdo: DMatrix::zeros(MAX_CRITICAL, n),
            j: DMatrix::zeros(m, n),
            jpinv: DMatrix::zeros(n, m),
            jjt: DMatrix::zeros(m, m),
            jjt_chol: DMatrix::zeros(m, m),
            nproj: DMatrix::zeros(n, n),
            ts: TaskSpace::new(m, n),
            qdot: DVector::zeros(n),
            tmp_n: DVector::zeros(n),
            tmp_n2: DVector::zeros(n),
            tau_o: DVector::zeros(n),
            row: DVector::zeros(n),
            dist: [0.0; MAX_CRITICAL],
            w: [0.0; MAX_CRITICAL],
            rows,
            m,
            aborted: false,
            data,
            geometry,
            model,
            params,
        })
    }

    /// The parameters in force.
    pub fn params(&self) -> &ControllerParams {
        &self.params
    }

    /// Replace the parameters (validated); applies from the next step.
    pub fn set_params(&mut self, params: ControllerParams) -> Result<(), ParamError> {
        params.validate()?;
        self.params = params;
        Ok(())
    }

    /// The arm model.
    pub fn model(&self) -> &ArmModel {
        &self.model
    }

    /// Task dimension (2 planar, 3 position).
    pub fn task_dim(&self) -> usize {
        self.m
    }

    /// Clear the latched abort (a new task).
    pub fn reset_abort(&mut self) {
        self.aborted = false;
    }

    fn check_input(&self, input: &StepInput) -> Result<(), ControlError> {
        let n = self.model.dof();
        for (what, v) in [("q", input.q), ("qd", input.qd)] {
            if v.len() != n {
                return Err(ControlError::Length { what, got: v.len(), expected: n });
            }
            if let Some((index, value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(ControlError::NonFinite { what, index, value: *value });
            }
        }
        if let TaskTarget::Cartesian { x_m, xd_m_s, xdd_m_s2 } = &input.target {
            for (what, v) in [("target x", x_m), ("target xd", xd_m_s), ("target xdd", xdd_m_s2)] {
                if let Some((index, value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                    return Err(ControlError::NonFinite { what, index, value: *value });
                }
            }
        }
        if let TaskTarget::Joint { q_rad, qd_rad_s } = &input.target {
            for (what, v) in [("target q", q_rad), ("target qd", qd_rad_s)] {
                if let Some((index, value)) = v[..n].iter().enumerate().find(|(_, x)| !x.is_finite()) {
                    return Err(ControlError::NonFinite { what, index, value: *value });
                }
            }
        }
        Ok(())
    }

    /// Distances to obstacles and other arms within `d_i`, one critical point per (link,
    /// obstacle) and (link, other-arm link) pair.
    fn collect_critical(&mut self, input: &StepInput, out: &mut StepOutput, sensing: bool) {
        let crit = &mut out.status.critical;
        crit.clear();
        let cutoff = self.params.d_i_m;
        self.prox.clear();
        arm_obstacle_proximities(&self.geometry, input.obstacles, cutoff, &mut self.prox);
        // One critical point per (link, body) pair: the paper's critical points are every
        // point of the arm near an obstacle (Fig. 1). Keeping adjacent links apart (rather
        // than only the nearest link per obstacle) avoids switching between them.
        let merge = |p: &Proximity, avoided: Avoided, crit: &mut Vec<CriticalPoint>| {
            if let Some(c) = crit.iter_mut().find(|c| c.avoided == avoided && c.link == p.link) {
                if p.distance_m < c.distance_m {
                    *c = critical_from(p, avoided);
                }
            } else if crit.len() < MAX_CRITICAL {
                crit.push(critical_from(p, avoided));
            } else if let Some(far) = crit.iter_mut().max_by(|a, b| a.distance_m.total_cmp(&b.distance_m))
                && p.distance_m < far.distance_m
            {
                *far = critical_from(p, avoided);
            }
        };
        for p in &self.prox {
            if let Other::Obstacle(k) = p.other {
                merge(p, Avoided::Obstacle(k), crit);
            }
        }
        for (a, other) in input.other_arms.iter().enumerate() {
            self.prox.clear();
            arm_arm_proximities(&self.geometry, other, cutoff, &mut self.prox);
            for p in &self.prox {
                if let Other::Link(l) = p.other {
                    merge(p, Avoided::ArmLink(a, l), crit);
                }
            }
        }
        let min = crit.iter().map(|c| c.distance_m).fold(f64::INFINITY, f64::min);
        out.status.min_distance_m = min;
        if sensing && min < self.params.d_b_m {
            self.aborted = true;
        }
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

    /// Reduced Jacobians `J_do,k` (15) of every critical point into the rows of `jdo`.
    fn reduced_jacobians(&mut self, out: &StepOutput) {
        let n = self.model.dof();
        for (k, c) in out.status.critical.iter().enumerate() {
            self.model.point_jacobian(&self.data, c.link, &c.point_robot, &mut self.jo6);
            for col in 0..n {
                self.jdo[(k, col)] =
                    c.normal.x * self.jo6[(0, col)] + c.normal.y * self.jo6[(1, col)] + c.normal.z * self.jo6[(2, col)];
            }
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

    fn step_velocity(&mut self, input: &StepInput, out: &mut StepOutput) {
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
        match p.method {
            MethodKind::Ex | MethodKind::Ap => {
                for k in 0..count {
                    self.dist[k] = out.status.critical[k].distance_m;
                }
                gains::weights(&self.dist[..count], p.d_i, &mut self.w[..count]);
                for k in 0..count {
                    let use_it = match p.multi {
                        MultiObstacle::WeightedSum => true,
                        MultiObstacle::Nearest => Some(k) == nearest,
                    };
                    if !use_it {
                        continue;
                    }
                    let c = &mut out.status.critical[k];
                    let alpha_v = gains::alpha_v(c.distance_m, p.d_m, p.order);
                    let xo = alpha_v * p.v0;
                    c.activation = alpha_v;
                    if p.method == MethodKind::Ex {
                        let alpha_h = gains::alpha_h(c.distance_m, p.d_m, p.d_i);
                        let weight = if p.multi == MultiObstacle::Nearest { 1.0 } else { self.w[k] };
                        c.alpha_h = alpha_h;
                        c.weight = weight;
                        if alpha_h * weight == 0.0 {
                            continue;
                        }
                        // r = J_do N (or J_do when the task is aborted); (J_do N)# = rᵀ / (r rᵀ)
                        for col in 0..n {
                            self.row[col] = if cartesian {
                                (0..n).map(|i| self.jdo[(k, i)] * self.nproj[(i, col)]).sum()
                            } else {
                                self.jdo[(k, col)]
                            };
                        }
                        let s: f64 = self.row.iter().map(|x| x * x).sum::<f64>() + p.damping_1d * p.damping_1d;
                        // J_do J# ẋ_c = J_do · tmp_n
                        let comp: f64 = (0..n).map(|i| self.jdo[(k, i)] * self.tmp_n[i]).sum();
                        let scale = alpha_h * weight * (xo - comp) / s;
                        for i in 0..n {
                            self.qdot[i] += scale * self.row[i];
                        }
                    } else {
                        if xo == 0.0 {
                            continue;
                        }
                        // N J_do# ẋ_o, J_do# = J_doᵀ / (J_do J_doᵀ)
                        let s: f64 = (0..n).map(|i| self.jdo[(k, i)] * self.jdo[(k, i)]).sum::<f64>()
                            + p.damping_1d * p.damping_1d;
                        for i in 0..n {
                            self.tmp_n2[i] = self.jdo[(k, i)] * xo / s;
                        }
                        for i in 0..n {
                            let v: f64 = if cartesian {
                                (0..n).map(|j| self.nproj[(i, j)] * self.tmp_n2[j]).sum()
                            } else {
                                self.tmp_n2[i]
                            };
                            self.qdot[i] += v;
                        }
                    }
                }
            }
            MethodKind::Pt => {
                if let Some(k) = nearest {
                    let c = &mut out.status.critical[k];
                    let lambda = gains::lambda(c.distance_m, p.d_m, p.order);
                    c.activation = lambda;
                    let s: f64 =
                        (0..n).map(|i| self.jdo[(k, i)] * self.jdo[(k, i)]).sum::<f64>() + p.damping_1d * p.damping_1d;
                    // q̇ = J_do# λ v_o + (I − λ J_do# J_do) q̇_b
                    let proj: f64 = (0..n).map(|i| self.jdo[(k, i)] * self.tmp_n[i]).sum();
                    for i in 0..n {
                        let pinv_i = self.jdo[(k, i)] / s;
                        self.qdot[i] = pinv_i * lambda * p.v0 + self.tmp_n[i] - lambda * pinv_i * proj;
                    }
                }
            }
            _ => {}
        }
        // Limits. EX and AP keep the task velocity and shrink only the avoiding part to the
        // joint velocity limits (so avoidance never slows the task); PT, whose avoidance is
        // the primary task, and a task that alone exceeds the limits, are scaled uniformly.
        // Motion into a position limit is stopped.
        let keep_task = matches!(p.method, MethodKind::Ex | MethodKind::Ap);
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
        let mut scale: f64 = 1.0;
        for (i, jnt) in self.model.joints.iter().enumerate() {
            let lim = &jnt.limits;
            let margin = 0.02;
            if (input.q[i] >= lim.q_max_rad - margin && self.qdot[i] > 0.0)
                || (input.q[i] <= lim.q_min_rad + margin && self.qdot[i] < 0.0)
            {
                self.qdot[i] = 0.0;
            }
            scale = scale.max(self.qdot[i].abs() / lim.qd_max_rad_s);
        }
        out.mode = CommandMode::Velocity;
        for i in 0..n {
            out.command[i] = self.qdot[i] / scale;
        }
    }

    fn step_torque(&mut self, input: &StepInput, out: &mut StepOutput) -> Result<(), ControlError> {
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
        if p.method == MethodKind::Cf && out.status.tracking_error > p.abort_tracking_error {
            self.aborted = true;
        }
        // φ̇ (65): H⁻¹ k_p ∇p, p = −½ Σ ((q − q_mid) / half_range)²
        for (i, j) in model.joints.iter().enumerate() {
            let l = &j.limits;
            self.tmp_n2[i] = if p.method == MethodKind::Vf
                && p.null_space_kp > 0.0
                && l.q_max_rad.is_finite()
                && l.q_min_rad.is_finite()
            {
                let mid = 0.5 * (l.q_max_rad + l.q_min_rad);
                let half = 0.5 * (l.q_max_rad - l.q_min_rad);
                -p.null_space_kp * (input.q[i] - mid) / (half * half)
            } else {
                0.0
            };
        }
        cholesky_solve_in_place(&self.data.mass_chol, n, &mut self.tmp_n2);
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
        // Virtual forces τ_o = Σ J_oᵀ F_o, projected by N̄ᵀ (52), (63).
        self.tau_o.fill(0.0);
        let mut any = false;
        match p.method {
            MethodKind::Vf => {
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
                    add_jt_f(model, &self.data, link, &point, &f, &mut self.jo6, &mut self.tau_o);
                    any = true;
                }
            }
            MethodKind::Tf => {
                out.status.critical.clear();
                for link in 0..n.min(input.bumpers.len()) {
                    for side in 0..2 {
                        let pressed = input.bumpers[link][side];
                        let bt = &mut self.bumper_times[link][side];
                        if pressed && !bt.active {
                            bt.start = Some(input.t_s);
                            bt.end = None;
                            bt.active = true;
                        } else if !pressed && bt.active {
                            bt.end = Some(input.t_s);
                            bt.active = false;
                        }
                        let alpha_t = gains::alpha_t(input.t_s, bt.start, bt.end, p.t_i, p.t_d, p.alpha_t_max);
                        if alpha_t < 1e-3 {
                            continue;
                        }
                        let (a, b) = self.geometry.link_segment(link);
                        let dir = (b - a).try_normalize(1e-12).unwrap_or_else(Vector3::x);
                        let left = Vector3::z().cross(&dir);
                        // Pressed on the left: push to the right, and vice versa.
                        let normal = if side == 0 { -left } else { left };
                        let point = match p.contact_point {
                            ContactPointModel::MidLink => (a + b) * 0.5,
                            ContactPointModel::Measured => {
                                input.contact_points.get(link).copied().unwrap_or((a + b) * 0.5)
                            }
                        };
                        let f = normal * (alpha_t * p.f0);
                        add_jt_f(model, &self.data, link, &point, &f, &mut self.jo6, &mut self.tau_o);
                        any = true;
                        if out.status.critical.len() < MAX_CRITICAL {
                            out.status.critical.push(CriticalPoint {
                                link,
                                avoided: Avoided::Bumper(link, side),
                                distance_m: 0.0,
                                point_robot: point,
                                point_other: point,
                                normal,
                                activation: alpha_t,
                                alpha_h: 0.0,
                                weight: 0.0,
                                virtual_force_n: f,
                            });
                        }
                    }
                }
            }
            _ => {}
        }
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

/// Gains copied out of the params for the step (short names).
struct Gains {
    method: MethodKind,
    d_m: f64,
    d_i: f64,
    v0: f64,
    order: i32,
    multi: MultiObstacle,
    kp: f64,
    kv: f64,
    kn: f64,
    f0: f64,
    t_i: f64,
    t_d: f64,
    alpha_t_max: f64,
    contact_point: ContactPointModel,
    null_space_kp: f64,
    abort_tracking_error: f64,
    damping_1d: f64,
}

impl ControllerParams {
    fn clone_gains(&self) -> Gains {
        Gains {
            method: self.method,
            d_m: self.d_m_m,
            d_i: self.d_i_m,
            v0: self.v0_m_s,
            order: self.order,
            multi: self.multi,
            kp: self.kp_1_s2,
            kv: self.kv_1_s,
            kn: self.kn_1_s,
            f0: self.f0_n,
            t_i: self.t_i_1_s,
            t_d: self.t_d_1_s,
            alpha_t_max: self.alpha_t_max,
            contact_point: self.contact_point,
            null_space_kp: self.null_space_kp,
            abort_tracking_error: self.abort_tracking_error_m.unwrap_or(f64::INFINITY),
            damping_1d: self.damping_1d_m,
        }
    }
}

fn critical_from(p: &Proximity, avoided: Avoided) -> CriticalPoint {
    CriticalPoint {
        link: p.link,
        avoided,
        distance_m: p.distance_m,
        point_robot: p.point_robot,
        point_other: p.point_other,
        normal: p.normal,
        activation: 0.0,
        alpha_h: 0.0,
        weight: 0.0,
        virtual_force_n: Vector3::zeros(),
    }
}

/// `tau += J_o(point)ᵀ f` (linear rows).
fn add_jt_f(
    model: &ArmModel,
    data: &ArmData,
    link: usize,
    point: &Vector3<f64>,
    f: &Vector3<f64>,
    jo6: &mut Matrix6xX<f64>,
    tau: &mut DVector<f64>,
) {
    model.point_jacobian(data, link, point, jo6);
    for i in 0..model.dof() {
        tau[i] += jo6[(0, i)] * f.x + jo6[(1, i)] * f.y + jo6[(2, i)] * f.z;
    }
}

impl AvoidanceController for Controller {
    fn step(&mut self, input: &StepInput, out: &mut StepOutput) -> Result<(), ControlError> {
        self.check_input(input)?;
        let model = &self.model;
        model.forward_kinematics(&mut self.data, input.q);
        model.forward_velocity(&mut self.data, input.qd);
        self.geometry.update(&self.data);
        out.status.method = self.params.method;
        out.status.max_activation = 0.0;
        out.status.ee_m = self.data.ee_pose.p;
        // CF and TF sense no distances: theirs are collected for the record only and the
        // d_b abort does not apply.
        let sensing = !matches!(self.params.method, MethodKind::Cf | MethodKind::Tf);
        self.collect_critical(input, out, sensing);
        if self.params.method.is_torque_level() {
            self.step_torque(input, out)?;
        } else {
            self.step_velocity(input, out);
        }
        out.status.aborted = self.aborted;
        out.status.max_activation = out.status.critical.iter().map(|c| c.activation).fold(0.0, f64::max);
        for v in out.command[self.model.dof()..].iter_mut() {
            *v = 0.0;
        }
        Ok(())
    }
}
