//! The controller core behind messages: stale perception stops the task, avoidance goes on.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use avoidance::{ControllerParams, Method};
use controller::ControlCore;
use protocol::{ArmState, ObstacleMsg, ObstacleSet, SCHEMA_VERSION, ShapeMsg, TargetKind, TaskTargetMsg};

fn state(stamp_ns: u64) -> ArmState {
    ArmState {
        version: SCHEMA_VERSION,
        seq: 1,
        stamp_ns,
        q_rad: vec![0.3, 0.5, 0.6, 0.4],
        qd_rad_s: vec![0.0; 4],
        tau_nm: vec![0.0; 4],
        bumpers: vec![],
        contact_points_m: vec![],
        held: false,
    }
}

#[test]
fn stale_perception_stops_the_task_but_not_avoidance() {
    let mut c = ControlCore::new(
        sim::robots::lab_arm(),
        ControllerParams { method: Method::Ex, ..ControllerParams::default() },
        vec![],
    )
    .unwrap();
    let obstacle = ObstacleSet::new(
        0,
        "test",
        vec![ObstacleMsg {
            id: 4,
            shape: ShapeMsg::Sphere { radius_m: 0.02 },
            position_m: [0.25, 0.25, 0.0],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            velocity_m_s: [0.0; 3],
        }],
    );
    c.on_obstacles(&obstacle).unwrap();
    c.on_target(&TaskTargetMsg::new(
        0,
        TargetKind::Cartesian { x_m: [0.5, 0.1, 0.0], xd_m_s: [0.0, 0.2, 0.0], xdd_m_s2: [0.0; 3] },
    ))
    .unwrap();
    let (fresh_cmd, fresh) = c.step(&state(50_000_000)).unwrap();
    assert!(!fresh.stale_perception);
    assert!(fresh.tracking_error > 0.0);
    // 200 ms later with no new perception: stale; the task stops, avoidance still acts.
    let (stale_cmd, stale) = c.step(&state(250_000_000)).unwrap();
    assert!(stale.stale_perception);
    assert!(
        !stale.critical.is_empty() && stale.critical[0].avoided == protocol::Avoided::Obstacle { id: 4 },
        "still avoiding obstacle 4"
    );
    assert_ne!(fresh_cmd.values, stale_cmd.values);
    // Without the task and the obstacle's push, the command is the pure avoidance term:
    // a fresh target restores the task.
    c.on_obstacles(&ObstacleSet { stamp_ns: 250_000_000, ..obstacle.clone() }).unwrap();
    c.on_target(&TaskTargetMsg::new(
        250_000_000,
        TargetKind::Cartesian { x_m: [0.5, 0.1, 0.0], xd_m_s: [0.0, 0.2, 0.0], xdd_m_s2: [0.0; 3] },
    ))
    .unwrap();
    let (_, back) = c.step(&state(260_000_000)).unwrap();
    assert!(!back.stale_perception);
    // Wrong joint counts are refused.
    let mut bad = state(0);
    bad.q_rad.pop();
    assert!(c.step(&bad).is_err());
    assert!(
        c.on_target(&TaskTargetMsg::new(0, TargetKind::Joint { q_rad: vec![0.0; 7], qd_rad_s: vec![0.0; 7] })).is_err()
    );
}

#[test]
fn accepted_parameter_changes_show_in_the_status_refused_ones_do_not() {
    let mut c = ControlCore::new(sim::robots::lab_arm(), ControllerParams::default(), vec![]).unwrap();
    let (_, s0) = c.step(&state(0)).unwrap();
    assert_eq!((s0.params_rev, s0.method), (0, Method::Ex));
    let ap = ControllerParams { method: Method::Ap, ..ControllerParams::default() };
    assert_eq!(c.set_params(ap.clone()).unwrap(), 1);
    let (_, s1) = c.step(&state(1_000_000)).unwrap();
    assert_eq!((s1.params_rev, s1.method), (1, protocol::Method::Ap));
    let bad = ControllerParams { d_m_m: f64::NAN, ..ap };
    let err = c.set_params(bad).unwrap_err().to_string();
    assert!(err.contains("`d_m_m` = NaN"), "the error names the parameter and value: {err}");
    let (_, s2) = c.step(&state(2_000_000)).unwrap();
    assert_eq!((s2.params_rev, s2.method), (1, protocol::Method::Ap), "a refused change leaves the revision");
}

#[test]
fn at_start_up_perception_is_awaited_before_it_is_called_stale() {
    let mut c = ControlCore::new(
        sim::robots::lab_arm(),
        ControllerParams { method: Method::Ex, ..ControllerParams::default() },
        vec![],
    )
    .unwrap();
    let max_age_ns = (ControllerParams::default().max_perception_age_s * 1e9) as u64;
    // The first states before perception's first answer: not stale, but no task either.
    let (_, first) = c.step(&state(1_000_000_000)).unwrap();
    assert!(!first.stale_perception, "stale before perception could answer");
    assert_eq!(first.tracking_error, 0.0, "a task driven without perception");
    let (_, still) = c.step(&state(1_000_000_000 + max_age_ns / 2)).unwrap();
    assert!(!still.stale_perception);
    // Never heard from within the allowed age: stale.
    let (_, late) = c.step(&state(1_000_000_000 + max_age_ns + 1_000_000)).unwrap();
    assert!(late.stale_perception, "perception that never came is stale");
}

#[test]
fn obstacle_velocities_reach_the_critical_points() {
    let mut c = ControlCore::new(
        sim::robots::lab_arm(),
        ControllerParams { method: Method::Qp, ..ControllerParams::default() },
        vec![],
    )
    .unwrap();
    let msg = |velocity_m_s: [f64; 3]| {
        ObstacleSet::new(
            0,
            "test",
            vec![ObstacleMsg {
                id: 4,
                shape: ShapeMsg::Sphere { radius_m: 0.02 },
                position_m: [0.25, 0.25, 0.0],
                orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
                velocity_m_s,
            }],
        )
    };
    c.on_target(&TaskTargetMsg::new(
        0,
        TargetKind::Cartesian { x_m: [0.5, 0.1, 0.0], xd_m_s: [0.0; 3], xdd_m_s2: [0.0; 3] },
    ))
    .unwrap();
    // The first set builds the obstacles, the second only moves them: both carry velocities.
    for v in [[0.1, -0.2, 0.0], [0.0, 0.3, 0.0]] {
        c.on_obstacles(&msg(v)).unwrap();
        let (_, status) = c.step(&state(10_000_000)).unwrap();
        assert!(!status.critical.is_empty(), "the obstacle is within d_i");
        let seen = c.output().status.critical[0].other_velocity_m_s;
        assert_eq!(seen, nalgebra::Vector3::from(v), "the step saw the velocity perception sent");
    }
}
