//! A client in another language: PyPI eclipse-zenoh 1.10 lists the liveliness tokens and
//! decodes arm states from a running `veer up` (tools/clients/zenoh_client.py). Without
//! the package it fails with the install hint (`tools/test` installs it), unless
//! `VEER_SKIP_EXTERNAL` is set.

use crate::common;
use crate::common::shared;
use std::process::Stdio;

#[test]
fn python_zenoh_client_sees_veer_up() {
    let _machine = shared();
    if !common::have_python_zenoh() {
        return;
    }
    let port = common::free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let cell = format!("py{port}");
    let _up = common::adopt(
        common::veer()
            .args(["up", "--listen", &ep, "--cell", &cell])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let script = common::repo().join("tools/clients/zenoh_client.py");
    let out = common::python()
        .arg(&script)
        .args(["--connect", &ep, "--cell", &cell, "--states", "20", "--timeout", "15"])
        .output()
        .unwrap();
    assert!(out.status.success(), "client failed: {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let alive: Vec<&str> = v["alive"].as_array().unwrap().iter().map(|a| a.as_str().unwrap()).collect();
    for s in ["control", "perceive", "sim"] {
        assert!(alive.contains(&s), "{s} not alive: {alive:?}");
    }
    let states = v["states"].as_array().unwrap();
    assert!(states.len() >= 10, "{} states", states.len());
    let arms: std::collections::BTreeSet<&str> = states.iter().map(|s| s["arm"].as_str().unwrap()).collect();
    assert!(arms.contains("left") && arms.contains("right"), "{arms:?}");
    for s in states {
        assert_eq!(s["version"], u64::from(protocol::SCHEMA_VERSION));
        assert_eq!(s["q_rad"].as_array().unwrap().len(), 7);
        assert!(s["q_rad"].as_array().unwrap().iter().all(|x| x.as_f64().unwrap().is_finite()));
    }
}
