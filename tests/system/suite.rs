//! System tests of `veer suite run` (issue 14): the real binary draws cases, runs every
//! applicable method on each, writes the tables, the plot and the case files; a case file
//! reruns alone to the same result, and a seed always draws the same case.

use crate::common;
use crate::common::shared;
use std::path::Path;

use crate::common::veer;
use serde_json::Value;

fn suite(out: &Path, args: &[&str]) -> String {
    let o = veer().args(["suite", "run"]).args(args).arg("--out").arg(out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "veer suite run {args:?}: {err}");
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn outcomes(out: &Path, family: &str) -> Vec<Value> {
    let v: Value = serde_json::from_slice(&std::fs::read(out.join(family).join("outcomes.json")).unwrap()).unwrap();
    v.as_array().unwrap().clone()
}

/// An outcome without its step time (wall clock: differs run to run).
fn deterministic(o: &Value) -> Value {
    let mut o = o.clone();
    o.as_object_mut().unwrap().remove("step_p99_us");
    o
}

#[test]
fn the_suite_writes_tables_plots_and_cases_that_rerun_alone() {
    let _machine = shared();
    let out = common::tmp("suite", "run");
    let stdout = suite(&out, &["planar", "dual-lwr", "--seeds", "2", "--jobs", "2"]);
    // Every applicable method of each family has a row, in the table printed and written.
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    for (family, methods) in
        [("planar", &["EX", "AP", "PT", "CF", "TF", "VF", "QP"][..]), ("dual-lwr", &["EX", "AP", "PT", "QP"][..])]
    {
        for m in methods {
            let row = format!("| {family} | {m} | all | 2 |");
            assert!(md.contains(&row) && stdout.contains(&row), "no row `{row}` in\n{md}");
        }
    }
    let rows: Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert!(rows.as_array().unwrap().iter().all(|r| r["cases"].as_u64().unwrap() >= 1));
    let png = std::fs::read(out.join("planar").join("min-distance.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 1000);
    let planar = outcomes(&out, "planar");
    assert_eq!(planar.len(), 2 * 7);
    assert_eq!(outcomes(&out, "dual-lwr").len(), 2 * 4);
    // Unsolved QP steps are counted (from the controller's status) for every method that
    // solves QPs: the QP baseline, and the escapes of EX, AP, PT and VF; CF and TF solve none.
    for o in &planar {
        let solves = !["CF", "TF"].contains(&o["method"].as_str().unwrap());
        assert_eq!(o["solver_failures"].is_u64(), solves, "{o}");
    }
    // Every kept case hit something without avoidance, so CF (which senses nothing) hits it.
    for o in planar.iter().filter(|o| o["method"] == "CF") {
        assert_eq!(o["collided"], true, "{o}");
    }
    // A case file reruns alone to the outcome the suite recorded.
    let o = planar.iter().find(|o| o["method"] == "AP").unwrap();
    let file = out.join("planar").join("cases").join(format!("planar-{}-ap.toml", o["seed"]));
    let rerun = common::tmp("suite", "rerun");
    let r = veer()
        .args(["scenario", "run"])
        .arg(&file)
        .arg("--out")
        .arg(&rerun)
        .args(["--no-plots", "--no-recording"])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let m: Value = serde_json::from_slice(&std::fs::read(rerun.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["min_distance_m"], o["min_distance_m"], "{file:?}");
    assert_eq!(m["aborted"], o["aborted"]);
    // The same seeds draw the same cases with the same outcomes (one job: another order).
    let again = common::tmp("suite", "again");
    suite(&again, &["planar", "--seeds", "2", "--jobs", "1", "--no-plots"]);
    let a: Vec<Value> = outcomes(&again, "planar").iter().map(deterministic).collect();
    let b: Vec<Value> = planar.iter().map(deterministic).collect();
    assert_eq!(a, b);
}

/// Issue 14, point 4: on the suite's feasible cases (the end-effector path clears every
/// obstacle by 5 cm) the methods that sense distances — EX, AP, PT, VF and the QP baseline —
/// never collide. A few seeds per Cartesian family here; `veer suite run --seeds 100` (the
/// README) is the benchmark. VF failed this on lab-arm seeds 0 and 1 before its escape after
/// an abort and the 60 ms stopping horizon (`tests/system/after_abort.rs`). And point 3 on every
/// case of these seeds, feasible or not: after an abort no link comes closer than at the
/// abort or than stopping the arm at once brings it (`closer_after_abort_m`).
#[test]
fn no_distance_method_collides_on_a_feasible_case() {
    let _machine = shared();
    let out = common::tmp("suite", "feasible");
    suite(&out, &["planar", "lwr", "--seeds", "6", "--no-plots"]);
    let (mut feasible, mut aborted) = (0, 0);
    for family in ["planar", "lwr"] {
        for o in outcomes(&out, family) {
            let method = o["method"].as_str().unwrap();
            if !["EX", "AP", "PT", "VF", "QP"].contains(&method) {
                continue;
            }
            if let Some(closer) = o["closer_after_abort_m"].as_f64() {
                aborted += 1;
                assert!(
                    closer <= scenario::suite::stats::CLOSER_TOLERANCE_M,
                    "{family} seed {} {method}: {closer} m closer after the abort than allowed",
                    o["seed"]
                );
            }
            if o["class"] != "feasible" {
                continue;
            }
            feasible += 1;
            assert_eq!(o["collided"], false, "{family} seed {} {method} collides: {o}", o["seed"]);
            assert!(o["min_distance_m"].as_f64().unwrap() > 0.0, "{o}");
        }
    }
    // Seeds 0–5 hold feasible cases in both families (the test would pass vacuously without).
    assert!(feasible >= 5 * 4, "only {feasible} feasible runs");
    assert!(aborted >= 10, "only {aborted} aborted runs to hold to the rule");
}

#[test]
fn bad_suite_flags_exit_2_naming_the_value() {
    let _machine = shared();
    let out = common::tmp("suite", "bad");
    for (args, says) in [
        (&["suite", "run", "nope"][..], "no suite family `nope`"),
        (&["suite", "run", "--seeds", "0"][..], "--seeds 0"),
        (&["suite", "run", "--jobs", "0"][..], "--jobs 0"),
    ] {
        let o = veer().args(args).arg("--out").arg(&out).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(says), "{args:?}: {err}");
    }
}

/// Suite case lwr seed 7 with the QP baseline (`tests/cases/lwr-7-qp.toml`): a box
/// oscillating at up to 0.19 m/s near the arm. With the velocity damper taking obstacles
/// as static, the damper held the link's own rate while the box ran into it: the case
/// aborted at 1.14 s, 4.4 mm out (tracking RMS 227 mm). With the damper relative to the
/// obstacle's velocity (as perception sends it) the link keeps pace: no abort, 15.8 mm clear.
#[test]
fn lwr_7_qp_keeps_pace_with_the_moving_box_instead_of_aborting() {
    let _machine = shared();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/cases/lwr-7-qp.toml");
    let s = scenario::catalog::load(path.to_str().unwrap()).unwrap();
    let r = cell::inprocess::run(&s, |_| {}).unwrap();
    let d_s = s.controller.d_b_m + s.controller.damper_margin_m;
    let d = r.metrics.min_distance_m.unwrap();
    assert!(!r.metrics.aborted, "aborted at {:?} s, {d} m", r.metrics.abort_time_s);
    assert!(d > d_s - 1e-3, "{d} m: the damper lets no point inside d_s = {d_s} m");
    assert_eq!(r.metrics.solver_failures, Some(0));
}

/// Suite case lwr seed 25 with VF (`tests/cases/lwr-25-vf.toml`): after the abort a moving
/// obstacle closes on a point its link barely moves; the escape's bound for that point
/// (keep pace with the obstacle, on a row of norm micrometres scaled to one) reached 10⁴ m/s,
/// the solver called the problem infeasible and the arm stopped instead of escaping, 113
/// steps. A bound above what any velocity within the limits reaches is now capped there.
#[test]
fn lwr_25_vf_escapes_with_every_step_solved() {
    let _machine = shared();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/cases/lwr-25-vf.toml");
    let s = scenario::catalog::load(path.to_str().unwrap()).unwrap();
    let r = cell::inprocess::run(&s, |_| {}).unwrap();
    assert!(r.metrics.aborted, "the case aborts (the escape runs)");
    assert_eq!(r.metrics.solver_failures, Some(0), "escape steps that did not solve");
    assert!(r.metrics.min_distance_m.unwrap() > s.controller.d_b_m);
}
