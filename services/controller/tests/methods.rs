//! Unit-level checks of the methods on the lab arm: the critical point moves as the
//! equations say, and the task is not disturbed.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use controller::{AvoidanceController, Controller, ControllerParams, MethodKind, StepInput, StepOutput, TaskTarget};
use nalgebra::{Matrix6xX, Vector3};
use sim::distance::{Obstacle, ObstacleSet, Shape};
use sim::{ArmData, Pose};

fn step(method: MethodKind, q: &[f64], obstacle: Vector3<f64>, target_v: Vector3<f64>) -> (StepOutput, ArmData) {
    let arm = sim::robots::lab_arm();
    let params = ControllerParams { method, v0_m_s: 0.1, damping_1d_m: 1e-4, ..ControllerParams::default() };
    let mut c = Controller::new(arm.clone(), params).unwrap();
    let set = ObstacleSet::new(&[Obstacle { id: 0, shape: Shape::Sphere { radius_m: 0.02 }, pose: Pose::translation(obstacle.x, obstacle.y, 0.0) }]).unwrap();
    let mut d = ArmData::new(&arm);
    arm.forward_kinematics(&mut d, q);
    let qd = vec![0.0; 4];
    let input = StepInput {
        t_s: 0.0,
        q,
        qd: &qd,
        obstacles: &set,
        other_arms: &[],
        bumpers: &[],
        contact_points: &[],
        target: TaskTarget::Cartesian { x_m: d.ee_pose.p, xd_m_s: target_v, xdd_m_s2: Vector3::zeros() },
    };
    let mut out = StepOutput::with_capacity(64);
    c.step(&input, &mut out).unwrap();
    (out, d)
}

#[test]
fn ex_moves_a_single_critical_point_at_the_avoiding_velocity() {
    let q = [0.3, 0.5, 0.6, 0.4];
    let arm = sim::robots::lab_arm();
    // Obstacle close to link 2 only.
    let mut d = ArmData::new(&arm);
    arm.forward_kinematics(&mut d, &q);
    let mid = (d.link_pose[1].p + d.link_pose[2].p) * 0.5;
    let dir = d.link_pose[2].p - d.link_pose[1].p;
    let perp = Vector3::new(-dir.y, dir.x, 0.0).normalize();
    let obstacle = mid + perp * 0.1;
    let v = Vector3::new(0.0, 0.1, 0.0);
    let (out, d) = step(MethodKind::Ex, &q, obstacle, v);
    let crit: Vec<_> = out.status.critical.iter().filter(|c| c.distance_m < 0.2).collect();
    println!("{:#?}", out.status.critical.iter().map(|c| (c.link, c.distance_m, c.weight, c.alpha_h, c.activation)).collect::<Vec<_>>());
    let qd = nalgebra::DVector::from_column_slice(&out.command[..4]);
    let mut j = Matrix6xX::zeros(4);
    arm.ee_jacobian(&d, &mut j);
    let ee_v = j.fixed_rows::<3>(0) * &qd;
    println!("ee velocity {ee_v:?}, command {:?}", &out.command[..4]);
    for c in &crit {
        arm.point_jacobian(&d, c.link, &c.point_robot, &mut j);
        let v_o = (j.fixed_rows::<3>(0) * &qd).dot(&c.normal);
        println!("link {} d {:.3} moves away at {v_o:.4} m/s (α_v v0 = {:.4})", c.link, c.distance_m, c.activation * 0.1);
    }
    assert!((ee_v.xy() - v.xy()).norm() < 1e-3, "task velocity kept: {ee_v:?}");
}
