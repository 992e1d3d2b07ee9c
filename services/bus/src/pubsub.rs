//! Typed publishers and subscribers; bad messages are dropped and counted ([`Drops`]).

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use protocol::Message;
use tokio::sync::Notify;
use zenoh::Wait;
use zenoh::pubsub::{Publisher, Subscriber};

use crate::{BusError, zerr};

/// A typed publisher.
pub struct Pub<M> {
    publisher: Publisher<'static>,
    _m: std::marker::PhantomData<fn(M)>,
}

impl<M: Message> Pub<M> {
    pub(crate) fn new(publisher: Publisher<'static>) -> Self {
        Self { publisher, _m: std::marker::PhantomData }
    }

    /// Encode and publish.
    pub async fn put(&self, msg: &M) -> Result<(), BusError> {
        self.publisher.put(protocol::encode(msg)).await.map_err(zerr)
    }

    /// Encode and publish, blocking the calling thread (no async runtime needed).
    pub fn put_blocking(&self, msg: &M) -> Result<(), BusError> {
        self.publisher.put(protocol::encode(msg)).wait().map_err(zerr)
    }

    /// Publish raw bytes (tests of bad-message handling).
    pub async fn put_raw(&self, bytes: Vec<u8>) -> Result<(), BusError> {
        self.publisher.put(bytes).await.map_err(zerr)
    }
}

pub(crate) struct Shared<M> {
    pub(crate) queue: Mutex<VecDeque<M>>,
    pub(crate) capacity: usize,
    pub(crate) drops: Mutex<Drops>,
    pub(crate) notify: Notify,
}

/// A typed subscriber that drops and counts messages that fail to decode or validate.
pub struct Sub<M> {
    _sub: Subscriber<()>,
    shared: Arc<Shared<M>>,
}

impl<M: Message> Sub<M> {
    pub(crate) fn new(sub: Subscriber<()>, shared: Arc<Shared<M>>) -> Self {
        Self { _sub: sub, shared }
    }

    /// The next valid message waiting (the newest, for a latest-value subscriber), if any.
    pub fn try_next(&mut self) -> Option<M> {
        self.shared.queue.lock().ok()?.pop_front()
    }

    /// Wait for the next valid message.
    pub async fn next(&mut self) -> Option<M> {
        let shared = self.shared.clone();
        loop {
            let notified = shared.notify.notified();
            if let Some(m) = shared.queue.lock().ok()?.pop_front() {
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
    _sub: Subscriber<()>,
    drops: Arc<Mutex<Drops>>,
}

impl Handler {
    pub(crate) fn new(sub: Subscriber<()>, drops: Arc<Mutex<Drops>>) -> Self {
        Self { _sub: sub, drops }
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
