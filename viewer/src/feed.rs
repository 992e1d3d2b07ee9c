//! Where the bridge takes the streams published with every state (states, commands,
//! controller statuses, task targets, contacts) from: their batches
//! ([`protocol::arm::STATE_BATCH`], [`protocol::arm::COMMAND_BATCH`],
//! [`protocol::arm::STATUS_BATCH`], [`protocol::arm::TARGET_BATCH`],
//! [`protocol::cell::CONTACTS_BATCH`]) by default, so that watching adds no per-step delivery
//! to the control loop's publishers; or every
//! message (`veer view --every-message`: a replayed recording, or a cell whose publishers
//! do not batch).

use bus::{Bus, BusError, Drops, Sub};
use protocol::{Batch, Message, Topic};

/// One stream, from its batches or message by message.
pub(crate) enum Feed<M>
where
    Batch<M>: Message,
{
    Each(Sub<M>),
    Batched(Sub<Batch<M>>),
}

impl<M: Message + Send + 'static> Feed<M>
where
    Batch<M>: Message,
{
    /// Subscribe to `each` (every message) or to `batched`, queues of `queue`.
    pub(crate) async fn new(
        bus: &Bus,
        each: &Topic<M>,
        batched: &Topic<Batch<M>>,
        every_message: bool,
        queue: usize,
    ) -> Result<Self, BusError> {
        Ok(if every_message {
            Self::Each(bus.queue_subscriber(each, queue).await?)
        } else {
            // A batch holds ~0.1 s of messages: a tenth of the queue is as long.
            Self::Batched(bus.queue_subscriber(batched, (queue / 10).max(4)).await?)
        })
    }

    /// Hand every message waiting to `f`, oldest first; whether there was any.
    pub(crate) fn drain(&mut self, mut f: impl FnMut(M)) -> bool {
        let mut any = false;
        match self {
            Self::Each(s) => {
                while let Some(m) = s.try_next() {
                    f(m);
                    any = true;
                }
            }
            Self::Batched(s) => {
                while let Some(b) = s.try_next() {
                    for m in b.items {
                        f(m);
                    }
                    any = true;
                }
            }
        }
        any
    }

    /// Bad messages dropped so far.
    pub(crate) fn drop_count(&self) -> u64 {
        match self {
            Self::Each(s) => s.drop_count(),
            Self::Batched(s) => s.drop_count(),
        }
    }

    /// The drops with their last reason.
    pub(crate) fn drops(&self) -> Drops {
        match self {
            Self::Each(s) => s.drops(),
            Self::Batched(s) => s.drops(),
        }
    }
}
