//! How a bus node stops: a [`Stop`] signal (a watch channel) flipped by Ctrl-C or by the
//! node that started it, and a Zenoh router that runs until it is flipped.

use tokio::sync::watch;

use crate::{BusArgs, BusError, Mode, zerr};

/// The stop signal every service loop watches: `true` once it must stop.
pub type Stop = watch::Receiver<bool>;

/// A stop signal flipped on Ctrl-C (SIGINT). Call it inside a Tokio runtime.
pub fn ctrl_c() -> Stop {
    let (tx, rx) = watch::channel(false);
    tokio::spawn(async move {
        if tokio::signal::ctrl_c().await.is_ok() {
            tracing::info!("Ctrl-C: stopping");
            let _ = tx.send(true);
        }
    });
    rx
}

/// Whether `stop` is set.
pub fn stopped(stop: &Stop) -> bool {
    *stop.borrow()
}

/// Wait until `stop` is set (forever if its sender is gone without setting it).
pub async fn wait_stop(mut stop: Stop) {
    while !*stop.borrow() {
        if stop.changed().await.is_err() {
            std::future::pending::<()>().await;
        }
    }
}

/// A Zenoh router listening on `listen` (with an optional Zenoh JSON5 file), until `stop`.
pub async fn router(listen: Vec<String>, zenoh_config: Option<std::path::PathBuf>, stop: Stop) -> Result<(), BusError> {
    let args = BusArgs { zenoh_config, mode: Some(Mode::Router), listen: listen.clone(), ..BusArgs::default() };
    let session = zenoh::open(args.config()?).await.map_err(zerr)?;
    tracing::info!(?listen, zid = %session.zid(), "router running");
    wait_stop(stop).await;
    session.close().await.map_err(zerr)?;
    tracing::info!("router stopped");
    Ok(())
}
