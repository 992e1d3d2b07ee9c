//! An open Zenoh session in a cell: typed publishers and subscribers, liveliness.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use protocol::{Message, Topic};
use tokio::sync::Notify;
use zenoh::liveliness::LivelinessToken;
use zenoh::qos::{CongestionControl, Reliability};
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use crate::pubsub::{Drops, Handler, Pub, Shared, Sub, ZenohSub};
use crate::{BusArgs, BusError, zerr};

/// An open session in a cell.
#[derive(Clone)]
pub struct Bus {
    session: Session,
    cell: String,
    /// This host's name on the local path ([`crate::local`]), `None` without one.
    local: Option<Arc<str>>,
    /// Copies of each per-period message over Zenoh (`--control-copies`, [`crate::copies`]).
    copies: u8,
}

impl std::fmt::Debug for Bus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bus").field("cell", &self.cell).field("zid", &self.session.zid().to_string()).finish()
    }
}

/// Open a session as `args` say.
pub async fn open(args: &BusArgs) -> Result<Bus, BusError> {
    let cell = args.cell.clone();
    if cell.is_empty() || cell.contains(['/', '*', '$', '?', '#']) {
        return Err(BusError::Cell(cell));
    }
    let config = args.config()?;
    // Client mode from the flag or from the configuration file.
    let client = config.get_json("mode").is_ok_and(|m| m.trim_matches('"') == "client");
    let router = config.get_json("connect/endpoints").unwrap_or_default();
    if client {
        tracing::info!(%router, "connecting as a client: waiting for the router");
    }
    let session = zenoh::open(config).await.map_err(zerr)?;
    if client {
        tracing::info!(%router, "connected to the router");
    }
    let local = if args.uses_local_path() { crate::local::host_id().map(Arc::from) } else { None };
    Ok(Bus { session, cell, local, copies: args.control_copies })
}

/// How many free ports [`open_on_free_port`] tries before it gives up.
pub const FREE_PORT_TRIES: usize = 8;

/// Open a session as `args` say, listening on a free loopback TCP port instead of
/// `args.listen`: the session and its endpoint (`tcp/127.0.0.1:PORT`), for the sessions
/// that others on this machine join (`veer up`'s hub, `veer bench loop`). A port the kernel
/// hands out can be taken by another process before Zenoh binds it; then another is tried
/// ([`FREE_PORT_TRIES`] at most).
pub async fn open_on_free_port(args: &BusArgs) -> Result<(Bus, String), BusError> {
    let mut last = None;
    for _ in 0..FREE_PORT_TRIES {
        let ep = free_loopback_endpoint()?;
        match open(&BusArgs { listen: vec![ep.clone()], ..args.clone() }).await {
            Ok(bus) => return Ok((bus, ep)),
            Err(e) if is_address_in_use(&e.to_string()) => {
                tracing::debug!(%ep, "taken before Zenoh bound it: trying another port");
                last = Some(e);
            }
            Err(e) => return Err(e),
        }
    }
    Err(last.unwrap_or_else(|| BusError::Zenoh("no free port".into())))
}

/// A loopback TCP endpoint on a port the kernel says is free now (`tcp/127.0.0.1:PORT`).
pub fn free_loopback_endpoint() -> Result<String, BusError> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_err(|e| BusError::Zenoh(format!("finding a free port: {e}")))?
        .port();
    Ok(format!("tcp/127.0.0.1:{port}"))
}

/// Whether an error (Zenoh's, or a service's log line) says a listening address was taken.
pub fn is_address_in_use(text: &str) -> bool {
    text.contains("Address already in use") || text.contains("os error 98") || text.contains("AddrInUse")
}

impl Bus {
    /// The cell name.
    pub fn cell(&self) -> &str {
        &self.cell
    }

    /// The underlying Zenoh session (for what this crate does not wrap).
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// A typed publisher. Control-path data is never blocked on (congestion drops) and never
    /// waits in a batch: every message is sent at once (Zenoh `express`), the lowest latency
    /// for veer's small, periodic messages. The per-period topics (state, command, target:
    /// protocol's table rows marked `local`) go best effort — on a link with datagrams each
    /// message is one, never resent; newest wins — also by the local path on one host, and
    /// `--control-copies` times over Zenoh ([`crate::copies`]).
    pub async fn publisher<M: Message>(&self, topic: &Topic<M>) -> Result<Pub<M>, BusError> {
        self.publisher_with(topic, CongestionControl::Drop).await
    }

    /// A typed publisher that never drops: on congestion it waits (Zenoh `Block`), and it
    /// is reliable on every topic. For lockstep runs, whose every message must reach every
    /// subscriber (a recorder among them) for the run to be repeatable; real-time control
    /// paths use [`Bus::publisher`].
    pub async fn reliable_publisher<M: Message>(&self, topic: &Topic<M>) -> Result<Pub<M>, BusError> {
        self.publisher_with(topic, CongestionControl::Block).await
    }

    async fn publisher_with<M: Message>(&self, topic: &Topic<M>, cc: CongestionControl) -> Result<Pub<M>, BusError> {
        // The real-time control path (drop on congestion, per-period topics).
        let per_period = cc == CongestionControl::Drop && crate::local::is_local(topic.key());
        let reliability = if per_period { Reliability::BestEffort } else { Reliability::Reliable };
        let declare = || {
            self.session
                .declare_publisher(topic.key().to_string())
                .congestion_control(cc)
                .express(true)
                .reliability(reliability)
        };
        let publisher = declare().await.map_err(zerr)?;
        let repeater = match self.copies {
            n if per_period && n > 1 => Some(
                crate::copies::Repeater::start(declare().await.map_err(zerr)?, n)
                    .map_err(|e| BusError::Zenoh(format!("{}: the thread of its copies: {e}", topic.key())))?,
            ),
            _ => None,
        };
        let local = match &self.local {
            Some(host) if per_period => {
                match crate::local::Fanout::open(&self.session, &self.cell, topic.key(), host).await {
                    Ok(f) => Some(f),
                    Err(e) => {
                        tracing::debug!(topic = %topic.key(), "no local path: {e}");
                        None
                    }
                }
            }
            _ => None,
        };
        // A topic of large messages (camera frames) writes them into shared memory when this
        // session has Zenoh's (`transport/shared_memory`, on unless configured off).
        let shm = match protocol::of_key(topic.key()) {
            Some(t) if t.shm => self.session.get_shm_provider().await,
            _ => None,
        };
        Ok(Pub::new(publisher, local, repeater, shm))
    }

    /// A latest-value subscriber: a slow reader only ever sees the newest message, and never
    /// holds the bus back. Every message is decoded and validated as it arrives, so bad
    /// messages are counted even when a newer one replaces them before anyone reads.
    pub async fn subscriber<M: Message + Send + 'static>(&self, topic: &Topic<M>) -> Result<Sub<M>, BusError> {
        self.subscribe(topic, 1, None).await
    }

    /// A latest-value subscriber on the control loop itself (the simulator's commands, the
    /// controller's targets and states of the other arms): as [`Bus::subscriber`], and for a
    /// local topic also by the local path from publishers of this host ([`crate::local`]),
    /// then without Zenoh's subscription while that path carries the messages.
    pub async fn control_subscriber<M: Message + Send + 'static>(&self, topic: &Topic<M>) -> Result<Sub<M>, BusError> {
        self.subscribe(topic, 1, Some(crate::local::Role::Control)).await
    }

    /// A FIFO subscriber keeping up to `capacity` messages (for streams where every message
    /// counts, e.g. lockstep commands or a recorder); the oldest go first when it is full.
    pub async fn queue_subscriber<M: Message + Send + 'static>(
        &self,
        topic: &Topic<M>,
        capacity: usize,
    ) -> Result<Sub<M>, BusError> {
        self.subscribe(topic, capacity.max(1), None).await
    }

    async fn subscribe<M: Message + Send + 'static>(
        &self,
        topic: &Topic<M>,
        capacity: usize,
        local: Option<crate::local::Role>,
    ) -> Result<Sub<M>, BusError> {
        let shared = Arc::new(Shared {
            queue: Mutex::new(VecDeque::with_capacity(capacity)),
            capacity,
            drops: Mutex::new(Drops::new(topic.key())),
            notify: Notify::new(),
        });
        let inbox = shared.clone();
        let deliver = move |bytes: &[u8]| match protocol::decode::<M>(bytes) {
            Ok(m) => {
                let at = std::time::Instant::now();
                if let Ok(mut q) = inbox.queue.lock() {
                    if q.len() >= inbox.capacity {
                        q.pop_front();
                    }
                    q.push_back((m, at));
                }
                inbox.notify.notify_one();
            }
            Err(e) => {
                if let Ok(mut d) = inbox.drops.lock() {
                    d.record(&e.to_string());
                }
            }
        };
        let (sub, local) = self.declare(topic.key(), local, deliver).await?;
        Ok(Sub::new(sub, local, shared))
    }

    /// Hand every valid message to `handler` on the session's receiving thread, together with
    /// the topic's drop counts so far. No queue and no task wake-up between the network and the
    /// handler: the lowest-latency path, for real-time control loops. The handler runs on a
    /// Zenoh thread, so it must not block (publishing with [`Pub::put_blocking`] does not
    /// block: control-path publishers drop on congestion). Bad messages are dropped and
    /// counted as for [`Bus::subscriber`]. For a local topic it takes the local path from
    /// publishers of this host as a watcher ([`crate::local`]: written to after the loop's own
    /// subscribers, so that it does not wake before them).
    pub async fn on_message<M, F>(&self, topic: &Topic<M>, handler: F) -> Result<Handler, BusError>
    where
        M: Message + Send + 'static,
        F: FnMut(M, &Drops) + Send + 'static,
    {
        self.handle(topic, handler, Some(crate::local::Role::Watch)).await
    }

    /// [`Bus::on_message`] for the control loop itself (the controller answering states, a
    /// simulator or gateway taking commands): for a local topic also by the local path from
    /// publishers of this host ([`crate::local`]), the handler then running on that path's
    /// thread as well, written to before the watchers ([`Bus::on_message`]: perception's
    /// clock, the soak's).
    pub async fn on_control<M, F>(&self, topic: &Topic<M>, handler: F) -> Result<Handler, BusError>
    where
        M: Message + Send + 'static,
        F: FnMut(M, &Drops) + Send + 'static,
    {
        self.handle(topic, handler, Some(crate::local::Role::Control)).await
    }

    async fn handle<M, F>(
        &self,
        topic: &Topic<M>,
        handler: F,
        local: Option<crate::local::Role>,
    ) -> Result<Handler, BusError>
    where
        M: Message + Send + 'static,
        F: FnMut(M, &Drops) + Send + 'static,
    {
        let drops = Arc::new(Mutex::new(Drops::new(topic.key())));
        let counts = drops.clone();
        let handler = Mutex::new(handler);
        let deliver = move |bytes: &[u8]| {
            let decoded = protocol::decode::<M>(bytes);
            let Ok(mut d) = counts.lock() else { return };
            match decoded {
                Ok(m) => {
                    if let Ok(mut h) = handler.lock() {
                        (*h)(m, &d);
                    }
                }
                Err(e) => d.record(&e.to_string()),
            }
        };
        let (sub, local) = self.declare(topic.key(), local, deliver).await?;
        Ok(Handler::new(sub, local, drops))
    }

    /// Subscribe `deliver` to `key`'s payloads by Zenoh and, with a `role`, when the key is a
    /// local one and this bus has a local path, by the local path too: each message once,
    /// whichever copy comes first ([`crate::local::Dedup`]). A local path that cannot be
    /// opened (a socket refused, a token the cell's access control denies) leaves Zenoh alone.
    async fn declare(
        &self,
        key: &str,
        role: Option<crate::local::Role>,
        deliver: impl Fn(&[u8]) + Send + Sync + 'static,
    ) -> Result<(ZenohSub, Option<crate::local::Inbox>), BusError> {
        use crate::local::{Dedup, Inbox, Via};
        let deliver = Arc::new(deliver);
        let mut local = None;
        if let (Some(host), Some(role)) = (self.local.as_deref(), role.filter(|_| crate::local::is_local(key))) {
            let (dedup, d, to) = (Arc::new(Dedup::new()), deliver.clone(), key.to_string());
            let first = dedup.clone();
            let inbox = move |b: &[u8]| {
                if first.admit(b, Via::Local) {
                    d(b);
                }
            };
            match Inbox::open(&self.session, &self.cell, key, host, role, dedup.clone(), inbox).await {
                Ok(i) => local = Some((i, dedup)),
                Err(e) => tracing::debug!(topic = %to, "no local path: {e}"),
            }
        }
        let dedup = local.as_ref().map(|(_, d)| d.clone());
        let repeats = crate::copies::Repeats::new();
        let callback: Arc<dyn Fn(Sample) + Send + Sync> = Arc::new(move |sample: Sample| {
            let bytes = sample.payload().to_bytes();
            if crate::copies::is_repeat(&sample, &bytes, &repeats) {
                return;
            }
            if dedup.as_ref().is_none_or(|d| d.admit(&bytes, Via::Zenoh)) {
                deliver(&bytes);
            }
        });
        let cb = callback.clone();
        let sub = self.session.declare_subscriber(key.to_string()).callback(move |s| cb(s)).await.map_err(zerr)?;
        let side = ZenohSub { slot: Arc::new(Mutex::new(Some(sub))), callback };
        if let Some((_, dedup)) = &local {
            // While a local publisher is connected its messages come by the local path only:
            // Zenoh's subscription goes (the router stops forwarding them here) and comes back
            // when the last local publisher goes. Weak references: the subscription's callback
            // holds the record that holds this hook.
            let (session, key) = (self.session.clone(), key.to_string());
            let (slot, callback) = (Arc::downgrade(&side.slot), Arc::downgrade(&side.callback));
            dedup.set_hook(move |local_up| {
                let (Some(slot), Some(callback)) = (slot.upgrade(), callback.upgrade()) else { return };
                let Ok(mut s) = slot.lock() else { return };
                if local_up {
                    drop(s.take());
                } else if s.is_none() {
                    match session.declare_subscriber(key.clone()).callback(move |x| callback(x)).wait() {
                        Ok(sub) => *s = Some(sub),
                        Err(e) => {
                            tracing::warn!(topic = %key, "the local path ended and Zenoh's subscription failed: {e}")
                        }
                    }
                }
            });
        }
        Ok((side, local.map(|(i, _)| i)))
    }

    /// Declare this service alive at `veer/<cell>/health/<service>` until the token drops.
    pub async fn liveliness(&self, service: protocol::Service) -> Result<LivelinessToken, BusError> {
        self.session.liveliness().declare_token(protocol::cell::health(&self.cell, service)).await.map_err(zerr)
    }

    /// Services alive now (names after `health/`).
    pub async fn alive(&self) -> Result<Vec<String>, BusError> {
        let prefix = format!("veer/{}/health/", self.cell);
        let replies = self
            .session
            .liveliness()
            .get(format!("{prefix}**"))
            .timeout(Duration::from_millis(500))
            .await
            .map_err(zerr)?;
        let mut out = Vec::new();
        while let Ok(r) = replies.recv_async().await {
            if let Ok(s) = r.result() {
                out.push(s.key_expr().as_str().trim_start_matches(&prefix).to_string());
            }
        }
        out.sort();
        Ok(out)
    }

    /// Call `handler(service, alive)` for every change of the cell's liveliness tokens —
    /// `alive` true when a service's token appears (the ones alive already included), false
    /// when it goes (the service closed, or its link's lease ran out) — until the returned
    /// watch drops. The handler runs on a Zenoh thread.
    pub async fn watch_alive<F>(&self, handler: F) -> Result<AliveWatch, BusError>
    where
        F: Fn(&str, bool) + Send + Sync + 'static,
    {
        let prefix = format!("veer/{}/health/", self.cell);
        let strip = prefix.clone();
        let sub = self
            .session
            .liveliness()
            .declare_subscriber(format!("{prefix}**"))
            .history(true)
            .callback(move |sample: Sample| {
                let service = sample.key_expr().as_str().trim_start_matches(&strip);
                handler(service, sample.kind() == zenoh::sample::SampleKind::Put);
            })
            .await
            .map_err(zerr)?;
        Ok(AliveWatch { _sub: sub })
    }

    /// Read the parameters of `service` (its queryable at `veer/<cell>/params/<service>`)
    /// as JSON, waiting up to `timeout`; blocks the calling thread.
    pub fn params_blocking(
        &self,
        service: protocol::Service,
        timeout: Duration,
    ) -> Result<serde_json::Value, BusError> {
        let key = protocol::cell::params(&self.cell, service);
        let replies = self.session.get(key.as_str()).timeout(timeout).wait().map_err(zerr)?;
        let reply =
            replies.recv().map_err(|_| BusError::NoAnswer { key: key.clone(), timeout_s: timeout.as_secs_f64() })?;
        params_answer(&key, reply)
    }

    /// Read the parameters of `service` (`change` `None`), or change them as `identity`
    /// (`change` `Some((identity, json_object))`, at
    /// `veer/<cell>/params/<service>/set/<identity>`): the parameters in force after it, as
    /// JSON, waiting up to `timeout` for the answer.
    pub async fn params(
        &self,
        service: protocol::Service,
        change: Option<(&str, &str)>,
        timeout: Duration,
    ) -> Result<serde_json::Value, BusError> {
        let key = match change {
            None => protocol::cell::params(&self.cell, service),
            Some((identity, _)) => protocol::cell::params_set(&self.cell, service, identity),
        };
        let get = self.session.get(key.as_str()).timeout(timeout);
        let replies = match change {
            None => get.await,
            Some((_, json)) => get.payload(json.to_string()).await,
        }
        .map_err(zerr)?;
        let reply = replies
            .recv_async()
            .await
            .map_err(|_| BusError::NoAnswer { key: key.clone(), timeout_s: timeout.as_secs_f64() })?;
        params_answer(&key, reply)
    }

    /// Close the session.
    pub async fn close(self) -> Result<(), BusError> {
        self.session.close().await.map_err(zerr)
    }
}

/// The parameters in a parameters query's answer, or its refusal.
fn params_answer(key: &str, reply: zenoh::query::Reply) -> Result<serde_json::Value, BusError> {
    let sample = reply.result().map_err(|e| BusError::Refused {
        key: key.to_string(),
        reason: e.payload().try_to_string().map(|s| s.to_string()).unwrap_or_default(),
    })?;
    serde_json::from_slice(&sample.payload().to_bytes())
        .map_err(|e| BusError::Zenoh(format!("{key} answered with something that is not JSON: {e}")))
}

/// A running liveliness watch ([`Bus::watch_alive`]); dropping it ends the watch.
pub struct AliveWatch {
    _sub: zenoh::pubsub::Subscriber<()>,
}

impl std::fmt::Debug for AliveWatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("AliveWatch")
    }
}
