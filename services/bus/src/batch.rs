//! A publisher of batches for watchers ([`protocol::Batch`]): the messages pushed are sent
//! together once the oldest is [`Batcher::period`] old (a task checks twice a period), when
//! [`protocol::MAX_BATCH`] are waiting, and at [`Batcher::flush`] (a service's end). Pushing
//! is a move under a lock; encoding and sending happen on the flusher task, off the
//! pushing thread (the control path).

use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use protocol::{Batch, MAX_BATCH, Message, Topic};

use crate::{Bus, BusError, Pub};

/// How often the services send their batches (the viewer bridge's inputs wait at most
/// this long).
pub const WATCH_PERIOD: Duration = Duration::from_millis(100);

struct Pending<M> {
    items: Vec<M>,
    oldest: Option<Instant>,
}

/// Batches of the messages of one topic, for watchers.
pub struct Batcher<M>
where
    Batch<M>: Message,
{
    pending: Arc<Mutex<Pending<M>>>,
    publisher: Arc<Pub<Batch<M>>>,
    flusher: tokio::task::JoinHandle<()>,
    period: Duration,
}

impl<M> Batcher<M>
where
    M: Clone + Send + Sync + 'static,
    Batch<M>: Message,
{
    /// Batches on `topic`, sent every `period` while messages come. Call from the runtime
    /// (the flusher is a task of it).
    pub async fn new(bus: &Bus, topic: &Topic<Batch<M>>, period: Duration) -> Result<Self, BusError> {
        // Lockstep watchers want every batch: the publisher waits rather than drop one.
        let publisher = Arc::new(bus.reliable_publisher(topic).await?);
        let pending = Arc::new(Mutex::new(Pending { items: Vec::new(), oldest: None }));
        let (p, out) = (pending.clone(), publisher.clone());
        let flusher = tokio::spawn(async move {
            loop {
                tokio::time::sleep(period / 2).await;
                let due = {
                    let mut q = p.lock().unwrap_or_else(PoisonError::into_inner);
                    if q.oldest.is_some_and(|t| t.elapsed() >= period) { take(&mut q) } else { None }
                };
                if let Some(b) = due
                    && let Err(e) = out.put(&b).await
                {
                    tracing::debug!("batch not sent: {e}");
                }
            }
        });
        Ok(Self { pending, publisher, flusher, period })
    }

    /// How long the oldest message waits at most (a watcher's delay).
    pub fn period(&self) -> Duration {
        self.period
    }

    /// Add `m` to the next batch; a full batch is sent at once.
    pub fn push(&self, m: M) {
        let full = {
            let mut q = self.pending.lock().unwrap_or_else(PoisonError::into_inner);
            q.items.push(m);
            q.oldest.get_or_insert_with(Instant::now);
            if q.items.len() >= MAX_BATCH { take(&mut q) } else { None }
        };
        if let Some(b) = full {
            self.send_blocking(&b);
        }
    }
}

impl<M> Batcher<M>
where
    Batch<M>: Message,
{
    /// Send what is waiting now, blocking the calling thread (a service's end; a thread
    /// outside the runtime, or a runtime worker).
    pub fn flush(&self) {
        let due = take(&mut self.pending.lock().unwrap_or_else(PoisonError::into_inner));
        if let Some(b) = due {
            self.send_blocking(&b);
        }
    }

    fn send_blocking(&self, b: &Batch<M>) {
        if let Err(e) = self.publisher.put_blocking(b) {
            tracing::debug!("batch not sent: {e}");
        }
    }
}

fn take<M>(q: &mut Pending<M>) -> Option<Batch<M>> {
    q.oldest = None;
    if q.items.is_empty() { None } else { Some(Batch::new(std::mem::take(&mut q.items))) }
}

impl<M> Drop for Batcher<M>
where
    Batch<M>: Message,
{
    /// Stop the flusher and send what is still waiting (blocking).
    fn drop(&mut self) {
        self.flusher.abort();
        self.flush();
    }
}
