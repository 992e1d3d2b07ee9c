//! A client in another language: PyPI eclipse-zenoh 1.10 lists the liveliness tokens and
//! decodes arm states from a running `veer up` (tools/clients/zenoh_client.py). Without
//! Python or the package the test says it is skipped and why (`.ci/run` installs it).

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use std::path::PathBuf;
use std::process::{Command, Stdio};

#[test]
fn python_zenoh_client_sees_veer_up() {
    let probe = Command::new("python3").args(["-c", "import zenoh"]).output();
    match probe {
        Ok(o) if o.status.success() => {}
        Ok(o) => {
            eprintln!(
                "SKIPPED: python3 has no `zenoh` module (pip install eclipse-zenoh==1.10.*): {}",
                String::from_utf8_lossy(&o.stderr).trim()
            );
            return;
        }
        Err(e) => {
            eprintln!("SKIPPED: no python3 on this machine: {e}");
            return;
        }
    }
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let cell = format!("py{port}");
    let mut up = Command::new(env!("CARGO_BIN_EXE_veer"))
        .args(["up", "--listen", &ep, "--cell", &cell])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tools/clients/zenoh_client.py");
    let out = Command::new("python3")
        .arg(&script)
        .args(["--connect", &ep, "--cell", &cell, "--states", "20", "--timeout", "15"])
        .output()
        .unwrap();
    let _ = up.kill();
    let _ = up.wait();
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
        assert_eq!(s["version"], 1);
        assert_eq!(s["q_rad"].as_array().unwrap().len(), 7);
        assert!(s["q_rad"].as_array().unwrap().iter().all(|x| x.as_f64().unwrap().is_finite()));
    }
}
