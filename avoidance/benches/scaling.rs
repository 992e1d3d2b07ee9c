//! `cargo bench -p avoidance --bench scaling`: how a control step and the distance query
//! grow with the number of obstacles (issue 13, point 2): 1, 10, 100 and 1000 spheres and
//! capsules scattered around the arm, a tenth of them (at least one) within `d_i` of it, the
//! rest outside. For the planar lab arm and the dual LWR (both arms, self-collision
//! included), every method; and the distance query alone (`arm_obstacle_proximities`, one
//! LWR). Criterion ids: `scaling_step_<arm>/<method>/<n>`, `scaling_distance_lwr/<n>`;
//! `veer bench plot-scaling` draws them.
//!
//! Targets: dual-LWR step with 1000 obstacles under 50 µs, with 100 under 20 µs; the step
//! grows no worse than linearly in the obstacles within `d_i`.

#![allow(clippy::expect_used)] // benchmark set-up on known-good inputs

use std::hint::black_box;

use avoidance::{Controller, ControllerParams, Method, StepInput, StepOutput, TaskTarget};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use sim::distance::{ArmGeometry, Obstacle, ObstacleSet, Shape, arm_obstacle_proximities};
use sim::{ArmData, ArmModel, Pose};

/// Obstacle counts of the curves.
const COUNTS: [usize; 4] = [1, 10, 100, 1000];
/// Influence distance of the benchmarked controllers (m).
const D_I_M: f64 = 0.25;

/// A small deterministic generator (64-bit LCG), so every run places the same obstacles.
struct Lcg(u64);

impl Lcg {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn dir(&mut self, planar: bool) -> Vector3<f64> {
        loop {
            let v = Vector3::new(
                2.0 * self.unit() - 1.0,
                2.0 * self.unit() - 1.0,
                if planar { 0.0 } else { 2.0 * self.unit() - 1.0 },
            );
            let n = v.norm();
            if n > 0.1 && n <= 1.0 {
                return v / n;
            }
        }
    }
}

/// Distance from `p` to the nearest link capsule of any of `arms` (surface to point).
fn clearance(arms: &[&ArmGeometry], p: &Vector3<f64>) -> f64 {
    let mut best = f64::INFINITY;
    for g in arms {
        for (_, a, b, r) in g.capsules() {
            let ab = b - a;
            let t = if ab.norm_squared() > 0.0 { ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0) } else { 0.0 };
            best = best.min((a + ab * t - p).norm() - r);
        }
    }
    best
}

/// `n` obstacles around `arms`: every tenth (and the first) within `D_I_M` of a link, the
/// others farther than `D_I_M + 5 cm`; spheres and capsules alternately.
fn scatter(arms: &[&ArmGeometry], n: usize, planar: bool, seed: u64) -> ObstacleSet {
    let mut rng = Lcg(seed);
    let mut list = Vec::with_capacity(n);
    let caps: Vec<(Vector3<f64>, Vector3<f64>)> =
        arms.iter().flat_map(|g| g.capsules().iter().map(|c| (c.1, c.2))).collect();
    let (lo, hi) =
        caps.iter().fold((Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY)), |(lo, hi), (a, b)| {
            (lo.inf(&a.inf(b)), hi.sup(&a.sup(b)))
        });
    let (lo, hi) = (lo.add_scalar(-1.0), hi.add_scalar(1.0));
    while list.len() < n {
        let k = list.len();
        let r = 0.02 + 0.03 * rng.unit();
        let shape = if k % 2 == 0 {
            Shape::Sphere { radius_m: r }
        } else {
            Shape::Capsule { half_length_m: 0.05, radius_m: r }
        };
        // The extent of the shape from its centre, for the clearance test.
        let reach = if k % 2 == 0 { r } else { r + 0.05 };
        let near = k % 10 == 0;
        let p = if near {
            // On a link, pushed out to between the surface and d_i.
            let (a, b) = caps[(rng.unit() * caps.len() as f64) as usize % caps.len()];
            let on = a + (b - a) * rng.unit();
            on + rng.dir(planar) * (reach + 0.06 + (D_I_M - 0.02) * rng.unit())
        } else {
            let mut p = Vector3::zeros();
            for i in 0..3 {
                p[i] = lo[i] + (hi[i] - lo[i]) * rng.unit();
            }
            if planar {
                p.z = 0.3 * (2.0 * rng.unit() - 1.0);
            }
            p
        };
        let c = clearance(arms, &p) - reach;
        let ok = if near { c > 0.005 && c < D_I_M - 0.01 } else { c > D_I_M + 0.05 };
        if ok {
            list.push(Obstacle { id: k as u32, shape, pose: Pose::translation(p.x, p.y, p.z) });
        }
    }
    ObstacleSet::new(&list).expect("valid obstacles")
}

fn geometry(arm: &ArmModel, q: &[f64]) -> (ArmGeometry, Vector3<f64>) {
    let mut d = ArmData::new(arm);
    arm.forward_kinematics(&mut d, q);
    let mut g = ArmGeometry::new(arm);
    g.update(&d);
    (g, d.ee_pose.p)
}

/// The benchmarked gains: `d_b` 2 mm, below the nearest obstacle's 5 mm, so that the steps
/// measured are tracking steps, not the escape after an abort (checked at set-up).
fn params(method: Method) -> ControllerParams {
    ControllerParams { method, d_m_m: 0.15, d_i_m: D_I_M, d_b_m: 0.002, ..ControllerParams::default() }
}

fn planar(c: &mut Criterion) {
    let arm = sim::robots::lab_arm();
    let q = [-0.9, 1.0, 0.9, 0.6];
    let qd = [0.1, -0.2, 0.3, 0.1];
    let (geom, ee) = geometry(&arm, &q);
    let bumpers = vec![[false, false]; 4];
    let points = vec![Vector3::zeros(); 4];
    let mut g = c.benchmark_group("scaling_step_planar");
    for n in COUNTS {
        let set = scatter(&[&geom], n, true, 7 + n as u64);
        for method in Method::ALL {
            let mut ctrl = Controller::new(arm.clone(), params(method)).expect("params");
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
                    x_m: ee,
                    xd_m_s: Vector3::new(0.0, 0.1, 0.0),
                    xdd_m_s2: Vector3::zeros(),
                },
            };
            ctrl.step(&input, &mut out).expect("step");
            assert!(!out.status.aborted, "planar {method:?} {n}: the set-up aborts the task");
            g.bench_with_input(BenchmarkId::new(method.label(), n), &n, |b, _| {
                b.iter(|| ctrl.step(black_box(&input), &mut out).expect("step"))
            });
        }
    }
    g.finish();
}

fn dual(c: &mut Criterion) {
    let cell = sim::robots::dual_lwr(&sim::robots::DualLwrBases::default());
    let qs = [[1.57, 0.5, 0.0, 0.6, 0.0, 0.3, 0.0], [1.57, -0.5, 0.0, -0.6, 0.0, -0.3, 0.0]];
    let qd = [0.1; 7];
    let geoms: Vec<(ArmGeometry, Vector3<f64>)> = cell.arms.iter().zip(&qs).map(|(a, q)| geometry(a, q)).collect();
    let others: [[ArmGeometry; 1]; 2] = [[geoms[1].0.clone()], [geoms[0].0.clone()]];
    let mut g = c.benchmark_group("scaling_step_dual_lwr");
    for n in COUNTS {
        let set = scatter(&[&geoms[0].0, &geoms[1].0], n, false, 11 + n as u64);
        for method in Method::ALL {
            let mut ctrls: Vec<Controller> =
                cell.arms.iter().map(|a| Controller::new(a.clone(), params(method)).expect("params")).collect();
            let mut outs = [
                StepOutput::with_capacity(avoidance::MAX_CRITICAL),
                StepOutput::with_capacity(avoidance::MAX_CRITICAL),
            ];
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
                    assert!(!outs[a].status.aborted, "dual {method:?} {n}: the set-up aborts arm {a}'s task");
                }
            };
            both();
            g.bench_with_input(BenchmarkId::new(method.label(), n), &n, |b, _| b.iter(&mut both));
        }
    }
    g.finish();
}

fn distance(c: &mut Criterion) {
    let arm = sim::robots::lwr("lwr", Pose::translation(0.0, 0.0, 0.0));
    let (geom, _) = geometry(&arm, &[0.3, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0]);
    let mut g = c.benchmark_group("scaling_distance_lwr");
    for n in COUNTS {
        let set = scatter(&[&geom], n, false, 23 + n as u64);
        let mut out = Vec::with_capacity(8 * n + 64);
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                out.clear();
                arm_obstacle_proximities(&geom, black_box(&set), D_I_M, &mut out);
                out.len()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, planar, dual, distance);
criterion_main!(benches);
