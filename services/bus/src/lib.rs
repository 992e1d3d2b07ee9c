//! # bus — veer's Zenoh adapter
//!
//! The only crate that knows Zenoh: a session from a Zenoh JSON5 file or from flags
//! ([`BusArgs`]), typed publishers and latest-value subscribers over `protocol` topics
//! ([`Bus::publisher`], [`Bus::subscriber`]) that decode, validate and count bad messages
//! instead of passing them on ([`Drops`]), liveliness tokens at `veer/<cell>/health/<service>`,
//! and a parameters queryable at `veer/<cell>/params/<service>` ([`serve_params`]).

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use protocol::{Message, Topic};
use tokio::sync::Notify;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Peer-to-peer (default).
    Peer,
    /// Client of a router.
    Client,
    /// Router.
    Router,
}

impl Mode {
    fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// The bus flags every service takes.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct BusArgs {
    /// Zenoh JSON5 configuration file; the flags below override what it sets.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh mode: peer, client or router. Default: the file's, else peer.
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// Endpoint to connect to, e.g. tcp/192.168.1.10:7447 (repeatable). Commands that
    /// stream to a Rerun viewer (`veer view`, `veer up`) also take the viewer's URL here
    /// (`rerun+http://HOST:9876/proxy`), or `--connect` alone for a viewer on this machine.
    #[arg(long, value_name = "ENDPOINT", num_args = 0..=1, default_missing_value = VIEWER_URL)]
    pub connect: Vec<String>,
    /// Endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Cell name: every key is `veer/<cell>/…`.
    #[arg(long, default_value = "lab")]
    pub cell: String,
    /// Find peers by UDP multicast scouting (off by default: a lab network is not a
    /// laptop's loopback; give --connect/--listen instead).
    #[arg(long)]
    pub scouting: bool,
}

/// What a bare `--connect` stands for: the Rerun viewer on this machine.
pub const VIEWER_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// Bus errors.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The Zenoh configuration is invalid.
    #[error("zenoh configuration: {0}")]
    Config(String),
    /// Zenoh failed.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A cell name that cannot be a key expression chunk.
    #[error("cell name `{0}` must be a non-empty key chunk without `/`, `*`, `$`, `?`, `#`")]
    Cell(String),
}

fn zerr(e: impl std::fmt::Display) -> BusError {
    BusError::Zenoh(e.to_string())
}

impl BusArgs {
    /// Loopback peer defaults for in-process services: no scouting, no listeners.
    pub fn loopback(cell: &str) -> Self {
        Self { cell: cell.into(), ..Self::default() }
    }

    /// Remove and return the `--connect` values that are Rerun viewer URLs (`rerun…://`),
    /// leaving the Zenoh endpoints.
    pub fn take_viewer_urls(&mut self) -> Vec<String> {
        let (viewer, zenoh): (Vec<String>, Vec<String>) =
            std::mem::take(&mut self.connect).into_iter().partition(|c| is_viewer_url(c));
        self.connect = zenoh;
        viewer
    }

    /// The Zenoh configuration these flags describe.
    pub fn config(&self) -> Result<zenoh::Config, BusError> {
        if let Some(u) = self.connect.iter().find(|c| is_viewer_url(c)) {
            return Err(BusError::Config(format!(
                "--connect {u} is a Rerun viewer URL, and this command has no viewer; give a Zenoh endpoint \
                 such as tcp/127.0.0.1:7447"
            )));
        }
        let mut c = match &self.zenoh_config {
            Some(p) => zenoh::Config::from_file(p).map_err(|e| BusError::Config(format!("{}: {e}", p.display())))?,
            None => zenoh::Config::default(),
        };
        let set = |c: &mut zenoh::Config, key: &str, v: String| {
            c.insert_json5(key, &v).map_err(|e| BusError::Config(format!("{key} = {v}: {e}")))
        };
        if let Some(m) = self.mode {
            set(&mut c, "mode", format!("\"{}\"", m.as_str()))?;
        }
        if !self.connect.is_empty() {
            set(
                &mut c,
                "connect/endpoints",
                serde_json::to_string(&self.connect).map_err(|e| BusError::Config(e.to_string()))?,
            )?;
        }
        if !self.listen.is_empty() {
            set(
                &mut c,
                "listen/endpoints",
                serde_json::to_string(&self.listen).map_err(|e| BusError::Config(e.to_string()))?,
            )?;
        }
        if self.zenoh_config.is_none() || self.scouting {
            set(&mut c, "scouting/multicast/enabled", self.scouting.to_string())?;
        }
        Ok(c)
    }
}

fn is_viewer_url(s: &str) -> bool {
    s.starts_with("rerun")
}

/// An open session in a cell.
#[derive(Clone)]
pub struct Bus {
    session: Session,
    cell: String,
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
    let session = zenoh::open(args.config()?).await.map_err(zerr)?;
    Ok(Bus { session, cell })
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
    /// for veer's small, periodic messages.
    pub async fn publisher<M: Message>(&self, topic: &Topic<M>) -> Result<Pub<M>, BusError> {
        let publisher = self
            .session
            .declare_publisher(topic.key().to_string())
            .congestion_control(CongestionControl::Drop)
            .express(true)
            .await
            .map_err(zerr)?;
        Ok(Pub { publisher, _m: std::marker::PhantomData })
    }

    /// A latest-value subscriber: a slow reader only ever sees the newest message, and never
    /// holds the bus back. Every message is decoded and validated as it arrives, so bad
    /// messages are counted even when a newer one replaces them before anyone reads.
    pub async fn subscriber<M: Message + Send + 'static>(&self, topic: &Topic<M>) -> Result<Sub<M>, BusError> {
        self.subscribe(topic, 1).await
    }

    /// A FIFO subscriber keeping up to `capacity` messages (for streams where every message
    /// counts, e.g. lockstep commands or a recorder); the oldest go first when it is full.
    pub async fn queue_subscriber<M: Message + Send + 'static>(
        &self,
        topic: &Topic<M>,
        capacity: usize,
    ) -> Result<Sub<M>, BusError> {
        self.subscribe(topic, capacity.max(1)).await
    }

    async fn subscribe<M: Message + Send + 'static>(
        &self,
        topic: &Topic<M>,
        capacity: usize,
    ) -> Result<Sub<M>, BusError> {
        let shared = Arc::new(Shared {
            queue: Mutex::new(VecDeque::with_capacity(capacity)),
            capacity,
            drops: Mutex::new(Drops::new(topic.key())),
            notify: Notify::new(),
        });
        let inbox = shared.clone();
        let sub = self
            .session
            .declare_subscriber(topic.key().to_string())
            .callback(move |sample: Sample| {
                let bytes = sample.payload().to_bytes();
                match protocol::decode::<M>(&bytes) {
                    Ok(m) => {
                        if let Ok(mut q) = inbox.queue.lock() {
                            if q.len() >= inbox.capacity {
                                q.pop_front();
                            }
                            q.push_back(m);
                        }
                        inbox.notify.notify_one();
                    }
                    Err(e) => {
                        if let Ok(mut d) = inbox.drops.lock() {
                            d.record(&e.to_string());
                        }
                    }
                }
            })
            .await
            .map_err(zerr)?;
        Ok(Sub { _sub: sub, shared })
    }

    /// Hand every valid message to `handler` on the session's receiving thread, together with
    /// the topic's drop counts so far. No queue and no task wake-up between the network and the
    /// handler: the lowest-latency path, for real-time control loops. The handler runs on a
    /// Zenoh thread, so it must not block (publishing with [`Pub::put_blocking`] does not
    /// block: control-path publishers drop on congestion). Bad messages are dropped and
    /// counted as for [`Bus::subscriber`].
    pub async fn on_message<M, F>(&self, topic: &Topic<M>, handler: F) -> Result<Handler, BusError>
    where
        M: Message + Send + 'static,
        F: FnMut(M, &Drops) + Send + 'static,
    {
        let drops = Arc::new(Mutex::new(Drops::new(topic.key())));
        let counts = drops.clone();
        let handler = Mutex::new(handler);
        let sub = self
            .session
            .declare_subscriber(topic.key().to_string())
            .callback(move |sample: Sample| {
                let bytes = sample.payload().to_bytes();
                let decoded = protocol::decode::<M>(&bytes);
                let Ok(mut d) = counts.lock() else { return };
                match decoded {
                    Ok(m) => {
                        if let Ok(mut h) = handler.lock() {
                            (*h)(m, &d);
                        }
                    }
                    Err(e) => d.record(&e.to_string()),
                }
            })
            .await
            .map_err(zerr)?;
        Ok(Handler { _sub: sub, drops })
    }

    /// Declare this service alive at `veer/<cell>/health/<service>` until the token drops.
    pub async fn liveliness(&self, service: &str) -> Result<LivelinessToken, BusError> {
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

    /// Close the session.
    pub async fn close(self) -> Result<(), BusError> {
        self.session.close().await.map_err(zerr)
    }
}

/// A typed publisher.
pub struct Pub<M> {
    publisher: Publisher<'static>,
    _m: std::marker::PhantomData<fn(M)>,
}

impl<M: Message> Pub<M> {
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

struct Shared<M> {
    queue: Mutex<VecDeque<M>>,
    capacity: usize,
    drops: Mutex<Drops>,
    notify: Notify,
}

/// A typed subscriber that drops and counts messages that fail to decode or validate.
pub struct Sub<M> {
    _sub: Subscriber<()>,
    shared: Arc<Shared<M>>,
}

impl<M: Message> Sub<M> {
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
    fn new(topic: &str) -> Self {
        Self { topic: topic.into(), count: 0, last_reason: String::new(), last_log: None, unlogged: 0 }
    }

    fn record(&mut self, reason: &str) {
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

/// Serve `params` at `veer/<cell>/params/<service>`: a query without payload returns the
/// parameters as JSON; a query with a JSON object payload merges it in, checks the result
/// with `validate`, and applies it (replying with the new parameters, or an error naming the
/// problem and leaving the parameters unchanged). Every change is logged; `on_change` is
/// called with the new value.
pub async fn serve_params<P>(
    bus: &Bus,
    service: &str,
    params: Arc<Mutex<P>>,
    validate: impl Fn(&P) -> Result<(), String> + Send + 'static,
) -> Result<tokio::task::JoinHandle<()>, BusError>
where
    P: serde::Serialize + serde::de::DeserializeOwned + Send + 'static,
{
    let key = protocol::cell::params(&bus.cell, service);
    let queryable = bus.session.declare_queryable(key.clone()).await.map_err(zerr)?;
    let service = service.to_string();
    Ok(tokio::spawn(async move {
        while let Ok(query) = queryable.recv_async().await {
            let reply =
                handle_params_query(&params, query.payload().map(|p| p.to_bytes().to_vec()), &validate, &service);
            let result = match reply {
                Ok(text) => query.reply(query.key_expr().clone(), text).await,
                Err(text) => query.reply_err(text).await,
            };
            if let Err(e) = result {
                tracing::warn!(%service, "cannot answer a parameters query: {e}");
            }
        }
    }))
}

fn handle_params_query<P>(
    params: &Mutex<P>,
    payload: Option<Vec<u8>>,
    validate: &impl Fn(&P) -> Result<(), String>,
    service: &str,
) -> Result<String, String>
where
    P: serde::Serialize + serde::de::DeserializeOwned,
{
    let mut guard = params.lock().map_err(|_| "parameters lock poisoned".to_string())?;
    let mut current = serde_json::to_value(&*guard).map_err(|e| e.to_string())?;
    if let Some(bytes) = payload.filter(|b| !b.is_empty()) {
        let patch: serde_json::Value =
            serde_json::from_slice(&bytes).map_err(|e| format!("parameters must be a JSON object: {e}"))?;
        let Some(obj) = patch.as_object() else { return Err("parameters must be a JSON object".into()) };
        let Some(cur) = current.as_object_mut() else { return Err("parameters are not an object".into()) };
        for (k, v) in obj {
            if !cur.contains_key(k) {
                return Err(format!("unknown parameter `{k}`"));
            }
            cur.insert(k.clone(), v.clone());
        }
        let new: P = serde_json::from_value(current.clone()).map_err(|e| format!("invalid parameters: {e}"))?;
        validate(&new)?;
        tracing::info!(%service, change = %patch, "parameters changed");
        *guard = new;
    }
    serde_json::to_string(&current).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Serialize, serde::Deserialize, Debug, PartialEq)]
    struct P {
        d_m: f64,
        method: String,
    }

    #[test]
    fn viewer_urls_are_split_from_zenoh_endpoints() {
        let mut a = BusArgs {
            connect: vec!["tcp/10.0.0.2:7447".into(), VIEWER_URL.into(), "rerun+http://h:1/proxy".into()],
            ..BusArgs::default()
        };
        let e = a.config().err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("is a Rerun viewer URL"), "{e}");
        assert_eq!(a.take_viewer_urls(), vec![VIEWER_URL.to_string(), "rerun+http://h:1/proxy".to_string()]);
        assert_eq!(a.connect, vec!["tcp/10.0.0.2:7447".to_string()]);
        assert!(a.config().is_ok());
    }

    #[test]
    fn params_queries_merge_validate_and_reject() {
        let m = Mutex::new(P { d_m: 0.2, method: "ex".into() });
        let ok = |p: &P| if p.d_m > 0.0 { Ok(()) } else { Err(format!("d_m = {} must be > 0", p.d_m)) };
        let got = handle_params_query(&m, None, &ok, "t").unwrap();
        assert!(got.contains("0.2"));
        handle_params_query(&m, Some(br#"{"d_m": 0.3}"#.to_vec()), &ok, "t").unwrap();
        assert_eq!(m.lock().unwrap().d_m, 0.3);
        assert!(
            handle_params_query(&m, Some(br#"{"d_m": -1}"#.to_vec()), &ok, "t").unwrap_err().contains("must be > 0")
        );
        assert!(
            handle_params_query(&m, Some(br#"{"dm": 1}"#.to_vec()), &ok, "t")
                .unwrap_err()
                .contains("unknown parameter `dm`")
        );
        assert!(handle_params_query(&m, Some(b"nope".to_vec()), &ok, "t").is_err());
        assert_eq!(m.lock().unwrap().d_m, 0.3, "rejected changes leave the parameters alone");
    }
}
