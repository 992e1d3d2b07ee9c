//! A recording survives its recorder (issue 25): `veer record` killed with SIGKILL at random
//! moments of a real-time cell leaves a file whose complete chunks `veer replay` replays and
//! `veer recover` makes whole, losing at most the open chunk (at most `--chunk-s`, 1 s, of
//! messages); stopped with SIGTERM it closes the file with every message it received.
//!
//! What the killed recorders received is known from a reference recorder beside them,
//! subscribed to the same topics for the whole run: the messages it logged between the
//! first and the last message a killed file gives back are the ones the killed recorder
//! received up to its last closed chunk.

use crate::common;
use crate::common::shared;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use crate::common::{free_port, signal, spawn, veer};

fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos() as u64
}

/// `written=N` of the recorder's closing line in `log`.
fn written(log: &str) -> usize {
    let line = log.lines().find(|l| l.contains("recording closed")).unwrap_or_else(|| panic!("not closed: {log}"));
    let at = line.find("written=").unwrap() + "written=".len();
    line[at..].split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().unwrap()
}

/// A seeded generator of delays (an LCG: the same moments on every run).
struct Moments(u64);

impl Moments {
    fn next_s(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

#[test]
fn a_killed_recorder_loses_at_most_its_open_chunk_and_sigterm_loses_nothing() {
    let _machine = shared();
    let dir = common::tmp("record_kill", "kills");
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let cell = format!("k{port}");
    let client = ["--connect", ep.as_str(), "--cell", cell.as_str()];
    let mut up = spawn(&["up", "fig4a-ex", "--listen", &ep, "--cell", &cell], &dir.join("up.log"));
    let st =
        veer().args(["status", "--wait", "control,perceive,sim", "--timeout-s", "30"]).args(client).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let reference = dir.join("reference.mcap");
    let mut reference_rec =
        spawn(&[&["record", "-o", reference.to_str().unwrap()][..], &client[..]].concat(), &dir.join("reference.log"));
    let st = veer().args(["status", "--wait", "record", "--timeout-s", "30"]).args(client).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    std::thread::sleep(Duration::from_millis(500));

    // Ten recorders killed at random moments, one after the other.
    let mut moments = Moments(25);
    let mut kills = Vec::new();
    for k in 0..10 {
        let file = dir.join(format!("killed-{k}.mcap"));
        let mut rec = spawn(
            &[&["record", "-o", file.to_str().unwrap()][..], &client[..]].concat(),
            &dir.join(format!("killed-{k}.log")),
        );
        let after_s = moments.next_s(1.2, 4.0);
        std::thread::sleep(Duration::from_secs_f64(after_s));
        let killed_ns = now_ns();
        let st = signal(&mut rec, "KILL", Duration::from_secs(5));
        assert!(!st.success(), "killed recorder {k} exited with {st}");
        kills.push((file, after_s, killed_ns));
    }
    // The reference stops on SIGTERM, closing its file with everything it received.
    let st = signal(&mut reference_rec, "TERM", Duration::from_secs(10));
    assert!(st.success(), "the recorder exited with {st} on SIGTERM");
    let log = common::plain(&dir.join("reference.log"));
    assert!(log.contains("SIGTERM: stopping"), "{log}");
    let whole = recording::read(&reference, recording::Strictness::Strict).expect("SIGTERM closes the file");
    assert_eq!(whole.messages.len(), written(&log), "SIGTERM: every message received is in the file");
    assert!(whole.end.is_complete());
    eprintln!("SIGTERM: {} of {} messages received are in the file", whole.messages.len(), written(&log));
    let ref_times: Vec<u64> = whole.messages.iter().map(|m| m.log_time_ns).collect();

    let (mut back_all, mut expected_all) = (0usize, 0usize);
    for (k, (file, after_s, killed_ns)) in kills.iter().enumerate() {
        let got = recording::read(file, recording::Strictness::Recover).unwrap();
        assert!(!got.end.is_complete(), "killed recorder {k}: its file has an end");
        let (back, expected, lost_s) = match (got.messages.first(), got.messages.last()) {
            (Some(first), Some(last)) => {
                let (lo, hi) = (first.log_time_ns, last.log_time_ns);
                let expected = ref_times.iter().filter(|&&t| t >= lo && t <= hi).count();
                // A message logged after the kill was sent (before it took) lost nothing.
                (got.messages.len(), expected, killed_ns.saturating_sub(hi) as f64 * 1e-9)
            }
            _ => (0, 0, *after_s),
        };
        eprintln!(
            "kill {k} after {after_s:.2} s: {back} messages back, {expected} received up to the last closed chunk, the last {lost_s:.2} s lost"
        );
        assert!(back as f64 >= 0.95 * expected as f64, "kill {k}: {back} of {expected} messages back");
        // At most the open chunk is lost: 1 s of messages, and the moment the kill took.
        assert!(lost_s <= 1.6, "kill {k}: the last {lost_s:.2} s before the kill are lost");
        if *after_s > 1.8 {
            assert!(back > 0, "kill {k} after {after_s:.2} s: nothing back");
        }
        back_all += back;
        expected_all += expected;
    }
    eprintln!("10 kills: {back_all} of {expected_all} messages received up to the last closed chunks came back");

    // The one reader says how much a file cut short holds; replay replays it (and --strict
    // refuses it); recover writes it whole.
    let (cut, _, _) = &kills[9];
    let n = recording::read(cut, recording::Strictness::Recover).unwrap().messages.len();
    let replay_ep = format!("tcp/127.0.0.1:{}", free_port());
    let o = veer()
        .arg("replay")
        .arg(cut)
        .args(["--topics", "perception/obstacles", "--speed", "4", "--listen", &replay_ep])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("cut short") && err.contains(&format!("replaying the {n} messages")), "{err}");
    let o = veer().arg("replay").arg(cut).args(["--strict", "--listen", &replay_ep]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    let whole = dir.join("recovered.mcap");
    let o = veer().arg("recover").arg(cut).arg("-o").arg(&whole).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains(&format!("{n} messages")) && out.contains("cut short"), "{out}");
    let fixed = recording::read(&whole, recording::Strictness::Strict).expect("the recovered file is complete");
    let again = recording::read(cut, recording::Strictness::Recover).unwrap();
    assert_eq!(fixed.messages, again.messages, "recover keeps every message, its times and bytes");
    let o = veer().arg("recover").arg(cut).arg("-o").arg(cut).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "recover over its input: {}", String::from_utf8_lossy(&o.stderr));

    let st = signal(&mut up, "TERM", Duration::from_secs(10));
    assert!(st.success(), "veer up exited with {st} on SIGTERM");
}
