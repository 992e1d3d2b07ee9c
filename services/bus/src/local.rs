//! The local path: the topics sent every period (the rows of protocol's topic table marked
//! `local`: an arm's state, command and target) between services of one host over Unix
//! sockets, beside Zenoh.
//!
//! Zenoh's own round trip between two processes of one machine stays 5–6× the kernel's
//! floor (a Unix-socket ping-pong, `veer bench loop`) whatever its options — low-latency
//! transport, fewer runtime threads, Unix-socket links (BENCHMARKS.md, "At the machine's
//! floor"): each sample crosses its runtime's threads, and through a router three processes
//! spend CPU time on it. So a subscriber of a local topic — of the loop itself
//! ([`Role::Control`]) or a watcher of it ([`Role::Watch`]) — also listens on a SEQPACKET
//! socket with an abstract name (no file; bound to its network namespace) and announces it
//! with a liveliness token `veer/<cell>/local/<host>/<name>/<rest of the key>`, where
//! `<host>` names the kernel's boot, the network namespace and the user. A drop-on-congestion
//! publisher of that topic with the same `<host>` connects to every such socket it sees and
//! writes each message to the loop's subscribers, then to the watchers, then puts it on
//! Zenoh as always (for the subscribers elsewhere), never waiting: a full socket (a
//! subscriber that stopped reading) loses the message, as a full Zenoh queue drops it on
//! congestion, and a broken one is forgotten until its token is seen again. While a local
//! publisher is connected the subscriber drops its Zenoh subscription,
//! and declares it again when the last one goes ([`Dedup::set_hook`]); around those moments
//! it takes whichever copy comes first and drops the other by its bytes ([`Dedup`]). A peer
//! of another user is refused on either side (`SO_PEERCRED`). `--local-path off` turns it
//! off; it is off by default when a Zenoh configuration file or `--zenoh-cfg` keys are given
//! (a secured cell: its router's access control then sees every message).

use std::io::Read;
use std::os::fd::{AsFd, AsRawFd, OwnedFd};
use std::os::unix::net::{UnixListener, UnixStream};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use nix::errno::Errno;
use nix::sys::socket::{self, AddressFamily, Backlog, MsgFlags, SockFlag, SockType, UnixAddr, sockopt};
use zenoh::Session;
use zenoh::liveliness::LivelinessToken;
use zenoh::sample::{Sample, SampleKind};

use crate::{BusError, zerr};

/// The largest message the local path carries; larger ones go by Zenoh only.
pub const MAX_LOCAL_BYTES: usize = 64 * 1024;

/// How many recent messages a subscriber remembers to drop their second copy.
const RECENT: usize = 32;

/// This process's `<host>`: `<boot id>-<network namespace>-<uid>`, or `None` when /proc does
/// not tell (then there is no local path).
pub(crate) fn host_id() -> Option<String> {
    let boot = std::fs::read_to_string("/proc/sys/kernel/random/boot_id").ok()?;
    let boot: String = boot.chars().filter(char::is_ascii_hexdigit).take(12).collect();
    let ns = std::fs::read_link("/proc/self/ns/net").ok()?;
    let ns: String = ns.to_string_lossy().chars().filter(char::is_ascii_digit).collect();
    (!boot.is_empty() && !ns.is_empty()).then(|| format!("{boot}-{ns}-{}", nix::unistd::getuid()))
}

/// Whether topic key `key` goes by the local path too (its row in protocol's table says so).
pub(crate) fn is_local(key: &str) -> bool {
    protocol::of_key(key).is_some_and(|t| t.local)
}

/// The key after `veer/<cell>/`, if `key` is in the cell.
fn rest<'a>(cell: &str, key: &'a str) -> Option<&'a str> {
    key.strip_prefix("veer/")?.strip_prefix(cell)?.strip_prefix('/')
}

/// Whether the other end of a connected Unix socket runs as this process's user.
fn same_user(fd: &impl AsFd) -> bool {
    socket::getsockopt(fd, sockopt::PeerCredentials).is_ok_and(|c| c.uid() == nix::unistd::getuid().as_raw())
}

fn seqpacket(flags: SockFlag) -> nix::Result<OwnedFd> {
    socket::socket(AddressFamily::Unix, SockType::SeqPacket, SockFlag::SOCK_CLOEXEC | flags, None)
}

/// What a local subscriber is to the loop: its socket name starts with the letter, and a
/// publisher writes to the loop's own subscribers before the watchers, so that a watcher
/// woken by a state does not take the CPU from the controller answering it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Role {
    /// The control loop itself (`c`).
    Control,
    /// A watcher of it (`w`): perception's clock, the soak.
    Watch,
}

impl Role {
    fn letter(self) -> char {
        match self {
            Role::Control => 'c',
            Role::Watch => 'w',
        }
    }

    fn of_name(name: &str) -> Role {
        if name.starts_with('w') { Role::Watch } else { Role::Control }
    }
}

/// Which way a copy came.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Via {
    Local,
    Zenoh,
}

/// A subscriber's record of the copies it took, to drop each message's second copy.
pub(crate) struct Dedup {
    /// Local publishers connected now.
    links: AtomicUsize,
    recent: Mutex<Recent>,
    /// Called with `true` when the first local publisher connects, `false` when the last
    /// one goes (not when the inbox closes): the subscriber drops its Zenoh subscription
    /// while the local path carries the messages, and declares it again after.
    hook: Mutex<Option<LinkHook>>,
}

type LinkHook = Box<dyn Fn(bool) + Send + Sync>;

struct Recent {
    slots: Vec<(Vec<u8>, Via, bool)>,
    next: usize,
}

impl Dedup {
    pub(crate) fn new() -> Self {
        let slots = (0..RECENT).map(|_| (Vec::new(), Via::Zenoh, false)).collect();
        Dedup { links: AtomicUsize::new(0), recent: Mutex::new(Recent { slots, next: 0 }), hook: Mutex::new(None) }
    }

    /// Set the hook of the link transitions; called at once with `true` when a local
    /// publisher is connected already.
    pub(crate) fn set_hook(&self, hook: impl Fn(bool) + Send + Sync + 'static) {
        if let Ok(mut h) = self.hook.lock() {
            if self.links.load(Ordering::Acquire) > 0 {
                hook(true);
            }
            *h = Some(Box::new(hook));
        }
    }

    fn link_up(&self) {
        if self.links.fetch_add(1, Ordering::AcqRel) == 0
            && let Ok(h) = self.hook.lock()
            && let Some(h) = h.as_ref()
        {
            h(true);
        }
    }

    fn link_down(&self, closed: &AtomicBool) {
        if self.links.fetch_sub(1, Ordering::AcqRel) == 1
            && !closed.load(Ordering::Acquire)
            && let Ok(h) = self.hook.lock()
            && let Some(h) = h.as_ref()
        {
            h(false);
        }
    }

    /// Whether this copy is the first of its message: a copy that came the other way with
    /// the same bytes was taken already, it is not (and that record is used up). The slots
    /// keep their buffers: no allocation once each has held a message.
    /// Zenoh's copies are recorded too while no local publisher is connected yet: a
    /// publisher writes locally as soon as its connect returns, before this side counts the
    /// link, and those copies must not come twice.
    pub(crate) fn admit(&self, bytes: &[u8], via: Via) -> bool {
        let Ok(mut r) = self.recent.lock() else { return true };
        if let Some(slot) = r.slots.iter_mut().find(|(b, v, live)| *live && *v != via && b.as_slice() == bytes) {
            slot.2 = false;
            return false;
        }
        let i = r.next;
        r.next = (i + 1) % r.slots.len();
        let slot = &mut r.slots[i];
        slot.0.clear();
        slot.0.extend_from_slice(bytes);
        slot.1 = via;
        slot.2 = true;
        true
    }
}

/// A subscriber's end of the local path: its socket, its token, a thread per connected
/// publisher calling `deliver`; dropping it closes them.
pub(crate) struct Inbox {
    _token: LivelinessToken,
    dedup: Arc<Dedup>,
    listener: UnixListener,
    conns: Arc<Mutex<Vec<(u64, UnixStream)>>>,
    closed: Arc<AtomicBool>,
}

impl Inbox {
    /// Listen for the local publishers of `key` and announce it; `deliver` gets every message
    /// they send (on this inbox's threads), `dedup` counts the links.
    #[allow(clippy::too_many_arguments)] // the subscription's parts, each used once
    pub(crate) async fn open(
        session: &Session,
        cell: &str,
        key: &str,
        host: &str,
        role: Role,
        dedup: Arc<Dedup>,
        deliver: impl Fn(&[u8]) + Send + Sync + 'static,
    ) -> Result<Inbox, BusError> {
        let rest = rest(cell, key).ok_or_else(|| BusError::Zenoh(format!("{key} is not in cell {cell}")))?;
        let name = unique_name(role);
        let fail = |what: &str, e: nix::Error| BusError::Zenoh(format!("local path of {key}: {what}: {e}"));
        let fd = seqpacket(SockFlag::empty()).map_err(|e| fail("socket", e))?;
        let addr = UnixAddr::new_abstract(name.as_bytes()).map_err(|e| fail("address", e))?;
        socket::bind(fd.as_raw_fd(), &addr).map_err(|e| fail("bind", e))?;
        socket::listen(&fd, Backlog::new(16).map_err(|e| fail("listen", e))?).map_err(|e| fail("listen", e))?;
        let listener = UnixListener::from(fd);
        let accepting = listener.try_clone().map_err(|e| BusError::Zenoh(format!("local path of {key}: {e}")))?;
        let token = session
            .liveliness()
            .declare_token(format!("veer/{cell}/local/{host}/{name}/{rest}"))
            .await
            .map_err(zerr)?;
        let (conns, closed) = (Arc::new(Mutex::new(Vec::new())), Arc::new(AtomicBool::new(false)));
        let (kept, stop, deliver, links) = (conns.clone(), closed.clone(), Arc::new(deliver), dedup.clone());
        let topic = key.to_string();
        std::thread::Builder::new()
            .name("veer-local-accept".into())
            .spawn(move || accept(accepting, &topic, &kept, &stop, &links, &deliver))
            .map_err(|e| BusError::Zenoh(format!("local path of {key}: {e}")))?;
        Ok(Inbox { _token: token, dedup, listener, conns, closed })
    }

    /// Local publishers connected now.
    pub(crate) fn links(&self) -> usize {
        self.dedup.links.load(Ordering::Acquire)
    }
}

/// Accept local publishers until the inbox closes: same-user ones get a reading thread.
fn accept(
    listener: UnixListener,
    topic: &str,
    conns: &Arc<Mutex<Vec<(u64, UnixStream)>>>,
    closed: &Arc<AtomicBool>,
    dedup: &Arc<Dedup>,
    deliver: &Arc<impl Fn(&[u8]) + Send + Sync + 'static>,
) {
    let (mut refused, mut failing) = (crate::Throttled::new(), crate::Throttled::new());
    for (id, conn) in (0u64..).zip(listener.incoming()) {
        if closed.load(Ordering::Acquire) {
            return;
        }
        let stream = match conn {
            Ok(s) => s,
            Err(e) => {
                // A lasting error (out of file descriptors) must not spin a core.
                failing.warn(|n| tracing::warn!(%topic, suppressed = n, "local path: accepting failed: {e}"));
                std::thread::sleep(std::time::Duration::from_millis(10));
                continue;
            }
        };
        if !same_user(&stream) {
            refused.warn(|n| tracing::warn!(%topic, suppressed = n, "refused a local publisher of another user"));
            continue;
        }
        let (Ok(kept), Ok(mut c)) = (stream.try_clone(), conns.lock()) else { continue };
        // Closed while this one was accepted: the inbox's shutdown missed it.
        if closed.load(Ordering::Acquire) {
            return;
        }
        c.push((id, kept));
        drop(c);
        let (dedup, deliver, conns, closed) = (dedup.clone(), deliver.clone(), conns.clone(), closed.clone());
        let gone = conns.clone();
        // The link counts from its thread, so that a thread that cannot start leaves no link
        // counted (and Zenoh's subscription in place).
        let spawned = std::thread::Builder::new().name("veer-local-rx".into()).spawn(move || {
            dedup.link_up();
            read_messages(stream, &*deliver);
            dedup.link_down(&closed);
            if let Ok(mut c) = conns.lock() {
                c.retain(|(i, _)| *i != id);
            }
        });
        if spawned.is_err() {
            tracing::warn!(%topic, "no thread for a local publisher: it is refused, Zenoh carries its messages");
            if let Ok(mut c) = gone.lock()
                && let Some(at) = c.iter().position(|(i, _)| *i == id)
            {
                let (_, s) = c.remove(at);
                let _ = s.shutdown(std::net::Shutdown::Both);
            }
        }
    }
}

/// Hand every message of one connection to `deliver` until it closes.
fn read_messages(mut stream: UnixStream, deliver: &impl Fn(&[u8])) {
    let mut buf = vec![0u8; MAX_LOCAL_BYTES];
    loop {
        match stream.read(&mut buf) {
            Ok(0) => return,
            Ok(n) => deliver(&buf[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(_) => return,
        }
    }
}

impl Drop for Inbox {
    fn drop(&mut self) {
        self.closed.store(true, Ordering::Release);
        // Shutting the listening socket down wakes the accepting thread; the connections'
        // shutdown ends their readers.
        let _ = socket::shutdown(self.listener.as_raw_fd(), socket::Shutdown::Both);
        if let Ok(c) = self.conns.lock() {
            for (_, s) in c.iter() {
                let _ = s.shutdown(std::net::Shutdown::Both);
            }
        }
    }
}

/// A socket name no other live process uses: pid, a counter and the time.
fn unique_name(role: Role) -> String {
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.subsec_nanos());
    format!("{}veer-{}-{}-{nanos}", role.letter(), std::process::id(), NEXT.fetch_add(1, Ordering::Relaxed))
}

/// A publisher's end of the local path: a socket per local subscriber of its key, found by
/// their tokens.
pub(crate) struct Fanout {
    _watch: zenoh::pubsub::Subscriber<()>,
    peers: Arc<Mutex<Vec<(String, Role, OwnedFd)>>>,
}

impl Fanout {
    /// Watch for the local subscribers of `key` and connect to each.
    pub(crate) async fn open(session: &Session, cell: &str, key: &str, host: &str) -> Result<Fanout, BusError> {
        let rest = rest(cell, key).ok_or_else(|| BusError::Zenoh(format!("{key} is not in cell {cell}")))?;
        let prefix = format!("veer/{cell}/local/{host}/");
        let peers: Arc<Mutex<Vec<(String, Role, OwnedFd)>>> = Arc::default();
        let found = peers.clone();
        let watch = session
            .liveliness()
            .declare_subscriber(format!("{prefix}*/{rest}"))
            .history(true)
            .callback(move |s: Sample| {
                let Some(name) = s.key_expr().as_str().strip_prefix(&prefix).and_then(|r| r.split('/').next()) else {
                    return;
                };
                if s.kind() != SampleKind::Put {
                    if let Ok(mut p) = found.lock() {
                        p.retain(|(n, _, _)| n != name);
                    }
                    return;
                }
                // A token seen again (history and live at once) keeps its link. The connect
                // never waits (a socket whose backlog is full is skipped) and is made without
                // the lock the control path's sends take.
                if found.lock().is_ok_and(|p| p.iter().any(|(n, _, _)| n == name)) {
                    return;
                }
                let Some(fd) = connect(name) else { return };
                if let Ok(mut p) = found.lock()
                    && !p.iter().any(|(n, _, _)| n == name)
                {
                    insert_peer(&mut p, name, fd);
                }
            })
            .await
            .map_err(zerr)?;
        Ok(Fanout { _watch: watch, peers })
    }

    /// Local subscribers connected now.
    pub(crate) fn peers(&self) -> usize {
        self.peers.lock().map_or(0, |p| p.len())
    }

    /// Send `bytes` to every local subscriber now, the loop's own first (the peers are kept
    /// in that order), then the watchers, in one pass, never waiting: a full socket drops the
    /// message for that subscriber, a broken one is forgotten.
    pub(crate) fn send(&self, bytes: &[u8]) {
        if bytes.len() > MAX_LOCAL_BYTES {
            return;
        }
        let Ok(mut peers) = self.peers.lock() else { return };
        peers.retain(|(_, _, fd)| {
            match socket::send(fd.as_raw_fd(), bytes, MsgFlags::MSG_DONTWAIT | MsgFlags::MSG_NOSIGNAL) {
                Ok(_) | Err(Errno::EAGAIN) | Err(Errno::EINTR) => true,
                Err(_) => false,
            }
        });
    }
}

/// Add peer `name` after the loop's own subscribers if it is one of them, else at the end:
/// the order [`Fanout::send`] writes in.
fn insert_peer(peers: &mut Vec<(String, Role, OwnedFd)>, name: &str, fd: OwnedFd) {
    let role = Role::of_name(name);
    let at = match role {
        Role::Control => peers.partition_point(|(_, r, _)| *r == Role::Control),
        Role::Watch => peers.len(),
    };
    peers.insert(at, (name.to_string(), role, fd));
}

/// Connect to the local subscriber socket `name`, if it is there, takes the connection at
/// once (non-blocking: a full backlog is a refusal) and is of this user.
fn connect(name: &str) -> Option<OwnedFd> {
    let fd = seqpacket(SockFlag::SOCK_NONBLOCK).ok()?;
    let addr = UnixAddr::new_abstract(name.as_bytes()).ok()?;
    socket::connect(fd.as_raw_fd(), &addr).ok()?;
    same_user(&fd).then_some(fd)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_loops_own_subscribers_are_written_to_before_the_watchers() {
        let mut peers = Vec::new();
        for name in ["w1", "c1", "w2", "c2", "c3", "w3"] {
            let fd = OwnedFd::from(std::fs::File::open("/dev/null").unwrap());
            insert_peer(&mut peers, name, fd);
        }
        let order: Vec<&str> = peers.iter().map(|(n, _, _)| n.as_str()).collect();
        assert_eq!(order, ["c1", "c2", "c3", "w1", "w2", "w3"]);
    }

    #[test]
    fn the_second_copy_of_a_message_is_dropped_whichever_way_came_first() {
        let d = Dedup::new();
        // Zenoh's copies of one message sent twice are two messages.
        assert!(d.admit(b"a", Via::Zenoh) && d.admit(b"a", Via::Zenoh));
        assert!(d.admit(b"s1", Via::Local));
        assert!(!d.admit(b"s1", Via::Zenoh), "the Zenoh copy of a message taken locally");
        assert!(d.admit(b"s2", Via::Zenoh));
        assert!(!d.admit(b"s2", Via::Local), "the local copy of a message taken from Zenoh");
        // The same bytes sent twice are two messages: each way delivers both once.
        assert!(d.admit(b"r", Via::Local) && d.admit(b"r", Via::Local));
        assert!(!d.admit(b"r", Via::Zenoh) && !d.admit(b"r", Via::Zenoh));
        assert!(d.admit(b"r", Via::Zenoh), "a third copy is a new message");
        // A message only Zenoh carried (the local copy was lost) is delivered.
        assert!(d.admit(b"lost", Via::Zenoh));
    }

    #[test]
    fn the_host_names_boot_namespace_and_user() {
        let h = host_id().unwrap();
        let f: Vec<&str> = h.split('-').collect();
        assert_eq!(f.len(), 3, "{h}");
        assert!(f.iter().all(|x| !x.is_empty() && x.chars().all(|c| c.is_ascii_alphanumeric())), "{h}");
        assert!(is_local("veer/lab/arm/left/state") && is_local("veer/lab/arm/a0/command"));
        assert!(!is_local("veer/lab/perception/obstacles") && !is_local("veer/lab/arm/left/batch/state"));
        assert_eq!(rest("lab", "veer/lab/arm/left/state"), Some("arm/left/state"));
        assert_eq!(rest("la", "veer/lab/arm/left/state"), None);
    }
}
