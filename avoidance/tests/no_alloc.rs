//! The control step allocates nothing on the heap, for every method of the paper (issue 3,
//! point 2), and a QP one block per solve ([`qp_allowance`]: the QP baseline's every step,
//! the escape's after an abort): a
//! counting global allocator counts allocations made on this thread while steps run.

// The allocator shim is the one place that needs `unsafe` (GlobalAlloc is an unsafe trait);
// it only forwards to the system allocator.
#![allow(unsafe_code)]
#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use avoidance::{Controller, ControllerParams, Method, StepInput, StepOutput, TaskTarget};
use nalgebra::Vector3;
use sim::distance::{ArmGeometry, Obstacle, ObstacleSet, Shape};
use sim::{ArmData, Pose};

struct Counting;

// Both per thread: the tests run in parallel, and one test's allocations must not be
// counted in another's window.
thread_local! {
    static ACTIVE: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if ACTIVE.with(|a| a.get()) {
            ALLOCATIONS.with(|n| n.set(n.get() + 1));
        }
        // SAFETY: forwarding the caller's layout to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if ACTIVE.with(|a| a.get()) {
            ALLOCATIONS.with(|n| n.set(n.get() + 1));
        }
        // SAFETY: as for `alloc` and `dealloc`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn count<F: FnMut()>(mut f: F) -> usize {
    let before = ALLOCATIONS.with(|n| n.get());
    ACTIVE.with(|a| a.set(true));
    f();
    ACTIVE.with(|a| a.set(false));
    ALLOCATIONS.with(|n| n.get()) - before
}

/// Allocations allowed in `steps` steps: none, except one per step that solves a QP — the
/// QP baseline's, or the escape's after an abort (`aborted`; EX, AP, PT, VF, QP escape, CF
/// and TF do not): Clarabel's solve timers build one map per solve (`Timers::reset` then a
/// subtimer); its data updates allocate nothing, and the count does not grow with the
/// obstacles.
fn qp_allowance(method: Method, steps: usize, aborted: bool) -> usize {
    let escapes = aborted && !matches!(method, Method::Cf | Method::Tf);
    if method == Method::Qp || escapes { steps } else { 0 }
}

fn obstacles(n: u32, spread: f64) -> ObstacleSet {
    let list: Vec<Obstacle> = (0..n)
        .map(|k| {
            let a = k as f64 * 2.4;
            let shape = match k % 3 {
                0 => Shape::Sphere { radius_m: 0.03 },
                1 => Shape::Capsule { half_length_m: 0.1, radius_m: 0.02 },
                _ => Shape::Sphere { radius_m: 0.05 },
            };
            Obstacle {
                id: k,
                shape,
                pose: Pose::translation(0.25 + spread * a.cos(), spread * a.sin() - 0.1, 0.3 * (k % 4) as f64),
            }
        })
        .collect();
    ObstacleSet::new(&list).unwrap()
}

#[test]
fn every_method_steps_without_allocating() {
    let arm = sim::robots::lab_arm();
    let set = obstacles(3, 0.12);
    let q = [0.2, 0.9, 0.7, 0.5];
    let mut d = ArmData::new(&arm);
    arm.forward_kinematics(&mut d, &q);
    let qd = [0.1, -0.2, 0.3, 0.1];
    let bumpers = vec![[true, false], [false, true], [false, false], [true, true]];
    let contact_points = vec![Vector3::new(0.1, 0.0, 0.0); 4];
    for method in Method::ALL {
        let mut c = Controller::new(
            arm.clone(),
            ControllerParams { method, d_m_m: 0.3, d_i_m: 0.4, ..ControllerParams::default() },
        )
        .unwrap();
        let mut out = StepOutput::with_capacity(avoidance::MAX_CRITICAL);
        let mut step = |k: usize| {
            let input = StepInput {
                t_s: k as f64 * 0.0025,
                q: &q,
                qd: &qd,
                obstacles: &set,
                other_arms: &[],
                bumpers: if k % 20 < 10 { &bumpers } else { &bumpers[..0] },
                contact_points: &contact_points,
                target: TaskTarget::Cartesian {
                    x_m: d.ee_pose.p + Vector3::new(0.01, 0.0, 0.0),
                    xd_m_s: Vector3::new(0.1, 0.0, 0.0),
                    xdd_m_s2: Vector3::zeros(),
                },
            };
            c.step(&input, &mut out).unwrap();
        };
        step(0);
        let n = count(|| {
            for k in 1..200 {
                step(k);
            }
        });
        assert!(!out.status.critical.is_empty() || method == Method::Tf, "{method:?}: the obstacles are not active");
        let aborted = out.status.aborted;
        assert!(n <= qp_allowance(method, 199, aborted), "{method:?}: {n} heap allocations in 199 steps");
    }
}

#[test]
fn dual_lwr_pt_with_ten_obstacles_does_not_allocate() {
    let cell = sim::robots::dual_lwr(&sim::robots::DualLwrBases::default());
    let set = obstacles(10, 0.3);
    let q = [1.57, 0.4, 0.0, 0.5, 0.0, 0.0, 0.0];
    let q2 = [1.57, -0.4, 0.0, -0.5, 0.0, 0.0, 0.0];
    let mut d2 = ArmData::new(&cell.arms[1]);
    cell.arms[1].forward_kinematics(&mut d2, &q2);
    let mut g2 = ArmGeometry::new(&cell.arms[1]);
    g2.update(&d2);
    let others = [g2];
    let mut c =
        Controller::new(cell.arms[0].clone(), ControllerParams { method: Method::Pt, ..ControllerParams::default() })
            .unwrap();
    let mut out = StepOutput::with_capacity(avoidance::MAX_CRITICAL);
    let qd = [0.0; 7];
    let mut target = [0.0; sim::model::MAX_DOF];
    target[..7].copy_from_slice(&q);
    let mut step = |k: usize| {
        let input = StepInput {
            t_s: k as f64 * 0.002,
            q: &q,
            qd: &qd,
            obstacles: &set,
            other_arms: &others,
            bumpers: &[],
            contact_points: &[],
            target: TaskTarget::Joint { q_rad: target, qd_rad_s: [0.0; sim::model::MAX_DOF] },
        };
        c.step(&input, &mut out).unwrap();
    };
    step(0);
    let n = count(|| {
        for k in 1..200 {
            step(k);
        }
    });
    assert!(!out.status.critical.is_empty(), "the other arm is within d_i");
    assert_eq!(n, 0, "{n} heap allocations in 199 steps");
}

#[test]
fn a_thousand_obstacles_through_the_hierarchy_do_not_allocate() {
    // 1000 obstacles (the broad phase's hierarchy is in use), many of them within d_i: more
    // pairs than MAX_CRITICAL, so the nearest are selected too.
    let arm = sim::robots::lab_arm();
    let set = obstacles(1000, 0.35);
    assert!(set.len() >= sim::distance::INDEXED_FROM);
    let q = [0.2, 0.9, 0.7, 0.5];
    let mut d = ArmData::new(&arm);
    arm.forward_kinematics(&mut d, &q);
    let qd = [0.1, -0.2, 0.3, 0.1];
    for method in Method::ALL {
        let mut c = Controller::new(
            arm.clone(),
            ControllerParams { method, d_m_m: 0.3, d_i_m: 0.4, ..ControllerParams::default() },
        )
        .unwrap();
        let mut out = StepOutput::with_capacity(avoidance::MAX_CRITICAL);
        let mut step = |k: usize| {
            let input = StepInput {
                t_s: k as f64 * 0.0025,
                q: &q,
                qd: &qd,
                obstacles: &set,
                other_arms: &[],
                bumpers: &[],
                contact_points: &[],
                target: TaskTarget::Cartesian {
                    x_m: d.ee_pose.p + Vector3::new(0.01, 0.0, 0.0),
                    xd_m_s: Vector3::new(0.1, 0.0, 0.0),
                    xdd_m_s2: Vector3::zeros(),
                },
            };
            c.step(&input, &mut out).unwrap();
        };
        step(0);
        let n = count(|| {
            for k in 1..50 {
                step(k);
            }
        });
        if method != Method::Tf {
            // TF senses by touch: it has no critical points.
            assert_eq!(out.status.critical.len(), avoidance::MAX_CRITICAL, "{method:?}: more pairs than kept");
        }
        let aborted = out.status.aborted;
        assert!(
            n <= qp_allowance(method, 49, aborted),
            "{method:?}: {n} heap allocations in 49 steps, aborted {aborted}"
        );
    }
}
