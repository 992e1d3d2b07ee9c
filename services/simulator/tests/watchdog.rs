//! The simulator holds an arm when commands stop and resumes when they return.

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
    s.command(0, &cmd(100, 0.5)).unwrap();
    s.step().unwrap();
    assert!(!s.held(0));
    assert_eq!(s.seq(), 64);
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
