//! Child processes, stopped and reaped when dropped — the one spawner of the project: the
//! benchmarks and the long run start their `veer` services with it, and the system tests
//! their services, routers and network-namespace hosts. Output goes to a log file or
//! nowhere. A child is stopped with Ctrl-C first, so a service ends cleanly (a recorder
//! closes its file, a bridge flushes), then killed after a grace period; a grace of zero
//! kills at once (what a test wants of what it leaves behind).

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// How long a child has to end after Ctrl-C before it is killed, unless
/// [`Child::with_grace`] says otherwise.
pub const GRACE: Duration = Duration::from_secs(3);

/// Why a child could not start, or a signal could not be sent.
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    /// This process's own binary was not found.
    #[error("locating the veer binary: {0}")]
    Exe(#[source] std::io::Error),
    /// The log file could not be made.
    #[error("creating the log {}: {source}", path.display())]
    Log {
        /// The log file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The process did not start.
    #[error("starting `{command}`: {source}")]
    Spawn {
        /// The program and its arguments.
        command: String,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// `kill -<signal>` failed.
    #[error("sending SIG{signal} to process {pid}: {reason}")]
    Signal {
        /// The signal's name (`INT`, `TERM`, `HUP`, `KILL`).
        signal: String,
        /// The process.
        pid: u32,
        /// Why.
        reason: String,
    },
}

/// Where a child's output goes.
#[derive(Debug, Clone, Copy)]
pub enum Output<'a> {
    /// Nowhere (warnings only would be logged, and are discarded).
    Quiet,
    /// Into this file, stdout and stderr, at info (unless the command sets `RUST_LOG`
    /// itself), plain text.
    Log(&'a Path),
    /// Where the command already sends it (its own `stdout`/`stderr` settings).
    AsSet,
}

/// A child process, stopped (Ctrl-C, then killed after its grace period) and reaped when
/// dropped.
#[derive(Debug)]
pub struct Child {
    process: std::process::Child,
    grace: Duration,
}

impl Child {
    /// Start `veer ARGS` (this binary).
    pub fn veer<S: AsRef<OsStr>>(args: &[S], output: Output<'_>) -> Result<Self, ProcessError> {
        let exe = std::env::current_exe().map_err(ProcessError::Exe)?;
        let mut cmd = Command::new(exe);
        cmd.args(args);
        Self::spawn(cmd, output)
    }

    /// Start `cmd` (any program), its stdin closed and its output as `output` says.
    pub fn spawn(mut cmd: Command, output: Output<'_>) -> Result<Self, ProcessError> {
        cmd.stdin(Stdio::null());
        let sets_log = cmd.get_envs().any(|(k, _)| k == "RUST_LOG");
        match output {
            Output::Quiet => {
                if !sets_log {
                    cmd.env("RUST_LOG", "warn");
                }
                cmd.stdout(Stdio::null()).stderr(Stdio::null());
            }
            Output::Log(path) => {
                let log = |source| ProcessError::Log { path: path.to_path_buf(), source };
                let out = std::fs::File::create(path).map_err(log)?;
                if !sets_log {
                    cmd.env("RUST_LOG", "info");
                }
                cmd.env("NO_COLOR", "1").stdout(out.try_clone().map_err(log)?).stderr(out);
            }
            Output::AsSet => {}
        }
        let process = cmd.spawn().map_err(|source| ProcessError::Spawn { command: spelt(&cmd), source })?;
        Ok(Self::adopt(process))
    }

    /// A process started elsewhere (one whose stdin the caller writes, say), stopped and
    /// reaped when dropped like the others.
    pub fn adopt(process: std::process::Child) -> Self {
        Self { process, grace: GRACE }
    }

    /// The same child, given `grace` to end after Ctrl-C when dropped; zero kills it at once.
    #[must_use]
    pub fn with_grace(mut self, grace: Duration) -> Self {
        self.grace = grace;
        self
    }

    /// Its process id.
    pub fn id(&self) -> u32 {
        self.process.id()
    }

    /// Its exit status, if it has ended.
    pub fn try_wait(&mut self) -> Option<ExitStatus> {
        self.process.try_wait().ok().flatten()
    }

    /// Its exit status once it ends, waiting `within` at most (`None`: still running).
    pub fn wait_within(&mut self, within: Duration) -> Option<ExitStatus> {
        let deadline = Instant::now() + within;
        loop {
            if let Some(st) = self.try_wait() {
                return Some(st);
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Send it signal `name` (`INT`, `TERM`, `HUP`, `KILL`, as `kill -<name>` spells it).
    pub fn signal(&self, name: &str) -> Result<(), ProcessError> {
        let pid = self.id();
        let failed = |reason: String| ProcessError::Signal { signal: name.to_string(), pid, reason };
        let st = Command::new("kill")
            .args([format!("-{name}"), pid.to_string()])
            .stderr(Stdio::null())
            .status()
            .map_err(|e| failed(e.to_string()))?;
        if st.success() { Ok(()) } else { Err(failed(format!("kill exited with {st}"))) }
    }

    /// Kill it (SIGKILL, no grace) and reap it: what a power cut or a crash does to a service.
    pub fn kill(&mut self) {
        let _ = self.process.kill();
        let _ = self.process.wait();
    }
}

impl Drop for Child {
    /// Ctrl-C first (the services stop cleanly), then kill after the grace period.
    fn drop(&mut self) {
        if self.try_wait().is_some() {
            return;
        }
        if !self.grace.is_zero() && self.signal("INT").is_ok() && self.wait_within(self.grace).is_some() {
            return;
        }
        self.kill();
    }
}

/// `cmd` as a shell would show it.
fn spelt(cmd: &Command) -> String {
    std::iter::once(cmd.get_program())
        .chain(cmd.get_args())
        .map(|a| a.to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sleeper(trap: &str) -> Command {
        let mut c = Command::new("sh");
        c.args(["-c", &format!("{trap} exec sleep 30")]);
        c
    }

    #[test]
    fn a_child_that_ignores_ctrl_c_is_killed_after_its_grace() {
        // Adopted once it says it ignores Ctrl-C (a signal before the trap would end it).
        let mut cmd = sleeper("trap '' INT; echo ready;");
        let mut process = cmd.stdout(Stdio::piped()).spawn().unwrap();
        let mut line = String::new();
        std::io::BufRead::read_line(&mut std::io::BufReader::new(process.stdout.take().unwrap()), &mut line).unwrap();
        assert_eq!(line, "ready\n");
        let child = Child::adopt(process).with_grace(Duration::from_millis(300));
        let t = Instant::now();
        drop(child);
        let took = t.elapsed();
        assert!(took >= Duration::from_millis(300) && took < Duration::from_secs(10), "dropped in {took:?}");
    }

    #[test]
    fn a_child_stops_on_ctrl_c_and_its_status_is_read_back() {
        let mut child = Child::spawn(sleeper(""), Output::Quiet).unwrap();
        assert!(child.try_wait().is_none());
        child.signal("INT").unwrap();
        let st = child.wait_within(Duration::from_secs(10)).expect("still running 10 s after Ctrl-C");
        assert!(!st.success());
    }

    #[test]
    fn a_program_that_is_not_there_is_named_in_the_error() {
        let e = Child::spawn(Command::new("/no/such/program"), Output::Quiet).unwrap_err().to_string();
        assert!(e.contains("/no/such/program"), "{e}");
    }

    #[test]
    fn a_log_gets_both_streams() {
        let dir = std::env::temp_dir().join(format!("veer-process-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("log");
        let mut c = Command::new("sh");
        c.args(["-c", "echo out; echo err >&2"]);
        let mut child = Child::spawn(c, Output::Log(&log)).unwrap();
        assert!(child.wait_within(Duration::from_secs(10)).is_some_and(|s| s.success()));
        let text = std::fs::read_to_string(&log).unwrap();
        assert!(text.contains("out") && text.contains("err"), "{text}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
