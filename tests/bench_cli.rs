//! `veer bench`: bad flags are refused with the value named; the clock probe reports.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

mod common;

fn veer(args: &[&str]) -> std::process::Output {
    common::veer().args(args).output().unwrap()
}

#[test]
fn bad_flags_exit_2_naming_the_value() {
    for (args, needle) in [
        (&["bench", "clock", "--rate-hz", "nan"][..], "--rate-hz NaN"),
        (&["bench", "loop", "--rate-hz", "0"][..], "--rate-hz 0"),
        (&["bench", "loop", "--duration-s=-1"][..], "--duration-s -1"),
    ] {
        let out = veer(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn the_clock_probe_reports_lateness_and_counts() {
    let out = veer(&["bench", "clock", "--rate-hz", "200", "--duration-s", "0.25"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("wake-up lateness at 200 Hz: p50"), "{text}");
    assert!(text.contains(" of 50;"), "50 deadlines counted: {text}");
}
