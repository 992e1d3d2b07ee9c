//! `cargo bench -p sim`: kinematics, dynamics and distance costs for the KUKA LWR4,
//! compared in BENCHMARKS.md with Pinocchio 4.1 and coal 3.0.

#![allow(clippy::expect_used)] // benchmark set-up on known-good inputs

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Matrix6xX, Vector3};
use sim::distance::{
    ArmGeometry, Obstacle, ObstacleSet, Shape, arm_arm_proximities, arm_obstacle_proximities, capsule_distance,
};
use sim::dynamics::{Gravity, TaskSpace};
use sim::{ArmData, Pose};

const Q: [f64; 7] = [0.3, 0.8, -0.4, -1.1, 0.5, 0.9, 0.2];
const QD: [f64; 7] = [0.5, -0.3, 0.8, 0.2, -0.6, 0.4, 1.0];
const QDD: [f64; 7] = [1.0, -2.0, 0.5, 0.3, -1.0, 2.0, 0.1];

fn obstacles(count: u32) -> Vec<Obstacle> {
    (0..count)
        .map(|k| {
            let a = k as f64 * 2.39996; // golden angle
            let r = 0.5 + 0.3 * ((k % 7) as f64 / 7.0);
            let z = 0.2 + 1.0 * ((k % 11) as f64 / 11.0);
            let shape = if k % 2 == 0 {
                Shape::Sphere { radius_m: 0.05 }
            } else {
                Shape::Capsule { half_length_m: 0.1, radius_m: 0.04 }
            };
            Obstacle { id: k, shape, pose: Pose::translation(r * a.cos(), r * a.sin(), z) }
        })
        .collect()
}

fn bench_lwr(c: &mut Criterion) {
    let arm = sim::robots::lwr("lwr", Pose::IDENTITY);
    let mut d = ArmData::new(&arm);
    let mut jac = Matrix6xX::zeros(7);
    let mut g = c.benchmark_group("lwr");
    g.bench_function("fk_ee_jacobian", |b| {
        b.iter(|| {
            arm.forward_kinematics(&mut d, black_box(&Q));
            arm.ee_jacobian(&d, &mut jac);
            black_box(&jac);
        })
    });
    g.bench_function("crba", |b| {
        b.iter(|| {
            arm.forward_kinematics(&mut d, black_box(&Q));
            arm.update_inertias(&mut d);
            arm.crba(&mut d);
            black_box(&d.mass_matrix);
        })
    });
    g.bench_function("rnea", |b| {
        b.iter(|| {
            arm.forward_kinematics(&mut d, black_box(&Q));
            arm.update_inertias(&mut d);
            arm.rnea(&mut d, black_box(&QD), black_box(&QDD), Gravity::On, None);
            black_box(&d.tau);
        })
    });
    let mut ts = TaskSpace::new(3, 7);
    g.bench_function("jbar_translational_full", |b| {
        b.iter(|| {
            arm.forward_kinematics(&mut d, black_box(&Q));
            arm.update_inertias(&mut d);
            arm.crba(&mut d);
            arm.factor_mass_matrix(&mut d).expect("SPD");
            arm.ee_jacobian(&d, &mut jac);
            ts.set_jacobian_rows(&jac, &[0, 1, 2]);
            ts.dynamically_consistent_inverse(&d).expect("regular");
            black_box(&ts.jbar);
        })
    });
    g.bench_function("jbar_translational_from_h", |b| {
        b.iter(|| {
            arm.factor_mass_matrix(&mut d).expect("SPD");
            ts.dynamically_consistent_inverse(black_box(&d)).expect("regular");
            black_box(&ts.jbar);
        })
    });
    let mut jd = Matrix6xX::zeros(7);
    g.bench_function("nbar_dot_translational", |b| {
        b.iter(|| {
            arm.forward_velocity(&mut d, black_box(&QD));
            arm.mass_matrix_dot(&mut d);
            let p = d.ee_pose.p;
            arm.point_jacobian_dot(&d, 6, &p, &mut jd);
            ts.set_jacobian_dot_rows(&jd, &[0, 1, 2]);
            ts.projector_dot(&d);
            black_box(&ts.nbar_dot);
        })
    });
    // What the controller computes instead (issue 13): `N̄̇ u` for one vector, with `Ḣ` only
    // times one vector (`mass_matrix_dot_times`); J̄ from `H` as in the row above.
    let mut u = [0.0; 7];
    g.bench_function("nbar_dot_times_translational", |b| {
        b.iter(|| {
            arm.forward_velocity(&mut d, black_box(&QD));
            let p = d.ee_pose.p;
            arm.point_jacobian_dot(&d, 6, &p, &mut jd);
            ts.set_jacobian_dot_rows(&jd, &[0, 1, 2]);
            ts.projector_dot_times(&arm, &d, black_box(&QD), &mut u);
            black_box(&u);
        })
    });
    let mut integ = sim::integrator::Integrator::new(sim::integrator::Method::Rk4, 7);
    let mut state = sim::integrator::ArmState::zeros(7);
    state.q.copy_from_slice(&Q);
    g.bench_function("rk4_step", |b| {
        b.iter(|| {
            integ.step(&arm, &mut d, &mut state, black_box(&[0.0; 7]), None, 1e-3).expect("SPD");
            state.q.copy_from_slice(&Q);
            state.qd.fill(0.0);
        })
    });
    g.finish();
}

fn bench_distance(c: &mut Criterion) {
    let mut g = c.benchmark_group("distance");
    let (a1, b1, a2, b2) = (
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.4, 0.1, 0.0),
        Vector3::new(0.2, 0.3, -0.2),
        Vector3::new(0.1, 0.35, 0.3),
    );
    g.bench_function("capsule_capsule", |b| {
        b.iter(|| black_box(capsule_distance(black_box(&a1), &b1, 0.07, black_box(&a2), &b2, 0.05)))
    });
    let arm = sim::robots::lwr("lwr", Pose::IDENTITY);
    let mut d = ArmData::new(&arm);
    arm.forward_kinematics(&mut d, &Q);
    let mut geom = ArmGeometry::new(&arm);
    geom.update(&d);
    let mut out = Vec::with_capacity(1024);
    for count in [10u32, 50] {
        let set = ObstacleSet::new(&obstacles(count)).expect("valid");
        g.bench_function(format!("lwr_vs_{count}_obstacles"), |b| {
            b.iter(|| {
                out.clear();
                geom.update(&d);
                arm_obstacle_proximities(&geom, black_box(&set), 0.3, &mut out);
                black_box(&out);
            })
        });
        let cutoff = 1e9;
        g.bench_function(format!("lwr_vs_{count}_obstacles_no_broad_phase_cutoff"), |b| {
            b.iter(|| {
                out.clear();
                arm_obstacle_proximities(&geom, black_box(&set), cutoff, &mut out);
                black_box(&out);
            })
        });
    }
    let cell = sim::robots::dual_lwr(&sim::robots::DualLwrBases::default());
    let (mut da, mut db) = (ArmData::new(&cell.arms[0]), ArmData::new(&cell.arms[1]));
    cell.arms[0].forward_kinematics(&mut da, &[1.57, 0.3, 0.0, 0.2, 0.0, 0.0, 0.0]);
    cell.arms[1].forward_kinematics(&mut db, &[1.57, -0.3, 0.0, -0.2, 0.0, 0.0, 0.0]);
    let (mut ga, mut gb) = (ArmGeometry::new(&cell.arms[0]), ArmGeometry::new(&cell.arms[1]));
    ga.update(&da);
    gb.update(&db);
    g.bench_function("lwr_vs_lwr", |b| {
        b.iter(|| {
            out.clear();
            arm_arm_proximities(black_box(&ga), black_box(&gb), 0.3, &mut out);
            black_box(&out);
        })
    });
    g.finish();
}

criterion_group!(benches, bench_lwr, bench_distance);
criterion_main!(benches);
