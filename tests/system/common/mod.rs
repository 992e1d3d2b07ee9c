//! The shared harness of the system tests: the real `veer` binary, temporary folders, free
//! loopback ports, child processes that die with the test, Ctrl-C, bus sessions, and the
//! external tools some tests need (Python with PyPI `eclipse-zenoh`, the Rerun CLI).
//!
//! External tools: `tools/test` (the README's test command) puts them in a project-local
//! venv, `.venv/`, and runs `cargo test` with them. A test that needs a tool which is not
//! there fails with the install hint, unless `VEER_SKIP_EXTERNAL=1` is set: the one way to
//! skip, which `.ci/run` never sets.

pub mod cell;
pub mod netns;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

pub use ::cell::process::Child as Proc;
use ::cell::process::Output;
use std::sync::{PoisonError, RwLock, RwLockReadGuard, RwLockWriteGuard};
use std::time::{Duration, Instant};

/// The machine the tests share: every test takes it first, [`shared`] or [`alone`].
static MACHINE: RwLock<()> = RwLock::new(());

/// The machine shared with the test beside it (the test threads run two at a time on two
/// cores, as when each file of `tests/` was a binary of its own and ran its tests in
/// parallel). A failed test's poisoned lock is taken all the same: the next test is its own.
pub fn shared() -> RwLockReadGuard<'static, ()> {
    MACHINE.read().unwrap_or_else(PoisonError::into_inner)
}

/// The machine alone: the real-time cells across network namespaces (`hosts*`), whose
/// bounds on answered periods and hold times a second cell on the same two cores would
/// measure too.
pub fn alone() -> RwLockWriteGuard<'static, ()> {
    MACHINE.write().unwrap_or_else(PoisonError::into_inner)
}

/// The `veer` binary under test (logs at info, no stdin).
pub fn veer() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_veer"));
    c.env("RUST_LOG", "info,zenoh=warn").stdin(Stdio::null());
    c
}

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh, empty temporary folder for this test process, `group` and `name`.
pub fn tmp(group: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("veer-{group}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A log file as plain text (the colours of the terminal's escape codes taken out).
pub fn plain(log: &Path) -> String {
    let raw = std::fs::read_to_string(log).unwrap();
    let mut out = String::new();
    let mut esc = false;
    for ch in raw.chars() {
        match (esc, ch) {
            (false, '\u{1b}') => esc = true,
            (true, 'm') => esc = false,
            (true, _) => {}
            (false, c) => out.push(c),
        }
    }
    out
}

/// A TCP port free on loopback now, from 20000–31999: below Linux's ephemeral range (32768–
/// 60999, `net.ipv4.ip_local_port_range`). A port the kernel picks (a bind to port 0) is an
/// ephemeral one, which between this call and the service's listen the kernel may hand to
/// another test's outgoing connection as its source port: the service then fails with
/// "Address already in use" (a CI run failed so). No port is handed out twice in a process.
pub fn free_port() -> u16 {
    use std::sync::atomic::{AtomicU32, Ordering};
    const FIRST: u32 = 20000;
    const COUNT: u32 = 12000;
    static NEXT: AtomicU32 = AtomicU32::new(0);
    // Test binaries run one after another; spread them over the range by process id.
    let base = std::process::id().wrapping_mul(7919) % COUNT;
    for _ in 0..COUNT {
        let k = NEXT.fetch_add(1, Ordering::Relaxed);
        let port = (FIRST + (base + k) % COUNT) as u16;
        if std::net::TcpListener::bind(("127.0.0.1", port)).is_ok() {
            return port;
        }
    }
    panic!("no free TCP port on loopback in {FIRST}–{}", FIRST + COUNT - 1);
}

/// A child process of a test (the project's one spawner, `cell::process`), killed at once
/// (and reaped) when dropped, so a failing test leaves none behind.
pub fn adopt(child: std::process::Child) -> Proc {
    Proc::adopt(child).with_grace(Duration::ZERO)
}

/// `cmd` started, stdout and stderr into `log`, killed when dropped.
pub fn spawn_logged(cmd: Command, log: &Path) -> Proc {
    Proc::spawn(cmd, Output::Log(log)).unwrap_or_else(|e| panic!("{e}")).with_grace(Duration::ZERO)
}

/// Start `veer ARGS`, stdout and stderr into `log`.
pub fn spawn(args: &[&str], log: &Path) -> Proc {
    let mut cmd = veer();
    cmd.args(args);
    spawn_logged(cmd, log)
}

/// Send Ctrl-C (SIGINT) and wait up to `within` for the exit.
pub fn interrupt(p: &mut Proc, within: Duration) -> std::process::ExitStatus {
    signal(p, "INT", within)
}

/// Send the signal `name` (`INT`, `TERM`, `HUP`, `KILL`) to `p` and wait up to `within` for
/// it to end; its exit status.
pub fn signal(p: &mut Proc, name: &str, within: Duration) -> std::process::ExitStatus {
    p.signal(name).unwrap_or_else(|e| panic!("{e}"));
    p.wait_within(within).unwrap_or_else(|| panic!("did not stop within {within:?} of SIG{name}"))
}

/// The CPU time the machine's host took from it (steal, `/proc/stat`) over an interval.
pub struct Steal {
    at: Instant,
    jiffies: Option<u64>,
}

impl Steal {
    fn now() -> Option<u64> {
        let stat = std::fs::read_to_string("/proc/stat").ok()?;
        stat.lines().next()?.split_whitespace().nth(8)?.parse().ok()
    }

    /// From now on.
    pub fn start() -> Self {
        Self { at: Instant::now(), jiffies: Self::now() }
    }

    /// The share of all cores' time taken since [`Steal::start`] (0 where it cannot be read).
    pub fn share(&self) -> f64 {
        let (Some(a), Some(b)) = (self.jiffies, Self::now()) else { return 0.0 };
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as f64;
        // USER_HZ is 100 on Linux.
        (b.saturating_sub(a)) as f64 / 100.0 / (self.at.elapsed().as_secs_f64() * cores).max(1e-9)
    }
}

/// Wait up to 20 s for `service`'s liveliness token on `bus`.
pub async fn wait_alive(bus: &bus::Bus, service: &str) {
    let deadline = Instant::now() + Duration::from_secs(20);
    while !bus.alive().await.unwrap().iter().any(|a| a == service) {
        assert!(Instant::now() < deadline, "{service} not alive within 20 s");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Run scenario `name` twice, as three lockstep processes on loopback and in process; both
/// `metrics.json`, the wall-clock step times left out: `(over the bus, in process)`.
pub fn lockstep_and_in_process(name: &str, dir: &Path) -> (serde_json::Value, serde_json::Value) {
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let _c = spawn(&["control", "--scenario", name, "--lockstep", "--connect", &ep], &dir.join("control.log"));
    let _p = spawn(&["perceive", "--scenario", name, "--lockstep", "--connect", &ep], &dir.join("perceive.log"));
    let run = |args: &[&str], out: &Path| {
        let st = veer().args(args).arg("--out").arg(out).stdout(Stdio::null()).stderr(Stdio::null()).status().unwrap();
        assert!(st.success(), "veer {args:?} failed");
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
        v.as_object_mut().unwrap().remove("step_time_us");
        v
    };
    let bus = run(&["sim", "--scenario", name, "--lockstep", "--listen", &ep], &dir.join("bus"));
    let inproc = run(&["scenario", "run", name, "--no-plots"], &dir.join("inproc"));
    (bus, inproc)
}

/// A multi-threaded Tokio runtime for a test's bus sessions.
pub fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap()
}

/// A session in `cell` connected to the loopback `port`.
pub async fn connect(port: u16, cell: &str) -> bus::Bus {
    bus::open(&bus::BusArgs {
        connect: vec![format!("tcp/127.0.0.1:{port}")],
        cell: cell.into(),
        ..bus::BusArgs::default()
    })
    .await
    .unwrap()
}

/// Whether an external tool is usable: `probe` says why not. Missing, the test fails with
/// `hint`, unless `VEER_SKIP_EXTERNAL` is set, when it says it is skipped (and why) and the
/// caller returns.
pub fn require(tool: &str, probe: Result<(), String>, hint: &str) -> bool {
    let Err(why) = probe else { return true };
    if std::env::var_os("VEER_SKIP_EXTERNAL").is_some() {
        eprintln!("SKIPPED (VEER_SKIP_EXTERNAL is set): {tool}: {why}");
        return false;
    }
    panic!(
        "{tool} is needed and {why}.\n  Run the tests with `tools/test` (it installs the tools into .venv/), or {hint};\n  \
         VEER_SKIP_EXTERNAL=1 skips such tests explicitly."
    );
}

/// The Python interpreter the tests use: `VEER_PYTHON` (set by `tools/test`), else `python3`.
pub fn python() -> Command {
    Command::new(std::env::var_os("VEER_PYTHON").unwrap_or_else(|| "python3".into()))
}

/// Python with PyPI `eclipse-zenoh` 1.10.
pub fn have_python_zenoh() -> bool {
    let probe = match python()
        .args(["-c", "import zenoh, importlib.metadata as m; print(m.version('eclipse-zenoh'))"])
        .output()
    {
        Ok(o) if o.status.success() && String::from_utf8_lossy(&o.stdout).starts_with("1.10") => Ok(()),
        Ok(o) if o.status.success() => {
            Err(format!("python's zenoh is {}, not 1.10", String::from_utf8_lossy(&o.stdout).trim()))
        }
        Ok(o) => Err(format!("python has no `zenoh` module ({})", String::from_utf8_lossy(&o.stderr).trim())),
        Err(e) => Err(format!("there is no python ({e})")),
    };
    require("PyPI eclipse-zenoh 1.10", probe, "pip install 'eclipse-zenoh==1.10.*'")
}

/// The Rerun CLI 0.36.3 (`rerun` on PATH, analytics off).
pub fn rerun() -> Command {
    let mut c = Command::new("rerun");
    c.env("RERUN_ANALYTICS", "0");
    c
}

/// Whether the Rerun 0.36.3 CLI is here.
pub fn have_rerun() -> bool {
    let probe = match rerun().arg("--version").output() {
        Ok(o) if String::from_utf8_lossy(&o.stdout).contains("0.36.3") => Ok(()),
        Ok(o) => Err(format!("`rerun --version` is not 0.36.3: {}", String::from_utf8_lossy(&o.stdout).trim())),
        Err(e) => Err(format!("there is no `rerun` on PATH ({e})")),
    };
    require("the Rerun CLI 0.36.3", probe, "pip install rerun-sdk==0.36.3")
}

/// The camera sidecar's Python (with `mediapipe==0.10.21`): `VEER_CAMERA_PYTHON`, set by
/// `tools/test` to `.venv-camera/bin/python`.
pub fn camera_python() -> Option<PathBuf> {
    std::env::var_os("VEER_CAMERA_PYTHON").map(PathBuf::from)
}

/// Whether the camera sidecar can run (MediaPipe importable).
pub fn have_camera_python() -> bool {
    let probe = match camera_python() {
        None => Err("VEER_CAMERA_PYTHON is not set".to_string()),
        Some(py) => match Command::new(&py).args(["-c", "import mediapipe, cv2"]).output() {
            Ok(o) if o.status.success() => Ok(()),
            Ok(o) => Err(format!("{} cannot import mediapipe: {}", py.display(), String::from_utf8_lossy(&o.stderr))),
            Err(e) => Err(format!("{} does not run: {e}", py.display())),
        },
    };
    require(
        "the camera sidecar's Python (PyPI mediapipe==0.10.21)",
        probe,
        "make a venv with `pip install mediapipe==0.10.21 --no-deps` and its dependencies (tools/test shows them) and set VEER_CAMERA_PYTHON",
    )
}
