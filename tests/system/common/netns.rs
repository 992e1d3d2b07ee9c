//! Hosts on a private LAN, made of Linux network namespaces: a switch namespace holding a
//! bridge, and one namespace per host joined to it by a veth pair, addressed
//! `10.200.0.<k + 1>/24` in the order given. Everything lives inside namespaces the test
//! creates (the root namespace gets nothing), and [`Lan`]'s `Drop` kills the processes it
//! started and deletes the namespaces, so a failing test leaves nothing behind.
//!
//! Needs root and `ip` (iproute2). [`ready`]: not root, the tests say they are skipped and
//! why (a developer's machine); as root — CI — or with `VEER_REQUIRE_NETNS=1` (`.ci/run`
//! sets it) a LAN that cannot be made fails the test.

use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};

use super::{Proc, spawn_logged};

static LANS: AtomicU32 = AtomicU32::new(0);

/// A host of a [`Lan`].
#[derive(Debug, Clone)]
pub struct Host {
    /// Its name in the test.
    pub name: String,
    /// Its network namespace.
    pub ns: String,
    /// Its address on the LAN.
    pub ip: String,
    /// Its end of the veth pair (the link a fault acts on).
    pub dev: String,
}

/// A LAN of hosts in network namespaces.
pub struct Lan {
    switch: String,
    /// The hosts, in the order given.
    pub hosts: Vec<Host>,
    procs: Vec<Proc>,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip").args(args).stdin(Stdio::null()).output().map_err(|e| format!("ip: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim()))
    }
}

fn is_root() -> bool {
    Command::new("id").arg("-u").output().is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}

/// Whether a namespace test can run here; `false` (after saying it is skipped, and why)
/// only when not root and not required.
pub fn ready() -> bool {
    match available() {
        Ok(()) => true,
        Err(why) if !is_root() && std::env::var_os("VEER_REQUIRE_NETNS").is_none() => {
            eprintln!("SKIPPED (the network-namespace tests need root, as CI runs them): {why}");
            false
        }
        Err(why) => {
            panic!("the network-namespace tests cannot run: {why} (iproute2 installed? apt-get install iproute2)")
        }
    }
}

/// Whether namespaces can be made here: root and iproute2.
pub fn available() -> Result<(), String> {
    if !is_root() {
        return Err("network namespaces need root (CI runs as root)".into());
    }
    let probe = format!("veer{}probe{}", std::process::id(), LANS.fetch_add(1, Ordering::SeqCst));
    ip(&["netns", "add", &probe]).map_err(|e| format!("cannot make a network namespace: {e}"))?;
    ip(&["netns", "del", &probe])
}

impl Lan {
    /// Hosts `names` on one bridge.
    pub fn new(names: &[&str]) -> Lan {
        let n = LANS.fetch_add(1, Ordering::SeqCst);
        remove_leftovers();
        // Namespaces are `veer<pid>l<n><host>`; interface names (at most 15 characters) live
        // inside the namespaces and need only be unique there.
        let tag = format!("veer{}l{n}", std::process::id());
        let switch = format!("{tag}sw");
        let mut lan = Lan { switch: switch.clone(), hosts: Vec::new(), procs: Vec::new() };
        let setup = |lan: &mut Lan| -> Result<(), String> {
            ip(&["netns", "add", &switch])?;
            ip(&["-n", &switch, "link", "set", "lo", "up"])?;
            ip(&["-n", &switch, "link", "add", "br0", "type", "bridge"])?;
            ip(&["-n", &switch, "link", "set", "br0", "up"])?;
            for (k, name) in names.iter().enumerate() {
                let ns = format!("{tag}{name}");
                let (dev, port) = (format!("eth{k}"), format!("port{k}"));
                let addr = format!("10.200.0.{}", k + 1);
                ip(&["netns", "add", &ns])?;
                lan.hosts.push(Host { name: name.to_string(), ns: ns.clone(), ip: addr.clone(), dev: dev.clone() });
                ip(&["link", "add", &dev, "netns", &ns, "type", "veth", "peer", "name", &port, "netns", &switch])?;
                ip(&["-n", &switch, "link", "set", &port, "master", "br0", "up"])?;
                ip(&["-n", &ns, "addr", "add", &format!("{addr}/24"), "dev", &dev])?;
                ip(&["-n", &ns, "link", "set", &dev, "up"])?;
                ip(&["-n", &ns, "link", "set", "lo", "up"])?;
            }
            Ok(())
        };
        if let Err(e) = setup(&mut lan) {
            drop(lan);
            panic!("making the test LAN: {e}");
        }
        lan
    }

    /// The host called `name`.
    pub fn host(&self, name: &str) -> &Host {
        self.hosts.iter().find(|h| h.name == name).unwrap_or_else(|| panic!("no host {name} on the LAN"))
    }

    /// A command run on host `name` (`ip netns exec`, which becomes the program: killing
    /// the child kills the program).
    pub fn command(&self, name: &str, program: &str) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.host(name).ns, program]).stdin(Stdio::null());
        c
    }

    /// `veer ARGS` on host `name`, its output into `log`, killed when the LAN goes.
    pub fn spawn(&mut self, name: &str, args: &[&str], log: &Path) -> usize {
        let mut cmd = self.command(name, env!("CARGO_BIN_EXE_veer"));
        cmd.args(args).env("RUST_LOG", "info,zenoh=warn");
        self.procs.push(spawn_logged(cmd, log));
        self.procs.len() - 1
    }

    /// `veer ARGS` on host `name` to its end; its exit status (output into `log`).
    pub fn run(&self, name: &str, args: &[&str], log: &Path) -> std::process::ExitStatus {
        let f = std::fs::File::create(log).unwrap();
        self.command(name, env!("CARGO_BIN_EXE_veer"))
            .args(args)
            .env("RUST_LOG", "info,zenoh=warn")
            .stdout(f.try_clone().unwrap())
            .stderr(f)
            .status()
            .unwrap()
    }

    /// The process started `index`-th.
    pub fn proc(&mut self, index: usize) -> &mut Proc {
        &mut self.procs[index]
    }
}

/// The namespaces of test processes that are gone (killed before their `Drop` ran).
fn remove_leftovers() {
    let Ok(out) = Command::new("ip").args(["netns", "list"]).output() else { return };
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let name = line.split_whitespace().next().unwrap_or("");
        let Some(rest) = name.strip_prefix("veer") else { continue };
        let pid: String = rest.chars().take_while(char::is_ascii_digit).collect();
        if !pid.is_empty() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = ip(&["netns", "del", name]);
        }
    }
}

impl Drop for Lan {
    fn drop(&mut self) {
        // The processes first (they hold the namespaces' sockets), then the namespaces (their
        // veth ends go with them).
        self.procs.clear();
        for h in &self.hosts {
            let _ = ip(&["netns", "del", &h.ns]);
        }
        let _ = ip(&["netns", "del", &self.switch]);
    }
}
