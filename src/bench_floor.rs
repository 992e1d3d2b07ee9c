//! The machine's floor for `veer bench loop`: the same exchange as the loop's — a message of
//! the state's size out and back between two processes, once a period — over a plain Unix
//! stream socket, with nothing between the two but the kernel. What Zenoh and veer add is
//! read as a ratio to it.

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use cell::process::Child;

/// The pinging end: a connected echo child and the reply buffer.
pub(crate) struct Floor {
    stream: UnixStream,
    _echo: Child,
    path: PathBuf,
    msg: Vec<u8>,
    reply: Vec<u8>,
    /// Bytes of `reply` read so far.
    filled: usize,
}

impl Floor {
    /// Listen on a socket in the temporary directory, start `veer bench echo --unix PATH` and
    /// wait (20 s at most) for it to connect; messages of `len` bytes (at least 8: an id).
    pub(crate) fn start(len: usize) -> anyhow::Result<Floor> {
        let path = std::env::temp_dir().join(format!("veer-floor-{}.sock", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let listener = UnixListener::bind(&path).with_context(|| format!("listening on {}", path.display()))?;
        listener.set_nonblocking(true)?;
        let mut echo = crate::bench_proc::child(&["bench", "echo", "--unix", &path.to_string_lossy()])?;
        let started = Instant::now();
        let stream = loop {
            match listener.accept() {
                Ok((s, _)) => break s,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                Err(e) => return Err(e).context("accepting the floor's echo"),
            }
            if let Some(st) = echo.try_wait() {
                return Err(anyhow!("`veer bench echo --unix` ended at once ({st})"));
            }
            if started.elapsed() > Duration::from_secs(20) {
                return Err(anyhow!("`veer bench echo --unix` did not connect to {} within 20 s", path.display()));
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        stream.set_nonblocking(false)?;
        let len = len.max(8);
        Ok(Floor { stream, _echo: echo, path, msg: vec![0; len], reply: vec![0; len], filled: 0 })
    }

    /// One round trip tagged `id`: the time from the write to the whole reply read (older
    /// replies, late ones of an earlier round, are skipped), or `None` after `timeout`. A reply
    /// cut by a timeout is completed at the next round, so the stream stays aligned.
    pub(crate) fn round_trip(&mut self, id: u64, timeout: Duration) -> anyhow::Result<Option<Duration>> {
        self.msg[..8].copy_from_slice(&id.to_le_bytes());
        let sent = Instant::now();
        self.stream.write_all(&self.msg).context("writing to the floor's echo")?;
        loop {
            let Some(left) = (sent + timeout).checked_duration_since(Instant::now()).filter(|d| !d.is_zero()) else {
                return Ok(None);
            };
            self.stream.set_read_timeout(Some(left))?;
            match self.stream.read(&mut self.reply[self.filled..]) {
                Ok(0) => return Err(anyhow!("the floor's echo closed its socket")),
                Ok(n) => self.filled += n,
                Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
                    return Ok(None);
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e).context("reading the floor's echo"),
            }
            if self.filled == self.reply.len() {
                self.filled = 0;
                if self.reply[..8] == self.msg[..8] {
                    return Ok(Some(sent.elapsed()));
                }
            }
        }
    }
}

impl Drop for Floor {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// `veer bench echo --unix PATH`: connect to the floor's socket and write back every byte
/// read, until the other end closes.
pub(crate) fn echo(path: &Path) -> anyhow::Result<()> {
    let mut s = UnixStream::connect(path).with_context(|| format!("connecting to {}", path.display()))?;
    let mut buf = [0u8; 65536];
    loop {
        let n = s.read(&mut buf).context("reading the floor's ping")?;
        if n == 0 {
            return Ok(());
        }
        s.write_all(&buf[..n]).context("writing the floor's pong")?;
    }
}
