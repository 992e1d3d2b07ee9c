//! `cargo bench -p controller`: one control step of every method, for the planar arm with
//! 3 obstacles and for the dual LWR (both arms) with 10 obstacles plus self-collision.
//! Targets: under 5 µs (planar) and 20 µs (dual LWR); the paper computed a step in 0.5 ms.
//! Also the escape after an abort (no target: a QP per step).

#![allow(clippy::expect_used)] // benchmark set-up on known-good inputs

use std::hint::black_box;

use avoidance::{Controller, ControllerParams, Method, StepInput, StepOutput, TaskTarget};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use sim::distance::{ArmGeometry, Obstacle, ObstacleSet, Shape};
use sim::{ArmData, ArmModel, Pose};

/// The lab arm with the three obstacles of the Fig. 15 scenario, all within d_i of it:
/// (arm, obstacles, q, q̇, kinematics at q).
fn fig15_scene() -> (ArmModel, ObstacleSet, [f64; 4], [f64; 4], ArmData) {
    let arm = sim::robots::lab_arm();
    let set = ObstacleSet::new(&[
        Obstacle { id: 0, shape: Shape::Sphere { radius_m: 0.02 }, pose: Pose::translation(0.25, -0.36, 0.0) },
        Obstacle { id: 1, shape: Shape::Sphere { radius_m: 0.02 }, pose: Pose::translation(0.05, -0.22, 0.0) },
        Obstacle { id: 2, shape: Shape::Sphere { radius_m: 0.02 }, pose: Pose::translation(0.45, -0.3, 0.0) },
    ])
    .expect("valid");
    let q = [-0.9, 1.0, 0.9, 0.6];
    let qd = [0.1, -0.2, 0.3, 0.1];
    let mut d = ArmData::new(&arm);
    arm.forward_kinematics(&mut d, &q);
    (arm, set, q, qd, d)
}

fn planar(c: &mut Criterion) {
    let (arm, set, q, qd, d) = fig15_scene();
    let bumpers = vec![[true, false], [false, false], [false, true], [false, false]];
    let points = vec![Vector3::zeros(); 4];
    let mut g = c.benchmark_group("planar_3_obstacles");
    for method in Method::ALL {
        let mut ctrl = Controller::new(
            arm.clone(),
            ControllerParams { method, d_m_m: 0.15, d_i_m: 0.25, d_b_m: 0.002, ..ControllerParams::default() },
        )
        .expect("params");
        let mut out = StepOutput::with_capacity(avoidance::MAX_CRITICAL);
        let input = StepInput {
            t_s: 1.0,
            q: &q,
            qd: &qd,
            obstacles: &set,
            other_arms: &[],
            bumpers: &bumpers,
            contact_points: &points,
            target: TaskTarget::Cartesian {
                x_m: d.ee_pose.p,
                xd_m_s: Vector3::new(0.0, 0.1, 0.0),
                xdd_m_s2: Vector3::zeros(),
            },
        };
        ctrl.step(&input, &mut out).expect("step");
        assert!(!out.status.aborted, "{method:?}: the set-up aborts the task (the bench measures tracking steps)");
        g.bench_function(method.label(), |b| b.iter(|| ctrl.step(black_box(&input), &mut out).expect("step")));
    }
    g.finish();
}

fn dual(c: &mut Criterion) {
    let cell = sim::robots::dual_lwr(&sim::robots::DualLwrBases::default());
    let list: Vec<Obstacle> = (0..10u32)
        .map(|k| {
            let a = k as f64 * 2.39996;
            Obstacle {
                id: k,
                shape: Shape::Sphere { radius_m: 0.05 },
                pose: Pose::translation(0.5 + 0.2 * a.cos(), 0.3 * a.sin(), 0.3 + 0.08 * k as f64),
            }
        })
        .collect();
    let set = ObstacleSet::new(&list).expect("valid");
    let qs = [[1.57, 0.5, 0.0, 0.6, 0.0, 0.3, 0.0], [1.57, -0.5, 0.0, -0.6, 0.0, -0.3, 0.0]];
    let qd = [0.1; 7];
    let mut geoms = Vec::new();
    for (arm, q) in cell.arms.iter().zip(&qs) {
        let mut d = ArmData::new(arm);
        arm.forward_kinematics(&mut d, q);
        let mut g = ArmGeometry::new(arm);
        g.update(&d);
        geoms.push((g, d.ee_pose.p));
    }
    let mut g = c.benchmark_group("dual_lwr_10_obstacles_self_collision");
    for method in Method::ALL {
        let mut ctrls: Vec<Controller> = cell
            .arms
            .iter()
            .map(|a| {
                Controller::new(
                    a.clone(),
                    ControllerParams { method, d_m_m: 0.15, d_i_m: 0.3, d_b_m: 0.002, ..ControllerParams::default() },
                )
                .expect("params")
            })
            .collect();
        let mut outs =
            [StepOutput::with_capacity(avoidance::MAX_CRITICAL), StepOutput::with_capacity(avoidance::MAX_CRITICAL)];
        let others: [[ArmGeometry; 1]; 2] = [[geoms[1].0.clone()], [geoms[0].0.clone()]];
        let mut both = || {
            for a in 0..2 {
                let input = StepInput {
                    t_s: 1.0,
                    q: &qs[a],
                    qd: &qd,
                    obstacles: &set,
                    other_arms: &others[a],
                    bumpers: &[],
                    contact_points: &[],
                    target: TaskTarget::Cartesian {
                        x_m: geoms[a].1,
                        xd_m_s: Vector3::new(0.05, 0.0, 0.0),
                        xdd_m_s2: Vector3::zeros(),
                    },
                };
                ctrls[a].step(black_box(&input), &mut outs[a]).expect("step");
                assert!(!outs[a].status.aborted, "{method:?}: the set-up aborts arm {a}'s task");
            }
        };
        both();
        g.bench_function(method.label(), |b| b.iter(&mut both));
    }
    g.finish();
}

/// The escape after an abort (a QP per step, `controller/escape.rs`): the planar arm of
/// `planar` with `d_b` beyond the obstacles, so the first step aborts and every measured step
/// escapes from all three.
fn escape(c: &mut Criterion) {
    let (arm, set, q, qd, d) = fig15_scene();
    let mut g = c.benchmark_group("planar_3_obstacles_escape");
    for method in [Method::Ex, Method::Vf] {
        let params = ControllerParams { method, d_m_m: 0.15, d_i_m: 0.25, d_b_m: 0.1, ..ControllerParams::default() };
        let mut ctrl = Controller::new(arm.clone(), params).expect("params");
        let mut out = StepOutput::with_capacity(avoidance::MAX_CRITICAL);
        let input = StepInput {
            t_s: 1.0,
            q: &q,
            qd: &qd,
            obstacles: &set,
            other_arms: &[],
            bumpers: &[],
            contact_points: &[],
            target: TaskTarget::Cartesian {
                x_m: d.ee_pose.p,
                xd_m_s: Vector3::new(0.0, 0.1, 0.0),
                xdd_m_s2: Vector3::zeros(),
            },
        };
        ctrl.step(&input, &mut out).expect("step");
        assert!(out.status.aborted, "{method:?}: the set-up aborts the task");
        assert!(out.command[..4].iter().any(|v| v.abs() > 1e-6), "{method:?}: the escape moves the arm");
        g.bench_function(method.label(), |b| b.iter(|| ctrl.step(black_box(&input), &mut out).expect("step")));
        assert_eq!(ctrl.qp_failures(), 0, "{method:?}: every escape solved");
    }
    g.finish();
}

criterion_group!(benches, planar, dual, escape);
criterion_main!(benches);
