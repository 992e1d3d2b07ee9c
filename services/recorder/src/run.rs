//! `veer record` and `veer replay` on the bus. The recorder has its own session and a
//! bounded queue (it never holds the control loop back; what it cannot keep up with is
//! dropped and counted); the replay checks the whole file before it publishes anything.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use bus::{Bus, BusArgs, RawPub, ServiceArgs, Stop, stopped, wait_stop};
use clap::Args;
use protocol::any::{check_named, type_of_key};
use protocol::arm;

use crate::file::{McapRecorder, Recorded, read};
use crate::replay::{Lockstep, Timed};

/// Messages the recorder may hold waiting for the disk (about 4 s of a dual-arm cell at
/// 1 kHz).
pub const RECORD_QUEUE: usize = 65_536;

/// `veer record`.
#[derive(Debug, Clone, Args)]
pub struct RecordArgs {
    /// Key expressions to record, after `veer/<cell>/` (e.g. `perception/**`,
    /// `arm/*/target`); default every topic of the cell (`**`).
    pub keys: Vec<String>,
    /// The MCAP file to write.
    #[arg(short = 'o', long = "out", value_name = "FILE.mcap")]
    pub out: PathBuf,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// The bus flags.
    #[command(flatten)]
    pub bus: BusArgs,
}

/// `veer replay`.
#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    /// The MCAP file (written by `veer record`).
    pub file: PathBuf,
    /// Replay speed (recorded timing): 2 is twice as fast.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Start again at the end (recorded timing).
    #[arg(long = "loop")]
    pub looping: bool,
    /// Replay only the keys containing one of these (e.g. `perception/`, `arm/left/target`).
    #[arg(long, value_delimiter = ',')]
    pub topics: Vec<String>,
    /// The scenario (its first arm's state is the lockstep clock), lockstep, bus flags.
    #[command(flatten)]
    pub common: ServiceArgs,
}

/// Record until `stop` (or the duration).
pub async fn record(args: RecordArgs, bus: Bus, stop: Stop) -> anyhow::Result<()> {
    let cell = bus.cell().to_string();
    let keys: Vec<String> = if args.keys.is_empty() { vec!["**".into()] } else { args.keys.clone() };
    let exprs: Vec<String> = keys.iter().map(|k| format!("veer/{cell}/{k}")).collect();
    let mut file = McapRecorder::create(&args.out)?;
    let sub = bus.raw_subscriber(&exprs, RECORD_QUEUE).await?;
    let _token = bus.liveliness("record").await?;
    tracing::info!(keys = ?exprs, out = %args.out.display(), "recording");
    let until = args.duration_s.map(|d| Instant::now() + Duration::from_secs_f64(d.max(0.0)));
    let out = args.out.clone();
    let (written, skipped, file) = tokio::task::spawn_blocking(move || -> anyhow::Result<(u64, u64, McapRecorder)> {
        let (mut written, mut skipped) = (0u64, 0u64);
        while !stopped(&stop) && until.is_none_or(|u| Instant::now() < u) {
            let Some(s) = sub.recv_timeout(Duration::from_millis(50)) else { continue };
            // Only veer's messages, valid, are recorded: liveliness, queries and foreign keys
            // are skipped.
            let Some(type_name) = type_of_key(&s.key) else {
                skipped += 1;
                continue;
            };
            match check_named(type_name, &s.bytes) {
                Ok(stamp) => {
                    file.write(&s.key, type_name, s.received_ns, stamp, &s.bytes)?;
                    written += 1;
                }
                Err(e) => {
                    skipped += 1;
                    tracing::debug!(key = %s.key, "not recorded: {e}");
                }
            }
        }
        tracing::info!(dropped = sub.dropped(), "recorder queue");
        Ok((written, skipped, file))
    })
    .await
    .context("recorder thread")??;
    file.finish()?;
    tracing::info!(written, skipped, out = %out.display(), "recording closed");
    Ok(())
}

/// Read and check the recording of `args` whole, before any session opens: what replay
/// would publish (the `--topics` kept).
pub fn load(args: &ReplayArgs) -> anyhow::Result<Vec<Recorded>> {
    if !(args.speed.is_finite() && args.speed > 0.0) {
        return Err(anyhow!("--speed {} must be a positive number", args.speed));
    }
    let mut msgs = read(&args.file)?;
    if !args.topics.is_empty() {
        msgs.retain(|m| args.topics.iter().any(|t| m.key.contains(t.as_str())));
    }
    if msgs.is_empty() {
        return Err(anyhow!("{}: no message to replay (topics {:?})", args.file.display(), args.topics));
    }
    Ok(msgs)
}

/// Replay the checked messages `msgs` ([`load`]) until their end (or `stop`).
pub async fn replay(args: ReplayArgs, mut msgs: Vec<Recorded>, bus: Bus, stop: Stop) -> anyhow::Result<()> {
    // Keys are replayed into this session's cell.
    let cell = bus.cell().to_string();
    for m in &mut msgs {
        m.key = recell(&m.key, &cell);
    }
    let mut pubs: HashMap<String, RawPub> = HashMap::new();
    for m in &msgs {
        if !pubs.contains_key(&m.key) {
            pubs.insert(m.key.clone(), bus.raw_publisher(&m.key).await?);
        }
    }
    tracing::info!(file = %args.file.display(), messages = msgs.len(), keys = pubs.len(), lockstep = args.common.lockstep, "replaying");
    let publish = |m: &Recorded| {
        if let Some(p) = pubs.get(&m.key)
            && let Err(e) = p.put_blocking(&m.bytes)
        {
            tracing::warn!(key = %m.key, "cannot publish: {e}");
        }
    };
    if args.common.lockstep {
        let s = scenario::catalog::load(&args.common.scenario)?;
        let first = scenario::build(&s)?.arm_names().into_iter().next().ok_or_else(|| anyhow!("no arm"))?;
        let mut states = bus.queue_subscriber(&arm::STATE.topic(&cell, &first), 256).await?;
        let _token = bus.liveliness("replay").await?;
        let mut schedule = Lockstep::new(&msgs);
        loop {
            let state = tokio::select! {
                s = states.next() => match s { Some(s) => s, None => break },
                _ = wait_stop(stop.clone()) => break,
            };
            for &i in schedule.answer(state.stamp_ns, &msgs) {
                publish(&msgs[i]);
            }
        }
    } else {
        let _token = bus.liveliness("replay").await?;
        let mut schedule = Timed::new(&msgs, args.speed, args.looping);
        let t0 = Instant::now();
        while let Some((at_ns, i)) = schedule.next_due() {
            let due = t0 + Duration::from_nanos(at_ns);
            tokio::select! {
                _ = tokio::time::sleep_until(due.into()) => {}
                _ = wait_stop(stop.clone()) => break,
            }
            publish(&msgs[i]);
        }
        tracing::info!("replay done");
    }
    Ok(())
}

/// `veer/<any>/<rest>` as `veer/<cell>/<rest>`.
fn recell(key: &str, cell: &str) -> String {
    let mut parts = key.splitn(3, '/');
    match (parts.next(), parts.next(), parts.next()) {
        (Some("veer"), Some(_), Some(rest)) => format!("veer/{cell}/{rest}"),
        _ => key.to_string(),
    }
}
