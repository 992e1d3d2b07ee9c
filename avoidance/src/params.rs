//! Controller parameters: typed, with documented defaults, loadable from TOML.

pub use protocol::Method;
use serde::{Deserialize, Serialize};

/// How several active obstacles combine in EX and AP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum MultiObstacle {
    /// The weighted sum of eqs. (21)/(22) (EX) or the sum of eq. (25) (AP).
    #[default]
    WeightedSum,
    /// Only the nearest obstacle (the worst-case switching the paper improves on).
    Nearest,
}

/// Where TF applies its virtual force.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ContactPointModel {
    /// The middle of the link, pushed perpendicular to the link (section 6.4: the bumper
    /// only tells the link and the side).
    #[default]
    MidLink,
    /// The measured contact point (an ideal tactile skin).
    Measured,
}

/// Task-space rows of the end-effector Jacobian the task uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TaskSpaceKind {
    /// `x, y` when every joint axis is along world z (the planar arm), else `x, y, z`.
    #[default]
    Auto,
    /// End-effector `x, y`.
    Planar,
    /// End-effector `x, y, z`.
    Position,
}

/// Every tunable of the controller. Distances in metres, gains in SI.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerParams {
    /// The method. Default EX.
    pub method: Method,
    /// Critical distance `d_m` (m): avoidance acts inside it. Default 0.2.
    pub d_m_m: f64,
    /// Influence distance `d_i` (m) of eq. (20); obstacles beyond it are ignored.
    /// Default 0.3.
    pub d_i_m: f64,
    /// Abort distance `d_b` (m): below it the task is aborted and only avoidance acts.
    /// Default 0.02.
    pub d_b_m: f64,
    /// Stopping horizon of the abort (s): the task is also aborted when a critical point,
    /// at the speed its link approaches the obstacle now, would come within `d_b` in this
    /// time (`d + min(ḋ, 0) · t < d_b`, `ḋ` the arm's own velocity along the distance
    /// vector). An arm does not stop at once: its servo lags the command and its torques
    /// are bounded, so an abort at `d_b` alone lets a fast link run on into the obstacle
    /// (issue 14). 0: the paper's rule, distance alone. Default (absent): by the method's
    /// level, [`ControllerParams::abort_horizon`].
    pub abort_horizon_s: Option<f64>,
    /// Nominal avoiding velocity `v_o` (m/s) of eqs. (17), (32). Default 0.1.
    pub v0_m_s: f64,
    /// Exponent of α_v (18) (2 in the paper; higher gives larger clearance) and order `n` of
    /// λ (33). Default 2.
    pub order: i32,
    /// Task gain `K` of eq. (13) (1/s), velocity level. Default 20.
    pub task_gain_1_s: f64,
    /// Joint gain of a joint-space secondary task `q̇_n` (1/s), PT. Default 5.
    pub joint_gain_1_s: f64,
    /// Multi-obstacle rule of EX and AP. Default weighted sum.
    pub multi: MultiObstacle,
    /// `K_p` of eq. (8) (1/s²). Default 1000 (sections 5.1–5.3).
    pub kp_1_s2: f64,
    /// `K_v` of eq. (8) (1/s). Default 80.
    pub kv_1_s: f64,
    /// Null-space gain `K_n` of eq. (9) (1/s). Default 20 (medium).
    pub kn_1_s: f64,
    /// Nominal virtual force `f_0` (N) of eqs. (49), (60). Default 100.
    pub f0_n: f64,
    /// `T_i` of eq. (50) (1/s). Default 6.
    pub t_i_1_s: f64,
    /// `T_d` of eq. (50) (1/s). Default 8.
    pub t_d_1_s: f64,
    /// Upper bound on α_t (eq. (50) grows without bound during a long contact). Default 20.
    pub alpha_t_max: f64,
    /// Where TF applies its virtual force. Default mid-link.
    pub contact_point: ContactPointModel,
    /// Gain `k_p` of the null-space optimisation (65) (VF), optimising distance from the
    /// joint-limit centres. Default 0 (off).
    pub null_space_kp: f64,
    /// CF has no distance sensing: it aborts the task when the tracking error exceeds this
    /// (m). Default none (never).
    pub abort_tracking_error_m: Option<f64>,
    /// Damping of the task pseudo-inverse `J#` near singularities. Default 1e-3.
    pub damping: f64,
    /// Damping of the 1-D pseudo-inverses `(J_do N)#`, `J_do#` (m): keeps the avoiding
    /// velocity bounded at the algorithmic singularities of section 4.6. Default 0.02.
    pub damping_1d_m: f64,
    /// Gain `ξ` of the QP baseline's velocity damper (m/s): the approach speed it allows a
    /// critical point at `d_i`, falling linearly to none at `d_s = d_b +` `damper_margin_m`.
    /// Default 0.5.
    pub damper_m_s: f64,
    /// How far above the abort distance `d_b` the QP baseline's damper stops a critical
    /// point (m), so that the abort stays a last resort. Default 0.01.
    pub damper_margin_m: f64,
    /// After an abort at the torque level, the gain (1/s) with which VF's joint velocities
    /// follow the escape, `q̈ = K_e (q̇_esc − q̇)`, the torques clamped at the limits: the
    /// braking of a velocity-controlled arm (the simulator's velocity loop is 200 1/s). VF
    /// followed it at the task's `K_v` (80) before, and ran on 2.5 times farther (issue 14).
    /// Default 200.
    pub escape_gain_1_s: f64,
    /// Task space. Default auto.
    pub task_space: TaskSpaceKind,
    /// Safety across the network: obstacle or target data older than this (s, message time)
    /// stops the task; avoidance goes on with the last obstacles. Default 0.1.
    pub max_perception_age_s: f64,
}

impl Default for ControllerParams {
    fn default() -> Self {
        Self {
            method: Method::Ex,
            d_m_m: 0.2,
            d_i_m: 0.3,
            d_b_m: 0.02,
            abort_horizon_s: None,
            v0_m_s: 0.1,
            order: 2,
            task_gain_1_s: 20.0,
            joint_gain_1_s: 5.0,
            multi: MultiObstacle::WeightedSum,
            kp_1_s2: 1000.0,
            kv_1_s: 80.0,
            kn_1_s: 20.0,
            f0_n: 100.0,
            t_i_1_s: 6.0,
            t_d_1_s: 8.0,
            alpha_t_max: 20.0,
            contact_point: ContactPointModel::MidLink,
            null_space_kp: 0.0,
            abort_tracking_error_m: None,
            damping: 1e-3,
            damping_1d_m: 0.02,
            damper_m_s: 0.5,
            damper_margin_m: 0.01,
            escape_gain_1_s: 200.0,
            task_space: TaskSpaceKind::Auto,
            max_perception_age_s: 0.1,
        }
    }
}

/// A parameter out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("controller parameter `{name}` = {value} is invalid: {expected}")]
pub struct ParamError {
    /// Parameter name.
    pub name: &'static str,
    /// Offending value.
    pub value: f64,
    /// What is valid.
    pub expected: &'static str,
}

/// The stopping horizon of the abort at the velocity level when none is given (s): the
/// servo's lag (suite case `ap-sphere-0.2741--0.1797`, `tests/system/after_abort.rs`).
pub const VELOCITY_LEVEL_HORIZON_S: f64 = 0.02;
/// The stopping horizon of the abort at the torque level when none is given (s): an arm at
/// its torque limits needs longer to stop (20 ms let suite case planar 0 with VF run 3 mm into
/// a sphere even with the escape; at the velocity level 60 ms aborted Fig. 15's run).
pub const TORQUE_LEVEL_HORIZON_S: f64 = 0.06;

impl ControllerParams {
    /// The stopping horizon in force (s): `abort_horizon_s`, or by the method's level
    /// [`VELOCITY_LEVEL_HORIZON_S`] / [`TORQUE_LEVEL_HORIZON_S`].
    pub fn abort_horizon(&self) -> f64 {
        self.abort_horizon_s.unwrap_or(if self.method.is_torque_level() {
            TORQUE_LEVEL_HORIZON_S
        } else {
            VELOCITY_LEVEL_HORIZON_S
        })
    }

    /// [`Self::validate`], and the safety floor a running cell holds every change to: no
    /// value that switches avoidance off — an abort distance above zero (`0 < d_b < d_m <
    /// d_i`), an avoidance velocity `v0_m_s`, a virtual force `f0_n` and an escape gain
    /// `escape_gain_1_s` above zero. The controller
    /// service checks its scenario's parameters and every change with it (`veer control`,
    /// `params/control`); only the in-process suite's reference run "without avoidance"
    /// (`scenario::suite::no_avoidance`) goes below it, and it never runs in a cell.
    pub fn validate_for_cell(&self) -> Result<(), ParamError> {
        self.validate()?;
        let check = |name: &'static str, value: f64, ok: bool, expected: &'static str| {
            if ok { Ok(()) } else { Err(ParamError { name, value, expected }) }
        };
        check("d_b_m", self.d_b_m, self.d_b_m > 0.0, "above 0 in a cell (0 would never abort)")?;
        check("v0_m_s", self.v0_m_s, self.v0_m_s > 0.0, "above 0 in a cell (0 switches the kinematic avoidance off)")?;
        check("f0_n", self.f0_n, self.f0_n > 0.0, "above 0 in a cell (0 switches the force-level avoidance off)")?;
        check(
            "escape_gain_1_s",
            self.escape_gain_1_s,
            self.escape_gain_1_s > 0.0,
            "above 0 in a cell (0 never escapes)",
        )?;
        Ok(())
    }

    /// Check ranges: `0 ≤ d_b < d_m < d_i`, gains finite and non-negative, order ≥ 1.
    pub fn validate(&self) -> Result<(), ParamError> {
        let check = |name: &'static str, value: f64, ok: bool, expected: &'static str| {
            if ok && !value.is_nan() { Ok(()) } else { Err(ParamError { name, value, expected }) }
        };
        let fin = |v: f64| v.is_finite() && v >= 0.0;
        // d_m first: the other two are checked against it, so a bad d_m must be named itself.
        check("d_m_m", self.d_m_m, fin(self.d_m_m) && self.d_m_m > 0.0, "finite and > 0")?;
        check("d_b_m", self.d_b_m, fin(self.d_b_m) && self.d_b_m < self.d_m_m, "finite, >= 0 and below d_m_m")?;
        check("d_i_m", self.d_i_m, fin(self.d_i_m) && self.d_i_m > self.d_m_m, "finite and above d_m_m")?;
        check("order", self.order as f64, (1..=8).contains(&self.order), "an integer from 1 to 8")?;
        for (name, v) in [
            ("v0_m_s", self.v0_m_s),
            ("task_gain_1_s", self.task_gain_1_s),
            ("joint_gain_1_s", self.joint_gain_1_s),
            ("kp_1_s2", self.kp_1_s2),
            ("kv_1_s", self.kv_1_s),
            ("kn_1_s", self.kn_1_s),
            ("f0_n", self.f0_n),
            ("t_i_1_s", self.t_i_1_s),
            ("t_d_1_s", self.t_d_1_s),
            ("null_space_kp", self.null_space_kp),
            ("damping", self.damping),
            ("damping_1d_m", self.damping_1d_m),
            ("damper_m_s", self.damper_m_s),
            ("damper_margin_m", self.damper_margin_m),
            ("escape_gain_1_s", self.escape_gain_1_s),
        ] {
            check(name, v, fin(v), "finite and >= 0")?;
        }
        if self.method == Method::Qp {
            let d_s = self.d_b_m + self.damper_margin_m;
            check(
                "damper_margin_m",
                self.damper_margin_m,
                d_s < self.d_i_m,
                "such that d_b_m + damper_margin_m < d_i_m",
            )?;
        }
        check("abort_horizon_s", self.abort_horizon(), fin(self.abort_horizon()), "finite and >= 0 (or absent)")?;
        check("alpha_t_max", self.alpha_t_max, self.alpha_t_max >= 1.0, ">= 1")?;
        check(
            "max_perception_age_s",
            self.max_perception_age_s,
            self.max_perception_age_s.is_finite() && self.max_perception_age_s > 0.0,
            "finite and > 0",
        )?;
        if let Some(e) = self.abort_tracking_error_m {
            check("abort_tracking_error_m", e, e.is_finite() && e > 0.0, "finite and > 0 (or absent)")?;
        }
        Ok(())
    }
}
