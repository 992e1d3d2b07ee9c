//! The paper's findings, each on its scenario (issue 3, point 5), and the scenario files
//! themselves.

use crate::common::shared;
use std::collections::BTreeMap;

use scenario::catalog::{BUILTIN, load};
use scenario::findings::evaluate;

#[test]
fn every_finding_of_the_paper_holds() {
    let _machine = shared();
    let mut runs = BTreeMap::new();
    for (name, _) in BUILTIN {
        let s = load(name).unwrap();
        let r = cell::inprocess::run(&s, |_| {}).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(r.metrics.steps, s.steps());
        runs.insert(name.to_string(), r);
    }
    let findings = evaluate(&runs, &mut |s| cell::inprocess::run(s, |_| {})).unwrap();
    assert!(findings.len() >= 13, "{} findings", findings.len());
    let failed: Vec<_> =
        findings.iter().filter(|f| !f.holds).map(|f| format!("{}: {}", f.figure, f.statement)).collect();
    for f in &findings {
        eprintln!("[{}] {} {}", if f.holds { "ok" } else { "NO" }, f.figure, f.statement);
    }
    assert!(failed.is_empty(), "findings not reproduced:\n{}", failed.join("\n"));
}

#[test]
fn scenario_files_are_strict_and_checked() {
    let _machine = shared();
    let base = BUILTIN[0].1;
    // A typo in a field name is an error, not a silent default.
    let typo = base.replace("d_m_m = 0.2", "d_mm = 0.2");
    let e = scenario::Scenario::from_toml(&typo, "typo.toml").unwrap_err().to_string();
    assert!(e.contains("typo.toml") && e.contains("d_mm"), "{e}");
    let bad = base.replace("duration_s = 2.0", "duration_s = -1.0");
    assert!(scenario::Scenario::from_toml(&bad, "x").unwrap_err().to_string().contains("duration_s"));
    let bad = base.replace("d_b_m = 0.005", "d_b_m = 0.5");
    assert!(scenario::Scenario::from_toml(&bad, "x").unwrap_err().to_string().contains("d_b_m"));
    let bad = base.replace("q0_rad = [-0.6, 1.2, 0.9, 0.6]", "q0_rad = [-0.6, 1.2, 0.9]");
    assert!(scenario::Scenario::from_toml(&bad, "x").unwrap_err().to_string().contains("q0_rad"));
    let bad = base.replace("robot = \"lab-arm\"", "robot = \"ur5\"");
    assert!(scenario::Scenario::from_toml(&bad, "x").unwrap_err().to_string().contains("ur5"));
    let bad = base.replace("radius_m = 0.03", "radius_m = nan");
    let s = scenario::Scenario::from_toml(&bad, "x");
    assert!(s.is_err() || cell::inprocess::run(&s.unwrap(), |_| {}).is_err(), "NaN radius accepted");
    let unreachable = base.replace("from_m = [0.45, 0.25, 0.0]", "from_m = [2.0, 0.0, 0.0]");
    let e = cell::inprocess::run(&scenario::Scenario::from_toml(&unreachable, "x").unwrap(), |_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("out of reach"), "{e}");
    assert!(load("no-such-scenario").unwrap_err().to_string().contains("veer scenario list"));
}

#[test]
fn metrics_hold_the_documented_fields() {
    let _machine = shared();
    let r = cell::inprocess::run(&load("dual-lwr-self-collision").unwrap(), |_| {}).unwrap();
    let v = serde_json::to_value(&r.metrics).unwrap();
    for key in [
        "scenario",
        "method",
        "steps",
        "min_distance_m",
        "min_distance_per_link_m",
        "max_tracking_error_m",
        "rms_tracking_error_m",
        "max_contact_force_n",
        "contact_time_s",
        "aborted",
        "step_time_us",
        "min_inter_arm_distance_m",
    ] {
        assert!(v.get(key).is_some(), "metrics lack {key}: {v}");
    }
    assert_eq!(v["min_distance_per_link_m"].as_array().unwrap().len(), 14);
    for p in ["p50", "p99", "max"] {
        assert!(v["step_time_us"][p].as_f64().unwrap() > 0.0);
    }
}
