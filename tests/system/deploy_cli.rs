//! The deployment commands on this machine: `veer soak` runs the whole cell and reports
//! (the 30-minute numbers are in BENCHMARKS.md), `veer certs` writes a secured cell's files
//! that Zenoh accepts, `veer relay` delays a TCP stream by what it is told, and bad flags of
//! each are refused naming the value.

use crate::common;
use crate::common::shared;
use std::io::{Read, Write};
use std::time::{Duration, Instant};

fn veer(args: &[&str]) -> std::process::Output {
    common::veer().args(args).output().unwrap()
}

#[test]
fn bad_flags_exit_2_naming_the_value() {
    let _machine = shared();
    for (args, needle) in [
        (&["soak", "--duration-s", "nan"][..], "--duration-s NaN"),
        (&["soak", "--rate-hz", "0"][..], "--rate-hz 0"),
        (&["soak", "--duration-s", "10", "--warm-up-s", "20"][..], "--warm-up-s 20"),
        (&["certs", "--out", "/tmp/x", "--router", "tcp/1.2.3.4:7447"][..], "not a QUIC endpoint"),
        (&["certs", "--out", "/tmp/x", "--cell", "a/b"][..], "--cell `a/b`"),
        (&["relay", "--listen", "127.0.0.1:0", "--to", "127.0.0.1:1", "--delay-ms=-3"][..], "--delay-ms -3"),
        (&["status", "--watch-s", "inf"][..], "--watch-s inf"),
        (&["sim", "--max-command-age-periods", "0"][..], "--max-command-age-periods"),
    ] {
        let out = veer(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn the_soak_reports_steps_holds_memory_and_drift_of_every_process() {
    let _machine = shared();
    let out = veer(&["soak", "--duration-s", "12", "--report-s", "4", "--warm-up-s", "4", "--rate-hz", "500"]);
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    let header = text.lines().next().unwrap();
    for p in ["router(", "sim(", "control(", "perceive("] {
        assert!(header.contains(p), "{p} missing: {header}");
    }
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .filter(|l| l.trim_start().chars().next().is_some_and(|c| c.is_ascii_digit()))
        .map(|l| l.split_whitespace().filter_map(|w| w.parse().ok()).collect())
        .collect();
    assert_eq!(rows.len(), 3, "a row every 4 s of 12: {text}");
    let last = &rows[2];
    // t, steps, holds, missed, lost, drops, drift, then four RSS values.
    assert_eq!(last.len(), 11, "{text}");
    assert!((last[0] - 12.0).abs() < 1.0, "{text}");
    assert!(last[1] > 0.8 * 500.0 * 10.0, "steps {}: {text}", last[1]);
    assert!(last[7..].iter().all(|&mb| mb > 1.0 && mb < 2000.0), "rss {:?}: {text}", &last[7..]);
    assert!(rows[0][1] < rows[1][1] && rows[1][1] < rows[2][1], "steps do not grow: {text}");
    assert!(text.contains("rss growth after the warm-up (4 s): router "), "{text}");
    assert!(text.contains("end: ") && text.contains("simulator: ") && text.contains("answered="), "{text}");
}

#[test]
fn certs_writes_a_cell_that_zenoh_accepts_and_refuses_to_overwrite_it() {
    let _machine = shared();
    let dir = common::tmp("deploy_cli", "certs");
    let out = veer(&["certs", "--cell", "lab2", "--router", "quic/10.1.2.3:7447", "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in ["ca.pem", "router.pem", "router-key.pem", "users.txt", "router.json5", "control.json5", "view-key.pem"]
        .into_iter()
        .chain(["operator.json5", "operator.pem", "operator-key.pem", "record.json5", "replay.json5"])
    {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    let mode = |f: &str| {
        use std::os::unix::fs::PermissionsExt;
        std::fs::metadata(dir.join(f)).unwrap().permissions().mode() & 0o777
    };
    assert_eq!(mode("control-key.pem"), 0o600);
    assert_eq!(mode("users.txt"), 0o600);
    // The router's configuration opens only the cell's keys, with TLS only; a service's has
    // its login, which the router's dictionary holds.
    let router = std::fs::read_to_string(dir.join("router.json5")).unwrap();
    assert!(router.contains("\"veer/lab2/arm/*/command\"") && router.contains("quic/0.0.0.0:7447"), "{router}");
    assert!(router.contains("\"veer/lab2/params/*/set/operator\"") && router.contains("\"operator.lab2\""), "{router}");
    let body: String = router.lines().filter(|l| !l.trim_start().starts_with("//")).collect();
    assert!(!body.contains("${"), "{router}");
    let control = std::fs::read_to_string(dir.join("control.json5")).unwrap();
    assert!(control.contains("quic/10.1.2.3:7447"), "{control}");
    let users = std::fs::read_to_string(dir.join("users.txt")).unwrap();
    let password = users.lines().find_map(|l| l.strip_prefix("control:")).unwrap();
    assert_eq!(password.len(), 24);
    assert!(control.contains(&format!("password: \"{password}\"")), "{control}");
    // Zenoh parses both (a router session on a loopback TLS port with the cell's files).
    let port = common::free_port();
    let cfg = dir.join("router.json5");
    let mut router = common::spawn(
        &["router", "--zenoh-config", cfg.to_str().unwrap(), "--listen", &format!("quic/127.0.0.1:{port}")],
        &dir.join("router.log"),
    );
    let deadline = Instant::now() + Duration::from_secs(20);
    while !common::plain(&dir.join("router.log")).contains("router running") {
        assert!(
            router.try_wait().is_none(),
            "the router refused the files: {}",
            common::plain(&dir.join("router.log"))
        );
        assert!(Instant::now() < deadline, "{}", common::plain(&dir.join("router.log")));
        std::thread::sleep(Duration::from_millis(100));
    }
    let st = common::veer()
        .args(["status", "--cell", "lab2", "--zenoh-config", dir.join("view.json5").to_str().unwrap()])
        .args(["--connect", &format!("quic/127.0.0.1:{port}")])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&st.stdout);
    assert!(st.status.success() && text.contains("cell lab2: alive"), "{text}{}", String::from_utf8_lossy(&st.stderr));
    common::interrupt(&mut router, Duration::from_secs(10));
    // A second run into the same folder is refused unless --force.
    let again = veer(&["certs", "--cell", "lab2", "--router", "quic/10.1.2.3:7447", "--out", dir.to_str().unwrap()]);
    assert_eq!(again.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
}

#[test]
fn the_relay_delays_each_direction_by_the_delay_asked() {
    let _machine = shared();
    let dir = common::tmp("deploy_cli", "relay");
    let echo = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let to = echo.local_addr().unwrap().to_string();
    std::thread::spawn(move || {
        if let Ok((mut s, _)) = echo.accept() {
            let mut b = [0u8; 64];
            while let Ok(n) = s.read(&mut b) {
                if n == 0 || s.write_all(&b[..n]).is_err() {
                    break;
                }
            }
        }
    });
    let port = common::free_port();
    let listen = format!("127.0.0.1:{port}");
    let mut relay =
        common::spawn(&["relay", "--listen", &listen, "--to", &to, "--delay-ms", "30"], &dir.join("relay.log"));
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut s = loop {
        if let Ok(s) = std::net::TcpStream::connect(&listen) {
            break s;
        }
        assert!(Instant::now() < deadline, "the relay does not listen: {}", common::plain(&dir.join("relay.log")));
        std::thread::sleep(Duration::from_millis(50));
    };
    s.set_nodelay(true).unwrap();
    let mut rtts = Vec::new();
    for k in 0..5u8 {
        let t = Instant::now();
        s.write_all(&[k; 16]).unwrap();
        let mut b = [0u8; 16];
        s.read_exact(&mut b).unwrap();
        assert_eq!(b, [k; 16], "bytes changed on the way");
        rtts.push(t.elapsed().as_secs_f64() * 1e3);
    }
    eprintln!("relay 30 ms each way: round trips {rtts:.1?} ms");
    assert!(rtts.iter().all(|&r| (60.0..200.0).contains(&r)), "round trips {rtts:?} ms, 60 expected");
    common::interrupt(&mut relay, Duration::from_secs(10));
}
