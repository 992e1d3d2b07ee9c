//! The QP baseline against what its formulation promises: the task term of the paper's
//! velocity level when nothing is near, the velocity damper at every critical point (checked
//! with the point Jacobians, not the controller's reduced ones), and the joint bounds.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use avoidance::{Controller, ControllerParams, Method, StepInput, StepOutput, TaskTarget};
use nalgebra::{DVector, Matrix6xX, Vector3};
use sim::distance::{Obstacle, ObstacleSet, Shape};
use sim::model::MAX_DOF;
use sim::{ArmData, ArmModel, Pose};

const Q: [f64; 4] = [0.3, 0.5, 0.6, 0.4];

fn arm_at(q: &[f64]) -> (ArmModel, ArmData) {
    let arm = sim::robots::lab_arm();
    let mut d = ArmData::new(&arm);
    arm.forward_kinematics(&mut d, q);
    (arm, d)
}

fn run(arm: &ArmModel, q: &[f64], set: &ObstacleSet, params: ControllerParams, target: TaskTarget) -> StepOutput {
    let mut c = Controller::new(arm.clone(), params).unwrap();
    let input = StepInput {
        t_s: 0.0,
        q,
        qd: &[0.0; 4],
        obstacles: set,
        other_arms: &[],
        bumpers: &[],
        contact_points: &[],
        target,
    };
    let mut out = StepOutput::with_capacity(64);
    c.step(&input, &mut out).unwrap();
    assert_eq!(c.qp_failures(), 0, "the QP solved");
    out
}

fn cartesian(d: &ArmData, v: Vector3<f64>) -> TaskTarget {
    TaskTarget::Cartesian { x_m: d.ee_pose.p, xd_m_s: v, xdd_m_s2: Vector3::zeros() }
}

fn qp_params() -> ControllerParams {
    ControllerParams { method: Method::Qp, d_m_m: 0.2, d_i_m: 0.3, d_b_m: 0.005, ..ControllerParams::default() }
}

#[test]
fn with_nothing_near_the_qp_is_the_task_term_of_the_velocity_level() {
    let (arm, d) = arm_at(&Q);
    let none = ObstacleSet::new(&[]).unwrap();
    let v = Vector3::new(0.05, -0.08, 0.0);
    let qp = run(&arm, &Q, &none, qp_params(), cartesian(&d, v));
    let ex = run(&arm, &Q, &none, ControllerParams { method: Method::Ex, ..qp_params() }, cartesian(&d, v));
    for i in 0..4 {
        assert!(
            (qp.command[i] - ex.command[i]).abs() < 1e-6,
            "joint {i}: QP {} vs J#ẋ_c {}",
            qp.command[i],
            ex.command[i]
        );
    }
    assert!(ex.command[..4].iter().any(|x| x.abs() > 0.05), "the task moves the arm: {:?}", &ex.command[..4]);
}

#[test]
fn the_velocity_damper_holds_at_every_critical_point_and_binds_when_the_task_pushes_in() {
    let (arm, d) = arm_at(&Q);
    // A sphere 6 cm beside the middle of link 2, on the side the end effector is sent to.
    let mid = (d.link_pose[1].p + d.link_pose[2].p) * 0.5;
    let dir = d.link_pose[2].p - d.link_pose[1].p;
    let perp = Vector3::new(-dir.y, dir.x, 0.0).normalize();
    let o = mid + perp * 0.08;
    let set = ObstacleSet::new(&[Obstacle {
        id: 0,
        shape: Shape::Sphere { radius_m: 0.02 },
        pose: Pose::translation(o.x, o.y, 0.0),
    }])
    .unwrap();
    let v = perp * 0.4;
    let p = qp_params();
    let out = run(&arm, &Q, &set, p.clone(), cartesian(&d, v));
    let free = run(&arm, &Q, &ObstacleSet::new(&[]).unwrap(), p.clone(), cartesian(&d, v));
    assert!(!out.status.critical.is_empty());
    let mut j = Matrix6xX::zeros(4);
    let (mut binding, mut violated_by_the_task) = (0, 0);
    for c in &out.status.critical {
        arm.point_jacobian(&d, c.link, &c.point_robot, &mut j);
        let rate = |cmd: &[f64]| (j.fixed_rows::<3>(0) * DVector::from_column_slice(&cmd[..4])).dot(&c.normal);
        let d_s = p.d_b_m + p.damper_margin_m;
        let bound = -p.damper_m_s * (c.distance_m - d_s) / (p.d_i_m - d_s);
        let d_dot = rate(&out.command);
        assert!(d_dot >= bound - 1e-6, "link {}: ḋ = {d_dot} m/s below the damper's {bound}", c.link);
        if d_dot - bound < 1e-4 {
            binding += 1;
        }
        if rate(&free.command) < bound - 1e-3 {
            violated_by_the_task += 1;
        }
    }
    assert!(violated_by_the_task > 0, "the task alone would close faster than the damper allows");
    assert!(binding > 0, "a damper binds: {:?}", out.status.critical);
    // And the task is followed as far as the damper lets it: the end effector still moves.
    arm.ee_jacobian(&d, &mut j);
    let ee = j.fixed_rows::<3>(0) * DVector::from_column_slice(&out.command[..4]);
    assert!(ee.dot(&perp) > 0.0, "the end effector still goes its way: {ee:?}");
}

#[test]
fn the_joint_bounds_stop_a_joint_before_its_limit() {
    let arm = sim::robots::lab_arm();
    let lim = arm.joints[0].limits;
    let mut q = Q;
    q[0] = lim.q_max_rad - 0.05;
    let (arm, _) = arm_at(&q);
    let mut q_ref = [0.0; MAX_DOF];
    let mut qd_ref = [0.0; MAX_DOF];
    q_ref[..4].copy_from_slice(&q);
    // Joint 0 asked to run into its limit, joint 1 far beyond its velocity limit.
    qd_ref[0] = 3.0;
    qd_ref[1] = -50.0;
    let none = ObstacleSet::new(&[]).unwrap();
    let out = run(&arm, &q, &none, qp_params(), TaskTarget::Joint { q_rad: q_ref, qd_rad_s: qd_ref });
    let ub0 = 10.0 * (lim.q_max_rad - 0.02 - q[0]);
    assert!(out.command[0] <= ub0 + 1e-6 && out.command[0] > 0.9 * ub0, "joint 0: {} vs {ub0}", out.command[0]);
    let v1 = arm.joints[1].limits.qd_max_rad_s;
    assert!((out.command[1] + v1).abs() < 1e-5, "joint 1 at its velocity limit: {} vs -{v1}", out.command[1]);
}
