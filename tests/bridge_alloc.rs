//! The Rerun bridge allocates nothing per message (issue 13, point 1): only when it draws a
//! scene frame (at the scene rate) or sends a batch (every `batch_period_s`). A counting
//! global allocator counts the allocations made on this thread inside each call of the
//! bridge, for the messages of a real in-process run fed at the pace of their stamps.

// The allocator shim is the one place that needs `unsafe` (GlobalAlloc is an unsafe trait);
// it only forwards to the system allocator.
#![allow(unsafe_code)]
#![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::time::{Duration, Instant};

struct Counting;

// Both per thread: the tests run in parallel, each counts only its own allocations.
thread_local! {
    static ACTIVE: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn counted() {
    if ACTIVE.with(|a| a.get()) {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        counted();
        // SAFETY: forwarding the caller's layout to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        counted();
        // SAFETY: as for `alloc` and `dealloc`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn count<F: FnMut()>(mut f: F) -> usize {
    let before = ALLOCATIONS.with(Cell::get);
    ACTIVE.with(|a| a.set(true));
    f();
    ACTIVE.with(|a| a.set(false));
    ALLOCATIONS.with(Cell::get) - before
}

enum Msg {
    State(usize, protocol::ArmState),
    Status(usize, protocol::ControllerStatus),
    Command(usize, protocol::ArmCommand),
    Target(usize, protocol::TaskTargetMsg),
    Obstacles(protocol::ObstacleSet),
    Contacts(protocol::Contacts),
}

impl Msg {
    fn stamp_ns(&self) -> u64 {
        match self {
            Msg::State(_, m) => m.stamp_ns,
            Msg::Status(_, m) => m.stamp_ns,
            Msg::Command(_, m) => m.stamp_ns,
            Msg::Target(_, m) => m.stamp_ns,
            Msg::Obstacles(m) => m.stamp_ns,
            Msg::Contacts(m) => m.stamp_ns,
        }
    }
}

#[derive(Default)]
struct Capture(Vec<Msg>);

impl scenario::Observer for Capture {
    fn state(&mut self, a: usize, m: &protocol::ArmState) {
        self.0.push(Msg::State(a, m.clone()));
    }
    fn status(&mut self, a: usize, m: &protocol::ControllerStatus) {
        self.0.push(Msg::Status(a, m.clone()));
    }
    fn command(&mut self, a: usize, m: &protocol::ArmCommand) {
        self.0.push(Msg::Command(a, m.clone()));
    }
    fn target(&mut self, a: usize, m: &protocol::TaskTargetMsg) {
        self.0.push(Msg::Target(a, m.clone()));
    }
    fn obstacles(&mut self, m: &protocol::ObstacleSet) {
        self.0.push(Msg::Obstacles(m.clone()));
    }
    fn contacts(&mut self, m: &protocol::Contacts) {
        self.0.push(Msg::Contacts(m.clone()));
    }
}

/// Feed the first `seconds` of scenario `name`'s messages to a bridge at their pace; the
/// messages after the first `warm_up_s` that allocated without drawing a scene or sending
/// a batch, and how many frames and batches there were.
fn allocating_messages(name: &str, seconds: f64, warm_up_s: f64) -> (Vec<String>, u64, u64, usize) {
    let mut s = scenario::catalog::load(name).unwrap();
    s.duration_s = seconds;
    let mut cap = Capture::default();
    cell::inprocess::run_observed(&s, |_| {}, &mut cap).unwrap();
    let (rec, _storage) = rerun::RecordingStreamBuilder::new("alloc-test").memory().unwrap();
    let cell = viewer::run::cell_view(&s).unwrap();
    let mut bridge = viewer::Bridge::new(rec, &cell, viewer::BridgeParams::default()).unwrap();
    let start = Instant::now();
    let mut bad = Vec::new();
    let mut checked = 0;
    for m in &cap.0 {
        let t = Duration::from_nanos(m.stamp_ns());
        if let Some(wait) = t.checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
        let (scenes, batches) = (bridge.scenes_logged(), bridge.batches_sent());
        let n = count(|| {
            match m {
                Msg::State(a, x) => bridge.state(*a, x),
                Msg::Status(a, x) => bridge.status(*a, x),
                Msg::Command(a, x) => bridge.command(*a, x),
                Msg::Target(a, x) => bridge.target(*a, x),
                Msg::Obstacles(x) => bridge.obstacles(x),
                Msg::Contacts(x) => bridge.contacts(x),
            }
            .unwrap()
        });
        if t.as_secs_f64() < warm_up_s {
            continue;
        }
        checked += 1;
        let drew = bridge.scenes_logged() > scenes || bridge.batches_sent() > batches;
        if n > 0 && !drew {
            let kind = match m {
                Msg::State(..) => "state",
                Msg::Status(..) => "status",
                Msg::Command(..) => "command",
                Msg::Target(..) => "target",
                Msg::Obstacles(..) => "obstacles",
                Msg::Contacts(..) => "contacts",
            };
            bad.push(format!("{kind} at {:.4} s: {n} allocations", t.as_secs_f64()));
        }
    }
    bridge.flush().unwrap();
    (bad, bridge.scenes_logged(), bridge.batches_sent(), checked)
}

#[test]
fn the_bridge_allocates_only_for_scene_frames_and_batches_dual_lwr() {
    let (bad, scenes, batches, checked) = allocating_messages("demo-dual-lwr", 2.0, 0.5);
    assert!(checked > 5000, "{checked} messages checked");
    // A frame every 20 ms and a batch every `batch_period_s` of the 2 s (less the last).
    let period = viewer::BridgeParams::default().batch_period_s;
    assert!(scenes >= 99, "{scenes} scene frames in 2 s");
    assert!(batches as f64 >= 2.0 / period - 1.0, "{batches} batches in 2 s, one per {period} s");
    assert!(bad.is_empty(), "{} of {checked} messages allocated: {:?}", bad.len(), &bad[..bad.len().min(10)]);
}

#[test]
fn the_bridge_allocates_only_for_scene_frames_and_batches_planar_arm() {
    let (bad, _, _, checked) = allocating_messages("fig12-vf", 1.5, 0.5);
    assert!(checked > 1500, "{checked} messages checked");
    assert!(bad.is_empty(), "{} of {checked} messages allocated: {:?}", bad.len(), &bad[..bad.len().min(10)]);
}
