//! A scenario run at another control rate keeps its physics step (`Scenario::at_rate`).

#![allow(clippy::unwrap_used)] // a failed test panics by design

#[test]
fn another_rate_keeps_the_physics_step() {
    let mut s = scenario::catalog::load("fig4a-ex").unwrap();
    let (hz, sub) = (s.control_rate_hz, s.substeps);
    s.at_rate(hz / 4.0);
    assert_eq!(s.substeps, sub * 4);
    assert!((s.control_rate_hz - hz / 4.0).abs() < 1e-12);
    s.at_rate(hz * 100.0);
    assert_eq!(s.substeps, 1);
    // 10 Hz would take 160 steps of the 400 Hz × 4 physics: at most 100, what validate allows.
    s.at_rate(10.0);
    assert_eq!(s.substeps, 100);
    assert!(s.validate().is_ok());
}
