//! `veer relay`: a TCP relay that delays every byte by a fixed one-way time in each
//! direction — a slow link (a far building, a loaded Wi-Fi) between a service and its
//! router, on a machine without `netem`. Put it in front of the router and point a service's
//! `--connect` at it: its state → command round trip grows by twice `--delay-ms`.
//!
//! Bytes keep their order; each chunk read is written `--delay-ms` after it was read (a
//! user-space relay adds its own scheduling delay, tens of µs, on top).

use std::time::Duration;

use anyhow::{Context, anyhow};
use clap::Args;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::mpsc;
use tokio::time::Instant;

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
        let listener =
            TcpListener::bind(&args.listen).await.with_context(|| format!("listening on {}", args.listen))?;
        tracing::info!(listen = %args.listen, to = %args.to, delay_ms = args.delay_ms, "relay running");
        let stop = bus::wait_stop(bus::ctrl_c());
        tokio::pin!(stop);
        loop {
            tokio::select! {
                () = &mut stop => return Ok(()),
                accepted = listener.accept() => {
                    let (inbound, from) = accepted.context("accepting a connection")?;
                    let to = args.to.clone();
                    tokio::spawn(async move {
                        match TcpStream::connect(&to).await {
                            Ok(outbound) => {
                                tracing::info!(%from, %to, "relaying");
                                relay(inbound, outbound, delay).await;
                                tracing::info!(%from, "connection closed");
                            }
                            Err(e) => tracing::warn!(%from, %to, "cannot connect: {e}"),
                        }
                    });
                }
            }
        }
    })
}

/// Both directions of one connection, until either side closes.
async fn relay(a: TcpStream, b: TcpStream, delay: Duration) {
    let _ = a.set_nodelay(true);
    let _ = b.set_nodelay(true);
    let (ar, aw) = a.into_split();
    let (br, bw) = b.into_split();
    tokio::select! {
        () = pump(ar, bw, delay) => {}
        () = pump(br, aw, delay) => {}
    }
}

/// Bytes from `from` to `to`, each chunk `delay` after it was read.
async fn pump(
    mut from: impl AsyncReadExt + Unpin,
    mut to: impl AsyncWriteExt + Unpin + Send + 'static,
    delay: Duration,
) {
    let (tx, mut rx) = mpsc::unbounded_channel::<(Instant, Vec<u8>)>();
    let writer = tokio::spawn(async move {
        while let Some((due, bytes)) = rx.recv().await {
            tokio::time::sleep_until(due).await;
            if to.write_all(&bytes).await.is_err() {
                break;
            }
        }
        let _ = to.shutdown().await;
    });
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        match from.read(&mut buf).await {
            Ok(0) | Err(_) => break,
            Ok(n) => {
                if tx.send((Instant::now() + delay, buf[..n].to_vec())).is_err() {
                    break;
                }
            }
        }
    }
    drop(tx);
    let _ = writer.await;
}
