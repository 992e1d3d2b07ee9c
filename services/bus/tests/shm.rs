//! Camera frames through Zenoh's shared memory (issue 28, point 5): a publisher of the image
//! topic encodes a large frame straight into the session's shared memory, and a subscriber of
//! another session of this host receives it there (a mapped buffer, no copy through the
//! socket), decoded as any message; with shared memory configured off the same frame comes
//! over the socket; a small message is not worth it and goes on the heap.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

mod common;

use std::sync::{Arc, Mutex};

use common::wait;
use protocol::{CameraImage, ImageEncoding, cell};

fn frame(seq: u64, w: u32, h: u32) -> CameraImage {
    let data: Vec<u8> = (0..w as usize * h as usize * 3).map(|i| (i as u64 * 31 + seq) as u8).collect();
    CameraImage::new(seq * 1_000_000, "cam", ImageEncoding::Rgb8, [w, h], data)
}

/// Frames published by one session, received by another connected to it; for each frame
/// received, whether its payload was in shared memory, and the frames decoded.
async fn exchange(cell: &str, zenoh_cfg: Vec<String>, size: (u32, u32)) -> (Vec<bool>, Vec<CameraImage>, u64, bool) {
    let args = bus::BusArgs { zenoh_cfg, ..bus::BusArgs::loopback(cell) };
    let (hub, ep) = bus::open_on_free_port(&args).await.unwrap();
    let peer = bus::open(&bus::BusArgs { connect: vec![ep], ..args }).await.unwrap();
    let topic = cell::CAMERA_IMAGE.topic(cell);
    let in_shm: Arc<Mutex<Vec<bool>>> = Arc::default();
    let s = in_shm.clone();
    let _raw = peer
        .session()
        .declare_subscriber(topic.key().to_string())
        .callback(move |sample| s.lock().unwrap().push(sample.payload().as_shm().is_some()))
        .await
        .unwrap();
    let decoded: Arc<Mutex<Vec<CameraImage>>> = Arc::default();
    let d = decoded.clone();
    let sub = peer.on_message(&topic, move |m: CameraImage, _: &bus::Drops| d.lock().unwrap().push(m)).await.unwrap();
    let publisher = hub.publisher(&topic).await.unwrap();
    let sent: Vec<CameraImage> = (1..=5).map(|k| frame(k, size.0, size.1)).collect();
    tokio::task::block_in_place(|| {
        // Until the subscriptions have matched: the first frame again and again.
        wait("the subscriber got a frame", || {
            publisher.put_blocking(&sent[0]).unwrap();
            std::thread::sleep(std::time::Duration::from_millis(20));
            !decoded.lock().unwrap().is_empty()
        });
        // Each frame until it is decoded: the image topic drops on congestion (a busy
        // machine may lose a 0.9 MB frame sent right after another), as a viewer would.
        for f in &sent[1..] {
            wait("every frame decoded", || {
                publisher.put_blocking(f).unwrap();
                std::thread::sleep(std::time::Duration::from_millis(20));
                decoded.lock().unwrap().last() == Some(f)
            });
        }
    });
    assert_eq!(sub.drops().count, 0, "no frame refused");
    let got = decoded.lock().unwrap().clone();
    let shm = in_shm.lock().unwrap().clone();
    (shm, got, publisher.shm_puts(), publisher.has_shm())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_raw_frame_goes_through_shared_memory_on_one_host() {
    let cell = format!("shm{}", std::process::id());
    let (in_shm, got, shm_puts, has_shm) = exchange(&cell, vec![], (640, 480)).await;
    assert!(has_shm, "the image publisher has the session's shared memory");
    assert!(shm_puts >= 5, "every frame written into shared memory: {shm_puts}");
    // Shared memory is set up per link when it opens: every frame after the first came in it.
    assert!(in_shm.iter().skip(1).all(|&s| s), "frames received in shared memory: {in_shm:?}");
    assert!(in_shm.len() >= 5, "{in_shm:?}");
    let last = got.last().unwrap();
    assert_eq!(last, &frame(5, 640, 480), "the frame decoded is the frame sent");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_shared_memory_off_the_frame_comes_over_the_socket() {
    let cell = format!("noshm{}", std::process::id());
    let off = vec!["transport/shared_memory/enabled:false".to_string()];
    let (in_shm, got, shm_puts, has_shm) = exchange(&cell, off, (640, 480)).await;
    assert!(!has_shm);
    assert_eq!(shm_puts, 0);
    assert!(in_shm.iter().all(|&s| !s), "{in_shm:?}");
    assert_eq!(got.last().unwrap(), &frame(5, 640, 480));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_small_image_stays_on_the_heap() {
    let cell = format!("smallshm{}", std::process::id());
    // 40 × 30 RGB: 3.6 kB, under the threshold.
    let (_, got, shm_puts, has_shm) = exchange(&cell, vec![], (40, 30)).await;
    assert!(has_shm);
    assert!(protocol::encoded_len(&frame(1, 40, 30)) < bus::SHM_MIN_BYTES);
    assert_eq!(shm_puts, 0, "a message under {} bytes is not put in shared memory", bus::SHM_MIN_BYTES);
    assert_eq!(got.last().unwrap(), &frame(5, 40, 30));
}
