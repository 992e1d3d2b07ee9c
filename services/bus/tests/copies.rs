//! Copies of the per-period messages (`--control-copies`, `bus::copies`; issue 28 point 4):
//! with two copies every state goes twice over Zenoh (a plain Zenoh subscriber counts both,
//! tagged) and a typed subscriber, a control handler and a raw subscriber (the recorder's)
//! each take it once, in order; a lockstep (reliable) publisher sends one untagged copy, so
//! messages with the same bytes all arrive: they are not copies.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

mod common;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::{state, wait};
use protocol::{ArmState, arm};
use zenoh::Wait;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_copies_go_on_the_wire_and_each_subscriber_takes_one() {
    let cell = format!("copies{}", std::process::id());
    // Zenoh only (no local path): what a subscriber on another host sees.
    let args = bus::BusArgs { local_path: bus::LocalPath::Off, ..bus::BusArgs::loopback(&cell) };
    let (hub, ep) = bus::open_on_free_port(&bus::BusArgs { control_copies: 2, ..args.clone() }).await.unwrap();
    let peer = bus::open(&bus::BusArgs { connect: vec![ep], ..args }).await.unwrap();
    let topic = arm::STATE.topic(&cell, "a");

    // On the wire: every sample with its attachment.
    type Wire = Vec<(u64, Option<Vec<u8>>)>;
    let wire: Arc<Mutex<Wire>> = Arc::default();
    let w = wire.clone();
    let _plain = peer
        .session()
        .declare_subscriber(topic.key().to_string())
        .callback(move |s| {
            let m: ArmState = protocol::decode(&s.payload().to_bytes()).unwrap();
            w.lock().unwrap().push((m.seq, s.attachment().map(|a| a.to_bytes().into_owned())));
        })
        .wait()
        .unwrap();
    let handled: Arc<Mutex<Vec<u64>>> = Arc::default();
    let h = handled.clone();
    let _control =
        peer.on_control(&topic, move |s: ArmState, _: &bus::Drops| h.lock().unwrap().push(s.seq)).await.unwrap();
    let mut queue = peer.queue_subscriber(&topic, 10_000).await.unwrap();
    let raw = peer.raw_subscriber(&[format!("veer/{cell}/**")], 10_000).await.unwrap();
    let publisher = hub.publisher(&topic).await.unwrap();

    tokio::task::block_in_place(|| {
        let mut warm = 1_000_000;
        wait("the subscriptions matched", || {
            warm += 1;
            publisher.put_blocking(&state(warm)).unwrap();
            std::thread::sleep(Duration::from_millis(5));
            handled.lock().unwrap().contains(&warm)
        });
        std::thread::sleep(Duration::from_millis(200));
        handled.lock().unwrap().clear();
        wire.lock().unwrap().clear();
        while queue.try_next().is_some() {}
        while raw.recv_timeout(Duration::from_millis(1)).is_some() {}
        for seq in 1..=300 {
            publisher.put_blocking(&state(seq)).unwrap();
            std::thread::sleep(Duration::from_millis(1));
        }
        wait("every copy on the wire", || wire.lock().unwrap().len() >= 600);
        std::thread::sleep(Duration::from_millis(200));
    });

    let wire = wire.lock().unwrap().clone();
    assert_eq!(wire.len(), 600, "two copies of each of 300 states");
    // Each state twice, tagged 0 then 1 (the second 150 µs after the first, so another
    // state's first copy may come between them).
    let mut copies = std::collections::BTreeMap::<u64, Vec<u8>>::new();
    for (seq, att) in &wire {
        let att = att.as_deref().expect("every copy tagged");
        copies.entry(*seq).or_default().push(*att.last().unwrap());
    }
    assert_eq!(copies.keys().copied().collect::<Vec<_>>(), (1..=300).collect::<Vec<_>>());
    assert!(copies.values().all(|c| c == &[0, 1]), "copy 0 then copy 1 of each: {copies:?}");
    assert_eq!(*handled.lock().unwrap(), (1..=300).collect::<Vec<_>>(), "the control handler: each state once");
    let mut queued = Vec::new();
    while let Some(s) = queue.try_next() {
        queued.push(s.seq);
    }
    assert_eq!(queued, (1..=300).collect::<Vec<_>>(), "the queue subscriber: each state once");
    let mut recorded = Vec::new();
    while let Some(s) = raw.recv_timeout(Duration::from_millis(50)) {
        recorded.push(protocol::decode::<ArmState>(&s.bytes).unwrap().seq);
    }
    assert_eq!(recorded, (1..=300).collect::<Vec<_>>(), "the raw subscriber (a recorder): each state once");

    // A reliable (lockstep) publisher sends one untagged copy; so repeats of the same bytes
    // are all delivered: they are messages, not copies.
    let lockstep = hub.reliable_publisher(&topic).await.unwrap();
    handled.lock().unwrap().clear();
    tokio::task::block_in_place(|| {
        for _ in 0..3 {
            lockstep.put_blocking(&state(7)).unwrap();
            std::thread::sleep(Duration::from_millis(5));
        }
        wait("three same messages", || handled.lock().unwrap().len() >= 3);
        std::thread::sleep(Duration::from_millis(100));
    });
    assert_eq!(*handled.lock().unwrap(), vec![7, 7, 7], "three untagged messages, all taken");
}
