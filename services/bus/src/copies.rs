//! Copies of the per-period messages for a lossy link (`--control-copies N`).
//!
//! The control loop's per-period topics (protocol's table rows marked `local`: state,
//! command, target) go best effort: on a link with datagrams (Zenoh's `udp/…?rel=1;
//! mixed_rel=1`, QUIC with datagrams beside its reliable stream) each message is a datagram
//! that is never resent, and the newest-wins rule (a stale command moves nothing) covers the
//! ones lost. With one copy a period is missed when its state or its command is lost: at 5 %
//! packet loss each way about 1 in 10. A publisher asked for N copies sends each message N
//! times, every copy tagged with this module's attachment: the first at once, the others
//! [`COPY_GAP`] apart from a thread of their own ([`Repeater`]), so that no two copies share
//! a UDP packet (QUIC puts datagrams queued together in one) and the loop's thread never
//! waits; a subscriber takes the first copy that arrives and drops the others by their bytes
//! ([`Repeats`]). Two copies miss a period only when both copies of the state or both of the
//! command are lost: at 5 % about 1 in 200.
//!
//! Untagged messages (one copy, or another client's) are never compared: two messages may
//! carry the same bytes and both count.

use std::sync::Mutex;
use std::sync::mpsc::{SyncSender, TrySendError, sync_channel};
use std::time::Duration;

use zenoh::Wait;
use zenoh::bytes::ZBytes;
use zenoh::pubsub::Publisher;

/// How long after the previous copy the next one goes: longer than it takes to send one
/// datagram, much shorter than a control period (1 ms at 1 kHz).
pub const COPY_GAP: Duration = Duration::from_micros(150);

/// Messages waiting for their later copies; a message that finds it full gets none (its first
/// copy went).
const WAITING: usize = 8;

/// The thread that sends a publisher's later copies (index 1 to N−1), each [`COPY_GAP`]
/// after the one before, on a publisher of its own (same key and QoS); it ends with the
/// typed publisher. Every copy shares the first one's payload (Zenoh's bytes are counted
/// references: nothing is copied).
pub(crate) struct Repeater {
    tx: SyncSender<ZBytes>,
}

impl Repeater {
    /// Start the thread for `copies` copies in all (at least 2) on `publisher`.
    pub(crate) fn start(publisher: Publisher<'static>, copies: u8) -> std::io::Result<Self> {
        let (tx, rx) = sync_channel::<ZBytes>(WAITING);
        let key = publisher.key_expr().to_string();
        std::thread::Builder::new().name("veer-copies".into()).spawn(move || {
            let mut failed = crate::Throttled::new();
            while let Ok(payload) = rx.recv() {
                for i in 1..copies {
                    std::thread::sleep(COPY_GAP);
                    if let Err(e) = publisher.put(payload.clone()).attachment(tag(i)).wait() {
                        failed.warn(|n| tracing::warn!(topic = %key, suppressed = n, "a copy was not sent: {e}"));
                    }
                }
            }
        })?;
        Ok(Repeater { tx })
    }

    /// Queue the later copies of `payload`.
    pub(crate) fn send(&self, payload: ZBytes) {
        if let Err(TrySendError::Full(_)) = self.tx.try_send(payload) {
            tracing::debug!("copies waiting: this message goes once");
        }
    }
}

/// The attachment's first bytes; the copy's index (0 first) follows.
const TAG: &[u8; 6] = b"veer:c";

/// How many recent tagged messages a subscriber remembers.
const RECENT: usize = 16;

/// The attachment of copy `index`.
pub(crate) fn tag(index: u8) -> [u8; 7] {
    let mut t = [0; 7];
    t[..6].copy_from_slice(TAG);
    t[6] = index;
    t
}

/// Whether an attachment marks a copy.
pub(crate) fn is_copy(attachment: &[u8]) -> bool {
    attachment.len() == TAG.len() + 1 && attachment.starts_with(TAG)
}

/// The recent tagged messages (key and bytes) of one subscription: a copy whose key and
/// bytes are among them is a repeat. The slots keep their buffers: no allocation once each
/// has held a message.
pub(crate) struct Repeats {
    recent: Mutex<Recent>,
}

struct Recent {
    slots: Vec<(String, Vec<u8>)>,
    next: usize,
}

impl Repeats {
    pub(crate) fn new() -> Self {
        Repeats { recent: Mutex::new(Recent { slots: vec![(String::new(), Vec::new()); RECENT], next: 0 }) }
    }

    /// Whether a tagged copy on `key` is the first of its message (then it is remembered).
    pub(crate) fn first(&self, key: &str, bytes: &[u8]) -> bool {
        let Ok(mut r) = self.recent.lock() else { return true };
        if r.slots.iter().any(|(k, b)| b.as_slice() == bytes && k == key) {
            return false;
        }
        let i = r.next;
        let (k, b) = &mut r.slots[i];
        k.clear();
        k.push_str(key);
        b.clear();
        b.extend_from_slice(bytes);
        r.next = (i + 1) % RECENT;
        true
    }
}

/// Whether `sample` (its payload `bytes`) is a tagged copy of a message `repeats` took
/// already.
pub(crate) fn is_repeat(sample: &zenoh::sample::Sample, bytes: &[u8], repeats: &Repeats) -> bool {
    sample.attachment().is_some_and(|a| is_copy(&a.to_bytes())) && !repeats.first(sample.key_expr().as_str(), bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_message_is_taken_once_whichever_copy_comes_first() {
        let r = Repeats::new();
        assert!(r.first("a", b"m1"));
        assert!(!r.first("a", b"m1"), "the second copy");
        assert!(r.first("b", b"m1"), "another key's message with the same bytes");
        assert!(r.first("a", b"m2"));
        // A message whose first copy was lost: its second is taken.
        assert!(r.first("a", b"m4"));
        // Beyond the ring the bytes are new again (no message repeats after 16 others).
        for i in 0..RECENT {
            assert!(r.first("a", format!("n{i}").as_bytes()));
        }
        assert!(r.first("a", b"m1"));
    }

    #[test]
    fn the_tag_carries_its_index_and_nothing_else_is_one() {
        assert!(is_copy(&tag(0)) && is_copy(&tag(3)));
        assert_eq!(tag(2)[6], 2);
        assert!(!is_copy(b"veer:c") && !is_copy(b"veer:cxx") && !is_copy(b"other!!"));
    }
}
