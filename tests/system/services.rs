//! System tests of the services as separate processes on loopback (a unique port per
//! test): lockstep reproduces the in-process metrics; liveliness; parameters over the
//! queryable; bad messages are dropped, counted and survived; the watchdog holds the arm
//! when the controller dies and resumes when it returns.

use crate::common;
use crate::common::shared;
use std::process::Stdio;
use std::time::{Duration, Instant};

use crate::common::{Proc, connect, free_port, runtime, signal, spawn, veer};

use protocol::{ArmCommand, CommandMode, SCHEMA_VERSION, arm, cell};
use serde_json::Value;

#[test]
fn lockstep_processes_reproduce_the_in_process_metrics() {
    let _machine = shared();
    let (a, b) = common::lockstep_and_in_process("fig10-tf", &common::tmp("services", "lockstep"));
    assert_eq!(a, b, "lockstep over the bus differs from the in-process run");
    assert!(a["contact_time_s"].as_f64().unwrap() > 0.0, "the scenario exercised contacts");
}

#[test]
fn the_qp_baseline_runs_as_services_as_it_runs_in_process() {
    let _machine = shared();
    // The QP baseline behind the same controller interface: the controller service runs it
    // from the scenario's parameters, to the same metrics as the in-process run.
    let (a, b) = common::lockstep_and_in_process("fig4-qp", &common::tmp("services", "lockstep-qp"));
    assert_eq!(a, b, "lockstep over the bus differs from the in-process run");
    let d = a["min_distance_m"].as_f64().unwrap();
    assert!(d > 0.005, "the QP kept clear of the obstacle: {d} m");
}

#[test]
fn liveliness_params_bad_messages_and_the_watchdog() {
    let _machine = shared();
    let dir = common::tmp("services", "live");
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let cellname = format!("t{port}");
    let scen = "fig4a-ex";
    let _s = spawn(
        &["sim", "--scenario", scen, "--listen", &ep, "--cell", &cellname, "--duration-s", "600"],
        &dir.join("sim.log"),
    );
    let _p = spawn(&["perceive", "--scenario", scen, "--connect", &ep, "--cell", &cellname], &dir.join("perceive.log"));
    let mut control =
        Some(spawn(&["control", "--scenario", scen, "--connect", &ep, "--cell", &cellname], &dir.join("control.log")));
    let rt = runtime();
    rt.block_on(async {
        let bus = connect(port, &cellname).await;
        // Liveliness: all three services appear.
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            let alive = bus.alive().await.unwrap();
            if ["control", "perceive", "sim"].iter().all(|s| alive.iter().any(|a| a == s)) {
                break;
            }
            assert!(Instant::now() < deadline, "services not alive: {alive:?}");
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
        let mut status = bus.subscriber(&arm::STATUS.topic(&cellname, "lab-arm")).await.unwrap();
        let st = status.next_timeout(Duration::from_secs(10)).await.expect("status flows");
        assert_eq!(st.method, protocol::Method::Ex);

        // Garbage on every input topic: dropped, counted, and nobody dies.
        let raw_state = bus.publisher(&arm::STATE.topic(&cellname, "lab-arm")).await.unwrap();
        let raw_obst = bus.publisher(&cell::OBSTACLES.topic(&cellname)).await.unwrap();
        let raw_target = bus.publisher(&arm::TARGET.topic(&cellname, "lab-arm")).await.unwrap();
        let raw_cmd = bus.publisher(&arm::COMMAND.topic(&cellname, "lab-arm")).await.unwrap();
        // On this host the services take these topics by the local path only (their Zenoh
        // subscriptions go while the controller and the simulator are linked): the garbage
        // goes once the test's publishers are linked too — the state's to the controller
        // (its own and the other arms' subscriptions: one arm here) and perception.
        let deadline = Instant::now() + Duration::from_secs(10);
        while raw_state.local_links() < 2 || raw_target.local_links() < 1 || raw_cmd.local_links() < 1 {
            assert!(Instant::now() < deadline, "the test's publishers are not linked to the services");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        for bytes in [vec![0xff, 0x00, 0x13], vec![], vec![0x02, 0x01, 0x02]] {
            raw_state.put_raw(bytes.clone()).await.unwrap();
            raw_obst.put_raw(bytes.clone()).await.unwrap();
            raw_target.put_raw(bytes.clone()).await.unwrap();
            raw_cmd.put_raw(bytes).await.unwrap();
        }
        // A well-formed command with NaN and one with the wrong joint count.
        raw_cmd
            .put(&ArmCommand {
                version: SCHEMA_VERSION,
                seq: 0,
                stamp_ns: 0,
                mode: CommandMode::Velocity,
                values: vec![0.0; 3],
            })
            .await
            .unwrap();
        raw_cmd
            .put_raw(protocol::encode(&ArmCommand {
                version: SCHEMA_VERSION,
                seq: 0,
                stamp_ns: 0,
                mode: CommandMode::Velocity,
                values: vec![f64::NAN; 4],
            }))
            .await
            .unwrap();
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let st = status.next_timeout(Duration::from_secs(5)).await.expect("controller still running after garbage");
            let total: u64 = st.dropped.iter().map(|d| d.count).sum();
            if total >= 3 {
                break;
            }
            assert!(Instant::now() < deadline, "drops not counted: {:?}", st.dropped);
        }

        // Parameters over the queryable change the controller's behaviour.
        // Reading takes no payload; a change on the reading key is refused and changes nothing.
        let read_key = protocol::cell::params(&cellname, protocol::Service::Control);
        let replies = bus.session().get(read_key.as_str()).payload(r#"{"method": "ap"}"#).await.unwrap();
        let err = replies
            .recv_async()
            .await
            .unwrap()
            .result()
            .expect_err("a change on the read key is refused")
            .payload()
            .to_bytes()
            .to_vec();
        assert!(String::from_utf8_lossy(&err).contains("only reads"), "{}", String::from_utf8_lossy(&err));
        let key = protocol::cell::params_set(&cellname, protocol::Service::Control, "operator");
        let replies = bus.session().get(key.as_str()).payload(r#"{"method": "ap"}"#).await.unwrap();
        let reply = replies.recv_async().await.unwrap();
        let text = String::from_utf8(reply.result().expect("params accepted").payload().to_bytes().to_vec()).unwrap();
        assert!(text.contains("\"ap\""), "{text}");
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let st = status.next_timeout(Duration::from_secs(5)).await.unwrap();
            if st.method == protocol::Method::Ap {
                assert_eq!(st.params_rev, 1, "the status carries the revision of the change");
                break;
            }
            assert_eq!(st.params_rev, 0);
            assert!(Instant::now() < deadline, "method did not change");
        }
        let replies = bus.session().get(key.as_str()).payload(r#"{"d_b_m": 5.0}"#).await.unwrap();
        let reply = replies.recv_async().await.unwrap();
        let err = String::from_utf8(
            reply.result().expect_err("an invalid parameter is refused").payload().to_bytes().to_vec(),
        )
        .unwrap();
        assert!(err.contains("d_b_m") && err.contains('5'), "the refusal names parameter and value: {err}");
        let st = status.next_timeout(Duration::from_secs(5)).await.unwrap();
        assert_eq!((st.params_rev, st.method), (1, protocol::Method::Ap), "a refused change changes nothing");

        // The simulator's rate is a parameter too: state stamps follow it.
        let mut state = bus.subscriber(&arm::STATE.topic(&cellname, "lab-arm")).await.unwrap();
        let sim_key = protocol::cell::params_set(&cellname, protocol::Service::Sim, "operator");
        let replies = bus.session().get(sim_key.as_str()).payload(r#"{"control_rate_hz": 0}"#).await.unwrap();
        assert!(replies.recv_async().await.unwrap().result().is_err(), "a zero rate is refused");
        let replies = bus.session().get(sim_key.as_str()).payload(r#"{"control_rate_hz": 100}"#).await.unwrap();
        assert!(replies.recv_async().await.unwrap().result().is_ok());
        let deadline = Instant::now() + Duration::from_secs(10);
        let mut previous = state.next_timeout(Duration::from_secs(5)).await.unwrap();
        loop {
            let s = state.next_timeout(Duration::from_secs(5)).await.unwrap();
            if s.seq == previous.seq + 1 && s.stamp_ns - previous.stamp_ns == 10_000_000 {
                break;
            }
            previous = s;
            assert!(Instant::now() < deadline, "the control rate did not change");
        }
        let replies = bus.session().get(sim_key.as_str()).payload(r#"{"control_rate_hz": 400}"#).await.unwrap();
        assert!(replies.recv_async().await.unwrap().result().is_ok());
        let perceive_key = protocol::cell::params(&cellname, protocol::Service::Perceive);
        let replies = bus.session().get(perceive_key.as_str()).await.unwrap();
        let text =
            String::from_utf8(replies.recv_async().await.unwrap().result().unwrap().payload().to_bytes().to_vec())
                .unwrap();
        assert!(text.contains("obstacle_rate_hz"), "{text}");

        // Kill the controller: the simulator holds; restart it: the loop resumes.
        drop(control.take());
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let s = state.next_timeout(Duration::from_secs(5)).await.expect("simulator keeps publishing");
            if s.held {
                break;
            }
            assert!(Instant::now() < deadline, "simulator did not hold");
        }
        // The killed controller's liveliness token disappears (once its session is seen
        // closed).
        let deadline = Instant::now() + Duration::from_secs(15);
        loop {
            let alive = bus.alive().await.unwrap();
            if !alive.iter().any(|a| a == "control") {
                assert!(alive.iter().any(|a| a == "sim"), "the simulator is still alive: {alive:?}");
                break;
            }
            assert!(Instant::now() < deadline, "liveliness token of the dead controller still there: {alive:?}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        let _c2 =
            spawn(&["control", "--scenario", scen, "--connect", &ep, "--cell", &cellname], &dir.join("control2.log"));
        let deadline = Instant::now() + Duration::from_secs(20);
        let mut fresh = 0;
        loop {
            let s = state.next_timeout(Duration::from_secs(5)).await.expect("simulator keeps publishing");
            fresh = if s.held { 0 } else { fresh + 1 };
            if fresh >= 20 {
                break;
            }
            assert!(Instant::now() < deadline, "loop did not resume");
        }
        assert!(
            std::fs::read_to_string(dir.join("sim.log")).unwrap().contains("dropped a bad message"),
            "the simulator logged its drops"
        );
    });
}

#[test]
fn services_meet_across_a_router() {
    let _machine = shared();
    let dir = common::tmp("services", "router");
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let _r = spawn(&["router", "--listen", &ep], &dir.join("router.log"));
    std::thread::sleep(Duration::from_millis(300));
    let name = "fig4b-ap";
    let client = ["--mode", "client", "--connect", ep.as_str()];
    let _c =
        spawn(&[&["control", "--scenario", name, "--lockstep"][..], &client[..]].concat(), &dir.join("control.log"));
    let _p =
        spawn(&[&["perceive", "--scenario", name, "--lockstep"][..], &client[..]].concat(), &dir.join("perceive.log"));
    let out = dir.join("bus");
    let status = veer()
        .args([&["sim", "--scenario", name, "--lockstep", "--duration-s", "0.5"][..], &client[..]].concat())
        .arg("--out")
        .arg(&out)
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    let m: Value = serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["steps"], 200, "{m}");
    assert_eq!(m["method"], "AP");
}

#[test]
fn ctrl_c_sigterm_and_sighup_stop_every_service_cleanly_in_real_time_across_a_router() {
    let _machine = shared();
    let dir = common::tmp("services", "ctrlc");
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let cellname = format!("c{port}");
    let mut router = spawn(&["router", "--listen", &ep], &dir.join("router.log"));
    std::thread::sleep(Duration::from_millis(300));
    let client = ["--mode", "client", "--connect", ep.as_str(), "--cell", cellname.as_str()];
    let scen = ["--scenario", "fig4b-ap"];
    let mut procs: Vec<(&str, Proc)> = ["sim", "control", "perceive"]
        .into_iter()
        .map(|svc| (svc, spawn(&[&[svc][..], &scen[..], &client[..]].concat(), &dir.join(format!("{svc}.log")))))
        .collect();
    let up_port = free_port();
    let up_ep = format!("tcp/127.0.0.1:{up_port}");
    let up_cell = format!("u{up_port}");
    let mut up = spawn(&["up", "fig4b-ap", "--listen", &up_ep, "--cell", &up_cell], &dir.join("up.log"));
    let rt = runtime();
    rt.block_on(async {
        // The real-time loop runs across the router: commands answer states.
        let bus = bus::open(&bus::BusArgs {
            mode: Some(bus::Mode::Client),
            connect: vec![ep.clone()],
            cell: cellname.clone(),
            ..bus::BusArgs::default()
        })
        .await
        .unwrap();
        let mut status = bus.subscriber(&arm::STATUS.topic(&cellname, "lab-arm")).await.unwrap();
        let st = status.next_timeout(Duration::from_secs(20)).await.expect("the controller answers across the router");
        assert_eq!(st.method, protocol::Method::Ap);
        let up_bus = connect(up_port, &up_cell).await;
        let mut up_status = up_bus.subscriber(&arm::STATUS.topic(&up_cell, "lab-arm")).await.unwrap();
        up_status.next_timeout(Duration::from_secs(20)).await.expect("veer up runs");
        // Each stops on each of the signals a service gets: Ctrl-C, SIGTERM (kill, systemd,
        // Docker), SIGHUP (its terminal closed).
        let signals = [("TERM", "SIGTERM"), ("HUP", "SIGHUP"), ("INT", "Ctrl-C (SIGINT)")];
        for ((svc, p), (sig, said)) in procs.iter_mut().zip(signals) {
            let st = signal(p, sig, Duration::from_secs(10));
            assert!(st.success(), "{svc} exited with {st} on {said}");
            let log = std::fs::read_to_string(dir.join(format!("{svc}.log"))).unwrap();
            assert!(log.contains(&format!("{said}: stopping")) && log.contains("stopped"), "{svc} log: {log}");
        }
        let st = signal(&mut up, "TERM", Duration::from_secs(10));
        assert!(st.success(), "veer up exited with {st} on SIGTERM");
        let log = std::fs::read_to_string(dir.join("up.log")).unwrap();
        for line in ["simulator stopped", "controller stopped", "perception stopped"] {
            assert!(log.contains(line), "veer up log lacks `{line}`: {log}");
        }
        // Their liveliness tokens went with them.
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let alive = bus.alive().await.unwrap();
            if alive.is_empty() {
                break;
            }
            assert!(Instant::now() < deadline, "tokens left after Ctrl-C: {alive:?}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    });
    let st = signal(&mut router, "TERM", Duration::from_secs(10));
    assert!(st.success(), "router exited with {st} on SIGTERM");
}

#[test]
fn up_fails_fast_naming_a_service_that_cannot_start() {
    let _machine = shared();
    let started = Instant::now();
    let out = veer().args(["up", "no-such-scenario", "--duration-s", "1"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("stopped before it was ready") && err.contains("no-such-scenario"), "{err}");
    assert!(started.elapsed() < Duration::from_secs(10), "took {:?}, not the ready timeout", started.elapsed());
}

#[test]
fn a_client_started_before_its_router_waits_and_joins_and_status_sees_it() {
    let _machine = shared();
    let dir = common::tmp("services", "early");
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let client = ["--mode", "client", "--connect", ep.as_str()];
    let mut c = spawn(&[&["control", "--scenario", "fig4a-ex"][..], &client[..]].concat(), &dir.join("control.log"));
    std::thread::sleep(Duration::from_millis(1500));
    assert!(c.try_wait().is_none(), "the controller gave up: {}", common::plain(&dir.join("control.log")));
    assert!(common::plain(&dir.join("control.log")).contains("connecting as a client: waiting for the router"));
    let _r = spawn(&["router", "--listen", &ep], &dir.join("router.log"));
    let out = veer()
        .args([&["status", "--wait", "control", "--timeout-s", "10"][..], &client[..]].concat())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("cell lab: alive: control"));
    assert!(common::plain(&dir.join("control.log")).contains("connected to the router"));
    let out = veer()
        .args([&["status", "--wait", "control,nobody", "--timeout-s", "0.5"][..], &client[..]].concat())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("the nobody service(s) did not declare their liveliness tokens"), "{err}");
    let bad = veer().args(["status", "--timeout-s", "nan"]).output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--timeout-s NaN"));
}
