//! Issue 14, point 3: after an abort no link may come closer than it was when the task was
//! aborted. Each case that broke it is a regression test named after the case.
//!
//! "No closer" allows what no controller can take back: a link closing fast when the abort
//! fires runs on while its arm brakes (the velocity loop's lag, the torque limits). The
//! reference is the same case with the arms commanded to stop at the abort
//! (`cell::inprocess::run_braking_from`): after the abort no link may come closer than at
//! the abort or, if that is closer, than stopping at once brings it
//! (`scenario::suite::stats::closer_after_abort`, which the suite applies to every case).

use crate::common::shared;
use scenario::Scenario;
use scenario::catalog::load;
use scenario::suite::stats::closer_after_abort;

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

/// (how much closer than allowed a link came after the abort, the smallest distance after
/// the abort, the same with the arms stopped at the abort) (m).
fn after_the_abort(s: &Scenario) -> (f64, f64, f64) {
    let r = cell::inprocess::run(s, |_| {}).unwrap();
    let t = r.metrics.abort_time_s.expect("the case aborts");
    let braked = cell::inprocess::run_braking_from(s, t).unwrap();
    let closer = closer_after_abort(&r, t, &braked).unwrap();
    let k = r.series.t_s.iter().position(|&x| x >= t - 1e-9).unwrap();
    let after_of = |d: &[f64]| d[k + 1..].iter().copied().fold(f64::INFINITY, f64::min);
    let (after, stopped) = (after_of(&r.series.min_distance_m), after_of(&braked.series.min_distance_m));
    eprintln!(
        "{}: abort at {t:.4} s, {:.4} mm then, {:.4} mm at least after ({:.4} mm stopping at once)",
        s.name,
        r.series.min_distance_m[k] * 1e3,
        after * 1e3,
        stopped * 1e3
    );
    (closer, after, stopped)
}

#[test]
fn ap_sphere_0_2741_m0_1797_no_link_closer_after_the_abort() {
    let _machine = shared();
    let s = ap_sphere_0_2741_m0_1797();
    assert_eq!(s.controller.abort_horizon(), 0.02, "the velocity level's default stopping horizon");
    let (closer, after, _) = after_the_abort(&s);
    assert_eq!(closer, 0.0, "a link came {closer} m closer after the abort");
    assert!(after > s.controller.d_b_m, "inside d_b after the abort: {after} m");
}

/// Without the stopping horizon (the paper's rule, the abort at `d_b` alone) the same case
/// aborts late, 4.7 mm out with the links still fast. The least-squares escape of before
/// broke the rule there (1.5 mm at least after the abort against 2.3 mm stopping at once);
/// the escape that closes on no critical point and asks its servo no more than the torque
/// limits keeps 2.9 mm, more than a stop. (It no longer reaches the sphere, where the
/// method's own command after the abort ran it 1.4 mm in.)
#[test]
fn ap_sphere_0_2741_m0_1797_without_the_horizon_aborts_late_and_the_escape_beats_a_stop() {
    let _machine = shared();
    let mut s = ap_sphere_0_2741_m0_1797();
    s.controller.abort_horizon_s = Some(0.0);
    let (closer, after, stopped) = after_the_abort(&s);
    assert_eq!(closer, 0.0, "{closer} m closer than allowed, {after} m after, {stopped} m stopping at once");
    assert!(after > stopped && stopped > 0.0, "the escape keeps {after} m, a stop {stopped} m");
}

/// Suite case planar 7 with EX (`veer suite run planar --seeds 8`; the file is the suite's):
/// the lab arm on a circle, a sphere beside the last link and a capsule beside the second.
/// After the abort, EX's own command (the nearest point's α_v drowning the other) flipped
/// between the two obstacles every step; the arm shook at twice its velocity limits, came
/// 10.9 mm closer than at the abort and 2.2 mm into the sphere. With the escape it keeps
/// 8.6 mm (a stop at the abort 8.2 mm).
#[test]
fn planar_7_ex_no_link_closer_after_the_abort() {
    let _machine = shared();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/cases/planar-7-ex.toml");
    let s = scenario::catalog::load(path.to_str().unwrap()).unwrap();
    let (closer, after, _) = after_the_abort(&s);
    assert_eq!(closer, 0.0, "a link came {closer} m closer after the abort");
    assert!(after > 0.0, "{after} m");
}

/// Suite case planar 0 with VF (`veer suite run planar --seeds 30`, feasible): the lab arm
/// (80 times heavier, as in Fig. 12) closes on a sphere at ~0.3 m/s; the task aborts 9 mm
/// out. VF's abort used to leave its proximity forces acting unprojected with joint damping
/// of K_n: the forces, thousands of newtons a few millimetres out, flung the arm in and out
/// of the sphere, 20.9 mm deep. Now VF escapes as the velocity level does (the escape followed
/// at `escape_gain_1_s`, 200 1/s, the torques clamped at the limits), and the torque level's
/// default stopping horizon is 60 ms: an arm whose torques are bounded needs more than the
/// 20 ms that suffice at the velocity level to stop. It aborts 20.6 mm out and keeps
/// 16.8 mm; stopping the arm at once at that abort would run it 4.3 mm into the sphere (at
/// its torque limits it cannot brake in time; the escape turns it away).
#[test]
fn planar_0_vf_keeps_clear_after_the_abort() {
    let _machine = shared();
    let s = planar_0_vf();
    assert_eq!(s.controller.abort_horizon(), 0.06, "the torque level's default stopping horizon");
    let (closer, after, _) = after_the_abort(&s);
    assert!(closer < 0.0016, "a link came {closer} m closer after the abort");
    assert!(after > 0.015, "{after} m after the abort");
}

/// The same case with the 20 ms horizon of before: the abort fires 7.2 mm out, and neither
/// the escape (2.1 mm in) nor stopping at once (5.7 mm in) keeps the arm, at its torque
/// limits, out of the sphere. So the test above can fail.
#[test]
fn planar_0_vf_with_a_20_ms_horizon_still_runs_in() {
    let _machine = shared();
    let mut s = planar_0_vf();
    s.controller.abort_horizon_s = Some(0.02);
    let (closer, after, _) = after_the_abort(&s);
    assert!(after < 0.0, "it stopped outside the sphere after all: {after} m ({closer} m closer)");
}

fn planar_0_vf() -> Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/cases/planar-0-vf.toml");
    scenario::catalog::load(path.to_str().unwrap()).unwrap()
}
