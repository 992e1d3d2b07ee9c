//! Task paths: the straight line with a trapezoidal velocity profile (sections 4–5), the
//! circle (section 6.3), the experimental path `x_d` of section 6.1, and joint-space
//! references for the LWR cell (section 6.2).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use sim::model::MAX_DOF;

/// A task path, as written in a scenario file (`[arms.task]`, `kind = …`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum TaskPath {
    /// Straight line `from → to`, trapezoidal velocity profile, starting at `start_s`.
    Line {
        /// Start point (m).
        from_m: [f64; 3],
        /// End point (m).
        to_m: [f64; 3],
        /// Acceleration (m/s²).
        accel_m_s2: f64,
        /// Cruise velocity (m/s).
        max_velocity_m_s: f64,
        /// When the motion starts (s).
        #[serde(default)]
        start_s: f64,
    },
    /// Circle in the x–y plane at height `center_m[2]`, counter-clockwise from `phase_rad`.
    Circle {
        /// Centre (m).
        center_m: [f64; 3],
        /// Radius (m).
        radius_m: f64,
        /// Period (s).
        period_s: f64,
        /// Start angle (rad).
        #[serde(default)]
        phase_rad: f64,
    },
    /// The path of section 6.1: `x_d = [0.4 − 0.2 sin(2πt/8), −0.1 + 0.1 sin(2πt/4)]`.
    PaperPath,
    /// Joint-space reference `q(t) = center + amplitude · sin(2πt/T)` (rad).
    JointOscillate {
        /// Centre (rad), one per joint.
        center_rad: Vec<f64>,
        /// Amplitude (rad), one per joint.
        amplitude_rad: Vec<f64>,
        /// Period (s).
        period_s: f64,
    },
    /// Imitate a person's arm (section 6.2): the arm's joint-space target comes from the
    /// skeletons perception sees (the scenario's `[human]` capture, or a live source), mapped
    /// by `human::imitation`. It has no reference of its own: [`TaskPath::sample`] is `None`.
    Imitate {
        /// The person's arm this robot follows (`left` / `right`).
        side: human::Side,
        /// Robot joints 1–4: `{ angle = "flexion" | "abduction" | "external-rotation" |
        /// "elbow", offset_rad, sign, scale, min_rad, max_rad }`.
        joints: [human::imitation::JointMap; 4],
        /// Joints 5 and on, held (rad). Default 0.
        #[serde(default)]
        hold_rad: Vec<f64>,
    },
    /// No task.
    None,
}

/// A sampled reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reference {
    /// Position, velocity, acceleration (m, m/s, m/s²).
    Cartesian(Vector3<f64>, Vector3<f64>, Vector3<f64>),
    /// Joint positions and velocities, and how many joints are used.
    Joint([f64; MAX_DOF], [f64; MAX_DOF], usize),
    /// No task.
    None,
}

/// Arc length, speed and acceleration of a trapezoidal (or triangular) profile.
pub fn trapezoid(t: f64, length: f64, accel: f64, vmax: f64) -> (f64, f64, f64) {
    if t <= 0.0 || length <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    let t_acc = vmax / accel;
    let (t_a, v_peak) = if accel * t_acc * t_acc > length {
        // Triangular: never reaches vmax.
        let ta = (length / accel).sqrt();
        (ta, accel * ta)
    } else {
        (t_acc, vmax)
    };
    let d_a = 0.5 * accel * t_a * t_a;
    let t_c = (length - 2.0 * d_a) / v_peak;
    let total = 2.0 * t_a + t_c;
    if t < t_a {
        (0.5 * accel * t * t, accel * t, accel)
    } else if t < t_a + t_c {
        (d_a + v_peak * (t - t_a), v_peak, 0.0)
    } else if t < total {
        let r = total - t;
        (length - 0.5 * accel * r * r, accel * r, -accel)
    } else {
        (length, 0.0, 0.0)
    }
}

impl TaskPath {
    /// The reference at time `t_s`.
    pub fn sample(&self, t_s: f64) -> Reference {
        use std::f64::consts::TAU;
        match self {
            TaskPath::Line { from_m, to_m, accel_m_s2, max_velocity_m_s, start_s } => {
                let (a, b) = (Vector3::from(*from_m), Vector3::from(*to_m));
                let len = (b - a).norm();
                let dir = if len > 0.0 { (b - a) / len } else { Vector3::zeros() };
                let (s, v, acc) = trapezoid(t_s - start_s, len, *accel_m_s2, *max_velocity_m_s);
                Reference::Cartesian(a + dir * s, dir * v, dir * acc)
            }
            TaskPath::Circle { center_m, radius_m, period_s, phase_rad } => {
                let w = TAU / period_s;
                let th = w * t_s + phase_rad;
                let (s, c) = th.sin_cos();
                let r = *radius_m;
                Reference::Cartesian(
                    Vector3::new(center_m[0] + r * c, center_m[1] + r * s, center_m[2]),
                    Vector3::new(-r * w * s, r * w * c, 0.0),
                    Vector3::new(-r * w * w * c, -r * w * w * s, 0.0),
                )
            }
            TaskPath::PaperPath => {
                let (w1, w2) = (TAU / 8.0, TAU / 4.0);
                Reference::Cartesian(
                    Vector3::new(0.4 - 0.2 * (w1 * t_s).sin(), -0.1 + 0.1 * (w2 * t_s).sin(), 0.0),
                    Vector3::new(-0.2 * w1 * (w1 * t_s).cos(), 0.1 * w2 * (w2 * t_s).cos(), 0.0),
                    Vector3::new(0.2 * w1 * w1 * (w1 * t_s).sin(), -0.1 * w2 * w2 * (w2 * t_s).sin(), 0.0),
                )
            }
            TaskPath::JointOscillate { center_rad, amplitude_rad, period_s } => {
                let w = TAU / period_s;
                let mut q = [0.0; MAX_DOF];
                let mut qd = [0.0; MAX_DOF];
                for (i, (c, a)) in center_rad.iter().zip(amplitude_rad).enumerate().take(MAX_DOF) {
                    q[i] = c + a * (w * t_s).sin();
                    qd[i] = a * w * (w * t_s).cos();
                }
                Reference::Joint(q, qd, center_rad.len().min(MAX_DOF))
            }
            TaskPath::Imitate { .. } | TaskPath::None => Reference::None,
        }
    }

    /// The imitation mapping of an [`TaskPath::Imitate`] task.
    pub fn imitation(&self) -> Option<human::ArmMapping> {
        match self {
            TaskPath::Imitate { side, joints, hold_rad } => {
                Some(human::ArmMapping { side: *side, joints: *joints, hold_rad: hold_rad.clone() })
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trapezoid_reaches_the_end_with_zero_speed() {
        let (len, a, v) = (0.5, 4.0, 0.4);
        let total = 2.0 * v / a + (len - v * v / a) / v;
        let (s, sd, _) = trapezoid(total + 1e-9, len, a, v);
        assert!((s - len).abs() < 1e-9 && sd == 0.0);
        let (_, sd, _) = trapezoid(0.5 * total, len, a, v);
        assert!((sd - v).abs() < 1e-12);
        // Speed is the derivative of arc length.
        let h = 1e-6;
        for t in [0.05, 0.3, total - 0.05] {
            let fd = (trapezoid(t + h, len, a, v).0 - trapezoid(t - h, len, a, v).0) / (2.0 * h);
            assert!((fd - trapezoid(t, len, a, v).1).abs() < 1e-6);
        }
        // Triangular profile for a short line.
        let (s, _, _) = trapezoid(10.0, 0.01, 4.0, 0.4);
        assert!((s - 0.01).abs() < 1e-12);
    }

    #[test]
    fn paper_path_derivatives() {
        let p = TaskPath::PaperPath;
        let h = 1e-6;
        for t in [0.0, 1.3, 5.0] {
            let (Reference::Cartesian(a, _, _), Reference::Cartesian(b, _, _), Reference::Cartesian(_, v, _)) =
                (p.sample(t - h), p.sample(t + h), p.sample(t))
            else {
                panic!()
            };
            assert!(((b - a) / (2.0 * h) - v).norm() < 1e-8);
        }
    }
}
