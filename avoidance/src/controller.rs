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
//! Distance-based methods latch an abort when any distance falls below `d_b`, or would within
//! the stopping horizon at its closing speed relative to the obstacle's velocity (as
//! perception sends it; [`crate::CriticalPoint::other_velocity_m_s`]): the task term is
//! dropped and only
//! avoidance acts — the escape at the velocity level and for VF, joint damping for CF and TF. Velocity-level commands respect the
//! joint position and velocity limits; torque-level commands the torque limits (nothing
//! bounds the joint velocities there).
//!
//! Where each part lives: [`critical`] (critical points, eq. (15)), [`velocity`] (the task
//! at velocity level, eq. (13), and the velocity limits), [`ex_ap`] (EX and AP), [`pt`]
//! (PT), [`qp`] (the QP baseline, not in the paper), [`escape`] (after an abort), [`cf`]
//! (the torque controller (37) that CF is, and the torque limits), [`tf`] (bumper forces)
//! and [`vf`] (proximity forces and the null-space optimisation). The one place that dispatches on the method is
//! `avoid_velocity` / `virtual_forces` below.

mod cf;
mod critical;
mod escape;
mod ex_ap;
mod pt;
mod qp;
mod tf;
mod velocity;
mod vf;

use nalgebra::{DMatrix, DVector, Matrix6xX};
use sim::distance::Proximity;
use sim::dynamics::TaskSpace;
use sim::{ArmData, ArmModel};

pub use critical::MAX_CRITICAL;

/// How far short of a joint's position limit (rad) the velocity-level methods stop it.
const POSITION_MARGIN_RAD: f64 = 0.02;

use crate::io::{StepInput, StepOutput, TaskTarget};
use crate::params::{ContactPointModel, ControllerParams, Method, MultiObstacle, ParamError, TaskSpaceKind};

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

/// The controller of one arm: one of the six methods ([`Method`]), chosen by its
/// parameters; [`Controller::step`] is one control step.
#[derive(Debug, Clone)]
pub struct Controller {
    model: ArmModel,
    params: ControllerParams,
    data: ArmData,
    geometry: sim::distance::ArmGeometry,
    rows: [usize; 3],
    m: usize,
    aborted: bool,
    bumper_times: Vec<[tf::BumperTimes; 2]>,
    // Buffers.
    prox: Vec<Proximity>,
    jac6: Matrix6xX<f64>,
    jdot6: Matrix6xX<f64>,
    /// The reduced Jacobians `J_do,k` (15), a row per critical point (after an escape its
    /// rows are at unit norm: the escape's QP constraints).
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
    esc_a: DMatrix<f64>,
    /// The escape's Cholesky factor (n×n).
    esc_l: DMatrix<f64>,
    /// The QP solvers (the QP baseline's, and the escape's after an abort), made on first use.
    qp: Option<qp::Qp>,
    /// Steps whose QP did not solve.
    qp_failures: u64,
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
            bumper_times: vec![[tf::BumperTimes::default(); 2]; n],
            prox: Vec::with_capacity(16 * MAX_CRITICAL),
            jac6: Matrix6xX::zeros(n),
            jdot6: Matrix6xX::zeros(n),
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
            esc_a: DMatrix::zeros(n, n),
            esc_l: DMatrix::zeros(n, n),
            qp: None,
            qp_failures: 0,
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

    /// One control step: robot state + obstacles or contacts + task target + time →
    /// command + status, into `out`. Allocates nothing.
    pub fn step(&mut self, input: &StepInput, out: &mut StepOutput) -> Result<(), ControlError> {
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
        let sensing = !matches!(self.params.method, Method::Cf | Method::Tf);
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

/// Where the methods differ: the one place that dispatches on the method (a new method is
/// a file under `controller/` and an arm here).
impl Controller {
    /// The velocity-level avoidance term: `qdot` holds the task term `J#ẋ_c` (also in
    /// `tmp_n`); EX and AP add to it, PT replaces it.
    fn avoid_velocity(&mut self, out: &mut StepOutput, p: &Gains, cartesian: bool, nearest: Option<usize>, q: &[f64]) {
        match p.method {
            Method::Ex | Method::Ap => self.ex_ap(out, p, cartesian, nearest),
            Method::Pt => self.pt(out, p, nearest),
            Method::Qp => self.qp(out, p, cartesian, q),
            Method::Cf | Method::Tf | Method::Vf => {}
        }
    }

    /// The torque-level virtual forces `τ_o = Σ J_oᵀ F_o` into `tau_o` (CF has none); whether
    /// any acts.
    fn virtual_forces(&mut self, input: &StepInput, out: &mut StepOutput, p: &Gains) -> bool {
        match p.method {
            Method::Tf => self.tf_forces(input, out, p),
            Method::Vf => self.vf_forces(out, p),
            Method::Cf | Method::Ex | Method::Ap | Method::Pt | Method::Qp => false,
        }
    }
}

/// Gains copied out of the params for the step (short names).
struct Gains {
    method: Method,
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
