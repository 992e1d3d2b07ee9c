//! The secured cell across hosts (`common::netns`, root only, as CI runs): `veer certs`
//! makes a test CA, certificates and logins; the router takes TLS with client certificates
//! only, and its access control lets each identity write only its own keys. Every check is
//! on the subscriber's side (a denied put still returns OK to its publisher): a controller
//! with a valid login and certificate of another service moves nothing, clients without a
//! certificate, with another CA's or on plain TCP never get in, and the cell's own services
//! run their loop.

use crate::common;
use crate::common::alone;
use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::common::cell::{answered, count, field, run_ok, strs};
use crate::common::netns::{Lan, ready};

const SCENARIO: &str = "fig4a-ex";
const CELL: &str = "sec";

/// `veer certs` for the cell into `dir`, its router at `router` (quic/…).
fn certs(router: &str, dir: &Path) {
    let out = common::veer().args(["certs", "--cell", CELL, "--router", router, "--out"]).arg(dir).output().unwrap();
    assert!(out.status.success(), "veer certs: {}", String::from_utf8_lossy(&out.stderr));
}

/// `args` with the service's configuration of the cell in `certs`.
fn as_service(certs: &Path, service: &str, args: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    v.extend([
        "--cell".into(),
        CELL.into(),
        "--zenoh-config".into(),
        certs.join(format!("{service}.json5")).display().to_string(),
    ]);
    v
}

/// The secured LAN: certificates in `dir/cell`, the router on its host.
fn secured_lan(dir: &Path) -> (Lan, PathBuf, String) {
    let mut lan = Lan::new(&["router", "robot", "control", "percept"]);
    let router = format!("quic/{}:7447", lan.host("router").ip);
    let cell = dir.join("cell");
    certs(&router, &cell);
    let cfg = cell.join("router.json5").display().to_string();
    lan.spawn("router", &["router", "--zenoh-config", &cfg], &dir.join("router.log"));
    (lan, cell, router)
}

/// Start `args` on `host`, give it `secs`, and say whether it got into the cell (its log
/// says "connected to the router"); it is killed either way.
fn gets_in(lan: &mut Lan, host: &str, args: &[String], log: &Path, secs: u64) -> bool {
    let p = lan.spawn(host, &strs(args), log);
    std::thread::sleep(Duration::from_secs(secs));
    lan.proc(p).kill();
    common::plain(log).contains("connected to the router")
}

#[test]
fn only_the_cells_identities_get_in_and_a_foreign_controller_moves_nothing() {
    let _machine = alone();
    if !ready() {
        return;
    }
    let dir = common::tmp("hosts_secure", "acl");
    let (mut lan, cell, router) = secured_lan(&dir);
    // The simulator's own identity gets in.
    let wait = as_service(&cell, "sim", &["status", "--timeout-s", "20"]);
    run_ok(&lan, "robot", &wait, &dir.join("status.log"));
    // A controller logged in with the viewer's valid login and certificate (the wrong
    // identity for commands): it sees the states and answers them, the router drops every
    // command, and the simulator — the subscriber — gets none.
    let foreign = as_service(&cell, "view", &["control", "--scenario", SCENARIO]);
    let f = lan.spawn("control", &strs(&foreign), &dir.join("foreign.log"));
    lan.spawn(
        "percept",
        &strs(&as_service(&cell, "perceive", &["perceive", "--scenario", SCENARIO])),
        &dir.join("perceive.log"),
    );
    run_ok(&lan, "robot", &as_service(&cell, "sim", &["status", "--wait", "perceive"]), &dir.join("wait.log"));
    std::thread::sleep(Duration::from_secs(2));
    let sim = as_service(&cell, "sim", &["sim", "--scenario", SCENARIO, "--duration-s", "3"]);
    let st = lan.run("robot", &strs(&sim), &dir.join("sim-foreign.log"));
    let log = common::plain(&dir.join("sim-foreign.log"));
    assert!(st.success(), "{log}");
    let foreign_log = common::plain(&dir.join("foreign.log"));
    assert!(foreign_log.contains("connected to the router"), "the foreign controller did not log in: {foreign_log}");
    let steps = field(&log, "steps");
    let (n, _) = answered(&log);
    let stale = field(&log, "stale_commands");
    eprintln!("foreign controller: {n} of {steps} states answered by an applied command, {stale} dropped as late");
    assert!(steps > 1000, "{log}");
    assert_eq!((n, stale), (0, 0), "commands of the foreign identity reached the simulator: {log}");
    lan.proc(f).kill();
    // The controller's own identity: the same run answers its periods.
    lan.spawn(
        "control",
        &strs(&as_service(&cell, "control", &["control", "--scenario", SCENARIO])),
        &dir.join("control.log"),
    );
    run_ok(&lan, "robot", &as_service(&cell, "sim", &["status", "--wait", "control"]), &dir.join("wait2.log"));
    let st = lan.run("robot", &strs(&sim), &dir.join("sim.log"));
    let log = common::plain(&dir.join("sim.log"));
    assert!(st.success(), "{log}");
    let (n, of) = answered(&log);
    eprintln!("the cell's controller: {n}/{of} periods answered");
    // Against the foreign controller's 0: the loop runs, half the periods answered at least.
    // (How well it runs across hosts is tests/system/hosts.rs's. Over QUIC with TLS in a debug
    // build: 1107 of 1200 with 3 holds in a clean-clone run, 827 of 1199 with 21 holds with
    // a cold build beside it on the same two cores.)
    assert!(of > 1000 && n * 2 >= of, "answered {n} of {of}: {log}");
    // And nobody else gets in: without a certificate, with another CA's, on plain TCP.
    let control = std::fs::read_to_string(cell.join("control.json5")).unwrap();
    let no_cert: String = control
        .lines()
        .filter(|l| {
            !l.contains("connect_certificate") && !l.contains("connect_private_key") && !l.contains("enable_mtls")
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(dir.join("no-cert.json5"), no_cert).unwrap();
    let other = dir.join("other");
    certs(&router, &other);
    let tries: [(&str, Vec<String>); 3] = [
        (
            "no certificate",
            vec![
                "status".into(),
                "--cell".into(),
                CELL.into(),
                "--zenoh-config".into(),
                dir.join("no-cert.json5").display().to_string(),
            ],
        ),
        ("another CA's certificate", as_service(&other, "control", &["status"])),
        (
            "plain TCP to the router's port",
            common::cell::client_of(&router.replace("quic/", "tcp/"), &["status", "--cell", CELL]),
        ),
    ];
    for (what, args) in &tries {
        let log = dir.join(format!("{}.log", what.replace(' ', "-")));
        assert!(!gets_in(&mut lan, "control", args, &log, 4), "a client with {what} got in: {}", common::plain(&log));
    }
    // The control: the same client with the cell's certificate gets in within the same time.
    let ok = as_service(&cell, "control", &["status"]);
    assert!(gets_in(&mut lan, "control", &ok, &dir.join("ok.log"), 4), "{}", common::plain(&dir.join("ok.log")));
}

#[test]
fn the_secured_cell_runs_its_loop_and_reports_the_latency() {
    let _machine = alone();
    if !ready() {
        return;
    }
    let dir = common::tmp("hosts_secure", "loop");
    let (mut lan, cell, _) = secured_lan(&dir);
    let svc = |service: &str, args: &[&str]| as_service(&cell, service, args);
    lan.spawn("control", &strs(&svc("control", &["control", "--scenario", SCENARIO])), &dir.join("control.log"));
    lan.spawn("control", &strs(&svc("control", &["bench", "echo"])), &dir.join("echo.log"));
    lan.spawn("percept", &strs(&svc("perceive", &["perceive", "--scenario", SCENARIO])), &dir.join("perceive.log"));
    run_ok(&lan, "robot", &svc("sim", &["status", "--wait", "control,perceive"]), &dir.join("wait.log"));
    let (p50, p99, samples) =
        common::cell::bench_loop(&lan, "robot", &strs(&svc("sim", &["--rate-hz", "500", "--duration-s", "3"])));
    eprintln!(
        "secured cell (QUIC, mutual TLS, ACL), loop state → command at 500 Hz: p50 {p50:.0} µs, p99 {p99:.0} µs ({samples} samples)"
    );
    assert!(samples >= 1425, "{samples} of 1500 periods answered within 50 ms");
}

/// `"name": value` of the JSON `veer param get` printed into `log`.
fn param_in(log: &str, name: &str) -> f64 {
    let at = log.find(&format!("\"{name}\": ")).unwrap_or_else(|| panic!("no {name} in {log}"));
    let rest = &log[at + name.len() + 4..];
    let end = rest.find([',', '\n', '}']).unwrap_or(rest.len());
    rest[..end].trim().parse().unwrap_or_else(|e| panic!("{name}: {e} in {log}"))
}

/// Issue 25's attack and its remedy: reading parameters is open to the cell's members,
/// changing them is the operator's alone — the viewer's, perception's and the replay's valid
/// certificates and logins change nothing (whichever identity they claim in the key), which
/// the test checks on the controller (its parameters read back, its log), not on the answer;
/// the operator's change is applied and logged with its identity; a change that would switch
/// avoidance off is refused even from the operator.
#[test]
fn only_the_operator_changes_parameters_and_every_change_names_it() {
    let _machine = alone();
    if !ready() {
        return;
    }
    let dir = common::tmp("hosts_secure", "operator");
    let (mut lan, cell, _) = secured_lan(&dir);
    let svc = |service: &str, args: &[&str]| as_service(&cell, service, args);
    lan.spawn("control", &strs(&svc("control", &["control", "--scenario", SCENARIO])), &dir.join("control.log"));
    run_ok(&lan, "robot", &svc("sim", &["status", "--wait", "control"]), &dir.join("wait.log"));
    let get = |lan: &Lan, who: &str, log: &str| {
        let log = dir.join(log);
        run_ok(lan, "percept", &svc(who, &["param", "get", "control"]), &log);
        common::plain(&log)
    };
    // Every member reads.
    for who in ["view", "perceive", "replay", "record", "operator"] {
        let got = get(&lan, who, &format!("get-{who}.log"));
        assert_eq!(param_in(&got, "d_m_m"), 0.2, "{who} reads the controller's parameters: {got}");
    }
    // The attack of the issue, from every identity that is not the operator's, as the
    // operator and as itself: no answer (the router drops the query), nothing changed.
    let attack = r#"{"d_m_m": 0.011, "d_i_m": 0.012}"#;
    for who in ["view", "perceive", "replay", "record"] {
        for claimed in ["operator", who] {
            let log = dir.join(format!("attack-{who}-as-{claimed}.log"));
            let args = svc(who, &["param", "set", "control", attack, "--as", claimed, "--timeout-s", "2"]);
            let st = lan.run("percept", &strs(&args), &log);
            let text = common::plain(&log);
            assert!(!st.success(), "{who} (as {claimed}) changed the parameters: {text}");
            assert!(text.contains("no answer from"), "{who} (as {claimed}): {text}");
        }
    }
    let control_log = common::plain(&dir.join("control.log"));
    assert!(!control_log.contains("parameters changed"), "the controller took a change: {control_log}");
    let got = get(&lan, "view", "after-attacks.log");
    assert_eq!((param_in(&got, "d_m_m"), param_in(&got, "d_i_m")), (0.2, 0.3), "{got}");
    // The operator changes them, and the controller logs who did.
    let log = dir.join("operator-set.log");
    run_ok(&lan, "percept", &svc("operator", &["param", "set", "control", r#"{"d_m_m": 0.15}"#]), &log);
    let got = get(&lan, "view", "after-operator.log");
    assert_eq!(param_in(&got, "d_m_m"), 0.15, "{got}");
    let control_log = common::plain(&dir.join("control.log"));
    assert!(control_log.contains("parameters changed by operator"), "{control_log}");
    // Values that would switch avoidance off are refused, from the operator too.
    for off in [r#"{"d_b_m": 0}"#, r#"{"d_i_m": 0.1}"#, r#"{"d_b_m": 0.2}"#, r#"{"v0_m_s": 0}"#] {
        let log = dir.join("operator-off.log");
        let st = lan.run("percept", &strs(&svc("operator", &["param", "set", "control", off])), &log);
        let text = common::plain(&log);
        assert!(!st.success() && text.contains("refused") && text.contains("invalid"), "{off}: {text}");
    }
    let got = get(&lan, "view", "after-off.log");
    assert_eq!((param_in(&got, "d_m_m"), param_in(&got, "d_b_m")), (0.15, 0.005), "{got}");
    assert_eq!(count(&common::plain(&dir.join("control.log")), "parameters changed by"), 1);
}

/// The recorder and the replay have identities of their own, with exactly their rights: the
/// recorder records the secured cell (it subscribes), the replay puts what perception puts —
/// a recording's perception reaches the cell, its states do not (the router drops them:
/// a replay must not drive an arm).
#[test]
fn the_recorder_and_the_replay_have_identities_with_their_rights_only() {
    let _machine = alone();
    if !ready() {
        return;
    }
    let dir = common::tmp("hosts_secure", "replay");
    let (mut lan, cell, _) = secured_lan(&dir);
    let svc = |service: &str, args: &[&str]| as_service(&cell, service, args);
    lan.spawn("control", &strs(&svc("control", &["control", "--scenario", SCENARIO])), &dir.join("control.log"));
    let p =
        lan.spawn("percept", &strs(&svc("perceive", &["perceive", "--scenario", SCENARIO])), &dir.join("perceive.log"));
    run_ok(&lan, "robot", &svc("sim", &["status", "--wait", "control,perceive"]), &dir.join("wait.log"));
    let first = dir.join("cell.mcap");
    let first_s = first.display().to_string();
    let rec = lan.spawn(
        "control",
        &strs(&svc("record", &["record", "-o", &first_s, "--duration-s", "4"])),
        &dir.join("record.log"),
    );
    run_ok(&lan, "robot", &svc("sim", &["status", "--wait", "record"]), &dir.join("wait-record.log"));
    run_ok(&lan, "robot", &svc("sim", &["sim", "--scenario", SCENARIO, "--duration-s", "2"]), &dir.join("sim.log"));
    assert!(
        common::cell::wait_end(&mut lan, rec, Duration::from_secs(15)).success(),
        "{}",
        common::plain(&dir.join("record.log"))
    );
    let got = recording::read(&first, recording::Strictness::Strict).unwrap();
    let on = |msgs: &[recording::Recorded], suffix: &str| msgs.iter().filter(|m| m.key.ends_with(suffix)).count();
    let (obstacles, states) = (on(&got.messages, "perception/obstacles"), on(&got.messages, "/state"));
    eprintln!("recorded in the secured cell: {obstacles} obstacle sets, {states} states");
    assert!(obstacles > 30 && states > 500, "{obstacles} obstacle sets, {states} states");
    // Perception goes; the replay stands in for it, the whole recording replayed.
    lan.proc(p).kill();
    let second = dir.join("replayed.mcap");
    let second_s = second.display().to_string();
    let rec = lan.spawn(
        "control",
        &strs(&svc("record", &["record", "-o", &second_s, "--duration-s", "8"])),
        &dir.join("record2.log"),
    );
    run_ok(&lan, "robot", &svc("sim", &["status", "--wait", "record"]), &dir.join("wait-record2.log"));
    run_ok(&lan, "percept", &svc("replay", &["replay", &first_s]), &dir.join("replay.log"));
    assert!(
        common::cell::wait_end(&mut lan, rec, Duration::from_secs(15)).success(),
        "{}",
        common::plain(&dir.join("record2.log"))
    );
    let again = recording::read(&second, recording::Strictness::Strict).unwrap();
    let (obstacles2, states2) = (on(&again.messages, "perception/obstacles"), on(&again.messages, "/state"));
    eprintln!(
        "replayed into the secured cell: {obstacles2} of {obstacles} obstacle sets, {states2} of {states} states"
    );
    assert!(
        obstacles2 as f64 >= 0.95 * obstacles as f64,
        "the replay's perception did not reach the cell: {obstacles2} of {obstacles}"
    );
    assert_eq!(states2, 0, "the replay put states into the secured cell");
}
