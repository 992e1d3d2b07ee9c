//! The local path (issue 28, points 2 and 3; `bus::local`): a control subscriber and a
//! watcher of this host get every state once, in order, by the local path (without Zenoh's
//! subscription while it carries them) or by Zenoh alone, and by Zenoh again once the local
//! publisher goes; bad bytes on the socket are counted like bad Zenoh samples; a peer of
//! another user is refused.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

mod common;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::{state, wait};
use protocol::{ArmState, arm};

/// Two sessions of this process on loopback, the second connected to the first.
async fn pair(cell: &str, no_local_path: bool) -> (bus::Bus, bus::Bus) {
    let local_path = if no_local_path { bus::LocalPath::Off } else { bus::LocalPath::Auto };
    let args = bus::BusArgs { local_path, ..bus::BusArgs::loopback(cell) };
    let (hub, ep) = bus::open_on_free_port(&args).await.unwrap();
    let peer = bus::open(&bus::BusArgs { connect: vec![ep], ..args }).await.unwrap();
    (hub, peer)
}

fn got_len(got: &Mutex<Vec<u64>>) -> usize {
    got.lock().unwrap().len()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_control_subscriber_gets_each_state_once_by_either_path() {
    for no_local in [false, true] {
        let cell = format!("local{}{no_local}", std::process::id());
        let (hub, peer) = pair(&cell, no_local).await;
        let topic = arm::STATE.topic(&cell, "a");
        let got: Arc<Mutex<Vec<u64>>> = Arc::default();
        let seen = got.clone();
        let control =
            peer.on_control(&topic, move |s: ArmState, _: &bus::Drops| seen.lock().unwrap().push(s.seq)).await.unwrap();
        let watcher_got: Arc<Mutex<Vec<u64>>> = Arc::default();
        let w = watcher_got.clone();
        let watcher =
            peer.on_message(&topic, move |s: ArmState, _: &bus::Drops| w.lock().unwrap().push(s.seq)).await.unwrap();
        let publisher = hub.publisher(&topic).await.unwrap();
        let links = if no_local { 0 } else { 1 };
        // Until Zenoh's subscription and the local link are both up.
        let mut warm = 1_000_000;
        tokio::task::block_in_place(|| {
            wait("the subscriptions matched", || {
                warm += 1;
                publisher.put_blocking(&state(warm)).unwrap();
                std::thread::sleep(Duration::from_millis(5));
                control.local_links() == links
                    && watcher.local_links() == links
                    && watcher_got.lock().unwrap().contains(&warm)
            });
            std::thread::sleep(Duration::from_millis(200));
            got.lock().unwrap().clear();
            for seq in 1..=500 {
                publisher.put_blocking(&state(seq)).unwrap();
                std::thread::sleep(Duration::from_millis(1));
            }
            std::thread::sleep(Duration::from_millis(300));
        });
        let seqs = got.lock().unwrap().clone();
        assert_eq!(seqs, (1..=500).collect::<Vec<_>>(), "no_local_path {no_local}: each state once, in order");
        assert_eq!(control.local_links(), links, "no_local_path {no_local}");
        assert_eq!(control.on_zenoh(), no_local, "Zenoh's subscription goes while the local path carries the states");
        assert_eq!(watcher.local_links(), links, "a watcher takes the local path too");
        assert_eq!(watcher.on_zenoh(), no_local);
        let w = watcher_got.lock().unwrap().clone();
        assert!(
            w.ends_with(&(1..=500).collect::<Vec<_>>()),
            "the watcher's too: {:?}",
            &w[w.len().saturating_sub(510)..]
        );
        if !no_local {
            // The publisher gone: the subscription is declared on Zenoh again, and states from
            // another publisher (here over Zenoh only) arrive.
            drop(publisher);
            tokio::task::block_in_place(|| wait("Zenoh's subscription back", || control.on_zenoh()));
            let other = hub.reliable_publisher(&topic).await.unwrap();
            let n = got_len(&got);
            tokio::task::block_in_place(|| {
                wait("a state by Zenoh after the local path", || {
                    other.put_blocking(&state(9_999)).unwrap();
                    std::thread::sleep(Duration::from_millis(5));
                    got_len(&got) > n
                })
            });
            assert_eq!(control.local_links(), 0);
            drop(other);
        } else {
            drop(publisher);
        }
        drop((control, watcher));
        peer.close().await.unwrap();
        hub.close().await.unwrap();
    }
}

/// The abstract socket names of the local subscribers of `key` (from their tokens).
async fn sockets(bus: &bus::Bus, cell: &str, rest: &str) -> Vec<String> {
    let replies = bus.session().liveliness().get(format!("veer/{cell}/local/*/*/{rest}")).await.unwrap();
    let mut names = Vec::new();
    while let Ok(r) = replies.recv_async().await {
        if let Ok(s) = r.result() {
            names.push(s.key_expr().as_str().split('/').nth(4).unwrap().to_string());
        }
    }
    names
}

/// Send `bytes` to the abstract SEQPACKET socket `name` from Python, as user `uid` (root can
/// run it as another); what Python printed.
fn send_from_python(name: &str, bytes: &[u8], uid: u32) -> String {
    use std::os::unix::process::CommandExt;
    let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
    let script = format!(
        "import socket,time\ns=socket.socket(socket.AF_UNIX,socket.SOCK_SEQPACKET)\ns.connect('\\0{name}')\n\
         print('connected',flush=True)\ns.send(bytes.fromhex('{hex}'))\ntime.sleep(0.3)\nprint('sent')"
    );
    let out = std::process::Command::new("python3").arg("-c").arg(script).uid(uid).output().expect("python3 runs");
    String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_bytes_are_counted_and_another_users_peer_is_refused() {
    let cell = format!("localbad{}", std::process::id());
    let (hub, peer) = pair(&cell, false).await;
    let topic = arm::COMMAND.topic(&cell, "a");
    let sub = peer.control_subscriber(&topic).await.unwrap();
    let names = tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            let n = sockets(&hub, &cell, "arm/a/command").await;
            if !n.is_empty() {
                return n;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await
    .expect("the subscriber's token");
    assert_eq!(names.len(), 1, "{names:?}");
    // Garbage from a peer of this user: decoded, refused and counted, as a bad Zenoh sample.
    let me = nix::unistd::getuid().as_raw();
    let out = tokio::task::block_in_place(|| send_from_python(&names[0], b"\xff\x00garbage", me));
    assert!(out.contains("sent"), "{out}");
    tokio::task::block_in_place(|| wait("the bad message counted", || sub.drop_count() == 1));
    if me != 0 {
        eprintln!("another user's peer: not run (needs root to start a process as another user)");
    } else {
        // The same from user `nobody` (65534): refused before anything is read.
        let out = tokio::task::block_in_place(|| send_from_python(&names[0], b"\xff\x00garbage", 65534));
        assert!(out.contains("connected"), "the socket took the connection: {out}");
        std::thread::sleep(Duration::from_millis(300));
        assert_eq!(sub.drop_count(), 1, "nothing of another user's peer was read: {out}");
    }
    drop(sub);
    peer.close().await.unwrap();
    hub.close().await.unwrap();
}
