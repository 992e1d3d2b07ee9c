//! Typed publishers and subscribers; bad messages are dropped and counted ([`Drops`]).

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use protocol::Message;
use tokio::sync::Notify;
use zenoh::Wait;
use zenoh::bytes::ZBytes;
use zenoh::pubsub::{Publisher, PublisherPutBuilder};
use zenoh::shm::{GarbageCollect, PosixShmProviderBackend, ShmProvider};

use crate::copies;
use crate::local::{Fanout, Inbox};
use crate::{BusError, zerr};

/// Messages of a shared-memory topic this long or longer go through shared memory: a JPEG
/// frame (~24 kB) and a raw one (0.9 MB) do, a small message would not gain (Zenoh's own
/// threshold for copying into shared memory is 3 kB).
pub const SHM_MIN_BYTES: usize = 16 * 1024;

/// Zenoh's shared-memory provider of a session.
pub(crate) type Shm = Arc<ShmProvider<PosixShmProviderBackend>>;

/// A typed publisher.
pub struct Pub<M> {
    publisher: Publisher<'static>,
    local: Option<Fanout>,
    /// The later copies of each message, when it sends more than one ([`crate::copies`]).
    repeater: Option<copies::Repeater>,
    /// The session's shared memory, on a topic of large messages (`TopicInfo::shm`).
    shm: Option<Shm>,
    shm_puts: AtomicU64,
    _m: std::marker::PhantomData<fn(M)>,
}

impl<M: Message> Pub<M> {
    pub(crate) fn new(
        publisher: Publisher<'static>,
        local: Option<Fanout>,
        repeater: Option<copies::Repeater>,
        shm: Option<Shm>,
    ) -> Self {
        Self { publisher, local, repeater, shm, shm_puts: AtomicU64::new(0), _m: std::marker::PhantomData }
    }

    /// `msg` encoded: straight into a shared-memory buffer when this publisher has one and
    /// the message is large (subscribers of this host map it, no socket copies it; one on
    /// another host gets it over the network as any message), on the heap otherwise — also
    /// when the pool is full, after freeing the buffers every subscriber let go.
    fn payload(&self, msg: &M) -> ZBytes {
        if let Some(provider) = &self.shm {
            let len = protocol::encoded_len(msg);
            if len >= SHM_MIN_BYTES
                && let Ok(mut buf) = provider.alloc(len).with_policy::<GarbageCollect>().wait()
                && protocol::encode_into(msg, &mut buf) == Some(len)
            {
                self.shm_puts.fetch_add(1, Ordering::Relaxed);
                return ZBytes::from(buf);
            }
        }
        ZBytes::from(protocol::encode(msg))
    }

    /// Messages it wrote through shared memory so far.
    pub fn shm_puts(&self) -> u64 {
        self.shm_puts.load(Ordering::Relaxed)
    }

    /// Whether it writes large messages through shared memory (a topic of camera frames, in
    /// a session with Zenoh's shared memory on).
    pub fn has_shm(&self) -> bool {
        self.shm.is_some()
    }

    /// To the loop's local subscribers, then to the watchers of this host (when on the local
    /// path).
    fn send_local(&self, bytes: &[u8]) {
        if let Some(f) = &self.local {
            f.send(bytes);
        }
    }

    /// Zenoh's put of `payload`: the only copy, or the first (tagged; the repeater sends the
    /// others).
    fn first_put(&self, payload: ZBytes) -> PublisherPutBuilder<'_> {
        match &self.repeater {
            Some(r) => {
                r.send(payload.clone());
                self.publisher.put(payload).attachment(copies::tag(0))
            }
            None => self.publisher.put(payload),
        }
    }

    /// `msg` encoded, written by the local path when it has one.
    fn encoded(&self, msg: &M) -> ZBytes {
        if self.local.is_some() {
            let bytes = protocol::encode(msg);
            self.send_local(&bytes);
            ZBytes::from(bytes)
        } else {
            self.payload(msg)
        }
    }

    /// Encode and publish.
    pub async fn put(&self, msg: &M) -> Result<(), BusError> {
        let payload = self.encoded(msg);
        self.first_put(payload).await.map_err(zerr)
    }

    /// Encode and publish, blocking the calling thread (no async runtime needed).
    pub fn put_blocking(&self, msg: &M) -> Result<(), BusError> {
        let payload = self.encoded(msg);
        self.first_put(payload).wait().map_err(zerr)
    }

    /// Publish encoded bytes (and raw bytes: tests of bad-message handling), by the local
    /// path too.
    pub async fn put_raw(&self, bytes: Vec<u8>) -> Result<(), BusError> {
        self.send_local(&bytes);
        self.first_put(ZBytes::from(bytes)).await.map_err(zerr)
    }

    /// Subscribers of this host it writes to by the local path now ([`crate::local`]).
    pub fn local_links(&self) -> usize {
        self.local.as_ref().map_or(0, Fanout::peers)
    }
}

pub(crate) struct Shared<M> {
    /// Each message with the time it arrived.
    pub(crate) queue: Mutex<VecDeque<(M, Instant)>>,
    pub(crate) capacity: usize,
    pub(crate) drops: Mutex<Drops>,
    pub(crate) notify: Notify,
}

/// A typed subscriber that drops and counts messages that fail to decode or validate.
pub struct Sub<M> {
    _sub: ZenohSub,
    local: Option<Inbox>,
    shared: Arc<Shared<M>>,
}

impl<M: Message> Sub<M> {
    pub(crate) fn new(sub: ZenohSub, local: Option<Inbox>, shared: Arc<Shared<M>>) -> Self {
        Self { _sub: sub, local, shared }
    }

    /// Publishers of this host sending to it by the local path now ([`crate::local`]; 0
    /// unless it is a [`crate::Bus::control_subscriber`]).
    pub fn local_links(&self) -> usize {
        self.local.as_ref().map_or(0, Inbox::links)
    }

    /// The next valid message waiting (the newest, for a latest-value subscriber), if any.
    pub fn try_next(&mut self) -> Option<M> {
        self.try_next_at().map(|(m, _)| m)
    }

    /// [`Sub::try_next`], with the time the message arrived (decoded, in the subscription's
    /// callback): the simulator times its loop from it.
    pub fn try_next_at(&mut self) -> Option<(M, Instant)> {
        self.shared.queue.lock().ok()?.pop_front()
    }

    /// Wait for the next valid message.
    pub async fn next(&mut self) -> Option<M> {
        let shared = self.shared.clone();
        loop {
            let notified = shared.notify.notified();
            if let Some((m, _)) = shared.queue.lock().ok()?.pop_front() {
                return Some(m);
            }
            notified.await;
        }
    }

    /// Wait up to `timeout` for the next valid message.
    pub async fn next_timeout(&mut self, timeout: Duration) -> Option<M> {
        tokio::time::timeout(timeout, self.next()).await.ok().flatten()
    }

    /// Bad messages dropped so far.
    pub fn drops(&self) -> Drops {
        self.shared.drops.lock().map(|d| d.clone()).unwrap_or_else(|p| p.into_inner().clone())
    }

    /// How many bad messages were dropped so far (no copy of the reason: cheap enough for
    /// every control step).
    pub fn drop_count(&self) -> u64 {
        self.shared.drops.lock().map(|d| d.count).unwrap_or_else(|p| p.into_inner().count)
    }
}

/// A callback subscription made by [`Bus::on_message`]; dropping it unsubscribes.
pub struct Handler {
    _sub: ZenohSub,
    local: Option<Inbox>,
    drops: Arc<Mutex<Drops>>,
}

impl Handler {
    pub(crate) fn new(sub: ZenohSub, local: Option<Inbox>, drops: Arc<Mutex<Drops>>) -> Self {
        Self { _sub: sub, local, drops }
    }

    /// Publishers of this host sending to it by the local path now ([`crate::local`]; 0
    /// for a watcher's subscription, or with `--local-path off`).
    pub fn local_links(&self) -> usize {
        self.local.as_ref().map_or(0, Inbox::links)
    }

    /// Whether its Zenoh subscription is declared now (not while the local path carries
    /// its messages).
    pub fn on_zenoh(&self) -> bool {
        self._sub.declared()
    }

    /// Bad messages dropped so far.
    pub fn drops(&self) -> Drops {
        self.drops.lock().map(|d| d.clone()).unwrap_or_else(|p| p.into_inner().clone())
    }
}

/// Counts of messages dropped on one topic, with rate-limited logging.
#[derive(Debug, Clone)]
pub struct Drops {
    /// Topic key.
    pub topic: String,
    /// Messages dropped.
    pub count: u64,
    /// Reason of the last drop.
    pub last_reason: String,
    last_log: Option<Instant>,
    unlogged: u64,
}

impl Drops {
    pub(crate) fn new(topic: &str) -> Self {
        Self { topic: topic.into(), count: 0, last_reason: String::new(), last_log: None, unlogged: 0 }
    }

    pub(crate) fn record(&mut self, reason: &str) {
        self.count += 1;
        self.last_reason = reason.to_string();
        let now = Instant::now();
        if self.last_log.is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1)) {
            tracing::warn!(topic = %self.topic, dropped = self.count, suppressed = self.unlogged, "dropped a bad message: {reason}");
            self.last_log = Some(now);
            self.unlogged = 0;
        } else {
            self.unlogged += 1;
        }
    }
}

/// A subscription's Zenoh side: its subscriber (`None` while the local path carries its
/// messages) and the callback it is declared with again.
pub(crate) struct ZenohSub {
    pub(crate) slot: Arc<Mutex<Option<zenoh::pubsub::Subscriber<()>>>>,
    pub(crate) callback: Arc<dyn Fn(zenoh::sample::Sample) + Send + Sync>,
}

impl ZenohSub {
    /// Whether Zenoh's subscription is declared now.
    pub(crate) fn declared(&self) -> bool {
        self.slot.lock().is_ok_and(|s| s.is_some())
    }
}
