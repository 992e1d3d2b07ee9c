//! `veer record` and `veer replay` on the bus, and `veer recover`. The recorder has its own
//! session and a bounded queue (it never holds the control loop back; what it cannot keep up
//! with is dropped and counted) and closes a chunk at least every second, also when no
//! message comes; the replay checks the whole file before it publishes anything.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use bus::{Bus, BusArgs, RawPub, ServiceArgs, Stop, stopped, wait_stop};
use clap::Args;
use protocol::any::{check_named, type_of_key};
use protocol::arm;

use recording::{End, McapRecorder, Recorded, Strictness};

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
    /// Stop after this many seconds (default: until Ctrl-C, SIGTERM or SIGHUP, which close
    /// the file as well).
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Close a chunk once it holds this many seconds of messages (and at most 1 MiB): a
    /// recorder killed (SIGKILL, a power cut) loses at most the open chunk.
    #[arg(long, default_value_t = 1.0, value_name = "S")]
    pub chunk_s: f64,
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
    /// Refuse a recording cut short (a recorder killed before it closed the file). Without
    /// it the complete chunks of such a file are replayed, with a warning saying how much.
    #[arg(long)]
    pub strict: bool,
    /// The scenario (its first arm's state is the lockstep clock), lockstep, bus flags.
    #[command(flatten)]
    pub common: ServiceArgs,
}

/// Record until `stop` (or the duration).
pub async fn record(args: RecordArgs, bus: Bus, stop: Stop) -> anyhow::Result<()> {
    let cell = bus.cell().to_string();
    let keys: Vec<String> = if args.keys.is_empty() { vec!["**".into()] } else { args.keys.clone() };
    let exprs: Vec<String> = keys.iter().map(|k| format!("veer/{cell}/{k}")).collect();
    if !(args.chunk_s.is_finite() && args.chunk_s > 0.0) {
        return Err(anyhow!("--chunk-s {} must be a positive number of seconds", args.chunk_s));
    }
    let options = recording::WriteOptions { chunk_period_s: args.chunk_s, ..Default::default() };
    let mut file = McapRecorder::create_with(&args.out, options)?;
    let sub = bus.raw_subscriber(&exprs, RECORD_QUEUE).await?;
    let _token = bus.liveliness(protocol::Service::Record).await?;
    tracing::info!(keys = ?exprs, out = %args.out.display(), chunk_s = args.chunk_s, "recording");
    let until = args.duration_s.map(|d| Instant::now() + Duration::from_secs_f64(d.max(0.0)));
    let out = args.out.clone();
    let (written, skipped, file) = tokio::task::spawn_blocking(move || -> anyhow::Result<(u64, u64, McapRecorder)> {
        let (mut written, mut skipped) = (0u64, 0u64);
        while !stopped(&stop) && until.is_none_or(|u| Instant::now() < u) {
            let Some(s) = sub.recv_timeout(Duration::from_millis(50)) else {
                // A quiet cell: its last messages are not left in an open chunk.
                file.tick(now_ns())?;
                continue;
            };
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

/// Wall-clock time, ns since the Unix epoch (the log times' clock).
fn now_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

/// A recording read and checked ([`load`]): what replay publishes, and the warning for a
/// file cut short (logged when the replay starts).
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The messages to replay (the `--topics` kept).
    pub messages: Vec<Recorded>,
    /// Why and how much, for a file without its end.
    pub cut_short: Option<String>,
}

/// Read and check the recording of `args` whole, before any session opens: what replay
/// would publish (the `--topics` kept). A file cut short gives its complete chunks, with a
/// warning (an error with `--strict`).
pub fn load(args: &ReplayArgs) -> anyhow::Result<Loaded> {
    if !(args.speed.is_finite() && args.speed > 0.0) {
        return Err(anyhow!("--speed {} must be a positive number", args.speed));
    }
    let strictness = if args.strict { Strictness::Strict } else { Strictness::Recover };
    let rec = recording::read(&args.file, strictness)?;
    let cut_short = match &rec.end {
        End::CutShort { reason } => Some(format!(
            "{}: the recording is cut short ({reason}): replaying the {} messages of its complete chunks ({:.2} s); `veer recover` writes a complete file",
            args.file.display(),
            rec.messages.len(),
            rec.span_s()
        )),
        End::Complete => None,
    };
    let mut messages = rec.messages;
    if !args.topics.is_empty() {
        messages.retain(|m| args.topics.iter().any(|t| m.key.contains(t.as_str())));
    }
    if messages.is_empty() {
        return Err(anyhow!("{}: no message to replay (topics {:?})", args.file.display(), args.topics));
    }
    Ok(Loaded { messages, cut_short })
}

/// `veer recover`.
#[derive(Debug, Clone, Args)]
pub struct RecoverArgs {
    /// The recording cut short (or any veer recording).
    #[arg(value_name = "IN.mcap")]
    pub input: PathBuf,
    /// The complete recording to write (not the input).
    #[arg(short = 'o', long = "out", value_name = "OUT.mcap")]
    pub out: PathBuf,
}

/// What [`recover`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovered {
    /// Messages written.
    pub messages: usize,
    /// Their span (s of log time).
    pub span_s: f64,
    /// Whether the input was complete already.
    pub was_complete: bool,
}

/// Write the messages of the complete chunks of `args.input` into a complete recording at
/// `args.out` (every message checked as replay checks it; times kept).
pub fn recover(args: &RecoverArgs) -> anyhow::Result<Recovered> {
    let same = args.input == args.out
        || matches!((args.input.canonicalize(), args.out.canonicalize()), (Ok(a), Ok(b)) if a == b);
    if same {
        return Err(anyhow!("--out {} is the input: give another file", args.out.display()));
    }
    let rec = recording::read(&args.input, Strictness::Recover)?;
    let mut file = McapRecorder::create_with(&args.out, recording::WriteOptions { sync: false, ..Default::default() })?;
    for m in &rec.messages {
        file.write(&m.key, m.type_name, m.log_time_ns, m.stamp_ns, &m.bytes)?;
    }
    file.finish()?;
    Ok(Recovered { messages: rec.messages.len(), span_s: rec.span_s(), was_complete: rec.end.is_complete() })
}

/// Replay the checked messages ([`load`]) until their end (or `stop`).
pub async fn replay(args: ReplayArgs, loaded: Loaded, bus: Bus, stop: Stop) -> anyhow::Result<()> {
    if let Some(warning) = &loaded.cut_short {
        tracing::warn!("{warning}");
    }
    let mut msgs = loaded.messages;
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
        let _token = bus.liveliness(protocol::Service::Replay).await?;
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
        let _token = bus.liveliness(protocol::Service::Replay).await?;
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
