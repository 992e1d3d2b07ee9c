//! Distance rates relative to the obstacle's velocity (`CriticalPoint::other_velocity_m_s`,
//! set from `ObstacleSet::set_velocity`): the QP's velocity damper and the abort's stopping
//! horizon hold for `ḋ = n_oᵀ (J_o q̇ − v)`, checked with the point Jacobians, not the
//! controller's buffers. Each fails with the obstacles taken as static (checked by zeroing
//! the velocity in `collect_critical`).

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use avoidance::{Controller, ControllerParams, Method, StepInput, StepOutput, TaskTarget};
use nalgebra::{DVector, Matrix6xX, Vector3};
use sim::distance::{Obstacle, ObstacleSet, Shape};
use sim::{ArmData, ArmModel, Pose};

const Q: [f64; 4] = [0.3, 0.5, 0.6, 0.4];

fn arm_at(q: &[f64]) -> (ArmModel, ArmData) {
    let arm = sim::robots::lab_arm();
    let mut d = ArmData::new(&arm);
    arm.forward_kinematics(&mut d, q);
    (arm, d)
}

/// A 2 cm sphere `gap_m` beside the middle of link 2 (surface to surface), moving towards it
/// at `approach_m_s`; and the unit vector from the link to the sphere.
fn sphere_beside_link_2(arm: &ArmModel, d: &ArmData, gap_m: f64, approach_m_s: f64) -> (ObstacleSet, Vector3<f64>) {
    let (a, b) = (d.link_pose[1].p, d.link_pose[2].p);
    let dir = b - a;
    let perp = Vector3::new(-dir.y, dir.x, 0.0).normalize();
    let radius = arm.links[1].colliders[0].radius_m;
    let o = (a + b) * 0.5 + perp * (radius + 0.02 + gap_m);
    let mut set = ObstacleSet::new(&[Obstacle {
        id: 0,
        shape: Shape::Sphere { radius_m: 0.02 },
        pose: Pose::translation(o.x, o.y, 0.0),
    }])
    .unwrap();
    set.set_velocity(0, &(-perp * approach_m_s)).unwrap();
    (set, perp)
}

fn step(c: &mut Controller, q: &[f64], set: &ObstacleSet, d: &ArmData) -> StepOutput {
    let input = StepInput {
        t_s: 0.0,
        q,
        qd: &[0.0; 4],
        obstacles: set,
        other_arms: &[],
        bumpers: &[],
        contact_points: &[],
        // Hold the end effector where it is.
        target: TaskTarget::Cartesian { x_m: d.ee_pose.p, xd_m_s: Vector3::zeros(), xdd_m_s2: Vector3::zeros() },
    };
    let mut out = StepOutput::with_capacity(64);
    c.step(&input, &mut out).unwrap();
    out
}

/// `n_oᵀ J_o q̇` of a critical point for the command `cmd` (the link's own rate).
fn link_rate(arm: &ArmModel, d: &ArmData, c: &avoidance::CriticalPoint, cmd: &[f64]) -> f64 {
    let mut j = Matrix6xX::zeros(4);
    arm.point_jacobian(d, c.link, &c.point_robot, &mut j);
    (j.fixed_rows::<3>(0) * DVector::from_column_slice(&cmd[..4])).dot(&c.normal)
}

#[test]
fn the_qp_damper_holds_relative_to_an_approaching_obstacle() {
    let (arm, d) = arm_at(&Q);
    let approach = 0.2;
    let (set, _) = sphere_beside_link_2(&arm, &d, 0.04, approach);
    let p =
        ControllerParams { method: Method::Qp, d_m_m: 0.2, d_i_m: 0.3, d_b_m: 0.005, ..ControllerParams::default() };
    let mut c = Controller::new(arm.clone(), p.clone()).unwrap();
    let out = step(&mut c, &Q, &set, &d);
    assert_eq!(c.qp_failures(), 0);
    assert!(!out.status.aborted);
    let d_s = p.d_b_m + p.damper_margin_m;
    let mut retreats = 0;
    for cp in &out.status.critical {
        assert!((cp.other_velocity_m_s.norm() - approach).abs() < 1e-12, "the point carries the obstacle's velocity");
        let own = link_rate(&arm, &d, cp, &out.command);
        let rel = own - cp.normal.dot(&cp.other_velocity_m_s);
        let bound = -p.damper_m_s * (cp.distance_m - d_s) / (p.d_i_m - d_s);
        assert!(rel >= bound - 1e-6, "link {}: ḋ = {rel} m/s below the damper's {bound}", cp.link);
        if own > 0.05 {
            retreats += 1;
        }
    }
    assert!(retreats > 0, "the link moves away from the obstacle: {:?}", out.status.critical);
    // At the nearest point, holding still meets the static damper (its bound < 0) but not the
    // relative one: without the obstacle's velocity the arm would have stood.
    let nearest = out.status.critical.iter().min_by(|a, b| a.distance_m.total_cmp(&b.distance_m)).unwrap();
    let bound = -p.damper_m_s * (nearest.distance_m - d_s) / (p.d_i_m - d_s);
    assert!(bound < 0.0 && -nearest.other_approach_m_s() < bound, "{bound} vs {}", nearest.other_approach_m_s());
}

#[test]
fn the_abort_horizon_counts_the_obstacles_approach() {
    let (arm, d) = arm_at(&Q);
    let p =
        ControllerParams { method: Method::Ex, d_m_m: 0.2, d_i_m: 0.3, d_b_m: 0.005, ..ControllerParams::default() };
    let horizon = p.abort_horizon();
    // 3 mm outside d_b; at 0.25 m/s the obstacle covers 5 mm within the 20 ms horizon.
    let gap = p.d_b_m + 0.003;
    for (approach, aborts) in [(0.0, false), (0.25, true), (-0.25, false)] {
        assert!(approach * horizon < 0.003 || aborts);
        let (set, _) = sphere_beside_link_2(&arm, &d, gap, approach);
        let mut c = Controller::new(arm.clone(), p.clone()).unwrap();
        let out = step(&mut c, &Q, &set, &d);
        assert!((out.status.min_distance_m - gap).abs() < 1e-9, "{}", out.status.min_distance_m);
        assert_eq!(out.status.aborted, aborts, "approach {approach} m/s");
    }
}
