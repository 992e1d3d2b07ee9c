//! Human → robot: a person's arm angles ([`crate::angles`]) as an LWR's joint-space task
//! target, as in section 6.2 of the paper ("the posture of each arm may be described by four
//! angles … three angles in the shoulder joint and one in the elbow"), made safe for a robot.
//!
//! Robot joint `i` (1–4) follows one of the four angles:
//! `q_i = offset_i + sign_i · scale_i · angle_i`, clamped to `[min_i, max_i]`; joints 5–7 are
//! held at `hold_rad`. The goal is then followed by a limiter that bounds the target's
//! velocity and acceleration (it brakes in time, so it never overshoots), so noise, dropouts
//! and a person jumping into view never make the target jump. Skeletons whose joints are
//! below the confidence threshold are dropped and counted; the last goal is held, and once
//! the newest usable skeleton is older than `max_age_s` the target is withdrawn (the task
//! stops; avoidance goes on) until the person is seen again.

use serde::{Deserialize, Serialize};

use crate::angles::{AngleError, ArmAngles, Side, arm_angles};
use protocol::Skeleton;

/// Which of the four angles a robot joint follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Angle {
    /// Arm flexion.
    Flexion,
    /// Arm abduction.
    Abduction,
    /// External rotation.
    ExternalRotation,
    /// Elbow.
    Elbow,
}

/// One robot joint's share of the mapping.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointMap {
    /// The angle followed.
    pub angle: Angle,
    /// Robot angle at human angle 0 (rad). Default 0.
    #[serde(default)]
    pub offset_rad: f64,
    /// +1 or −1. Default +1.
    #[serde(default = "one")]
    pub sign: f64,
    /// Gain (≥ 0). Default 1.
    #[serde(default = "one")]
    pub scale: f64,
    /// Lower limit (rad). Default −2.9 (LWR joint 1 ±170°, 2 ±120°: set per joint).
    #[serde(default = "min_default")]
    pub min_rad: f64,
    /// Upper limit (rad). Default 2.9.
    #[serde(default = "max_default")]
    pub max_rad: f64,
}

fn one() -> f64 {
    1.0
}
fn min_default() -> f64 {
    -2.9
}
fn max_default() -> f64 {
    2.9
}

/// The mapping of one person's arm to one robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmMapping {
    /// The person's arm this robot follows.
    pub side: Side,
    /// Robot joints 1–4.
    pub joints: [JointMap; 4],
    /// Joints 5 and on, held (rad). Default 0.
    #[serde(default)]
    pub hold_rad: Vec<f64>,
}

/// Robustness of the mapping. Defaults: confidence 0.5, 0.5 s, 1.5 rad/s, 10 rad/s².
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImitationParams {
    /// Joints seen with less confidence are not used. Default 0.5.
    pub min_confidence: f32,
    /// Longest time the last usable skeleton is held before the target is withdrawn (s).
    /// Default 0.5.
    pub max_age_s: f64,
    /// Largest target joint velocity (rad/s). Default 1.5.
    pub max_velocity_rad_s: f64,
    /// Largest target joint acceleration (rad/s²). Default 10.
    pub max_accel_rad_s2: f64,
    /// Convergence rate of the target to the goal far from the velocity limit (1/s).
    /// Default 10.
    pub gain_1_s: f64,
}

impl Default for ImitationParams {
    fn default() -> Self {
        Self { min_confidence: 0.5, max_age_s: 0.5, max_velocity_rad_s: 1.5, max_accel_rad_s2: 10.0, gain_1_s: 10.0 }
    }
}

impl ImitationParams {
    /// Check the ranges (the message names the parameter and the value).
    pub fn validate(&self) -> Result<(), String> {
        let pos = |name: &str, x: f64| {
            if x.is_finite() && x > 0.0 { Ok(()) } else { Err(format!("{name} = {x} must be a positive number")) }
        };
        if !(0.0..=1.0).contains(&self.min_confidence) {
            return Err(format!("min_confidence = {} must be in [0, 1]", self.min_confidence));
        }
        pos("max_age_s", self.max_age_s)?;
        pos("max_velocity_rad_s", self.max_velocity_rad_s)?;
        pos("max_accel_rad_s2", self.max_accel_rad_s2)?;
        pos("gain_1_s", self.gain_1_s)
    }
}

impl ArmMapping {
    /// Check signs, scales and limits.
    pub fn validate(&self) -> Result<(), String> {
        for (i, j) in self.joints.iter().enumerate() {
            let n = i + 1;
            if j.sign != 1.0 && j.sign != -1.0 {
                return Err(format!("joint {n}: sign = {} must be 1 or -1", j.sign));
            }
            if !(j.scale.is_finite() && j.scale >= 0.0 && j.offset_rad.is_finite()) {
                return Err(format!(
                    "joint {n}: scale = {}, offset_rad = {} must be finite, scale ≥ 0",
                    j.scale, j.offset_rad
                ));
            }
            if !(j.min_rad.is_finite() && j.max_rad.is_finite() && j.min_rad < j.max_rad) {
                return Err(format!("joint {n}: limits [{}, {}] rad must be finite and ordered", j.min_rad, j.max_rad));
            }
        }
        if let Some(x) = self.hold_rad.iter().find(|x| !x.is_finite()) {
            return Err(format!("hold_rad has {x}"));
        }
        Ok(())
    }

    /// The goal joint angles (rad) for the person's `angles`, `dof` joints.
    pub fn goal(&self, angles: &ArmAngles, dof: usize) -> Vec<f64> {
        let a = angles.as_array();
        (0..dof)
            .map(|i| match self.joints.get(i) {
                Some(j) => {
                    let h = a[match j.angle {
                        Angle::Flexion => 0,
                        Angle::Abduction => 1,
                        Angle::ExternalRotation => 2,
                        Angle::Elbow => 3,
                    }];
                    (j.offset_rad + j.sign * j.scale * h).clamp(j.min_rad, j.max_rad)
                }
                None => self.hold_rad.get(i - self.joints.len()).copied().unwrap_or(0.0),
            })
            .collect()
    }
}

/// What [`Imitator::observe`] did with a skeleton.
#[derive(Debug, Clone, PartialEq)]
pub enum Observed {
    /// A new goal.
    Goal,
    /// Not usable (a joint unseen or degenerate): dropped, the last goal held.
    Dropped(AngleError),
}

/// One robot imitating one arm: goal from the newest usable skeleton, target limited.
#[derive(Debug, Clone)]
pub struct Imitator {
    mapping: ArmMapping,
    params: ImitationParams,
    angles: ArmAngles,
    goal: Option<Vec<f64>>,
    seen_s: f64,
    q: Vec<f64>,
    qd: Vec<f64>,
    t_s: Option<f64>,
    dropped: u64,
}

impl Imitator {
    /// A robot at `q0_rad` (the target starts there) following `mapping`.
    pub fn new(mapping: ArmMapping, params: ImitationParams, q0_rad: &[f64]) -> Self {
        Self {
            mapping,
            params,
            angles: ArmAngles::default(),
            goal: None,
            seen_s: f64::NEG_INFINITY,
            q: q0_rad.to_vec(),
            qd: vec![0.0; q0_rad.len()],
            t_s: None,
            dropped: 0,
        }
    }

    /// Take a skeleton seen at `t_s`.
    pub fn observe(&mut self, sk: &Skeleton, t_s: f64) -> Observed {
        match arm_angles(sk, self.mapping.side, self.params.min_confidence, &self.angles) {
            Ok(a) => {
                self.angles = a;
                self.goal = Some(self.mapping.goal(&a, self.q.len()));
                self.seen_s = t_s;
                Observed::Goal
            }
            Err(e) => {
                self.dropped += 1;
                Observed::Dropped(e)
            }
        }
    }

    /// The person's angles last measured.
    pub fn angles(&self) -> &ArmAngles {
        &self.angles
    }

    /// Skeletons dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// The target at `t_s` (positions, velocities), the limiter advanced to `t_s`; `None`
    /// before the first usable skeleton and once the newest is older than `max_age_s`.
    pub fn target(&mut self, t_s: f64) -> Option<(&[f64], &[f64])> {
        let dt = self.t_s.map_or(0.0, |t| (t_s - t).max(0.0));
        self.t_s = Some(t_s);
        let fresh = t_s - self.seen_s <= self.params.max_age_s;
        let Some(goal) = self.goal.as_ref().filter(|_| fresh) else {
            // No goal: the target comes to rest where it is.
            self.qd.iter_mut().for_each(|v| *v = 0.0);
            return None;
        };
        let p = &self.params;
        for i in 0..self.q.len() {
            let e = goal[i] - self.q[i];
            // The speed that still stops at the goal under the acceleration limit.
            let v_want = e.signum()
                * (p.gain_1_s * e.abs()).min(p.max_velocity_rad_s).min((2.0 * p.max_accel_rad_s2 * e.abs()).sqrt());
            let dv = (v_want - self.qd[i]).clamp(-p.max_accel_rad_s2 * dt, p.max_accel_rad_s2 * dt);
            self.qd[i] += dv;
            self.q[i] += self.qd[i] * dt;
        }
        Some((&self.q, &self.qd))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mapping() -> ArmMapping {
        let j = |angle| JointMap { angle, offset_rad: 0.0, sign: 1.0, scale: 1.0, min_rad: -2.0, max_rad: 2.0 };
        ArmMapping {
            side: Side::Left,
            joints: [j(Angle::Flexion), j(Angle::Abduction), j(Angle::ExternalRotation), j(Angle::Elbow)],
            hold_rad: vec![0.1, 0.2, 0.3],
        }
    }

    #[test]
    fn goal_maps_offsets_signs_scales_limits_and_holds() {
        let mut m = mapping();
        m.joints[0] = JointMap { offset_rad: 1.0, sign: -1.0, scale: 0.5, ..m.joints[0] };
        let a = ArmAngles { flexion_rad: 0.4, abduction_rad: 3.0, external_rotation_rad: -0.3, elbow_rad: 1.0 };
        let g = m.goal(&a, 7);
        assert_eq!(g, vec![0.8, 2.0, -0.3, 1.0, 0.1, 0.2, 0.3]);
        assert!(m.validate().is_ok());
        m.joints[1].sign = 0.5;
        assert!(m.validate().unwrap_err().contains("joint 2: sign = 0.5"));
    }

    #[test]
    fn the_limiter_bounds_velocity_and_acceleration_and_stops_at_the_goal() {
        let p = ImitationParams::default();
        let mut im = Imitator::new(mapping(), p, &[0.0; 7]);
        im.goal = Some(vec![1.0; 7]);
        im.seen_s = f64::INFINITY; // always fresh
        let dt = 0.002;
        let (mut prev_q, mut prev_v) = (0.0, 0.0);
        let mut max_q: f64 = 0.0;
        for k in 0..2000 {
            let (q, qd) = im.target(k as f64 * dt).map(|(q, v)| (q[0], v[0])).unwrap_or_default();
            assert!(qd.abs() <= p.max_velocity_rad_s + 1e-12, "velocity {qd}");
            assert!((qd - prev_v).abs() <= p.max_accel_rad_s2 * dt + 1e-12, "acceleration at {k}");
            assert!(((q - prev_q) / dt).abs() <= p.max_velocity_rad_s + 1e-9);
            max_q = max_q.max(q);
            (prev_q, prev_v) = (q, qd);
        }
        assert!((prev_q - 1.0).abs() < 1e-3, "reaches the goal: {prev_q}");
        assert!(max_q < 1.0 + 1e-3, "no overshoot: {max_q}");
    }

    #[test]
    fn stale_skeletons_withdraw_the_target() {
        let mut im = Imitator::new(mapping(), ImitationParams::default(), &[0.0; 7]);
        assert!(im.target(0.0).is_none(), "nothing seen yet");
        im.goal = Some(vec![0.5; 7]);
        im.seen_s = 1.0;
        assert!(im.target(1.2).is_some());
        assert!(im.target(1.49).is_some());
        assert!(im.target(1.51).is_none(), "older than max_age_s");
    }
}
