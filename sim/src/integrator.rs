//! Fixed-step integration of one arm's equations of motion (eq. (3)):
//! `H q̈ + h + g = τ + τ_F`.
//!
//! [`Method::Rk4`] (classical Runge–Kutta, external forces held over the step) is the
//! default; [`Method::SemiImplicitEuler`] is cheaper and symplectic for stiff contact.

use nalgebra::DVector;

use crate::kinematics::ArmData;
use crate::linalg::NotPositiveDefinite;
use crate::model::ArmModel;
use crate::spatial::Force;

/// Integration scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Classical 4th-order Runge–Kutta.
    #[default]
    Rk4,
    /// `q̇ += dt q̈; q += dt q̇`.
    SemiImplicitEuler,
}

/// Joint state of one arm.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmState {
    /// Positions (rad).
    pub q: DVector<f64>,
    /// Velocities (rad/s).
    pub qd: DVector<f64>,
}

impl ArmState {
    /// Zero state for `n` joints.
    pub fn zeros(n: usize) -> Self {
        Self { q: DVector::zeros(n), qd: DVector::zeros(n) }
    }
}

/// An integrator with its own buffers (no allocation per step).
#[derive(Debug, Clone)]
pub struct Integrator {
    /// Scheme.
    pub method: Method,
    k_qd: [DVector<f64>; 4],
    k_qdd: [DVector<f64>; 4],
    q_tmp: DVector<f64>,
    qd_tmp: DVector<f64>,
}

impl Integrator {
    /// Buffers for `n` joints.
    pub fn new(method: Method, n: usize) -> Self {
        let z = || DVector::zeros(n);
        Self { method, k_qd: [z(), z(), z(), z()], k_qdd: [z(), z(), z(), z()], q_tmp: z(), qd_tmp: z() }
    }

    /// Advance `state` by `dt_s` under joint torques `tau` and link forces `f_ext`.
    pub fn step(
        &mut self,
        model: &ArmModel,
        data: &mut ArmData,
        state: &mut ArmState,
        tau: &[f64],
        f_ext: Option<&[Force]>,
        dt_s: f64,
    ) -> Result<(), NotPositiveDefinite> {
        match self.method {
            Method::SemiImplicitEuler => {
                model.forward_dynamics(data, state.q.as_slice(), state.qd.as_slice(), tau, f_ext)?;
                state.qd.axpy(dt_s, &data.qdd, 1.0);
                state.q.axpy(dt_s, &state.qd, 1.0);
            }
            Method::Rk4 => {
                let weights = [0.0, 0.5, 0.5, 1.0];
                for s in 0..4 {
                    self.q_tmp.copy_from(&state.q);
                    self.qd_tmp.copy_from(&state.qd);
                    if s > 0 {
                        self.q_tmp.axpy(weights[s] * dt_s, &self.k_qd[s - 1], 1.0);
                        self.qd_tmp.axpy(weights[s] * dt_s, &self.k_qdd[s - 1], 1.0);
                    }
                    model.forward_dynamics(data, self.q_tmp.as_slice(), self.qd_tmp.as_slice(), tau, f_ext)?;
                    self.k_qd[s].copy_from(&self.qd_tmp);
                    self.k_qdd[s].copy_from(&data.qdd);
                }
                let h6 = dt_s / 6.0;
                for (k, w) in [1.0, 2.0, 2.0, 1.0].into_iter().enumerate() {
                    state.q.axpy(h6 * w, &self.k_qd[k], 1.0);
                    state.qd.axpy(h6 * w, &self.k_qdd[k], 1.0);
                }
            }
        }
        Ok(())
    }
}
