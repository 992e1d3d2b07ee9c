//! The bus flags every service takes ([`BusArgs`]) and the Zenoh configuration they make.

use std::path::PathBuf;

use crate::BusError;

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

/// The cell a service joins unless told (`--cell`): every key is `veer/lab/…`.
pub const DEFAULT_CELL: &str = "lab";

/// The scenario a service runs unless told (`--scenario`): the dual-arm imitation of the
/// paper's section 6.2, the cell with the most to see.
pub const DEFAULT_SCENARIO: &str = "dual-lwr-imitation";

/// The bus flags every service takes; [`BusArgs::default`] is what no flag gives.
#[derive(Debug, Clone, clap::Args)]
pub struct BusArgs {
    /// Zenoh JSON5 configuration file; the flags below override what it sets.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh mode: peer, client or router. Default: the file's, else peer.
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// Zenoh endpoint to connect to, e.g. tcp/192.168.1.10:7447 (repeatable). (A Rerun
    /// viewer is given with `--viewer`, not here.)
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Cell name: every key is `veer/<cell>/…`.
    #[arg(long, default_value = DEFAULT_CELL)]
    pub cell: String,
    /// Find peers by UDP multicast scouting (off by default: a lab network is not a
    /// laptop's loopback; give --connect/--listen instead).
    #[arg(long)]
    pub scouting: bool,
    /// Set one Zenoh configuration key, after the file and the flags above, as zenohd's
    /// `--cfg` does: `KEY:VALUE`, VALUE in JSON5, e.g.
    /// `transport/unicast/lowlatency:true` (repeatable).
    #[arg(long = "zenoh-cfg", value_name = "KEY:VALUE")]
    pub zenoh_cfg: Vec<String>,
    /// The local path: the control loop's states and commands also over Unix sockets
    /// between services of this host (one boot, network namespace and user;
    /// ARCHITECTURE.md, "The local path"). `auto`: on, unless a --zenoh-config file or
    /// --zenoh-cfg keys are given (a secured cell's router then sees every message).
    #[arg(long, value_enum, default_value_t = LocalPath::Auto)]
    pub local_path: LocalPath,
    /// Send each state, command and target this many times over Zenoh (1–4), for a lossy
    /// link: every copy goes best effort (on a link with datagrams, e.g.
    /// `udp/HOST:7447?rel=1;mixed_rel=1`, each in its own), receivers take the first and
    /// drop the rest. 2 on every publisher of a cell whose links lose packets
    /// (docs/deployment.md, "A lossy link"); 1 elsewhere.
    #[arg(long, default_value_t = 1, value_name = "N", value_parser = clap::value_parser!(u8).range(1..=i64::from(MAX_CONTROL_COPIES)))]
    pub control_copies: u8,
}

/// The most copies `--control-copies` sends.
pub const MAX_CONTROL_COPIES: u8 = 4;

/// Whether a session uses the local path (`--local-path`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum LocalPath {
    /// On, unless a Zenoh configuration file or `--zenoh-cfg` keys are given.
    #[default]
    Auto,
    /// On.
    On,
    /// Off: Zenoh only.
    Off,
}

impl LocalPath {
    /// The flag's value, as `--local-path` takes it.
    pub fn as_str(self) -> &'static str {
        match self {
            LocalPath::Auto => "auto",
            LocalPath::On => "on",
            LocalPath::Off => "off",
        }
    }
}

impl Default for BusArgs {
    /// No configuration file, Zenoh's mode, no endpoints, [`DEFAULT_CELL`], no scouting.
    fn default() -> Self {
        Self {
            zenoh_config: None,
            mode: None,
            connect: Vec::new(),
            listen: Vec::new(),
            cell: DEFAULT_CELL.to_string(),
            scouting: false,
            zenoh_cfg: Vec::new(),
            local_path: LocalPath::Auto,
            control_copies: 1,
        }
    }
}

impl BusArgs {
    /// Loopback peer defaults for in-process services: no scouting, no listeners.
    pub fn loopback(cell: &str) -> Self {
        Self { cell: cell.into(), ..Self::default() }
    }

    /// Whether these flags give the session the local path.
    pub fn uses_local_path(&self) -> bool {
        match self.local_path {
            LocalPath::Auto => self.zenoh_config.is_none() && self.zenoh_cfg.is_empty(),
            LocalPath::On => true,
            LocalPath::Off => false,
        }
    }

    /// The Zenoh configuration these flags describe.
    pub fn config(&self) -> Result<zenoh::Config, BusError> {
        if let Some(u) = self.connect.iter().chain(&self.listen).find(|c| is_viewer_url(c)) {
            return Err(BusError::Config(format!(
                "{u} is a Rerun viewer URL, not a Zenoh endpoint: give it with --viewer; --connect and --listen \
                 take Zenoh endpoints such as tcp/127.0.0.1:7447"
            )));
        }
        if let Some(u) = self.connect.iter().chain(&self.listen).find(|c| is_bare_udp(c)) {
            return Err(BusError::Config(format!(
                "{u} is Zenoh's unreliable UDP link: everything on it (declarations, parameters, obstacles) could \
                 be lost. For a link that carries the control loop in datagrams and the rest reliably give \
                 udp/HOST:PORT?rel=1;mixed_rel=1 (a router listens on udp/0.0.0.0:PORT?rel=1;mixed_rel=auto); \
                 rel=0 if you mean the unreliable one"
            )));
        }
        if !(1..=MAX_CONTROL_COPIES).contains(&self.control_copies) {
            return Err(BusError::Config(format!(
                "--control-copies {} is not 1 to {MAX_CONTROL_COPIES}",
                self.control_copies
            )));
        }
        let mut c = match &self.zenoh_config {
            Some(p) => {
                let text = std::fs::read_to_string(p)
                    .map_err(|e| BusError::Config(format!("{}: cannot read it: {e}", p.display())))?;
                zenoh_config_from_json5(&text, &p.display().to_string())?
            }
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
        if self.zenoh_config.is_none() {
            // A client started before its router waits for it (Zenoh's default gives up at
            // once), and every session retries a lost link every 200 ms at first and at most
            // every second, so a restarted router is found again within a second.
            set(&mut c, "connect/timeout_ms", "{ router: -1, peer: -1, client: -1 }".into())?;
            set(&mut c, "connect/retry", RETRY.into())?;
            set(&mut c, "listen/retry", RETRY.into())?;
            // A silent link (cut cable, dead host) is declared lost after 1.5 s instead of
            // Zenoh's 10 s, so liveliness shows a lost service within 2 s; keep-alives go
            // every lease/4 (375 ms) on an idle link.
            set(&mut c, "transport/link/tx/lease", LEASE_MS.to_string())?;
            set(&mut c, "transport/link/tx/keep_alive", "4".into())?;
        }
        for kv in &self.zenoh_cfg {
            let Some((key, value)) = kv.split_once(':').filter(|(k, v)| !k.trim().is_empty() && !v.trim().is_empty())
            else {
                return Err(BusError::Config(format!(
                    "--zenoh-cfg {kv:?} is not KEY:VALUE (e.g. transport/unicast/lowlatency:true)"
                )));
            };
            set(&mut c, key.trim(), value.trim().to_string())?;
        }
        Ok(c)
    }
}

/// A Zenoh configuration from its JSON5 text (`name` names it in errors): Zenoh's own
/// parser, passed through; the file comes from outside and anything may be in it.
pub fn zenoh_config_from_json5(text: &str, name: &str) -> Result<zenoh::Config, BusError> {
    zenoh::Config::from_json5(text).map_err(|e| BusError::Config(format!("{name}: {e}")))
}

/// The Zenoh link lease (ms) a session announces without a configuration file: a link
/// silent this long is closed (its liveliness tokens with it).
pub const LEASE_MS: u64 = 1500;

/// Connect and listen retries (ms): from 200, doubling, at most 1000.
const RETRY: &str = "{ period_init_ms: 200, period_max_ms: 1000, period_increase_factor: 2 }";

fn is_viewer_url(s: &str) -> bool {
    s.starts_with("rerun")
}

/// A `udp/` endpoint that does not say its reliability (`rel=`): Zenoh's unreliable link.
fn is_bare_udp(endpoint: &str) -> bool {
    let Some(rest) = endpoint.strip_prefix("udp/") else { return false };
    let metadata = rest.split_once('?').map_or("", |(_, m)| m.split('#').next().unwrap_or(""));
    !metadata.split(';').any(|kv| kv.starts_with("rel="))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rerun_url_is_not_a_zenoh_endpoint() {
        let a = BusArgs { connect: vec!["rerun+http://127.0.0.1:9876/proxy".into()], ..BusArgs::default() };
        let e = a.config().err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("is a Rerun viewer URL") && e.contains("--viewer"), "{e}");
        let a = BusArgs { connect: vec!["tcp/10.0.0.2:7447".into()], ..BusArgs::default() };
        assert!(a.config().is_ok());
    }

    #[test]
    fn a_udp_endpoint_says_its_reliability_and_copies_are_bounded() {
        for (ep, ok) in [
            ("udp/10.0.0.2:7447", false),
            ("udp/10.0.0.2:7447#iface=eth0", false),
            ("udp/10.0.0.2:7447?mixed_rel=1", false),
            ("udp/10.0.0.2:7447?rel=1;mixed_rel=1", true),
            ("udp/10.0.0.2:7447?mixed_rel=auto;rel=1", true),
            ("udp/10.0.0.2:7447?rel=0", true),
            ("tcp/10.0.0.2:7447", true),
        ] {
            let r = BusArgs { connect: vec![ep.into()], ..BusArgs::default() }.config();
            assert_eq!(r.is_ok(), ok, "{ep}: {:?}", r.err().map(|e| e.to_string()));
            if !ok {
                let e = r.err().map(|e| e.to_string()).unwrap_or_default();
                assert!(e.contains(ep) && e.contains("rel=1;mixed_rel=1"), "{e}");
            }
        }
        for (n, ok) in [(0, false), (1, true), (4, true), (5, false)] {
            let r = BusArgs { control_copies: n, ..BusArgs::default() }.config();
            assert_eq!(r.is_ok(), ok, "{n} copies");
        }
    }

    #[test]
    fn zenoh_cfg_sets_a_key_last_and_a_bad_one_is_named() {
        let a = BusArgs {
            connect: vec!["tcp/10.0.0.2:7447".into()],
            zenoh_cfg: vec!["transport/link/tx/lease: 3000".into(), "connect/endpoints:[\"tcp/10.0.0.3:7447\"]".into()],
            ..BusArgs::default()
        };
        let c = a.config().unwrap();
        assert_eq!(c.get_json("transport/link/tx/lease").unwrap(), "3000");
        assert_eq!(c.get_json("connect/endpoints").unwrap(), r#"["tcp/10.0.0.3:7447"]"#);
        for bad in
            ["lowlatency", ":true", "transport/unicast/lowlatency:", "no/such/key:1", "transport/link/tx/lease:\"x\""]
        {
            let e = BusArgs { zenoh_cfg: vec![bad.into()], ..BusArgs::default() }.config().err().map(|e| e.to_string());
            assert!(e.as_deref().is_some_and(|e| e.contains(bad.split(':').next().unwrap_or(bad))), "{bad}: {e:?}");
        }
    }

    #[test]
    fn without_a_file_the_lease_is_short_and_a_file_keeps_its_own() {
        let c = BusArgs::default().config().unwrap();
        assert_eq!(c.get_json("transport/link/tx/lease").unwrap(), LEASE_MS.to_string());
        let dir = std::env::temp_dir().join(format!("veer-bus-lease-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("z.json5");
        std::fs::write(&file, "{ transport: { link: { tx: { lease: 4000 } } } }").unwrap();
        let c = BusArgs { zenoh_config: Some(file), ..BusArgs::default() }.config().unwrap();
        assert_eq!(c.get_json("transport/link/tx/lease").unwrap(), "4000");
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// The flags of every service that a scenario drives (`veer sim`, `veer control`,
/// `veer perceive`, `veer view`).
#[derive(Debug, Clone, clap::Args)]
pub struct ServiceArgs {
    /// Scenario (built-in name or .toml file) that defines the cell, the obstacles, the
    /// tasks and the controller parameters.
    #[arg(long, default_value = DEFAULT_SCENARIO)]
    pub scenario: String,
    /// Lockstep: the simulator waits for the command answering each state (deterministic).
    #[arg(long)]
    pub lockstep: bool,
    /// The bus flags.
    #[command(flatten)]
    pub bus: BusArgs,
}

impl ServiceArgs {
    /// Scenario `scenario` on the default bus, in real time.
    pub fn of(scenario: &str) -> Self {
        Self { scenario: scenario.to_string(), lockstep: false, bus: BusArgs::default() }
    }
}
