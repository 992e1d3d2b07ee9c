//! System tests of `veer model`: the real binary against the Pinocchio fixtures, and its
//! errors on bad input.

use crate::common;
use crate::common::shared;
use std::path::PathBuf;

use crate::common::veer;

use serde_json::{Value, json};

fn fixtures() -> PathBuf {
    common::repo().join("tools/reference/fixtures")
}

fn tmp(name: &str, text: &str) -> PathBuf {
    let p = common::tmp("model-cli", name).join(name);
    std::fs::write(&p, text).expect("write temp");
    p
}

fn flat(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(flat).collect(),
        Value::Number(n) => vec![n.as_f64().expect("f64")],
        other => panic!("unexpected {other}"),
    }
}

#[test]
fn urdf_export_and_eval_match_pinocchio_for_every_robot() {
    let _machine = shared();
    for robot in ["lab-arm", "lwr", "dual-lwr"] {
        let out = veer().args(["model", "urdf", robot]).output().expect("run veer");
        assert!(out.status.success(), "{robot}: {}", String::from_utf8_lossy(&out.stderr));
        let committed = std::fs::read_to_string(fixtures().join(format!("{robot}.urdf"))).expect("fixture");
        assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), committed.trim(), "{robot}: exported URDF changed");

        let fixture: Value =
            serde_json::from_str(&std::fs::read_to_string(fixtures().join(format!("{robot}.json"))).expect("fixture"))
                .expect("json");
        let cases = fixture["cases"].as_array().expect("cases");
        let configs: Vec<Value> = cases.iter().map(|c| json!({"q": c["q"], "qd": c["qd"], "qdd": c["qdd"]})).collect();
        let file = tmp(&format!("{robot}.json"), &serde_json::to_string(&configs).expect("json"));
        let out = veer().args(["model", "eval", robot, "--configs"]).arg(&file).output().expect("run veer");
        assert!(out.status.success(), "{robot}: {}", String::from_utf8_lossy(&out.stderr));
        let got: Value = serde_json::from_slice(&out.stdout).expect("eval prints JSON");
        let got = got.as_array().expect("list");
        assert_eq!(got.len(), cases.len());
        for (c, (g, case)) in got.iter().zip(cases).enumerate() {
            let arms: Vec<&Value> =
                if robot == "dual-lwr" { g["arms"].as_array().expect("arms").iter().collect() } else { vec![g] };
            for (a, (ours, theirs)) in arms.iter().zip(case["arms"].as_array().expect("arms")).enumerate() {
                for key in ["ee_pos", "ee_rot", "J", "H", "h", "g", "tau"] {
                    let (x, y) = (flat(&ours[key]), flat(&theirs[key]));
                    assert_eq!(x.len(), y.len(), "{robot} case {c} arm {a} {key} shape");
                    for (k, (p, q)) in x.iter().zip(&y).enumerate() {
                        assert!(
                            (p - q).abs() <= (1e-9 * q.abs()).max(1e-12),
                            "{robot} case {c} arm {a} {key}[{k}]: {p} vs {q}"
                        );
                    }
                }
            }
        }
    }
}

fn expect_input_error(args: &[&str], configs: Option<&str>, needles: &[&str]) {
    let mut cmd = veer();
    cmd.args(args);
    if let Some(text) = configs {
        cmd.arg("--configs").arg(tmp(&format!("bad-{}.json", needles.join("-").replace(['"', ' ', '/'], "")), text));
    }
    let out = cmd.output().expect("run veer");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: expected exit 2, stderr: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: stderr lacks `{n}`: {err}");
    }
}

#[test]
fn bad_input_exits_2_with_a_clear_error() {
    let _machine = shared();
    let eval = ["model", "eval", "lab-arm"];
    expect_input_error(&eval, Some("[{\"q\": [0, 0, 0]}]"), &["configuration 0", "\"q\"", "3 values", "4 joints"]);
    expect_input_error(
        &eval,
        Some("[{\"q\": [0, 0, 0, 0]}, {\"q\": [0, 0, \"NaN\", 0]}]"),
        &["configuration 1", "q[2]"],
    );
    expect_input_error(
        &eval,
        Some("[{\"q\": [0, 0, 0, 0], \"qdd\": [0, 1e999, 0, 0]}]"),
        &["configuration 0", "qdd[1]", "not finite"],
    );
    expect_input_error(&eval, Some("[{\"q\": [0, 0, 0, 0], \"qd\": [0, 0, 0]}]"), &["configuration 0", "\"qd\""]);
    expect_input_error(&eval, Some("[{\"qd\": [0, 0, 0, 0]}]"), &["configuration 0", "\"q\" is missing"]);
    expect_input_error(&eval, Some("{\"q\": [0, 0, 0, 0]}"), &["list"]);
    expect_input_error(&eval, Some("[{\"q\": [0, 0, 0, 0]"), &["not valid JSON"]);
    expect_input_error(
        &["model", "eval", "dual-lwr"],
        Some("[{\"q\": [0, 0, 0, 0, 0, 0, 0]}]"),
        &["7 values", "14 joints"],
    );
    expect_input_error(
        &["model", "eval", "lab-arm", "--configs", "/nonexistent/configs.json"],
        None,
        &["cannot read", "/nonexistent/configs.json"],
    );
    expect_input_error(&["model", "urdf", "no-such-robot"], None, &["unknown robot `no-such-robot`", "lab-arm"]);
    let bad_urdf = tmp("bad.urdf", "<robot name=\"x\"><link name=\"a\"/></robot>");
    expect_input_error(&["model", "urdf", bad_urdf.to_str().expect("utf8")], None, &["no revolute"]);
}

#[test]
fn a_user_urdf_round_trips_through_the_cli() {
    let _machine = shared();
    // Export the LWR, load it back as a user's file, and get the same numbers.
    let out = veer().args(["model", "urdf", "lwr"]).output().expect("run veer");
    let path = tmp("user-lwr.urdf", &String::from_utf8_lossy(&out.stdout));
    let cfg = tmp("one.json", "[{\"q\": [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7], \"qd\": [1, 0, 0, 0, 0, 0, 1]}]");
    let a = veer().args(["model", "eval", "lwr", "--configs"]).arg(&cfg).output().expect("run");
    let b = veer().args(["model", "eval"]).arg(&path).arg("--configs").arg(&cfg).output().expect("run");
    assert!(a.status.success() && b.status.success(), "{}", String::from_utf8_lossy(&b.stderr));
    let (x, y): (Value, Value) =
        (serde_json::from_slice(&a.stdout).expect("json"), serde_json::from_slice(&b.stdout).expect("json"));
    for (p, q) in flat(&x[0]["tau"]).iter().zip(flat(&y[0]["tau"])) {
        assert!((p - q).abs() < 1e-12);
    }
}
