//! `veer relay`: a TCP relay that delays every byte by a fixed one-way time in each
//! direction — a slow link (a far building, a loaded Wi-Fi) between a service and its
//! router, on a machine without `netem`. Put it in front of the router and point a service's
//! `--connect` at it: its state → command round trip grows by twice `--delay-ms`.
//!
//! Bytes keep their order; each chunk read is written `--delay-ms` after it was read (a
//! user-space relay adds its own scheduling delay, tens of µs, on top; each direction of
//! a connection has a reading and a writing thread).

use std::time::Duration;

use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::mpsc;
use std::time::Instant;

use anyhow::{Context, anyhow};
use clap::Args;

/// `veer relay`.
#[derive(Args, Debug)]
pub struct RelayArgs {
    /// Address to accept connections on, e.g. 0.0.0.0:7448.
    #[arg(long, value_name = "ADDR")]
    pub listen: String,
    /// Address every connection is relayed to, e.g. 127.0.0.1:7447 (the router).
    #[arg(long, value_name = "ADDR")]
    pub to: String,
    /// One-way delay added in each direction (ms).
    #[arg(long, default_value_t = 5.0, value_name = "MS")]
    pub delay_ms: f64,
}

/// Run `veer relay` until Ctrl-C.
pub fn run(args: RelayArgs) -> Result<(), crate::CliError> {
    if !(args.delay_ms.is_finite() && (0.0..=10_000.0).contains(&args.delay_ms)) {
        return Err(crate::CliError::input(anyhow!(
            "--delay-ms {} is invalid: finite, from 0 to 10000",
            args.delay_ms
        )));
    }
    let delay = Duration::from_secs_f64(args.delay_ms / 1000.0);
    crate::runtime(async move {
        let listener = TcpListener::bind(&args.listen).with_context(|| format!("listening on {}", args.listen))?;
        tracing::info!(listen = %args.listen, to = %args.to, delay_ms = args.delay_ms, "relay running");
        // Connections are served by threads of their own (blocking sockets, sleeping to each
        // chunk's due time: a timer of the async runtime rounds to the millisecond).
        let to = args.to.clone();
        std::thread::spawn(move || {
            for inbound in listener.incoming() {
                match inbound {
                    Ok(inbound) => {
                        let to = to.clone();
                        std::thread::spawn(move || connection(inbound, &to, delay));
                    }
                    Err(e) => tracing::warn!("accepting a connection: {e}"),
                }
            }
        });
        bus::wait_stop(bus::on_signals()).await;
        Ok(())
    })
}

/// One connection, both directions, until either side closes.
fn connection(inbound: TcpStream, to: &str, delay: Duration) {
    let from = inbound.peer_addr().map(|a| a.to_string()).unwrap_or_default();
    let outbound = match TcpStream::connect(to) {
        Ok(s) => s,
        Err(e) => {
            tracing::warn!(%from, %to, "cannot connect: {e}");
            return;
        }
    };
    tracing::info!(%from, %to, "relaying");
    let pair = |s: &TcpStream| s.try_clone().map(|c| (s.try_clone(), c));
    let (Ok((Ok(a_read), a_write)), Ok((Ok(b_read), b_write))) = (pair(&inbound), pair(&outbound)) else {
        tracing::warn!(%from, "cannot share the connection's sockets between threads");
        return;
    };
    for s in [&inbound, &outbound] {
        let _ = s.set_nodelay(true);
    }
    let up = std::thread::spawn(move || pump(a_read, b_write, delay));
    pump(b_read, a_write, delay);
    let _ = up.join();
    tracing::info!(%from, "connection closed");
}

/// Bytes from `from` to `to`, each chunk written `delay` after it was read; at the end both
/// sockets are shut down (which ends the other direction too).
fn pump(mut from: TcpStream, to: TcpStream, delay: Duration) {
    let (tx, rx) = mpsc::channel::<(Instant, Vec<u8>)>();
    let mut out = match to.try_clone() {
        Ok(o) => o,
        Err(_) => return,
    };
    let writer = std::thread::spawn(move || {
        while let Ok((due, bytes)) = rx.recv() {
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            if out.write_all(&bytes).is_err() {
                break;
            }
        }
        let _ = out.shutdown(Shutdown::Write);
    });
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        match from.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => {
                if tx.send((Instant::now() + delay, buf[..n].to_vec())).is_err() {
                    break;
                }
            }
        }
    }
    drop(tx);
    let _ = writer.join();
    let _ = from.shutdown(Shutdown::Both);
    let _ = to.shutdown(Shutdown::Both);
}
