//! The simulator holds an arm when commands stop and resumes when they return; commands
//! that come too late or out of order move nothing.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use protocol::{ArmCommand, CommandMode, SCHEMA_VERSION};
use sim::world::{ContactParams, ControlMode, World, WorldArm};
use simulator::SimCore;

fn core() -> SimCore {
    let arm = WorldArm::new(sim::robots::lab_arm(), &[0.1, 0.5, 0.5, 0.3], ControlMode::Velocity);
    SimCore::new(World::new(vec![arm], vec![], ContactParams::default()).unwrap(), 400.0, 4)
}

fn cmd(seq: u64, v: f64) -> ArmCommand {
    ArmCommand {
        version: SCHEMA_VERSION,
        seq,
        stamp_ns: 0,
        mode: CommandMode::Velocity,
        values: vec![v, 0.0, 0.0, 0.0],
    }
}

#[test]
fn holds_after_three_missed_periods_and_resumes() {
    let mut s = core();
    for k in 0..20 {
        s.command(0, &cmd(k, 0.5)).unwrap();
        s.step().unwrap();
    }
    assert!(!s.held(0));
    let moving = s.state(0).qd_rad_s[0];
    assert!(moving > 0.4, "tracks the command: {moving}");
    // Commands stop: zero-order hold for two periods, then held.
    for k in 0..2 {
        s.step().unwrap();
        assert!(!s.held(0), "period {k}: still holding the last command");
    }
    s.step().unwrap();
    assert!(s.held(0), "held after three periods without a command");
    for _ in 0..40 {
        s.step().unwrap();
    }
    let st = s.state(0);
    assert!(st.held && st.qd_rad_s.iter().all(|v| v.abs() < 1e-3), "held at rest: {:?}", st.qd_rad_s);
    // Commands return.
    s.command(0, &cmd(s.seq(), 0.5)).unwrap();
    s.step().unwrap();
    assert!(!s.held(0));
    assert_eq!(s.seq(), 64);
    // 21 periods of 64 had a command, the first at period 0.
    assert_eq!(s.answered_periods(0), (21, 64));
}

#[test]
fn bad_commands_are_refused() {
    let mut s = core();
    assert!(
        s.command(0, &ArmCommand { values: vec![0.0; 3], ..cmd(0, 0.0) }).unwrap_err().to_string().contains("3 values")
    );
    assert!(s.command(0, &cmd(0, f64::NAN)).is_err());
    assert!(s.command(5, &cmd(0, 0.0)).is_err());
    // Before any command the arm is held.
    s.step().unwrap();
    assert!(s.held(0));
}

#[test]
fn a_rate_change_applies_from_the_next_period_and_bad_rates_are_refused() {
    let mut s = core();
    for _ in 0..4 {
        s.step().unwrap();
    }
    assert_eq!(s.stamp_ns(), 4 * 2_500_000);
    s.set_rate_hz(1000.0).unwrap();
    s.step().unwrap();
    assert_eq!(s.stamp_ns(), 4 * 2_500_000 + 1_000_000, "stamps keep adding the periods stepped");
    assert_eq!(s.seq(), 5);
    for bad in [f64::NAN, 0.0, -5.0, 1e6, f64::INFINITY] {
        let e = s.set_rate_hz(bad).unwrap_err().to_string();
        assert!(e.contains(&format!("{bad}")), "{e}");
    }
    assert_eq!(s.dt_s(), 1e-3, "refused rates leave the period alone");
}

#[test]
fn a_burst_of_stale_commands_moves_no_joint() {
    // A link cut: the controller's commands of 50 states wait in TCP and arrive in a burst
    // when it comes back, all at full speed. None may move the arm.
    let mut s = core();
    for k in 0..10 {
        s.command(0, &cmd(k, 0.0)).unwrap();
        s.step().unwrap();
    }
    let cut_at = s.seq();
    for _ in 0..50 {
        s.step().unwrap();
    }
    assert!(s.held(0), "held during the cut");
    let q = s.state(0).q_rad;
    for seq in cut_at..cut_at + 50 {
        let e = s.command(0, &cmd(seq, 2.0)).unwrap_err().to_string();
        assert!(e.contains("more than 3 periods old"), "{e}");
        s.step().unwrap();
    }
    assert_eq!(s.stale_commands(0), 50);
    let moved: f64 = s.state(0).q_rad.iter().zip(&q).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(moved < 1e-6, "the burst moved a joint by {moved} rad");
    assert!(s.held(0));
    // A command of the current state is taken again.
    s.command(0, &cmd(s.seq(), 0.5)).unwrap();
    s.step().unwrap();
    assert!(!s.held(0));
}

#[test]
fn commands_are_applied_in_order_within_their_age() {
    let mut s = core();
    for _ in 0..10 {
        s.step().unwrap();
    }
    // Late by up to three periods: still applied.
    s.command(0, &cmd(7, 0.1)).unwrap();
    // Older than the one applied: dropped.
    let e = s.command(0, &cmd(6, 0.1)).unwrap_err().to_string();
    assert!(e.contains("state 6 dropped at state 10: older than one already applied"), "{e}");
    // The same state again (lockstep repeats a state until it is answered): fine.
    s.command(0, &cmd(7, 0.1)).unwrap();
    // One from the future cannot answer anything.
    let e = s.command(0, &cmd(11, 0.1)).unwrap_err().to_string();
    assert!(e.contains("command for state 11, but the current state is 10"), "{e}");
    assert_eq!(s.stale_commands(0), 1);
}
