//! Untyped bytes on any key, for the recorder and the replay: they carry messages they did
//! not make (and check them with `protocol::any`); a per-period message's copies
//! ([`crate::copies`]) come out once. Reliable (block on congestion) rather than
//! express, because a recording must not lose what it replays; a bounded queue between the
//! network and the reader counts what a slow reader drops.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use zenoh::Wait;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;

use crate::{Bus, BusError, zerr};

/// One sample as it arrived.
#[derive(Debug, Clone)]
pub struct RawSample {
    /// Its key.
    pub key: String,
    /// Its payload.
    pub bytes: Vec<u8>,
    /// When it arrived (ns since the Unix epoch).
    pub received_ns: u64,
}

/// A bounded FIFO of raw samples on one or more key expressions.
pub struct RawSub {
    _subs: Vec<Subscriber<()>>,
    rx: Receiver<RawSample>,
    dropped: Arc<AtomicU64>,
}

impl RawSub {
    /// The next sample, waiting up to `timeout`.
    pub fn recv_timeout(&self, timeout: Duration) -> Option<RawSample> {
        self.rx.recv_timeout(timeout).ok()
    }

    /// Samples dropped because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// A publisher of raw bytes on one key.
pub struct RawPub {
    publisher: Publisher<'static>,
}

impl RawPub {
    /// Publish `bytes`, blocking the calling thread.
    pub fn put_blocking(&self, bytes: &[u8]) -> Result<(), BusError> {
        self.publisher.put(bytes.to_vec()).wait().map_err(zerr)
    }
}

fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

impl Bus {
    /// Every sample on any of `key_exprs` (e.g. `veer/lab/**`), in arrival order, up to
    /// `capacity` waiting.
    pub async fn raw_subscriber(&self, key_exprs: &[String], capacity: usize) -> Result<RawSub, BusError> {
        let (tx, rx): (SyncSender<RawSample>, _) = sync_channel(capacity.max(1));
        let dropped = Arc::new(AtomicU64::new(0));
        let mut subs = Vec::new();
        for k in key_exprs {
            let (tx, counter) = (tx.clone(), dropped.clone());
            let repeats = crate::copies::Repeats::new();
            let sub = self
                .session()
                .declare_subscriber(k.clone())
                .callback(move |sample: Sample| {
                    let bytes = sample.payload().to_bytes();
                    // A per-period message's copies (`--control-copies`) are one message.
                    if crate::copies::is_repeat(&sample, &bytes, &repeats) {
                        return;
                    }
                    let s = RawSample {
                        key: sample.key_expr().as_str().to_string(),
                        bytes: bytes.into_owned(),
                        received_ns: now_ns(),
                    };
                    if let Err(TrySendError::Full(_)) = tx.try_send(s) {
                        counter.fetch_add(1, Ordering::Relaxed);
                    }
                })
                .await
                .map_err(zerr)?;
            subs.push(sub);
        }
        Ok(RawSub { _subs: subs, rx, dropped })
    }

    /// A reliable publisher of raw bytes on `key`.
    pub async fn raw_publisher(&self, key: &str) -> Result<RawPub, BusError> {
        let publisher = self
            .session()
            .declare_publisher(key.to_string())
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(zerr)?;
        Ok(RawPub { publisher })
    }
}
