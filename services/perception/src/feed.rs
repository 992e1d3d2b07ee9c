//! Live person feeds: `--source bvh` swaps the scenario's capture, `--source skeleton-json`
//! reads an external tracker's lines (`human::json`) from UDP datagrams or standard input,
//! `--source camera` from the camera sidecar's standard output (a child process), each on a
//! thread of its own. Every line is parsed and checked; a bad one is counted and reported
//! (at most once a second), never fatal: a tracker that sends garbage or stops only makes the
//! person stale, and the imitating arms' task stops after `max_age_s`.

use std::io::{BufRead, Read};
use std::net::{SocketAddr, UdpSocket};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use bus::{Stop, Throttled, stopped};
use human::Placement;
use human::json::{MAX_LINE_BYTES, parse_line};
use protocol::Skeleton;

use crate::out::{PerceiveOut, lock};
use protocol::ns_of_s;

/// Where lines come from.
#[derive(Debug, Clone)]
pub(crate) enum Lines {
    /// UDP datagrams, one or more lines each.
    Udp(SocketAddr),
    /// Standard input.
    Stdin,
    /// The camera sidecar: this Python, reading this source.
    Camera {
        /// Python with MediaPipe.
        python: std::path::PathBuf,
        /// Webcam, video, image or folder.
        source: String,
    },
}

/// The camera sidecar, compiled in (written to a temporary file when it runs).
const SIDECAR: &str = include_str!("../../../tools/camera/pose_sidecar.py");

/// What feeds the person besides the scenario.
pub(crate) enum PersonFeed {
    /// Nothing (the scenario's or `--bvh`'s capture is played at the states' times).
    None,
    /// A tracker's lines, placed in the cell by the scenario's `[human] placement`.
    Lines(Lines, Placement),
}

/// Read `lines` on a thread until `stop`; each good line becomes a skeleton of the person
/// at the cell's current time.
pub(crate) fn spawn(
    lines: Lines,
    placement: Placement,
    out: Arc<Mutex<PerceiveOut>>,
    stop: Stop,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let mut reader = LineReader { out, placement, bad: 0, failed: Throttled::new() };
        let result = match &lines {
            Lines::Udp(addr) => reader.udp(*addr, &stop),
            Lines::Stdin => {
                let stdin = std::io::stdin();
                reader.lines(stdin.lock(), "standard input", &stop)
            }
            Lines::Camera { python, source } => reader.camera(python, source, &stop),
        };
        if let Err(e) = result {
            tracing::error!("skeleton-json feed {lines:?}: {e}");
        }
    })
}

struct LineReader {
    out: Arc<Mutex<PerceiveOut>>,
    placement: Placement,
    bad: u64,
    failed: Throttled,
}

impl LineReader {
    fn udp(&mut self, addr: SocketAddr, stop: &Stop) -> std::io::Result<()> {
        let socket = UdpSocket::bind(addr)?;
        socket.set_read_timeout(Some(Duration::from_millis(100)))?;
        tracing::info!(%addr, "skeleton-json: listening for datagrams");
        let mut buf = vec![0u8; MAX_LINE_BYTES + 1];
        while !stopped(stop) {
            match socket.recv_from(&mut buf) {
                Ok((n, _)) => match std::str::from_utf8(&buf[..n]) {
                    Ok(text) => text.lines().filter(|l| !l.trim().is_empty()).for_each(|l| self.line(l)),
                    Err(e) => self.refuse(&format!("a datagram of {n} bytes is not UTF-8: {e}")),
                },
                Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// Run the camera sidecar and read its lines; when it ends (the camera gone, the
    /// sidecar killed), say so: the person goes stale, the service goes on.
    fn camera(&mut self, python: &std::path::Path, source: &str, stop: &Stop) -> std::io::Result<()> {
        let dir = std::env::temp_dir().join(format!("veer-sidecar-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let script = dir.join("pose_sidecar.py");
        std::fs::write(&script, SIDECAR)?;
        let mut child = std::process::Command::new(python)
            .arg(&script)
            .arg(source)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::piped())
            .spawn()
            .map_err(|e| std::io::Error::new(e.kind(), format!("cannot run {}: {e}", python.display())))?;
        tracing::info!(python = %python.display(), %source, pid = child.id(), "camera sidecar started");
        let result = match child.stdout.take() {
            Some(out) => self.lines(std::io::BufReader::new(out), "the camera sidecar", stop),
            None => Ok(()),
        };
        if stopped(stop) {
            let _ = child.kill();
        }
        let status = child.wait()?;
        if !stopped(stop) {
            tracing::error!(%status, refused = self.bad, "camera sidecar ended: no more skeletons (the imitating arms stop after max_age_s)");
        }
        let _ = std::fs::remove_dir_all(&dir);
        result
    }

    fn lines(&mut self, mut input: impl BufRead, what: &str, stop: &Stop) -> std::io::Result<()> {
        let mut line = Vec::new();
        while !stopped(stop) {
            line.clear();
            // At most one byte over the limit is kept: a longer line is refused, the rest of
            // it skipped.
            let n = (&mut input).take(MAX_LINE_BYTES as u64 + 1).read_until(b'\n', &mut line)?;
            if n == 0 {
                tracing::info!(refused = self.bad, "skeleton-json: end of {what}");
                return Ok(());
            }
            if line.last() != Some(&b'\n') && line.len() > MAX_LINE_BYTES {
                let mut skipped = 0usize;
                loop {
                    let chunk = input.fill_buf()?;
                    if chunk.is_empty() {
                        break;
                    }
                    let end = chunk.iter().position(|&b| b == b'\n');
                    let take = end.map_or(chunk.len(), |e| e + 1);
                    skipped += take;
                    input.consume(take);
                    if end.is_some() {
                        break;
                    }
                }
                self.refuse(&format!("line of more than {} bytes ({} skipped)", MAX_LINE_BYTES, line.len() + skipped));
                continue;
            }
            match std::str::from_utf8(&line) {
                Ok(text) if text.trim().is_empty() => {}
                Ok(text) => self.line(text),
                Err(e) => self.refuse(&format!("a line is not UTF-8: {e}")),
            }
        }
        Ok(())
    }

    fn line(&mut self, text: &str) {
        match parse_line(text, &self.placement) {
            Ok(frame) => {
                let mut out = lock(&self.out);
                let t = out.now_s;
                let source = frame.source.as_deref().unwrap_or("skeleton-json");
                let sk = Skeleton::new(ns_of_s(t), source, frame.person, frame.joints);
                out.publish_skeleton(&sk);
                if let Some(h) = out.core.scene().human() {
                    h.observe(sk, t);
                }
            }
            Err(e) => self.refuse(&e.to_string()),
        }
    }

    fn refuse(&mut self, why: &str) {
        self.bad += 1;
        let bad = self.bad;
        self.failed.warn(|n| tracing::warn!(refused = bad, suppressed = n, "skeleton-json: {why}"));
    }
}
