//! Ports handed to Zenoh (issue 25, point 4): a port taken between the kernel's answer and
//! Zenoh's bind is recognised from Zenoh's own error, and another one is tried.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_taken_port_is_recognised_from_zenohs_error_and_a_free_one_is_found() {
    // A port held by someone else: Zenoh's bind fails, and the error says why.
    let held = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = held.local_addr().unwrap().port();
    let args = bus::BusArgs { listen: vec![format!("tcp/127.0.0.1:{port}")], ..bus::BusArgs::loopback("ports") };
    let e = bus::open(&args).await.map(|_| ()).expect_err("a held port cannot be listened on").to_string();
    assert!(bus::is_address_in_use(&e), "Zenoh's error for a taken port is not recognised: {e}");
    assert!(!bus::is_address_in_use("zenoh configuration: unknown key"), "only a taken address counts");
    // A free port, listened on: another session connects to it.
    let (hub, ep) = bus::open_on_free_port(&bus::BusArgs::loopback("ports")).await.unwrap();
    assert!(ep.starts_with("tcp/127.0.0.1:") && ep != format!("tcp/127.0.0.1:{port}"), "{ep}");
    let peer = bus::open(&bus::BusArgs { connect: vec![ep.clone()], ..bus::BusArgs::loopback("ports") }).await.unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    while peer.session().info().peers_zid().await.count() == 0 {
        assert!(std::time::Instant::now() < deadline, "no peer on {ep}");
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    drop(held);
    peer.close().await.unwrap();
    hub.close().await.unwrap();
}
