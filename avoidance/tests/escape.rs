//! The escape after an abort against what it promises (`controller/escape.rs`): no critical
//! point's distance shrinks faster than the damper with the nearest distance as its floor
//! allows (so the nearest does not close at all), the nearest retreats, and the velocity
//! servo following the command stays within the joint torque limits — checked with the
//! point Jacobians and the model's own dynamics, not the controller's buffers.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use avoidance::{Controller, ControllerParams, Method, StepInput, StepOutput, TaskTarget};
use nalgebra::{DVector, Matrix6xX, Vector3};
use sim::distance::{Obstacle, ObstacleSet, Shape};
use sim::dynamics::Gravity;
use sim::{ArmData, ArmModel, Pose};

const Q: [f64; 4] = [0.3, 0.5, 0.6, 0.4];

fn params(method: Method) -> ControllerParams {
    ControllerParams { method, d_m_m: 0.2, d_i_m: 0.3, d_b_m: 0.005, ..ControllerParams::default() }
}

/// Two spheres beside link 0, which only its joint moves: one 4 mm off on one side (inside
/// d_b: the first step aborts), one 3 cm off on the other, where retreating from the first
/// takes it. The least-squares retreat, dominated by the nearest point's α_v (thousands at a
/// few millimetres), would swing the link into the second at the velocity limit.
fn scene(arm: &ArmModel, d: &ArmData) -> ObstacleSet {
    let side = |link: usize, gap_m: f64, sign: f64, id: u32| {
        let (a, b) = (d.link_pose[link].p, d.link_pose[link + 1].p);
        let dir = b - a;
        let perp = Vector3::new(-dir.y, dir.x, 0.0).normalize() * sign;
        let r = 0.02;
        let radius = arm.links[link].colliders[0].radius_m;
        let o = (a + b) * 0.5 + perp * (radius + r + gap_m);
        Obstacle { id, shape: Shape::Sphere { radius_m: r }, pose: Pose::translation(o.x, o.y, 0.0) }
    };
    ObstacleSet::new(&[side(0, 0.004, 1.0, 0), side(0, 0.03, -1.0, 1)]).unwrap()
}

fn step(c: &mut Controller, q: &[f64], qd: &[f64], set: &ObstacleSet, d: &ArmData) -> StepOutput {
    let input = StepInput {
        t_s: 0.0,
        q,
        qd,
        obstacles: set,
        other_arms: &[],
        bumpers: &[],
        contact_points: &[],
        target: TaskTarget::Cartesian {
            x_m: d.ee_pose.p,
            xd_m_s: Vector3::new(0.3, 0.0, 0.0),
            xdd_m_s2: Vector3::zeros(),
        },
    };
    let mut out = StepOutput::with_capacity(64);
    c.step(&input, &mut out).unwrap();
    out
}

#[test]
fn the_escape_closes_on_no_critical_point_and_the_nearest_retreats() {
    let arm = sim::robots::lab_arm();
    let mut d = ArmData::new(&arm);
    arm.forward_kinematics(&mut d, &Q);
    let set = scene(&arm, &d);
    for method in [Method::Ex, Method::Ap, Method::Pt, Method::Qp] {
        let p = params(method);
        let mut c = Controller::new(arm.clone(), p.clone()).unwrap();
        let out = step(&mut c, &Q, &[0.0; 4], &set, &d);
        assert!(out.status.aborted, "{method:?}: the first step aborts ({} m)", out.status.min_distance_m);
        assert_eq!(c.qp_failures(), 0, "{method:?}: the escape's QP solved");
        let d_min = out.status.min_distance_m;
        let mut j = Matrix6xX::zeros(4);
        let mut nearest_rate = f64::NAN;
        let mut far_links = 0;
        for cp in &out.status.critical {
            arm.point_jacobian(&d, cp.link, &cp.point_robot, &mut j);
            let rate = (j.fixed_rows::<3>(0) * DVector::from_column_slice(&out.command[..4])).dot(&cp.normal);
            let bound = -p.damper_m_s * (cp.distance_m - d_min) / (p.d_i_m - d_min);
            assert!(rate >= bound - 1e-5, "{method:?} link {}: ḋ = {rate} m/s below {bound}", cp.link);
            if cp.distance_m == d_min {
                nearest_rate = rate;
            } else if cp.distance_m < 0.05 {
                far_links += 1;
            }
        }
        assert!(far_links > 0, "{method:?}: the second sphere is a critical point: {:?}", out.status.critical);
        assert!(nearest_rate > 0.01, "{method:?}: the nearest point retreats: {nearest_rate} m/s");
    }
}

#[test]
fn the_escape_of_a_fast_arm_stays_within_the_torque_limits_of_its_servo() {
    // The lab arm moving at 0.3 rad/s a joint: braking at 200 1/s is within its torque
    // limits, turning round to the escape at its velocity limits is not.
    let arm = sim::robots::lab_arm();
    let mut d = ArmData::new(&arm);
    arm.forward_kinematics(&mut d, &Q);
    let set = scene(&arm, &d);
    let qd = [0.3, -0.3, 0.3, -0.3];
    let p = params(Method::Ex);
    let mut c = Controller::new(arm.clone(), p.clone()).unwrap();
    let out = step(&mut c, &Q, &qd, &set, &d);
    assert!(out.status.aborted);
    // τ = M K (q̇_cmd − q̇) + h, as the simulator's velocity loop computes it.
    arm.forward_velocity(&mut d, &qd);
    arm.update_inertias(&mut d);
    arm.crba(&mut d);
    arm.rnea(&mut d, &qd, &[0.0; 4], Gravity::On, None);
    let k = p.escape_gain_1_s;
    let tau = |cmd: &[f64]| -> Vec<f64> {
        (0..4)
            .map(|i| d.tau[i] + (0..4).map(|jj| d.mass_matrix[(i, jj)] * k * (cmd[jj] - qd[jj])).sum::<f64>())
            .collect()
    };
    let lim: Vec<f64> = arm.joints.iter().map(|j| j.limits.tau_max_nm).collect();
    let brake = tau(&[0.0; 4]);
    let escape = tau(&out.command[..4]);
    let within = |t: &[f64]| t.iter().zip(&lim).all(|(t, l)| t.abs() <= l + 1e-9);
    assert!(within(&brake), "braking {brake:?} is within {lim:?} (the case the scaling is for)");
    assert!(within(&escape), "the escape's servo torques {escape:?} exceed {lim:?}");
    // As far as the limits allow: a joint at its margin (95 %), and the command not the brake.
    let use_max = escape.iter().zip(&lim).map(|(t, l)| t.abs() / l).fold(0.0, f64::max);
    assert!((use_max - 0.95).abs() < 1e-6, "the scaling binds at 95 % of a limit: {use_max}");
    assert!(out.command[..4].iter().any(|v| v.abs() > 0.01), "{:?}", &out.command[..4]);
    // The same direction at the velocity limits (the escape before the scaling) would not be.
    let m = out.command[..4].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let full: Vec<f64> = out.command[..4].iter().map(|v| v / m * arm.joints[0].limits.qd_max_rad_s).collect();
    assert!(!within(&tau(&full)), "the unscaled escape would saturate (else the test tests nothing)");
}
