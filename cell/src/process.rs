//! `veer` services as child processes of this one (the same binary): started with their
//! output logged to a file or discarded, and stopped when dropped — Ctrl-C first, so a
//! service ends cleanly (a recorder closes its file, a bridge flushes), then killed after a
//! grace period. The benchmarks and the long run start their services with it.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// How long a child has to end after Ctrl-C before it is killed.
pub const GRACE: Duration = Duration::from_secs(3);

/// Why a child could not start.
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
    #[error("starting `veer {args}`: {source}")]
    Spawn {
        /// Its arguments.
        args: String,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// Where a child's output goes.
#[derive(Debug, Clone, Copy)]
pub enum Output<'a> {
    /// Nowhere (warnings only would be logged, and are discarded).
    Quiet,
    /// Into this file, at info, plain text.
    Log(&'a Path),
}

/// A child `veer` service, stopped (Ctrl-C, then killed after [`GRACE`]) and reaped when
/// dropped.
#[derive(Debug)]
pub struct Child(std::process::Child);

impl Child {
    /// Start `veer ARGS` (this binary).
    pub fn veer<S: AsRef<OsStr>>(args: &[S], output: Output<'_>) -> Result<Self, ProcessError> {
        let exe = std::env::current_exe().map_err(ProcessError::Exe)?;
        let mut cmd = Command::new(exe);
        cmd.args(args).stdin(Stdio::null());
        match output {
            Output::Quiet => {
                cmd.env("RUST_LOG", "warn").stdout(Stdio::null()).stderr(Stdio::null());
            }
            Output::Log(path) => {
                let log = |source| ProcessError::Log { path: path.to_path_buf(), source };
                let out = std::fs::File::create(path).map_err(log)?;
                cmd.env("RUST_LOG", "info").env("NO_COLOR", "1").stdout(out.try_clone().map_err(log)?).stderr(out);
            }
        }
        let spawned = cmd.spawn().map_err(|source| ProcessError::Spawn {
            args: args.iter().map(|a| a.as_ref().to_string_lossy()).collect::<Vec<_>>().join(" "),
            source,
        })?;
        Ok(Self(spawned))
    }

    /// Its process id.
    pub fn id(&self) -> u32 {
        self.0.id()
    }

    /// Its exit status, if it has ended.
    pub fn try_wait(&mut self) -> Option<ExitStatus> {
        self.0.try_wait().ok().flatten()
    }
}

impl Drop for Child {
    /// Ctrl-C first (the services stop cleanly), then kill.
    fn drop(&mut self) {
        let _ = Command::new("kill").args(["-INT", &self.0.id().to_string()]).status();
        let deadline = Instant::now() + GRACE;
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}
