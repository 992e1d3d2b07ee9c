//! How a bus node stops: a [`Stop`] signal (a watch channel) flipped by a signal (Ctrl-C,
//! SIGTERM, SIGHUP: [`on_signals`]) or by the
//! node that started it, and a Zenoh router that runs until it is flipped.

use tokio::sync::watch;

use crate::{BusArgs, BusError, Mode, zerr};

/// The stop signal every service loop watches: `true` once it must stop.
pub type Stop = watch::Receiver<bool>;

/// A stop signal flipped on Ctrl-C (SIGINT), SIGTERM (what `kill`, systemd and Docker send)
/// or SIGHUP (the terminal closed): the service stops as it does at its end (a recording is
/// closed with its summary, sessions closed, liveliness tokens gone). A second signal while
/// it stops ends the process at once (exit code 128 + the signal's number). Call it inside a
/// Tokio runtime.
pub fn on_signals() -> Stop {
    let (tx, rx) = watch::channel(false);
    tokio::spawn(async move {
        let Some((name, number)) = next_signal().await else { return };
        tracing::info!("{name}: stopping (a second signal ends the process at once)");
        let _ = tx.send(true);
        if let Some((name, number2)) = next_signal().await {
            tracing::warn!("{name} again: exiting now");
            std::process::exit(128 + number2.max(number));
        }
    });
    rx
}

/// The next of SIGINT, SIGTERM and SIGHUP (Ctrl-C elsewhere), with its name and number;
/// `None` if no handler could be installed (logged).
async fn next_signal() -> Option<(&'static str, i32)> {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let (mut int, mut term, mut hup) =
            match (signal(SignalKind::interrupt()), signal(SignalKind::terminate()), signal(SignalKind::hangup())) {
                (Ok(i), Ok(t), Ok(h)) => (i, t, h),
                (i, t, h) => {
                    let e = [i.err(), t.err(), h.err()].into_iter().flatten().next();
                    tracing::warn!("cannot watch SIGINT, SIGTERM and SIGHUP: {e:?}; the service stops only at its end");
                    return None;
                }
            };
        tokio::select! {
            _ = int.recv() => Some(("Ctrl-C (SIGINT)", 2)),
            _ = term.recv() => Some(("SIGTERM", 15)),
            _ = hup.recv() => Some(("SIGHUP", 1)),
        }
    }
    #[cfg(not(unix))]
    {
        tokio::signal::ctrl_c().await.ok().map(|()| ("Ctrl-C", 2))
    }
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
