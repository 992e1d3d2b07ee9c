//! TF (44)–(52): tactile bumpers on each side of each link switch at a force threshold;
//! each adds a virtual force `F_o = α_t f_0 n_o` (49), α_t of (50) from the times the
//! bumper was pressed and released, at mid-link perpendicular to the link or at the
//! measured point, projected by `N̄ᵀ` (52).

use nalgebra::Vector3;

use super::cf::add_jt_f;
use super::{Controller, Gains, MAX_CRITICAL};
use crate::gains;
use crate::io::{Avoided, CriticalPoint, StepInput, StepOutput};
use crate::params::ContactPointModel;

/// When a bumper was last pressed and released.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct BumperTimes {
    start: Option<f64>,
    end: Option<f64>,
    active: bool,
}

impl Controller {
    /// `τ_o += Σ J_oᵀ F_o` over the pressed (or decaying) bumpers, each reported as a
    /// critical point; whether any force acts.
    pub(super) fn tf_forces(&mut self, input: &StepInput, out: &mut StepOutput, p: &Gains) -> bool {
        let model = &self.model;
        let n = model.dof();
        let mut any = false;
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
                    ContactPointModel::Measured => input.contact_points.get(link).copied().unwrap_or((a + b) * 0.5),
                };
                let f = normal * (alpha_t * p.f0);
                add_jt_f(model, &self.data, link, &point, &f, &mut self.tau_o);
                any = true;
                if out.status.critical.len() < MAX_CRITICAL {
                    out.status.critical.push(CriticalPoint {
                        link,
                        avoided: Avoided::Bumper(link, side),
                        distance_m: 0.0,
                        point_robot: point,
                        point_other: point,
                        normal,
                        other_velocity_m_s: Vector3::zeros(),
                        activation: alpha_t,
                        alpha_h: 0.0,
                        weight: 0.0,
                        virtual_force_n: f,
                    });
                }
            }
        }
        any
    }
}
