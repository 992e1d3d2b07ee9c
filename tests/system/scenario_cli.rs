//! System tests of `veer scenario`: the real binary lists, runs and writes results.

use crate::common;
use crate::common::shared;
use std::path::PathBuf;

use crate::common::veer;

use serde_json::Value;

fn tmp(name: &str) -> PathBuf {
    let d = common::tmp("scenario-cli", name);
    let _ = std::fs::remove_dir(&d);
    d
}

/// The built-in scenarios, from the catalogue.
fn all() -> impl Iterator<Item = &'static str> {
    scenario::catalog::BUILTIN.iter().map(|(name, _)| *name)
}

fn is_png(p: &std::path::Path) -> bool {
    std::fs::read(p).map(|b| b.len() > 1000 && b.starts_with(b"\x89PNG\r\n\x1a\n")).unwrap_or(false)
}

#[test]
fn the_catalogue_holds_every_scenario_file() {
    let _machine = shared();
    let mut files: Vec<String> = std::fs::read_dir(common::repo().join("scenarios"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    files.sort();
    let mut names: Vec<String> = all().map(String::from).collect();
    names.sort();
    assert_eq!(files, names, "scenarios/*.toml and scenario::catalog::BUILTIN differ");
}

#[test]
fn list_names_every_scenario() {
    let _machine = shared();
    let out = veer().args(["scenario", "list"]).output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for name in all() {
        assert!(text.lines().any(|l| l.starts_with(name)), "{name} not listed:\n{text}");
    }
}

#[test]
fn run_writes_metrics_and_plots() {
    let _machine = shared();
    let dir = tmp("one");
    let out = veer().args(["scenario", "run", "fig12-vf", "--out"]).arg(&dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let m: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["scenario"], "fig12-vf");
    assert_eq!(m["method"], "VF");
    assert_eq!(m["steps"], 800);
    assert!(m["min_distance_m"].as_f64().unwrap() > 0.0);
    assert_eq!(m["min_distance_per_link_m"].as_array().unwrap().len(), 4);
    for f in ["configurations.png", "distance.png", "tracking.png", "force.png"] {
        assert!(is_png(&dir.join(f)), "{f} missing or not a PNG");
    }
    assert!(String::from_utf8_lossy(&out.stderr).contains("100 %"), "progress shown");
}

#[test]
fn run_all_prints_one_table_and_every_finding() {
    let _machine = shared();
    let dir = tmp("all");
    let out = veer().args(["scenario", "run", "--all", "--no-plots", "--out"]).arg(&dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    for name in all() {
        assert!(dir.join(name).join("metrics.json").exists(), "{name}/metrics.json");
        assert!(text.lines().any(|l| l.starts_with(name)), "{name} not in the table");
    }
    assert!(!text.contains("[NO]"), "a finding failed:\n{text}");
    assert!(text.contains("16 of 16 findings reproduced"), "{text}");
}

#[test]
fn bad_scenarios_exit_2_with_the_reason() {
    let _machine = shared();
    let dir = tmp("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.toml");
    std::fs::write(&file, "name = \"x\"\nrobot = \"lab-arm\"\nduration_s = 1.0\ncontrol_rate_hz = 100.0\n[[arms]]\nq0_rad = [0, 0, 0, 0]\ntask = { kind = \"spiral\" }\n").unwrap();
    let out = veer().args(["scenario", "run"]).arg(&file).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml") && err.contains("spiral"), "{err}");
    let out = veer().args(["scenario", "run", "no-such-scenario"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("veer scenario list"));
}
