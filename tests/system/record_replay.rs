//! System tests of `veer record` and `veer replay`: a perception stream recorded from a
//! lockstep run replays into the controller and simulator in lockstep with the same
//! metrics; truncated, foreign, other-version and invalid recordings are refused before
//! anything is published.

use crate::common;
use crate::common::shared;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

use crate::common::{connect, free_port, interrupt, runtime, spawn, veer, wait_alive};
use serde_json::Value;

const SCENARIO: &str = "dual-lwr-imitation";

/// The lockstep simulator for 2 s of the scenario on `ep` in `cell`; its metrics.
fn sim(ep: &str, cell: &str, out: &Path) -> Value {
    let st = veer()
        .args([
            "sim",
            "--scenario",
            SCENARIO,
            "--lockstep",
            "--duration-s",
            "2",
            "--connect",
            ep,
            "--cell",
            cell,
            "--out",
        ])
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success(), "the simulator failed");
    let mut m: Value = serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    m.as_object_mut().unwrap().remove("step_time_us");
    m
}

#[test]
fn a_recorded_perception_stream_replays_to_the_same_metrics() {
    let _machine = shared();
    let dir = common::tmp("record", "lockstep");
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let file = dir.join("perception.mcap");
    let _router = spawn(&["router", "--listen", &ep], &dir.join("router.log"));
    let rt = runtime();

    // The live run, recorded: perception's obstacles, skeletons and targets.
    let cell = format!("r{port}");
    let mut rec = spawn(
        &["record", "perception/**", "arm/*/target", "-o", file.to_str().unwrap(), "--connect", &ep, "--cell", &cell],
        &dir.join("record.log"),
    );
    let live_control = spawn(
        &["control", "--scenario", SCENARIO, "--lockstep", "--connect", &ep, "--cell", &cell],
        &dir.join("control.log"),
    );
    let live_perceive = spawn(
        &["perceive", "--scenario", SCENARIO, "--lockstep", "--connect", &ep, "--cell", &cell],
        &dir.join("perceive.log"),
    );
    rt.block_on(async {
        let bus = connect(port, &cell).await;
        for s in ["record", "control", "perceive"] {
            wait_alive(&bus, s).await;
        }
    });
    let live = sim(&ep, &cell, &dir.join("live"));
    std::thread::sleep(Duration::from_millis(500));
    assert!(interrupt(&mut rec, Duration::from_secs(10)).success(), "the recorder closes its file on Ctrl-C");
    drop((live_control, live_perceive));
    let log = std::fs::read_to_string(dir.join("record.log")).unwrap();
    assert!(log.contains("recording closed"), "{log}");

    // The replay in place of perception, into a fresh controller and simulator.
    let cell2 = format!("p{port}");
    let _control = spawn(
        &["control", "--scenario", SCENARIO, "--lockstep", "--connect", &ep, "--cell", &cell2],
        &dir.join("control2.log"),
    );
    let _replay = spawn(
        &["replay", file.to_str().unwrap(), "--scenario", SCENARIO, "--lockstep", "--connect", &ep, "--cell", &cell2],
        &dir.join("replay.log"),
    );
    rt.block_on(async {
        let bus = connect(port, &cell2).await;
        for s in ["control", "replay"] {
            wait_alive(&bus, s).await;
        }
    });
    let replayed = sim(&ep, &cell2, &dir.join("replayed"));
    assert_eq!(replayed, live, "the replayed run differs from the live run it was recorded from");
    assert_eq!(live["steps"], 1000, "2 s at 500 Hz");

    // What was recorded: MCAP channels named by key, veer's schemas with their version.
    let bytes = std::fs::read(&file).unwrap();
    let mut per_topic: BTreeMap<String, usize> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.channel.message_encoding, "postcard");
        assert_eq!(m.channel.metadata.get("schema_version"), Some(&protocol::SCHEMA_VERSION.to_string()));
        *per_topic.entry(format!("{} {}", m.channel.topic, m.channel.schema.as_ref().unwrap().name)).or_default() += 1;
    }
    for want in [
        format!("veer/{cell}/perception/obstacles veer.ObstacleSet"),
        format!("veer/{cell}/perception/skeleton veer.Skeleton"),
        format!("veer/{cell}/arm/left/target veer.TaskTarget"),
        format!("veer/{cell}/arm/right/target veer.TaskTarget"),
    ] {
        let n = per_topic.get(&want).copied().unwrap_or(0);
        assert!(n >= 1000, "{want}: {n} messages for 1000 steps ({per_topic:?})");
    }
}

/// `veer replay FILE` on a session of its own: exit code and stderr.
fn replay(file: &Path) -> (Option<i32>, String) {
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let o = veer().arg("replay").arg(file).args(["--listen", &ep]).output().unwrap();
    (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
}

/// A one-message MCAP file with a veer-like channel.
fn write_mcap(path: &Path, schema: &str, version: &str, data: &[u8]) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::Writer::new(f).unwrap();
    let s = w.add_schema(schema, "veer-postcard", b"").unwrap();
    let meta = BTreeMap::from([("schema_version".to_string(), version.to_string())]);
    let c = w.add_channel(s, "veer/lab/arm/left/target", "postcard", &meta).unwrap();
    let header = mcap::records::MessageHeader { channel_id: c, sequence: 1, log_time: 1, publish_time: 1 };
    w.write_to_known_channel(&header, data).unwrap();
    w.finish().unwrap();
}

#[test]
fn bad_recordings_are_refused_before_anything_is_published() {
    let _machine = shared();
    let dir = common::tmp("record", "bad");
    let target = protocol::encode(&protocol::TaskTargetMsg::new(
        1,
        protocol::TargetKind::Joint { q_rad: vec![0.1; 7], qd_rad_s: vec![0.0; 7] },
    ));
    // A good file, for contrast: it is accepted (and replays its one message).
    let good = dir.join("good.mcap");
    let now = protocol::SCHEMA_VERSION.to_string();
    let old = (protocol::SCHEMA_VERSION - 1).to_string();
    write_mcap(&good, "veer.TaskTarget", &now, &target);
    assert_eq!(recording::read(&good, recording::Strictness::Strict).unwrap().messages.len(), 1);

    // Cut short in its only chunk, as late as it can be and lose the message: nothing to
    // replay, and `--strict` says it is cut short. (Cut later, in its summary, the file still
    // replays its message: tests/system/record_kill.rs.)
    let bytes = std::fs::read(&good).unwrap();
    let cut = dir.join("cut.mcap");
    let at = (8..bytes.len())
        .rev()
        .find(|&n| {
            std::fs::write(&cut, &bytes[..n]).unwrap();
            recording::read(&cut, recording::Strictness::Recover).unwrap().messages.is_empty()
                && !recording::read(&cut, recording::Strictness::Recover).unwrap().end.is_complete()
        })
        .unwrap();
    assert!(at > 40, "{at} of {}", bytes.len());
    std::fs::write(&cut, &bytes[..at]).unwrap();
    let (code, err) = replay(&cut);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("no message to replay"), "{err}");
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let o = veer().arg("replay").arg(&cut).args(["--strict", "--listen", &ep]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("cut short") && err.contains("veer recover"), "{err}");

    // Not MCAP at all.
    let (code, err) = replay(&common::repo().join("data/mocap/cmu_131_01_scaled.bvh"));
    assert_eq!(code, Some(2));
    assert!(err.contains("not a readable MCAP file"), "{err}");

    // Another schema version, another program's schema, an invalid message.
    let other = dir.join("other.mcap");
    write_mcap(&other, "veer.TaskTarget", &old, &target);
    let (code, err) = replay(&other);
    assert_eq!(code, Some(2));
    assert!(err.contains(&format!("schema version {old}, this build reads version {now}")), "{err}");
    write_mcap(&other, "geometry_msgs/Pose", &now, &target);
    let (_, err) = replay(&other);
    assert!(err.contains("\"geometry_msgs/Pose\" is not one of veer's types"), "{err}");
    let nan = protocol::encode(&protocol::TaskTargetMsg::new(
        1,
        protocol::TargetKind::Joint { q_rad: vec![f64::NAN; 7], qd_rad_s: vec![0.0; 7] },
    ));
    write_mcap(&other, "veer.TaskTarget", &now, &nan);
    let (code, err) = replay(&other);
    assert_eq!(code, Some(2));
    assert!(err.contains("message 0") && err.contains("not finite"), "{err}");
}
