//! veer's kinematics and dynamics against Pinocchio 4.1.
//!
//! The fixtures in `tools/reference/fixtures/` were written by
//! `tools/reference/make_fixtures.py` from the URDF that `veer model urdf` exports; this
//! test checks that the export is still that URDF, then compares every quantity of every
//! configuration: |veer − pinocchio| ≤ max(1e-9 · |pinocchio|, 1e-12).

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use std::path::PathBuf;

use serde_json::Value;
use sim::report::{ArmEvaluation, Evaluator};

const REL: f64 = 1e-9;
const ABS: f64 = 1e-12;

fn fixtures_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tools/reference/fixtures")
}

fn load(robot: &str) -> (String, Value) {
    let dir = fixtures_dir();
    let urdf = std::fs::read_to_string(dir.join(format!("{robot}.urdf"))).expect("fixture URDF");
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join(format!("{robot}.json"))).expect("fixture JSON"))
            .expect("fixture parses");
    (urdf, json)
}

fn vec_of(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(|x| x.as_f64().expect("number")).collect()
}

fn mat_of(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().expect("rows").iter().map(vec_of).collect()
}

/// Largest violation ratio |a − b| / max(REL·|b|, ABS); ≤ 1 passes.
fn check(what: &str, ours: &[f64], theirs: &[f64], worst: &mut (f64, String)) {
    assert_eq!(ours.len(), theirs.len(), "{what}: length");
    for (k, (a, b)) in ours.iter().zip(theirs).enumerate() {
        let tol = (REL * b.abs()).max(ABS);
        let ratio = (a - b).abs() / tol;
        if ratio > worst.0 {
            *worst = (ratio, format!("{what}[{k}]: veer {a:e} vs pinocchio {b:e}"));
        }
    }
}

fn compare(robot: &str, cell: &sim::Cell, fixture: &Value) -> (f64, String) {
    let mut eval = Evaluator::new(cell);
    let mut worst = (0.0, String::new());
    let cases = fixture["cases"].as_array().expect("cases");
    assert!(cases.len() >= 20, "{robot}: too few fixture cases");
    for (c, case) in cases.iter().enumerate() {
        let (q, qd, qdd) = (vec_of(&case["q"]), vec_of(&case["qd"]), vec_of(&case["qdd"]));
        let ours: Vec<ArmEvaluation> = eval.evaluate(cell, &q, &qd, &qdd);
        let theirs = case["arms"].as_array().expect("arms");
        assert_eq!(ours.len(), theirs.len());
        for (a, (o, t)) in ours.iter().zip(theirs).enumerate() {
            let tag = |f: &str| format!("{robot} case {c} arm {a} {f}");
            check(&tag("ee_pos"), o.ee_pos.as_slice(), &vec_of(&t["ee_pos"]), &mut worst);
            let flat = |m: Vec<Vec<f64>>| m.into_iter().flatten().collect::<Vec<_>>();
            let rot: Vec<f64> =
                (0..3).flat_map(|r| (0..3).map(move |k| (r, k))).map(|(r, k)| o.ee_rot[(r, k)]).collect();
            check(&tag("ee_rot"), &rot, &flat(mat_of(&t["ee_rot"])), &mut worst);
            let n = o.jacobian.ncols();
            let jac: Vec<f64> =
                (0..6).flat_map(|r| (0..n).map(move |k| (r, k))).map(|(r, k)| o.jacobian[(r, k)]).collect();
            check(&tag("J"), &jac, &flat(mat_of(&t["J"])), &mut worst);
            let h: Vec<f64> =
                (0..n).flat_map(|r| (0..n).map(move |k| (r, k))).map(|(r, k)| o.mass_matrix[(r, k)]).collect();
            check(&tag("H"), &h, &flat(mat_of(&t["H"])), &mut worst);
            check(&tag("h"), o.coriolis.as_slice(), &vec_of(&t["h"]), &mut worst);
            check(&tag("g"), o.gravity.as_slice(), &vec_of(&t["g"]), &mut worst);
            check(&tag("tau"), o.tau.as_slice(), &vec_of(&t["tau"]), &mut worst);
        }
    }
    worst
}

fn run(robot: &str) {
    let (urdf, fixture) = load(robot);
    let cell = sim::robots::builtin(robot).expect("built-in");
    let exported = sim::urdf::to_urdf_string(&cell).expect("export");
    assert!(
        exported.trim() == urdf.trim(),
        "{robot}: the model changed since the fixtures were made; run tools/reference/make_fixtures.py"
    );
    let worst = compare(robot, &cell, &fixture);
    eprintln!("{robot}: worst agreement ratio {:.3} at {}", worst.0, worst.1);
    assert!(worst.0 <= 1.0, "{robot}: outside 1e-9 rel / 1e-12 abs: {} (ratio {:.2})", worst.1, worst.0);
    // The same numbers from the model read back from the URDF Pinocchio loaded.
    let imported = sim::urdf::from_urdf_str(&urdf).expect("import").cell;
    let worst = compare(robot, &imported, &fixture);
    assert!(worst.0 <= 1.0, "{robot} (from URDF): outside tolerance: {} (ratio {:.2})", worst.1, worst.0);
}

#[test]
fn lab_arm_matches_pinocchio() {
    run("lab-arm");
}

#[test]
fn lwr_matches_pinocchio() {
    run("lwr");
}

#[test]
fn dual_lwr_matches_pinocchio() {
    run("dual-lwr");
}
