//! Method-level checks on the lab arm: what each equation promises for one critical point.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use avoidance::{Controller, ControllerParams, Method, StepInput, StepOutput, TaskTarget};
use nalgebra::{DVector, Matrix6xX, Vector3};
use sim::distance::{Obstacle, ObstacleSet, Shape};
use sim::{ArmData, ArmModel, Pose};

const Q: [f64; 4] = [0.3, 0.5, 0.6, 0.4];

/// An obstacle 0.1 m beside the middle of link 2 (index 1), so only that link is within
/// d_i = 0.09 m.
fn setup() -> (ArmModel, ArmData, ObstacleSet) {
    let arm = sim::robots::lab_arm();
    let mut d = ArmData::new(&arm);
    arm.forward_kinematics(&mut d, &Q);
    let mid = (d.link_pose[1].p + d.link_pose[2].p) * 0.5;
    let dir = d.link_pose[2].p - d.link_pose[1].p;
    let perp = Vector3::new(-dir.y, dir.x, 0.0).normalize();
    let o = mid + perp * 0.1;
    let set = ObstacleSet::new(&[Obstacle {
        id: 0,
        shape: Shape::Sphere { radius_m: 0.02 },
        pose: Pose::translation(o.x, o.y, 0.0),
    }])
    .unwrap();
    (arm, d, set)
}

fn step(
    arm: &ArmModel,
    d: &ArmData,
    set: &ObstacleSet,
    params: ControllerParams,
    v: Vector3<f64>,
    qd: &[f64],
) -> StepOutput {
    let mut c = Controller::new(arm.clone(), params).unwrap();
    let input = StepInput {
        t_s: 0.0,
        q: &Q,
        qd,
        obstacles: set,
        other_arms: &[],
        bumpers: &[],
        contact_points: &[],
        target: TaskTarget::Cartesian { x_m: d.ee_pose.p, xd_m_s: v, xdd_m_s2: Vector3::zeros() },
    };
    let mut out = StepOutput::with_capacity(64);
    c.step(&input, &mut out).unwrap();
    out
}

fn params(method: Method) -> ControllerParams {
    ControllerParams {
        method,
        d_m_m: 0.085,
        d_i_m: 0.09,
        v0_m_s: 0.1,
        damping_1d_m: 1e-6,
        damping: 1e-9,
        ..ControllerParams::default()
    }
}

/// (end-effector velocity, velocity of the critical point along n_o, α_v v_o).
fn effect(arm: &ArmModel, d: &ArmData, out: &StepOutput) -> (Vector3<f64>, f64, f64) {
    assert_eq!(out.status.critical.len(), 1, "exactly one critical point: {:?}", out.status.critical);
    let c = out.status.critical[0];
    let qd = DVector::from_column_slice(&out.command[..4]);
    let mut j = Matrix6xX::zeros(4);
    arm.ee_jacobian(d, &mut j);
    let ee = j.fixed_rows::<3>(0) * &qd;
    arm.point_jacobian(d, c.link, &c.point_robot, &mut j);
    ((ee), (j.fixed_rows::<3>(0) * &qd).dot(&c.normal), c.activation * 0.1)
}

#[test]
fn ex_moves_the_critical_point_exactly_and_keeps_the_task() {
    let (arm, d, set) = setup();
    let v = Vector3::new(0.0, 0.05, 0.0);
    let out = step(&arm, &d, &set, params(Method::Ex), v, &[0.0; 4]);
    let (ee, v_o, want) = effect(&arm, &d, &out);
    assert!(want > 0.0, "inside d_m");
    assert!((ee.xy() - v.xy()).norm() < 1e-9, "task velocity kept: {ee:?}");
    assert!((v_o - want).abs() < 1e-6, "critical point moves at α_v v_o: {v_o} vs {want}");
}

#[test]
fn ap_keeps_the_task_but_moves_the_point_slower_than_ex() {
    let (arm, d, set) = setup();
    let v = Vector3::new(0.0, 0.05, 0.0);
    let ex = step(&arm, &d, &set, params(Method::Ex), v, &[0.0; 4]);
    let ap = step(&arm, &d, &set, params(Method::Ap), v, &[0.0; 4]);
    let (ee, v_ap, _) = effect(&arm, &d, &ap);
    let (_, v_ex, _) = effect(&arm, &d, &ex);
    assert!((ee.xy() - v.xy()).norm() < 1e-9, "AP keeps the task: {ee:?}");
    // Without compensating the task-induced motion, the point does not get ẋ_o exactly.
    assert!((v_ap - v_ex).abs() > 1e-4, "AP {v_ap} vs EX {v_ex}");
}

#[test]
fn pt_gives_way_when_inside_dm() {
    let (arm, d, set) = setup();
    let v = Vector3::new(0.0, 0.05, 0.0);
    // Inside d_m, λ = 1: the critical point moves away at v_o whatever the task wants.
    let out = step(&arm, &d, &set, ControllerParams { d_m_m: 0.3, d_i_m: 0.31, ..params(Method::Pt) }, v, &[0.0; 4]);
    let c = out.status.critical.iter().min_by(|a, b| a.distance_m.total_cmp(&b.distance_m)).unwrap();
    assert_eq!(c.activation, 1.0);
    let qd = DVector::from_column_slice(&out.command[..4]);
    let mut j = Matrix6xX::zeros(4);
    arm.point_jacobian(&d, c.link, &c.point_robot, &mut j);
    let v_o = (j.fixed_rows::<3>(0) * &qd).dot(&c.normal);
    assert!((v_o - 0.1).abs() < 1e-6, "{v_o}");
    // Without obstacles nearby PT is plain task control.
    let far = ObstacleSet::new(&[]).unwrap();
    let free = step(&arm, &d, &far, params(Method::Pt), v, &[0.0; 4]);
    let mut je = Matrix6xX::zeros(4);
    arm.ee_jacobian(&d, &mut je);
    let ee = je.fixed_rows::<3>(0) * DVector::from_column_slice(&free.command[..4]);
    assert!((ee.xy() - v.xy()).norm() < 1e-9);
}

#[test]
fn vf_forces_act_in_the_null_space_only() {
    // Eq. (67): the virtual torques N̄ᵀ τ_o produce no end-effector acceleration.
    let (arm, d, set) = setup();
    let mut d2 = d.clone();
    let p = ControllerParams {
        kp_1_s2: 0.0,
        kv_1_s: 0.0,
        kn_1_s: 0.0,
        f0_n: 5.0,
        d_m_m: 0.085,
        d_i_m: 0.09,
        method: Method::Vf,
        ..ControllerParams::default()
    };
    let zero = [0.0; 4];
    let with = step(&arm, &d, &set, p.clone(), Vector3::zeros(), &zero);
    let without = step(&arm, &d, &ObstacleSet::new(&[]).unwrap(), p, Vector3::zeros(), &zero);
    assert!(with.status.critical[0].virtual_force_n.norm() > 0.1);
    let dtau: Vec<f64> = (0..4).map(|i| with.command[i] - without.command[i]).collect();
    assert!(dtau.iter().any(|t| t.abs() > 1e-3), "virtual force acts: {dtau:?}");
    // q̈ = H⁻¹ Δτ; ẍ = J q̈ must vanish.
    arm.update_inertias(&mut d2);
    arm.crba(&mut d2);
    let h = d2.mass_matrix.clone();
    let qdd = h.lu().solve(&DVector::from_vec(dtau)).unwrap();
    let mut j = Matrix6xX::zeros(4);
    arm.ee_jacobian(&d2, &mut j);
    let xdd = j.fixed_rows::<2>(0) * qdd;
    assert!(xdd.norm() < 1e-9, "end-effector acceleration from virtual forces: {xdd:?}");
}

#[test]
fn bad_inputs_are_rejected() {
    let (arm, d, set) = setup();
    let mut c = Controller::new(arm.clone(), ControllerParams::default()).unwrap();
    let mut out = StepOutput::with_capacity(64);
    let nan = [0.0, f64::NAN, 0.0, 0.0];
    let mk = |q: &'static [f64]| StepInput {
        t_s: 0.0,
        q,
        qd: &[0.0; 4],
        obstacles: &set,
        other_arms: &[],
        bumpers: &[],
        contact_points: &[],
        target: TaskTarget::Cartesian { x_m: d.ee_pose.p, xd_m_s: Vector3::zeros(), xdd_m_s2: Vector3::zeros() },
    };
    let nan_box: &'static [f64] = Box::leak(Box::new(nan));
    assert!(c.step(&mk(nan_box), &mut out).unwrap_err().to_string().contains("q[1]"));
    assert!(c.step(&mk(&[0.0, 0.0, 0.0]), &mut out).unwrap_err().to_string().contains("3 values"));
    assert!(
        ControllerParams { d_b_m: 0.3, ..ControllerParams::default() }
            .validate()
            .unwrap_err()
            .to_string()
            .contains("d_b_m")
    );
    assert!(ControllerParams { kn_1_s: f64::NAN, ..ControllerParams::default() }.validate().is_err());
    for bad in [-0.01, f64::NAN, f64::INFINITY] {
        let e = ControllerParams { abort_horizon_s: Some(bad), ..ControllerParams::default() }.validate().unwrap_err();
        assert_eq!(e.name, "abort_horizon_s", "{bad}");
    }
}

/// The safety floor of a running cell: every value that would switch avoidance off is
/// refused by name, though the plain range check lets the in-process reference run with it.
#[test]
fn a_cell_refuses_every_value_that_switches_avoidance_off() {
    let base = ControllerParams::default();
    base.validate_for_cell().unwrap();
    let off = [
        ("d_b_m", ControllerParams { d_b_m: 0.0, ..base.clone() }),
        ("v0_m_s", ControllerParams { v0_m_s: 0.0, ..base.clone() }),
        ("f0_n", ControllerParams { f0_n: 0.0, ..base.clone() }),
        ("escape_gain_1_s", ControllerParams { escape_gain_1_s: 0.0, ..base.clone() }),
        // The ordering d_b < d_m < d_i, in a cell as everywhere.
        ("d_b_m", ControllerParams { d_b_m: 0.2, ..base.clone() }),
        ("d_i_m", ControllerParams { d_i_m: 0.2, ..base.clone() }),
        ("d_i_m", ControllerParams { d_m_m: 0.011, d_i_m: 0.011, d_b_m: 0.005, ..base.clone() }),
        ("d_b_m", ControllerParams { d_b_m: -0.01, ..base.clone() }),
    ];
    for (name, p) in off {
        let e = p.validate_for_cell().unwrap_err();
        assert_eq!(e.name, name, "{e}");
        assert!(e.to_string().contains(name), "{e}");
    }
    // The first four pass the plain range check: only a cell refuses them.
    ControllerParams { d_b_m: 0.0, v0_m_s: 0.0, ..base.clone() }.validate().unwrap();
    // The attack, d_m 11 mm and d_i 12 mm with the default d_b of 20 mm: refused.
    let e = ControllerParams { d_m_m: 0.011, d_i_m: 0.012, ..base }.validate_for_cell().unwrap_err();
    assert_eq!(e.name, "d_b_m", "{e}");
}

/// The stopping horizon of the abort (issue 14): a link closing on the obstacle fast enough
/// to reach `d_b` within `abort_horizon_s` aborts the task though it is still outside
/// `d_b`; the same link moving away does not, nor does either with the horizon 0 (the
/// paper's rule, distance alone).
#[test]
fn the_abort_looks_ahead_by_the_stopping_horizon_at_the_closing_speed() {
    let (arm, d, set) = setup();
    let base = ControllerParams { d_b_m: 0.01, ..params(Method::Ap) };
    let at_rest = step(&arm, &d, &set, base.clone(), Vector3::zeros(), &[0.0; 4]);
    let d0 = at_rest.status.min_distance_m;
    assert!(!at_rest.status.aborted && d0 > 0.03, "{d0}");
    // Joint 2 (index 1) turns link 2 towards or away from the obstacle beside it.
    let mut closing = Vec::new();
    for sign in [1.0, -1.0] {
        let qd = [0.0, sign * 1.0, 0.0, 0.0];
        // Which way closes: the distance a moment later, from a step at the moved angles.
        let q1: Vec<f64> = Q.iter().zip(&qd).map(|(q, v)| q + v * 1e-3).collect();
        let mut c = Controller::new(arm.clone(), base.clone()).unwrap();
        let mut out = StepOutput::with_capacity(64);
        let input = StepInput {
            t_s: 0.0,
            q: &q1,
            qd: &[0.0; 4],
            obstacles: &set,
            other_arms: &[],
            bumpers: &[],
            contact_points: &[],
            target: TaskTarget::None,
        };
        c.step(&input, &mut out).unwrap();
        let speed_m_s = (d0 - out.status.min_distance_m) / 1e-3;
        // Horizon long enough to reach d_b at this speed when closing, and none.
        let horizon = ControllerParams { abort_horizon_s: Some(2.0 * (d0 - 0.01) / speed_m_s.abs()), ..base.clone() };
        let with = step(&arm, &d, &set, horizon, Vector3::zeros(), &qd).status.aborted;
        let without = step(
            &arm,
            &d,
            &set,
            ControllerParams { abort_horizon_s: Some(0.0), ..base.clone() },
            Vector3::zeros(),
            &qd,
        )
        .status
        .aborted;
        assert!(!without, "sign {sign}: aborted outside d_b without a horizon");
        assert_eq!(with, speed_m_s > 0.0, "sign {sign}: closing at {speed_m_s} m/s, aborted {with}");
        closing.push(speed_m_s > 0.0);
    }
    assert_ne!(closing[0], closing[1], "one direction closes, the other opens");
}
