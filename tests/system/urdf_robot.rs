//! Robots from URDF in scenarios: a built-in robot exported with `veer model urdf`, named by
//! a scenario file as `robot = "robot.urdf"` (relative to the file), runs the same avoidance
//! scenario with the same metrics as the built-in (to 1e-9 relative: the URDF text carries
//! every number at full precision, the roll-pitch-yaw round trip of the joint origins may
//! move the last bits).

use crate::common;
use crate::common::shared;
use serde_json::Value;

fn metrics(args: &[&str], out: &std::path::Path) -> Value {
    let o = common::veer()
        .args(["scenario", "run"])
        .args(args)
        .arg("--out")
        .arg(out)
        .args(["--no-plots", "--no-recording"])
        .output()
        .unwrap();
    assert!(o.status.success(), "veer scenario run {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    let mut m: Value = serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    m.as_object_mut().unwrap().remove("step_time_us");
    m
}

fn close(a: &Value, b: &Value, path: &str) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!((x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1e-3), "{path}: {x} vs {y}");
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{path}");
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                close(p, q, &format!("{path}[{i}]"));
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(x.keys().collect::<Vec<_>>(), y.keys().collect::<Vec<_>>(), "{path}");
            for (k, p) in x {
                close(p, &y[k], &format!("{path}.{k}"));
            }
        }
        _ => assert_eq!(a, b, "{path}"),
    }
}

fn same_metrics_from_urdf(name: &str, robot: &str) {
    let dir = common::tmp("urdf-robot", name);
    let export = common::veer().args(["model", "urdf", robot]).output().unwrap();
    assert!(export.status.success(), "{}", String::from_utf8_lossy(&export.stderr));
    std::fs::write(dir.join("robot.urdf"), &export.stdout).unwrap();
    let (_, text) = scenario::catalog::BUILTIN.iter().find(|(n, _)| *n == name).unwrap();
    let line = format!("robot = \"{robot}\"");
    assert!(text.contains(&line), "{name} names its robot as {line}");
    let file = dir.join("scenario.toml");
    std::fs::write(&file, text.replace(&line, "robot = \"robot.urdf\"")).unwrap();
    let built_in = metrics(&[name], &dir.join("built-in"));
    // Run from another folder: the URDF is found beside the scenario file.
    let from_urdf = metrics(&[file.to_str().unwrap()], &dir.join("from-urdf"));
    assert!(built_in["steps"].as_u64().unwrap() > 100);
    close(&built_in, &from_urdf, name);
}

#[test]
fn the_dual_lwr_from_urdf_avoids_itself_as_the_built_in_does() {
    let _machine = shared();
    same_metrics_from_urdf("dual-lwr-self-collision", "dual-lwr");
}

#[test]
fn the_lab_arm_from_urdf_avoids_the_obstacle_as_the_built_in_does() {
    let _machine = shared();
    same_metrics_from_urdf("fig4a-ex", "lab-arm");
}

#[test]
fn a_missing_or_bad_urdf_is_named() {
    let _machine = shared();
    let dir = common::tmp("urdf-robot", "bad");
    let (_, text) = scenario::catalog::BUILTIN.iter().find(|(n, _)| *n == "fig4a-ex").unwrap();
    let file = dir.join("missing.toml");
    std::fs::write(&file, text.replace("robot = \"lab-arm\"", "robot = \"nowhere.urdf\"")).unwrap();
    let o = common::veer().args(["scenario", "run"]).arg(&file).arg("--out").arg(dir.join("out")).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("nowhere.urdf"), "{err}");
    std::fs::write(dir.join("bad.urdf"), "<robot name=\"x\"><link name=\"a\"/></robot>").unwrap();
    let file = dir.join("bad.toml");
    std::fs::write(&file, text.replace("robot = \"lab-arm\"", "robot = \"bad.urdf\"")).unwrap();
    let o = common::veer().args(["scenario", "run"]).arg(&file).arg("--out").arg(dir.join("out")).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("bad.urdf"), "{err}");
}
