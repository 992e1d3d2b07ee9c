//! Issue 14, point 3: after an abort no link may come closer than it was when the task was
//! aborted. Each case that broke it is a regression test named after the case.
//!
//! "No closer" allows what no controller can take back: the servo follows a new command
//! with a lag (the simulator's velocity loop, 200 1/s), so a link closing at speed `v` when
//! the abort fires runs on a little; the bound is `v` times one control period.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use scenario::Scenario;
use scenario::catalog::load;

/// Around the abort of a run: the smallest link–obstacle distance at the abort step, the
/// smallest after it (m), the speed at which it was closing over the step before (m/s, ≥ 0)
/// and the abort time (s); `None` when the run did not abort.
fn around_abort(s: &Scenario) -> Option<(f64, f64, f64, f64)> {
    let r = veer::inprocess::run(s, |_| {}).unwrap();
    let t_abort = r.metrics.abort_time_s?;
    let series = &r.series;
    let k = series.t_s.iter().position(|&t| t >= t_abort - 1e-9).expect("abort step in the series");
    let after = series.min_distance_m[k + 1..].iter().copied().fold(f64::INFINITY, f64::min);
    let d = &series.min_distance_m;
    let closing_m_s = ((d[k - 1] - d[k]) / (series.t_s[k] - series.t_s[k - 1])).max(0.0);
    Some((d[k], after, closing_m_s, t_abort))
}

/// Whether a run kept the rule: closest after the abort ≥ the distance at it, less one
/// control period at the closing speed.
fn kept_clear(s: &Scenario, at: f64, after: f64, closing_m_s: f64) -> bool {
    after >= at - closing_m_s / s.control_rate_hz
}

/// The case of the issue: the lab arm tracking the Fig. 4 line with AP (d_m 0.2 m, d_i
/// 0.3 m, d_b 5 mm, v0 0.1 m/s), a 3 cm sphere at (0.2741, −0.1797, 0) m on the elbow's way.
/// The task conflicts with the obstacle; AP holds the elbow ~5 mm off it, chattering at the
/// joint velocity limits, and with the abort decided on the distance alone the links still
/// moved at 9–19 rad/s when it fired: the elbow ran 6.4 mm on, 1.4 mm into the sphere.
fn ap_sphere_0_2741_m0_1797() -> Scenario {
    let mut s = load("fig4b-ap").unwrap();
    s.name = "ap-sphere-0.2741--0.1797".into();
    s.obstacles[0].position_m = [0.2741, -0.1797, 0.0];
    s
}

#[test]
fn ap_sphere_0_2741_m0_1797_no_link_closer_after_the_abort() {
    let s = ap_sphere_0_2741_m0_1797();
    assert_eq!(s.controller.abort_horizon_s, 0.02, "the default stopping horizon");
    let (at, after, closing, t) = around_abort(&s).expect("the case aborts");
    eprintln!(
        "abort at {t:.4} s, {:.4} mm closing at {:.4} m/s; closest after it {:.4} mm",
        at * 1e3,
        closing,
        after * 1e3
    );
    assert!(
        kept_clear(&s, at, after, closing),
        "after the abort at {t} s a link came to {after} m; {at} m at the abort, closing at {closing} m/s"
    );
    assert!(at > s.controller.d_b_m, "the abort fired only inside d_b: {at} m");
}

/// Without the stopping horizon (the paper's rule) the same case runs into the sphere: what
/// the test above guards against, so the test can fail.
#[test]
fn ap_sphere_0_2741_m0_1797_without_the_horizon_penetrates() {
    let mut s = ap_sphere_0_2741_m0_1797();
    s.controller.abort_horizon_s = 0.0;
    let (at, after, closing, _) = around_abort(&s).expect("the case aborts");
    assert!(after < 0.0 && !kept_clear(&s, at, after, closing), "at the abort {at} m, after {after} m");
}
