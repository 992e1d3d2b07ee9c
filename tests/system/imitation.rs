//! System tests of the imitation experiment (section 6.2, Figs. 14 and 16): the real binary
//! plays the CMU capture into two LWRs with avoidance between the arms as the primary task.

use crate::common;
use crate::common::shared;
use std::path::{Path, PathBuf};

use crate::common::veer;
use serde_json::Value;

fn run(scenario: &str, out: &Path, extra: &[&str]) -> Value {
    let o = veer()
        .args(["scenario", "run", scenario, "--no-plots", "--no-recording", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap()
}

fn num(m: &Value, key: &str) -> f64 {
    m[key].as_f64().unwrap_or_else(|| panic!("metrics.json has no number {key}: {m}"))
}

/// Scenario `name` with avoidance switched off in effect (thresholds of 1–2 mm; `d_i` was
/// `d_i`), as a scenario file beside the test's output.
fn without_avoidance(name: &str, d_i: &str, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(common::repo().join(format!("scenarios/{name}.toml"))).unwrap();
    let text = text
        .replace(&format!("name = \"{name}\""), &format!("name = \"{name}-off\""))
        .replace("d_m_m = 0.1", "d_m_m = 0.002")
        .replace(&format!("d_i_m = {d_i}"), "d_i_m = 0.004")
        .replace("d_b_m = 0.01", "d_b_m = 0.001");
    assert!(
        text.contains("d_i_m = 0.004") && text.contains("d_m_m = 0.002"),
        "the scenario's thresholds moved: update this test"
    );
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("off.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn the_arms_imitate_and_never_come_closer_than_d_b() {
    let _machine = shared();
    let dir = common::tmp("imitation", "pt");
    let m = run("dual-lwr-imitation", &dir, &[]);
    assert_eq!(m["method"], "PT");
    let d_b = 0.01;
    let closest = num(&m, "min_inter_arm_distance_m");
    assert!(closest >= d_b, "the arms came {closest} m close, below d_b = {d_b} m");
    // The arms follow the person where avoidance lets them: the error is small while
    // avoidance is inactive, and avoidance does act part of the time.
    let rms = num(&m, "imitation_error_rms_rad");
    let max = num(&m, "imitation_error_max_rad");
    let active = num(&m, "avoidance_active_fraction");
    assert!(rms < 0.15, "imitation RMS error {rms} rad with avoidance inactive");
    assert!(max > rms, "max {max} ≥ rms {rms}");
    assert!((0.05..0.95).contains(&active), "avoidance active {active} of the time");

    // The same motion without avoidance brings the arms closer than d_b: avoidance is what
    // keeps them apart.
    let off = without_avoidance("dual-lwr-imitation", "0.2", &common::tmp("imitation", "off-file"));
    let m_off = run(off.to_str().unwrap(), &common::tmp("imitation", "off"), &[]);
    let closest_off = num(&m_off, "min_inter_arm_distance_m");
    assert!(closest_off < d_b, "without avoidance the arms stay {closest_off} m apart: the test shows nothing");
}

#[test]
fn a_robot_keeps_clear_of_a_persons_swinging_arm() {
    let _machine = shared();
    // The person's limbs are capsule obstacles of the world: the recorded distance is to them.
    let m = run("lwr-person", &common::tmp("imitation", "person"), &[]);
    let closest = num(&m, "min_distance_m");
    assert!(closest >= 0.01, "the arm came {closest} m close to the person, below d_b = 10 mm");
    assert_eq!(m["aborted"], false);
    assert_eq!(num(&m, "max_contact_force_n"), 0.0, "no contact with the person");
    let off = without_avoidance("lwr-person", "0.35", &common::tmp("imitation", "person-off-file"));
    let m_off = run(off.to_str().unwrap(), &common::tmp("imitation", "person-off"), &[]);
    let closest_off = num(&m_off, "min_distance_m");
    assert!(closest_off < 0.0, "without avoidance the person's arm passes through the robot's: {closest_off} m");
    assert!(num(&m_off, "max_contact_force_n") > 0.0, "and the simulator feels it");
}

#[test]
fn any_bvh_can_be_played_and_a_bad_one_is_refused() {
    let _machine = shared();
    // The shipped capture given as a file plays exactly as the built-in one.
    let dir = common::tmp("imitation", "bvh");
    let file = common::repo().join("data/mocap/cmu_131_01_scaled.bvh");
    let builtin = run("dual-lwr-imitation", &common::tmp("imitation", "builtin"), &[]);
    let given = run("dual-lwr-imitation", &dir, &["--bvh", file.to_str().unwrap()]);
    for key in ["min_inter_arm_distance_m", "imitation_error_rms_rad", "imitation_error_max_rad"] {
        assert_eq!(builtin[key], given[key], "{key}");
    }
    // A capture with a bad channel count: exit code 2, the line and the joint named.
    let text = std::fs::read_to_string(&file).unwrap().replacen(
        "CHANNELS 3 Zrotation Xrotation Yrotation",
        "CHANNELS 2 Zrotation Xrotation Yrotation",
        1,
    );
    let refused = |text: String| {
        let bad = dir.join("bad.bvh");
        std::fs::write(&bad, text).unwrap();
        let o = veer()
            .args(["scenario", "run", "dual-lwr-imitation", "--no-plots", "--no-recording", "--out"])
            .arg(dir.join("bad"))
            .arg("--bvh")
            .arg(&bad)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "a bad capture is a usage error");
        assert!(!dir.join("bad/metrics.json").exists(), "nothing is written for a bad capture");
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let err = refused(text);
    assert!(err.contains("line 102") && err.contains("LeftShoulder") && err.contains("declares 2 channels"), "{err}");
    // A capture without the arms' joints.
    let err = refused(std::fs::read_to_string(&file).unwrap().replace("JOINT RightElbow", "JOINT RightKnob"));
    assert!(err.contains("no joint for right_elbow"), "{err}");
}

#[test]
fn lockstep_services_imitate_exactly_as_the_in_process_run() {
    let _machine = shared();
    // The person is perception's: the capture played at the simulator's clock, the mapping's
    // limiter stepped once per state. Over the bus it must give the in-process numbers.
    let (a, b) = common::lockstep_and_in_process("dual-lwr-imitation", &common::tmp("imitation", "lockstep"));
    assert_eq!(a, b, "lockstep over the bus differs from the in-process run");
    assert!(a["avoidance_active_fraction"].as_f64().unwrap() > 0.0, "avoidance acted");
}
