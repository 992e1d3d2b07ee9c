//! What the bus's integration tests share: a lab-arm state and a bounded wait.

#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)] // each test file uses a part; a failed test panics by design

use std::time::{Duration, Instant};

use protocol::{ArmState, SCHEMA_VERSION};

/// A lab-arm state numbered `seq`.
pub fn state(seq: u64) -> ArmState {
    ArmState {
        version: SCHEMA_VERSION,
        seq,
        stamp_ns: seq * 1_000_000,
        q_rad: vec![0.3, 0.5, 0.6, 0.4],
        qd_rad_s: vec![0.0; 4],
        tau_nm: vec![0.0; 4],
        bumpers: vec![],
        contact_points_m: vec![],
        held: false,
    }
}

/// Wait (10 s at most, else fail naming `what`) until `ok`.
pub fn wait(what: &str, mut ok: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(10);
    while !ok() {
        assert!(Instant::now() < deadline, "{what} within 10 s");
        std::thread::sleep(Duration::from_millis(10));
    }
}
